"""Bounded reading of ``.npz`` archives (MoCap runs, model artifacts).

``numpy.load`` trusts an archive: it decompresses a member before anything checks its
size, allocates the array an ``.npy`` header declares before it reads a byte, and
builds the zip directory of however many members the archive declares.
:func:`load_npz` checks all three first. The bytes come from
:func:`fosplan.core.io.read_bounded_bytes`, so the file itself is bounded as well.
"""

from __future__ import annotations

import io
import math
import os
import re
import struct
import zipfile
import zlib
from collections.abc import Collection, Sequence
from pathlib import Path
from typing import BinaryIO, Final

import numpy as np

from fosplan.errors import FileFormatError

__all__ = ["MAX_NPZ_BYTES", "MAX_NPZ_MEMBERS", "MAX_NPZ_UNCOMPRESSED_BYTES", "load_npz"]

_MiB: Final = 1 << 20

#: Largest ``.npz`` file (a MoCap run, a model's ``arrays.npz``), bytes: 256 MiB. The
#: largest published MoCap run is 3.3 MB, the embedded model's arrays 0.95 MB.
MAX_NPZ_BYTES: Final = 256 * _MiB
#: Largest sum of the uncompressed member sizes of an ``.npz`` archive, bytes: 256 MiB
#: (a deflated archive may expand about 1000-fold; this bounds what is decompressed).
MAX_NPZ_UNCOMPRESSED_BYTES: Final = 256 * _MiB
#: Most members of an ``.npz`` archive: 256 (a MoCap run has 11, the embedded model 12).
MAX_NPZ_MEMBERS: Final = 256


def _size(n: int) -> str:
    return f"{n / _MiB:.3g} MiB" if n >= _MiB else f"{n} bytes"


_NPY_MEMBER = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,127}\.npy")
_EOCD = b"PK\x05\x06"


def _zip_entry_count(data: bytes) -> int | None:
    """Entries declared by the end-of-central-directory record, or None when absent."""
    at = data.rfind(_EOCD, max(0, len(data) - 22 - 65535))
    if at < 0 or len(data) - at < 22:
        return None
    return int(struct.unpack_from("<H", data, at + 10)[0])


def _open_archive(data: bytes, path: Path, error: type[FileFormatError],
                  max_members: int) -> zipfile.ZipFile:
    if data[:6] == b"\x93NUMPY":
        raise error(path, "is a single .npy array, expected an .npz archive")
    zip_magic = data[:4] == b"PK\x03\x04"
    declared = _zip_entry_count(data)
    if declared is not None and declared > max_members:
        raise error(path, f"the archive declares {declared} members; an .npz archive may "
                    f"have at most {max_members}")
    try:
        return zipfile.ZipFile(io.BytesIO(data))
    except (zipfile.BadZipFile, zlib.error, OSError, ValueError, EOFError,
            NotImplementedError, struct.error) as exc:
        what = "truncated or corrupt .npz archive" if zip_magic else "not a readable .npz archive"
        raise error(path, f"{what} ({exc})") from None


def _check_members(path: Path, infos: Sequence[zipfile.ZipInfo], max_members: int,
                   max_total_bytes: int,
                   error: type[FileFormatError]) -> dict[str, zipfile.ZipInfo]:
    if len(infos) > max_members:
        raise error(path, f"holds {len(infos)} members; an .npz archive may have at most "
                    f"{max_members}")
    members: dict[str, zipfile.ZipInfo] = {}
    total = 0
    for info in infos:
        name = info.filename
        if not _NPY_MEMBER.fullmatch(name):
            raise error(path, f"member {name[:80]!r} is not an array of an .npz archive "
                        "(NAME.npy, NAME of at most 128 characters [A-Za-z0-9_.-])")
        key = name[:-4]
        if key in members:
            raise error(path, f"member {name!r} appears twice in the archive")
        if info.flag_bits & 0x1:
            raise error(path, f"member {name!r} is encrypted")
        if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
            raise error(path, f"member {name!r} uses zip compression method "
                        f"{info.compress_type}; .npz archives are stored or deflated")
        total += info.file_size
        if total > max_total_bytes:
            raise error(path, f"members declare {_size(total)} or more uncompressed; an .npz "
                        f"archive may expand to at most {_size(max_total_bytes)} "
                        f"({max_total_bytes} bytes)")
        members[key] = info
    return members


def _npy_header(stream: BinaryIO) -> tuple[tuple[int, ...], bool, np.dtype]:
    version = np.lib.format.read_magic(stream)
    if version == (1, 0):
        return np.lib.format.read_array_header_1_0(stream)
    if version in ((2, 0), (3, 0)):
        return np.lib.format.read_array_header_2_0(stream)
    raise ValueError(f"unsupported .npy format version {version}")


def _read_member(archive: zipfile.ZipFile, info: zipfile.ZipInfo) -> np.ndarray:
    """One array, after its header is checked against the member's declared size."""
    with archive.open(info) as stream:
        shape, _fortran, dtype = _npy_header(stream)
        offset = stream.tell()
    if dtype.hasobject:
        raise ValueError("it holds Python objects; pickled arrays are refused")
    if not all(isinstance(s, int) and s >= 0 for s in shape):
        raise ValueError(f"its header declares the shape {shape}")
    nbytes = math.prod(shape) * dtype.itemsize
    if nbytes != info.file_size - offset:
        raise ValueError(f"its header declares shape {shape} of {dtype.str} ({nbytes} bytes) "
                         f"but the member holds {info.file_size - offset} bytes of data")
    with archive.open(info) as stream:
        return np.lib.format.read_array(stream, allow_pickle=False)


def load_npz(data: bytes, path: str | os.PathLike[str], *, load: Collection[str] | None = None,
             required: Sequence[str] = (), max_members: int = MAX_NPZ_MEMBERS,
             max_total_bytes: int = MAX_NPZ_UNCOMPRESSED_BYTES,
             error: type[FileFormatError] = FileFormatError) -> dict[str, np.ndarray]:
    """The arrays of an ``.npz`` archive, checked before anything is decompressed.

    Every member must be ``NAME.npy`` (no folders, no duplicates, stored or deflated,
    not encrypted); the archive's member count and the sum of the declared
    uncompressed sizes are capped; each loaded array's ``.npy`` header must declare
    exactly the bytes its member holds and no Python objects. Only then is it read
    (``allow_pickle=False``); the zip reader stops at the declared size and checks the
    CRC.

    Parameters
    ----------
    data : bytes
        The archive's bytes (read with :func:`read_bounded_bytes`).
    path : str or os.PathLike
        The file they came from, for messages.
    load : collection of str, optional
        Names of the arrays to load (default: all); others are checked, not read.
    required : sequence of str
        Names that must be present.
    max_members : int, default MAX_NPZ_MEMBERS
    max_total_bytes : int, default MAX_NPZ_UNCOMPRESSED_BYTES
        Cap on the sum of the declared uncompressed member sizes, bytes.
    error : type of FileFormatError
        The error raised.

    Returns
    -------
    dict of str to ndarray
        By array name, in archive order.

    Raises
    ------
    FileFormatError
        ``is a single .npy array``, ``not a readable .npz archive``, ``truncated or
        corrupt .npz archive``, a refused member, ``lacks array(s) ...`` or ``array
        'NAME' cannot be read (...)``.
    """
    p = Path(path)
    archive = _open_archive(data, p, error, max_members)
    with archive:
        members = _check_members(p, archive.infolist(), max_members, max_total_bytes, error)
        missing = [k for k in required if k not in members]
        if missing:
            raise error(p, f"lacks array{'s' if len(missing) > 1 else ''} "
                        f"{', '.join(repr(k) for k in missing)} (found: "
                        f"{', '.join(members) or 'none'})")
        out: dict[str, np.ndarray] = {}
        for key, info in members.items():
            if load is not None and key not in load:
                continue
            try:
                out[key] = _read_member(archive, info)
            except (ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error,
                    NotImplementedError, struct.error, KeyError) as exc:
                raise error(p, f"array {key!r} cannot be read ({exc})") from None
    return out
