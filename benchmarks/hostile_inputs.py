"""Hostile inputs against the command line: every case a clean refusal, bounded and tidy.

Usage::

    python benchmarks/hostile_inputs.py [--only SUBSTRING] [--out hostile.md] [--json]

Each case builds its files in a fresh temporary folder, runs one ``fosplan`` command
in a child process (address space capped at 2 GiB, killed after 30 s) and records:
the exit code, whether the output holds a traceback, the wall time, the child's peak
resident memory, and whether anything was left where the command was asked to write.

A case **passes** when the command refuses it cleanly: the expected exit code (2 for
bad input, 1 for an infeasible plan), no traceback, an error line that names the field,
at most 5 s, at most 1 GiB, and no partial output. The table lists every case with the
item of the hardening list it belongs to.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

FOSPLAN = str(Path(sys.executable).with_name("fosplan"))
P19 = {"name": "P19", "mass_kg": 1.6, "envelope_m": [0.285, 0.245],
       "content_m": [0.265, 0.225, 0.0358], "edge_distances_m": [0.1025] * 4}
GRASP = ("--grasp", "0", "0", "0")
HIDDEN = {"bending_rigidity_nm": 0.05, "tightness": 0.5, "damping_ratio": 0.1,
          "seal_quality": 0.9, "inertia_factor": 1.0, "rigid": False}
LIMIT_BYTES = 2 << 30          # address-space cap of a child
TIMEOUT_S = 30.0
MAX_TIME_S = 5.0
MAX_RSS_MB = 1024.0


@dataclass
class Case:
    """One hostile input: files to build, a command, what a clean answer is."""

    name: str
    item: int
    setup: Callable[[Path], list[str]]
    expect: int = 2
    must_mention: tuple[str, ...] = ()
    outputs: tuple[str, ...] = ()
    notes: list[str] = field(default_factory=list)


# ------------------------------------------------------------------ building blocks
def _package(tmp: Path, filename: str = "pkg.json", **changes: object) -> Path:
    spec = dict(P19)
    spec.update(changes)
    p = tmp / filename
    p.write_text(json.dumps(spec))
    return p


def _pickup(tmp: Path, name: str = "pk", seed: int = 0) -> Path:
    out = tmp / name
    subprocess.run([FOSPLAN, "pickup", "--package", str(_package(tmp)), "--out", str(out),
                    "--seed", str(seed)], check=True, capture_output=True)
    return out


def _trajectory(tmp: Path, t: list[float], q: np.ndarray, name: str = "traj.csv",
                qd: np.ndarray | None = None) -> Path:
    from fosplan.core import Trajectory

    z = np.zeros_like(q)
    p = tmp / name
    Trajectory(np.asarray(t), q, z if qd is None else qd, z).write(p)
    return p


def _start_pose() -> np.ndarray:
    from fosplan.planning import load_task
    from fosplan.planning.paths import joint_path
    from fosplan.robot import Robot

    return joint_path(Robot(), load_task("tau1")).path(np.array([0.0]))[0]


def _default_model() -> Path:
    from fosplan.models.predictor import default_model_dir

    return default_model_dir()


def _fifo(tmp: Path, name: str) -> Path:
    p = tmp / name
    os.mkfifo(p)
    return p


def _npz_bomb(tmp: Path) -> Path:
    """A model folder whose arrays.npz holds an 800 MB member in about 1 MB."""
    model = tmp / "model"
    shutil.copytree(_default_model(), model)
    with zipfile.ZipFile(model / "arrays.npz", "a", compression=zipfile.ZIP_DEFLATED) as z, \
            z.open("bomb.npy", "w", force_zip64=True) as fh:
        header = b"\x93NUMPY\x01\x00" + (b"{'descr': '|u1', 'fortran_order': False, "
                                         b"'shape': (800000000,), }").ljust(118) + b"\n"
        fh.write(header)
        block = bytes(1 << 20)
        for _ in range(800):
            fh.write(block)
    return model


def _ply(tmp: Path, n_declared: int) -> Path:
    p = tmp / "cloud.ply"
    p.write_text(f"ply\nformat ascii 1.0\nelement vertex {n_declared}\nproperty float x\n"
                 "property float y\nproperty float z\nend_header\n0 0 0\n")
    return p


def _observation_from(pk: Path, **changes: object) -> Path:
    obs = json.loads((pk / "observation.json").read_text())
    for key, value in changes.items():
        if key.startswith("spec."):
            obs["spec"][key[5:]] = value
        else:
            obs[key] = value
    (pk / "observation.json").write_text(json.dumps(obs))
    return pk / "observation.json"


def _model_with(tmp: Path, key: str, value: object) -> Path:
    model = tmp / "model"
    shutil.copytree(_default_model(), model)
    doc = json.loads((model / "model.json").read_text())

    def put(node: object) -> bool:
        if isinstance(node, dict):
            if key in node:
                node[key] = value
                return True
            return any(put(v) for v in node.values())
        if isinstance(node, list):
            return any(put(v) for v in node)
        return False

    if not put(doc):
        raise KeyError(key)
    (model / "model.json").write_text(json.dumps(doc))
    return model


# ------------------------------------------------------------------ the cases
def _cases() -> list[Case]:
    c: list[Case] = []

    def add(name: str, item: int, setup: Callable[[Path], list[str]], **kw: object) -> None:
        c.append(Case(name, item, setup, **kw))  # type: ignore[arg-type]

    # 1. impossible motion
    def jump(tmp: Path) -> list[str]:
        q = np.repeat(_start_pose()[None], 2, axis=0)
        q[1, 0] += 2.0
        return ["execute", "--pickup", str(_pickup(tmp)), "--trajectory",
                str(_trajectory(tmp, [0.0, 0.001], q))]
    add("execute: 2 rad jump of joint 1 in 1 ms", 1, jump, must_mention=("limit",))

    def inconsistent(tmp: Path) -> list[str]:
        q0 = _start_pose()
        q = np.repeat(q0[None], 50, axis=0)
        qd = np.zeros_like(q)
        qd[1:-1, 0] = 0.5                        # claims motion, q stands still
        return ["execute", "--pickup", str(_pickup(tmp)), "--trajectory",
                str(_trajectory(tmp, list(np.linspace(0, 1, 50)), q, qd=qd))]
    add("execute: qd disagrees with q(t)", 1, inconsistent, must_mention=("qd",))

    # 2. sizes and units
    for env, unit in (([100.0, 100.0], "m"), ([28.5, 24.5], "cm"), ([285.0, 245.0], "mm")):
        add(f"pickup: envelope_m {env} ({unit})", 2,
            lambda tmp, env=env: ["pickup", "--package", str(_package(
                tmp, envelope_m=env, content_m=[e * 0.9 for e in env] + [0.03])),
                "--out", str(tmp / "out")], must_mention=("envelope",), outputs=("out",))
    add("pickup: mass_kg 1e6", 8, lambda tmp: ["pickup", "--package", str(_package(
        tmp, mass_kg=1e6)), "--out", str(tmp / "out")], must_mention=("mass",),
        outputs=("out",))

    # 3. mixed pickup folder
    def mixed(tmp: Path) -> list[str]:
        a, b = _pickup(tmp, "a", 0), _pickup(tmp, "b", 1)
        for f in b.iterdir():
            if f.suffix in (".ply", ".npy", ".npz", ".pcd"):
                shutil.copy(f, a / f.name)
        return ["plan", "--observation", str(a / "observation.json"), "--path", "tau1",
                "--out", str(tmp / "plan.csv")]
    add("plan: cloud of another pickup in the folder", 3, mixed, outputs=("plan.csv",))

    # 4. readers without bounds
    add("plan: /dev/zero as observation", 4, lambda tmp: [
        "plan", "--observation", "/dev/zero", "--path", "tau1", "--out", str(tmp / "p.csv")],
        outputs=("p.csv",))
    add("pickup: /dev/zero as package", 4, lambda tmp: [
        "pickup", "--package", "/dev/zero", "--out", str(tmp / "out")], outputs=("out",))
    add("execute: /dev/zero as trajectory", 4, lambda tmp: [
        "execute", "--pickup", str(_pickup(tmp)), "--trajectory", "/dev/zero"])
    add("plan: FIFO as observation", 4, lambda tmp: [
        "plan", "--observation", str(_fifo(tmp, "obs.json")), "--path", "tau1",
        "--out", str(tmp / "p.csv")], outputs=("p.csv",))
    add("plan: model arrays.npz with an 800 MB member", 4, lambda tmp: [
        "plan", "--observation", str(_pickup(tmp) / "observation.json"), "--path", "tau1",
        "--model", str(_npz_bomb(tmp)), "--out", str(tmp / "p.csv")], outputs=("p.csv",))
    add("curvature: ASCII PLY declaring 4e9 vertices", 4, lambda tmp: [
        "curvature", str(_ply(tmp, 4_000_000_000)), *GRASP], must_mention=("vertex",))

    # 5. tracebacks
    add("curvature: --plot out.txt", 5, lambda tmp: [
        "curvature", "--mocap", str(tmp / "none.npz"), "--plot", str(tmp / "out.txt")],
        outputs=("out.txt",))
    add("pickup: --seed -1", 5, lambda tmp: [
        "pickup", "--package", str(_package(tmp)), "--out", str(tmp / "out"), "--seed", "-1"],
        must_mention=("seed",), outputs=("out",))
    add("execute: --seed -1", 5, lambda tmp: [
        "execute", "--pickup", str(_pickup(tmp)), "--trajectory",
        str(_trajectory(tmp, [0.0, 1.0], np.repeat(_start_pose()[None], 2, axis=0))),
        "--seed", "-1"], must_mention=("seed",))
    add("pickup: --out is a file", 5, lambda tmp: (
        (tmp / "file").write_text("keep"),
        ["pickup", "--package", str(_package(tmp)), "--out", str(tmp / "file")])[1])
    add("pickup: mass_kg 1e400", 5, lambda tmp: (
        (tmp / "pkg.json").write_text(json.dumps(P19).replace('"mass_kg": 1.6',
                                                              '"mass_kg": 1e400')),
        ["pickup", "--package", str(tmp / "pkg.json"), "--out", str(tmp / "out")])[1],
        must_mention=("mass",), outputs=("out",))
    add("pickup: non-numeric tightness", 5, lambda tmp: [
        "pickup", "--package", str(_package(tmp, testbed={**HIDDEN, "tightness": "loose"})),
        "--out", str(tmp / "out")], must_mention=("tightness",), outputs=("out",))

    def nested(tmp: Path) -> list[str]:
        model = tmp / "model"
        shutil.copytree(_default_model(), model)
        (model / "model.json").write_text("[" * 100000 + "]" * 100000)
        return ["plan", "--observation", str(_pickup(tmp) / "observation.json"), "--path",
                "tau1", "--model", str(model), "--out", str(tmp / "p.csv")]
    add("plan: deeply nested model.json", 5, nested, outputs=("p.csv",))

    # 6. caps
    add("execute: --repeats 1e9", 6, lambda tmp: [
        "execute", "--pickup", str(_pickup(tmp)), "--trajectory",
        str(_trajectory(tmp, [0.0, 1.0], np.repeat(_start_pose()[None], 2, axis=0))),
        "--repeats", "1000000000"], must_mention=("repeats",))
    add("execute: a 1e6 s trajectory", 6, lambda tmp: [
        "execute", "--pickup", str(_pickup(tmp)), "--trajectory",
        str(_trajectory(tmp, [0.0, 1e6], np.repeat(_start_pose()[None], 2, axis=0)))],
        must_mention=("600 s",))

    def many_waypoints(tmp: Path) -> list[str]:
        # tau1's straight line, sampled at 1000 waypoints 0.8 mm apart
        ys = np.linspace(-0.4, 0.4, 1000)
        task = {"name": "dense", "waypoints": [
            {"position_m": [0.6, float(y), 0.25], "rpy_deg": [180.0, 0.0, 180.0]} for y in ys]}
        (tmp / "task.json").write_text(json.dumps(task))
        return ["plan", "--observation", str(_pickup(tmp) / "observation.json"), "--path",
                str(tmp / "task.json"), "--out", str(tmp / "p.csv")]
    add("plan: a 1000-waypoint task", 6, many_waypoints, must_mention=("waypoint",),
        outputs=("p.csv",))

    # 7. overwriting
    def own_obs(tmp: Path) -> list[str]:
        obs = _pickup(tmp) / "observation.json"
        return ["plan", "--observation", str(obs), "--path", "tau1", "--out", str(obs)]
    add("plan: --out is its own observation.json", 7, own_obs)

    def existing(tmp: Path) -> list[str]:
        (tmp / "p.json").write_text("keep")
        return ["plan", "--observation", str(_pickup(tmp) / "observation.json"), "--path",
                "tau1", "--out", str(tmp / "p.json")]
    add("plan: --out exists, no --overwrite", 7, existing, must_mention=("overwrite",))

    # 8. coercion and plausibility
    for value in ('"1.4"', "true"):
        add(f"pickup: mass_kg {value}", 8, lambda tmp, value=value: (
            (tmp / "pkg.json").write_text(json.dumps(P19).replace('"mass_kg": 1.6',
                                                                  f'"mass_kg": {value}')),
            ["pickup", "--package", str(tmp / "pkg.json"), "--out", str(tmp / "out")])[1],
            must_mention=("mass",), outputs=("out",))
    add("plan: mass estimate 1e-12 kg", 8, lambda tmp: [
        "plan", "--observation", str(_observation_from(_pickup(tmp), mass_estimate_kg=1e-12)),
        "--path", "tau1", "--out", str(tmp / "p.csv")], must_mention=("mass",),
        outputs=("p.csv",))
    add("plan: mass estimate 3x the spec's", 8, lambda tmp: [
        "plan", "--observation", str(_observation_from(_pickup(tmp), mass_estimate_kg=4.8)),
        "--path", "tau1", "--out", str(tmp / "p.csv")], must_mention=("mass",),
        outputs=("p.csv",))
    add("pickup: name with a newline", 8, lambda tmp: [
        "pickup", "--package", str(_package(tmp, name="P19\nerror: injected")),
        "--out", str(tmp / "out")], must_mention=("name",), outputs=("out",))
    def cloud_elsewhere(tmp: Path, absolute: bool) -> list[str]:
        pk = _pickup(tmp)
        obs = json.loads((pk / "observation.json").read_text())
        (tmp / "outside").mkdir()
        shutil.copy(pk / obs["point_cloud"], tmp / "outside" / "cloud.ply")
        where = str(tmp / "outside" / "cloud.ply") if absolute else "../outside/cloud.ply"
        return ["plan", "--observation", str(_observation_from(pk, point_cloud=where)),
                "--path", "tau1", "--out", str(tmp / "p.csv")]
    for absolute in (False, True):
        add(f"plan: point_cloud outside the pickup folder ({'absolute' if absolute else '..'})",
            8, lambda tmp, absolute=absolute: cloud_elsewhere(tmp, absolute),
            must_mention=("point_cloud",), outputs=("p.csv",))

    # 9. model files
    for key, value in (("kappa", 1e6), ("amplitude_max_rad", -1.0)):
        add(f"plan: model.json {key} = {value}", 9, lambda tmp, key=key, value=value: [
            "plan", "--observation", str(_pickup(tmp) / "observation.json"), "--path", "tau1",
            "--model", str(_model_with(tmp, key, value)), "--out", str(tmp / "p.csv")],
            must_mention=(key,), outputs=("p.csv",))

    # 10. silent nonsense
    def mm_cloud(tmp: Path) -> list[str]:
        pts = np.random.default_rng(0).uniform(-250, 250, (5000, 3))
        pts[:, 2] = 0.0
        p = tmp / "mm.ply"
        p.write_text(f"ply\nformat ascii 1.0\nelement vertex {len(pts)}\nproperty float x\n"
                     "property float y\nproperty float z\nend_header\n"
                     + "\n".join(" ".join(f"{v:.4f}" for v in r) for r in pts) + "\n")
        return ["curvature", str(p), *GRASP]
    add("curvature: a cloud in mm", 10, mm_cloud)
    add("curvature: --yaw 1e300", 10, lambda tmp: ["curvature", str(_ply(tmp, 1)), *GRASP,
                                                   "--yaw", "1e300"], must_mention=("yaw",))
    add("plan: --threshold 0.01", 10, lambda tmp: [
        "plan", "--observation", str(_pickup(tmp) / "observation.json"), "--path", "tau1",
        "--threshold", "0.01", "--out", str(tmp / "p.csv")], must_mention=("threshold",),
        outputs=("p.csv",))
    return c


# ------------------------------------------------------------------ running
def _limit() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (LIMIT_BYTES, LIMIT_BYTES))


def run_case(case: Case) -> dict[str, object]:
    tmp = Path(tempfile.mkdtemp(prefix="fosplan-hostile-"))
    try:
        try:
            argv = case.setup(tmp)
        except Exception as exc:  # the case's own files could not be built
            return {"case": case.name, "item": case.item, "passed": False,
                    "verdict": f"setup failed: {exc!r}"}
        before = {p.name for p in tmp.iterdir()}
        t0 = time.perf_counter()
        proc = subprocess.Popen([FOSPLAN, *argv], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, preexec_fn=_limit, cwd=tmp)
        try:
            out, err = proc.communicate(timeout=TIMEOUT_S)
            code = proc.returncode
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGKILL)
            out, err = proc.communicate()
            code = None
        wall = time.perf_counter() - t0
        rss_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
        text = (out + err).decode(errors="replace")
        left = [o for o in case.outputs if (tmp / o).exists() and o not in before]
        problems = []
        if code is None:
            problems.append(f"hung (> {TIMEOUT_S:g} s)")
        elif code != case.expect:
            problems.append(f"exit {code}, expected {case.expect}")
        if "Traceback" in text:
            problems.append("traceback")
        if "MemoryError" in text:
            problems.append("MemoryError")
        missing = [w for w in case.must_mention if w.lower() not in text.lower()]
        if missing and code == case.expect:
            problems.append(f"message does not name {missing}")
        if wall > MAX_TIME_S:
            problems.append(f"{wall:.1f} s")
        if left:
            problems.append(f"left {left}")
        first = next((ln.strip() for ln in text.splitlines() if ln.strip()), "")
        return {"case": case.name, "item": case.item, "exit": code, "wall_s": round(wall, 2),
                "rss_mb": round(rss_mb), "passed": not problems,
                "verdict": "; ".join(problems) or "clean", "message": first[:160]}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default=None, help="run the cases whose name holds this")
    ap.add_argument("--out", type=Path, default=None, help="Markdown table to write")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    cases = [c for c in _cases() if args.only is None or args.only in c.name]
    rows = []
    for case in cases:
        # one child at a time: RUSAGE_CHILDREN is the largest child so far, so run each
        # case in its own runner process to measure its own peak
        if len(cases) > 1:
            res = subprocess.run([sys.executable, __file__, "--only", case.name, "--json"],
                                 capture_output=True, text=True)
            try:
                row = json.loads(res.stdout.strip().splitlines()[-1])[0]
            except (IndexError, ValueError):
                row = {"case": case.name, "item": case.item, "passed": False,
                       "verdict": f"runner failed: {res.stderr[-200:]}"}
        else:
            row = run_case(case)
        rows.append(row)
        if not args.json:
            print(f"{'ok  ' if row['passed'] else 'FAIL'} [{row['item']}] {row['case']}: "
                  f"{row['verdict']} ({row.get('exit')}, {row.get('wall_s')} s, "
                  f"{row.get('rss_mb')} MB) {row.get('message', '')}", flush=True)
    if args.json:
        print(json.dumps(rows))
    passed = sum(bool(r["passed"]) for r in rows)
    if not args.json:
        print(f"{passed} of {len(rows)} cases refused cleanly")
    if args.out:
        lines = ["| item | case | exit | s | MB | verdict | first line of output |",
                 "| --- | --- | --- | --- | --- | --- | --- |"]
        lines += [f"| {r['item']} | {r['case']} | {r.get('exit')} | {r.get('wall_s')} | "
                  f"{r.get('rss_mb')} | {r['verdict']} | "
                  f"{str(r.get('message', '')).replace('|', '/')} |" for r in rows]
        lines.append(f"\n{passed} of {len(rows)} cases refused cleanly.")
        args.out.write_text("\n".join(lines) + "\n")
    return 0 if passed == len(rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
