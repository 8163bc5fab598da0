"""The response pendulum of the margin model against the damped-oscillator step response."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fosplan.core import DEFAULT_EDGE_DIRECTIONS, TcpMotion
from fosplan.errors import ShapeError
from fosplan.models.swing_response import swing_overshoot

LEVEL = np.diag([1.0, -1.0, -1.0])  # TCP z down into the package (Rx(180°))


def motion(t: np.ndarray, acc: np.ndarray, rot: np.ndarray | None = None) -> TcpMotion:
    n = t.shape[0]
    r = np.repeat(LEVEL[None], n, axis=0) if rot is None else rot
    z = np.zeros((n, 3))
    return TcpMotion(z, r, z, z, acc, z)


def test_a_held_pose_or_a_steady_tilt_has_no_overshoot() -> None:
    t = np.linspace(0.0, 2.0, 401)
    still = swing_overshoot(t, motion(t, np.zeros((401, 3))), DEFAULT_EDGE_DIRECTIONS)
    np.testing.assert_allclose(still, 0.0, atol=1e-12)
    # a constant tilt of the tool about x: the pendulum starts at that equilibrium
    c, s = math.cos(0.5), math.sin(0.5)
    tilt = LEVEL @ np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    held = swing_overshoot(t, motion(t, np.zeros((401, 3)), np.repeat(tilt[None], 401, 0)),
                           DEFAULT_EDGE_DIRECTIONS)
    np.testing.assert_allclose(held, 0.0, atol=1e-12)


@pytest.mark.parametrize("zeta", [0.1, 0.3])
def test_step_acceleration_overshoots_as_a_damped_oscillator(zeta: float) -> None:
    # a step of 2 m/s^2 along base x at t = 0.1 s moves the equilibrium by
    # atan(2 / 9.81); the pendulum's first peak beyond it is exp(-πζ/√(1-ζ²)) of the
    # step (the classical second-order step response), opposite to the motion
    t = np.linspace(0.0, 3.0, 3001)
    acc = np.zeros((3001, 3))
    acc[t >= 0.1, 0] = 2.0
    over = swing_overshoot(t, motion(t, acc), DEFAULT_EDGE_DIRECTIONS, frequency_hz=2.0,
                           damping_ratio=zeta)
    step = math.atan(2.0 / 9.81)
    peak = math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2)) * step
    # accelerating along base +x (= tool +x) swings the content toward tool -x: edge 3
    edge3 = over[:, 2]
    assert edge3.max() == pytest.approx(peak, rel=0.03)   # step discretised at 1 ms
    # the first peak comes half a damped period after the step
    k = int(np.argmax(edge3))
    period = 1.0 / (2.0 * math.sqrt(1 - zeta**2))
    assert t[k] - 0.1 == pytest.approx(period / 2, abs=0.01)
    # opposite edges see opposite overshoots; the other axis none
    np.testing.assert_allclose(over[:, 0], -edge3, atol=1e-12)
    np.testing.assert_allclose(over[:, [1, 3]], 0.0, atol=1e-12)


def test_shapes_are_checked() -> None:
    t = np.linspace(0.0, 1.0, 11)
    with pytest.raises(ShapeError):
        swing_overshoot(t[:5], motion(t, np.zeros((11, 3))), DEFAULT_EDGE_DIRECTIONS)


@pytest.mark.parametrize("times", [
    np.arange(300) * 0.004,                                   # the planner's 4 ms grid
    np.arange(300) / 1200.0,                                  # the testbed's 1.2 kHz
    np.r_[0.0, 0.0, np.arange(1, 50) * 0.004, 0.2, 0.2, 0.2 + np.arange(1, 30)],  # repeats, 1 s
    np.cumsum(np.random.default_rng(3).uniform(0.001, 0.01, 300)),  # irregular
    np.array([0.0]),
])
def test_the_filter_reproduces_the_euler_loop(times: np.ndarray) -> None:
    from fosplan.models.swing_response import _integrate, _integrate_reference

    rng = np.random.default_rng(times.shape[0])
    eq = np.cumsum(rng.normal(0.0, 0.02, (times.shape[0], 2)), axis=0)
    fast = _integrate(times, eq, 2 * math.pi * 2.0, 0.1)
    np.testing.assert_allclose(fast, _integrate_reference(times, eq, 2 * math.pi * 2.0, 0.1),
                               rtol=0, atol=1e-9)
