"""TCP motion of a serial chain of revolute joints as a compiled kernel (numba).

:meth:`fosplan.robot.Robot.tcp_motion` asks pinocchio for the TCP pose, twist and
classical acceleration one sample at a time: about 9 µs a sample, most of it the Python
call overhead of three pinocchio functions. The FOS of a 200-sample trajectory, the
planner's checks and the virtual cell's drive all go through it. This module computes
the same quantities for every sample in one compiled loop, by the textbook recursion
along the chain (all vectors in the base frame):

- pose: ``T_i = T_{i-1} · X_i · Rot(a_i, q_i)`` with ``X_i`` the joint's fixed placement
  in its parent and ``a_i`` its unit axis; the TCP is a fixed placement in the last link;
- angular velocity and acceleration of link i: ``ω_i = ω_{i-1} + z_i q̇_i``,
  ``α_i = α_{i-1} + z_i q̈_i + ω_{i-1} × z_i q̇_i`` (``z_i`` the axis in the base frame);
- velocity and acceleration of joint origin i, a point fixed in link i-1 at ``r_i`` from
  the previous origin: ``v_i = v_{i-1} + ω_{i-1} × r_i``,
  ``a_i = a_{i-1} + α_{i-1} × r_i + ω_{i-1} × (ω_{i-1} × r_i)``; the same from the last
  origin to the TCP.

That acceleration is the second time derivative of the TCP position, pinocchio's
"classical" acceleration; the twist is in base axes at the TCP origin
(LOCAL_WORLD_ALIGNED). The kernel applies only to chains whose joints are all revolute
and each the child of the previous one (the iiwa's); :class:`~fosplan.robot.Robot`
keeps pinocchio for anything else and as the reference (tested to 1e-12).
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["chain_motion"]


@numba.njit(cache=True, fastmath=False)
def chain_motion(rot_x, pos_x, axes, rot_tcp, pos_tcp, Q, V, A):  # pragma: no cover
    """Pose, twist and classical acceleration of the TCP at every sample.

    Parameters
    ----------
    rot_x, pos_x : ndarray, shape (n, 3, 3) and (n, 3)
        Fixed placement of each joint in its parent link (rotation, translation m).
    axes : ndarray, shape (n, 3)
        Unit joint axes in the joint frames.
    rot_tcp, pos_tcp : ndarray, shape (3, 3) and (3,)
        The TCP's placement in the last link.
    Q, V, A : ndarray, shape (T, n)
        Joint positions (rad), velocities (rad/s) and accelerations (rad/s^2).

    Returns
    -------
    pos : ndarray, shape (T, 3)
    rot : ndarray, shape (T, 3, 3)
    twist : ndarray, shape (T, 6)
        Linear (m/s) then angular (rad/s) velocity, base axes.
    acc : ndarray, shape (T, 6)
        Classical linear (m/s^2) then angular (rad/s^2) acceleration, base axes.
    """
    n_t, n = Q.shape
    pos = np.empty((n_t, 3))
    rot = np.empty((n_t, 3, 3))
    twist = np.empty((n_t, 6))
    acc = np.empty((n_t, 6))
    R = np.empty((3, 3))
    M = np.empty((3, 3))
    J = np.empty((3, 3))
    p, w, al, v = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    a, r, z = np.empty(3), np.empty(3), np.empty(3)
    for k in range(n_t):
        for i in range(3):
            p[i] = w[i] = al[i] = v[i] = a[i] = 0.0
            for j in range(3):
                R[i, j] = 1.0 if i == j else 0.0
        for jn in range(n + 1):
            last = jn == n
            # r: the next origin (joint jn, or the TCP) from the current one, base axes
            for i in range(3):
                acc_r = 0.0
                for j in range(3):
                    acc_r += R[i, j] * (pos_tcp[j] if last else pos_x[jn, j])
                r[i] = acc_r
            # point kinematics across the link: v += w x r, a += al x r + w x (w x r)
            wr0 = w[1] * r[2] - w[2] * r[1]
            wr1 = w[2] * r[0] - w[0] * r[2]
            wr2 = w[0] * r[1] - w[1] * r[0]
            a[0] += al[1] * r[2] - al[2] * r[1] + w[1] * wr2 - w[2] * wr1
            a[1] += al[2] * r[0] - al[0] * r[2] + w[2] * wr0 - w[0] * wr2
            a[2] += al[0] * r[1] - al[1] * r[0] + w[0] * wr1 - w[1] * wr0
            v[0] += wr0
            v[1] += wr1
            v[2] += wr2
            for i in range(3):
                p[i] += r[i]
            # R <- R X (then the joint's rotation), M = R X
            for i in range(3):
                for j in range(3):
                    t = 0.0
                    for m in range(3):
                        t += R[i, m] * (rot_tcp[m, j] if last else rot_x[jn, m, j])
                    M[i, j] = t
            if last:
                for i in range(3):
                    for j in range(3):
                        R[i, j] = M[i, j]
                break
            ax, ay, az = axes[jn, 0], axes[jn, 1], axes[jn, 2]
            for i in range(3):
                z[i] = M[i, 0] * ax + M[i, 1] * ay + M[i, 2] * az
            qd, qdd = V[k, jn], A[k, jn]
            # al += z qdd + w x z qd; w += z qd
            al[0] += z[0] * qdd + (w[1] * z[2] - w[2] * z[1]) * qd
            al[1] += z[1] * qdd + (w[2] * z[0] - w[0] * z[2]) * qd
            al[2] += z[2] * qdd + (w[0] * z[1] - w[1] * z[0]) * qd
            for i in range(3):
                w[i] += z[i] * qd
            # R <- M Rot(axis, q) (Rodrigues)
            c, s = np.cos(Q[k, jn]), np.sin(Q[k, jn])
            u = 1.0 - c
            J[0, 0], J[0, 1], J[0, 2] = c + ax * ax * u, ax * ay * u - az * s, ax * az * u + ay * s
            J[1, 0], J[1, 1], J[1, 2] = ay * ax * u + az * s, c + ay * ay * u, ay * az * u - ax * s
            J[2, 0], J[2, 1], J[2, 2] = az * ax * u - ay * s, az * ay * u + ax * s, c + az * az * u
            for i in range(3):
                for j in range(3):
                    R[i, j] = M[i, 0] * J[0, j] + M[i, 1] * J[1, j] + M[i, 2] * J[2, j]
        for i in range(3):
            pos[k, i] = p[i]
            twist[k, i], twist[k, 3 + i] = v[i], w[i]
            acc[k, i], acc[k, 3 + i] = a[i], al[i]
            for j in range(3):
                rot[k, i, j] = R[i, j]
    return pos, rot, twist, acc
