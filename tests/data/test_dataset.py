"""Parquet datasets: exact round trip, atomic writes, clear errors for bad folders."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from fosplan.core import PackageSpec
from fosplan.data import VacuumDerating
from fosplan.data.dataset import (
    DATASET_VERSION,
    DERATING_COLUMNS,
    READABLE_VERSIONS,
    read_dataset,
    write_dataset,
)
from fosplan.data.recording import PackageObservation, Recording
from fosplan.errors import FileFormatError, ValidationError
from fosplan.planning import min_jerk_move
from fosplan.robot import Robot

ROBOT = Robot()


def _recording(eid: str, *, dropped: bool = False, seed: int = 0, traj=None,
               scale: float = 0.5, derating: VacuumDerating | None = None) -> Recording:
    rng = np.random.default_rng(seed)
    q0 = np.deg2rad([0, 30, 0, -90, 0, 60, 0])
    if traj is None:
        traj = min_jerk_move(q0, q0 + np.deg2rad([20, 5, 0, 10, 0, -5, 30]), ROBOT.limits,
                             scale=scale)
    t = np.arange(0, traj.duration, 1 / 240)
    q, qd, qdd = traj.sample(t)
    tcp = ROBOT.tcp_motion(q, qd, qdd)
    theta = 0.3 + 0.01 * rng.normal(size=(t.size, 4))
    drop = float(t[t.size // 2]) if dropped else None
    if dropped:
        theta[t >= drop] = np.nan
    spec = PackageSpec("P8", 1.5, [0.30, 0.25], [0.16, 0.14, 0.05], [0.09, 0.065, 0.09, 0.065])
    obs = PackageObservation(spec, 1.5 * (1 + 0.02 * rng.normal()),
                             point_cloud=rng.normal(size=(50, 3)) * 0.1)
    return Recording(t=t, curvature=theta, tcp=tcp, trajectory=traj, dropped=dropped,
                     drop_time_s=drop, observation=obs, wrench=rng.normal(size=(t.size, 6)),
                     experiment_id=eid, metadata={"seed": seed}, derating=derating)


def _same(a: Recording, b: Recording) -> None:
    np.testing.assert_array_equal(a.t, b.t)
    np.testing.assert_array_equal(a.curvature, b.curvature)
    np.testing.assert_array_equal(a.tcp.position, b.tcp.position)
    np.testing.assert_allclose(a.tcp.rotation, b.tcp.rotation, atol=1e-15)  # via quaternion
    np.testing.assert_array_equal(a.tcp.linear_acceleration, b.tcp.linear_acceleration)
    np.testing.assert_array_equal(a.trajectory.q, b.trajectory.q)
    np.testing.assert_array_equal(a.wrench, b.wrench)
    np.testing.assert_array_equal(a.observation.point_cloud, b.observation.point_cloud)
    assert a.observation.spec == b.observation.spec
    assert a.observation.mass_estimate_kg == b.observation.mass_estimate_kg
    assert (a.dropped, a.drop_time_s, a.experiment_id) == (b.dropped, b.drop_time_s,
                                                          b.experiment_id)
    assert dict(a.metadata) == dict(b.metadata)
    assert a.derating == b.derating


def test_round_trip_is_exact_and_trajectories_are_shared(tmp_path: Path) -> None:
    first = _recording("e0")
    recs = [first, _recording("e1", dropped=True, seed=1, traj=first.trajectory),
            _recording("e2", seed=2, scale=0.4)]
    out = write_dataset(tmp_path / "ds", recs, metadata={"campaign": "test"})
    ds = read_dataset(out)
    assert len(ds) == 3
    assert ds.header["n_trajectories"] == 2  # e0 and e1 share one
    assert ds.header["metadata"] == {"campaign": "test"}
    for a, b in zip(recs, ds.recordings(), strict=True):
        _same(a, b)
    assert set(ds.experiments["dropped"]) == {True, False}
    assert sorted(p.name for p in out.iterdir()) == [
        "clouds.parquet", "dataset.json", "experiments.parquet", "frames.parquet",
        "trajectories.parquet"]


def test_measured_margins_round_trip_and_version_1_reads_without_them(tmp_path: Path) -> None:
    import pyarrow.parquet as pq

    assert DATASET_VERSION == 2 and READABLE_VERSIONS == (1, 2)
    recs = [_recording("held", derating=VacuumDerating(0.4453125, "bracketed")),
            _recording("none", seed=1),
            _recording("drop", dropped=True, seed=2,
                       derating=VacuumDerating(1.0, "drops_at_full")),
            _recording("tight", seed=3,
                       derating=VacuumDerating(0.5, "holds_at_min", 0.5, 0.9, 0.02))]
    out = write_dataset(tmp_path / "ds", recs)
    ds = read_dataset(out)
    assert ds.header["version"] == 2
    for a, b in zip(recs, ds.recordings(), strict=True):
        _same(a, b)
    exp = ds.experiments
    assert list(exp["derating_status"].fillna("-")) == ["bracketed", "-", "drops_at_full",
                                                        "holds_at_min"]
    assert np.isnan(exp["critical_vacuum_fraction"][1])
    assert exp["derating_upper"][3] == 0.9
    # no derated experiment at all: the columns are still there
    ds2 = read_dataset(write_dataset(tmp_path / "plain", [_recording("a")]))
    assert set(DERATING_COLUMNS) <= set(ds2.experiments.columns)
    assert ds2.recording(0).derating is None
    # a version-1 dataset (written before the measured margins) reads with derating None
    old = tmp_path / "ds"
    table = pq.read_table(old / "experiments.parquet")
    table = table.drop_columns(DERATING_COLUMNS)
    pq.write_table(table.replace_schema_metadata({b"fosplan_format": b"fosplan-dataset",
                                                  b"fosplan_version": b"1"}),
                   old / "experiments.parquet")
    header = json.loads((old / "dataset.json").read_text())
    (old / "dataset.json").write_text(json.dumps({**header, "version": 1}))
    v1 = read_dataset(old)
    assert [r.derating for r in v1.recordings()] == [None] * 4
    _same(recs[1], v1.recording("none"))
    # a version-2 table that lost the columns is an error naming them
    (old / "dataset.json").write_text(json.dumps({**header, "version": 2}))
    with pytest.raises(FileFormatError, match="experiments.parquet: lacks columns "
                       r"\['derating_status'"):
        read_dataset(old)


def test_bad_stored_derating_is_a_file_error(tmp_path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    out = write_dataset(tmp_path / "ds", [_recording("a", derating=VacuumDerating(
        0.5, "bracketed"))])
    path = out / "experiments.parquet"
    table = pq.read_table(path)
    i = table.column_names.index("derating_status")
    table = table.set_column(i, "derating_status", pa.array(["slipped"]))
    pq.write_table(table, path)
    with pytest.raises(FileFormatError, match=r"experiments.parquet: experiment 'a': bad "
                       r"derating: status = 'slipped'"):
        read_dataset(out).recording(0)


def test_refuses_to_clobber_and_overwrites_on_request(tmp_path: Path) -> None:
    out = write_dataset(tmp_path / "ds", [_recording("a")])
    with pytest.raises(FileFormatError, match="is not empty"):
        write_dataset(out, [_recording("b")])
    write_dataset(out, [_recording("b"), _recording("c", seed=3)], overwrite=True)
    assert list(read_dataset(out).experiments["experiment_id"]) == ["b", "c"]
    with pytest.raises(ValidationError, match="repeated"):
        write_dataset(tmp_path / "dup", [_recording("x"), _recording("x")])
    assert not (tmp_path / "dup").exists()


def test_failed_write_leaves_nothing(tmp_path: Path) -> None:
    def gen():
        yield _recording("ok")
        raise RuntimeError("simulation crashed")

    with pytest.raises(RuntimeError, match="simulation crashed"):
        write_dataset(tmp_path / "ds", gen())
    assert list(tmp_path.iterdir()) == []
    # over an existing dataset the old one stays whole (failures in the middle of the
    # Parquet writing and of the folder swap: tests/test_failure_injection.py)
    write_dataset(tmp_path / "ds", [_recording("old")])
    with pytest.raises(RuntimeError, match="simulation crashed"):
        write_dataset(tmp_path / "ds", gen(), overwrite=True)
    assert [r.experiment_id for r in read_dataset(tmp_path / "ds").recordings()] == ["old"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]


def test_truncated_foreign_and_versioned_files(tmp_path: Path) -> None:
    out = write_dataset(tmp_path / "ds", [_recording("a"), _recording("b", seed=1)])
    frames = out / "frames.parquet"
    data = frames.read_bytes()
    frames.write_bytes(data[: len(data) // 2])
    with pytest.raises(FileFormatError, match=r"frames.parquet: not a readable Parquet file"):
        read_dataset(out)
    frames.write_bytes(data)
    pd.DataFrame({"a": [1, 2]}).to_parquet(out / "clouds.parquet")
    with pytest.raises(FileFormatError, match=r"clouds.parquet: is not a table of a "
                       r"fosplan-dataset \(foreign file\)"):
        read_dataset(out)
    out = write_dataset(tmp_path / "ds2", [_recording("a")])
    header = json.loads((out / "dataset.json").read_text())
    header["version"] = 7
    (out / "dataset.json").write_text(json.dumps(header))
    with pytest.raises(FileFormatError, match="format version 7; this fosplan reads versions "
                       "1, 2"):
        read_dataset(out)
    (out / "dataset.json").unlink()
    with pytest.raises(FileFormatError, match="dataset.json: missing"):
        read_dataset(out)
    with pytest.raises(FileFormatError, match="is not a folder"):
        read_dataset(tmp_path / "nowhere")


def test_frame_count_mismatch_is_reported(tmp_path: Path) -> None:
    import pyarrow.parquet as pq

    out = write_dataset(tmp_path / "ds", [_recording("a")])
    table = pq.read_table(out / "frames.parquet")
    pq.write_table(table.slice(0, table.num_rows - 3), out / "frames.parquet")
    with pytest.raises(FileFormatError, match=r"experiment 'a' has \d+ frames, expected \d+"):
        read_dataset(out)


def test_recording_pickles_for_worker_processes() -> None:
    import pickle

    rec = _recording("p", dropped=True)
    back = pickle.loads(pickle.dumps(rec))
    _same(rec, back)
    with pytest.raises(TypeError):
        back.metadata["seed"] = 5  # still read-only after the trip


def _mixed_recordings() -> list[Recording]:
    """Shared and distinct trajectories and clouds, a drop, a derating, a missing wrench."""
    first = _recording("e0")
    second = _recording("e1", dropped=True, seed=1, traj=first.trajectory,
                        derating=VacuumDerating(0.62, "bracketed", 0.3, 1.0, 0.01))
    shared = Recording(t=first.t, curvature=first.curvature, tcp=first.tcp,
                       trajectory=first.trajectory, dropped=False, drop_time_s=None,
                       observation=first.observation, wrench=None, experiment_id="e2",
                       metadata={"note": "same cloud, no wrench"})
    return [first, second, shared, _recording("e3", seed=2, scale=0.3)]


@pytest.mark.parametrize("engine", ["arrow", "pandas"])
def test_engines_write_the_same_files(tmp_path: Path, engine: str) -> None:
    # the Arrow builder is checked against the pandas reference byte for byte: same
    # schema, same values (NaN stored as null), same encoding
    recs = _mixed_recordings()
    ref = write_dataset(tmp_path / "ref", recs, metadata={"k": 1}, engine="pandas")
    out = write_dataset(tmp_path / engine, recs, metadata={"k": 1}, engine=engine)
    for name in ("experiments", "frames", "trajectories", "clouds"):
        assert (out / f"{name}.parquet").read_bytes() == (ref / f"{name}.parquet").read_bytes()
    assert json.loads((out / "dataset.json").read_text()) == json.loads(
        (ref / "dataset.json").read_text())
    back = read_dataset(out)
    for rec in recs:
        _same(rec, back.recording(rec.experiment_id))


def test_arrow_engine_falls_back_without_clouds(tmp_path: Path) -> None:
    # no cloud at all: the column types come from pandas' inference, so the reference
    # builds the tables; the files still read back
    rec = _recording("a")
    bare = Recording(t=rec.t, curvature=rec.curvature, tcp=rec.tcp, trajectory=rec.trajectory,
                     dropped=False, drop_time_s=None,
                     observation=PackageObservation(rec.observation.spec, 1.5),
                     wrench=rec.wrench, experiment_id="bare")
    a = write_dataset(tmp_path / "a", [bare])
    b = write_dataset(tmp_path / "b", [bare], engine="pandas")
    for name in ("experiments", "frames", "trajectories", "clouds"):
        assert (a / f"{name}.parquet").read_bytes() == (b / f"{name}.parquet").read_bytes()
    assert read_dataset(a).recording("bare").observation.point_cloud is None


def test_unknown_engine_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValidationError, match="engine = 'polars'"):
        write_dataset(tmp_path / "x", [_recording("a")], engine="polars")
