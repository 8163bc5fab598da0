"""``plan`` and ``execute`` at the command line: what they refuse, and their exit codes.

Exit codes: 0 done, 1 no safe plan (``plan``), 2 invalid input with a one-line message
naming the option or field, the value, the bound and the unit.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from fosplan.cli import app
from fosplan.core import Trajectory
from fosplan.robot import Robot

runner = CliRunner()
PKG = {"name": "box", "mass_kg": 1.4, "envelope_m": [0.34, 0.28], "content_m": [0.3, 0.24, 0.05],
       "edge_distances_m": 0.09}
Q0 = np.deg2rad([0.0, 30.0, 0.0, -90.0, 0.0, 60.0, 0.0])


@pytest.fixture(scope="module")
def pick(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("cli_motion")
    (root / "p.json").write_text(json.dumps(PKG))
    res = runner.invoke(app, ["pickup", "--package", str(root / "p.json"), "--seed", "1",
                              "--out", str(root / "pick")])
    assert res.exit_code == 0, res.output
    return root / "pick"


def _plan(pick: Path, out: Path, *extra: str) -> object:
    return runner.invoke(app, ["plan", "--observation", str(pick / "observation.json"),
                               "--path", "tau1", "--out", str(out), *extra])


def _one_line_error(res: object, *needles: str) -> None:
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), res.output
    for needle in needles:
        assert needle in lines[0], lines[0]
    assert "Traceback" not in res.output


# ------------------------------------------------------------------ execute


def test_execute_refuses_a_motion_the_robot_cannot_run(pick: Path, tmp_path: Path) -> None:
    # 2 rad on joint 1 in 1 ms, at rest at both samples: every sample is within the
    # limits, the motion between them needs 3750 rad/s
    q = np.tile(Q0, (2, 1))
    q[1, 0] += 2.0
    Trajectory(np.array([0.0, 0.001]), q, np.zeros_like(q), np.zeros_like(q)).write(
        tmp_path / "jump.csv")
    res = runner.invoke(app, ["execute", "--pickup", str(pick), "--trajectory",
                              str(tmp_path / "jump.csv"), "--json"])
    assert res.exit_code == 2
    assert "successes" not in res.stdout
    res = runner.invoke(app, ["execute", "--pickup", str(pick), "--trajectory",
                              str(tmp_path / "jump.csv")])
    _one_line_error(res, "joint 1 (iiwa_joint_1) qd disagrees", "2000 rad/s")


def test_execute_refuses_velocities_that_are_not_those_of_the_positions(
        pick: Path, tmp_path: Path) -> None:
    from fosplan.core.moves import joint_quintic

    move = joint_quintic(Q0, Q0 + np.deg2rad([30.0, 0, 0, 10.0, 0, 0, 0]), 1.5)
    res = runner.invoke(app, ["execute", "--pickup", str(pick), "--trajectory",
                              str(_written(move, tmp_path / "ok.csv")), "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["successes"] == 1
    # the same samples on a time axis stretched by 20 %, velocities left as they were
    stretched = Trajectory(1.2 * move.t, move.q, move.qd, move.qdd)
    res = runner.invoke(app, ["execute", "--pickup", str(pick), "--trajectory",
                              str(_written(stretched, tmp_path / "stretched.csv"))])
    _one_line_error(res, "qd disagrees with the motion between samples", "rad/s")


def test_execute_caps_the_trajectory_and_the_batch(pick: Path, tmp_path: Path) -> None:
    q = np.tile(Q0, (2, 1))
    z = np.zeros_like(q)
    long = _written(Trajectory(np.array([0.0, 700.0]), q, z, z), tmp_path / "long.json")
    res = runner.invoke(app, ["execute", "--pickup", str(pick), "--trajectory", str(long)])
    _one_line_error(res, "700 s", "600 s")
    slow = _written(Trajectory(np.array([0.0, 200.0]), q, z, z), tmp_path / "slow.json")
    res = runner.invoke(app, ["execute", "--pickup", str(pick), "--trajectory", str(slow)])
    _one_line_error(res, "lasts 200 s, longer than the 120 s")
    still = _written(Trajectory(np.array([0.0, 60.0]), q, z, z), tmp_path / "still.json")
    res = runner.invoke(app, ["execute", "--pickup", str(pick), "--trajectory", str(still),
                              "--repeats", "200"])
    _one_line_error(res, "MoCap frames", "2500000")


def _written(traj: Trajectory, path: Path) -> Path:
    traj.write(path)
    return path


# ------------------------------------------------------------------ plan


def test_plan_refuses_an_existing_out_file_unless_overwrite(pick: Path, tmp_path: Path) -> None:
    out = tmp_path / "t.csv"
    out.write_text("mine\n")
    res = _plan(pick, out, "--strategy", "fast")
    _one_line_error(res, f"--out {out} exists; pass --overwrite")
    assert out.read_text() == "mine\n"
    res = _plan(pick, out, "--strategy", "fast", "--overwrite", "--json")
    assert res.exit_code == 0, res.output
    assert len(Trajectory.read(out)) > 2


def test_plan_never_writes_over_its_observation(pick: Path) -> None:
    obs = pick / "observation.json"
    before = obs.read_bytes()
    # the observation is a .json file, so a trajectory could be written there
    for extra in ((), ("--overwrite",)):
        res = _plan(pick, obs, "--strategy", "fast", *extra)
        _one_line_error(res, "is the observation file")
    assert obs.read_bytes() == before


def test_a_threshold_below_one_needs_an_explicit_opt_in(pick: Path, tmp_path: Path) -> None:
    res = _plan(pick, tmp_path / "low.csv", "--threshold", "0.01")
    _one_line_error(res, "--threshold 0.01 is below 1", "--allow-threshold-below-one")
    assert not (tmp_path / "low.csv").exists()
    res = _plan(pick, tmp_path / "low.csv", "--threshold", "0.01", "--strategy", "fast",
                "--allow-threshold-below-one", "--json")
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["threshold"] == 0.01


def test_plan_json_names_the_edge_1_to_4(pick: Path, tmp_path: Path) -> None:
    res = _plan(pick, tmp_path / "fast.csv", "--strategy", "fast", "--json")
    assert res.exit_code == 0, res.output
    info = json.loads(res.stdout)
    F = Trajectory.read(tmp_path / "fast.csv").fos
    k, j = np.unravel_index(int(np.argmin(F)), F.shape)
    assert info["min_fos_edge"] == j + 1
    assert info["min_fos"] == F[k, j]


def test_no_safe_plan_is_exit_code_1_with_the_reason(pick: Path, tmp_path: Path) -> None:
    res = _plan(pick, tmp_path / "none.csv", "--threshold", "50")
    assert res.exit_code == 1
    assert res.stdout == "" and res.stderr.startswith("infeasible: ")
    assert "50" in res.stderr and not (tmp_path / "none.csv").exists()
    res = _plan(pick, tmp_path / "none.csv", "--threshold", "50", "--json")
    assert res.exit_code == 1
    info = json.loads(res.stdout)
    assert info["status"] == "infeasible" and info["reason"] and "out" not in info


def test_a_planned_trajectory_executes(pick: Path, tmp_path: Path) -> None:
    res = _plan(pick, tmp_path / "opt.json")
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["execute", "--pickup", str(pick), "--trajectory",
                              str(tmp_path / "opt.json"), "--repeats", "2", "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["successes"] + out["drops"] == 2
    # the planner kept its executed motion within the robot's limits (0.1 %)
    from fosplan.robot.executable import check_executable

    traj = Trajectory.read(tmp_path / "opt.json")
    assert check_executable(traj, Robot().limits, tolerance=1e-3).executable


def test_plan_exports_a_ros2_bag_and_a_goal(pick: Path, tmp_path: Path) -> None:
    from fosplan.data.ros2 import read_trajectory_bag

    res = _plan(pick, tmp_path / "opt.json")
    assert res.exit_code == 0, res.output
    ref = Trajectory.read(tmp_path / "opt.json")
    res = _plan(pick, tmp_path / "opt.mcap", "--joint-names", "lbr")
    assert res.exit_code == 0, res.output
    back, names = read_trajectory_bag(tmp_path / "opt.mcap")
    assert names[0] == "lbr_A1"
    np.testing.assert_allclose(back.q, ref.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(back.t, ref.t - ref.t[0], rtol=0, atol=1e-9)
    res = _plan(pick, tmp_path / "opt.mcap")
    assert res.exit_code == 2 and "--overwrite" in res.output
    assert _plan(pick, tmp_path / "goal.yaml").exit_code == 0
    assert "joint_names: [iiwa_joint_1" in (tmp_path / "goal.yaml").read_text()
    res = _plan(pick, tmp_path / "x.mcap", "--joint-names", "a,b")
    assert res.exit_code == 2 and "joint names" in res.output
    assert not (tmp_path / "x.mcap").exists()


# ------------------------------------------------------------------ a second cell, jerk limit

SECOND_CELL = """
name = "long-tool"
[robot]
tcp_offset_m = 0.16
joint_names = "lbr"
velocity_limits_deg_s = [85.0, 85.0, 100.0, 75.0, 130.0, 135.0, 135.0]
acceleration_limits_deg_s2 = [300.0, 300.0, 350.0, 300.0, 450.0, 500.0, 500.0]
jerk_limits_deg_s3 = [2000.0, 2000.0, 2500.0, 2000.0, 3000.0, 3500.0, 3500.0]
"""


def test_a_second_cell_plans_jerk_limited_and_executes(pick: Path, tmp_path: Path) -> None:
    from fosplan.data.cell_config import read_cell_config
    from fosplan.data.ros2 import read_trajectory_bag

    cell = tmp_path / "cell.toml"
    cell.write_text(SECOND_CELL)
    robot = read_cell_config(cell).build_robot()
    res = _plan(pick, tmp_path / "j.mcap", "--config", str(cell), "--jerk-limit", "--json")
    assert res.exit_code == 0, res.output
    info = json.loads(res.stdout)
    jl = info["jerk_limit"]
    assert info["cell"] == "long-tool" and jl["status"] == "ok"
    assert jl["duration_s"] == pytest.approx(info["duration_s"])
    assert jl["added_s"] > 0 and jl["min_fos"] >= info["threshold"]
    np.testing.assert_allclose(jl["jerk_limits_rad_s3"], robot.limits.jerk)
    back, names = read_trajectory_bag(tmp_path / "j.mcap")
    assert names == tuple(f"lbr_A{i}" for i in range(1, 8))
    assert back.duration == pytest.approx(info["duration_s"], abs=1e-8)
    robot.limits.check(back.q, back.qd, back.qdd)  # the second cell's limits
    res = _plan(pick, tmp_path / "j.json", "--config", str(cell), "--jerk-limit")
    assert res.exit_code == 0, res.output
    # the same plan as a file (times not rounded to the bag's nanoseconds): the mean jerk
    # over every sample interval is within the second cell's jerk limits
    traj = Trajectory.read(tmp_path / "j.json")
    mean_jerk = np.abs(np.diff(traj.qdd, axis=0) / np.diff(traj.t)[:, None])
    assert (mean_jerk <= robot.limits.jerk * (1 + 1e-6)).all()
    res = runner.invoke(app, ["execute", "--pickup", str(pick), "--trajectory",
                              str(tmp_path / "j.json"), "--config", str(cell), "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["duration_s"] == pytest.approx(info["duration_s"], abs=1e-6)


def test_the_embedded_model_is_refused_for_another_gripper(pick: Path, tmp_path: Path) -> None:
    cell = tmp_path / "cell.toml"
    cell.write_text("[gripper]\nvacuum_kpa = 60.0\n")
    res = _plan(pick, tmp_path / "g.json", "--config", str(cell))
    _one_line_error(res, "cell 'cell'", "60 kPa", "45 kPa", "--model")
    assert not (tmp_path / "g.json").exists()


def test_closed_choices_mirror_the_library() -> None:
    from fosplan.cli.common import DECISIONS, Campaign, Decision, FosModel, Prior, Strategy
    from fosplan.models.predictor import FOS_MODELS
    from fosplan.planning import STRATEGIES
    from fosplan.testbed import CELL_PRIORS
    from fosplan.testbed.campaign import CAMPAIGNS

    for enum_type, values in ((Strategy, STRATEGIES), (Decision, DECISIONS),
                              (FosModel, FOS_MODELS), (Prior, CELL_PRIORS),
                              (Campaign, CAMPAIGNS)):
        assert sorted(e.value for e in enum_type) == sorted(values)
    res = runner.invoke(app, ["plan", "--help"])
    assert "optimized" in res.output and "lower-bound" in res.output


def test_plan_json_lists_the_warnings_it_was_planned_despite(pick: Path,
                                                            tmp_path: Path) -> None:
    import shutil

    doc = json.loads((pick / "observation.json").read_text())
    shutil.copy(pick / doc["point_cloud"], tmp_path / doc["point_cloud"])
    (tmp_path / "ok.json").write_text(json.dumps(doc))
    res = runner.invoke(app, ["plan", "--observation", str(tmp_path / "ok.json"), "--path",
                              "tau1", "--out", str(tmp_path / "a.csv"), "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["warnings"] == []
    # a mass estimate 1.5 times the label: the plan sizes the loads on the estimate, says
    # so in its JSON, and the paper's Model 3 takes its lower bound (2.1 kg is above every
    # training package's estimate)
    doc["mass_estimate_kg"] = 1.5 * PKG["mass_kg"]
    (tmp_path / "heavy.json").write_text(json.dumps(doc))
    res = runner.invoke(app, ["plan", "--observation", str(tmp_path / "heavy.json"), "--path",
                              "tau1", "--out", str(tmp_path / "b.csv"), "--json",
                              "--fos-model", "paper"])
    assert res.exit_code in (0, 1), res.output
    got = json.loads(res.stdout)["warnings"]
    assert len(got) == 2 and "differ by a factor 1.48 (both plus 0.05 kg)" in got[0]
    assert got[1].startswith("decided on Model 3's lower bound (mean - 1.645 std)")
    assert got[1] in json.loads(res.stdout)["reason"]


def test_plan_refuses_a_package_unlike_every_training_package_unless_allowed(
        pick: Path, tmp_path: Path) -> None:
    import shutil

    from fosplan.models.predictor import FOSPredictor

    top = FOSPredictor.default().package_range.content_height_m[1]
    doc = json.loads((pick / "observation.json").read_text())
    shutil.copy(pick / doc["point_cloud"], tmp_path / doc["point_cloud"])
    doc["package"]["content_m"][2] = top + 0.3
    (tmp_path / "tall.json").write_text(json.dumps(doc))
    args = ["plan", "--observation", str(tmp_path / "tall.json"), "--path", "tau1", "--json"]
    res = runner.invoke(app, [*args, "--out", str(tmp_path / "a.csv")])
    assert res.exit_code == 1, res.output
    info = json.loads(res.stdout)
    assert info["status"] == "infeasible" and "refused: the content height" in info["reason"]
    assert "--allow-outside-training" in info["reason"]
    assert not (tmp_path / "a.csv").exists()
    res = runner.invoke(app, [*args, "--out", str(tmp_path / "b.csv"),
                              "--allow-outside-training"])
    assert res.exit_code == 0, res.output
    (warning,) = json.loads(res.stdout)["warnings"]
    assert warning.startswith("planned outside the training packages: the content height")
    assert (tmp_path / "b.csv").exists()
