"""fosplan.core.rotation: against the closed forms of elementary rotations, round trips,
and scipy's Rotation (bit for bit where the module says so)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from fosplan.core import rotation
from fosplan.errors import ShapeError, ValidationError


def _rx(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _rz(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


@pytest.fixture(scope="module")
def quats() -> np.ndarray:
    return Rotation.random(5000, random_state=7).as_quat()


def test_elementary_rotations_match_their_closed_form():
    for deg in (-170.0, -30.0, 0.0, 12.5, 90.0, 180.0):
        np.testing.assert_allclose(rotation.as_matrix(rotation.from_euler("x", deg)),
                                   _rx(deg), atol=2e-16)
        np.testing.assert_allclose(rotation.as_matrix(rotation.from_euler("z", deg)),
                                   _rz(deg), atol=2e-16)
    # extrinsic: x first, then z about the fixed base axis
    got = rotation.as_matrix(rotation.from_euler("xz", [30.0, 40.0]))
    np.testing.assert_allclose(got, _rz(40.0) @ _rx(30.0), atol=3e-16)


def test_matrix_round_trip_and_composition(quats):
    m = rotation.as_matrix(quats)
    back = rotation.from_matrix(m)
    # the same rotation: q and -q are one rotation
    sign = np.sign(np.sum(back * quats, axis=-1))[:, None]
    np.testing.assert_allclose(back * sign, quats, atol=1e-15)
    np.testing.assert_allclose(m @ np.swapaxes(m, -1, -2), np.broadcast_to(np.eye(3), m.shape),
                               atol=1e-15)
    p, q = quats[:2500], quats[2500:]
    np.testing.assert_allclose(rotation.as_matrix(rotation.compose(p, q)),
                               rotation.as_matrix(p) @ rotation.as_matrix(q), atol=1e-15)
    np.testing.assert_allclose(rotation.as_matrix(rotation.compose(p, rotation.inverse(p))),
                               np.broadcast_to(np.eye(3), (2500, 3, 3)), atol=1e-15)


def test_rotation_vectors_have_the_axis_and_angle(quats):
    rng = np.random.default_rng(3)
    axis = rng.normal(size=(400, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    # angles on both sides of the series' 1e-3 rad switch
    angle = np.concatenate([rng.uniform(0, 1e-3, 200), rng.uniform(1e-3, math.pi, 200)])
    q = rotation.from_rotvec(axis * angle[:, None])
    np.testing.assert_allclose(q[:, 3], np.cos(angle / 2), atol=1e-16)
    np.testing.assert_allclose(q[:, :3], axis * np.sin(angle / 2)[:, None], atol=1e-16)
    np.testing.assert_allclose(rotation.as_rotvec(q), axis * angle[:, None], atol=2e-15)


def test_slerp_follows_the_great_circle():
    a = rotation.from_euler("z", 10.0)
    b = rotation.compose(rotation.from_euler("x", 80.0), a)
    for u in (0.0, 0.25, 0.5, 1.0):
        want = _rx(80.0 * u) @ _rz(10.0)
        np.testing.assert_allclose(rotation.as_matrix(rotation.slerp(a, b, u)), want,
                                   atol=1e-15)


def test_bit_for_bit_with_scipy_where_documented(quats):
    m = Rotation.from_quat(quats).as_matrix()
    assert np.array_equal(rotation.from_matrix(m), Rotation.from_matrix(m).as_quat())
    raw = np.random.default_rng(5).normal(size=(3000, 4))   # not normalized
    assert np.array_equal(rotation.as_matrix(raw), Rotation.from_quat(raw).as_matrix())
    rv = np.random.default_rng(6).normal(size=(3000, 3))
    rv[:1000] *= 1e-4
    assert np.array_equal(rotation.from_rotvec(rv), Rotation.from_rotvec(rv).as_quat())
    assert np.array_equal(rotation.as_rotvec(quats), Rotation.from_quat(quats).as_rotvec())
    for seq, ang in (("xyz", [180.0, 0.0, 0.0]), ("x", [-25.0]), ("y", [7.5]),
                     ("xyz", [12.0, -40.0, 77.0])):
        assert np.array_equal(rotation.from_euler(seq, ang),
                              Rotation.from_euler(seq, ang, degrees=True).as_quat())


def test_products_and_slerp_agree_with_scipy_to_round_off(quats):
    p, q = quats[:2500], quats[2500:]
    ref = (Rotation.from_quat(p) * Rotation.from_quat(q)).as_quat()
    np.testing.assert_allclose(rotation.compose(p, q), ref, atol=4.5e-16, rtol=0)
    for i in range(50):
        u = (i + 0.5) / 50
        ref = Slerp([0.0, 1.0], Rotation.from_quat(quats[i:i + 2]))([u])[0].as_quat()
        np.testing.assert_allclose(rotation.slerp(quats[i], quats[i + 1], u), ref,
                                   atol=1e-15, rtol=0)


def test_a_nearly_orthogonal_matrix_is_projected():
    m = _rx(30.0) + 1e-7 * np.arange(9).reshape(3, 3)
    u, _, vt = np.linalg.svd(m)
    np.testing.assert_allclose(rotation.as_matrix(rotation.from_matrix(m)), u @ vt,
                               atol=1e-15)


def test_bad_input_is_refused_with_a_reason():
    with pytest.raises(ShapeError, match="quaternion has shape"):
        rotation.normalize(np.ones(3))
    with pytest.raises(ShapeError, match="rotation matrix has shape"):
        rotation.from_matrix(np.eye(4))
    with pytest.raises(ValidationError, match="det <= 0"):
        rotation.from_matrix(np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValidationError, match="norm 0"):
        rotation.as_matrix(np.zeros(4))
    with pytest.raises(ValidationError, match="Euler sequence 'xx'"):
        rotation.from_euler("xx", [1.0, 2.0])
    with pytest.raises(ValidationError, match=r"u = 1.5 must lie in \[0, 1\]"):
        rotation.slerp(np.array([0, 0, 0, 1.0]), np.array([1.0, 0, 0, 0]), 1.5)
