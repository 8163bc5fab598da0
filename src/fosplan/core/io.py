"""Atomic file output: a file is either written whole or not at all.

The bytes go to a temporary file in the target's directory, which is flushed,
synced and then renamed over the target with :func:`os.replace` (atomic on POSIX and
Windows when both are on one file system). If anything fails before the rename,
the temporary file is removed and the target keeps its previous content.

A folder (a dataset, a model artifact) is written complete into a temporary folder
beside its target and moved into place by :func:`replace_dir`: the old folder is moved
aside, the new one renamed in, and the old one removed; if the second rename fails the
old folder is put back, so the target is always either the old folder or the new one.
"""

from __future__ import annotations

import contextlib
import logging
import os
import secrets
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

__all__ = ["atomic_write", "replace_dir"]

logger = logging.getLogger(__name__)


def _open_temp(target: Path) -> tuple[Path, int]:
    """Create a new, empty temporary file beside ``target``; return its path and fd."""
    for _ in range(100):
        tmp = target.with_name(f".{target.name}.{secrets.token_hex(6)}.tmp")
        try:
            # Mode 0o666 filtered by the umask, as a plain open(target, "w") would give.
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0),
                         0o666)
        except FileExistsError:
            continue
        return tmp, fd
    raise FileExistsError(f"could not create a unique temporary file beside {target}")


def _fsync_directory(directory: Path) -> None:
    """Persist the rename on POSIX; directories cannot be opened on Windows."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike[str], mode: str = "w", **kwargs: object) -> Iterator[IO]:
    """Open a stream whose content replaces ``path`` only if the ``with`` block succeeds.

    Parameters
    ----------
    path : str or os.PathLike
        Final destination. Its parent directory must exist.
    mode : {"w", "wb"}
        Text or binary.
    **kwargs
        Passed to :func:`os.fdopen` (for example ``newline=""`` for CSV).

    Yields
    ------
    IO
        Stream on the temporary file.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"mode = {mode!r} is not one of 'w', 'wb'")
    target = Path(path)
    tmp, fd = _open_temp(target)
    try:
        with os.fdopen(fd, mode, **kwargs) as stream:
            yield stream
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise
    logger.debug("wrote %s atomically", target)
    _fsync_directory(target.parent)


def replace_dir(tmp: str | os.PathLike[str], target: str | os.PathLike[str]) -> None:
    """Move the complete folder ``tmp`` to ``target``, replacing what was there.

    ``tmp`` must be on the same file system (create it beside ``target``). On failure
    ``target`` keeps its previous folder (or stays absent) and the exception propagates;
    ``tmp`` is left for the caller to remove.
    """
    src, out = Path(tmp), Path(target)
    if not out.exists():
        src.rename(out)
        _fsync_directory(out.parent)
        return
    old = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".old", dir=out.parent))
    old.rmdir()
    out.rename(old)
    try:
        src.rename(out)
    except BaseException:
        old.rename(out)  # put the previous folder back
        raise
    _fsync_directory(out.parent)
    shutil.rmtree(old, ignore_errors=True)
