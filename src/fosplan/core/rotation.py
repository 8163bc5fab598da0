"""Unit quaternions and rotation matrices: the few conversions the cell and its data need.

Quaternions are ``(x, y, z, w)`` (scalar last, Hamilton convention), as the dataset's
``tcp_q*`` columns and ROS messages store them. The conversions follow the standard
formulas operation for operation as :class:`scipy.spatial.transform.Rotation` evaluates
them for NumPy arrays (matrix to quaternion by the largest of the diagonal and the trace,
Shepperd's pivot; composition by the Hamilton product; the rotation vector's scale by
its series below 1e-3 rad), so that both give the same numbers: bit for bit from and to
matrices, rotation vectors and Euler angles, to round-off (4e-16) for products and
interpolations (tested).
Importing this module costs nothing beyond NumPy; ``scipy.spatial`` costs about 0.25 s
on the 2-core reference machine, which a ``fosplan simulate`` run would pay for a
handful of conversions.

Every function takes arrays of any leading shape and returns new arrays.
"""

from __future__ import annotations

import numpy as np

from fosplan.errors import ShapeError, ValidationError

__all__ = ["as_matrix", "as_rotvec", "compose", "from_euler", "from_matrix", "from_rotvec",
           "inverse", "normalize", "slerp"]

# Gram matrices within this of the identity count as orthogonal (scipy's tolerance);
# others are projected onto SO(3) first.
_ORTHOGONAL_ATOL = 1e-12
# Rotation angles at or below this take the series of the rotation-vector scale, rad.
_SMALL_ANGLE = 1e-3
_AXES = {"x": 0, "y": 1, "z": 2}


def normalize(quat: np.ndarray) -> np.ndarray:
    """``quat / |quat|`` over the last axis; a zero quaternion is a ValidationError.

    Parameters
    ----------
    quat : array_like, shape (..., 4)

    Returns
    -------
    ndarray, shape (..., 4)
    """
    q = np.asarray(quat, dtype=np.float64)
    if q.shape[-1:] != (4,):
        raise ShapeError.expected("quaternion", q.shape, "(..., 4)")
    norm = np.sqrt(q[..., 0] * q[..., 0] + q[..., 1] * q[..., 1] + q[..., 2] * q[..., 2]
                   + q[..., 3] * q[..., 3])[..., None]
    if np.any(norm == 0):
        raise ValidationError("a quaternion of norm 0 is not a rotation")
    return q / norm


def from_matrix(matrix: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) of rotation matrices (the sign as the pivot gives it).

    Parameters
    ----------
    matrix : array_like, shape (..., 3, 3)
        Rotation matrices (det > 0). Matrices whose Gram matrix departs from the identity
        by more than 1e-12 are projected onto SO(3) (polar decomposition) first.

    Returns
    -------
    ndarray, shape (..., 4)

    Raises
    ------
    ShapeError
        Not of shape (..., 3, 3).
    ValidationError
        A determinant <= 0 (a reflection or a degenerate frame).
    """
    m = np.array(matrix, dtype=np.float64)
    if m.shape[-2:] != (3, 3):
        raise ShapeError.expected("rotation matrix", m.shape, "(..., 3, 3)")
    if np.any(np.linalg.det(m) <= 0):
        raise ValidationError("a rotation matrix has det <= 0 (a reflection or a "
                              "degenerate frame)")
    gram = m @ np.swapaxes(m, -1, -2)
    ok = np.all(np.isclose(gram, np.eye(3), atol=_ORTHOGONAL_ATOL), axis=(-2, -1))
    if not np.all(ok):
        u, _, vt = np.linalg.svd(m[~ok])
        m[~ok] = u @ vt
    trace = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    choice = np.argmax(np.stack([m[..., 0, 0], m[..., 1, 1], m[..., 2, 2], trace], -1), -1)
    quat = np.empty((*m.shape[:-2], 4))
    for i in range(3):
        sel = choice == i
        if not np.any(sel):
            continue
        j, k = (i + 1) % 3, (i + 2) % 3
        ms = m[sel]
        q = np.empty((ms.shape[0], 4))
        q[:, i] = 1 - trace[sel] + 2 * ms[:, i, i]
        q[:, j] = ms[:, j, i] + ms[:, i, j]
        q[:, k] = ms[:, k, i] + ms[:, i, k]
        q[:, 3] = ms[:, k, j] - ms[:, j, k]
        quat[sel] = q
    sel = choice == 3
    if np.any(sel):
        ms = m[sel]
        quat[sel] = np.stack([ms[:, 2, 1] - ms[:, 1, 2], ms[:, 0, 2] - ms[:, 2, 0],
                              ms[:, 1, 0] - ms[:, 0, 1], 1 + trace[sel]], -1)
    return normalize(quat)


def as_matrix(quat: np.ndarray) -> np.ndarray:
    """Rotation matrices of quaternions (x, y, z, w), normalized first.

    Parameters
    ----------
    quat : array_like, shape (..., 4)

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    q = normalize(quat)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    x2, y2, z2, w2 = x * x, y * y, z * z, w * w
    xy, zw, xz, yw, yz, xw = x * y, z * w, x * z, y * w, y * z, x * w
    out = np.stack([x2 - y2 - z2 + w2, 2 * (xy - zw), 2 * (xz + yw),
                    2 * (xy + zw), -x2 + y2 - z2 + w2, 2 * (yz - xw),
                    2 * (xz - yw), 2 * (yz + xw), -x2 - y2 + z2 + w2], -1)
    return out.reshape(*q.shape[:-1], 3, 3)


def compose(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product ``p q``: the rotation q, then p (``R(p) @ R(q)``).

    Parameters
    ----------
    p, q : array_like, shape (..., 4)
        Broadcast against each other.

    Returns
    -------
    ndarray, shape (..., 4)
    """
    p = np.asarray(p, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    c0 = p[..., 1] * q[..., 2] - p[..., 2] * q[..., 1]
    c1 = p[..., 2] * q[..., 0] - p[..., 0] * q[..., 2]
    c2 = p[..., 0] * q[..., 1] - p[..., 1] * q[..., 0]
    return np.stack([
        p[..., 3] * q[..., 0] + q[..., 3] * p[..., 0] + c0,
        p[..., 3] * q[..., 1] + q[..., 3] * p[..., 1] + c1,
        p[..., 3] * q[..., 2] + q[..., 3] * p[..., 2] + c2,
        p[..., 3] * q[..., 3] - p[..., 0] * q[..., 0] - p[..., 1] * q[..., 1]
        - p[..., 2] * q[..., 2]], -1)


def inverse(quat: np.ndarray) -> np.ndarray:
    """The inverse rotation (the conjugate of a unit quaternion), shape (..., 4)."""
    q = np.array(quat, dtype=np.float64)
    q[..., :3] *= -1
    return q


def from_euler(seq: str, angles_deg: object) -> np.ndarray:
    """Quaternion of extrinsic elementary rotations about fixed axes, in degrees.

    Parameters
    ----------
    seq : str
        One to three of ``x``, ``y``, ``z`` (lower case: axes fixed in the base frame,
        the first rotation applied first), no axis twice in a row.
    angles_deg : float or array_like, shape (len(seq),)
        Angles, deg.

    Returns
    -------
    ndarray, shape (4,)
    """
    ang = np.atleast_1d(np.asarray(angles_deg, dtype=np.float64))
    if not 1 <= len(seq) <= 3 or any(a not in _AXES for a in seq) \
            or any(seq[i] == seq[i + 1] for i in range(len(seq) - 1)) \
            or ang.shape != (len(seq),):
        raise ValidationError(f"Euler sequence {seq!r} with angles {ang.tolist()} deg; "
                              "expected 1-3 of 'x', 'y', 'z' (none twice in a row) and "
                              "one angle each")
    rad = np.deg2rad(ang)
    out = None
    for axis, a in zip(seq, rad, strict=True):
        e = np.zeros(4)
        e[3] = np.cos(a / 2.0)
        e[_AXES[axis]] = np.sin(a / 2.0)
        out = e if out is None else compose(e, out)
    return out


def from_rotvec(rotvec: np.ndarray) -> np.ndarray:
    """Quaternion of rotation vectors (axis times angle, rad).

    Parameters
    ----------
    rotvec : array_like, shape (..., 3)

    Returns
    -------
    ndarray, shape (..., 4)
    """
    v = np.asarray(rotvec, dtype=np.float64)
    angle = np.linalg.norm(v, axis=-1, keepdims=True)
    small = angle <= _SMALL_ANGLE
    a2 = angle ** 2
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(small, 0.5 - a2 / 48 + a2 ** 2 / 3840,
                         np.sin(angle / 2) / (angle + small))
    return np.concatenate([v * scale, np.cos(angle / 2)], axis=-1)


def as_rotvec(quat: np.ndarray) -> np.ndarray:
    """Rotation vectors (axis times angle in [0, π], rad) of quaternions (normalized
    first), shape (..., 3)."""
    q = normalize(quat)
    w, x = q[..., 3], q[..., 0]
    flip = (w < 0) | ((w == 0) & (x < 0)) \
        | ((w == 0) & (x == 0) & (q[..., 1] < 0)) \
        | ((w == 0) & (x == 0) & (q[..., 1] == 0) & (q[..., 2] < 0))
    q = np.where(flip[..., None], -q, q)
    angle = 2 * np.arctan2(np.linalg.norm(q[..., :3], axis=-1, keepdims=True), q[..., 3:4])
    small = angle <= _SMALL_ANGLE
    a2 = angle ** 2
    scale = np.where(small, 2 + a2 / 12 + 7 * a2 ** 2 / 2880,
                     angle / (np.sin(angle / 2.0) + small))
    return scale * q[..., :3]


def slerp(q0: np.ndarray, q1: np.ndarray, u: float) -> np.ndarray:
    """Spherical linear interpolation from q0 (u = 0) to q1 (u = 1) at fraction ``u``.

    Parameters
    ----------
    q0, q1 : array_like, shape (4,)
    u : float
        In [0, 1].

    Returns
    -------
    ndarray, shape (4,)
    """
    if not 0.0 <= u <= 1.0:
        raise ValidationError(f"slerp fraction u = {u!r} must lie in [0, 1]")
    start = normalize(q0)
    step = as_rotvec(compose(inverse(start), normalize(q1)))
    return compose(start, from_rotvec(step * u))
