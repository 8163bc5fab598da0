"""Round trip of real MoCap runs through C3D files and ROS bags, measured on Model 1 and 2.

Every run of the shared recordings (or those named) is written as a C3D file
(``fosplan.data.c3d.write_c3d``) and as a rosbag2 MCAP bag
(``fosplan.data.rosbag_import.write_mocap_bag``), imported back, and the three sets
(original, from C3D, from bags) are compared: largest position and marker errors,
the RMS difference of the re-derived tool acceleration, Model 1's κ fitted on each
set (``fosplan model1 --mocap-dir``'s library call), and optionally Model 2's held-out
errors with the C3D runs as training and the bag runs as test set (``fosplan
amplitude --train C3D --test BAGS``'s library calls).

Usage::

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/import_roundtrip.py [--runs HHHHH,HHMHL]
        [--mocap-dir DIR] [--amplitude] [--json]

The velocities and accelerations of the imports are derived from the poses (central
differences, 25 Hz zero-phase Butterworth); the originals' were derived by their
publishers, so κ differs by what the two derivations make of the quasi-static rule.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from fosplan.data.c3d import AxisMarkers, C3DImport, import_c3d, write_c3d
from fosplan.data.mocap import find_mocap_dir, list_mocap_runs, read_mocap_run
from fosplan.data.mocap.build import RunInfo, write_mocap_run
from fosplan.data.rosbag_import import BagTopics, import_rosbag, write_mocap_bag

logger = logging.getLogger("import_roundtrip")

WRITTEN = C3DImport(tool=AxisMarkers("TOOL_O", "TOOL_X", "TOOL_Y"), envelope="ENV*",
                    object_label="OBJECT", cup_label="CUP")
TOPICS = BagTopics(object="/object/pose")


def convert(paths: list[Path], work: Path) -> dict[str, dict]:
    """Write each run to C3D and to a bag, import both into work/c3d and work/bag."""
    stats: dict[str, dict] = {}
    for sub in ("files", "c3d", "bag"):
        (work / sub).mkdir()
    for p in paths:
        orig = read_mocap_run(p)
        info = RunInfo.from_mapping(dict(orig.metadata))
        t0 = time.perf_counter()
        c = import_c3d(write_c3d(orig, work / "files" / f"{orig.name}.c3d"), info, WRITTEN)
        t1 = time.perf_counter()
        bag = write_mocap_bag(orig, work / "files" / f"{orig.name}.mcap", topics=TOPICS)
        b = import_rosbag(bag, info, TOPICS,
                          cup_offset_m=tuple(orig.suction_cup_in_tool_frame())).run
        t2 = time.perf_counter()
        write_mocap_run(c, work / "c3d")
        write_mocap_run(b, work / "bag")
        row = {}
        for tag, r in (("c3d", c), ("bag", b)):
            row[tag] = {
                "max_pos_err_m": max(float(np.max(np.abs(getattr(r, k) - getattr(orig, k))))
                                     for k in ("tool_pos", "object_pos", "marker_xyz",
                                               "suction_cup_pos0")),
                "acc_rms_diff_m_s2": float(np.sqrt(np.mean(
                    (r.tool_acc[:, :3] - orig.tool_acc[:, :3]) ** 2))),
                "omega_rms_diff_rad_s": float(np.sqrt(np.mean(
                    (r.tool_vel[:, 3:] - orig.tool_vel[:, 3:]) ** 2))),
            }
        row["acc_rms_m_s2"] = float(np.sqrt(np.mean(orig.tool_acc[:, :3] ** 2)))
        row["seconds"] = {"c3d": t1 - t0, "bag": t2 - t1}
        stats[orig.name] = row
        logger.info("%s: %s", orig.name, row)
    return stats


def kappa(paths: list[Path]) -> dict:
    """Model 1 on the runs, as ``fosplan model1 --mocap-dir`` computes it."""
    from fosplan.evaluation.realdata import model1_on_runs

    m = model1_on_runs([read_mocap_run(p) for p in paths]).to_dict()["model1"]
    return {"kappa": m["kappa"], "kappa_ci": m["kappa_ci"], "rmse_rad": m["rmse_rad"],
            "n_samples": m["n_samples"]}


def amplitude(train: list[Path], test: list[Path]) -> dict:
    """Model 2 fitted on ``train``, scored on ``test`` (``fosplan amplitude --train --test``)."""
    from fosplan.evaluation.amplitude import evaluate_on_mocap, prepare_mocap_run

    ev = evaluate_on_mocap([prepare_mocap_run(p) for p in train],
                           [prepare_mocap_run(p) for p in test], seed=0).to_dict()
    return {"model1_kappa": ev["model1"]["kappa"], "table": ev["table"]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mocap-dir", type=Path, default=None)
    ap.add_argument("--runs", default="", help="comma-separated run names (default: all)")
    ap.add_argument("--amplitude", action="store_true",
                    help="also fit Model 2 on C3D imports and score on bag imports")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    d = args.mocap_dir or find_mocap_dir(Path(__file__))
    if d is None or not Path(d).is_dir():
        print("no MoCap recordings found (set FOSPLAN_MOCAP_DIR)", file=sys.stderr)
        return 2
    paths = list_mocap_runs(d)
    if args.runs:
        want = set(args.runs.split(","))
        paths = [p for p in paths if p.stem in want]
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        stats = convert(paths, work)
        c3d_paths = list_mocap_runs(work / "c3d")
        bag_paths = list_mocap_runs(work / "bag")
        report = {"runs": [p.stem for p in paths], "per_run": stats,
                  "model1": {"original": kappa(paths), "c3d": kappa(c3d_paths),
                             "bag": kappa(bag_paths)}}
        if args.amplitude:
            half = len(paths) // 2
            report["amplitude"] = {
                "original": amplitude(paths[:half], paths[half:]),
                "c3d_train_bag_test": amplitude(c3d_paths[:half], bag_paths[half:]),
            }
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    for name, row in stats.items():
        print(f"{name}: max position error C3D {row['c3d']['max_pos_err_m']:.2e} m, bag "
              f"{row['bag']['max_pos_err_m']:.2e} m; tool acc RMS diff "
              f"{row['c3d']['acc_rms_diff_m_s2']:.4f} m/s^2 (signal {row['acc_rms_m_s2']:.3f})")
    for tag, m in report["model1"].items():
        print(f"Model 1 on {tag:8}: κ = {m['kappa']:.4f} (95% CI {m['kappa_ci'][0]:.4f}.."
              f"{m['kappa_ci'][1]:.4f}), RMSE {m['rmse_rad']:.4f} rad, {m['n_samples']} samples")
    if args.amplitude:
        for tag, a in report["amplitude"].items():
            test = a["table"]["sindy"].get("test", {})
            mse, mae = test.get("mse", float("nan")), test.get("mae", float("nan"))
            print(f"Model 2 {tag}: κ {a['model1_kappa']:.4f}, SINDy test MSE {mse:.4f} "
                  f"MAE {mae:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
