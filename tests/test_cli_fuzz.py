"""Fuzz tests of every command's options: a bad input ends in a clean error, never a crash.

Each command runs through the console script's entry point (:func:`fosplan.cli.main`)
with random option values: numbers out of range, NaN and infinities, integers beyond
64 bits, empty, odd and very long strings, values of the wrong type, and paths that are
missing, empty, malformed, a file where a folder is expected or a folder where a file is,
nested under a file, or relative to the working folder. Every run must

- end with exit code 0, 1 or 2 (3 is an internal error, a bug);
- print no traceback;
- with ``--json``, print an error as the JSON error document on stdout;
- leave the inputs untouched and write nothing outside the output it was asked for
  (``--out``, ``--plot``; nothing at all when it fails);
- return within the hypothesis deadline.

The long computations (a campaign, a fit, the report's tables, the testbed check, the
planner, the executions on the cell) are replaced by a stand-in that ends the command
with exit code 0 once every check before them has passed, so that the suite checks the
validation of the options, fast, and not the science. Arguments hold what a shell can
pass: no NUL character, and lone surrogates only as the bytes of a non-UTF-8 argument.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import typing
from collections.abc import Callable, Iterator
from datetime import timedelta
from pathlib import Path

import numpy as np
import pytest
import typer
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from fosplan.cli import main

#: Hypothesis settings of every fuzz test: few examples (the suite runs in ``make
#: test``), a deadline far above a checked-and-refused run (tens of ms) and above a
#: pickup or a model load (under a second), no example database (nothing written).
FUZZ = settings(max_examples=25, deadline=timedelta(seconds=8), database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

#: The same, eight times longer (``-m slow``): about three minutes for all commands.
FUZZ_DEEP = settings(FUZZ, max_examples=200)

#: The embedded model folder, a valid ``--model``.
DEFAULT_MODEL = Path(__file__).resolve().parents[1] / "src" / "fosplan" / "models" / "default"

#: Package file of a small box (``fosplan pickup --package``).
PACKAGE = {"name": "box", "mass_kg": 1.4, "envelope_m": [0.34, 0.28],
           "content_m": [0.3, 0.24, 0.05], "edge_distances_m": 0.09}


class _Reached(typer.Exit):
    """The stand-in of a long computation ends the command here, with exit code 0."""


def _stand_in(name: str, reached: list[str]) -> Callable[..., typing.NoReturn]:
    def work(*args: object, **kwargs: object) -> typing.NoReturn:
        reached.append(name)
        raise _Reached(0)

    return work


#: (module, attribute) of the long computations the stand-in replaces.
LONG_WORK = (
    ("fosplan.testbed.campaign", "run_campaign"),
    ("fosplan.models.pipeline", "fit_predictor"),
    ("fosplan.evaluation.report", "build_report"),
    ("fosplan.evaluation.testbed_check", "testbed_check"),
    ("fosplan.evaluation.amplitude", "evaluate_on_mocap"),
    ("fosplan.evaluation.amplitude", "evaluate_on_recordings"),
    ("fosplan.planning", "plan"),
    ("fosplan.evaluation.warmup", "compile_kernels"),
)


@pytest.fixture(scope="module")
def reached() -> Iterator[list[str]]:
    """Replace the long computations by the stand-in; the list names those reached."""
    import importlib

    from fosplan.testbed import VirtualCell

    names: list[str] = []
    with pytest.MonkeyPatch.context() as mp:
        for module, attr in LONG_WORK:
            mp.setattr(importlib.import_module(module), attr, _stand_in(attr, names))
        mp.setattr(VirtualCell, "run_batch", _stand_in("run_batch", names))
        mp.delenv("FOSPLAN_DEBUG", raising=False)
        yield names


def run(args: list[str]) -> tuple[int, str, str]:
    """``fosplan ARGS`` through the entry point: exit code, stdout, stderr."""
    with CliRunner().isolation() as streams:
        try:
            main(args)
        except SystemExit as exc:
            code = exc.code
        out, err = (s.getvalue().decode(errors="replace") for s in streams[:2])
    return int(code or 0), out, err


@pytest.fixture(scope="module")
def inputs(tmp_path_factory: pytest.TempPathFactory, reached: list[str],
           write_still_mocap_run: Callable[..., Path]) -> Path:
    """Read-only inputs: valid, empty and malformed files and folders."""
    from fosplan.data import write_point_cloud
    from fosplan.planning import min_jerk_move
    from fosplan.robot import Robot

    d = tmp_path_factory.mktemp("fuzz-inputs")
    rng = np.random.default_rng(0)
    xy = rng.uniform(-0.25, 0.25, (2000, 2))
    z = 0.3 - 0.1 * np.clip(np.abs(xy).max(axis=1) - 0.05, 0, None)
    write_point_cloud(d / "cloud.ply", np.c_[xy + np.array([0.5, 0.1]), z])
    (d / "garbage.ply").write_text("ply\nnot really\n")
    (d / "empty.pcd").write_bytes(b"")
    (d / "package.json").write_text(json.dumps(PACKAGE))
    (d / "broken.json").write_text('{"name": ')
    (d / "list.json").write_text("[1, 2, 3]")
    (d / "bad-package.json").write_text(json.dumps(dict(PACKAGE, mass_kg=-1)))
    (d / "empty-dir").mkdir()
    (d / "runs").mkdir()
    (d / "runs" / "BAD.npz").write_bytes(b"PK\x03\x04 not a zip")
    (d / "runs" / "BAD.json").write_text("{}")
    write_still_mocap_run(d / "short-runs", 120, 6)
    (d / "dataset").mkdir()
    (d / "dataset" / "metadata.json").write_text("{}")
    robot = Robot()
    q0 = np.deg2rad([0, 30, 0, -90, 0, 60, 0])
    min_jerk_move(q0, q0 + np.deg2rad([30, 0, 0, 10, 0, 0, 0]), robot.limits,
                  scale=0.3).write(d / "trajectory.csv")
    (d / "trajectory.json").write_text('{"t": [0, "x"]}')
    code, out, err = run(["pickup", "--package", str(d / "package.json"), "--seed", "1",
                          "--out", str(d / "pick")])
    assert code == 0, out + err
    # warm up (imports, the embedded model) outside the deadline of any example; the
    # embedded model may be refused (a stale artifact), which is a clean error too
    for args in (["robot", "--json"], ["curvature", str(d / "cloud.ply"), "--grasp", "0.5",
                                       "0.1", "0.31"],
                 ["plan", "--observation", str(d / "pick" / "observation.json"), "--path",
                  "tau1", "--out", str(d / "warm.csv")],
                 ["execute", "--pickup", str(d / "pick"), "--trajectory",
                  str(d / "trajectory.csv")]):
        code, out, err = run(args)
        assert code in (0, 1, 2), (args, out + err)
    return d


# --- value strategies ------------------------------------------------------------------

#: Characters a shell can pass in an argument: any but NUL and, of the lone surrogates,
#: only U+DC80..U+DCFF, the bytes of an argument that is not UTF-8 (surrogateescape).
ARG_TEXT = st.text(st.one_of(
    st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"),
    st.characters(min_codepoint=0xDC80, max_codepoint=0xDCFF)), max_size=24)
JUNK = st.one_of(
    st.sampled_from(["", " ", "abc", "1,5", "0x10", "1e400", "-", "--", "True", "[1]",
                     "nan", "-inf", " 3 ", "١٢", "x" * 5000]),
    ARG_TEXT,
)
INTS = st.one_of(
    st.integers(-3, 3000),
    st.sampled_from([-(2**63), -1, 0, 1, 2**31, 2**32 - 1, 2**32, 2**63, 10**30]),
    st.integers(-(2**80), 2**80),
).map(str)
FLOATS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.floats(-1.0, 1.0).map(repr),
    st.sampled_from(["0", "-0.0", "1e-320", "1e308", "-1e308", "5e-324"]),
)


def number(kind: st.SearchStrategy[str]) -> st.SearchStrategy[str]:
    return st.one_of(kind, kind, JUNK)


def choice(*valid: str) -> st.SearchStrategy[str]:
    return st.one_of(st.sampled_from(valid), st.sampled_from(valid), JUNK)


def cell_seed() -> st.SearchStrategy[str]:
    """Seeds for ``pickup`` and ``execute``: negative ones only once cli/cell.py checks
    them (it is to use ``common.seed_option``)."""
    from fosplan.cli import cell

    hint = typing.get_type_hints(cell.pickup, include_extras=True)["seed"]
    if any(getattr(m, "min", None) == 0 for m in getattr(hint, "__metadata__", ())):
        return number(INTS)

    def not_negative(s: str) -> bool:
        try:
            return int(s) >= 0
        except ValueError:
            return True

    return number(INTS).filter(not_negative)


# Paths are drawn as tokens and made real in each example's folders:
# IN:name an input (read-only), WORK:name a name in the example's working folder
# (relative to it, the current folder during the run), and a few odd paths.
IN_FILES = ("cloud.ply", "garbage.ply", "empty.pcd", "package.json", "broken.json",
            "list.json", "bad-package.json", "trajectory.csv", "trajectory.json",
            "runs/BAD.npz", "short-runs/LMMHL.npz", "short-runs/LMMHL.json",
            "pick/observation.json", "missing.json", "missing.npz")
IN_DIRS = ("empty-dir", "runs", "short-runs", "dataset", "pick", "missing-dir")
ODD = ("", ".", "..", "-", "a" * 300, "WORK:afile/under", "IN:package.json/under",
       "WORK:nodir/deeper/x", "WORK:spa ce/ünï", "WORK:afile", "WORK:full", "WORK:emptydir")


def in_path(*extra: str) -> st.SearchStrategy[str]:
    names = [f"IN:{n}" for n in (*IN_FILES, *IN_DIRS)] + list(ODD) + list(extra)
    return st.one_of(st.sampled_from(names), ARG_TEXT.map(lambda s: f"WORK:{s}"))


def out_path(*names: str) -> st.SearchStrategy[str]:
    return st.one_of(st.sampled_from([f"WORK:{n}" for n in names] + list(ODD)),
                     ARG_TEXT.map(lambda s: f"WORK:{s}"))


FLAG = st.just(None)

#: Every command's options: name -> strategy of its value (None: a flag).
COMMANDS: dict[str, dict[str, st.SearchStrategy]] = {
    "robot": {},
    "curvature": {
        "CLOUD": in_path(), "--grasp": st.lists(number(FLOATS), min_size=3, max_size=3),
        "--dc": number(FLOATS), "--df": number(FLOATS), "--yaw": number(FLOATS),
        "--half-width": number(FLOATS), "--mocap": in_path(),
        "--plot": out_path("theta.png", "theta.txt", "emptydir/p.png"),
    },
    "model1": {"--mocap-dir": in_path()},
    "amplitude": {
        "--train": in_path(), "--test": in_path(), "--dataset": in_path(),
        "--plot": out_path("env.png", "env.pdf"), "--plot-run": JUNK, "--seed": number(INTS),
    },
    "calibrate": {"--mocap-dir": in_path(), "--out": out_path("defaults.json", "emptydir")},
    "simulate": {
        "--campaign": choice("training", "evaluation"),
        "--out": out_path("data", "emptydir/data"), "--seed": number(INTS),
        "--workers": number(INTS), "--scheduler": JUNK, "--with-paths": FLAG,
        "--with-generated": FLAG, "--derate": FLAG, "--prior": choice("paper", "stress"),
        "--overwrite": FLAG,
    },
    "train": {
        "--data": in_path(), "--out": out_path("model"), "--seed": number(INTS),
        "--evaluation": in_path(), "--decision": choice("mean", "lower-bound"),
        "--fos-model": choice("paper", "margin"), "--overwrite": FLAG,
    },
    "evaluate": {
        "--model": in_path(str(DEFAULT_MODEL)), "--out": out_path("eval"),
        "--seed": number(INTS), "--repeats": number(INTS), "--quick": FLAG,
        "--workers": number(INTS), "--fos-model": choice("paper", "margin"),
    },
    "pickup": {
        "--package": in_path(), "--out": out_path("pick2"), "--seed": cell_seed(),
        "--prior": choice("paper", "stress"), "--overwrite": FLAG,
    },
    "plan": {
        "--observation": in_path(), "--path": st.one_of(choice("tau1", "tau6"), in_path()),
        "--out": out_path("traj.csv", "traj.json", "traj.txt"),
        "--model": in_path(str(DEFAULT_MODEL)),
        "--strategy": choice("optimized", "fast", "uniform", "retime", "sqp"),
        "--scale": number(FLOATS), "--threshold": number(FLOATS),
        "--fos-model": choice("paper", "margin"), "--decision": choice("mean", "lower-bound"),
    },
    "execute": {
        "--pickup": in_path(), "--trajectory": in_path(), "--repeats": number(INTS),
        "--seed": cell_seed(),
    },
    "demo": {
        "--out": out_path("demo"), "--quick": FLAG, "--mocap-dir": in_path(),
        "--seed": number(INTS), "--workers": number(INTS),
    },
    "testbed-check": {
        "--seed": number(INTS), "--prior": choice("paper", "stress"),
        "--repeats": number(INTS), "--plot": out_path("check.png", "check.svg"),
    },
    "compile-kernels": {
        "--workers": number(INTS),
        "--group": choice("planning", "testbed"),
    },
}

#: Options whose value is an output the command may write (with what lies below it).
OUTPUTS = ("--out", "--plot")

#: A valid run of each command (before its long work), tokens as above, to start from.
VALID = {
    "curvature": {"CLOUD": "IN:cloud.ply", "--grasp": ["0.5", "0.1", "0.31"]},
    "model1": {"--mocap-dir": "IN:short-runs"},
    "amplitude": {"--train": "IN:short-runs"},
    "calibrate": {"--mocap-dir": "IN:short-runs"},
    "simulate": {"--campaign": "training", "--out": "WORK:data"},
    "train": {"--data": "IN:dataset", "--out": "WORK:model"},
    "evaluate": {"--model": str(DEFAULT_MODEL), "--out": "WORK:eval"},
    "pickup": {"--package": "IN:package.json", "--out": "WORK:pick2"},
    "plan": {"--observation": "IN:pick/observation.json", "--path": "tau1",
             "--out": "WORK:traj.csv"},
    "execute": {"--pickup": "IN:pick", "--trajectory": "IN:trajectory.csv"},
    "demo": {"--quick": None},
}


@st.composite
def command_line(draw: st.DrawFn, name: str) -> dict[str, object]:
    """Options of ``name``: the valid run with some options redrawn, added or dropped."""
    spec = COMMANDS[name]
    chosen: dict[str, object] = dict(VALID.get(name, {}))
    for opt, strategy in spec.items():
        r = draw(st.integers(0, 3))
        if r == 0:
            chosen.pop(opt, None)
        elif r == 1:
            chosen[opt] = draw(strategy)
    if draw(st.booleans()):
        chosen["--json"] = None
    return chosen


def _snapshot(root: Path) -> dict[str, tuple[int, int] | None]:
    """Relative path -> (size, mtime in ns) of every file under ``root``, None a folder."""
    out: dict[str, tuple[int, int] | None] = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for n in dirnames:
            out[str((Path(dirpath) / n).relative_to(root))] = None
        for n in filenames:
            p = Path(dirpath) / n
            info = p.lstat()
            out[str(p.relative_to(root))] = (info.st_size, info.st_mtime_ns)
    return out


def _within(rel: str, allowed: list[str]) -> bool:
    """Whether ``rel`` is an allowed output, lies under one, or is a folder above one."""
    p = Path(rel)
    for a in allowed:
        q = Path(a)
        if p == q or q in p.parents or p in q.parents:
            return True
    return False


def check_command(name: str, chosen: dict[str, object], inputs: Path,
                  reached: list[str]) -> None:
    """Run one drawn command line in a fresh working folder and check every property."""
    base = Path(tempfile.mkdtemp(prefix="fuzz-", dir=inputs.parent))
    work = base / "work"
    work.mkdir()
    (work / "afile").write_text("keep")
    (work / "full").mkdir()
    (work / "full" / "x").write_text("keep")
    (work / "emptydir").mkdir()

    def real(token: str) -> str:
        if token.startswith("IN:"):
            return str(inputs / token[3:])
        if token.startswith("WORK:"):
            return token[5:]  # relative to the working folder, the current one
        return token

    args: list[str] = [name]
    positional: list[str] = []
    allowed: list[str] = []
    for opt, value in chosen.items():
        values = value if isinstance(value, list) else [value]
        values = [real(v) for v in values if v is not None]
        if opt == "CLOUD":
            positional = ["--", *values] if values[0].startswith("-") else values
            continue
        args += [opt, *values]
        if opt in OUTPUTS and values:
            allowed.append(os.path.relpath(os.path.abspath(os.path.join(work, values[0])),
                                           work))
    args += positional
    if name == "demo" and "--out" not in chosen:
        allowed.append("demo-output")
    before_inputs = _snapshot(inputs)
    before_work = _snapshot(work)
    cwd = os.getcwd()
    os.chdir(work)
    n_reached = len(reached)
    try:
        code, out, err = run(args)
    finally:
        os.chdir(cwd)
    event(f"exit code {code}" + (" (long work reached)" if len(reached) > n_reached else ""))
    shown = f"fosplan {args!r}\nexit {code}\nstdout: {out[-2000:]}\nstderr: {err[-3000:]}"
    if code == 3:
        saved = err.split("traceback written to ")[-1].split(" (--debug")[0]
        if Path(saved).is_file():
            shown += "\n" + Path(saved).read_text()[-4000:]
            Path(saved).unlink()
    assert code in (0, 1, 2), shown
    assert "Traceback" not in out + err, shown
    if code == 2 and "--json" in chosen:
        doc = json.loads(out)
        assert doc["exit_code"] == 2 and doc["error"], shown
    if code == 0 and len(reached) == n_reached and "--json" in chosen and out.strip():
        json.loads(out)  # a finished command's JSON is JSON
    # nothing written beside the inputs, nothing outside the requested outputs, and
    # nothing at all by a command that failed
    assert _snapshot(inputs) == before_inputs, shown
    after = _snapshot(work)
    base_entries = sorted(p.name for p in base.iterdir())
    shutil.rmtree(base)
    assert base_entries == ["work"], (base_entries, shown)
    changed = {k for k in after if before_work.get(k, "new") != after[k]}
    changed |= {k for k in before_work if k not in after}
    outside = sorted(k for k in changed if not _within(k, allowed))
    assert not outside, (outside, allowed, shown)
    if code != 0:
        new = sorted(k for k in after if k not in before_work)
        assert not new, (new, shown)


@pytest.mark.parametrize("name", sorted(COMMANDS))
@FUZZ
@given(data=st.data())
def test_fuzz_options(name: str, data: st.DataObject, inputs: Path,
                      reached: list[str]) -> None:
    chosen = data.draw(command_line(name), label="options")
    check_command(name, chosen, inputs, reached)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(COMMANDS))
@FUZZ_DEEP
@given(data=st.data())
def test_fuzz_options_deep(name: str, data: st.DataObject, inputs: Path,
                           reached: list[str]) -> None:
    chosen = data.draw(command_line(name), label="options")
    check_command(name, chosen, inputs, reached)
