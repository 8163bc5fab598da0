"""Versioned model artifacts: a JSON manifest and an NPZ of arrays, never pickle.

An artifact is a folder::

    DIR/model.json   manifest: format, kind, format_version, fosplan version,
                     params (JSON), sha256 of arrays.npz, name/shape/dtype of every array
    DIR/arrays.npz   the arrays (numpy ``savez``; read with ``allow_pickle=False``)

:func:`write_artifact` builds both files in a temporary folder beside ``DIR`` and
renames it into place, so a failed or interrupted write never leaves a half-written
artifact (an existing artifact is replaced only once the new one is complete).
:func:`read_artifact` checks the manifest against the file before anything is used:
a foreign kind, another format version, an altered or truncated NPZ or arrays whose
shapes differ from the manifest raise :class:`fosplan.errors.ArtifactError`.
Only numeric and boolean arrays are stored; object arrays are refused.
"""

from __future__ import annotations

import hashlib
import io
import json
import logging
import os
import re
import shutil
import tempfile
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Final

import numpy as np

from fosplan.core.io import replace_dir
from fosplan.errors import ArtifactError, ValidationError

__all__ = [
    "ARRAYS_FILE",
    "ARTIFACT_FORMAT",
    "ARTIFACT_VERSION",
    "MANIFEST_FILE",
    "read_artifact",
    "write_artifact",
]

logger = logging.getLogger(__name__)

#: Value of the manifest's ``format`` field.
ARTIFACT_FORMAT: Final = "fosplan-artifact"
#: The format version this fosplan writes and reads.
ARTIFACT_VERSION: Final = 1
#: File names inside an artifact folder.
MANIFEST_FILE: Final = "model.json"
ARRAYS_FILE: Final = "arrays.npz"

_KIND = re.compile(r"^[a-z][a-z0-9_.-]{0,63}$")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]{0,127}$")
_DTYPE_KINDS = "biuf"  # bool, signed, unsigned, float


def _check_kind(kind: object) -> str:
    if not isinstance(kind, str) or not _KIND.match(kind):
        raise ValidationError(
            f"kind = {kind!r} must be a lowercase name of 1-64 characters [a-z0-9_.-] "
            "starting with a letter, e.g. 'fos-model'"
        )
    return kind


def _npz_bytes(arrays: Mapping[str, np.ndarray]) -> tuple[bytes, dict[str, dict[str, Any]]]:
    spec: dict[str, dict[str, Any]] = {}
    clean: dict[str, np.ndarray] = {}
    for name, value in arrays.items():
        if not isinstance(name, str) or not _NAME.match(name):
            raise ValidationError(
                f"array name {name!r} must be an identifier of 1-128 characters [A-Za-z0-9_]"
            )
        a = np.asarray(value)
        if a.dtype.kind not in _DTYPE_KINDS:
            raise ValidationError(
                f"array {name!r} has dtype {a.dtype}; artifacts hold only bool, integer and "
                "float arrays (no objects, strings or complex numbers)"
            )
        a = np.ascontiguousarray(a)
        clean[name] = a
        spec[name] = {"shape": list(a.shape), "dtype": a.dtype.str}
    buf = io.BytesIO()
    np.savez(buf, allow_pickle=False, **clean)
    return buf.getvalue(), spec


def write_artifact(
    directory: str | os.PathLike[str],
    kind: str,
    params: Mapping[str, Any],
    arrays: Mapping[str, np.ndarray],
    *,
    format_version: int = ARTIFACT_VERSION,
    overwrite: bool = False,
) -> Path:
    """Write a model artifact folder atomically.

    Parameters
    ----------
    directory : path
        Destination folder; it must not exist (or be empty) unless ``overwrite``.
        Missing parent folders are created.
    kind : str
        What the artifact holds, e.g. ``"fos-model"``; :func:`read_artifact` checks it.
    params : mapping
        JSON-ready parameters (str keys; numbers, strings, booleans, None, lists,
        dicts; no NaN or infinity).
    arrays : mapping of str to ndarray
        Numeric or boolean arrays, by identifier name.
    format_version : int
        Version written into the manifest (default :data:`ARTIFACT_VERSION`; another
        value is only useful to produce test fixtures for other versions).
    overwrite : bool
        Replace an existing artifact or folder content.

    Returns
    -------
    Path
        ``directory``.
    """
    out = Path(directory)
    kind = _check_kind(kind)
    if isinstance(format_version, bool) or not isinstance(format_version, int):
        raise ValidationError(f"format_version = {format_version!r} must be an int")
    if not isinstance(params, Mapping):
        raise ValidationError(f"params must be a mapping, got {type(params).__name__}")
    if not isinstance(arrays, Mapping):
        raise ValidationError(f"arrays must be a mapping, got {type(arrays).__name__}")
    if out.exists() and not out.is_dir():
        raise ArtifactError(out, "exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise ArtifactError(out, "is not empty; pass overwrite=True to replace it")
    payload, spec = _npz_bytes(arrays)
    from fosplan import __version__

    manifest = {
        "format": ARTIFACT_FORMAT,
        "kind": kind,
        "format_version": format_version,
        "fosplan_version": __version__,
        "params": dict(params),
        "arrays": spec,
        "arrays_sha256": hashlib.sha256(payload).hexdigest(),
    }
    try:
        text = json.dumps(manifest, indent=2, sort_keys=True, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"params are not JSON-ready (finite numbers, str keys): {exc}") \
            from None
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
    try:
        for name, data in ((ARRAYS_FILE, payload), (MANIFEST_FILE, text.encode("utf-8"))):
            with open(tmp / name, "wb") as stream:
                stream.write(data)
                stream.flush()
                os.fsync(stream.fileno())
        replace_dir(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    logger.info("wrote %s artifact (format version %d, %d arrays, %d bytes) to %s",
                kind, format_version, len(spec), len(payload), out)
    return out


def read_artifact(
    directory: str | os.PathLike[str], kind: str
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Read and verify a model artifact folder written by :func:`write_artifact`.

    Parameters
    ----------
    directory : path
        The artifact folder.
    kind : str
        The kind expected, e.g. ``"fos-model"``.

    Returns
    -------
    params : dict
        The JSON parameters.
    arrays : dict of str to ndarray
        The arrays, loaded into memory, with the shapes and dtypes of the manifest.

    Raises
    ------
    ArtifactError
        Missing folder or file, unparseable or foreign manifest, another kind or
        format version, an NPZ whose sha256 differs from the manifest (altered or
        corrupt), or arrays that differ from the manifest's names, shapes or dtypes.
    """
    kind = _check_kind(kind)
    d = Path(directory)
    if not d.is_dir():
        raise ArtifactError(d, "no such artifact folder")
    mpath, apath = d / MANIFEST_FILE, d / ARRAYS_FILE
    try:
        manifest = json.loads(mpath.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ArtifactError(mpath, "missing: not a fosplan artifact folder") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ArtifactError(mpath, f"unparseable manifest: {exc}") from None
    if not isinstance(manifest, dict) or manifest.get("format") != ARTIFACT_FORMAT:
        raise ArtifactError(mpath, f"is not a {ARTIFACT_FORMAT} manifest")
    found_kind = manifest.get("kind")
    if found_kind != kind:
        raise ArtifactError(mpath, f"holds a {found_kind!r} artifact, expected {kind!r}")
    version = manifest.get("format_version")
    if version != ARTIFACT_VERSION:
        raise ArtifactError(
            mpath, f"format version {version!r} (written by fosplan "
            f"{manifest.get('fosplan_version', '?')}) is not supported; this fosplan reads "
            f"format version {ARTIFACT_VERSION}"
        )
    params, spec, digest = (manifest.get(k) for k in ("params", "arrays", "arrays_sha256"))
    if not isinstance(params, dict) or not isinstance(spec, dict) or not isinstance(digest, str):
        raise ArtifactError(mpath, "lacks 'params', 'arrays' or 'arrays_sha256'")
    try:
        payload = apath.read_bytes()
    except FileNotFoundError:
        raise ArtifactError(apath, f"missing: the manifest {MANIFEST_FILE} lists "
                            f"{len(spec)} arrays") from None
    except OSError as exc:
        raise ArtifactError(apath, f"unreadable: {exc}") from None
    actual = hashlib.sha256(payload).hexdigest()
    if actual != digest:
        raise ArtifactError(
            apath, f"sha256 {actual[:16]}... does not match the manifest's {digest[:16]}... "
            f"({len(payload)} bytes): the file was altered, truncated or corrupted"
        )
    try:
        with np.load(io.BytesIO(payload), allow_pickle=False) as npz:
            arrays = {name: npz[name] for name in npz.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise ArtifactError(apath, f"is not a readable NPZ: {exc}") from None
    if set(arrays) != set(spec):
        raise ArtifactError(
            apath, f"holds arrays {sorted(arrays)}, the manifest lists {sorted(spec)}"
        )
    for name, a in arrays.items():
        want = spec[name] if isinstance(spec[name], dict) else {}
        shape = tuple(want["shape"]) if isinstance(want.get("shape"), list) else None
        dtype = want.get("dtype")
        if a.shape != shape or a.dtype.str != dtype:
            raise ArtifactError(
                apath, f"array {name!r} has shape {a.shape} and dtype {a.dtype.str}, the "
                f"manifest says shape {shape} and dtype {dtype}"
            )
    logger.debug("read %s artifact from %s (%d arrays)", kind, d, len(arrays))
    return params, arrays
