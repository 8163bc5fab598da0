"""ROS 2 export: a plan written as a JointTrajectory bag reads back with the same samples."""

from __future__ import annotations

import numpy as np
import pytest

from fosplan.core import Trajectory
from fosplan.data.ros2 import (
    JOINT_NAME_SETS,
    goal_yaml,
    joint_names_of,
    read_trajectory_bag,
    write_trajectory_bag,
)
from fosplan.errors import FileFormatError, ValidationError

pytest.importorskip("rosbags")


def _trajectory(n: int = 301) -> Trajectory:
    # irregular times (not whole milliseconds) so nanosecond rounding is exercised
    t = np.cumsum(np.r_[0.0, np.random.default_rng(0).uniform(0.002, 0.009, n - 1)])
    q = np.sin(np.outer(t, np.arange(1, 8)) * 0.9)
    qd = 0.9 * np.arange(1, 8) * np.cos(np.outer(t, np.arange(1, 8)) * 0.9)
    qdd = -(0.9 * np.arange(1, 8)) ** 2 * q
    return Trajectory(t, q, qd, qdd)


@pytest.mark.parametrize("suffix", [".mcap", ".db3"])
def test_bag_round_trip_keeps_every_sample(tmp_path, suffix: str) -> None:
    traj = _trajectory()
    bag = write_trajectory_bag(traj, tmp_path / f"plan{suffix}", joint_names="lbr")
    assert (bag / "metadata.yaml").is_file()
    back, names = read_trajectory_bag(bag)
    assert names == JOINT_NAME_SETS["lbr"]
    # positions, velocities, accelerations travel as float64: bit-exact
    np.testing.assert_array_equal(back.q, traj.q)
    np.testing.assert_array_equal(back.qd, traj.qd)
    np.testing.assert_array_equal(back.qdd, traj.qdd)
    # time_from_start is whole nanoseconds: within half a nanosecond
    assert np.max(np.abs(back.t - traj.t)) <= 0.5e-9 + 1e-15


def test_existing_bag_needs_overwrite_and_bad_names_are_refused(tmp_path) -> None:
    traj = _trajectory(20)
    write_trajectory_bag(traj, tmp_path / "a.mcap")
    with pytest.raises(ValidationError, match="exists"):
        write_trajectory_bag(traj, tmp_path / "a.mcap")
    shorter = Trajectory(traj.t[:5], traj.q[:5], traj.qd[:5], traj.qdd[:5])
    write_trajectory_bag(shorter, tmp_path / "a.mcap", overwrite=True)
    assert read_trajectory_bag(tmp_path / "a.mcap")[0].t.shape == (5,)
    with pytest.raises(ValidationError, match=r"\.mcap or \.db3"):
        write_trajectory_bag(traj, tmp_path / "a.bag")
    with pytest.raises(ValidationError, match="7 distinct"):
        joint_names_of("a,b,c", 7)
    with pytest.raises(ValidationError, match="iiwa, lbr"):
        joint_names_of("ur5", 7)
    assert joint_names_of("j1,j2,j3,j4,j5,j6,j7", 7)[6] == "j7"
    with pytest.raises(FileFormatError):
        read_trajectory_bag(tmp_path / "missing.mcap")
    # no temporary folder is left beside the bag
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.mcap"]


def test_goal_yaml_holds_the_samples_exactly(tmp_path) -> None:
    yaml = pytest.importorskip("yaml")

    traj = _trajectory(12)
    goal = yaml.safe_load(goal_yaml(traj, "iiwa"))["trajectory"]
    assert goal["joint_names"] == list(JOINT_NAME_SETS["iiwa"])
    pts = goal["points"]
    assert len(pts) == 12
    np.testing.assert_array_equal(np.array([p["positions"] for p in pts]), traj.q)
    np.testing.assert_array_equal(np.array([p["accelerations"] for p in pts]), traj.qdd)
    t = np.array([p["time_from_start"]["sec"] + 1e-9 * p["time_from_start"]["nanosec"]
                  for p in pts])
    assert np.max(np.abs(t - (traj.t - traj.t[0]))) <= 0.5e-9 + 1e-15
