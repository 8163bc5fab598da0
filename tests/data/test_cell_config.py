"""``cell.toml``: the shipped cell is the built-in robot; a second cell changes what it says.

Ground truth: forward kinematics (a TCP further along flange z by d moves the TCP by
d times the flange z axis), unit conversion (deg -> rad), and the shipped defaults.
"""

from __future__ import annotations

import shutil
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from fosplan.core import GripperSpec
from fosplan.data.cell_config import MAX_CELL_CONFIG_BYTES, CellConfig, read_cell_config
from fosplan.errors import FileFormatError
from fosplan.robot import Robot

Q = np.deg2rad([10.0, 35.0, -5.0, -80.0, 15.0, 50.0, 20.0])


def test_the_shipped_cell_is_the_built_in_robot_and_gripper() -> None:
    cfg = read_cell_config(None)
    assert cfg.is_default and cfg.urdf is None and cfg.model is None and cfg.threshold is None
    robot, ref = cfg.build_robot(), Robot()
    for key in ("lower", "upper", "velocity", "acceleration"):
        np.testing.assert_array_equal(getattr(robot.limits, key), getattr(ref.limits, key))
    np.testing.assert_allclose(robot.limits.jerk, ref.limits.jerk, rtol=1e-12)
    assert robot.tcp_offset_m == ref.tcp_offset_m
    paper = GripperSpec.paper_cell()
    np.testing.assert_array_equal(cfg.gripper.cup_positions_m, paper.cup_positions_m)
    assert (cfg.gripper.cup_radius_m, cfg.gripper.vacuum_kpa, cfg.gripper.mass_kg) == (
        paper.cup_radius_m, paper.vacuum_kpa, paper.mass_kg)
    assert cfg.gripper.supply_pressure_kpa == pytest.approx(paper.supply_pressure_kpa)
    assert cfg.ros_joint_names(7) == tuple(f"iiwa_joint_{i}" for i in range(1, 8))


def _write(tmp_path: Path, text: str, name: str = "cell.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_a_second_cell_sets_tcp_limits_names_threshold_model_and_camera(tmp_path: Path) -> None:
    p = _write(tmp_path, """
name = "long-tool"
[robot]
tcp_offset_m = 0.16
joint_names = "lbr"
velocity_limits_deg_s = [90, 90, 90, 90, 90, 90, 90]
acceleration_limits_deg_s2 = [180.0, 180, 180, 180, 180, 180, 180]
[planning]
threshold = 1.1
model = "models/a"
[camera]
translation_m = [0.0, 0.05, -0.3]
quaternion_xyzw = [1.0, 0.0, 0.0, 0.0]
""")
    cfg = read_cell_config(p)
    robot = cfg.build_robot()
    np.testing.assert_allclose(robot.limits.velocity, np.deg2rad(90.0), rtol=1e-15)
    np.testing.assert_allclose(robot.limits.acceleration, np.deg2rad(180.0), rtol=1e-15)
    # jerk defaults to the acceleration reached in 0.1 s
    np.testing.assert_allclose(robot.limits.jerk, np.deg2rad(1800.0), rtol=1e-12)
    pos, rot = robot.tcp_pose(Q)
    pos0, _ = Robot().tcp_pose(Q)
    np.testing.assert_allclose(pos - pos0, 0.06 * rot[:, 2], atol=1e-12)
    assert cfg.ros_joint_names(7) == tuple(f"lbr_A{i}" for i in range(1, 8))
    assert cfg.threshold == 1.1 and cfg.model == tmp_path / "models" / "a"
    cam = cfg.camera_to_tcp
    assert cam is not None
    # a half turn about x: camera z (the optical axis) points along TCP -z
    np.testing.assert_allclose(cam.apply(np.array([[0.0, 0.0, 1.0]])), [[0.0, 0.05, -1.3]],
                               atol=1e-12)


def test_a_urdf_is_read_relative_to_the_cell_file(tmp_path: Path) -> None:
    src = resources.files("fosplan.robot").joinpath("iiwa7.urdf")
    (tmp_path / "robots").mkdir()
    with resources.as_file(src) as f:
        shutil.copy(f, tmp_path / "robots" / "arm.urdf")
    cfg = read_cell_config(_write(tmp_path, '[robot]\nurdf = "robots/arm.urdf"\n'))
    robot = cfg.build_robot()
    assert robot.urdf_source == str(tmp_path / "robots" / "arm.urdf")
    np.testing.assert_allclose(robot.tcp_pose(Q)[0], Robot().tcp_pose(Q)[0], atol=1e-15)
    bad = read_cell_config(_write(tmp_path, '[robot]\nurdf = "robots/arm.urdf"\n'
                                            'flange_frame = "tool0"\n', "bad.toml"))
    with pytest.raises(FileFormatError, match="no frame named 'tool0'.*iiwa_flange"):
        bad.build_robot()
    missing = read_cell_config(_write(tmp_path, '[robot]\nurdf = "nope.urdf"\n', "m.toml"))
    with pytest.raises(FileFormatError, match="nope.urdf"):
        missing.build_robot()


@pytest.mark.parametrize(("text", "needle"), [
    ("colour = 'red'\n", "colour"),
    ("[robot]\ntcp_offset_m = '0.1'\n", "tcp_offset_m"),
    ("[robot]\ntcp_offset_m = -0.1\n", "tcp_offset_m = -0.1 m"),
    ("[robot]\njoint_names = 'abb'\n", "joint_names = 'abb'"),
    ("[gripper]\nvacuum_kpa = 45000.0\n", "vacuum_kpa = 45000 kPa"),
    ("[planning]\nthreshold = 0.0\n", "threshold = 0 must be > 0"),
    ("[camera]\ntranslation_m = [0, 0, 300]\nquaternion_xyzw = [0, 0, 0, 1]\n", "translation"),
    ("[camera]\ntranslation_m = [0, 0, 0.3]\nquaternion_xyzw = [0, 0, 0, 2]\n", "quaternion"),
    ("version = 2\n", "version"),
    ("[robot\n", "not valid TOML"),
])
def test_bad_cell_files_are_refused_naming_the_key(tmp_path: Path, text: str,
                                                    needle: str) -> None:
    with pytest.raises(FileFormatError, match=None) as err:
        read_cell_config(_write(tmp_path, text))
    assert needle in str(err.value)


def test_a_cell_file_is_read_bounded(tmp_path: Path) -> None:
    big = _write(tmp_path, "# " + "x" * MAX_CELL_CONFIG_BYTES + "\n")
    with pytest.raises(FileFormatError):
        read_cell_config(big)
    with pytest.raises(FileFormatError):
        read_cell_config(tmp_path)
    assert isinstance(CellConfig.default(), CellConfig)


def test_the_embedded_model_rule_names_both_grippers(tmp_path: Path) -> None:
    from fosplan.errors import ValidationError

    read_cell_config(None).require_paper_gripper()  # the shipped cell passes
    cfg = read_cell_config(_write(tmp_path, "[gripper]\ncup_radius_m = 0.01\n"))
    assert not cfg.has_paper_gripper
    with pytest.raises(ValidationError, match=r"0\.01 m at 45 kPa.*0\.012 m at 45 kPa"):
        cfg.require_paper_gripper()
