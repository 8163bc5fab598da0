"""The swing pendulum against ground truth derived independently of its code."""

from __future__ import annotations

import numpy as np
import pytest

from fosplan.errors import ShapeError, ValidationError
from fosplan.testbed import (
    GRAVITY_M_S2,
    SwingParameters,
    ToolDrive,
    content_loads,
    simulate_swing,
    static_equilibrium,
    swing_energy,
)
from fosplan.testbed.pendulum import SwingConstants, swing_accelerations, swing_dynamics
from fosplan.testbed.swing import _hot_samples

G_WORLD = np.array([0.0, 0.0, -GRAVITY_M_S2])


def params(B: int = 1, *, rng: np.random.Generator | None = None, damping: float = 0.0,
           pivot_z: float = -0.015, inertia: tuple[float, float, float] = (0.005, 0.007, 0.011),
           k: tuple[float, float] = (0.45, 0.55), L: float = 0.065) -> SwingParameters:
    if rng is None:
        return SwingParameters(np.full(B, 1.5), np.tile([0.0, 0.0, pivot_z], (B, 1)),
                               np.full(B, L), np.tile(inertia, (B, 1)), np.tile(k, (B, 1)),
                               np.full((B, 2), damping), np.zeros(B, dtype=bool))
    return SwingParameters(rng.uniform(0.5, 2, B), rng.normal(0, 0.02, (B, 3)),
                           rng.uniform(0.03, 0.1, B), rng.uniform(0.001, 0.01, (B, 3)),
                           rng.uniform(0.1, 1.0, (B, 2)), rng.uniform(0.0, 0.1, (B, 2)),
                           np.zeros(B, dtype=bool))


def still_drive(B: int, seconds: float, gravity_tool: np.ndarray | None = None) -> ToolDrive:
    K = round(seconds * 240) + 1
    g = np.zeros((B, K, 3))
    g[...] = np.array([0.0, 0.0, GRAVITY_M_S2]) if gravity_tool is None else gravity_tool
    z = np.zeros_like(g)
    return ToolDrive(240.0, g, z, z, z)


# ----------------------------------------------------------------- an independent Lagrangian


def _rx(t):  # complex-step friendly rotations
    c, s = np.cos(t), np.sin(t)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=np.result_type(t, float))


def _ry(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], dtype=np.result_type(t, float))


def _rz(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=np.result_type(t, float))


def tool_pose(t):  # an arbitrary smooth motion of the tool
    p = np.array([0.3 * np.sin(1.3 * t), 0.2 * np.cos(0.7 * t), 0.1 * t * t])
    R = _rz(0.8 * t + 0.2 * np.sin(3 * t)) @ _ry(0.5 * np.sin(1.1 * t)) @ _rx(
        np.pi + 0.3 * np.cos(2 * t))
    return p, R


def tool_derivatives(t: float):
    h = 1e-20
    p, R = tool_pose(t)
    pc, Rc = tool_pose(t + 1j * h)
    pd, Rd = pc.imag / h, Rc.imag / h                       # complex step: exact
    hh = 1e-4

    def d1(tt: float):
        pc_, Rc_ = tool_pose(tt + 1j * h)
        return pc_.imag / h, Rc_.imag / h

    (pa, Ra), (pb, Rb) = d1(t + hh), d1(t - hh)
    pdd, Rdd = (pa - pb) / (2 * hh), (Ra - Rb) / (2 * hh)
    W = Rd @ R.T
    w = np.array([W[2, 1], W[0, 2], W[1, 0]])
    A = Rdd @ R.T
    A = (A - A.T) / 2
    alpha = np.array([A[2, 1], A[0, 2], A[1, 0]])
    return p, R, pd, Rd, pdd, w, alpha


def lagrangian(q, qd, t, P: SwingParameters):
    m, L = P.mass_kg[0], P.length_m[0]
    p0, inertia = P.pivot_m[0], np.diag(P.inertia_kgm2[0])
    h = 1e-20

    def rel(a, b):
        return _ry(a) @ _rx(-b)

    p, R, pd, Rd, *_ = tool_derivatives(t)
    Rr = rel(q[0], q[1])
    dRa = rel(q[0] + 1j * h, q[1]).imag / h
    dRb = rel(q[0], q[1] + 1j * h).imag / h
    r = p0 + L * Rr[:, 2]
    rd = L * (dRa[:, 2] * qd[0] + dRb[:, 2] * qd[1])
    xd = pd + Rd @ r + R @ rd
    Rc = R @ Rr
    Rcd = Rd @ Rr + R @ (dRa * qd[0] + dRb * qd[1])
    Om = Rc.T @ Rcd
    Om = np.array([Om[2, 1], Om[0, 2], Om[1, 0]])
    x = p + R @ r
    k = P.stiffness_nm_rad[0]
    return 0.5 * m * xd @ xd + 0.5 * Om @ inertia @ Om + m * G_WORLD @ x - 0.5 * (k * q**2).sum()


def lagrange_qdd(q: np.ndarray, qd: np.ndarray, t: float, P: SwingParameters) -> np.ndarray:
    """q̈ from the Euler-Lagrange equations by finite differences of the Lagrangian."""
    e = np.eye(2)

    def mom(q_, qd_, t_):  # exact for a quadratic in qd
        return np.array([(lagrangian(q_, qd_ + 1e-3 * e[i], t_, P)
                          - lagrangian(q_, qd_ - 1e-3 * e[i], t_, P)) / 2e-3 for i in range(2)])

    hq = 1e-6
    dLdq = np.array([(lagrangian(q + hq * e[i], qd, t, P) - lagrangian(q - hq * e[i], qd, t, P))
                     / (2 * hq) for i in range(2)])
    hp = 1e-5
    dpdq = np.column_stack([(mom(q + hp * e[i], qd, t) - mom(q - hp * e[i], qd, t)) / (2 * hp)
                            for i in range(2)])
    dpdt = (mom(q, qd, t + hp) - mom(q, qd, t - hp)) / (2 * hp)
    M = np.column_stack([(mom(q, qd + e[i], t) - mom(q, qd - e[i], t)) / 2 for i in range(2)])
    rhs = dLdq - dpdq @ qd - dpdt - P.damping_nms_rad[0] * qd
    return np.linalg.solve(M, rhs)


def test_equations_of_motion_match_an_independent_lagrangian() -> None:
    rng = np.random.default_rng(5)
    P = params(1, rng=rng)
    for _ in range(12):
        t = float(rng.uniform(0, 3))
        q, qd = rng.normal(0, 0.5, 2), rng.normal(0, 2.0, 2)
        _, R, _, _, pdd, w, alpha = tool_derivatives(t)
        drive = [*(R.T @ G_WORLD), *(R.T @ pdd), *(R.T @ w), *(R.T @ alpha)]
        d = [np.array([v]) for v in drive]
        state = (np.array([v]) for v in (*q, *qd))
        got = np.array(swing_dynamics(*state, d, SwingConstants(P))).ravel()
        want = lagrange_qdd(q, qd, t, P)
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5 * np.abs(want).max())


def test_fast_path_equals_the_reference_dynamics() -> None:
    rng = np.random.default_rng(3)
    B = 64
    P = params(B, rng=rng)
    state = [rng.normal(0, 0.6, B) for _ in range(4)]
    d12 = rng.normal(0, 4.0, (12, B))
    ref = swing_dynamics(*state, list(d12), SwingConstants(P))
    comp = [d12[3 * c : 3 * c + 3].T[:, None, :] for c in range(4)]
    hot = _hot_samples(ToolDrive(240.0, *comp), SwingConstants(P).p0)[0]
    fast = swing_accelerations(*state, hot, SwingConstants(P))
    np.testing.assert_allclose(fast[0], ref[0], rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(fast[1], ref[1], rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize(("method", "tol"), [("rk2", 2e-4), ("rk4", 1e-8)])
def test_free_swing_conserves_energy(method: str, tol: float) -> None:
    # Driving and damping off: E = ½ q̇ᵀMq̇ + ½ qᵀKq - m g·r is conserved. Tolerances:
    # the midpoint rule's energy error at 1.2 kHz over 10 s of swings up to 0.6 rad is
    # ~1e-5 (2e-4 allows 20x), RK4's ~1e-10 (docs/testbed.md, "Integration").
    rng = np.random.default_rng(11)
    B = 16
    P = params(B, rng=rng)
    P = SwingParameters(P.mass_kg, P.pivot_m, P.length_m, P.inertia_kgm2, P.stiffness_nm_rad,
                        np.zeros((B, 2)), P.locked)
    drive = still_drive(B, 10.0)
    init = np.column_stack([rng.normal(0, 0.4, (B, 2)), rng.normal(0, 1.0, (B, 2))])
    tr = simulate_swing(P, drive, initial=init, method=method)
    g = drive.gravity[:, 0]
    E = swing_energy(P, tr.angle, tr.rate, g)
    E_rest = swing_energy(P, np.zeros((B, 1, 2)), np.zeros((B, 1, 2)), g)[:, 0]
    scale = E[:, 0] - E_rest
    assert (np.abs(E - E[:, :1]).max(axis=1) / scale).max() < tol


def test_damping_dissipates_energy() -> None:
    P = params(1, damping=0.02)
    drive = still_drive(1, 4.0)
    tr = simulate_swing(P, drive, initial=np.array([[0.4, 0.0, 0.0, 0.0]]))
    E = swing_energy(P, tr.angle, tr.rate, drive.gravity[:, 0])[0]
    assert (np.diff(E) <= 1e-12).all() and E[-1] < E[0]


def test_small_swing_has_the_closed_form_frequency() -> None:
    P = params(1)
    m, L = 1.5, 0.065
    tr = simulate_swing(P, still_drive(1, 6.0), initial=np.array([[0.01, 0.0, 0.0, 0.0]]),
                        method="rk4")
    a = tr.angle[0, :, 0]
    crossings = np.flatnonzero(np.diff(np.sign(a)))
    f_sim = 1.0 / (2 * np.mean(np.diff(crossings)) * tr.dt_s)
    # swing towards x turns about body y: ω² = (k_x + m g L) / (m L² + I_y)
    f = np.sqrt((0.45 + m * GRAVITY_M_S2 * L) / (m * L**2 + 0.007)) / (2 * np.pi)
    assert f_sim == pytest.approx(f, rel=2e-3)   # zero crossings resolved to one step


def test_static_equilibrium_under_tilt_matches_its_closed_form() -> None:
    # pivot at the TCP: k ψ = m g L sin(α - ψ) for a tilt α about tool y
    P = params(4, pivot_z=0.0)
    alpha = np.array([0.1, 0.3, 0.6, 0.9])
    g = GRAVITY_M_S2 * np.column_stack([np.sin(alpha), np.zeros(4), np.cos(alpha)])
    psi = static_equilibrium(P, g)[:, 0]
    np.testing.assert_allclose(0.45 * psi, 1.5 * GRAVITY_M_S2 * 0.065 * np.sin(alpha - psi),
                               atol=1e-10)
    # and the integrator keeps it at rest
    tr = simulate_swing(P, still_drive(4, 1.0, g[:, None, :]))
    np.testing.assert_allclose(tr.angle[:, -1, 0], psi, atol=1e-9)


def test_constant_acceleration_gives_the_tilted_equilibrium() -> None:
    # a slack pendulum (k = 0) under a constant tool acceleration hangs along g - a
    P = params(1, k=(0.0, 0.0), pivot_z=0.0)
    acc = np.array([[3.0, 0.0, 0.0]])
    psi = static_equilibrium(P, np.array([[0.0, 0.0, GRAVITY_M_S2]]), acc)[0, 0]
    assert psi == pytest.approx(np.arctan2(-3.0, GRAVITY_M_S2), abs=1e-10)


def test_spinning_tool_gives_the_conical_pendulum() -> None:
    # Centripetal terms: a point mass on a slack rod, the tool spinning at ω about its z
    # axis (vertical), settles where cos ψ = g / (ω² L).
    L, om = 0.1, 15.0
    P = params(1, k=(0.0, 0.0), pivot_z=0.0, inertia=(1e-9, 1e-9, 1e-9), L=L, damping=0.03)
    K = 240 * 8 + 1
    g = np.tile([0.0, 0.0, GRAVITY_M_S2], (1, K, 1))
    w = np.tile([0.0, 0.0, om], (1, K, 1))
    z = np.zeros_like(g)
    tr = simulate_swing(P, ToolDrive(240.0, g, z, w, z), initial=np.array([[0.3, 0.0, 0.0, 0.0]]),
                        method="rk4")
    a, b = tr.angle[0, -1]
    cos_psi = np.cos(a) * np.cos(b)
    assert cos_psi == pytest.approx(GRAVITY_M_S2 / (om**2 * L), abs=2e-3)


def test_loads_match_newton_euler_on_the_simulated_motion() -> None:
    # Integrate under the analytic tool motion, rebuild the content's world position and
    # orientation, differentiate twice and compare m (g - ẍ) and the moment with the
    # loads the model reports (tool axes).
    P = params(1, damping=0.01)
    rate, T = 240.0, 2.0
    ts = np.arange(int(T * rate) + 1) / rate
    cols = [tool_derivatives(t) for t in ts]
    R = np.array([c[1] for c in cols])
    drive = ToolDrive.from_rotations(rate, R[None], np.array([c[4] for c in cols])[None],
                                     np.array([c[5] for c in cols])[None],
                                     np.array([c[6] for c in cols])[None], G_WORLD)
    tr = simulate_swing(P, drive, method="rk4", store_every=5)
    loads = content_loads(P, drive, tr)
    q = tr.angle[0]
    r = loads.com_m[0]
    x = np.array([c[0] for c in cols]) + np.einsum("kij,kj->ki", R, r)
    k = slice(2, -2)
    xdd = (x[4:] - 2 * x[2:-2] + x[:-4]) / (2 / rate) ** 2
    F_world = 1.5 * (G_WORLD - xdd)
    F_tool = np.einsum("kji,kj->ki", R[k], F_world)
    np.testing.assert_allclose(loads.force_n[0, k], F_tool, atol=0.02 * np.abs(F_tool).max())
    assert q.std() > 0.01  # the content did swing
    # moment: r × F minus the rate of the content's angular momentum about its centre
    Rc = np.einsum("kij,kjl->kil", R, np.array([_ry(a) @ _rx(-b) for a, b in q]))
    Rcd = (Rc[2:] - Rc[:-2]) * (rate / 2)
    Om = np.einsum("kji,kjl->kil", Rc[1:-1], Rcd)
    Om_b = np.column_stack([Om[:, 2, 1], Om[:, 0, 2], Om[:, 1, 0]])
    H = np.einsum("kij,kj->ki", Rc[1:-1], Om_b * P.inertia_kgm2[0])
    tau_w = (H[2:] - H[:-2]) * (rate / 2)                               # frames 2..-2
    tau_tool = np.einsum("kji,kj->ki", R[k], tau_w)
    M_tool = np.cross(r[k], F_tool) - tau_tool
    np.testing.assert_allclose(loads.moment_nm[0, k], M_tool, atol=0.03 * np.abs(M_tool).max())


def test_locked_contents_do_not_swing() -> None:
    P = params(2)
    P = SwingParameters(P.mass_kg, P.pivot_m, P.length_m, P.inertia_kgm2, P.stiffness_nm_rad,
                        P.damping_nms_rad, np.array([True, False]))
    g = np.array([GRAVITY_M_S2 * np.sin(0.5), 0.0, GRAVITY_M_S2 * np.cos(0.5)])
    tr = simulate_swing(P, still_drive(2, 1.0, g))
    np.testing.assert_array_equal(tr.angle[0], 0.0)
    assert abs(tr.angle[1, -1, 0]) > 0.1


def test_a_batch_equals_its_members() -> None:
    rng = np.random.default_rng(2)
    P = params(5, rng=rng)
    K = 241
    comp = [rng.normal(0, 1, (5, K, 3)) for _ in range(4)]
    comp[0] = comp[0] + [0.0, 0.0, GRAVITY_M_S2]
    whole = simulate_swing(P, ToolDrive(240.0, *comp))
    for i in (0, 3):
        Pi = SwingParameters(P.mass_kg[i:i + 1], P.pivot_m[i:i + 1], P.length_m[i:i + 1],
                             P.inertia_kgm2[i:i + 1], P.stiffness_nm_rad[i:i + 1],
                             P.damping_nms_rad[i:i + 1], P.locked[i:i + 1])
        one = simulate_swing(Pi, ToolDrive(240.0, *(c[i:i + 1] for c in comp)))
        np.testing.assert_allclose(one.angle[0], whole.angle[i], rtol=1e-10, atol=1e-12)


def test_invalid_inputs_raise() -> None:
    P = params(2)
    with pytest.raises(ShapeError, match="experiments"):
        simulate_swing(P, still_drive(3, 0.5))
    with pytest.raises(ValidationError, match="exceeds 1 ms"):
        simulate_swing(P, still_drive(2, 0.5), substeps=2)
    with pytest.raises(ValidationError, match="method"):
        simulate_swing(P, still_drive(2, 0.5), method="euler")
    with pytest.raises(ValidationError, match="length_m"):
        SwingParameters(np.ones(1), np.zeros((1, 3)), np.zeros(1), np.ones((1, 3)),
                        np.ones((1, 2)), np.ones((1, 2)), np.zeros(1, dtype=bool))
