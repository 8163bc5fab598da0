"""What every figure shares: matplotlib set up once, input checks, the atomic PNG writer.

Figures are drawn from plain arrays and dicts. Every figure function validates its
input before drawing, writes one PNG atomically to ``out`` with
:func:`fosplan.core.io.atomic_write` (an existing file is replaced only once the new
one is complete), closes its figure even when writing fails, and returns ``out``.
Matplotlib is imported lazily with the Agg backend (no display needed).
"""

from __future__ import annotations

import logging
import numbers
import os
import re
from pathlib import Path
from typing import Any, Final

import numpy as np

from fosplan.core.io import atomic_write
from fosplan.errors import ShapeError, ValidationError

logger = logging.getLogger(__name__)

#: Resolution of the written PNG files, dots per inch.
DPI: Final = 120
#: Opacity of the grid lines of every panel.
GRID_ALPHA: Final = 0.3


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the Agg backend, imported on first use."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def check_out(out: str | os.PathLike[str]) -> Path:
    """``out`` as a Path; a ``.png`` name in an existing directory."""
    path = Path(out)
    if path.suffix.lower() != ".png":
        raise ValidationError(f"out = {str(path)!r} must name a PNG file (suffix '.png'), "
                              f"got suffix {path.suffix!r}")
    if not path.parent.is_dir():
        raise FileNotFoundError(f"out = {str(path)!r}: directory {str(path.parent)!r} "
                                "does not exist")
    return path


def float_array(name: str, value: Any) -> np.ndarray:
    """``value`` as a float64 array; a ValidationError naming ``name`` if it is not numeric."""
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"{name} = {value!r:.60} is not a numeric array: {exc}") from exc


def time_axis(name: str, t: Any) -> np.ndarray:
    """``t`` as a finite, non-decreasing float array of shape (T,) with T >= 1."""
    arr = float_array(name, t)
    if arr.ndim != 1 or arr.size == 0:
        raise ShapeError.expected(name, arr.shape, "(T,) with T >= 1")
    if not np.all(np.isfinite(arr)):
        bad = int(np.flatnonzero(~np.isfinite(arr))[0])
        raise ValidationError(f"{name}[{bad}] = {arr[bad]} s is not finite")
    back = np.flatnonzero(np.diff(arr) < 0)
    if back.size:
        i = int(back[0])
        raise ValidationError(f"{name} must be non-decreasing, but {name}[{i + 1}] = "
                              f"{arr[i + 1]:g} s < {name}[{i}] = {arr[i]:g} s")
    return arr


def per_time(name: str, value: Any, n_rows: int, n_cols: int, *, unit: str,
              allow_nan: bool) -> np.ndarray:
    """``value`` as a float array of shape (n_rows, n_cols); NaN only if ``allow_nan``."""
    arr = float_array(name, value)
    if arr.shape != (n_rows, n_cols):
        raise ShapeError.expected(name, arr.shape, f"({n_rows}, {n_cols}) = (T, {n_cols}) "
                                                   "matching the time axis")
    bad = np.isinf(arr) if allow_nan else ~np.isfinite(arr)
    if np.any(bad):
        i, j = (int(k) for k in np.argwhere(bad)[0])
        what = "finite or NaN (a gap)" if allow_nan else "finite"
        u = f" {unit}" if unit else ""
        raise ValidationError(f"{name}[{i}, {j}] = {arr[i, j]}{u} must be {what}")
    return arr


def real(name: str, value: Any) -> float:
    """``value`` as a finite float (bools are refused)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValidationError(f"{name} = {value!r} must be a real number")
    x = float(value)
    if not np.isfinite(x):
        raise ValidationError(f"{name} = {x} must be finite")
    return x


def save(fig: Any, plt: Any, out: Path, *, dpi: int = DPI) -> Path:
    """Write ``fig`` atomically to ``out`` (format from its suffix, PNG by default) and
    close it, also on failure."""
    try:
        with atomic_write(out, "wb") as fh:
            fig.savefig(fh, format=out.suffix.lstrip(".").lower() or "png", dpi=dpi)
    finally:
        plt.close(fig)
    logger.debug("figure written to %s", out)
    return out


def task_label(task: str) -> str:
    """``tau3`` -> ``τ3`` for axis labels; other names unchanged."""
    return re.sub(r"^tau(\d+)$", r"τ\1", task)
