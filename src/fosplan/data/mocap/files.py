"""Reading MoCap runs from disk and finding the shared recordings.

A run named ``NAME`` is ``NAME.npz`` (the arrays) beside ``NAME.json`` (the metadata).
:func:`read_mocap_run` loads and validates one; :func:`list_mocap_runs` and
:func:`iter_mocap_runs` walk a directory of runs; :func:`default_mocap_dir` and
:func:`find_mocap_dir` locate the real recordings.

Both files are read bounded: regular files only, the archive at most
:data:`~fosplan.data.npz.MAX_NPZ_BYTES` with its members checked before they are
decompressed (:func:`fosplan.data.npz.load_npz`), the metadata at most
:data:`~fosplan.core.io.MAX_JSON_BYTES` of strict JSON.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Final

import numpy as np

from fosplan.core.io import check_regular_file, read_bounded_bytes, read_json_file
from fosplan.data.mocap.run import MocapRun
from fosplan.data.mocap.schema import ARRAY_KEYS, check_run_arrays, check_run_metadata
from fosplan.data.npz import MAX_NPZ_BYTES, load_npz
from fosplan.errors import FileFormatError, ValidationError

__all__ = [
    "MOCAP_DIR_ENV",
    "SHARED_RELATIVE",
    "default_mocap_dir",
    "find_mocap_dir",
    "iter_mocap_runs",
    "list_mocap_runs",
    "read_mocap_run",
]

logger = logging.getLogger(__name__)

#: Environment variable naming a directory of runs (see :func:`default_mocap_dir`).
MOCAP_DIR_ENV: Final = "FOSPLAN_MOCAP_DIR"

def _run_paths(p: Path) -> tuple[str, Path, Path]:
    """Resolve NAME, NAME.npz or NAME.json to (name, npz path, json path)."""
    if p.is_dir():
        raise FileFormatError(
            p, "is a directory; pass NAME.npz, NAME.json or NAME, or use list_mocap_runs()"
        )
    suffix = p.suffix.lower()
    if suffix == ".npz":
        base = p.with_suffix("")
        npz, js = p, Path(f"{base}.json")
    elif suffix == ".json":
        base = p.with_suffix("")
        npz, js = Path(f"{base}.npz"), p
    else:
        base = p
        npz, js = Path(f"{p}.npz"), Path(f"{p}.json")
    for f, role in ((npz, "arrays"), (js, "metadata")):
        if not f.exists():
            raise FileFormatError(
                f,
                f"no such file (the {role} of run {base.name!r}; NAME.npz and NAME.json "
                "must sit side by side)",
            )
        if check_regular_file(f, f"MoCap {role}").st_size == 0:
            raise FileFormatError(f, "file is empty (0 bytes)")
    return base.name, npz, js


def _load_npz(path: Path) -> dict[str, np.ndarray]:
    """Load the required arrays of ``path`` (no pickles) or raise FileFormatError."""
    arrays = load_npz(read_bounded_bytes(path, MAX_NPZ_BYTES, "MoCap arrays"), path,
                      load=ARRAY_KEYS, required=ARRAY_KEYS)
    for key in ARRAY_KEYS:
        if key != "marker_offsets" and arrays[key].dtype.kind not in "fiu":
            raise FileFormatError(
                path, f"array {key!r} has dtype {arrays[key].dtype}, expected a numeric type"
            )
    return arrays


def _load_json(path: Path) -> Any:
    """Parse ``path`` as strict UTF-8 JSON or raise FileFormatError."""
    return read_json_file(path, what="MoCap metadata")


def read_mocap_run(path: str | os.PathLike[str]) -> MocapRun:
    """Read and validate one recorded run.

    Parameters
    ----------
    path : str or os.PathLike
        ``NAME.npz``, ``NAME.json`` or ``NAME`` (the common stem); both files must
        exist side by side. The arrays are loaded with ``allow_pickle=False``.

    Returns
    -------
    MocapRun
        The run, named ``NAME``, with read-only arrays.

    Raises
    ------
    FileFormatError
        Naming the ``.npz`` file if it is missing, empty, not an archive, truncated,
        lacks an array or an array is invalid (wrong shape or dtype, non-finite value,
        ``t`` not strictly increasing, bad ``marker_offsets``, non-unit quaternion);
        naming the ``.json`` file if it is missing, not valid JSON, lacks a key or
        disagrees with the arrays (frame count, frame rate, duration, run name). The
        message names the key and, where it applies, the index.
    """
    name, npz, js = _run_paths(Path(path))
    arrays = _load_npz(npz)
    meta = _load_json(js)
    try:
        checked = check_run_arrays(arrays)
    except ValidationError as exc:
        raise FileFormatError(npz, str(exc)) from exc
    try:
        frozen = check_run_metadata(meta, name, checked["t"])
    except ValidationError as exc:
        raise FileFormatError(js, str(exc)) from exc
    run = MocapRun(name=name, **checked, metadata=frozen, path=npz)
    logger.debug("read %r", run)
    return run


def list_mocap_runs(directory: str | os.PathLike[str]) -> list[Path]:
    """List the ``NAME.npz`` files of a directory of runs, sorted by name.

    Parameters
    ----------
    directory : str or os.PathLike
        Directory holding ``NAME.npz`` + ``NAME.json`` pairs (not searched recursively;
        hidden files are skipped).

    Returns
    -------
    list of Path
        One ``.npz`` path per run, sorted by file name. The files are not opened;
        a missing ``NAME.json`` is reported when the run is read.

    Raises
    ------
    FileFormatError
        If ``directory`` does not exist, is not a directory or holds no ``.npz`` file.
    """
    d = Path(directory)
    if not d.exists():
        raise FileFormatError(d, "no such directory of MoCap runs")
    if not d.is_dir():
        raise FileFormatError(d, "is not a directory of MoCap runs")
    runs = sorted(
        (
            f
            for f in d.iterdir()
            if f.suffix.lower() == ".npz" and not f.name.startswith(".") and f.is_file()
        ),
        key=lambda f: f.name,
    )
    if not runs:
        raise FileFormatError(d, "holds no MoCap run (no NAME.npz file)")
    return runs


def iter_mocap_runs(directory: str | os.PathLike[str]) -> Iterator[MocapRun]:
    """Read the runs of a directory one by one, sorted by name.

    The directory is listed when this function is called (so an empty or missing
    directory raises at once); each run is read and validated when it is reached.

    Parameters
    ----------
    directory : str or os.PathLike
        As for :func:`list_mocap_runs`.

    Returns
    -------
    Iterator of MocapRun

    Raises
    ------
    FileFormatError
        As :func:`list_mocap_runs` (at call) and :func:`read_mocap_run` (per run).
    """
    paths = list_mocap_runs(directory)
    return (read_mocap_run(p) for p in paths)


def default_mocap_dir() -> Path | None:
    """Directory of runs named by the environment variable ``FOSPLAN_MOCAP_DIR``.

    Returns
    -------
    Path or None
        The variable's value (``~`` expanded) if it is set and non-empty, else None.
        The path is not checked; :func:`list_mocap_runs` reports a missing directory.
    """
    value = os.environ.get(MOCAP_DIR_ENV, "").strip()
    return Path(value).expanduser() if value else None


#: Where a project checkout expects the shared recordings: ``<root>/shared/data/mocap-rros``
#: beside the repository at ``<root>/<repo>``.
SHARED_RELATIVE = Path("shared") / "data" / "mocap-rros"


def find_mocap_dir(*starts: str | os.PathLike[str]) -> Path | None:
    """Locate the real recordings: ``$FOSPLAN_MOCAP_DIR``, else beside a checkout.

    Parameters
    ----------
    *starts : path
        Folders to search upwards from (default: the current folder and this
        file's location); at each level ``../shared/data/mocap-rros`` is tried.

    Returns
    -------
    Path or None
        The environment variable's folder when it is set (whether or not it exists,
        so that a misspelt variable is reported rather than silently ignored), else
        the first existing candidate, else None.
    """
    env = default_mocap_dir()
    if env is not None:
        return env
    bases = [Path(p) for p in starts] or [Path.cwd(), Path(__file__)]
    for base in bases:
        for parent in [base.resolve(), *base.resolve().parents]:
            cand = parent.parent / SHARED_RELATIVE
            if cand.is_dir():
                return cand.resolve()
    return None
