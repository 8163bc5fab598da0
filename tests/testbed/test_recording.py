"""The Recording value type of the data layer."""

from __future__ import annotations

import numpy as np
import pytest

from fosplan.core import TcpMotion, Trajectory
from fosplan.data import PackageObservation, Recording
from fosplan.errors import ShapeError, ValidationError
from fosplan.testbed import table_one


def make(n: int = 10, **kw: object) -> Recording:
    t = np.arange(n) / 240.0
    z = np.zeros((n, 3))
    tcp = TcpMotion(z, np.tile(np.eye(3), (n, 1, 1)), z, z, z, z)
    traj = Trajectory(np.array([0.0, 1.0]), np.zeros((2, 7)), np.zeros((2, 7)), np.zeros((2, 7)))
    obs = PackageObservation(table_one()["P8"], 1.48)
    args = {"t": t, "curvature": np.full((n, 4), 0.3), "tcp": tcp, "trajectory": traj,
            "dropped": False, "drop_time_s": None, "observation": obs, **kw}
    return Recording(**args)


def test_valid_recording() -> None:
    r = make(wrench=np.zeros((10, 6)), metadata={"seed": 1})
    assert r.n_frames == 10 and r.duration_s == pytest.approx(9 / 240)
    assert r.attached.all() and r.package.name == "P8"
    np.testing.assert_array_equal(r.initial_curvature, 0.3)
    with pytest.raises(TypeError):
        r.metadata["seed"] = 2  # type: ignore[index]
    with pytest.raises(ValueError, match="read-only"):
        r.curvature[0, 0] = 1.0


def test_drop_is_consistent() -> None:
    th = np.full((10, 4), 0.3)
    th[5:] = np.nan
    r = make(curvature=th, dropped=True, drop_time_s=5 / 240)
    assert r.attached.sum() == 5
    with pytest.raises(ValidationError, match="drop"):
        make(dropped=True, drop_time_s=None)
    with pytest.raises(ValidationError, match="drop"):
        make(dropped=False, drop_time_s=0.01)
    with pytest.raises(ValidationError, match="drop_time_s"):
        make(dropped=True, drop_time_s=5.0)


def test_shapes_and_rates_are_checked() -> None:
    with pytest.raises(ShapeError, match="curvature"):
        make(curvature=np.zeros((10, 3)))
    with pytest.raises(ValidationError, match="frame_rate_hz"):
        make(frame_rate_hz=100.0)
    with pytest.raises(ShapeError, match="wrench"):
        make(wrench=np.zeros((9, 6)))
    with pytest.raises(ValidationError, match="infinite"):
        make(curvature=np.full((10, 4), np.inf))
    with pytest.raises(ValidationError, match="point_cloud_frame"):
        PackageObservation(table_one()["P8"], 1.5, np.zeros((4, 3)), "world")
    with pytest.raises(ValidationError, match="mass_estimate_kg"):
        PackageObservation(table_one()["P8"], -1.0)


def test_measured_margin_is_optional_and_checked() -> None:
    import pickle

    from fosplan.data import VacuumDerating

    assert make().derating is None
    d = VacuumDerating(0.62, "bracketed")
    r = make(derating=d)
    assert r.derating is d
    assert pickle.loads(pickle.dumps(r)).derating == d
    with pytest.raises(ValidationError, match="derating must be a VacuumDerating or None, got "
                       "float"):
        make(derating=0.62)


def test_the_frame_rate_is_checked_against_the_median_step() -> None:
    # one late frame (a step 3x too long) does not move the median step: accepted; a
    # median step off by more than 1 % is refused, and the message names it
    t = np.arange(10) / 240.0
    t[6:] += 2 / 240.0
    make(t=t)
    with pytest.raises(ValidationError, match=r"median step 0\.00423729 s"):
        make(t=np.arange(10) / 236.0)   # 1.7 % off
    make(t=np.arange(10) / 239.0)  # 0.4 % off: within FRAME_RATE_TOL
