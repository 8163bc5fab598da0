"""The content loads and the package-cup interface as compiled kernels, in numba.

After the swing of a batch is integrated, :func:`fosplan.testbed.loads.content_loads`
and :func:`fosplan.testbed.drop_test.drop_test` evaluate every run frame by frame: the
content's loads (Eq. W1), the curvature of its edges (Eq. C1-C3), its cup loads (Eq.
W2-W5, V2) and the demand/capacity ratios (Eq. V1, V3, V4). In numpy each of these is
a few dozen operations on (B, N, cups) arrays, several of them three-operand
``einsum`` calls; for the cell's batches the time goes to temporaries and call
overhead. The kernels here evaluate one frame of one run at a time in a compiled loop
instead. They are compiled on first use and cached on disk by numba, and release the
GIL (a campaign runs its chunks in threads).

The arithmetic is that of the numpy functions, term for term: the swing loads are
:func:`fosplan.testbed.pendulum.swing_dynamics` with the accelerations given, the sag
is the same linear interpolation as :func:`numpy.interp` on the table of
:func:`fosplan.testbed.sag.sag_angle`. Only the order of a few sums differs (``einsum``
and matrix products against loops over four edges and six cups), so the results agree
with the numpy reference to round-off (tested to 1e-12). The numpy path stays the
reference (``kernel="numpy"``) and is used when numba is not installed; this module
needs numba, so its callers import it only then.
"""

from __future__ import annotations

import logging
import math

import numba
import numpy as np

__all__ = ["content_loads_kernel", "interface_kernel"]

logger = logging.getLogger(__name__)


@numba.njit(cache=True, fastmath=False, nogil=True)
def _loads(angle, rate, accel, gravity, lin, omega, alpha, const, per_sample):  # pragma: no cover
    """Eq. W1 of every stored state: :func:`~fosplan.testbed.pendulum.swing_dynamics`."""
    n_b, n_n = angle.shape[0], angle.shape[1]
    last = gravity.shape[1] - 1
    com = np.empty((n_b, n_n, 3))
    rod = np.empty((n_b, n_n, 3))
    force = np.empty((n_b, n_n, 3))
    moment = np.empty((n_b, n_n, 3))
    d = np.empty(12)
    for j in range(n_b):
        m, L = const[0, j], const[1, j]
        px, py, pz = const[2, j], const[3, j], const[4, j]
        Ix, Iy, Iz = const[5, j], const[6, j], const[7, j]
        for n in range(n_n):
            k = n // per_sample
            frac = (n % per_sample) / per_sample
            if k >= last:
                frac = 0.0
            k0 = min(k, last)
            k1 = min(k + 1, last)
            for c in range(3):
                y0 = gravity[j, k0, c]
                d[c] = y0 + (gravity[j, k1, c] - y0) * frac
                y0 = lin[j, k0, c]
                d[3 + c] = y0 + (lin[j, k1, c] - y0) * frac
                y0 = omega[j, k0, c]
                d[6 + c] = y0 + (omega[j, k1, c] - y0) * frac
                y0 = alpha[j, k0, c]
                d[9 + c] = y0 + (alpha[j, k1, c] - y0) * frac
            gx, gy, gz, lx, ly, lz = d[0], d[1], d[2], d[3], d[4], d[5]
            wx, wy, wz, ex, ey, ez = d[6], d[7], d[8], d[9], d[10], d[11]
            a, b = angle[j, n, 0], angle[j, n, 1]
            ad, bd = rate[j, n, 0], rate[j, n, 1]
            add, bdd = accel[j, n, 0], accel[j, n, 1]
            sa, ca, sb, cb = math.sin(a), math.cos(a), math.sin(b), math.cos(b)
            ux, uy, uz = sa * cb, sb, ca * cb
            uax, uaz = ca * cb, -sa * cb
            ubx, uby, ubz = -sa * sb, cb, -ca * sb
            rx, ry, rz = px + L * ux, py + L * uy, pz + L * uz
            vx, vy, vz = L * (uax * ad + ubx * bd), L * (uby * bd), L * (uaz * ad + ubz * bd)
            ad2, bd2, abd = ad * ad, bd * bd, ad * bd
            jx = L * (-ux * (ad2 + bd2) - 2.0 * ca * sb * abd)
            jy = -L * sb * bd2
            jz = L * (-uz * (ad2 + bd2) + 2.0 * sa * sb * abd)
            cwx, cwy, cwz = wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx
            Ax = lx + (ey * rz - ez * ry) + (wy * cwz - wz * cwy) + 2.0 * (wy * vz - wz * vy) + jx
            Ay = ly + (ez * rx - ex * rz) + (wz * cwx - wx * cwz) + 2.0 * (wz * vx - wx * vz) + jy
            Az = lz + (ex * ry - ey * rx) + (wx * cwy - wy * cwx) + 2.0 * (wx * vy - wy * vx) + jz
            x1, z1 = wx * ca - wz * sa, wx * sa + wz * ca
            Wx, Wy, Wz = x1, wy * cb - z1 * sb, wy * sb + z1 * cb
            x1, z1 = ex * ca - ez * sa, ex * sa + ez * ca
            Ex, Ey, Ez = x1, ey * cb - z1 * sb, ey * sb + z1 * cb
            orx, ory, orz = -bd, ad * cb, ad * sb
            Ox, Oy, Oz = Wx + orx, Wy + ory, Wz + orz
            bx = Ex - (ory * Wz - orz * Wy)
            by = Ey - (orz * Wx - orx * Wz) - abd * sb
            bz = Ez - (orx * Wy - ory * Wx) + abd * cb
            IOx, IOy, IOz = Ix * Ox, Iy * Oy, Iz * Oz
            gyx, gyy, gyz = Oy * IOz - Oz * IOy, Oz * IOx - Ox * IOz, Ox * IOy - Oy * IOx
            Ax = Ax + L * (uax * add + ubx * bdd)
            Ay = Ay + L * (uby * bdd)
            Az = Az + L * (uaz * add + ubz * bdd)
            bx = bx - bdd
            by = by + cb * add
            bz = bz + sb * add
            tx, ty, tz = Ix * bx + gyx, Iy * by + gyy, Iz * bz + gyz
            y1, z1 = ty * cb + tz * sb, -ty * sb + tz * cb
            Tx, Ty, Tz = tx * ca + z1 * sa, y1, -tx * sa + z1 * ca
            Fx, Fy, Fz = m * (gx - Ax), m * (gy - Ay), m * (gz - Az)
            com[j, n, 0], com[j, n, 1], com[j, n, 2] = rx, ry, rz
            rod[j, n, 0], rod[j, n, 1], rod[j, n, 2] = ux, uy, uz
            force[j, n, 0], force[j, n, 1], force[j, n, 2] = Fx, Fy, Fz
            moment[j, n, 0] = ry * Fz - rz * Fy - Tx
            moment[j, n, 1] = rz * Fx - rx * Fz - Ty
            moment[j, n, 2] = rx * Fy - ry * Fx - Tz
    return com, rod, force, moment


@numba.njit(cache=True, fastmath=False)
def _interp(x, xp, fp, guess):  # pragma: no cover
    """:func:`numpy.interp` of one value inside ``[xp[0], xp[-1]]`` (its arithmetic).

    ``guess`` is a likely interval (the previous frame's); the interval found, the last
    ``j`` with ``xp[j] <= x``, is the same whatever the guess. Returns ``(value, j)``.
    """
    if math.isnan(x):
        return x, guess
    last = xp.size - 1
    j = guess
    if not (0 <= j < last and xp[j] <= x < xp[j + 1]):
        j = np.searchsorted(xp, x, side="right") - 1
    if j < 0:
        return fp[0], 0
    if j >= last:
        return fp[last], last - 1
    if xp[j] == x:
        return fp[j], j
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    out = slope * (x - xp[j]) + fp[j]
    if math.isnan(out):
        out = slope * (x - xp[j + 1]) + fp[j + 1]
        if math.isnan(out) and fp[j] == fp[j + 1]:
            out = fp[j]
    return out, j


@numba.njit(cache=True, fastmath=False, nogil=True)
def _interface(com, rod, force, moment, edge_const, dirs, unit, rows, per_cup, lip_share,
               seal, factors, cups, centroid, force_map, tilt_map, friction_arm, radius,
               nominal, mu, beta_grid, theta_grid):  # pragma: no cover
    """Eq. C1-C3, W2-W5, V1-V4 of every frame, at the runs' factors and at factors 1."""
    n_b, n_n = com.shape[0], com.shape[1]
    n_c = cups.shape[0]
    beta_max = beta_grid[beta_grid.size - 1]
    theta = np.empty((n_b, n_n, 4))
    wall_out = np.empty((n_b, n_n, 4))
    hinge_out = np.empty((n_b, n_n, 4))
    f_n = np.empty((n_b, n_n, n_c))
    opening = np.empty((n_b, n_n, n_c))
    eta = np.empty((n_b, n_n, n_c))
    tangential = np.empty((n_b, n_n))
    torsion = np.empty((n_b, n_n))
    ratio = np.empty((n_b, n_n, n_c))
    friction = np.empty((n_b, n_n))
    capacity = np.empty((n_b, n_n, n_c))
    demand = np.empty((n_b, n_n))
    nominal_demand = np.empty((n_b, n_n))
    share = np.empty(4)
    wall = np.empty(4)
    arm = np.empty((4, 2))
    log_cos = np.empty(4)
    peel = np.empty(4)
    guess = np.zeros(4, dtype=np.int64)
    for j in range(n_b):
        weight, cx, cy, cz = edge_const[j, 0], edge_const[j, 1], edge_const[j, 2], edge_const[j, 3]
        rigid = edge_const[j, 4] != 0.0
        for e in range(4):
            # Eq. W4: W_j enters at the outer lip points c_i + r v_j of edge j's row
            s0, s1 = 0.0, 0.0
            for c in range(n_c):
                s0 += per_cup[j, e, c] * cups[c, 0]
                s1 += per_cup[j, e, c] * cups[c, 1]
            arm[e, 0] = s0 + radius * dirs[j, e, 0]
            arm[e, 1] = s1 + radius * dirs[j, e, 1]
        for n in range(n_n):
            Fx, Fy, Fz = force[j, n, 0], force[j, n, 1], force[j, n, 2]
            fz = max(Fz, 0.0)
            lam = fz / weight                                                  # Eq. C1
            ox, oy, oz = com[j, n, 0] - cx, com[j, n, 1] - cy, com[j, n, 2] - cz
            ux, uy, uz = rod[j, n, 0], rod[j, n, 1], rod[j, n, 2]
            wall_sum, wall_mx, wall_my = 0.0, 0.0, 0.0
            for e in range(4):
                vx, vy, vz = dirs[j, e, 0], dirs[j, e, 1], dirs[j, e, 2]
                sh = 1.0 + 2.0 * (ox * vx + oy * vy + oz * vz) / edge_const[j, 5 + e]  # Eq. C2
                sh = min(max(sh, 0.0), 2.0)
                share[e] = sh
                beta = edge_const[j, 9 + e] * lam * sh
                beta = min(max(beta, 0.0), beta_max)
                sag, guess[e] = _interp(beta, beta_grid, theta_grid, guess[e])
                dot = ux * vx + uy * vy + uz * vz
                th = sag + math.asin(min(max(dot, -1.0), 1.0))                  # Eq. C3
                w = edge_const[j, 13 + e] * sh * fz                              # Eq. W3
                if rigid:
                    th = 0.0
                    w = 0.0
                theta[j, n, e] = th
                wall[e] = w
                wall_out[j, n, e] = w
                hg = edge_const[j, 17 + e] * max(th, 0.0)                        # Eq. W5
                hinge_out[j, n, e] = hg
                wall_sum += w
                wall_mx += w * arm[e, 1]
                wall_my -= w * arm[e, 0]
                peel[e] = w * radius + lip_share[j, e] * hg
                log_cos[e] = math.log(max(math.cos(min(max(th, 0.0), math.pi / 2)), 1e-12))
            # moment about the cup centroid
            Mx = moment[j, n, 0] - (centroid[1] * Fz - centroid[2] * Fy)
            My = moment[j, n, 1] - (centroid[2] * Fx - centroid[0] * Fz)
            Mz = moment[j, n, 2] - (centroid[0] * Fy - centroid[1] * Fx)
            r0, r1, r2 = Fz - wall_sum, Mx - wall_mx, My - wall_my              # Eq. W2
            t0 = r0 * tilt_map[0, 0] + r1 * tilt_map[0, 1] + r2 * tilt_map[0, 2]
            t1 = r0 * tilt_map[1, 0] + r1 * tilt_map[1, 1] + r2 * tilt_map[1, 2]
            tang = math.hypot(Fx, Fy)
            tors = abs(Mz)
            tangential[j, n] = tang
            torsion[j, n] = tors
            for c in range(n_c):
                fw, mx, my, le = 0.0, 0.0, 0.0, 0.0
                for e in range(4):
                    pc = per_cup[j, e, c]
                    if pc == 0.0:   # not in edge e's outer row: every term is 0
                        continue
                    fw += wall[e] * pc
                    mx += peel[e] * pc * unit[j, e, 0]
                    my += peel[e] * pc * unit[j, e, 1]
                    le += log_cos[e] * rows[j, e, c]
                fc = (r0 * force_map[c, 0] + r1 * force_map[c, 1] + r2 * force_map[c, 2]) + fw
                m_lip = math.hypot(t0 + mx, t1 + my)
                et = math.exp(le)                                                 # Eq. V2
                f_n[j, n, c] = fc
                eta[j, n, c] = et
                opening[j, n, c] = max(fc + 2.0 * m_lip / radius, 0.0)           # Eq. V3
            # Eq. V1, V3, V4 at the run's factors (which == 0) and at factors 1
            for which in range(2):
                normal_sum, normal_arm, worst = 0.0, 0.0, 0.0
                for c in range(n_c):
                    f = factors[j, c] if which == 0 else 1.0
                    V = nominal * (seal[j] * f) * eta[j, n, c]
                    rt = opening[j, n, c] / max(V, 1e-9)
                    normal = max(V - f_n[j, n, c], 0.0)
                    normal_sum += normal
                    normal_arm += normal * friction_arm[c]
                    worst = max(worst, rt)
                    if which == 0:
                        ratio[j, n, c] = rt
                        capacity[j, n, c] = V
                fr = tang / max(mu * normal_sum, 1e-9) + tors / max(mu * normal_arm, 1e-12)
                dm = max(worst, fr)
                if which == 0:
                    friction[j, n] = fr
                    demand[j, n] = dm
                else:
                    nominal_demand[j, n] = dm
    return (theta, wall_out, hinge_out, f_n, opening, eta, tangential, torsion, ratio,
            friction, capacity, demand, nominal_demand)


def content_loads_kernel(angle: np.ndarray, rate: np.ndarray, acceleration: np.ndarray,
                         gravity: np.ndarray, linear_acceleration: np.ndarray,
                         angular_velocity: np.ndarray, angular_acceleration: np.ndarray,
                         constants: np.ndarray, per_sample: int
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Content position, rod and wrench at every stored state (Eq. W1), compiled.

    Parameters
    ----------
    angle, rate, acceleration : ndarray, shape (B, N, 2)
        Swing states (rad, rad/s, rad/s^2).
    gravity, linear_acceleration, angular_velocity, angular_acceleration : ndarray, shape (B, K, 3)
        The tool drive in tool axes (m/s^2, m/s^2, rad/s, rad/s^2).
    constants : ndarray, shape (8, B)
        Mass (kg), pivot length (m), pivot x, y, z (m), inertia x, y, z (kg·m^2).
    per_sample : int
        Stored states per drive sample.

    Returns
    -------
    com, rod, force, moment : ndarray, shape (B, N, 3)
        m, unit, N and N·m, as :class:`~fosplan.testbed.loads.ContentLoads` holds them.
    """
    f = lambda a: np.ascontiguousarray(a, dtype=np.float64)  # noqa: E731
    return _loads(f(angle), f(rate), f(acceleration), f(gravity), f(linear_acceleration),
                  f(angular_velocity), f(angular_acceleration), f(constants), int(per_sample))


def interface_kernel(com: np.ndarray, rod: np.ndarray, force: np.ndarray, moment: np.ndarray,
                     edge_constants: np.ndarray, directions: np.ndarray, rows: np.ndarray,
                     per_cup: np.ndarray, lip_share: np.ndarray, seal: np.ndarray,
                     factors: np.ndarray, cups: np.ndarray, centroid: np.ndarray,
                     force_map: np.ndarray, tilt_map: np.ndarray, friction_arm: np.ndarray,
                     radius: float, nominal_n: float, friction_coefficient: float,
                     beta_grid: np.ndarray, theta_grid: np.ndarray) -> tuple[np.ndarray, ...]:
    """Edge curvature, cup loads and ratios of every frame (Eq. C1-C3, W2-W5, V1-V4).

    Parameters
    ----------
    com, rod, force, moment : ndarray, shape (B, N, 3)
        The content loads (:func:`content_loads_kernel`), tool axes.
    edge_constants : ndarray, shape (B, 21)
        Per run: weight m g (N), content centre (3, m), rigid (0 or 1), wall spacing (4, m),
        load number (4), hanging share (4), hinge stiffness (4, N·m/rad; 0 for rigid).
    directions : ndarray, shape (B, 4, 3)
        Edge directions v_j, TCP frame.
    rows, per_cup : ndarray, shape (B, 4, n_cups)
        Outer-row membership (0 or 1) and its normalised form (rows / row size).
    lip_share : ndarray, shape (B, 4)
        χ_j (:meth:`SuctionModel.lip_share`; 1 where the edges carry no hinge moment).
    seal : ndarray, shape (B,)
        Seal quality s.
    factors : ndarray, shape (B, n_cups)
        Capacity factors of the runs.
    cups : ndarray, shape (n_cups, 2)
        Cup centres relative to the centroid, m.
    centroid : ndarray, shape (3,)
        Cup centroid, m.
    force_map : ndarray, shape (n_cups, 3)
        ``f = G (Fz, Mx, My)`` of the rigid plate (Eq. W2).
    tilt_map : ndarray, shape (2, 3)
        Tilt moments of the cups from (Fz, Mx, My).
    friction_arm : ndarray, shape (n_cups,)
        Friction arm of each cup, m (Eq. V4).
    radius, nominal_n, friction_coefficient : float
        Lip radius (m), ΔP A of one cup (N), μ.
    beta_grid, theta_grid : ndarray
        The sag table of :func:`fosplan.testbed.sag.sag_angle`.

    Returns
    -------
    tuple of ndarray
        ``(theta, wall, hinge, cup_force, lip_opening, erosion, tangential, torsion,
        cup_ratio, friction_ratio, capacity, demand, nominal_demand)``: (B, N, 4) for
        the first three, (B, N, n_cups) for the cup arrays, (B, N) for the others.
    """
    f = lambda a: np.ascontiguousarray(a, dtype=np.float64)  # noqa: E731
    d = f(directions)
    # the lip direction of edge j as the numpy reference forms it: (r v_y, -r v_x) / r
    unit = np.stack([radius * d[..., 1], -radius * d[..., 0]], axis=-1) / radius
    return _interface(f(com), f(rod), f(force), f(moment), f(edge_constants), d, f(unit),
                      f(rows), f(per_cup), f(lip_share), f(seal), f(factors), f(cups),
                      f(centroid), f(force_map), f(tilt_map), f(friction_arm), float(radius),
                      float(nominal_n), float(friction_coefficient), f(beta_grid),
                      f(theta_grid))
