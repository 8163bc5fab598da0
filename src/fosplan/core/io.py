"""File input and output at the boundary: atomic writers and bounded readers.

Writing. A file is written whole or not at all: the bytes go to a temporary file
beside the target, which is synced and renamed over it (:func:`os.replace`, atomic on
one file system); on failure the temporary file is removed and the target is kept. A
folder (a dataset, a model artifact, a pickup) is written complete into a temporary
folder beside its target (:func:`make_temp_dir`) and moved into place by
:func:`replace_dir` (the old folder is moved aside, the new one renamed in, the old
one removed; if the second rename fails the old folder is put back). The temporary
names carry the writer's process id, so :func:`remove_stale_temp_dirs` can clear (or,
for a moved-aside old folder whose target is gone, restore) what a killed writer left.

Reading. Every reader goes through :func:`read_bounded_bytes` (or
:func:`open_regular_file`): only regular files are opened (a FIFO would block forever,
``/dev/zero`` never ends), each kind of file has a size cap and no more is read.
:func:`parse_json` refuses what Python's :mod:`json` silently accepts (NaN, infinity,
``1e400`` read as infinity, duplicate keys, integers beyond int64, nesting deeper
than :data:`MAX_JSON_DEPTH`). Every refusal is a :class:`~fosplan.errors.FileFormatError`
(or the subclass the caller names) whose message starts with the path.
"""
from __future__ import annotations

import contextlib
import itertools
import json
import logging
import math
import os
import re
import secrets
import shutil
import stat
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any, BinaryIO, Final

from fosplan.errors import FileFormatError

__all__ = [
    "MAX_JSON_BYTES",
    "MAX_JSON_DEPTH",
    "MAX_MANIFEST_BYTES",
    "MAX_TRAJECTORY_BYTES",
    "atomic_write",
    "check_regular_file",
    "file_error",
    "make_temp_dir",
    "open_regular_file",
    "parse_json",
    "read_bounded_bytes",
    "read_bounded_text",
    "read_json_file",
    "remove_stale_temp_dirs",
    "replace_dir",
]

logger = logging.getLogger(__name__)

_MiB: Final = 1 << 20

#: Largest small JSON document (a package file, an observation.json, a testbed
#: instance, a MoCap run's metadata, a dataset header), bytes: 1 MiB. The largest of
#: these that fosplan writes is under 2 kB.
MAX_JSON_BYTES: Final = 1 * _MiB
#: Largest model manifest (``model.json``), bytes: 16 MiB. The embedded model's is
#: 44 kB (851 term names and the training report).
MAX_MANIFEST_BYTES: Final = 16 * _MiB
#: Largest trajectory file (CSV or JSON), bytes: 64 MiB. A 60 s trajectory of the
#: 7 joints at 1 kHz with per-edge FOS is 60 000 rows x 26 columns x about 22
#: characters, 34 MB.
MAX_TRAJECTORY_BYTES: Final = 64 * _MiB
#: Deepest nesting of objects and arrays in a JSON document fosplan reads: 32. The
#: embedded model's manifest, the deepest document fosplan writes, nests 6 levels.
MAX_JSON_DEPTH: Final = 32
_TEMP_NAME = r"\.{name}\.(?P<pid>\d+)\.[0-9a-f]+\.(?P<kind>tmp|old)"


# ------------------------------------------------------------------ writing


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


def _sibling(target: Path, kind: str) -> Path:
    """A fresh name ``.NAME.PID.TOKEN.KIND`` beside ``target`` (not created)."""
    return target.with_name(f".{target.name}.{os.getpid()}.{secrets.token_hex(6)}.{kind}")


def make_temp_dir(target: str | os.PathLike[str]) -> Path:
    """Create an empty temporary folder beside ``target`` for :func:`replace_dir`.

    Parameters
    ----------
    target : str or os.PathLike
        The folder that will be replaced; its parent must exist.

    Returns
    -------
    Path
        ``.NAME.PID.TOKEN.tmp`` in the parent of ``target`` (same file system, so the
        final rename is atomic), mode 0o700.
    """
    out = Path(target)
    for _ in range(100):
        tmp = _sibling(out, "tmp")
        try:
            tmp.mkdir(mode=0o700)
        except FileExistsError:
            continue
        return tmp
    raise FileExistsError(f"could not create a unique temporary folder beside {out}")


def replace_dir(tmp: str | os.PathLike[str], target: str | os.PathLike[str]) -> None:
    """Move the complete folder ``tmp`` to ``target``, replacing what was there.

    ``tmp`` must be on the same file system (create it with :func:`make_temp_dir`). On
    failure ``target`` keeps its previous folder (or stays absent) and the exception
    propagates; ``tmp`` is left for the caller to remove.
    """
    src, out = Path(tmp), Path(target)
    if not out.exists():
        src.rename(out)
        _fsync_directory(out.parent)
        return
    old = _sibling(out, "old")
    out.rename(old)
    try:
        src.rename(out)
    except BaseException:
        old.rename(out)  # put the previous folder back
        raise
    _fsync_directory(out.parent)
    shutil.rmtree(old, ignore_errors=True)


def _process_alive(pid: int) -> bool:
    """Whether process ``pid`` still runs (POSIX; elsewhere every writer counts as alive)."""
    if pid == os.getpid() or os.name != "posix":  # on Windows os.kill(pid, 0) is Ctrl+C
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # PermissionError: another user's running process
        return True
    return True


def remove_stale_temp_dirs(target: str | os.PathLike[str]) -> list[Path]:
    """Clear what a killed writer of ``target`` left beside it.

    A temporary folder ``.NAME.PID.TOKEN.tmp`` of a process that no longer runs is
    removed. A moved-aside previous folder ``.NAME.PID.TOKEN.old`` of such a process
    is put back when ``target`` is missing (the writer died between the two renames
    of :func:`replace_dir`) and removed otherwise. Folders of running writers are
    left alone, so concurrent writers of one target do not disturb each other.

    Parameters
    ----------
    target : str or os.PathLike
        The folder a writer is about to replace.

    Returns
    -------
    list of Path
        The leftovers removed or restored.
    """
    out = Path(target)
    if not out.parent.is_dir():
        return []
    pattern = re.compile(_TEMP_NAME.format(name=re.escape(out.name)))
    done: list[Path] = []
    for entry in sorted(out.parent.iterdir()):
        m = pattern.fullmatch(entry.name)
        if m is None or entry.is_symlink() or not entry.is_dir() or _process_alive(
                int(m["pid"])):
            continue
        if m["kind"] == "old" and not out.exists():
            with contextlib.suppress(OSError):  # if it cannot be put back, it is kept
                entry.rename(out)
                logger.warning("restored %s from %s, left by an interrupted writer", out,
                               entry.name)
                done.append(entry)
            continue
        shutil.rmtree(entry, ignore_errors=True)
        logger.info("removed %s, left by an interrupted writer of %s", entry.name, out.name)
        done.append(entry)
    return done


# ------------------------------------------------------------------ reading


_KINDS: Final = ((stat.S_ISDIR, "directory"), (stat.S_ISFIFO, "FIFO (named pipe)"),
                 (stat.S_ISCHR, "character device"), (stat.S_ISBLK, "block device"),
                 (stat.S_ISSOCK, "socket"))


def _kind_of(mode: int) -> str:
    return next((name for test, name in _KINDS if test(mode)), "special file")


def _size(n: int) -> str:
    return f"{n / _MiB:.3g} MiB" if n >= _MiB else f"{n} bytes"


def _check_mode(path: Path, st: os.stat_result, what: str,
                error: type[FileFormatError]) -> None:
    if stat.S_ISREG(st.st_mode):
        return
    if stat.S_ISDIR(st.st_mode):
        raise error(path, f"is a directory, not a {what} file")
    raise error(path, f"is a {_kind_of(st.st_mode)}, not a regular {what} file (FIFOs, "
                "devices and sockets are refused)")


def file_error(path: str | os.PathLike[str], problem: str, *, field: str | None = None,
               error: type[FileFormatError] = FileFormatError) -> FileFormatError:
    """A :class:`~fosplan.errors.FileFormatError` (or ``error``) about ``field`` of a file.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    problem : str
        The message after the path.
    field : str, optional
        The key it is about (``"package.mass_kg"``), kept as the error's ``field``.
    error : type of FileFormatError
        The class to build.
    """
    err = error(Path(path), problem)
    err.field = field
    return err


def check_regular_file(path: str | os.PathLike[str], what: str = "input", *,
                       error: type[FileFormatError] = FileFormatError) -> os.stat_result:
    """Refuse anything but an existing regular file, before it is opened.

    Parameters
    ----------
    path : str or os.PathLike
        The file (symbolic links are followed).
    what : str
        What the file should be, for the message (e.g. ``"point-cloud"``).
    error : type of FileFormatError
        The error raised (e.g. :class:`~fosplan.errors.ArtifactError`).

    Returns
    -------
    os.stat_result
        Its status.

    Raises
    ------
    FileFormatError
        ``no such file``, ``is a directory``, ``is a FIFO (named pipe)`` (or a device or
        socket), or the operating system's reason it cannot be examined.
    """
    p = Path(path)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise error(p, "no such file") from None
    except (OSError, ValueError) as exc:
        reason = getattr(exc, "strerror", None) or exc
        raise error(p, f"cannot be read ({reason})") from None
    _check_mode(p, st, what, error)
    return st


def _check_cap(path: Path, size: int, max_bytes: int, what: str,
               error: type[FileFormatError]) -> None:
    if size > max_bytes:
        raise error(path, f"is {_size(size)} ({size} bytes); a {what} file may have at most "
                    f"{_size(max_bytes)} ({max_bytes} bytes)")


@contextlib.contextmanager
def open_regular_file(path: str | os.PathLike[str], max_bytes: int, what: str = "input", *,
                      error: type[FileFormatError] = FileFormatError) -> Iterator[BinaryIO]:
    """Open a regular file of at most ``max_bytes`` for binary reading.

    The file is checked with :func:`os.stat` before it is opened, opened without
    blocking (a FIFO swapped in meanwhile does not hang) and checked again on the open
    descriptor, so what is read is the file that was checked.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    max_bytes : int
        Size cap of this kind of file, bytes.
    what : str
        What the file should be, for messages.
    error : type of FileFormatError
        The error raised.

    Yields
    ------
    BinaryIO
        The open file.
    """
    p = Path(path)
    st = check_regular_file(p, what, error=error)
    _check_cap(p, st.st_size, max_bytes, what, error)
    flags = (os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0)
             | getattr(os, "O_BINARY", 0) | getattr(os, "O_CLOEXEC", 0))
    try:
        fd = os.open(p, flags)
    except FileNotFoundError:
        raise error(p, "no such file") from None
    except OSError as exc:
        raise error(p, f"cannot be read ({exc.strerror or exc})") from None
    try:
        fst = os.fstat(fd)
        _check_mode(p, fst, what, error)
        _check_cap(p, fst.st_size, max_bytes, what, error)
        with contextlib.suppress(AttributeError, OSError):
            os.set_blocking(fd, True)
        stream = os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise
    with stream:
        yield stream


def read_bounded_bytes(path: str | os.PathLike[str], max_bytes: int, what: str = "input", *,
                       allow_empty: bool = False,
                       error: type[FileFormatError] = FileFormatError) -> bytes:
    """The content of a regular file of at most ``max_bytes``.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    max_bytes : int
        Size cap of this kind of file, bytes; a file that grows past it while it is
        read is refused too.
    what : str
        What the file should be, for messages (``"observation"``, ``"point-cloud"``).
    allow_empty : bool, default False
        Accept a file of 0 bytes.
    error : type of FileFormatError
        The error raised.

    Returns
    -------
    bytes

    Raises
    ------
    FileFormatError
        Missing, not a regular file, larger than ``max_bytes``, empty, or unreadable.
    """
    p = Path(path)
    with open_regular_file(p, max_bytes, what, error=error) as stream:
        try:
            data = stream.read(max_bytes + 1)
        except OSError as exc:
            raise error(p, f"cannot be read ({exc.strerror or exc})") from None
    _check_cap(p, len(data), max_bytes, what, error)
    if not data and not allow_empty:
        raise error(p, "file is empty (0 bytes)")
    return data


def read_bounded_text(path: str | os.PathLike[str], max_bytes: int, what: str = "input", *,
                      encoding: str = "utf-8",
                      error: type[FileFormatError] = FileFormatError) -> str:
    """:func:`read_bounded_bytes` decoded as ``encoding`` (strictly), a str."""
    data = read_bounded_bytes(path, max_bytes, what, error=error)
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as exc:
        raise error(Path(path), f"is not {encoding.upper()} text ({exc.reason} at byte "
                    f"{exc.start})") from None


# Only a number with a 3-digit positive exponent or 19 digits in a row can overflow
# float64 or int64; documents without one are parsed at C speed.
_RISKY_NUMBER: Final = re.compile(r"[eE]\+?0*[1-9][0-9]{2,}|[0-9]{19,}")


class _Bad:
    """Stands in for a refused value until its key path is known (:func:`_locate_bad`)."""

    __slots__ = ("why",)

    def __init__(self, why: str) -> None:
        self.why = why


def _number_hooks(found: list[_Bad]) -> dict[str, Any]:
    """Parser hooks that replace refused numbers by a :class:`_Bad` noted in ``found``."""

    def bad(why: str) -> _Bad:
        found.append(_Bad(why))
        return found[-1]

    def parse_float(text: str) -> float | _Bad:
        v = float(text)
        if not math.isfinite(v):
            return bad(f"{text[:40]} is beyond the float64 range (about ±1.8e308)")
        return v

    def parse_int(text: str) -> int | _Bad:
        if len(text.lstrip("-")) > 19 or not -(2**63) <= int(text) < 2**63:
            return bad(f"{text[:40]}{'...' if len(text) > 40 else ''} is an integer beyond "
                       "the int64 range")
        return int(text)

    def parse_constant(text: str) -> _Bad:
        return bad(f"{text} is not a number (NaN and infinity are refused)")

    return {"parse_float": parse_float, "parse_int": parse_int,
            "parse_constant": parse_constant}


_JSON_STRING: Final = re.compile(r'"(?:[^"\\]|\\.)*"')
_NOT_BRACKET: Final = re.compile(r"[^\[\]{}]+")
_BRACKET_STEP: Final = {"[": 1, "{": 1, "]": -1, "}": -1}


def _text_depth(text: str) -> int:
    """Nesting depth of a JSON text, counted on its brackets outside strings."""
    brackets = _NOT_BRACKET.sub("", _JSON_STRING.sub("", text))
    return max(itertools.accumulate(map(_BRACKET_STEP.__getitem__, brackets)), default=0)


def _json_object(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise ValueError(f"key {key[:80]!r} appears twice in one object")
        out[key] = value
    return out


def _locate_bad(doc: Any) -> str:
    """The key path and reason of the first refused value (``mass_kg = 1e400 is ...``)."""
    stack: list[tuple[Any, str]] = [(doc, "")]
    while stack:
        node, where = stack.pop()
        if isinstance(node, _Bad):
            return f"{where.lstrip('.') or 'value'} = {node.why}"
        if isinstance(node, dict):
            items = [(v, f"{where}.{k}") for k, v in node.items()]
        elif isinstance(node, list):
            items = [(v, f"{where}[{i}]") for i, v in enumerate(node)]
        else:
            continue
        stack.extend(reversed(items))
    return "a number"  # pragma: no cover - a noted value is always in the document


def parse_json(data: bytes | str, path: str | os.PathLike[str], *,
               max_depth: int = MAX_JSON_DEPTH,
               error: type[FileFormatError] = FileFormatError) -> Any:
    """Parse a JSON document strictly.

    Beyond the JSON grammar this refuses NaN and ``Infinity`` (which Python's
    :mod:`json` accepts), numbers outside the float64 range (``1e400``, which it reads
    as infinity), integers outside int64, a key repeated in one object, and nesting
    deeper than ``max_depth``.

    Parameters
    ----------
    data : bytes or str
        The document; bytes must be UTF-8.
    path : str or os.PathLike
        The file it came from, for messages.
    max_depth : int, default MAX_JSON_DEPTH
        Deepest nesting of objects and arrays accepted.
    error : type of FileFormatError
        The error raised.

    Returns
    -------
    Any
        The parsed value (dict, list, str, int, float, bool or None).
    """
    p = Path(path)
    if isinstance(data, bytes):
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise error(p, f"is not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    else:
        text = data
    depth = _text_depth(text)
    if depth > max_depth:
        raise error(p, f"JSON nested {depth} levels deep; at most {max_depth} are accepted")
    found: list[_Bad] = []
    hooks = _number_hooks(found)
    if not _RISKY_NUMBER.search(text):  # no number can overflow: parse them at C speed
        del hooks["parse_float"], hooks["parse_int"]
    try:
        doc = json.loads(text, object_pairs_hook=_json_object, **hooks)
    except json.JSONDecodeError as exc:
        raise error(p, f"invalid JSON at line {exc.lineno}, column {exc.colno}: "
                    f"{exc.msg}") from None
    except RecursionError:
        raise error(p, f"JSON nested deeper than {max_depth} levels") from None
    except ValueError as exc:  # a repeated key, or an int of more than 4300 digits
        raise error(p, f"refused JSON value: {exc}") from None
    if found:
        raise error(p, f"refused JSON value: {_locate_bad(doc)}")
    return doc


def read_json_file(path: str | os.PathLike[str], *, max_bytes: int = MAX_JSON_BYTES,
                   what: str = "JSON", max_depth: int = MAX_JSON_DEPTH,
                   error: type[FileFormatError] = FileFormatError) -> Any:
    """Read a bounded regular file and parse it with :func:`parse_json`.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    max_bytes : int, default MAX_JSON_BYTES
        Size cap, bytes.
    what : str
        What the file should be, for messages.
    max_depth : int, default MAX_JSON_DEPTH
        Deepest nesting accepted.
    error : type of FileFormatError
        The error raised.

    Returns
    -------
    Any
        The parsed document.
    """
    data = read_bounded_bytes(path, max_bytes, what, error=error)
    return parse_json(data, path, max_depth=max_depth, error=error)
