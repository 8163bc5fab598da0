"""Versioned model artifacts: a JSON manifest and an NPZ of arrays, never pickle.

An artifact is a folder::

    DIR/model.json   manifest: format, kind, format_version, fosplan version,
                     params (JSON), sha256 of arrays.npz, name/shape/dtype of every array,
                     and the sha256 of the whole artifact
    DIR/arrays.npz   the arrays (numpy ``savez``; read with ``allow_pickle=False``)

The manifest's ``sha256`` is the digest of its canonical form without that field
(:func:`manifest_digest`): it covers the parameters, the array list and
``arrays_sha256``, hence the arrays too, so neither a parameter edited in ``model.json``
nor an altered ``arrays.npz`` goes unnoticed. (A digest detects corruption and careless
edits, not a forger, who can recompute it; the models also check every parameter's
range when they load.)

:func:`write_artifact` builds both files in a temporary folder beside ``DIR`` and
renames it into place, so a failed or interrupted write never leaves a half-written
artifact (an existing artifact is replaced only once the new one is complete).
:func:`read_artifact` checks the manifest against the file before anything is used:
a foreign kind, another format version, an altered or truncated NPZ or arrays whose
shapes differ from the manifest raise :class:`fosplan.errors.ArtifactError`.
Only numeric and boolean arrays are stored; object arrays are refused. Both files are
read bounded (:data:`~fosplan.core.io.MAX_MANIFEST_BYTES`,
:data:`~fosplan.data.npz.MAX_NPZ_BYTES`), and the archive's members are checked before
any is decompressed (:func:`fosplan.data.npz.load_npz`).
"""

from __future__ import annotations

import hashlib
import io
import json
import logging
import os
import re
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Final

import numpy as np

from fosplan.core.io import (
    MAX_MANIFEST_BYTES,
    make_temp_dir,
    parse_json,
    read_bounded_bytes,
    remove_stale_temp_dirs,
    replace_dir,
)
from fosplan.data.npz import MAX_NPZ_BYTES, load_npz
from fosplan.errors import ArtifactError, ValidationError

__all__ = [
    "ARRAYS_FILE",
    "ARTIFACT_FORMAT",
    "ARTIFACT_VERSION",
    "MANIFEST_FILE",
    "ManifestDigestError",
    "manifest_digest",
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


class ManifestDigestError(ArtifactError):
    """``model.json`` differs from its recorded ``sha256``: edited or corrupted.

    The artifact is refused. The parameters and arrays read anyway (the arrays passed
    their own digest) are kept in :attr:`params` and :attr:`arrays`, only so that a
    loader can say *which* value is invalid (``kappa = 1e+06 ...``) besides the digest.
    """

    def __init__(self, path: str | os.PathLike[str], problem: str, params: dict[str, Any],
                 arrays: dict[str, np.ndarray]) -> None:
        super().__init__(path, problem)
        self.params = params
        self.arrays = arrays


def manifest_digest(manifest: Mapping[str, Any]) -> str:
    """The sha256 of an artifact: of its manifest's canonical JSON, ``sha256`` left out.

    Canonical: keys sorted, no whitespace, ASCII, floats as Python writes them (the
    shortest repr that reads back bit for bit), so the digest does not depend on how the
    file is indented.

    Parameters
    ----------
    manifest : mapping
        The parsed ``model.json``.

    Returns
    -------
    str
        64 hex digits.
    """
    body = {k: v for k, v in manifest.items() if k != "sha256"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=True,
                      allow_nan=False)
    return hashlib.sha256(text.encode("ascii")).hexdigest()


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
        manifest["sha256"] = manifest_digest(manifest)
        text = json.dumps(manifest, indent=2, sort_keys=True, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"params are not JSON-ready (finite numbers, str keys): {exc}") \
            from None
    if len(text) > MAX_MANIFEST_BYTES or len(payload) > MAX_NPZ_BYTES:
        raise ValidationError(f"the artifact ({len(text)} bytes of manifest, {len(payload)} of "
                              f"arrays) exceeds what read_artifact accepts ({MAX_MANIFEST_BYTES}"
                              f" and {MAX_NPZ_BYTES} bytes)")
    out.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temp_dirs(out)
    tmp = make_temp_dir(out)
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
        corrupt), a manifest whose ``sha256`` differs (parameters edited), a file that
        is not regular or too large, or arrays that differ from the manifest's names,
        shapes or dtypes.
    """
    kind = _check_kind(kind)
    d = Path(directory)
    if not d.is_dir():
        raise ArtifactError(d, "no such artifact folder")
    mpath, apath = d / MANIFEST_FILE, d / ARRAYS_FILE
    if not mpath.exists():
        raise ArtifactError(mpath, "missing: not a fosplan artifact folder")
    text = read_bounded_bytes(mpath, MAX_MANIFEST_BYTES, "model manifest", error=ArtifactError)
    try:
        manifest = parse_json(text, mpath, error=ArtifactError)
    except ArtifactError as exc:
        raise ArtifactError(mpath, f"unparseable manifest: {exc.problem}") from None
    if not isinstance(manifest, dict) or manifest.get("format") != ARTIFACT_FORMAT:
        raise ArtifactError(mpath, f"is not a {ARTIFACT_FORMAT} manifest")
    found_kind = manifest.get("kind")
    if found_kind != kind:
        raise ArtifactError(mpath, f"holds a {str(found_kind)[:80]!r} artifact, expected "
                            f"{kind!r}")
    version = manifest.get("format_version")
    if isinstance(version, bool) or version != ARTIFACT_VERSION:
        raise ArtifactError(
            mpath, f"format version {str(version)[:20]} (written by fosplan "
            f"{str(manifest.get('fosplan_version', '?'))[:20]}) is not supported; this "
            f"fosplan reads format version {ARTIFACT_VERSION}"
        )
    params, spec, digest = (manifest.get(k) for k in ("params", "arrays", "arrays_sha256"))
    if not isinstance(params, dict) or not isinstance(spec, dict) or not isinstance(digest, str):
        raise ArtifactError(mpath, "lacks 'params', 'arrays' or 'arrays_sha256'")
    whole = manifest.get("sha256")
    if not isinstance(whole, str):
        raise ArtifactError(mpath, "lacks 'sha256', the digest of the whole artifact (written "
                            "before parameters were covered by it): save the model again")
    whole_actual = manifest_digest(manifest)
    if not apath.exists():
        raise ArtifactError(apath, f"missing: the manifest {MANIFEST_FILE} lists "
                            f"{len(spec)} arrays")
    payload = read_bounded_bytes(apath, MAX_NPZ_BYTES, "model arrays", allow_empty=True,
                                 error=ArtifactError)
    actual = hashlib.sha256(payload).hexdigest()
    if actual != digest:
        raise ArtifactError(
            apath, f"sha256 {actual[:16]}... does not match the manifest's {digest[:16]}... "
            f"({len(payload)} bytes): the file was altered, truncated or corrupted"
        )
    arrays = load_npz(payload, apath, error=ArtifactError)
    if set(arrays) != set(spec):
        raise ArtifactError(
            apath, f"holds arrays {sorted(arrays)[:20]}, the manifest lists "
            f"{sorted(spec)[:20]}"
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
    if whole_actual != whole:
        raise ManifestDigestError(
            mpath, f"sha256 {whole_actual[:16]}... of the manifest does not match its "
            f"recorded {whole[:16]}...: model.json was altered (parameters edited?) or "
            "corrupted", params, arrays)
    logger.debug("read %s artifact from %s (%d arrays)", kind, d, len(arrays))
    return params, arrays
