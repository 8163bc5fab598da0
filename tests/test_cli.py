"""The command-line shell: help, version, robot description."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from fosplan import __version__
from fosplan.cli import app
from fosplan.robot import Robot
from fosplan.robot.robot import ACCELERATION_RAMP_TIME_S, DEFAULT_TCP_OFFSET_M, JERK_RAMP_TIME_S

runner = CliRunner()
#: KUKA LBR iiwa 7 R800 datasheet: joint range +-deg and maximum speed deg/s.
DATASHEET_RANGE_DEG = (170, 120, 170, 120, 170, 120, 175)
DATASHEET_SPEED_DEG_S = (98, 98, 100, 130, 140, 180, 180)


def test_help_lists_commands() -> None:
    result = runner.invoke(app, ["--help"])
    assert result.exit_code == 0
    assert "robot" in result.output


def test_version() -> None:
    result = runner.invoke(app, ["--version"])
    assert result.exit_code == 0
    assert result.output.strip() == f"fosplan {__version__}"


def test_robot_json_matches_datasheet() -> None:
    result = runner.invoke(app, ["robot", "--json"])
    assert result.exit_code == 0, result.output
    info = json.loads(result.output)
    lims = [(j["upper_deg"], j["velocity_deg_s"]) for j in info["joints"]]
    np.testing.assert_allclose(
        lims, list(zip(DATASHEET_RANGE_DEG, DATASHEET_SPEED_DEG_S, strict=True)), atol=1e-9)
    assert info["n_joints"] == len(info["joints"]) == 7
    assert [j["name"] for j in info["joints"]] == [f"iiwa_joint_{i}" for i in range(1, 8)]
    for j in info["joints"]:
        # symmetric ranges; the radian fields are the degree fields converted; the
        # acceleration limit reaches the datasheet velocity in the ramp time (docs/robot.md)
        assert j["lower_deg"] == pytest.approx(-j["upper_deg"])
        for key in ("lower", "upper"):
            assert j[f"{key}_rad"] == pytest.approx(np.deg2rad(j[f"{key}_deg"]), rel=1e-12)
        assert j["velocity_rad_s"] == pytest.approx(np.deg2rad(j["velocity_deg_s"]), rel=1e-12)
        assert j["acceleration_rad_s2"] == pytest.approx(np.deg2rad(j["acceleration_deg_s2"]),
                                                         rel=1e-12)
        assert j["acceleration_deg_s2"] == pytest.approx(
            j["velocity_deg_s"] / ACCELERATION_RAMP_TIME_S, rel=1e-12)
    # At q = 0 the arm stands straight up: base to flange is 0.340 + 0.400 + 0.400 + 0.126
    # = 1.266 m (datasheet), so the TCP height gives its offset beyond the flange, and
    # the shoulder (joint 2, 0.340 m up) reaches the TCP over the rest of the chain.
    tcp, _ = Robot().tcp_pose(np.zeros(7))
    np.testing.assert_allclose(tcp[:2], 0.0, atol=1e-12)
    assert info["tcp_offset_m"] == pytest.approx(tcp[2] - 1.266, abs=1e-9)
    assert info["tcp_offset_m"] == pytest.approx(DEFAULT_TCP_OFFSET_M, abs=1e-12)
    assert info["reach_m"] == pytest.approx(tcp[2] - 0.340, abs=1e-9)
    assert info["tcp_frame"] == f"tcp: {info['tcp_offset_m']:g} m along iiwa_flange z"
    assert info["model"] == "KUKA LBR iiwa 7 R800"


def test_robot_table() -> None:
    result = runner.invoke(app, ["robot"])
    assert result.exit_code == 0, result.output
    # the title names the model and the TCP offset, 0.100 m (see the --json test)
    assert "KUKA LBR iiwa 7 R800 (TCP 0.100 m beyond the flange)" in result.output
    # one row per joint, in order: datasheet range and speed, the acceleration that
    # reaches that speed in the ramp time, to one decimal, and the jerk that reaches that
    # acceleration in the jerk ramp time
    rows = [[c.strip() for c in line.strip().strip("│").split("│")]
            for line in result.output.splitlines() if line.startswith("│")]
    assert [r[0] for r in rows] == [f"iiwa_joint_{i}" for i in range(1, 8)]
    for r, q, v in zip(rows, DATASHEET_RANGE_DEG, DATASHEET_SPEED_DEG_S, strict=True):
        want = (-q, q, v, v / ACCELERATION_RAMP_TIME_S)
        assert r[1:5] == [f"{x:.1f}" for x in want]
        assert r[5] == f"{v / ACCELERATION_RAMP_TIME_S / JERK_RAMP_TIME_S:.0f}"


def _plane_cloud(tmp_path, angles):
    from fosplan.data import write_point_cloud

    rng = np.random.default_rng(0)
    xy = rng.uniform(-0.25, 0.25, (20000, 2))
    # edge j dominates where its axis coordinate is the largest: a pyramid of slopes
    j = np.argmax(np.c_[xy[:, 0], xy[:, 1], -xy[:, 0], -xy[:, 1]], axis=1)
    r = np.abs(xy).max(axis=1)
    z = 0.3 - np.tan(np.asarray(angles)[j]) * np.clip(r - 0.05, 0, None)
    path = tmp_path / "cloud.ply"
    write_point_cloud(path, np.c_[xy + np.array([0.5, 0.1]), z])
    return path


def test_curvature_of_a_cloud_as_json(tmp_path) -> None:
    angles = [0.30, 0.10, 0.20, 0.05]
    path = _plane_cloud(tmp_path, angles)
    result = runner.invoke(app, ["curvature", str(path), "--grasp", "0.5", "0.1", "0.3",
                                 "--dc", "0.05", "--df", "0.25", "--json"])
    assert result.exit_code == 0, result.output
    edges = json.loads(result.output)["edges"]
    assert [e["edge"] for e in edges] == [1, 2, 3, 4]
    assert all(e["status"] == "ok" for e in edges)
    np.testing.assert_allclose([e["theta_rad"] for e in edges], angles, atol=1e-6)
    # yaw 90 deg turns edge 1 to +y: the angles rotate by one place
    result = runner.invoke(app, ["curvature", str(path), "--grasp", "0.5", "0.1", "0.3",
                                 "--yaw", "90", "--json"])
    got = [e["theta_rad"] for e in json.loads(result.output)["edges"]]
    np.testing.assert_allclose(got, np.roll(angles, -1), atol=1e-6)


def test_curvature_errors_are_messages_with_exit_code(tmp_path) -> None:
    result = runner.invoke(app, ["curvature", str(tmp_path / "none.ply"), "--grasp", "0", "0", "0"])
    assert result.exit_code == 2
    assert "none.ply" in result.output
    result = runner.invoke(app, ["curvature", str(tmp_path / "x.ply")])
    assert result.exit_code == 2 and "--grasp" in result.output
    result = runner.invoke(app, ["curvature"])
    assert result.exit_code == 2 and "either a point cloud" in result.output


def test_simulate_errors(tmp_path) -> None:
    result = runner.invoke(app, ["simulate", "--campaign", "holiday", "--out", str(tmp_path)])
    # a usage error in typer's box, wrapped at the terminal width: compare words
    words = " ".join(result.output.replace("│", " ").split())
    assert result.exit_code == 2 and "is not one of 'training', 'evaluation'" in words
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("keep me")
    result = runner.invoke(app, ["simulate", "--campaign", "training", "--out",
                                 str(tmp_path / "full")])
    assert result.exit_code == 2 and "not empty" in result.output
    assert (tmp_path / "full" / "x").read_text() == "keep me"
    # a file where the folder should go: a message, not a traceback, and the file kept
    (tmp_path / "afile").write_text("keep me too")
    for cmd in (["simulate", "--campaign", "training"], ["pickup", "--package", "P12"]):
        result = runner.invoke(app, [*cmd, "--out", str(tmp_path / "afile")])
        assert result.exit_code == 2 and "is not a folder" in result.output, result.output
    assert (tmp_path / "afile").read_text() == "keep me too"


def test_simulate_training_campaign_writes_a_readable_dataset(tmp_path) -> None:
    from fosplan.data import read_dataset

    out = tmp_path / "train"
    result = runner.invoke(app, ["simulate", "--campaign", "training", "--out", str(out),
                                 "--seed", "3", "--workers", "2", "--json"])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.output.strip().splitlines()[-1])
    ds = read_dataset(out)
    assert len(ds) == summary["experiments"] > 600
    # the campaign must contain failures for Model 3, and never in the slow tilts
    assert 0 < summary["dropped"] == int(ds.experiments["dropped"].sum())
    # the stages the summary times add up to its total, to its rounding
    assert 0 < summary["campaign_s"] and 0 < summary["write_s"]
    assert abs(summary["campaign_s"] + summary["write_s"] - summary["seconds"]) <= 0.011
    fam = ds.experiments["metadata_json"].map(lambda m: json.loads(m)["family"])
    assert not ds.experiments["dropped"][fam == "static"].any()


def test_simulate_derate_and_generated_reach_the_dataset(tmp_path, monkeypatch) -> None:
    import fosplan.testbed.campaign as campaign
    from fosplan.data import read_dataset

    real = campaign.build_campaign

    def small(name, outcomes=None, *, paths=False, generated=False):
        specs = real(name, outcomes, paths=paths, generated=generated)
        keep = [s for s in specs if s.package == "P1" and s.slowdown == 1.0]
        return ([s for s in keep if s.family == "transport"][:2]
                + [s for s in keep if s.family == "generated"][:2])

    monkeypatch.setattr(campaign, "build_campaign", small)
    out = tmp_path / "labelled"
    result = runner.invoke(app, ["simulate", "--campaign", "training", "--out", str(out),
                                 "--with-generated", "--derate", "--workers", "1", "--json"])
    assert result.exit_code == 0, result.output
    ds = read_dataset(out)
    assert ds.header["metadata"]["derating"] is True
    assert ds.header["metadata"]["generated_family"] is True
    fam = ds.experiments["metadata_json"].map(lambda m: json.loads(m)["family"])
    assert "generated" in set(fam)
    assert ds.experiments["derating_status"].notna().all()
    assert all(r.derating is not None for r in ds.recordings())


def test_evaluate_and_train_errors(tmp_path) -> None:
    res = runner.invoke(app, ["evaluate", "--model", str(tmp_path / "none"), "--out",
                              str(tmp_path / "e")])
    assert res.exit_code == 2 and "none" in res.output
    res = runner.invoke(app, ["evaluate", "--model", str(tmp_path), "--out", str(tmp_path / "e"),
                              "--repeats", "0"])
    assert res.exit_code == 2 and "--repeats 0" in res.output
    res = runner.invoke(app, ["evaluate", "--model", str(tmp_path), "--out", str(tmp_path / "e"),
                              "--workers", "0"])
    assert res.exit_code == 2 and "--workers 0" in res.output
    res = runner.invoke(app, ["demo", "--out", str(tmp_path / "d"), "--workers", "-1"])
    assert res.exit_code == 2 and "--workers -1" in res.output
    assert not (tmp_path / "d").exists()


def test_every_command_goes_through_the_one_error_mapping() -> None:
    from fosplan.errors import FosplanError

    commands = {info.name: info.callback for info in app.registered_commands}
    assert list(commands) == ["robot", "curvature", "model1", "amplitude", "calibrate",
                              "simulate", "train", "evaluate", "pickup", "plan", "execute",
                              "demo", "testbed-check", "compile-kernels", "serve"]
    for name, callback in commands.items():
        caught = getattr(callback, "reports_errors", ())
        assert FosplanError in caught and OSError in caught, name


def test_error_mapping_prints_the_message_and_exits_2(capsys) -> None:
    import typer

    from fosplan.cli.common import ERROR_EXIT_CODE, reports_errors
    from fosplan.errors import FileFormatError, ValidationError

    @reports_errors()
    def command(exc: Exception) -> None:
        raise exc

    for exc, message in ((ValidationError("--scale 2 is outside (0, 1]"),
                          "--scale 2 is outside (0, 1]"),
                         (FileFormatError("x.npz", "no such file"), "x.npz: no such file"),
                         (FileNotFoundError(2, "No such file", "y.ply"), "y.ply")):
        with pytest.raises(typer.Exit) as info:
            command(exc)
        assert info.value.exit_code == ERROR_EXIT_CODE == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and message in err
    # a programming error is not a user error: it keeps its traceback
    with pytest.raises(KeyError):
        command(KeyError("x"))
    # ValueError only where a command asks for it
    with pytest.raises(ValueError, match="singular"):
        command(ValueError("singular matrix"))
    with pytest.raises(typer.Exit):
        reports_errors(ValueError)(command)(ValueError("singular matrix"))
    assert "error: singular matrix" in capsys.readouterr().err


def test_simulate_refuses_a_bad_cell_file_before_running(tmp_path) -> None:
    bad = tmp_path / "cell.toml"
    bad.write_text("[robot]\ntcp_offset_m = -1.0\n")
    result = runner.invoke(app, ["simulate", "--campaign", "training", "--out",
                                 str(tmp_path / "ds"), "--config", str(bad)])
    assert result.exit_code == 2 and "tcp_offset_m = -1 m" in result.output
    assert not (tmp_path / "ds").exists()
