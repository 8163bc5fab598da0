"""sample_profile: analytic motion, and the compiled sampler against the numpy path."""

from __future__ import annotations

import numpy as np
import pytest

import fosplan.planning.profile as profile_module
from fosplan.errors import ValidationError
from fosplan.planning import JointPath, PathProfile, joint_path, time_optimal
from fosplan.planning.profile import SmoothedProfile, sample_profile
from fosplan.robot import Robot

FIELDS = ("t", "s", "sd", "sdd", "q", "qd", "qdd")


def _line(delta: np.ndarray) -> JointPath:
    s = np.linspace(0.0, 1.0, 9)  # collinear knots: the spline is the line 0.1 + s delta
    return JointPath(s, 0.1 + s[:, None] * delta[None, :])


def _reference(monkeypatch: pytest.MonkeyPatch, *args, **kw):
    with monkeypatch.context() as m:
        m.setattr(profile_module, "_HAS_NUMBA", False)
        return sample_profile(*args, **kw)


@pytest.mark.parametrize("compiled", [True, False])
def test_a_line_under_a_triangle_law_moves_as_computed_by_hand(
        compiled: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    # sd 0 -> 2 -> 0 at s = 0, 0.5, 1 (sdd = +4 then -4 1/s^2, T = 1 s): at t = 0.25 s,
    # s = 2 t^2 = 0.125, sd = 4 t = 1; at t = 0.75 s, s = 1 - 2 (1 - t)^2 = 0.875, sd = 1
    monkeypatch.setattr(profile_module, "_HAS_NUMBA", compiled)
    delta = np.array([0.5, -1.0, 0.25, 2.0, -0.75, 1.5, -0.1])
    law = PathProfile(np.array([0.0, 0.5, 1.0]), np.array([0.0, 2.0, 0.0]))
    got = sample_profile(_line(delta), law, np.array([0.25, 0.75, 1.0]))
    np.testing.assert_allclose(got.s, [0.125, 0.875, 1.0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(got.sd, [1.0, 1.0, 0.0], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(got.sdd, [4.0, -4.0, -4.0])
    np.testing.assert_allclose(got.q, 0.1 + got.s[:, None] * delta, rtol=1e-14)
    np.testing.assert_allclose(got.qd, got.sd[:, None] * delta, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(got.qdd, got.sdd[:, None] * delta, rtol=1e-13, atol=1e-14)


@pytest.mark.parametrize("task", ["tau2", "tau4", "tau6"])
def test_the_compiled_sampler_is_the_numpy_sampler_bit_for_bit(
        task: str, monkeypatch: pytest.MonkeyPatch) -> None:
    robot = Robot()
    path = joint_path(robot, task).path
    base = time_optimal(path, robot.limits).profile
    rng = np.random.default_rng(5)
    grid = np.sort(np.concatenate([[0.0, 1.0], rng.uniform(0.0, 1.0, 30)]))
    rough = PathProfile(grid, np.concatenate([[0.0], rng.uniform(0.05, 2.0, 30), [0.0]]))
    laws = [base, rough, SmoothedProfile(base, 0.008), SmoothedProfile(rough, 0.05)]
    for law in laws:
        # every output period, the grid times themselves, times beyond both ends
        times = np.concatenate([np.arange(0.0, law.duration, 0.004), [law.duration],
                                getattr(law, "times", np.zeros(0)), [-0.1, law.duration + 1]])
        for side in ("right", "left"):
            fast = sample_profile(path, law, times, side=side)
            ref = _reference(monkeypatch, path, law, times, side=side)
            for name in FIELDS:
                assert np.array_equal(getattr(fast, name), getattr(ref, name)), (law, name)


def test_a_law_beyond_the_path_is_refused_as_before(monkeypatch: pytest.MonkeyPatch) -> None:
    law = PathProfile(np.array([0.0, 0.75, 1.5]), np.array([0.0, 1.0, 0.0]))
    for numba in (True, False):
        monkeypatch.setattr(profile_module, "_HAS_NUMBA", numba)
        for shape in (law, SmoothedProfile(law, 0.01)):
            with pytest.raises(ValidationError, match=r"s must lie in \[0, 1\]"):
                sample_profile(_line(np.ones(7)), shape, np.linspace(0.0, law.duration, 50))
