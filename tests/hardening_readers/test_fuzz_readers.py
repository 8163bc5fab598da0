"""Fuzz tests of every reader of the data layer and the virtual cell's files.

Each reader gets random bytes, truncated and bit-flipped copies of a valid file,
headers declaring huge counts and JSON documents with values of the wrong type. Every
example must end in a :class:`~fosplan.errors.FosplanError` (or read a file the
mutation left valid), never another exception; within the hypothesis deadline; and
leave no file behind (the folder holds exactly what it held before the read).
"""

from __future__ import annotations

import json
import shutil
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from datetime import timedelta
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fosplan.core.io import parse_json
from fosplan.data import read_dataset, read_mocap_run, read_point_cloud, write_point_cloud
from fosplan.data.artifact import read_artifact
from fosplan.data.npz import load_npz
from fosplan.data.observation import read_observation
from fosplan.errors import FileFormatError, FosplanError
from fosplan.testbed.files import read_package_file, read_pickup

#: Few examples per reader (the suite runs in ``make test``); a deadline well above a
#: refused read (milliseconds) and a valid pickup read (about 50 ms); no database.
FUZZ = settings(max_examples=30, deadline=timedelta(seconds=3), database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])

pytestmark = pytest.mark.timeout(300)

JSON_SCALARS = (st.none() | st.booleans() | st.integers(-(2**70), 2**70)
                | st.floats(allow_nan=False, allow_infinity=False) | st.text(max_size=12))
JSON_VALUES = st.recursive(JSON_SCALARS, lambda inner: st.lists(inner, max_size=4)
                           | st.dictionaries(st.text(max_size=8), inner, max_size=4),
                           max_leaves=12)


@contextmanager
def sandbox(source: Path | None = None) -> Iterator[Path]:
    """A fresh folder (a copy of ``source`` when given), removed afterwards."""
    root = Path(tempfile.mkdtemp(prefix="fosplan-fuzz-"))
    try:
        if source is not None:
            dst = root / source.name
            (shutil.copytree if source.is_dir() else shutil.copy)(source, dst)
        yield root
    finally:
        shutil.rmtree(root, ignore_errors=True)


def _listing(root: Path) -> list[tuple[str, int]]:
    return sorted((str(p.relative_to(root)), p.stat().st_size if p.is_file() else -1)
                  for p in root.rglob("*"))


def read_cleanly(read: Callable[[], Any], root: Path) -> None:
    """Run a reader: a FosplanError or a result, and the folder left exactly as it was."""
    before = _listing(root)
    try:
        read()
    except FosplanError:
        pass
    assert _listing(root) == before


def mutate(data: bytes, cut: int, flips: list[tuple[int, int]]) -> bytes:
    out = bytearray(data[: min(cut, len(data))])
    for i, b in flips:
        if out:
            out[i % len(out)] = b
    return bytes(out)


MUTATIONS = st.tuples(st.integers(0, 1 << 20),
                      st.lists(st.tuples(st.integers(0, 1 << 20), st.integers(0, 255)),
                               max_size=6))


# ------------------------------------------------------------------ fixtures


@pytest.fixture(scope="module")
def cloud_files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, bytes]:
    d = tmp_path_factory.mktemp("clouds")
    pts = np.random.default_rng(0).normal(size=(40, 3))
    out = {}
    for suffix in (".ply", ".pcd"):
        for binary in (True, False):
            p = d / f"c{suffix}"
            write_point_cloud(p, pts, binary=binary)
            out[f"{suffix}-{'binary' if binary else 'ascii'}"] = p.read_bytes()
    return out


@pytest.fixture(scope="module")
def cell():
    from fosplan.testbed import VirtualCell

    return VirtualCell()


@pytest.fixture(scope="module")
def mocap_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A valid five-frame MoCap run ``RUN.npz`` + ``RUN.json``."""
    d = tmp_path_factory.mktemp("mocap")
    n = 5
    z3, z6 = np.zeros((n, 3)), np.zeros((n, 6))
    np.savez(d / "RUN.npz", t=np.arange(n) / 240.0, tool_pos=z3,
             tool_quat_xyzw=np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)), tool_vel=z6, tool_acc=z6,
             object_pos=z3, object_vel=z3, object_acc=z3, marker_xyz=np.zeros((n, 3)),
             marker_offsets=np.arange(n + 1), suction_cup_pos0=np.zeros(3))
    levels = dict.fromkeys(("package_size", "object_size", "object_mass", "velocity",
                            "final_orientation"), "low")
    (d / "RUN.json").write_text(json.dumps({
        "run": "RUN", "source": "fuzz", "frame_rate_hz": 240.0, "n_frames": n,
        "duration_s": (n - 1) / 240.0, "total_mass_kg": 0.5, "envelope_mass_kg": 0.1,
        "inner_object_mass_kg": 0.4, "envelope_dims_m": [0.25, 0.3], "inner_object": "disc",
        "inner_object_diameter_m": 0.1, "levels": levels, "outcome": "success"}))
    read_mocap_run(d / "RUN.npz")
    return d


@pytest.fixture(scope="module")
def dataset_dir(tmp_path_factory: pytest.TempPathFactory, cell) -> Path:
    import dataclasses

    from fosplan.data import write_dataset
    from fosplan.planning import min_jerk_move
    from fosplan.testbed import table_one

    q0 = np.deg2rad([0, 30, 0, -90, 0, 60, 0])
    traj = min_jerk_move(q0, q0 + np.deg2rad([10, 5, 0, 5, 0, -5, 10]), cell.robot.limits,
                         scale=0.5)
    rec = cell.run(cell.pickup(table_one()["P12"], 0), traj, 0).recording
    d = tmp_path_factory.mktemp("dataset")
    return write_dataset(d / "ds", [dataclasses.replace(rec, experiment_id="a")])


# ------------------------------------------------------------------ point clouds


@FUZZ
@given(suffix=st.sampled_from([".ply", ".pcd"]), data=st.binary(max_size=600))
def test_point_cloud_random_bytes(suffix: str, data: bytes) -> None:
    with sandbox() as root:
        (root / f"c{suffix}").write_bytes(data)
        read_cleanly(lambda: read_point_cloud(root / f"c{suffix}"), root)


@FUZZ
@given(kind=st.sampled_from([".ply-binary", ".ply-ascii", ".pcd-binary", ".pcd-ascii"]),
       mutation=MUTATIONS)
def test_point_cloud_truncated_and_flipped(cloud_files: dict[str, bytes], kind: str,
                                           mutation: tuple[int, list]) -> None:
    with sandbox() as root:
        p = root / f"c{kind[:4]}"
        p.write_bytes(mutate(cloud_files[kind], *mutation))
        read_cleanly(lambda: read_point_cloud(p), root)


@FUZZ
@given(fmt=st.sampled_from(["ascii", "binary_little_endian", "binary_big_endian"]),
       counts=st.lists(st.integers(0, 2**64), min_size=1, max_size=3),
       body=st.binary(max_size=200))
def test_ply_huge_declared_counts(fmt: str, counts: list[int], body: bytes) -> None:
    header = f"ply\nformat {fmt} 1.0\nelement vertex {counts[0]}\nproperty float x\n" \
             "property float y\nproperty float z\n"
    header += "".join(f"element face {c}\nproperty list uchar int v\n" for c in counts[1:])
    with sandbox() as root:
        (root / "c.ply").write_bytes(header.encode() + b"end_header\n" + body)
        read_cleanly(lambda: read_point_cloud(root / "c.ply"), root)


@FUZZ
@given(data=st.sampled_from(["ascii", "binary", "binary_compressed"]),
       points=st.integers(0, 2**40), count=st.integers(0, 10**7),
       body=st.binary(max_size=200))
def test_pcd_huge_declared_counts(data: str, points: int, count: int, body: bytes) -> None:
    header = (f"VERSION 0.7\nFIELDS x y z n\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 {count}\n"
              f"WIDTH {points}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {points}\n"
              f"DATA {data}\n")
    with sandbox() as root:
        (root / "c.pcd").write_bytes(header.encode() + body)
        read_cleanly(lambda: read_point_cloud(root / "c.pcd"), root)


# ------------------------------------------------------------------ JSON inputs


@FUZZ
@given(text=st.text(alphabet=st.sampled_from(list('{}[]":,0123456789.eE+-aNIfinty \\nul')),
                    max_size=120))
def test_parse_json_random_text(text: str) -> None:
    try:
        parse_json(text, "doc.json")
    except FosplanError:
        pass


@FUZZ
@given(key=st.sampled_from(["name", "mass_kg", "envelope_m", "content_m", "edge_distances_m",
                            "grasp_point_m", "testbed", "extra"]), value=JSON_VALUES)
def test_package_file_wrong_types(key: str, value: Any) -> None:
    doc = {"name": "box", "mass_kg": 1.4, "envelope_m": [0.34, 0.28],
           "content_m": [0.3, 0.24, 0.05], "edge_distances_m": 0.09, key: value}
    with sandbox() as root:
        (root / "p.json").write_text(json.dumps(doc))
        read_cleanly(lambda: read_package_file(root / "p.json"), root)


@FUZZ
@given(key=st.sampled_from(["bending_rigidity_nm", "tightness", "damping_ratio",
                            "seal_quality", "inertia_factor", "rigid"]), value=JSON_VALUES)
def test_package_file_hidden_parameters_wrong_types(key: str, value: Any) -> None:
    hidden = {"bending_rigidity_nm": 0.05, "tightness": 0.5, "damping_ratio": 0.3,
              "seal_quality": 0.9, key: value}
    doc = {"name": "box", "mass_kg": 1.4, "envelope_m": [0.34, 0.28],
           "content_m": [0.3, 0.24, 0.05], "edge_distances_m": 0.09, "testbed": hidden}
    with sandbox() as root:
        (root / "p.json").write_text(json.dumps(doc))
        read_cleanly(lambda: read_package_file(root / "p.json"), root)


@FUZZ
@given(data=st.binary(max_size=300))
def test_package_file_random_bytes(data: bytes) -> None:
    with sandbox() as root:
        (root / "p.json").write_bytes(data)
        read_cleanly(lambda: read_package_file(root / "p.json"), root)


@FUZZ
@given(key=st.sampled_from(["format", "version", "package", "mass_estimate_kg", "point_cloud",
                            "point_cloud_sha256", "point_cloud_frame", "pickup_id", "other"]),
       value=JSON_VALUES)
def test_observation_wrong_types(pickup_dir: Path, key: str, value: Any) -> None:
    with sandbox(pickup_dir) as root:
        obs = root / pickup_dir.name / "observation.json"
        doc = json.loads(obs.read_text())
        doc[key] = value
        obs.write_text(json.dumps(doc))
        read_cleanly(lambda: read_observation(obs), root)


@FUZZ
@given(which=st.sampled_from(["observation.json", "testbed-instance.json", "cloud.ply"]),
       mutation=MUTATIONS)
def test_pickup_folder_truncated_and_flipped(pickup_dir: Path, cell, which: str,
                                             mutation: tuple[int, list]) -> None:
    with sandbox(pickup_dir) as root:
        target = root / pickup_dir.name / which
        target.write_bytes(mutate(target.read_bytes(), *mutation))
        read_cleanly(lambda: read_pickup(target.parent, cell), root)


@FUZZ
@given(key=st.sampled_from(["format", "version", "pickup_id", "observation_sha256", "seed",
                            "prior", "package", "hidden", "note", "other"]), value=JSON_VALUES)
def test_pickup_instance_wrong_types(pickup_dir: Path, cell, key: str, value: Any) -> None:
    with sandbox(pickup_dir) as root:
        inst = root / pickup_dir.name / "testbed-instance.json"
        doc = json.loads(inst.read_text())
        doc[key] = value
        inst.write_text(json.dumps(doc))
        read_cleanly(lambda: read_pickup(inst.parent, cell), root)


# ------------------------------------------------------------------ archives


@FUZZ
@given(which=st.sampled_from(["model.json", "arrays.npz"]), mutation=MUTATIONS)
def test_artifact_truncated_and_flipped(small_artifact: Path, which: str,
                                        mutation: tuple[int, list]) -> None:
    with sandbox(small_artifact) as root:
        target = root / small_artifact.name / which
        target.write_bytes(mutate(target.read_bytes(), *mutation))
        read_cleanly(lambda: read_artifact(target.parent, "demo-kind"), root)


@FUZZ
@given(key=st.sampled_from(["format", "kind", "format_version", "params", "arrays",
                            "arrays_sha256", "sha256"]), value=JSON_VALUES)
def test_artifact_manifest_wrong_types(small_artifact: Path, key: str, value: Any) -> None:
    with sandbox(small_artifact) as root:
        m = root / small_artifact.name / "model.json"
        doc = json.loads(m.read_text())
        doc[key] = value
        m.write_text(json.dumps(doc))
        read_cleanly(lambda: read_artifact(m.parent, "demo-kind"), root)


@FUZZ
@given(data=st.binary(max_size=400), prefix=st.sampled_from([b"", b"PK\x03\x04",
                                                              b"\x93NUMPY"]))
def test_load_npz_random_bytes(data: bytes, prefix: bytes) -> None:
    try:
        load_npz(prefix + data, "x.npz")
    except FosplanError:
        pass


@FUZZ
@given(which=st.sampled_from(["RUN.npz", "RUN.json"]), mutation=MUTATIONS)
def test_mocap_run_truncated_and_flipped(mocap_run: Path, which: str,
                                         mutation: tuple[int, list]) -> None:
    with sandbox(mocap_run) as root:
        target = root / mocap_run.name / which
        target.write_bytes(mutate(target.read_bytes(), *mutation))
        read_cleanly(lambda: read_mocap_run(target.parent / "RUN.npz"), root)


@FUZZ
@given(key=st.sampled_from(["run", "frame_rate_hz", "n_frames", "duration_s", "total_mass_kg",
                            "envelope_dims_m", "levels", "outcome"]), value=JSON_VALUES)
def test_mocap_metadata_wrong_types(mocap_run: Path, key: str, value: Any) -> None:
    with sandbox(mocap_run) as root:
        meta = root / mocap_run.name / "RUN.json"
        doc = json.loads(meta.read_text())
        doc[key] = value
        meta.write_text(json.dumps(doc))
        read_cleanly(lambda: read_mocap_run(meta.with_suffix(".npz")), root)


@settings(FUZZ, max_examples=15)
@given(which=st.sampled_from(["dataset.json", "experiments.parquet", "frames.parquet",
                              "clouds.parquet"]), mutation=MUTATIONS)
def test_dataset_truncated_and_flipped(dataset_dir: Path, which: str,
                                       mutation: tuple[int, list]) -> None:
    with sandbox(dataset_dir) as root:
        target = root / dataset_dir.name / which
        target.write_bytes(mutate(target.read_bytes(), *mutation))

        def read() -> None:
            for rec in read_dataset(target.parent).recordings():
                assert rec.n_frames > 0

        read_cleanly(read, root)


def test_dataset_with_a_column_name_that_is_not_utf8(dataset_dir: Path) -> None:
    # a flipped byte in a Parquet footer's column name (found by the fuzz test above):
    # the schema still parses, the name does not decode; the reader names the file
    with sandbox(dataset_dir) as root:
        target = root / dataset_dir.name / "experiments.parquet"
        data = target.read_bytes()
        at = data.find(b"experiment_id")  # the schema's first element of that name
        assert at > 0
        target.write_bytes(data[:at] + b"\x80" + data[at + 1:])
        with pytest.raises(FileFormatError, match="experiments.parquet"):
            read_dataset(target.parent)
