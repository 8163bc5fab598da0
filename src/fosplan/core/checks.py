"""Input checks shared by every layer: arrays of a given shape and unit, finite and
positive numbers, read-only views. Each failure is a ValidationError or ShapeError
that names the value, the bound and the unit."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from fosplan.errors import ShapeError, ValidationError

__all__ = ["as_array", "check_finite", "check_increasing", "check_positive", "kernel_input",
           "readonly"]


def readonly(a: np.ndarray) -> np.ndarray:
    """Return ``a`` as a float64 array that the caller cannot mutate."""
    out = np.array(a, dtype=np.float64, copy=True)
    out.setflags(write=False)
    return out


def kernel_input(a: object, dtype: type = np.float64) -> np.ndarray:
    """``a`` as a read-only C-contiguous array of ``dtype``, for a compiled kernel's input.

    numba compiles one variant of a kernel per argument type, and whether an array is
    writeable is part of its type: a kernel fed writeable arrays by one caller and
    read-only ones by another is compiled (seconds each) and cached twice. Passing every
    input through this function keeps one variant. No copy when ``a`` already is a
    C-contiguous array of ``dtype``: a writeable one is wrapped in a read-only view (the
    caller's array stays writeable).

    Parameters
    ----------
    a : array_like
        The input.
    dtype : numpy dtype, default float64

    Returns
    -------
    ndarray
        Read-only, C-contiguous, of ``dtype`` and ``a``'s shape.
    """
    out = np.ascontiguousarray(a, dtype=dtype)
    if out.flags.writeable:
        out = out.view()
        out.flags.writeable = False
    return out


def as_array(
    field: str, value: object, shape: Sequence[int | None], *, unit: str = ""
) -> np.ndarray:
    """Convert ``value`` to a finite, read-only float64 array of the given shape.

    ``None`` in ``shape`` matches any length on that axis.
    """
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"{field} is not numeric: {exc}") from None
    want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
    if a.ndim != len(shape) or any(
        s is not None and s != g for s, g in zip(shape, a.shape, strict=True)
    ):
        raise ShapeError.expected(field, a.shape, want)
    check_finite(field, a, unit=unit)
    return readonly(a)


def check_finite(field: str, a: np.ndarray, *, unit: str = "") -> None:
    """Raise if ``a`` holds NaN or infinity, naming the first bad index."""
    bad = ~np.isfinite(a)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        u = f" {unit}" if unit else ""
        raise ValidationError(f"{field}{list(idx)} = {a[idx]}{u} is not finite")


def check_positive(field: str, value: float, *, unit: str, strict: bool = True) -> float:
    """Return ``value`` as float if it is finite and > 0 (>= 0 when not strict)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValidationError(f"{field} = {value!r} is not a number ({unit})") from None
    if not math.isfinite(v) or (v <= 0 if strict else v < 0):
        raise ValidationError(
            f"{field} = {v:g} {unit} must be {'>' if strict else '>='} 0 {unit}"
        )
    return v


def check_increasing(name: str, values: np.ndarray, *, unit: str = "",
                     symbol: str | None = None) -> None:
    """Refuse ``values`` (shape (N,)) unless it increases strictly.

    The message names the first offending pair, e.g. ``t must be strictly increasing:
    t[3] = 0.5 s <= t[2] = 0.5 s``; ``symbol`` is the letter used for the entries
    (default ``name``) and ``unit`` is appended to each value.
    """
    steps = np.diff(values)
    if (steps <= 0).any():
        k = int(np.argmax(steps <= 0))
        sym, u = symbol or name, f" {unit}" if unit else ""
        raise ValidationError(
            f"{name} must be strictly increasing: {sym}[{k + 1}] = {values[k + 1]:.9g}{u} "
            f"<= {sym}[{k}] = {values[k]:.9g}{u}")
