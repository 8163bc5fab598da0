"""Package files, pickup folders and the pickup / execute commands."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from fosplan.cli import app
from fosplan.core import Trajectory
from fosplan.errors import FileFormatError, ValidationError
from fosplan.planning import min_jerk_move
from fosplan.robot import Robot
from fosplan.testbed import VirtualCell
from fosplan.testbed.files import (
    INSTANCE_FILE,
    OBSERVATION_FILE,
    read_package_file,
    read_pickup,
    write_pickup,
)

runner = CliRunner()
PKG = {"name": "box", "mass_kg": 1.4, "envelope_m": [0.34, 0.28], "content_m": [0.3, 0.24, 0.05],
       "edge_distances_m": 0.09}


def test_package_file_with_pinned_hidden_parameters(tmp_path: Path) -> None:
    doc = dict(PKG, testbed={"bending_rigidity_nm": 0.05, "tightness": 0.5,
                             "damping_ratio": 0.3, "seal_quality": 0.9})
    (tmp_path / "p.json").write_text(json.dumps(doc))
    spec, hidden = read_package_file(tmp_path / "p.json")
    assert spec.edge_distances_m.tolist() == [0.09] * 4 and hidden.seal_quality == 0.9
    cell = VirtualCell()
    a, b = cell.pickup(spec, 1, hidden=hidden), cell.pickup(spec, 2, hidden=hidden)
    np.testing.assert_allclose(a.instance.sag0_rad, b.instance.sag0_rad)  # pinned packing
    write_pickup(tmp_path / "pick", a, seed=1)
    back = read_pickup(tmp_path / "pick", cell)
    np.testing.assert_allclose(back.instance.sag0_rad, a.instance.sag0_rad)
    assert back.mass_estimate_kg == a.mass_estimate_kg


def test_pickup_and_execute_commands(tmp_path: Path) -> None:
    (tmp_path / "p.json").write_text(json.dumps(PKG))
    res = runner.invoke(app, ["pickup", "--package", str(tmp_path / "p.json"), "--seed", "4",
                              "--out", str(tmp_path / "pick"), "--json"])
    assert res.exit_code == 0, res.output
    info = json.loads(res.stdout)
    assert info["package"] == "box" and (tmp_path / "pick" / "cloud.ply").is_file()
    observation = json.loads((tmp_path / "pick" / "observation.json").read_text())
    assert "hidden" not in json.dumps(observation)   # the instance stays in its own file
    robot = Robot()
    q0 = np.deg2rad([0, 30, 0, -90, 0, 60, 0])
    traj = min_jerk_move(q0, q0 + np.deg2rad([30, 0, 0, 10, 0, 0, 0]), robot.limits, scale=0.3)
    traj.write(tmp_path / "t.csv")
    res = runner.invoke(app, ["execute", "--pickup", str(tmp_path / "pick"), "--trajectory",
                              str(tmp_path / "t.csv"), "--repeats", "3", "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["successes"] + out["drops"] == 3 and len(out["drop_times_s"]) == out["drops"]
    # a gentle move at 30 % of the limits holds a 1.4 kg box
    assert out["successes"] == 3
    assert Trajectory.read(tmp_path / "t.csv").duration == traj.duration


def test_command_errors(tmp_path: Path) -> None:
    res = runner.invoke(app, ["pickup", "--package", str(tmp_path / "none.json"), "--out",
                              str(tmp_path / "x")])
    assert res.exit_code == 2 and "none.json" in res.output
    (tmp_path / "bad.json").write_text(json.dumps(dict(PKG, mass_kg=-2)))
    res = runner.invoke(app, ["pickup", "--package", str(tmp_path / "bad.json"), "--out",
                              str(tmp_path / "x")])
    assert res.exit_code == 2 and "mass_kg" in res.output and not (tmp_path / "x").exists()
    res = runner.invoke(app, ["execute", "--pickup", str(tmp_path / "x"), "--trajectory",
                              str(tmp_path / "t.csv")])
    assert res.exit_code == 2 and "not found" in res.output


def test_plan_command_with_the_embedded_model(tmp_path: Path) -> None:
    (tmp_path / "p.json").write_text(json.dumps(PKG))
    res = runner.invoke(app, ["pickup", "--package", str(tmp_path / "p.json"), "--seed", "1",
                              "--out", str(tmp_path / "pick")])
    assert res.exit_code == 0, res.output
    obs = str(tmp_path / "pick" / "observation.json")
    res = runner.invoke(app, ["plan", "--observation", obs, "--path", "tau1", "--out",
                              str(tmp_path / "fast.csv"), "--strategy", "fast", "--json"])
    assert res.exit_code == 0, res.output
    info = json.loads(res.stdout)
    assert set(info) >= {"status", "reason", "duration_s", "min_fos", "planning_time_s"}
    traj = Trajectory.read(tmp_path / "fast.csv")
    assert traj.fos is not None and traj.fos.shape == (len(traj), 4)
    assert info["min_fos"] == np.min(traj.fos) and info["duration_s"] == traj.duration
    res = runner.invoke(app, ["plan", "--observation", obs, "--path", "tau1", "--out",
                              str(tmp_path / "u.csv"), "--strategy", "uniform", "--scale", "0.5",
                              "--json"])
    slow = json.loads(res.stdout)
    assert res.exit_code == 0 and slow["duration_s"] > info["duration_s"]
    # an impossible threshold is an infeasible plan: exit 1, nothing written
    res = runner.invoke(app, ["plan", "--observation", obs, "--path", "tau1", "--out",
                              str(tmp_path / "none.csv"), "--threshold", "50", "--json"])
    assert res.exit_code == 1 and json.loads(res.stdout)["status"] == "infeasible"
    assert not (tmp_path / "none.csv").exists()
    # Model 3's lower bound mean - 1.645 std is below its mean: a lower minimum on the
    # same time-optimal trajectory
    res = runner.invoke(app, ["plan", "--observation", obs, "--path", "tau1", "--out",
                              str(tmp_path / "mean.csv"), "--strategy", "fast",
                              "--fos-model", "paper", "--json"])
    assert res.exit_code == 0, res.output
    paper = json.loads(res.stdout)
    assert paper["fos_model"] == "paper" and info["fos_model"] == "margin"
    res = runner.invoke(app, ["plan", "--observation", obs, "--path", "tau1", "--out",
                              str(tmp_path / "lb.csv"), "--strategy", "fast", "--decision",
                              "lower-bound", "--fos-model", "paper", "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["min_fos"] < paper["min_fos"]
    for bad, msg in ((["--strategy", "warp"], "is not one of"), (["--strategy", "uniform"],
                                                                 "--scale"),
                     (["--decision", "max"], "'max' is not one of 'mean', 'lower-bound'")):
        res = runner.invoke(app, ["plan", "--observation", obs, "--path", "tau1", "--out",
                                  str(tmp_path / "x.csv"), *bad])
        words = " ".join(res.output.replace("│", " ").split())  # typer's wrapped box
        assert res.exit_code == 2 and msg in words


# ------------------------------------------------------------------ a pickup folder is a unit


def _two_pickups(tmp_path: Path) -> tuple[Path, Path]:
    (tmp_path / "p.json").write_text(json.dumps(PKG))
    spec, _ = read_package_file(tmp_path / "p.json")
    cell = VirtualCell()
    a = write_pickup(tmp_path / "a", cell.pickup(spec, 1), seed=1)
    b = write_pickup(tmp_path / "b", cell.pickup(spec, 2), seed=2)
    return a, b


@pytest.mark.parametrize("swap", [["cloud.ply"], ["observation.json"],
                                  ["testbed-instance.json"],
                                  ["observation.json", "cloud.ply"]])
def test_a_folder_mixing_two_pickups_is_refused(tmp_path: Path, swap: list[str]) -> None:
    a, b = _two_pickups(tmp_path)
    for name in swap:
        shutil.copy(b / name, a / name)
    with pytest.raises(FileFormatError, match="sha256|pickup_id"):
        read_pickup(a)
    res = runner.invoke(app, ["execute", "--pickup", str(a), "--trajectory",
                              str(tmp_path / "none.csv")])
    assert res.exit_code == 2


def test_the_files_record_one_pickup_id_and_the_hashes(tmp_path: Path) -> None:
    import hashlib

    a, _ = _two_pickups(tmp_path)
    inst = json.loads((a / INSTANCE_FILE).read_text())
    obs = json.loads((a / OBSERVATION_FILE).read_text())
    assert inst["version"] == 2 and inst["pickup_id"] == obs["pickup_id"]
    sha = hashlib.sha256((a / OBSERVATION_FILE).read_bytes()).hexdigest()
    assert inst["observation_sha256"] == sha
    assert inst["point_cloud_sha256"] == obs["point_cloud_sha256"] == hashlib.sha256(
        (a / "cloud.ply").read_bytes()).hexdigest()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "b", "p.json"]


def test_an_older_pickup_folder_is_refused_with_advice(tmp_path: Path) -> None:
    a, _ = _two_pickups(tmp_path)
    doc = json.loads((a / INSTANCE_FILE).read_text())
    doc["version"] = 1
    (a / INSTANCE_FILE).write_text(json.dumps(doc))
    with pytest.raises(FileFormatError, match="version = 1; .*pick the package up again"):
        read_pickup(a)


def test_a_folder_with_other_files_is_not_replaced(tmp_path: Path) -> None:
    a, _ = _two_pickups(tmp_path)
    (a / "notes.txt").write_text("mine")
    spec, _ = read_package_file(tmp_path / "p.json")
    with pytest.raises(FileFormatError, match=r"holds files that are not part of a pickup "
                       r"\(notes.txt\)"):
        write_pickup(a, VirtualCell().pickup(spec, 3))
    assert (a / "notes.txt").read_text() == "mine"
    (tmp_path / "file").write_text("keep")
    with pytest.raises(FileFormatError, match="exists and is not a folder"):
        write_pickup(tmp_path / "file", VirtualCell().pickup(spec, 3))


def _dead_pid() -> int:
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_leftovers_of_a_killed_write_are_cleared(tmp_path: Path) -> None:
    a, _ = _two_pickups(tmp_path)
    pid = _dead_pid()
    stale = tmp_path / f".a.{pid}.0123456789ab.tmp"
    stale.mkdir()
    (stale / OBSERVATION_FILE).write_text("{half")
    alive = tmp_path / f".a.{os.getpid()}.0123456789ab.tmp"   # a running writer's
    alive.mkdir()
    spec, _ = read_package_file(tmp_path / "p.json")
    write_pickup(a, VirtualCell().pickup(spec, 5), seed=5)
    assert not stale.exists() and alive.exists()
    assert json.loads((a / INSTANCE_FILE).read_text())["seed"] == 5
    # killed between the two renames: the old folder is aside, the target missing
    shutil.rmtree(alive)
    aside = tmp_path / f".a.{pid}.0123456789ab.old"
    a.rename(aside)
    write_pickup(tmp_path / "c", VirtualCell().pickup(spec, 6))   # another target: untouched
    assert aside.exists()
    write_pickup(a, VirtualCell().pickup(spec, 7), seed=7)   # restores, then replaces
    assert not aside.exists() and json.loads((a / INSTANCE_FILE).read_text())["seed"] == 7
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "b", "c", "p.json"]


def test_a_pickup_the_gripper_cannot_lift_is_refused(tmp_path: Path) -> None:
    heavy = dict(PKG, mass_kg=6.5, content_m=[0.3, 0.24, 0.1])
    (tmp_path / "h.json").write_text(json.dumps(heavy))
    spec, _ = read_package_file(tmp_path / "h.json")
    with pytest.raises(ValidationError, match="exceeds the payload left by the gripper"):
        write_pickup(tmp_path / "pick", VirtualCell().pickup(spec, 1))
    assert not (tmp_path / "pick").exists()


@pytest.mark.parametrize(("text", "message"), [
    ('{"name": "box", "mass_kg": 1e400}', "mass_kg = 1e400 is beyond the float64 range"),
    (json.dumps(dict(PKG, mass_kg="1.4")), "mass_kg = '1.4'"),
    (json.dumps(dict(PKG, mass_kg=True)), "mass_kg = True"),
    (json.dumps(dict(PKG, name="P19\nerror: injected")), "name = 'P19\\\\nerror"),
    (json.dumps(dict(PKG, envelope_m=[100, 100], content_m=[90, 90, 0.03])),
     r"envelope_m\[0\] = 100 m: is it in mm\?"),
    (json.dumps(dict(PKG, testbed={"bending_rigidity_nm": 0.05, "tightness": "loose",
                                   "damping_ratio": 0.3, "seal_quality": 0.9})),
     "testbed.tightness = 'loose'"),
    (json.dumps(dict(PKG, testbed={"bending_rigidity_nm": 0.05, "tightness": 2.0,
                                   "damping_ratio": 0.3, "seal_quality": 0.9})),
     r"testbed: tightness\[0\] = 2"),
    ("[" * 100000 + "]" * 100000, "nested"),
])
def test_bad_package_files_are_clean_errors(tmp_path: Path, text: str, message: str) -> None:
    (tmp_path / "p.json").write_text(text)
    with pytest.raises(FileFormatError, match=message):
        read_package_file(tmp_path / "p.json")
