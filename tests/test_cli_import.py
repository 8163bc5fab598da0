"""``fosplan import c3d|rosbag`` end to end, and imported runs going into Model 1 and 2."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.spatial.transform import Rotation

from fosplan.cli.root import main
from fosplan.data.c3d import write_c3d
from fosplan.data.mocap import MocapRun, list_mocap_runs, read_mocap_run
from fosplan.data.mocap.build import RunInfo, write_mocap_run
from fosplan.data.rosbag_import import BagTopics, write_mocap_bag


def run_cli(args: list[str]) -> tuple[int, str, str]:
    """``fosplan ARGS`` through the entry point: exit code, stdout, stderr."""
    with CliRunner().isolation() as streams:
        try:
            main(args)
        except SystemExit as exc:
            code = exc.code
        out, err = (s.getvalue().decode(errors="replace") for s in streams[:2])
    return int(code or 0), out, err


def tilting_run(synthetic_mocap, name: str, rate_rad_s: float, n: int = 360) -> MocapRun:
    """A still tool rolling slowly about its x axis (quasi-static after 0.25 s), carrying a
    rigid sagging grid of markers: Model 1 has samples at varying tilt."""
    t = np.arange(n) / 240.0
    pos = np.tile([0.2, 0.4, -0.45], (n, 1))
    rot = Rotation.from_rotvec(t[:, None] * np.array([rate_rad_s, 0.0, 0.0]))
    gx, gz = np.meshgrid(np.linspace(-0.12, 0.12, 7), np.linspace(-0.12, 0.12, 7))
    grid = np.c_[gx.ravel(), -0.14 - 0.3 * (gx.ravel() ** 2 + gz.ravel() ** 2), gz.ravel()]
    markers = np.concatenate([rot[i].apply(grid) + pos[i] for i in range(n)])
    info = synthetic_mocap.info(name)
    zeros = np.zeros((n, 3))
    return MocapRun(name=name, t=t, tool_pos=pos, tool_quat_xyzw=rot.as_quat(),
                    tool_vel=np.c_[zeros, np.tile([rate_rad_s, 0, 0], (n, 1))],
                    tool_acc=np.zeros((n, 6)), object_pos=pos, object_vel=zeros,
                    object_acc=zeros, marker_xyz=markers,
                    marker_offsets=np.arange(0, grid.shape[0] * n + 1, grid.shape[0]),
                    suction_cup_pos0=pos[0] + rot[0].apply(synthetic_mocap.cup_tool),
                    metadata=info.metadata(t, 240.0, "synthetic"))


def _info_file(synthetic_mocap, folder: Path, name: str) -> Path:
    f = folder / f"{name}.info.json"
    f.write_text(json.dumps(synthetic_mocap.info(name).metadata(np.arange(2.0), 1.0, "synthetic")))
    return f


@pytest.fixture(scope="module")
def imported(synthetic_mocap, tmp_path_factory) -> dict[str, Path]:
    """Three tilting runs as originals, imported from C3D and imported from bags by the CLI."""
    d = tmp_path_factory.mktemp("import")
    for sub in ("orig", "c3d", "bag", "files"):
        (d / sub).mkdir()
    for name, rate in (("TILTA", 0.3), ("TILTB", -0.2), ("TILTC", 0.25)):
        run = tilting_run(synthetic_mocap, name, rate)
        write_mocap_run(run, d / "orig")
        info = _info_file(synthetic_mocap, d / "files", name)
        c3d = write_c3d(run, d / "files" / f"{name}.c3d")
        code, out, err = run_cli(["import", "c3d", str(c3d), "--out", str(d / "c3d"),
                                  "--info", str(info), "--envelope", "ENV*", "--object",
                                  "OBJECT", "--cup", "CUP", "--json"])
        assert code == 0, err
        assert json.loads(out)["frames"] == run.n_frames
        bag = write_mocap_bag(run, d / "files" / f"{name}.db3")
        offset = [f"{x:.17g}" for x in synthetic_mocap.cup_tool]
        code, out, err = run_cli(["import", "rosbag", str(bag), "--out", str(d / "bag"),
                                  "--info", str(info), "--cup-offset", *offset])
        assert code == 0, err
        assert f"wrote {d / 'bag' / name}.npz" in out
    return {k: d / k for k in ("orig", "c3d", "bag", "files")}


def test_imported_runs_are_valid_and_match(imported):
    for sub in ("c3d", "bag"):
        for p in list_mocap_runs(imported[sub]):
            a, b = read_mocap_run(p), read_mocap_run(imported["orig"] / p.name)
            assert np.max(np.abs(a.marker_xyz - b.marker_xyz)) < 1e-6
            assert np.max(np.abs(a.suction_cup_pos0 - b.suction_cup_pos0)) < 1e-6
            assert a.metadata["import"]["format"] == ("c3d" if sub == "c3d" else "rosbag")


def test_model1_kappa_of_imported_runs_equals_the_originals(imported):
    kappas = {}
    for sub in ("orig", "c3d", "bag"):
        code, out, err = run_cli(["model1", "--mocap-dir", str(imported[sub]), "--json"])
        assert code == 0, err
        kappas[sub] = json.loads(out)["model1"]["kappa"]
    # same markers to float32 precision and the same quasi-static frames (a constant
    # roll rate is differentiated exactly): κ agrees far below its own uncertainty
    assert kappas["c3d"] == pytest.approx(kappas["orig"], abs=1e-4)
    assert kappas["bag"] == pytest.approx(kappas["orig"], abs=1e-4)


def test_amplitude_trains_on_c3d_imports_and_tests_on_bag_imports(imported):
    from fosplan.evaluation.amplitude import evaluate_on_mocap, prepare_mocap_run

    def fit(train: Path, test: Path) -> dict:
        return evaluate_on_mocap([prepare_mocap_run(p) for p in list_mocap_runs(train)[:2]],
                                 [prepare_mocap_run(p) for p in list_mocap_runs(test)[2:]],
                                 seed=0).to_dict()

    orig, mixed = fit(imported["orig"], imported["orig"]), fit(imported["c3d"], imported["bag"])
    assert mixed["model1"]["kappa"] == pytest.approx(orig["model1"]["kappa"], abs=1e-4)
    assert [r["run"] for r in mixed["runs"]] == ["TILTC"]
    # the held-out errors of Model 2 agree too: the same inputs to float32 precision
    for model in mixed["table"]:
        for split, e in mixed["table"][model].items():
            assert e["mse"] == pytest.approx(orig["table"][model][split]["mse"], abs=1e-6)


def test_refusals_exit_with_code_2(imported):
    files, out = imported["files"], imported["c3d"]
    info = files / "TILTA.info.json"
    code, _, err = run_cli(["import", "c3d", str(files / "TILTA.c3d"), "--out", str(out),
                            "--info", str(info)])
    assert code == 2 and "exists; pass --overwrite" in err
    code, _, err = run_cli(["import", "rosbag", str(files / "TILTA.db3"), "--out",
                            str(out / "new"), "--info", str(info), "--markers-topic", "/m"])
    assert code == 2 and "no topic '/m' for the envelope markers; the bag holds" in err
    assert not (out / "new" / "TILTA.npz").exists()
    code, _, err = run_cli(["import", "c3d", str(files / "TILTA.c3d"), "--out",
                            str(out / "new"), "--levels", "HHX"])
    assert code == 2 and "--levels 'HHX'" in err
    code, _, err = run_cli(["import", "c3d", str(files / "TILTA.c3d"), "--out",
                            str(out / "new"), "--envelope-mass", "0.02"])
    assert code == 2 and "lacks inner_object_mass_kg" in err


def test_options_override_the_info_file_and_overwrite_replaces(imported, tmp_path):
    files = imported["files"]
    args = ["import", "c3d", str(files / "TILTA.c3d"), "--out", str(tmp_path), "--info",
            str(files / "TILTA.info.json"), "--name", "RENAMED", "--levels", "LLLLL",
            "--envelope", "ENV*", "--cup", "CUP"]
    assert run_cli(args)[0] == 0
    run = read_mocap_run(tmp_path / "RENAMED.npz")
    assert run.levels["velocity"] == "low" and run.name == "RENAMED"
    assert run_cli([*args, "--overwrite", "--cutoff", "0"])[0] == 0
    assert read_mocap_run(tmp_path / "RENAMED.npz").metadata["import"]["lowpass"] is None


@pytest.mark.slow  # about 45 s: two long real runs, three Model 1 fits
def test_real_runs_from_c3d_and_bags_give_the_original_kappa(tmp_path, mocap_dir):
    """The two real runs with many quasi-static frames, through both formats."""
    from fosplan.evaluation.realdata import model1_on_runs

    names = ("HHLLL", "HHLMH")
    origs = [read_mocap_run(mocap_dir / f"{n}.npz") for n in names]
    c3d_dir, bag_dir = tmp_path / "c3d", tmp_path / "bag"
    for run in origs:
        info = tmp_path / f"{run.name}.json"
        info.write_text(json.dumps(dict(RunInfo.from_mapping(dict(run.metadata)).metadata(
            run.t, run.frame_rate_hz, run.source))))
        f = write_c3d(run, tmp_path / f"{run.name}.c3d")
        assert run_cli(["import", "c3d", str(f), "--out", str(c3d_dir), "--info", str(info),
                        "--envelope", "ENV*", "--object", "OBJECT", "--cup", "CUP"])[0] == 0
        bag = write_mocap_bag(run, tmp_path / f"{run.name}.mcap", topics=BagTopics())
        offset = [f"{x:.17g}" for x in run.suction_cup_in_tool_frame()]
        assert run_cli(["import", "rosbag", str(bag), "--out", str(bag_dir), "--info",
                        str(info), "--cup-offset", *offset])[0] == 0
    def kappa(runs) -> float:
        return model1_on_runs(runs).to_dict()["model1"]["kappa"]

    k0, k_c3d, k_bag = kappa(origs), kappa(c3d_dir), kappa(bag_dir)
    # the derivatives are re-derived (publishers' filter vs ours), which moves a few
    # frames across the quasi-static threshold: κ may move by a small fraction of itself
    assert k_c3d == pytest.approx(k0, rel=0.05)
    assert k_bag == pytest.approx(k0, rel=0.05)
