"""Every bad input a clean error: exit codes, JSON errors, internal errors, bounds.

The commands run through the console script's entry point (:func:`fosplan.cli.main`),
so click's usage errors and unexpected exceptions take the same mapping as in a shell.
"""

from __future__ import annotations

import json
import pickle
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from fosplan.cli import app, main
from fosplan.cli.common import (
    ERROR_EXIT_CODE,
    INFEASIBLE_EXIT_CODE,
    INTERNAL_EXIT_CODE,
    INTERRUPTED_EXIT_CODE,
    MAX_REPEATS,
    MAX_SEED,
    OK_EXIT_CODE,
    check_output_file,
    check_output_folder,
    check_repeats,
    check_seed,
    max_workers,
    resolve_workers,
)
from fosplan.errors import FileFormatError, ShapeError, ValidationError


@dataclass(frozen=True)
class Outcome:
    code: int
    out: str
    err: str

    @property
    def text(self) -> str:
        return self.out + self.err


def invoke(args: list[str], env: dict[str, str] | None = None) -> Outcome:
    """Run ``fosplan ARGS`` through the entry point, capturing stdout and stderr."""
    with CliRunner().isolation(env=env) as streams:
        try:
            main([str(a) for a in args])
        except SystemExit as exc:
            code = exc.code
        else:  # pragma: no cover - main always exits
            raise AssertionError("main() returned")
        out, err = (s.getvalue().decode() for s in streams[:2])
    return Outcome(int(code or 0), out, err)


def assert_clean_error(res: Outcome, *needles: str, code: int = ERROR_EXIT_CODE) -> None:
    """Exit code ``code``, one ``error:`` line on stderr naming ``needles``, no traceback."""
    assert res.code == code, res
    assert "Traceback" not in res.text, res.text
    lines = res.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), res.err
    for n in needles:
        assert n in lines[0], (n, lines[0])


def json_error(res: Outcome, code: int = ERROR_EXIT_CODE) -> dict:
    """The JSON error document on stdout (nothing else there, nothing on stderr)."""
    assert res.code == code, res
    assert "Traceback" not in res.text, res.text
    doc = json.loads(res.out)
    assert {"error", "field", "exit_code"} <= set(doc) and doc["exit_code"] == code, doc
    assert res.err.strip() == "", res.err
    return doc


# --- the convention -------------------------------------------------------------------


def test_exit_codes() -> None:
    assert (OK_EXIT_CODE, INFEASIBLE_EXIT_CODE, ERROR_EXIT_CODE, INTERNAL_EXIT_CODE) == (
        0, 1, 2, 3)
    assert INTERRUPTED_EXIT_CODE == 130


def test_success_help_and_usage_errors() -> None:
    res = invoke(["robot", "--json"])
    assert res.code == 0 and json.loads(res.out)["joints"]
    assert invoke(["--help"]).code == 0
    assert invoke(["robot", "--help"]).code == 0
    assert invoke(["--version"]).code == 0
    res = invoke([])  # the help, but not a success
    assert res.code == ERROR_EXIT_CODE and "Usage" in res.text
    assert_clean_error(invoke(["holiday"]), "No such command 'holiday'", "fosplan --help")
    assert_clean_error(invoke(["robot", "--jsn"]), "--jsn", "fosplan robot --help")
    assert_clean_error(invoke(["curvature", "--dc", "abc"]), "--dc")
    assert_clean_error(invoke(["simulate"]), "--campaign")


def test_usage_errors_with_json_are_json() -> None:
    doc = json_error(invoke(["curvature", "--dc", "abc", "--json"]))
    assert doc["field"] == "--dc" and "'--dc'" in doc["error"]
    doc = json_error(invoke(["simulate", "--out", "x", "--json"]))
    assert doc["field"] == "--campaign"
    doc = json_error(invoke(["robot", "--json", "--jsn"]))
    assert doc["field"] == "--jsn"
    doc = json_error(invoke(["testbed-check", "--seed", "-1", "--json"]))
    assert doc["field"] == "--seed"


def test_user_errors_with_json_are_json(tmp_path: Path) -> None:
    doc = json_error(invoke(["testbed-check", "--repeats", "0", "--json"]))
    assert doc == {"error": f"--repeats 0 is outside the valid range [1, {MAX_REPEATS}] "
                            "(runs per case)", "field": "--repeats", "exit_code": 2}
    doc = json_error(invoke(["curvature", "--mocap", str(tmp_path / "none.npz"), "--json"]))
    assert doc["path"] == str(tmp_path / "none.npz") and "no such file" in doc["error"]
    # without --json the same error is one line on stderr, stdout stays empty
    res = invoke(["testbed-check", "--repeats", "0"])
    assert_clean_error(res, "--repeats 0")
    assert res.out == ""


# --- internal errors ------------------------------------------------------------------


@pytest.fixture
def broken_robot(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> Path:
    """``fosplan robot`` fails with an unexpected exception; tracebacks go to tmp_path."""
    from fosplan.robot import Robot

    def describe(self: Robot) -> dict:
        raise RuntimeError("the model lost a joint\nsecond line")

    monkeypatch.setattr(Robot, "describe", describe)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    monkeypatch.delenv("FOSPLAN_DEBUG", raising=False)
    return tmp_path


def test_internal_error_is_one_line_and_the_traceback_is_saved(broken_robot: Path) -> None:
    res = invoke(["robot"])
    assert_clean_error(res, "internal error (a bug in fosplan",
                       "RuntimeError: the model lost a joint second line", "--debug",
                       "FOSPLAN_DEBUG=1", code=INTERNAL_EXIT_CODE)
    saved = list(broken_robot.glob("fosplan-traceback-*.txt"))
    assert len(saved) == 1 and str(saved[0]) in res.err
    text = saved[0].read_text()
    assert "command: fosplan robot" in text
    assert "Traceback" in text and "RuntimeError: the model lost a joint" in text


def test_internal_error_with_json(broken_robot: Path) -> None:
    doc = json_error(invoke(["robot", "--json"]), code=INTERNAL_EXIT_CODE)
    assert doc["field"] is None and "RuntimeError" in doc["error"]
    assert Path(doc["traceback"]).is_file() and Path(doc["traceback"]).parent == broken_robot


@pytest.mark.parametrize("how", ["option", "env"])
def test_debug_prints_the_traceback(broken_robot: Path, how: str) -> None:
    if how == "option":
        res = invoke(["--debug", "robot"])
    else:
        res = invoke(["robot"], env={"FOSPLAN_DEBUG": "1"})
    assert res.code == INTERNAL_EXIT_CODE
    assert "Traceback (most recent call last)" in res.err and "describe" in res.err
    assert res.err.strip().splitlines()[-1].startswith("error: internal error")
    assert not list(broken_robot.glob("fosplan-traceback-*.txt"))


def test_interrupt_exits_130(monkeypatch: pytest.MonkeyPatch) -> None:
    from fosplan.robot import Robot

    def describe(self: Robot) -> dict:
        raise KeyboardInterrupt

    monkeypatch.setattr(Robot, "describe", describe)
    res = invoke(["robot"])
    assert res.code == INTERRUPTED_EXIT_CODE and "Traceback" not in res.text


def test_the_app_itself_keeps_raising(monkeypatch: pytest.MonkeyPatch) -> None:
    """Only the entry point maps internal errors: tests of ``app`` see the exception."""
    from fosplan.robot import Robot

    def describe(self: Robot) -> dict:
        raise RuntimeError("bug")

    monkeypatch.setattr(Robot, "describe", describe)
    res = CliRunner().invoke(app, ["robot"])
    assert isinstance(res.exception, RuntimeError)


# --- the field of an error --------------------------------------------------------------


def test_errors_carry_their_field() -> None:
    e = ValidationError.out_of_range("d_c", -1.0, lower=0.0, unit="m")
    assert e.field == "d_c" and str(e) == "d_c = -1 m is outside the valid range [0, inf] m"
    assert pickle.loads(pickle.dumps(e)).field == "d_c"
    assert ShapeError.expected("points", (3,), "(N, 3)").field == "points"
    assert ValidationError("no field").field is None
    assert ValidationError("x", field="--seed").field == "--seed"
    assert FileFormatError("a.npz", "truncated").field is None


# --- the tracebacks of the hardening issue ---------------------------------------------


def test_model1_without_a_quasi_static_frame(tmp_path: Path, write_still_mocap_run) -> None:
    write_still_mocap_run(tmp_path / "runs", n=24, markers=6)
    res = invoke(["model1", "--mocap-dir", tmp_path / "runs"])
    assert_clean_error(res, "none of the 1 runs has a quasi-static frame", "0.25 s",
                       "Model 1 has no sample")
    doc = json_error(invoke(["model1", "--mocap-dir", tmp_path / "runs", "--json"]))
    assert doc["field"] == "--mocap-dir"


def test_model1_without_a_curvature_on_the_quasi_static_frames(
        tmp_path: Path, write_still_mocap_run) -> None:
    npz = write_still_mocap_run(tmp_path / "runs", n=120, markers=2)
    res = invoke(["model1", "--mocap-dir", tmp_path / "runs"])
    assert_clean_error(res, "no quasi-static frame of the 1 runs has an estimable edge "
                            "curvature", "Model 1 has no sample")
    assert_clean_error(invoke(["curvature", "--mocap", npz]),
                       "no edge curvature could be estimated in any of the 120 frames")


def test_scheduler_addresses_are_checked_before_any_work(tmp_path: Path) -> None:
    for address, needle in (("junk", "missing port number"), ("", "missing port number"),
                            ("foo://bar:1", "unknown address scheme"),
                            ("tcp://host:99999", "port 99999 is outside [0, 65535]")):
        res = invoke(["simulate", "--campaign", "training", "--out", tmp_path / "d",
                      "--scheduler", address])
        assert_clean_error(res, f"--scheduler {address!r}", needle, "tcp://10.0.0.5:8786")
    assert not (tmp_path / "d").exists()


def test_plot_paths_are_checked_before_any_work(tmp_path: Path) -> None:
    run = tmp_path / "none.npz"  # never read: the plot path fails first
    (tmp_path / "adir.png").mkdir()
    for plot, needle in (("out.txt", "write a .png file"),
                         (tmp_path / "adir.png", "is a folder"),
                         (tmp_path / "missing" / "out.png", "does not exist")):
        assert_clean_error(invoke(["curvature", "--mocap", run, "--plot", plot]), "--plot",
                           needle)
        assert_clean_error(invoke(["testbed-check", "--plot", plot]), "--plot", needle)
        assert_clean_error(invoke(["amplitude", "--train", tmp_path, "--plot", plot]),
                           "--plot", needle)


@pytest.mark.parametrize("command", [
    ["simulate", "--campaign", "training", "--out", "OUT"],
    ["train", "--data", "DATA", "--out", "OUT"],
    ["evaluate", "--model", "DATA", "--out", "OUT"],
    ["demo", "--out", "OUT"],
    ["testbed-check"],
    ["amplitude", "--train", "DATA"],
])
@pytest.mark.parametrize("seed", ["-1", str(MAX_SEED + 1), "1.5", "x"])
def test_bad_seeds_are_usage_errors(tmp_path: Path, command: list[str], seed: str) -> None:
    args = [str(tmp_path / a) if a in ("OUT", "DATA") else a for a in command]
    res = invoke([*args, "--seed", seed])
    assert_clean_error(res, "--seed")
    assert not (tmp_path / "OUT").exists()


@pytest.mark.parametrize("command", [["pickup", "--package", "PKG", "--out", "OUT"],
                                     ["execute", "--pickup", "OUT", "--trajectory", "PKG"]])
def test_bad_seeds_of_the_cell_commands(tmp_path: Path, command: list[str]) -> None:
    args = [str(tmp_path / a) if a in ("OUT", "PKG") else a for a in command]
    assert_clean_error(invoke([*args, "--seed", "-1"]), "--seed")


def test_the_seed_check() -> None:
    check_seed(0)
    check_seed(MAX_SEED)
    for bad in (-1, MAX_SEED + 1):
        with pytest.raises(ValidationError, match=r"--seed .* is outside the valid range") as e:
            check_seed(bad)
        assert e.value.field == "--seed"


def test_out_where_a_folder_is_expected(tmp_path: Path) -> None:
    afile = tmp_path / "afile"
    afile.write_text("keep me")
    for command in (["simulate", "--campaign", "training"],
                    ["simulate", "--campaign", "training", "--overwrite"],
                    ["train", "--data", tmp_path, "--overwrite"],
                    ["evaluate", "--model", tmp_path], ["demo", "--quick"]):
        for out, needle in ((afile, "is not a folder"), (afile / "sub", "is a file")):
            assert_clean_error(invoke([*command, "--out", out]), "--out", needle)
    assert afile.read_text() == "keep me"
    # calibrate's --out is a file: a folder there is refused before the fit
    (tmp_path / "runs").mkdir()
    assert_clean_error(invoke(["calibrate", "--mocap-dir", tmp_path / "runs", "--out",
                               tmp_path]), "--out", "is a folder")
    # train reads --evaluation after the fit: a missing one is refused before it
    assert_clean_error(invoke(["train", "--data", tmp_path, "--out", tmp_path / "m",
                               "--evaluation", tmp_path / "none"]), "--evaluation",
                       "is not a dataset folder")
    with pytest.raises(ValidationError, match="not empty"):
        check_output_folder(tmp_path, overwrite=False)
    check_output_folder(tmp_path / "new" / "deeper", overwrite=False)
    with pytest.raises(ValidationError, match="is a file"):
        check_output_file(afile / "x.json", "--out")


# --- caps ------------------------------------------------------------------------------


def test_counts_are_bounded(tmp_path: Path) -> None:
    for bad in (0, -5, MAX_REPEATS + 1, 10**12):
        assert_clean_error(invoke(["testbed-check", "--repeats", bad]), f"--repeats {bad}",
                           f"[1, {MAX_REPEATS}]")
        assert_clean_error(invoke(["evaluate", "--model", tmp_path, "--out", tmp_path / "e",
                                   "--repeats", bad]), f"--repeats {bad}")
        assert_clean_error(invoke(["execute", "--pickup", tmp_path, "--trajectory",
                                   tmp_path / "t.csv", "--repeats", bad]), f"--repeats {bad}")
    top = max_workers()
    for bad in (0, -1, top + 1):
        assert_clean_error(invoke(["simulate", "--campaign", "training", "--out",
                                   tmp_path / "s", "--workers", bad]),
                           f"--workers {bad}", f"[1, {top}]")
        assert_clean_error(invoke(["demo", "--out", tmp_path / "d", "--workers", bad]),
                           f"--workers {bad}")
    assert not (tmp_path / "s").exists() and not (tmp_path / "d").exists()
    check_repeats(1)
    check_repeats(MAX_REPEATS)
    assert resolve_workers(top) == top and resolve_workers(None) >= 1


# --- silent nonsense -------------------------------------------------------------------


def _cloud(tmp_path: Path, scale: float = 1.0) -> Path:
    """A pyramid of 0.1 rad slopes around (0.5, 0.1), top at z = 0.3 m, times ``scale``."""
    from fosplan.data import write_point_cloud

    rng = np.random.default_rng(0)
    xy = rng.uniform(-0.25, 0.25, (4000, 2))
    z = 0.3 - np.tan(0.1) * np.clip(np.abs(xy).max(axis=1) - 0.05, 0, None)
    path = tmp_path / f"cloud-{scale:g}.ply"
    write_point_cloud(path, scale * np.c_[xy + np.array([0.5, 0.1]), z])
    return path


def test_curvature_without_any_edge_is_an_error(tmp_path: Path) -> None:
    good = _cloud(tmp_path)
    res = invoke(["curvature", good, "--grasp", "0.5", "0.1", "0.31", "--json"])
    assert res.code == 0 and all(e["status"] == "ok" for e in json.loads(res.out)["edges"])
    # a cloud in millimetres with the grasp in millimetres too: every strip is empty
    mm = _cloud(tmp_path, 1000.0)
    assert_clean_error(invoke(["curvature", mm, "--grasp", "500", "100", "310"]),
                       "no edge curvature could be estimated", "millimetres", "metres")
    # a grasp centre away from the cloud
    assert_clean_error(invoke(["curvature", good, "--grasp", "5", "5", "0.31"]),
                       "no edge curvature", "nearest point lies", "--df = 0.25 m")
    doc = json_error(invoke(["curvature", good, "--grasp", "5", "5", "0.31", "--json"]))
    assert "empty_strip" in doc["error"]
    # a grasp at the cloud's corner: two edges look past it, two are estimated; exit 0
    res = invoke(["curvature", good, "--grasp", "0.72", "0.32", "0.31", "--json"])
    assert res.code == 0, res
    assert [e["status"] for e in json.loads(res.out)["edges"]] == [
        "empty_strip", "empty_strip", "ok", "ok"]


@pytest.mark.parametrize("yaw", ["1e300", "-361", "nan", "inf"])
def test_yaw_is_bounded(tmp_path: Path, yaw: str) -> None:
    res = invoke(["curvature", _cloud(tmp_path), "--grasp", "0.5", "0.1", "0.31", "--yaw", yaw])
    assert_clean_error(res, "--yaw", "[-360, 360] deg")


def test_yaw_is_bounded_in_the_library() -> None:
    from fosplan.perception.grasp import MAX_ABS_YAW_RAD, StripGeometry

    StripGeometry(d_c=0.05, d_f=0.25, yaw_rad=-MAX_ABS_YAW_RAD)
    for bad in (2 * np.pi + 1e-6, -7.0, 1e300):
        with pytest.raises(ValidationError, match=r"yaw_rad = .* rad is outside the valid "
                                                  r"range \[-6.28319, 6.28319\] rad") as e:
            StripGeometry(d_c=0.05, d_f=0.25, yaw_rad=bad)
        assert e.value.field == "yaw_rad"
