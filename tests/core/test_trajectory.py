"""Trajectory: validation, quintic resampling, exact CSV/JSON round trips."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from fosplan.core import JointLimits, Trajectory
from fosplan.errors import FileFormatError, JointLimitError, ShapeError, ValidationError


def _traj(n_t: int = 5, n: int = 7, fos: bool = False) -> Trajectory:
    t = np.linspace(0.0, 1.0, n_t)
    q = np.outer(t, np.arange(1, n + 1) * 0.1)
    return Trajectory(t, q, np.ones((n_t, n)) * 0.1, np.zeros((n_t, n)),
                      np.full((n_t, 4), 1.2) if fos else None)


finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False, width=64)


@st.composite
def trajectories(draw: st.DrawFn) -> Trajectory:
    n_t = draw(st.integers(2, 12))
    n = draw(st.integers(1, 7))
    steps = draw(arrays(np.float64, n_t - 1, elements=st.floats(1e-6, 10.0)))
    t0 = draw(st.floats(-10, 10))
    t = t0 + np.concatenate([[0.0], np.cumsum(steps)])
    # cumsum can round two neighbours to the same float for tiny steps; hypothesis
    # is told to discard those rather than test the validator here.
    if (np.diff(t) <= 0).any():
        from hypothesis import reject
        reject()
    q, qd, qdd = (draw(arrays(np.float64, (n_t, n), elements=finite)) for _ in range(3))
    fos = draw(st.none() | arrays(np.float64, (n_t, 4), elements=finite))
    return Trajectory(t, q, qd, qdd, fos)


@settings(max_examples=60, deadline=None)
@given(traj=trajectories(), ext=st.sampled_from([".csv", ".json"]))
def test_file_round_trip_is_exact(tmp_path_factory: pytest.TempPathFactory, traj: Trajectory,
                                  ext: str) -> None:
    path = tmp_path_factory.mktemp("rt") / f"traj{ext}"
    traj.write(path)
    back = Trajectory.read(path)
    for name in ("t", "q", "qd", "qdd"):
        np.testing.assert_array_equal(getattr(back, name), getattr(traj, name))
    if traj.fos is None:
        assert back.fos is None
    else:
        np.testing.assert_array_equal(back.fos, traj.fos)


def test_quintic_resampling_reproduces_a_quintic_exactly() -> None:
    # q(t) = sum c_k t^k (degree 5) on every interval: the Hermite interpolant through
    # exact (q, qd, qdd) samples is that polynomial, up to round-off.
    c = np.array([0.3, -1.0, 0.5, 2.0, -1.5, 0.4])
    p = np.polynomial.Polynomial(c)
    t = np.array([0.0, 0.13, 0.5, 0.61, 1.0])
    traj = Trajectory(t, p(t)[:, None], p.deriv(1)(t)[:, None], p.deriv(2)(t)[:, None])
    dense = traj.resample(0.001)
    assert dense.t[0] == 0.0 and dense.t[-1] == 1.0
    np.testing.assert_allclose(dense.q[:, 0], p(dense.t), atol=1e-12)
    np.testing.assert_allclose(dense.qd[:, 0], p.deriv(1)(dense.t), atol=1e-10)
    np.testing.assert_allclose(dense.qdd[:, 0], p.deriv(2)(dense.t), atol=1e-8)


def test_resample_at_knots_returns_knots() -> None:
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.05, 0.2, 8))
    q, qd, qdd = rng.normal(size=(3, 8, 7))
    traj = Trajectory(t, q, qd, qdd)
    pos, vel, acc = traj.sample(t)
    np.testing.assert_allclose(pos, q, atol=1e-12)
    np.testing.assert_allclose(vel, qd, atol=1e-10)
    np.testing.assert_allclose(acc, qdd, atol=1e-8)


def test_resample_arguments() -> None:
    traj = _traj()
    assert len(traj.resample(n=11)) == 11
    with pytest.raises(ValidationError, match="exactly one of dt"):
        traj.resample()
    with pytest.raises(ValidationError, match="dt = -0.1 s must be > 0 s"):
        traj.resample(-0.1)
    with pytest.raises(ValidationError, match=r"outside the trajectory \[0, 1\] s"):
        traj.sample(np.array([0.5, 1.5]))


@pytest.mark.parametrize(
    ("t", "message"),
    [
        ([0.0, 0.5, 0.5, 1.0], r"strictly increasing: t\[2\] = 0.5 s <= t\[1\] = 0.5 s"),
        ([0.0, 0.6, 0.5, 1.0], r"strictly increasing: t\[2\] = 0.5 s <= t\[1\] = 0.6 s"),
        ([0.0, np.nan, 0.5, 1.0], r"t\[1\] = nan s is not finite"),
    ],
)
def test_bad_timestamps(t: list[float], message: str) -> None:
    z = np.zeros((4, 7))
    with pytest.raises(ValidationError, match=message):
        Trajectory(np.array(t), z, z, z)


def test_bad_shapes_and_values() -> None:
    z = np.zeros((3, 7))
    t = np.array([0.0, 1.0, 2.0])
    with pytest.raises(ShapeError, match=r"qd has shape \(3, 6\), expected \(3, 7\)"):
        Trajectory(t, z, np.zeros((3, 6)), z)
    with pytest.raises(ShapeError, match="at least 2"):
        Trajectory(t[:1], z[:1], z[:1], z[:1])
    with pytest.raises(ShapeError, match=r"fos has shape \(3, 3\), expected \(3, 4\)"):
        Trajectory(t, z, z, z, np.ones((3, 3)))
    bad = z.copy()
    bad[1, 3] = np.inf
    with pytest.raises(ValidationError, match=r"qdd\[1, 3\] = inf rad/s\^2 is not finite"):
        Trajectory(t, z, z, bad)


def test_joint_limits_enforced_when_given() -> None:
    lim = JointLimits(-np.ones(7), np.ones(7), np.ones(7), np.ones(7))
    t = np.array([0.0, 1.0])
    q = np.zeros((2, 7))
    q[1, 6] = 1.2
    with pytest.raises(JointLimitError, match=r"joint 7 \(joint_7\) violates position limits"):
        Trajectory(t, q, np.zeros((2, 7)), np.zeros((2, 7)), limits=lim)
    with pytest.raises(ShapeError, match="limits describe 7"):
        Trajectory(t, np.zeros((2, 6)), np.zeros((2, 6)), np.zeros((2, 6)), limits=lim)


def test_malformed_files(tmp_path: Path) -> None:
    good = _traj(fos=True)
    p = tmp_path / "t.csv"
    good.to_csv(p)
    lines = p.read_text().splitlines()
    (tmp_path / "trunc.csv").write_text("\n".join([*lines[:-1], lines[-1][:20]]) + "\n")
    with pytest.raises(FileFormatError, match=r"trunc.csv: row 6 has .* fields, expected 26"):
        Trajectory.from_csv(tmp_path / "trunc.csv")
    (tmp_path / "empty.csv").write_text("")
    with pytest.raises(FileFormatError, match="empty.csv: empty file"):
        Trajectory.from_csv(tmp_path / "empty.csv")
    (tmp_path / "foreign.csv").write_text("a,b\n1,2\n")
    with pytest.raises(FileFormatError, match="not a fosplan trajectory header"):
        Trajectory.from_csv(tmp_path / "foreign.csv")
    (tmp_path / "unsorted.csv").write_text("\n".join([lines[0], lines[2], lines[1]]) + "\n")
    with pytest.raises(FileFormatError, match="unsorted.csv: t must be strictly increasing"):
        Trajectory.from_csv(tmp_path / "unsorted.csv")
    with pytest.raises(FileFormatError, match="cannot read"):
        Trajectory.from_csv(tmp_path / "missing.csv")
    d = good.to_dict()
    d["version"] = 99
    (tmp_path / "v99.json").write_text(json.dumps(d))
    with pytest.raises(FileFormatError, match="format version 99"):
        Trajectory.from_json(tmp_path / "v99.json")
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(FileFormatError, match="bad.json: cannot read trajectory JSON"):
        Trajectory.from_json(tmp_path / "bad.json")
    with pytest.raises(FileFormatError, match="unknown trajectory extension '.txt'"):
        Trajectory.read(tmp_path / "x.txt")


def test_failed_write_leaves_no_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    traj = _traj()
    target = tmp_path / "out.json"

    def boom(*args: object, **kwargs: object) -> None:
        raise RuntimeError("disk full")

    monkeypatch.setattr(json, "dump", boom)
    with pytest.raises(RuntimeError, match="disk full"):
        traj.to_json(target)
    assert list(tmp_path.iterdir()) == []


def test_tcp_motion_delegates_to_robot() -> None:
    calls = {}

    class FakeRobot:
        def tcp_motion(self, q, qd, qdd):
            calls["shape"] = (q.shape, qd.shape, qdd.shape)
            return "motion"

    assert _traj().tcp_motion(FakeRobot()) == "motion"
    assert calls["shape"] == ((5, 7), (5, 7), (5, 7))


@settings(max_examples=40, deadline=None)
@given(traj=trajectories(), order=st.sampled_from([0, 1, 2]),
       kernel=st.sampled_from(["numba", "numpy"]))
def test_extrema_are_those_of_the_interpolant(traj: Trajectory, order: int,
                                              kernel: str) -> None:
    # ground truth: the interpolant sampled 2001 times on every interval (the extremum
    # of a polynomial of degree <= 5 lies within 1e-6 of the interval of a sample there,
    # so the dense maximum is below the exact one by a relative ~1e-6 at most)
    lo, t_lo, hi, t_hi = traj.extrema_by_order((order,), kernel=kernel)[order]
    t = np.unique(np.concatenate([np.linspace(a, b, 2001)
                                  for a, b in zip(traj.t[:-1], traj.t[1:], strict=True)]))
    dense = traj.sample(t)[order]
    # the interpolant's coefficients carry the round-off of the sample values divided by
    # h^order (sample and the kernel sum them in their own order)
    h = np.diff(traj.t)[:, None]
    noise = ((np.abs(traj.q[1:]) + np.abs(traj.q[:-1]) + h * (np.abs(traj.qd[1:])
              + np.abs(traj.qd[:-1])) + h**2 * (np.abs(traj.qdd[1:])
              + np.abs(traj.qdd[:-1]))) / h**order).max(axis=0)
    scale = 1.0 + np.abs(dense).max(axis=0)
    assert (hi >= dense.max(axis=0) - 1e-9 * scale - 1e-13 * noise).all()
    assert (lo <= dense.min(axis=0) + 1e-9 * scale + 1e-13 * noise).all()
    # and not beyond them, but for the same round-off (on intervals of ~1 µs it is
    # larger than 1e-4 of the values: found by this test, h = 1e-6 s, order 2)
    assert (hi <= dense.max(axis=0) + 1e-4 * scale + 1e-13 * noise).all()
    assert (lo >= dense.min(axis=0) - 1e-4 * scale - 1e-13 * noise).all()
    # the values are attained at the times given
    cols = np.arange(traj.n_joints)
    np.testing.assert_allclose(traj.sample(t_hi)[order][cols, cols], hi, rtol=1e-9,
                               atol=1e-9 * scale.max() + 1e-13 * noise.max())
    np.testing.assert_allclose(traj.sample(t_lo)[order][cols, cols], lo, rtol=1e-9,
                               atol=1e-9 * scale.max() + 1e-13 * noise.max())


@pytest.mark.parametrize("kernel", ["numba", "numpy"])
def test_extrema_of_a_quintic_are_exact(kernel: str) -> None:
    # q(t) = t^3 (1 - t)^2 on [0, 1], one interval: velocity 3t^2 - 8t^3 + 5t^4 has its
    # interior maximum at t = (12 - sqrt(24)) / 20, the position its maximum at 3/5
    p = np.polynomial.Polynomial([0, 0, 0, 1, -2, 1])
    t = np.array([0.0, 1.0])
    traj = Trajectory(t, p(t)[:, None], p.deriv(1)(t)[:, None], p.deriv(2)(t)[:, None])
    found = traj.extrema_by_order(kernel=kernel)
    _, _, q_hi, t_q = found[0]
    assert t_q[0] == pytest.approx(0.6) and q_hi[0] == pytest.approx(p(0.6), rel=1e-12)
    _, _, v_hi, t_v = found[1]
    t_star = (12 - np.sqrt(24)) / 20
    assert t_v[0] == pytest.approx(t_star, rel=1e-9)
    assert v_hi[0] == pytest.approx(p.deriv(1)(t_star), rel=1e-12)
    with pytest.raises(ValidationError, match="order = 3 must be 0, 1 or 2"):
        traj.extrema(3)
    with pytest.raises(ValidationError, match="kernel = 'c' must be"):
        traj.extrema_by_order(kernel="c")


@settings(max_examples=40, deadline=None)
@given(traj=trajectories())
def test_compiled_extrema_equal_the_numpy_reference(traj: Trajectory) -> None:
    ref = traj.extrema_by_order(kernel="numpy")
    got = traj.extrema_by_order(kernel="numba")
    h = np.diff(traj.t)
    for order in (0, 1, 2):
        lo, t_lo, hi, t_hi = got[order]
        # both sum the interval's polynomial coefficients in their own order: round-off
        # of the sample values, divided by h^order for a derivative
        noise = (np.abs(traj.q[1:]) + np.abs(traj.q[:-1]) + h[:, None] * (
            np.abs(traj.qd[1:]) + np.abs(traj.qd[:-1])) + h[:, None] ** 2 * (
            np.abs(traj.qdd[1:]) + np.abs(traj.qdd[:-1]))) / h[:, None] ** order
        scale = 1.0 + np.abs(np.concatenate([ref[order][0], ref[order][2]])).max()
        atol = 1e-10 * scale + 1e-13 * noise.max()
        np.testing.assert_allclose(lo, ref[order][0], rtol=0, atol=atol)
        np.testing.assert_allclose(hi, ref[order][2], rtol=0, atol=atol)
        # where the extreme is reached more than once the two may name different times;
        # both are times at which the value is reached
        cols = np.arange(traj.n_joints)
        np.testing.assert_allclose(traj.sample(t_hi)[order][cols, cols], hi, rtol=0,
                                   atol=1e-9 * scale + 1e-13 * noise.max())
        np.testing.assert_allclose(traj.sample(t_lo)[order][cols, cols], lo, rtol=0,
                                   atol=1e-9 * scale + 1e-13 * noise.max())


def test_readers_cap_the_size_of_a_trajectory(tmp_path: Path,
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    import fosplan.core.trajectory as trajectory_module

    long = _traj(n_t=12)
    for ext in (".csv", ".json"):
        long.write(tmp_path / f"long{ext}")
        monkeypatch.setattr(trajectory_module, "MAX_TRAJECTORY_SAMPLES", 10)
        with pytest.raises(FileFormatError, match=r"(more than 10 samples|12 samples)"):
            Trajectory.read(tmp_path / f"long{ext}")
        monkeypatch.undo()
    slow = Trajectory(np.array([0.0, 601.0]), np.zeros((2, 7)), np.zeros((2, 7)),
                      np.zeros((2, 7)))
    for ext in (".csv", ".json"):
        slow.write(tmp_path / f"slow{ext}")
        with pytest.raises(FileFormatError, match=r"lasts t\[-1\] - t\[0\] = 601 s, more than "
                                                  r"the 600 s"):
            Trajectory.read(tmp_path / f"slow{ext}")
    monkeypatch.setattr(trajectory_module, "MAX_TRAJECTORY_FILE_BYTES", 100)
    with pytest.raises(FileFormatError, match="bytes, more than the 100 bytes"):
        Trajectory.read(tmp_path / "long.csv")


def test_unit_roots_of_degenerate_polynomials_stay_in_the_interval_quietly() -> None:
    # An infinite or subnormal polynomial (what a hostile or overflowing input gives the
    # numpy reference) has no meaningful roots: every candidate must still lie in
    # [0, 1], and numpy must not warn about the inf / nan on the way.
    import warnings

    from fosplan.core.trajectory import _unit_roots

    f = np.array([[1.0, -3.0, 2.0, np.inf, 1.0],      # an infinite coefficient
                  [1e-320, 0.0, 0.0, 0.0, 1e-320],     # subnormal: 1e-13 of it is 0
                  [-0.25, 0.0, 1.0, 0.0, 0.0]])        # (x - 1/2)(x + 1/2), leading 0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        roots = _unit_roots(f)
    # the eigenvalue solver may refuse the infinite row: then every row gets the fine
    # grid of candidates instead of its roots (65 points, 1/2 among them)
    assert roots.shape in ((3, 4), (3, 65))
    assert np.all((roots >= 0.0) & (roots <= 1.0))
    # the well-posed row keeps its root at 1/2
    assert np.min(np.abs(roots[2] - 0.5)) < 1e-9
