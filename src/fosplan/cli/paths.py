"""Checks of the paths a command is asked to read or write, before any work starts.

A command that writes a folder refuses a file in its place (or anywhere above it) and
an existing non-empty folder unless ``--overwrite``; a command that writes a file
refuses a folder in its place and a suffix it cannot write.
"""

from __future__ import annotations

from pathlib import Path

from fosplan.errors import ValidationError

__all__ = ["check_folder_path", "check_output_file", "check_output_folder"]


def _blocking_file(path: Path) -> Path | None:
    """The existing file (not a folder) at ``path`` or above it, if any."""
    for p in (path, *path.parents):
        if p.exists() or p.is_symlink():
            return None if p.is_dir() else p
    return None


def check_folder_path(path: Path, option: str) -> None:
    """Check that a folder can be created or written at ``path``.

    Parameters
    ----------
    path : Path
        The folder (it may exist, and need not be empty).
    option : str
        The option's name in the message (``"--out"``).

    Raises
    ------
    ValidationError
        If ``path``, or a folder above it, is an existing file.
    """
    blocking = _blocking_file(path)
    if blocking == path:
        raise ValidationError(f"{option} {path} is not a folder (a file of that name exists); "
                              "remove it or choose another path", field=option)
    if blocking is not None:
        raise ValidationError(f"{option} {path}: {blocking} is a file, not a folder",
                              field=option)


def check_output_folder(out: Path, overwrite: bool, *, option: str = "--out") -> None:
    """Refuse to write into a non-empty folder unless ``--overwrite`` was given.

    Parameters
    ----------
    out : Path
        The output folder.
    overwrite : bool
        ``--overwrite``.
    option : str, default "--out"
        The option's name in the message.

    Raises
    ------
    ValidationError
        If ``out`` or a folder above it is a file (whatever ``overwrite`` says: it
        replaces a folder, never a file), or ``out`` is a non-empty folder and
        ``overwrite`` is False.
    """
    check_folder_path(out, option)
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise ValidationError(f"{out} exists and is not empty; pass --overwrite to replace it",
                              field=option)


def check_output_file(path: Path, option: str, *, suffixes: tuple[str, ...] = ()) -> None:
    """Check, before any work, that a file can be written at ``path``.

    Parameters
    ----------
    path : Path
        The file to write (it may exist: it is replaced).
    option : str
        The option's name in the message (``"--plot"``).
    suffixes : tuple of str, default ()
        Accepted file name endings, lower case with the dot (``(".png",)``); empty:
        any.

    Raises
    ------
    ValidationError
        If the name has another ending, ``path`` is a folder, or its folder does not
        exist or is a file.
    """
    if suffixes and path.suffix.lower() not in suffixes:
        raise ValidationError(f"{option} {path}: write a {' or '.join(suffixes)} file "
                              f"(name it *{suffixes[0]})", field=option)
    if path.is_dir():
        raise ValidationError(f"{option} {path} is a folder; give a file name", field=option)
    parent = path.parent
    if not parent.is_dir():
        what = "is a file" if parent.exists() else "does not exist"
        raise ValidationError(f"{option} {path}: its folder {parent} {what}", field=option)
