"""The compiled FOS chain (fosplan.models.fos_kernels) against its numpy reference.

The kernels repeat the reference's arithmetic operation for operation where rounding
matters (Euler angles, unwrapping, finite differences, interpolation); what may differ
is the order of a few sums (Model 2's terms, the GPR's dot products, the swing filter of
the reference against its loop), so results are compared to 1e-9 relative, with an
absolute floor of 1e-12 in the unit of the quantity for values that cross 0.
"""

from __future__ import annotations

import itertools
import math
import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fosplan.core import TcpMotion
from fosplan.errors import ValidationError
from fosplan.models import AmplitudeModel, FOSModel, fos_kernels
from fosplan.models import amplitude_inputs as ai
from fosplan.models.amplitude_inputs import control_features
from fosplan.models.predictor import FOSPredictor, PackageState
from fosplan.models.swing_response import _integrate, _integrate_reference
from fosplan.planning import min_jerk_move
from fosplan.robot import Robot

ROBOT = Robot()
Q0 = np.deg2rad([0, 30, 0, -90, 0, 60, 0])
RTOL, ATOL = 1e-9, 1e-12


def _close(got: np.ndarray, want: np.ndarray) -> None:
    np.testing.assert_allclose(got, want, rtol=RTOL, atol=ATOL)


def _motions() -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """(t, q, qd, qdd) of trajectories with the samplings the planner and tables use."""
    out = {}
    for name, dq, n in (("wide", [40, 20, 0, 20, 0, 30, 45], 200),
                        ("wrist", [5, -10, 30, 10, -40, 25, -170], 120),
                        ("short", [10, 5, 0, 5, 0, 5, 5], 7)):
        traj = min_jerk_move(Q0, Q0 + np.deg2rad(dq), ROBOT.limits)
        t = np.linspace(0.0, traj.duration, n)                   # not exactly uniform
        out[name] = (t, *traj.sample(t))
    traj = min_jerk_move(Q0, Q0 + np.deg2rad([30, 10, 0, 15, 0, 35, 20]), ROBOT.limits)
    t = np.arange(64) * 2.0**-7                                  # exactly uniform steps
    out["uniform"] = (t, *traj.sample(t))
    # the planner's refinements: 1-3 s at dt = 4 ms (250-750 samples)
    traj_long = min_jerk_move(Q0, Q0 + np.deg2rad([60, 25, 0, 30, 0, 40, 90]), ROBOT.limits,
                              duration=3.0)
    t = np.arange(750) * 0.004
    out["long"] = (t, *traj_long.sample(t))
    traj_one = min_jerk_move(Q0, Q0 + np.deg2rad([40, 20, 0, 20, 0, 30, 45]), ROBOT.limits,
                             duration=1.0)
    t = np.linspace(0.0, 1.0, 251)
    out["planner"] = (t, *traj_one.sample(t))
    rng = np.random.default_rng(3)
    t = np.sort(rng.uniform(0.0, traj.duration, 90))             # irregular
    out["irregular"] = (t, *traj.sample(t))
    out["two"] = (t[:2], *traj.sample(t[:2]))
    out["one"] = (np.zeros(1), Q0[None], np.zeros((1, 7)), np.zeros((1, 7)))
    return out


MOTIONS = _motions()


def _tcp(name: str) -> tuple[np.ndarray, TcpMotion]:
    t, q, qd, qdd = MOTIONS[name]
    return t, ROBOT.tcp_motion(q, qd, qdd)


# ----------------------------------------------------------------------- building blocks


def test_euler_angles_equal_scipy_on_random_rotations_and_quarter_turns() -> None:
    rng = np.random.default_rng(0)
    random = Rotation.random(500, rng=rng).as_matrix()
    quarter = np.array([Rotation.from_euler("xyz", a).as_matrix()
                        for a in itertools.product(np.arange(-4, 5) * np.pi / 2, repeat=3)])
    for mats in (random, quarter):
        got = np.empty((mats.shape[0], 3))
        singular = fos_kernels._euler_xyz(np.ascontiguousarray(mats), got)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            want = Rotation.from_matrix(mats).as_euler("xyz")
        # scipy warns exactly when the kernel counts a gimbal lock
        assert (singular > 0) == any("Gimbal" in str(w.message) for w in caught)
        np.testing.assert_array_equal(got, want)   # same operations: bit for bit


def test_unwrap_and_gradient_equal_numpy() -> None:
    rng = np.random.default_rng(1)
    p = np.cumsum(rng.uniform(-2.5, 2.5, size=(300, 3)), axis=0)
    p = (p + np.pi) % (2 * np.pi) - np.pi
    got = p.copy()
    fos_kernels._unwrap(got)
    np.testing.assert_array_equal(got, np.unwrap(p, axis=0))
    for t in (np.sort(rng.uniform(0, 3, 300)), np.arange(300) * 0.25, np.arange(2) * 0.5):
        f = rng.normal(size=(t.shape[0], 3))
        out = np.empty_like(f)
        fos_kernels._gradient(f, t, out)
        np.testing.assert_array_equal(out, np.gradient(f, t, axis=0))


@pytest.mark.parametrize("name", sorted(MOTIONS))
@pytest.mark.parametrize(("n", "step"), [(5, 0.02), (3, 0.1), (1, 0.05)])
def test_control_features_equal_the_numpy_reference(name: str, n: int, step: float) -> None:
    t, tcp = _tcp(name)
    want = ai._paper_control_reference(t, tcp, n, step)
    np.testing.assert_array_equal(control_features(t, tcp, n=n, step_s=step), want)


@pytest.mark.parametrize("name", ["long", "irregular", "two", "one"])
def test_control_features_by_column_are_the_transpose(name: str) -> None:
    t, tcp = _tcp(name)
    args = (t, tcp.position, tcp.rotation, tcp.linear_velocity, tcp.linear_acceleration,
            5, 0.02)
    rows, _ = fos_kernels.paper_control(*args)
    cols, _ = fos_kernels.paper_control(*args, True)
    np.testing.assert_array_equal(cols, rows.T)


def test_control_features_at_a_gimbal_lock_come_from_the_reference() -> None:
    # the TCP rotated by +90° about y: scipy's as_euler("xyz") warns and the kernel
    # hands the samples to it
    t = np.array([0.0, 0.1, 0.2])
    rot = np.repeat(Rotation.from_euler("y", 90, degrees=True).as_matrix()[None], 3, axis=0)
    z = np.zeros((3, 3))
    tcp = TcpMotion(z, rot, z, z, z, z)
    with pytest.warns(UserWarning, match="Gimbal"):
        want = ai._paper_control_reference(t, tcp, 5, 0.02)
    with pytest.warns(UserWarning, match="Gimbal"):
        got = control_features(t, tcp)
    np.testing.assert_array_equal(got, want)


def test_sine_and_cosine_equal_libm_to_an_ulp() -> None:
    # fdlibm's reduction and kernels: within 1 ulp of numpy's (libm's) sin and cos,
    # near the multiples of π/2 (where the reduction cancels) to 1e-16 absolute
    rng = np.random.default_rng(6)
    mult = np.arange(-40, 41)[:, None] * (np.pi / 2)
    x = np.concatenate([rng.uniform(-20, 20, 20000), rng.uniform(-1e5, 1e5, 20000),
                        (mult + rng.uniform(-1e-6, 1e-6, (81, 50))).ravel(),
                        mult.ravel(), [0.0, -0.0, 1e-300, fos_kernels._TRIG_MAX * 0.999]])
    for shift, want in ((0, np.sin(x)), (1, np.cos(x))):
        got = np.array([fos_kernels._sin_quadrant(v, shift) for v in x])
        np.testing.assert_allclose(got, want, rtol=2.3e-16, atol=1e-16)


def test_split_terms_regroup_every_term() -> None:
    # factors: X columns 0, 1 and U columns 2, 3, 4; terms of 3 factors, including the
    # constant, X only, U only, repeated factors and the same X part in another order
    f_col = np.array([0, 1, 2, 3, 4, 2])
    products = np.array([[0, 0, 0], [1, 0, 0], [3, 0, 0], [1, 3, 4], [3, 1, 0], [2, 1, 6],
                         [1, 2, 5], [3, 4, 5], [1, 1, 3], [2, 2, 0]])
    coef = np.linspace(-1.0, 2.0, products.shape[0])
    split = fos_kernels.split_terms(f_col, products, coef, 2)
    rng = np.random.default_rng(7)
    fac = np.concatenate([[1.0], rng.normal(size=f_col.shape[0])])
    want = float(np.sum(coef * np.prod(fac[products], axis=1)))
    is_x = np.concatenate([[False], f_col < 2])
    assert not is_x[split.u_part[split.u_part > 0]].any()
    assert is_x[split.x_part[split.x_part > 0]].all()
    got = sum(np.prod(fac[split.x_part[g]])
              * np.sum(split.coef[a:b] * np.prod(fac[split.u_part[a:b]], axis=1))
              for g, (a, b) in enumerate(zip(split.start[:-1], split.start[1:], strict=True)))
    assert split.start[-1] == products.shape[0]
    assert split.x_part.shape[0] == 5      # (), (1), (1, 1), (1, 2), (2, 2)
    assert got == pytest.approx(want, rel=1e-14)


@pytest.mark.parametrize("name", ["wide", "uniform", "irregular", "two"])
def test_swing_loop_equals_the_reference_loop_and_the_filter(name: str) -> None:
    t, tcp = _tcp(name)
    eq = fos_kernels.swing_equilibrium(tcp.rotation, tcp.linear_acceleration,
                                       np.array([0.0, 0.0, -9.80665]))
    w = 2 * math.pi * 2.0
    psi = fos_kernels.swing_psi(t, eq, w, 0.1, 0.002)
    np.testing.assert_array_equal(psi, _integrate_reference(t, eq, w, 0.1))
    # the reference's filter differs from its own loop by round-off (1e-9 rad tested)
    np.testing.assert_allclose(psi, _integrate(t, eq, w, 0.1), rtol=0, atol=1e-10)


# ---------------------------------------------------------------------- the whole chain


@pytest.fixture(scope="module")
def default() -> FOSPredictor:
    return FOSPredictor.default()


def _predictors(p: FOSPredictor) -> dict[str, FOSPredictor]:
    return {"margin": p,
            "paper-mean": p.with_options(fos_model="paper", conservative_z=None),
            "paper-lower": p.with_options(fos_model="paper", conservative_z=1.645)}


def _states() -> list[PackageState]:
    from fosplan.testbed import table_one

    specs = table_one()
    return [PackageState.from_spec(specs["P8"], [0.3, 0.1, 0.25, 0.12]),
            PackageState.from_spec(specs["P12"], [0.05, 0.4, -0.02, 0.2], mass_kg=2.1),
            PackageState.from_spec(specs["P3"], [0.0, 0.0, 0.0, 0.0])]


STATES = _states()


@pytest.fixture
def reference(monkeypatch: pytest.MonkeyPatch):
    """A context in which the predictor runs the numpy reference end to end."""

    class Reference:
        def __enter__(self) -> None:
            monkeypatch.setattr(FOSPredictor, "_chain", lambda self: None)
            monkeypatch.setattr(FOSModel, "_posterior", FOSModel._posterior_reference)
            monkeypatch.setattr(ai, "_paper_control", ai._paper_control_reference)

        def __exit__(self, *exc: object) -> None:
            monkeypatch.undo()

    return Reference()


def _assert_same(got, want) -> None:
    for field in ("fos", "mean", "features", "theta_static"):
        _close(getattr(got, field), getattr(want, field))
    np.testing.assert_array_equal(np.isnan(got.std), np.isnan(want.std))
    ok = ~np.isnan(want.std)
    _close(got.std[ok], want.std[ok])


@pytest.mark.parametrize("model", ["margin", "paper-mean", "paper-lower"])
@pytest.mark.parametrize("name", ["wide", "wrist", "uniform", "irregular", "two", "one",
                                  "long", "planner"])
def test_predictions_equal_the_numpy_reference(default, reference, model: str,
                                               name: str) -> None:
    p = _predictors(default)[model]
    assert p._chain() is not None     # the compiled chain applies to the shipped model
    t, q, qd, qdd = MOTIONS[name]
    for state in STATES:
        got = p.for_planning(state)(t, q, qd, qdd)
        full = p.predict_joint(state, t, q, qd, qdd, return_std=True)
        with reference:
            want = p.predict_joint(state, t, q, qd, qdd, return_std=True)
            want_plan = p.for_planning(state)(t, q, qd, qdd)
        _close(got, want_plan)
        _assert_same(full, want)


def test_reference_rotation_and_at_rest_equal_the_numpy_reference(default, reference) -> None:
    t, q, qd, qdd = MOTIONS["wrist"]
    _, ref = ROBOT.tcp_pose(q[-1])
    for p in _predictors(default).values():
        state = STATES[1]
        got = p.predict_joint(state, t, q, qd, qdd, reference_rotation=ref)
        rest = p.at_rest(state, q[40], q_reference=q[0])
        with reference:
            want = p.predict_joint(state, t, q, qd, qdd, reference_rotation=ref)
            want_rest = p.at_rest(state, q[40], q_reference=q[0])
        _assert_same(got, want)
        _close(rest, want_rest)


@pytest.mark.parametrize("threshold", [1e-3, 50.0])
def test_other_model_two_libraries_equal_the_numpy_reference(default, reference,
                                                            threshold: float) -> None:
    # degree 1 without harmonics (identity factors only); λ = 50 rad keeps no term
    rng = np.random.default_rng(5)
    x = np.column_stack([rng.uniform(1, 2, 300), rng.uniform(0, 0.3, 300),
                         rng.uniform(0.05, 0.1, 300)])
    u = rng.normal(size=(300, 95))
    amp = AmplitudeModel(threshold=threshold, alpha=1e-8, degree=1,
                         fourier_frequencies=0).fit(x, u, 0.03 + 0.1 * x[:, 1] + 0.01 * u[:, 6])
    p = FOSPredictor(default.static, amp, default.fos, conservative_z=1.0)
    assert p._chain() is not None
    t, q, qd, qdd = MOTIONS["wide"]
    got = p.predict_joint(STATES[1], t, q, qd, qdd)
    with reference:
        want = p.predict_joint(STATES[1], t, q, qd, qdd)
    _assert_same(got, want)


def test_predict_motion_equals_predict_joint(default) -> None:
    t, q, qd, qdd = MOTIONS["wide"]
    tcp = ROBOT.tcp_motion(q, qd, qdd)
    for p in _predictors(default).values():
        _assert_same(p.predict_motion(STATES[0], t, tcp),
                     p.predict_joint(STATES[0], t, q, qd, qdd))


def test_fast_path_raises_the_reference_errors(default) -> None:
    t, q, qd, qdd = MOTIONS["wide"]
    state = STATES[0]
    with pytest.raises(ValidationError, match="strictly increasing"):
        default.predict_joint(state, t[::-1].copy(), q, qd, qdd)
    short = PackageState(state.theta0, state.mass_kg, [0.09, 0.0, 0.09, 0.065],
                         state.edge_directions)
    with pytest.raises(ValidationError, match="l_j"):
        default.predict_joint(short, t, q, qd, qdd)
    skew = PackageState(state.theta0, state.mass_kg, state.edge_distances_m,
                        np.array([[1, 0, 0.1], [0, 1, 0], [-1, 0, 0], [0, -1, 0]]))
    with pytest.raises(ValidationError, match="edge_directions"):
        default.predict_joint(skew, t, q, qd, qdd)


def test_refitted_models_rebuild_the_compiled_constants(default, reference) -> None:
    t, q, qd, qdd = MOTIONS["wide"]
    p = default.with_options(fos_model="paper")
    before = p.predict_joint(STATES[0], t, q, qd, qdd)
    kappa = p.static.kappa_
    p.static.kappa_ = 0.5 * kappa       # a refit in place: the constants follow it
    try:
        after = p.predict_joint(STATES[0], t, q, qd, qdd)
        with reference:
            want = p.predict_joint(STATES[0], t, q, qd, qdd)
    finally:
        p.static.kappa_ = kappa
    _assert_same(after, want)
    assert not np.allclose(after.theta_static, before.theta_static)


# --------------------------------------------------------------------------- Model 3


@pytest.mark.parametrize("rq_alpha", [0.5, 1.0, 2.3])
def test_gpr_posterior_equals_the_numpy_reference(rq_alpha: float) -> None:
    rng = np.random.default_rng(4)
    x = np.column_stack([rng.uniform(0, 0.5, 120), rng.uniform(0, 0.2, 120),
                         rng.uniform(-20, 20, 120), rng.uniform(5, 25, 120)])
    gp = FOSModel(optimize=False, rq_alpha=rq_alpha).fit(x, 2 - (x[:, 2] / 20) ** 2)
    # 40000 queries: 50 blocks of 800 rows in the compiled std path, three of
    # 2^21 / 120 = 17476 rows in the reference's and in the compiled mean for α != 1/2
    z = rng.normal(size=(40000, 4)) * 1.5
    mean, std = gp._posterior(z, True)
    want_mean, want_std = gp._posterior_reference(z, True)
    _close(mean, want_mean)
    _close(std, want_std)
    _close(gp._posterior(z, False)[0], want_mean)
    _close(gp._posterior(z[:5], False)[0], mean[:5])
    assert gp._posterior(z[:5], False)[1] is None
    # queries so far out that two square roots of 1 + |z - x|^2 c2 would overflow in a
    # product (the compiled α = 1/2 row then divides one at a time)
    far = z[:50] * 1e146
    for got, want in zip(gp._posterior(far, True), gp._posterior_reference(far, True),
                         strict=True):
        _close(got, want)
    if rq_alpha == 0.5:
        # the mean does not depend on whether its std was asked for, bit for bit
        assert np.array_equal(gp._posterior(z, False)[0], mean)
        assert np.array_equal(gp._posterior(far, False)[0], gp._posterior(far, True)[0])


@pytest.mark.parametrize("n", [119, 120])
def test_gpr_mean_with_its_block_is_the_mean_alone(n: int) -> None:
    # the fused kernel of the std path against the mean-only kernel (bit for bit) and the
    # generic block kernel (to 2 ulp), for an odd and an even number of training points,
    # near queries (reciprocals paired) and far ones (one at a time)
    from fosplan.models.fos_kernels import rq_block, rq_mean, rq_mean_block

    rng = np.random.default_rng(n)
    x = rng.normal(size=(n, 4))
    c2 = 0.3
    cross = np.ascontiguousarray(x.T * (-2.0 * c2))
    xnorm = np.einsum("ij,ij->i", x, x) * c2
    weights = rng.normal(size=n) * 1e3
    z = np.concatenate([rng.normal(size=(300, 4)), rng.normal(size=(20, 4)) * 1e146])
    alone, fused, generic = np.empty(320), np.empty(320), np.empty(320)
    block, ref = np.empty((320, n)), np.empty((320, n))
    rq_mean(z, cross, xnorm, c2, weights, alone)
    rq_mean_block(z, cross, xnorm, c2, weights, block, fused)
    assert rq_block(z, cross, xnorm, c2, 0.5, 1.0, ref, weights, generic)
    assert np.array_equal(fused, alone)
    np.testing.assert_allclose(block, ref, rtol=4.5e-16, atol=0)
    np.testing.assert_allclose(fused, generic, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("name", ["wide", "long", "irregular", "two"])
def test_features_of_a_recorded_motion_equal_the_reference(name: str) -> None:
    # FOSPredictor.features (the tables' and the calibrations' path: a TCP motion as
    # recorded) takes the compiled chain; motion_features is the reference
    from fosplan.models.predictor import motion_features

    pred = FOSPredictor.default()
    t, tcp = _tcp(name)
    for state in _states():
        feats, ths = pred.features(state, t, tcp)
        ref_f, ref_t = motion_features(pred.static, pred.amplitude, state, t, tcp,
                                       n_waypoints=int(pred.n_waypoints), step_s=pred.step_s)
        _close(feats, ref_f)
        _close(ths, ref_t)
