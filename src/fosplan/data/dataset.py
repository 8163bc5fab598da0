"""Recorded experiments on disk: a versioned Parquet dataset.

A dataset is a folder::

    DIR/dataset.json          format name, version, counts, campaign metadata
    DIR/experiments.parquet   one row per experiment: package observation, outcome
    DIR/frames.parquet        240 Hz frames of every experiment: curvature, TCP motion
    DIR/trajectories.parquet  the executed joint trajectories, each stored once
    DIR/clouds.parquet        the pickup point clouds, each stored once

Columns, units and the version policy are in ``docs/data-format.md``. Writing goes
to a temporary folder beside ``DIR`` that is renamed into place when complete, so a
failed or interrupted write never leaves a half-written dataset.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from fosplan.core import PackageSpec, TcpMotion, Trajectory, rotation
from fosplan.core.io import (
    MAX_MANIFEST_BYTES,
    make_temp_dir,
    open_regular_file,
    parse_json,
    read_json_file,
    remove_stale_temp_dirs,
    replace_dir,
)
from fosplan.data.derating import VacuumDerating
from fosplan.data.recording import N_EDGES, PackageObservation, Recording
from fosplan.errors import FileFormatError, ValidationError

if TYPE_CHECKING:  # pandas is imported on first read (to_pandas) or by the reference writer
    import pandas as pd

__all__ = ["DATASET_FORMAT", "DATASET_VERSION", "ENGINES", "MAX_TABLE_BYTES", "READABLE_VERSIONS",
           "Dataset", "read_dataset", "write_dataset"]

logger = logging.getLogger(__name__)

DATASET_FORMAT = "fosplan-dataset"
#: Version written. 2 added the measured margin (the ``derating_*`` and
#: ``critical_vacuum_fraction`` columns of experiments.parquet).
DATASET_VERSION = 2
#: Versions read: a version-1 dataset reads with ``Recording.derating = None``.
READABLE_VERSIONS = (1, 2)
TABLES = ("experiments", "frames", "trajectories", "clouds")
#: Largest Parquet table of a dataset, bytes: 4 GiB. The training campaign's frames
#: table (1316 experiments at 240 Hz) is about 0.1 GB.
MAX_TABLE_BYTES = 4 << 30

_VEC = ("x", "y", "z")
FRAME_COLUMNS = (
    ["experiment_id", "t_s"]
    + [f"theta{j + 1}_rad" for j in range(N_EDGES)]
    + [f"tcp_pos_{a}_m" for a in _VEC]
    + [f"tcp_quat_{a}" for a in ("x", "y", "z", "w")]
    + [f"tcp_vel_{a}_m_s" for a in _VEC]
    + [f"tcp_angvel_{a}_rad_s" for a in _VEC]
    + [f"tcp_acc_{a}_m_s2" for a in _VEC]
    + [f"tcp_angacc_{a}_rad_s2" for a in _VEC]
    + [f"wrench_{a}" for a in ("fx_n", "fy_n", "fz_n", "mx_nm", "my_nm", "mz_nm")]
)
EXPERIMENT_COLUMNS = [
    "experiment_id", "package_name", "mass_kg", "mass_estimate_kg",
    "envelope_length_m", "envelope_width_m",
    "content_length_m", "content_width_m", "content_height_m",
    *[f"edge_distance{j + 1}_m" for j in range(N_EDGES)],
    "grasp_x_m", "grasp_y_m", "edge_directions_json",
    "trajectory_id", "cloud_id", "cloud_frame",
    "dropped", "drop_time_s", "frame_rate_hz", "n_frames", "metadata_json",
]
#: Columns of the measured margin (version 2 on): null status and NaN numbers when the
#: experiment was not derated.
DERATING_COLUMNS = [
    "derating_status", "critical_vacuum_fraction", "derating_lower", "derating_upper",
    "derating_tolerance",
]


def _hash(*arrays: np.ndarray) -> str:
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
        h.update(str(a.shape).encode())
    return h.hexdigest()[:16]


#: Table builders of :func:`write_dataset`: columns assembled with numpy straight into
#: Arrow (``"arrow"``), or one pandas frame per experiment concatenated (``"pandas"``,
#: the reference). Both write the same files.
ENGINES = ("arrow", "pandas")


def _trajectory_rows(tid: str, tr: Trajectory) -> dict[str, np.ndarray]:
    n = tr.n_joints
    rows: dict[str, Any] = {"trajectory_id": np.full(len(tr), tid), "t_s": tr.t}
    for name, arr in (("q", tr.q), ("qd", tr.qd), ("qdd", tr.qdd)):
        for i in range(n):
            rows[f"{name}{i + 1}"] = arr[:, i]
    return rows


def _frame_rows(rec: Recording) -> dict[str, np.ndarray]:
    m = rec.tcp
    quat = rotation.from_matrix(m.rotation)
    wrench = rec.wrench if rec.wrench is not None else np.full((rec.n_frames, 6), np.nan)
    blocks = [rec.curvature, m.position, quat, m.linear_velocity, m.angular_velocity,
              m.linear_acceleration, m.angular_acceleration, wrench]
    table = np.hstack(blocks)
    rows: dict[str, Any] = {"experiment_id": np.full(rec.n_frames, rec.experiment_id),
                            "t_s": rec.t}
    for k, col in enumerate(FRAME_COLUMNS[2:]):
        rows[col] = table[:, k]
    return rows


def _experiment_row(rec: Recording, tid: str, cid: str | None) -> dict[str, Any]:
    s = rec.observation.spec
    return {
        "experiment_id": rec.experiment_id,
        "package_name": s.name,
        "mass_kg": s.mass_kg,
        "mass_estimate_kg": rec.observation.mass_estimate_kg,
        "envelope_length_m": s.envelope_m[0], "envelope_width_m": s.envelope_m[1],
        "content_length_m": s.content_m[0], "content_width_m": s.content_m[1],
        "content_height_m": s.content_m[2],
        **{f"edge_distance{j + 1}_m": s.edge_distances_m[j] for j in range(N_EDGES)},
        "grasp_x_m": s.grasp_point_m[0], "grasp_y_m": s.grasp_point_m[1],
        "edge_directions_json": json.dumps(s.edge_directions.tolist()),
        "trajectory_id": tid,
        "cloud_id": cid,
        "cloud_frame": rec.observation.point_cloud_frame,
        "dropped": rec.dropped,
        "drop_time_s": np.nan if rec.drop_time_s is None else rec.drop_time_s,
        "frame_rate_hz": rec.frame_rate_hz,
        "n_frames": rec.n_frames,
        "metadata_json": json.dumps(dict(rec.metadata), sort_keys=True),
        **_derating_row(rec.derating),
    }


def _derating_row(d: VacuumDerating | None) -> dict[str, Any]:
    if d is None:
        return {"derating_status": None, **{c: np.nan for c in DERATING_COLUMNS[1:]}}
    return {"derating_status": d.status, "critical_vacuum_fraction": d.critical_fraction,
            "derating_lower": d.lower, "derating_upper": d.upper,
            "derating_tolerance": d.tolerance}


def _derating(row: pd.Series) -> VacuumDerating | None:
    status = row.get("derating_status")
    if not isinstance(status, str):
        return None
    return VacuumDerating(float(row["critical_vacuum_fraction"]), status,
                          float(row["derating_lower"]), float(row["derating_upper"]),
                          float(row["derating_tolerance"]))


def _concat(parts: list[dict[str, np.ndarray]]) -> pd.DataFrame:
    import pandas as pd

    if not parts:
        return pd.DataFrame()
    return pd.concat([pd.DataFrame(p) for p in parts], ignore_index=True)


@dataclass
class _Collected:
    """The validated recordings of a dataset, with their stored trajectories and clouds.

    Attributes
    ----------
    recordings : list of Recording
    experiments : list of dict
        One row of experiments.parquet per recording (:func:`_experiment_row`).
    trajectories : list of (str, Trajectory)
        Each stored trajectory once, with its id.
    clouds : list of (str, ndarray of shape (N, 3))
        Each stored point cloud once, with its id.
    """

    recordings: list[Recording] = field(default_factory=list)
    experiments: list[dict[str, Any]] = field(default_factory=list)
    trajectories: list[tuple[str, Trajectory]] = field(default_factory=list)
    clouds: list[tuple[str, np.ndarray]] = field(default_factory=list)


def _collect(recordings: Iterable[Recording]) -> _Collected:
    """Check the recordings and gather their rows, trajectories and clouds (each once).

    The ids of objects shared by several recordings (a trajectory run with many
    packages, a pickup's cloud) are hashed once per object.
    """
    out = _Collected()
    seen_ids: set[str] = set()
    seen_traj: set[str] = set()
    seen_cloud: set[str] = set()
    hashed: dict[int, tuple[object, str]] = {}   # id(obj) -> (obj kept alive, id)

    def key(obj: object, make: Callable[[], str]) -> str:
        got = hashed.get(id(obj))
        if got is None or got[0] is not obj:
            got = hashed[id(obj)] = (obj, make())
        return got[1]

    for rec in recordings:
        if not isinstance(rec, Recording):
            raise ValidationError(f"expected a Recording, got {type(rec).__name__}")
        eid = rec.experiment_id
        if not eid or eid in seen_ids:
            raise ValidationError(f"experiment_id {eid!r} is empty or repeated")
        seen_ids.add(eid)
        tr = rec.trajectory
        tid = key(tr, lambda tr=tr: "tr-" + _hash(tr.t, tr.q, tr.qd, tr.qdd))
        if tid not in seen_traj:
            seen_traj.add(tid)
            out.trajectories.append((tid, tr))
        cid = None
        pc = rec.observation.point_cloud
        if pc is not None:
            cid = key(pc, lambda pc=pc: "pc-" + _hash(pc))
            if cid not in seen_cloud:
                seen_cloud.add(cid)
                out.clouds.append((cid, pc))
        elif rec.observation.point_cloud_ref is not None:
            cid = rec.observation.point_cloud_ref
        out.recordings.append(rec)
        out.experiments.append(_experiment_row(rec, tid, cid))
    if not out.experiments:
        raise ValidationError("no recordings to write; a dataset needs at least one")
    return out


def _pandas_tables(data: _Collected) -> dict[str, pa.Table]:
    """The four tables through pandas, one frame per experiment (the reference builder)."""
    import pandas as pd

    frames = [_frame_rows(rec) for rec in data.recordings]
    trajs = [_trajectory_rows(tid, tr) for tid, tr in data.trajectories]
    clouds = [{"cloud_id": np.full(len(pc), cid), "x_m": pc[:, 0], "y_m": pc[:, 1],
               "z_m": pc[:, 2]} for cid, pc in data.clouds]
    tables = {
        "experiments": pd.DataFrame(data.experiments,
                                    columns=EXPERIMENT_COLUMNS + DERATING_COLUMNS)
        .astype({"derating_status": "string"}),
        "frames": _concat(frames),
        "trajectories": _concat(trajs),
        "clouds": _concat(clouds) if clouds else pd.DataFrame(
            {"cloud_id": pd.Series([], dtype=str), "x_m": [], "y_m": [], "z_m": []}),
    }
    return {name: pa.Table.from_pandas(df, preserve_index=False)
            for name, df in tables.items()}


def _repeated_strings(values: Sequence[str | None],
                      counts: Sequence[int] | None = None) -> pa.Array:
    """A ``large_string`` column holding ``values[i]`` ``counts[i]`` times (default once).

    Built from its offsets, bytes and validity bitmap (None is null), without one Python
    object per row; ``pa.array`` would also import pandas.
    """
    encoded = [b"" if v is None else v.encode() for v in values]
    counts_a = np.ones(len(encoded), dtype=np.int64) if counts is None else np.asarray(
        counts, dtype=np.int64)
    lengths = np.repeat(np.array([len(b) for b in encoded], dtype=np.int64), counts_a)
    offsets = np.zeros(lengths.size + 1, dtype=np.int64)
    np.cumsum(lengths, out=offsets[1:])
    data = b"".join(b * int(n) for b, n in zip(encoded, counts_a, strict=True))
    null = np.repeat(np.array([v is None for v in values], dtype=bool), counts_a)
    n_null = int(null.sum())
    valid = None if n_null == 0 else pa.py_buffer(np.packbits(~null, bitorder="little"))
    return pa.Array.from_buffers(pa.large_string(), int(lengths.size),
                                 [valid, pa.py_buffer(offsets), pa.py_buffer(data)],
                                 null_count=n_null)


def _float_column(values: np.ndarray) -> pa.Array:
    """A double column; NaN is stored as null, as pandas' conversion stores it.

    Built from the array's buffer and a validity bitmap (``pa.array(...,
    from_pandas=True)`` would import pandas).
    """
    a = np.ascontiguousarray(values, dtype=np.float64)
    nan = np.isnan(a)
    n_null = int(nan.sum())
    if n_null == 0:
        return pa.Array.from_buffers(pa.float64(), a.size, [None, pa.py_buffer(a)],
                                     null_count=0)
    valid = np.packbits(~nan, bitorder="little")
    return pa.Array.from_buffers(pa.float64(), a.size, [pa.py_buffer(valid), pa.py_buffer(a)],
                                 null_count=n_null)


def _arrow_frames(recordings: Sequence[Recording]) -> pa.Table:
    """frames.parquet: every experiment's frames, columns assembled in one array each.

    The TCP quaternions are converted once per TCP motion object (the experiments of a
    campaign that run one trajectory share it).
    """
    counts = [rec.n_frames for rec in recordings]
    total = int(sum(counts))
    cols = np.empty((len(FRAME_COLUMNS) - 1, total))      # t_s, then the value columns
    quats: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    lo = 0
    for rec, n in zip(recordings, counts, strict=True):
        m = rec.tcp
        got = quats.get(id(m.rotation))
        if got is None or got[0] is not m.rotation:
            got = quats[id(m.rotation)] = (m.rotation,
                                           rotation.from_matrix(m.rotation))
        block = cols[:, lo:lo + n]
        block[0] = rec.t
        block[1:5] = rec.curvature.T
        block[5:8] = m.position.T
        block[8:12] = got[1].T
        block[12:15] = m.linear_velocity.T
        block[15:18] = m.angular_velocity.T
        block[18:21] = m.linear_acceleration.T
        block[21:24] = m.angular_acceleration.T
        block[24:30] = np.nan if rec.wrench is None else rec.wrench.T
        lo += n
    arrays = [_repeated_strings([r.experiment_id for r in recordings], counts)]
    arrays += [_float_column(c) for c in cols]
    return pa.Table.from_arrays(arrays, names=FRAME_COLUMNS)


def _arrow_trajectories(trajs: Sequence[tuple[str, Trajectory]]) -> pa.Table | None:
    """trajectories.parquet, or None when the trajectories differ in joint count."""
    n = {tr.n_joints for _, tr in trajs}
    if len(n) != 1:
        return None
    (n_joints,) = n
    names = ["trajectory_id", "t_s"] + [f"{p}{i + 1}" for p in ("q", "qd", "qdd")
                                        for i in range(n_joints)]
    t = np.concatenate([tr.t for _, tr in trajs])
    blocks = [np.concatenate([getattr(tr, p) for _, tr in trajs]).T
              for p in ("q", "qd", "qdd")]
    arrays = [_repeated_strings([tid for tid, _ in trajs], [len(tr) for _, tr in trajs]),
              _float_column(t)]
    arrays += [_float_column(c) for b in blocks for c in b]
    return pa.Table.from_arrays(arrays, names=names)


def _arrow_clouds(clouds: Sequence[tuple[str, np.ndarray]]) -> pa.Table:
    xyz = np.concatenate([pc for _, pc in clouds]).T
    arrays = [_repeated_strings([cid for cid, _ in clouds], [len(pc) for _, pc in clouds])]
    arrays += [_float_column(c) for c in xyz]
    return pa.Table.from_arrays(arrays, names=["cloud_id", "x_m", "y_m", "z_m"])


def _arrow_experiments(rows: Sequence[dict[str, Any]]) -> pa.Table:
    arrays = []
    n = len(rows)
    for c in EXPERIMENT_COLUMNS + DERATING_COLUMNS:
        values = [r[c] for r in rows]
        if c == "dropped":
            bits = np.packbits(np.array(values, dtype=bool), bitorder="little")
            arrays.append(pa.Array.from_buffers(pa.bool_(), n, [None, pa.py_buffer(bits)],
                                                null_count=0))
        elif c == "n_frames":
            ints = np.array(values, dtype=np.int64)
            arrays.append(pa.Array.from_buffers(pa.int64(), n, [None, pa.py_buffer(ints)],
                                                null_count=0))
        elif c in _STRING_COLUMNS:
            arrays.append(_repeated_strings(values))
        else:
            arrays.append(_float_column(np.array(values, dtype=np.float64)))
    return pa.Table.from_arrays(arrays, names=EXPERIMENT_COLUMNS + DERATING_COLUMNS)


_STRING_COLUMNS = frozenset({"experiment_id", "package_name", "edge_directions_json",
                             "trajectory_id", "cloud_id", "cloud_frame", "metadata_json",
                             "derating_status"})


def _arrow_tables(data: _Collected) -> dict[str, pa.Table] | None:
    """The four tables assembled with numpy into Arrow; None when the reference must build
    them (no cloud id at all, no cloud, or trajectories of different joint counts, whose
    column types pandas infers)."""
    if not data.clouds or all(r["cloud_id"] is None for r in data.experiments):
        return None
    trajs = _arrow_trajectories(data.trajectories)
    if trajs is None:
        return None
    return {"experiments": _arrow_experiments(data.experiments),
            "frames": _arrow_frames(data.recordings), "trajectories": trajs,
            "clouds": _arrow_clouds(data.clouds)}


def write_dataset(
    directory: str | os.PathLike[str],
    recordings: Iterable[Recording],
    *,
    metadata: dict[str, Any] | None = None,
    overwrite: bool = False,
    engine: str = "arrow",
) -> Path:
    """Write recordings as a dataset folder, atomically.

    Parameters
    ----------
    directory : path
        Destination folder. It must not exist (or be empty) unless ``overwrite``.
    recordings : iterable of Recording
        Experiments; their ``experiment_id`` values must be unique and non-empty.
    metadata : dict, optional
        JSON-ready campaign facts (seed, campaign name, cell settings).
    overwrite : bool
        Replace an existing dataset.
    engine : {"arrow", "pandas"}, default "arrow"
        How the tables are built (:data:`ENGINES`): columns assembled with numpy
        straight into Arrow, or the reference through one pandas frame per
        experiment. The files are the same; "arrow" falls back to the reference for
        datasets without point clouds or with trajectories of different joint counts.
        The Parquet files are written in parallel threads.

    Returns
    -------
    Path
        ``directory``.
    """
    if engine not in ENGINES:
        raise ValidationError(f"engine = {engine!r}; valid: {', '.join(ENGINES)}")
    out = Path(directory)
    if out.exists() and not out.is_dir():
        raise FileFormatError(out, "exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise FileFormatError(out, "is not empty; pass overwrite=True to replace it")
    out.parent.mkdir(parents=True, exist_ok=True)
    data = _collect(recordings)
    tables = (_arrow_tables(data) if engine == "arrow" else None) or _pandas_tables(data)
    from fosplan import __version__

    header = {
        "format": DATASET_FORMAT,
        "version": DATASET_VERSION,
        "written_by": f"fosplan {__version__}",
        "n_experiments": len(data.experiments),
        "n_frames": tables["frames"].num_rows,
        "n_trajectories": len(data.trajectories),
        "n_clouds": len(data.clouds),
        "metadata": metadata or {},
    }
    remove_stale_temp_dirs(out)
    tmp = make_temp_dir(out)
    try:
        _write_tables(tmp, tables)
        (tmp / "dataset.json").write_text(json.dumps(header, indent=2, sort_keys=True))
        replace_dir(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    logger.info("wrote %d experiments, %d frames to %s", len(data.experiments),
                header["n_frames"], out)
    return out


#: Numeric columns of frames.parquet stored with Parquet dictionary encoding: the
#: frame times and the TCP motion, which repeat across the experiments that run one
#: trajectory. Every string column and every column of experiments.parquet (one row per
#: experiment) is dictionary-encoded too. The other numbers (measured curvatures and
#: wrenches, joint samples, cloud points) hardly repeat: a dictionary only costs time
#: there (the writer builds one up to its page limit, then falls back to plain
#: encoding); without it the training campaign's frames, trajectories and clouds are
#: written about twice as fast and come out 8 % smaller.
DICTIONARY_COLUMNS = frozenset(["t_s", *(c for c in FRAME_COLUMNS if c.startswith("tcp_"))])


def _dictionary_columns(name: str, table: pa.Table) -> bool | list[str]:
    """Columns of table ``name`` to dictionary-encode (:data:`DICTIONARY_COLUMNS`)."""
    if name == "experiments":
        return True
    return [f.name for f in table.schema
            if pa.types.is_string(f.type) or pa.types.is_large_string(f.type)
            or (name == "frames" and f.name in DICTIONARY_COLUMNS)]


def _write_tables(folder: Path, tables: dict[str, pa.Table]) -> None:
    """Write ``{name}.parquet`` for every table, in parallel (Parquet encoding releases
    the GIL); the first error is raised once all have finished."""
    from concurrent.futures import ThreadPoolExecutor

    stamp = {b"fosplan_format": DATASET_FORMAT.encode(),
             b"fosplan_version": str(DATASET_VERSION).encode()}

    def write(name: str) -> None:
        table = tables[name]
        pq.write_table(table.replace_schema_metadata(stamp), folder / f"{name}.parquet",
                       use_dictionary=_dictionary_columns(name, table))

    # the largest table first: the others finish while it is written
    order = sorted(tables, key=lambda n: -tables[n].nbytes)
    with ThreadPoolExecutor(max_workers=min(len(order), os.cpu_count() or 1)) as pool:
        futures = [pool.submit(write, name) for name in order]
    for f in futures:
        f.result()


class Dataset:
    """A dataset folder opened for reading; see :func:`read_dataset`.

    Attributes
    ----------
    path : Path
    header : dict
        Contents of ``dataset.json``.
    experiments : pandas.DataFrame
        One row per experiment (columns in ``docs/data-format.md``).
    """

    def __init__(self, path: Path, header: dict, tables: dict[str, pd.DataFrame]) -> None:
        self.path = path
        self.header = header
        self.experiments = tables["experiments"]
        self._frames = tables["frames"]
        self._trajectories = tables["trajectories"]
        self._clouds = tables["clouds"]
        self._frame_index = {k: v for k, v in self._frames.groupby("experiment_id").indices.items()}
        self._traj_index = self._trajectories.groupby("trajectory_id").indices
        self._cloud_index = self._clouds.groupby("cloud_id").indices if len(self._clouds) else {}

    def __len__(self) -> int:
        return len(self.experiments)

    def __repr__(self) -> str:
        return f"Dataset({str(self.path)!r}, {len(self)} experiments)"

    @property
    def frames(self) -> pd.DataFrame:
        """All frames of all experiments (columns in ``docs/data-format.md``)."""
        return self._frames

    def trajectory(self, trajectory_id: str) -> Trajectory:
        """The joint trajectory stored under ``trajectory_id``."""
        idx = self._traj_index.get(trajectory_id)
        if idx is None:
            raise ValidationError(f"no trajectory {trajectory_id!r} in {self.path}")
        df = self._trajectories.iloc[idx]
        n = sum(1 for c in df.columns if c.startswith("q") and c[1:].isdigit())
        get = lambda p: df[[f"{p}{i + 1}" for i in range(n)]].to_numpy()  # noqa: E731
        return Trajectory(df["t_s"].to_numpy(), get("q"), get("qd"), get("qdd"))

    def point_cloud(self, cloud_id: str) -> np.ndarray:
        """The pickup point cloud stored under ``cloud_id``, shape (N, 3), m."""
        idx = self._cloud_index.get(cloud_id)
        if idx is None:
            raise ValidationError(f"no point cloud {cloud_id!r} in {self.path}")
        return self._clouds.iloc[idx][["x_m", "y_m", "z_m"]].to_numpy()

    def recording(self, i: int | str) -> Recording:
        """Rebuild experiment ``i`` (row number or experiment id) as a :class:`Recording`.

        Raises
        ------
        ValidationError
            No such experiment.
        FileFormatError
            Its stored values do not make a valid recording (naming the experiment).
        """
        if isinstance(i, str):
            rows = np.flatnonzero(self.experiments["experiment_id"].to_numpy() == i)
            if rows.size == 0:
                raise ValidationError(f"no experiment {i!r} in {self.path}")
            i = int(rows[0])
        row = self.experiments.iloc[int(i)]
        where = self.path / "experiments.parquet"
        try:
            return self._recording(row)
        except FileFormatError:
            raise
        except (ValidationError, ValueError, TypeError, KeyError) as exc:
            raise FileFormatError(where, f"experiment {str(row['experiment_id'])[:80]!r}: "
                                  f"{exc}") from None

    def _recording(self, row: pd.Series) -> Recording:
        where = self.path / "experiments.parquet"
        spec = PackageSpec(
            name=row["package_name"], mass_kg=row["mass_kg"],
            envelope_m=[row["envelope_length_m"], row["envelope_width_m"]],
            content_m=[row["content_length_m"], row["content_width_m"], row["content_height_m"]],
            edge_distances_m=[row[f"edge_distance{j + 1}_m"] for j in range(N_EDGES)],
            grasp_point_m=[row["grasp_x_m"], row["grasp_y_m"]],
            edge_directions=np.array(parse_json(str(row["edge_directions_json"]), where)),
        )
        cid = row["cloud_id"]
        cloud = self.point_cloud(cid) if isinstance(cid, str) and cid in self._cloud_index \
            else None
        obs = PackageObservation(spec, float(row["mass_estimate_kg"]), point_cloud=cloud,
                                 point_cloud_frame=row["cloud_frame"],
                                 point_cloud_ref=cid if isinstance(cid, str) else None)
        f = self._frames.iloc[self._frame_index[row["experiment_id"]]]
        block = f[FRAME_COLUMNS[2:]].to_numpy()
        th, pos, quat = block[:, 0:4], block[:, 4:7], block[:, 7:11]
        tcp = TcpMotion(pos, rotation.as_matrix(quat), block[:, 11:14],
                        block[:, 14:17], block[:, 17:20], block[:, 20:23])
        wrench = block[:, 23:29]
        drop = float(row["drop_time_s"])
        try:
            derating = _derating(row)
        except ValidationError as exc:
            raise FileFormatError(where, f"experiment {row['experiment_id']!r}: bad derating: "
                                  f"{exc}") from None
        metadata = parse_json(str(row["metadata_json"]), where)
        if not isinstance(metadata, dict):
            raise ValidationError("metadata_json is not a JSON object")
        return Recording(
            t=f["t_s"].to_numpy(), curvature=th, tcp=tcp,
            trajectory=self.trajectory(row["trajectory_id"]),
            dropped=bool(row["dropped"]), drop_time_s=None if np.isnan(drop) else drop,
            observation=obs, wrench=None if np.isnan(wrench).all() else wrench,
            frame_rate_hz=float(row["frame_rate_hz"]), experiment_id=row["experiment_id"],
            metadata=metadata, derating=derating,
        )

    def recordings(self, rows: Sequence[int] | None = None) -> Iterator[Recording]:
        """Rebuild experiments one at a time (all by default)."""
        for i in range(len(self)) if rows is None else rows:
            yield self.recording(int(i))


def _read_table(path: Path, required: Sequence[str]) -> pd.DataFrame:
    if not path.exists():
        raise FileFormatError(path, "missing: not a complete fosplan dataset")
    with open_regular_file(path, MAX_TABLE_BYTES, "Parquet") as fh:
        try:
            table = pq.read_table(fh)
        except (pa.ArrowException, OSError, ValueError) as exc:
            raise FileFormatError(path, f"not a readable Parquet file (truncated?): "
                                  f"{str(exc)[:200]}") from None
    meta = table.schema.metadata or {}
    if meta.get(b"fosplan_format") != DATASET_FORMAT.encode():
        raise FileFormatError(path, f"is not a table of a {DATASET_FORMAT} (foreign file)")
    try:
        names = table.column_names
    except ValueError as exc:  # a damaged name: not UTF-8 (UnicodeDecodeError)
        raise FileFormatError(path, f"column names cannot be read: {str(exc)[:200]}") from None
    missing = [c for c in required if c not in names]
    if missing:
        raise FileFormatError(path, f"lacks columns {missing}")
    try:
        return table.to_pandas()
    except (pa.ArrowException, ValueError, TypeError) as exc:
        raise FileFormatError(path, f"columns cannot be read: {str(exc)[:200]}") from None


def read_dataset(directory: str | os.PathLike[str]) -> Dataset:
    """Open a dataset folder written by :func:`write_dataset`.

    Reads the versions in :data:`READABLE_VERSIONS`: the current one and version 1,
    whose experiments carry no measured margin (``Recording.derating`` is None).

    Raises
    ------
    FileFormatError
        For a missing, truncated, foreign or inconsistent file, naming it.
    """
    d = Path(directory)
    if not d.is_dir():
        raise FileFormatError(d, "is not a folder")
    hpath = d / "dataset.json"
    if not hpath.exists():
        raise FileFormatError(hpath, "missing: not a fosplan dataset folder")
    header = read_json_file(hpath, max_bytes=MAX_MANIFEST_BYTES, what="dataset header")
    if not isinstance(header, dict) or header.get("format") != DATASET_FORMAT:
        raise FileFormatError(hpath, f"is not a {DATASET_FORMAT} header")
    version = header.get("version")
    if isinstance(version, bool) or version not in READABLE_VERSIONS:
        raise FileFormatError(hpath, f"format version {str(version)[:20]}; this fosplan reads "
                              f"versions {', '.join(map(str, READABLE_VERSIONS))}")
    columns = EXPERIMENT_COLUMNS + (DERATING_COLUMNS if version >= 2 else [])
    tables = {
        "experiments": _read_table(d / "experiments.parquet", columns),
        "frames": _read_table(d / "frames.parquet", FRAME_COLUMNS),
        "trajectories": _read_table(d / "trajectories.parquet", ["trajectory_id", "t_s"]),
        "clouds": _read_table(d / "clouds.parquet", ["cloud_id", "x_m", "y_m", "z_m"]),
    }
    try:
        _check_consistency(d, header, tables)
        return Dataset(d, header, tables)
    except (ValueError, TypeError, KeyError) as exc:
        if isinstance(exc, FileFormatError):
            raise
        raise FileFormatError(d, f"inconsistent tables: {str(exc)[:200]}") from None


def _check_consistency(d: Path, header: dict, tables: dict[str, pd.DataFrame]) -> None:
    """Counts of the header and the tables agree; every trajectory referred to exists."""
    exp = tables["experiments"]
    n_exp = header.get("n_experiments")
    if isinstance(n_exp, bool) or len(exp) != n_exp:
        raise FileFormatError(d / "experiments.parquet", f"holds {len(exp)} experiments, the "
                              f"header says {str(n_exp)[:20]}")
    counts = tables["frames"].groupby("experiment_id").size()
    for eid, n in zip(exp["experiment_id"], exp["n_frames"], strict=True):
        if int(counts.get(eid, 0)) != int(n):
            raise FileFormatError(d / "frames.parquet", f"experiment {str(eid)[:80]!r} has "
                                  f"{int(counts.get(eid, 0))} frames, expected {int(n)}")
    missing = set(exp["trajectory_id"]) - set(tables["trajectories"]["trajectory_id"])
    if missing:
        raise FileFormatError(d / "trajectories.parquet",
                              f"lacks trajectories {sorted(map(str, missing))[:5]}")
