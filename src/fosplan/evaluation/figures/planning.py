"""Figures of planned motion: the FOS profile, joint speeds, Table V transport times."""

from __future__ import annotations

import logging
import numbers
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Final

import numpy as np

from fosplan.core.constants import N_EDGES
from fosplan.errors import ShapeError, ValidationError
from fosplan.evaluation.figures.canvas import (
    GRID_ALPHA,
    check_out,
    float_array,
    per_time,
    pyplot,
    real,
    save,
    task_label,
    time_axis,
)

__all__ = ["plot_fos_profile", "plot_joint_speeds", "plot_transport_times",
           "transport_time_summary"]

logger = logging.getLogger(__name__)

N_JOINTS: Final = 7
#: Keys every row of :func:`plot_transport_times` must carry (``oracle_s`` is optional).
TRANSPORT_KEYS: Final = ("task", "package", "fast_s", "conservative_s", "optimized_s")
_TIME_KEYS: Final = ("fast_s", "conservative_s", "optimized_s", "oracle_s")


# ---------------------------------------------------------------------------- FOS
def plot_fos_profile(
    t: np.ndarray,
    fos: np.ndarray,
    threshold: float,
    out: Path,
    *,
    title: str = "",
    std: np.ndarray | None = None,
    lower: np.ndarray | None = None,
) -> Path:
    """Predicted Factor of Safety per package edge over a trajectory.

    The four edges are drawn as lines, the threshold as a dashed horizontal line with
    the region below it shaded light red, and the smallest FOS of ``fos`` is marked
    with a dot and annotated ("min 1.083 at 0.42 s, edge 2").

    Parameters
    ----------
    t : ndarray, shape (T,)
        Waypoint times, s; finite and non-decreasing.
    fos : ndarray, shape (T, 4)
        FOS per waypoint and edge (dimensionless); NaN marks a gap (the line breaks).
        At least one value must be finite.
    threshold : float
        FOS threshold (dimensionless), finite and > 0.
    out : Path
        Destination ``.png``; its directory must exist.
    title : str, optional
        Figure title; a default one is used when empty.
    std : ndarray, shape (T, 4), optional
        Predictive standard deviation of the FOS, >= 0 (NaN allowed); drawn as a light
        band ``fos ± std`` per edge.
    lower : ndarray, shape (T, 4), optional
        Lower confidence bound of the FOS (NaN allowed); drawn dotted per edge.

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    ShapeError
        If an array has the wrong shape.
    ValidationError
        If a value is infinite, ``t`` decreases, ``std`` is negative, ``threshold`` is
        not a positive finite number, ``fos`` is all NaN or ``out`` is not a ``.png``.
    """
    out = check_out(out)
    tt = time_axis("t", t)
    n = tt.size
    f = per_time("fos", fos, n, N_EDGES, unit="", allow_nan=True)
    if not np.any(np.isfinite(f)):
        raise ValidationError(f"fos (shape {f.shape}) has no finite value")
    thr = real("threshold", threshold)
    if thr <= 0:
        raise ValidationError.out_of_range("threshold", thr, lower=0.0)
    s = None if std is None else per_time("std", std, n, N_EDGES, unit="", allow_nan=True)
    if s is not None and np.any(s < 0):
        i, j = (int(k) for k in np.argwhere(s < 0)[0])
        raise ValidationError(f"std[{i}, {j}] = {s[i, j]:g} must be >= 0")
    lo = None if lower is None else per_time("lower", lower, n, N_EDGES, unit="",
                                              allow_nan=True)

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(9, 5), layout="constrained")
    for j in range(N_EDGES):
        color = f"C{j}"
        ax.plot(tt, f[:, j], color=color, lw=1.2, label=f"edge {j + 1}")
        if s is not None:
            ax.fill_between(tt, f[:, j] - s[:, j], f[:, j] + s[:, j], color=color,
                            alpha=0.15, lw=0, label="±1 s.d." if j == 0 else None)
        if lo is not None:
            ax.plot(tt, lo[:, j], color=color, ls=":", lw=1.1,
                    label="lower bound" if j == 0 else None)
    # y range: data, band, bound and threshold, 5 % margin; the shading then fills
    # everything from the bottom of the axes up to the threshold.
    shown = [f, np.array([thr])]
    if s is not None:
        shown += [f - s, f + s]
    if lo is not None:
        shown.append(lo)
    finite = np.concatenate([a[np.isfinite(a)] for a in shown])
    ymin, ymax = float(finite.min()), float(finite.max())
    pad = 0.05 * (ymax - ymin) if ymax > ymin else 0.05 * max(abs(ymax), 1.0)
    ax.set_ylim(ymin - pad, ymax + pad)
    ax.axhspan(ymin - pad, thr, color="red", alpha=0.08, lw=0, zorder=0,
               label="below threshold")
    ax.axhline(thr, color="k", ls="--", lw=1.0, label=f"threshold {thr:g}")

    i, j = np.unravel_index(int(np.nanargmin(f)), f.shape)
    fmin, tmin = float(f[i, j]), float(tt[i])
    ax.plot([tmin], [fmin], "o", color=f"C{j}", ms=6, mec="k", zorder=5)
    ax.annotate(f"min {fmin:.3f} at {tmin:.2f} s, edge {j + 1}", xy=(tmin, fmin),
                xytext=(12, 12), textcoords="offset points", fontsize=9,
                arrowprops={"arrowstyle": "-", "color": "0.3", "lw": 0.8},
                bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "0.6", "alpha": 0.9})
    ax.set_xlabel("time (s)")
    ax.set_ylabel("factor of safety (–)")
    ax.set_title(title or "Predicted factor of safety per edge")
    ax.grid(alpha=GRID_ALPHA)
    fig.legend(ncol=4, fontsize=8, loc="outside lower center")
    return save(fig, plt, out)


# ---------------------------------------------------------------------------- joints
def plot_joint_speeds(
    profiles: Mapping[str, tuple[np.ndarray, np.ndarray]],
    limits_rad_s: np.ndarray,
    out: Path,
    *,
    title: str = "",
) -> Path:
    """Absolute joint speeds of several trajectories against the velocity limits.

    One panel per joint (4 x 2 grid, the eighth cell holds the legend) shows
    ``|qd_j|`` in deg/s over time for every profile and the joint's limit dashed.

    Parameters
    ----------
    profiles : dict of str to (ndarray, shape (T,), ndarray, shape (T, 7))
        Per trajectory name (for example ``"fast"``, ``"conservative"``,
        ``"optimized"``): times, s (finite, non-decreasing), and joint velocities,
        rad/s (finite). T may differ between profiles. At least one profile.
    limits_rad_s : ndarray, shape (7,)
        Joint velocity limits, rad/s, finite and > 0.
    out : Path
        Destination ``.png``; its directory must exist.
    title : str, optional
        Figure title; a default one is used when empty.

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    ShapeError
        If an array has the wrong shape.
    ValidationError
        If ``profiles`` is empty or malformed, a value is not finite, a time axis
        decreases, a limit is not > 0 or ``out`` is not a ``.png``.
    """
    out = check_out(out)
    if not isinstance(profiles, Mapping) or not profiles:
        raise ValidationError(f"profiles = {profiles!r} must be a non-empty dict of "
                              "name -> (t, qd)")
    data: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for name, value in profiles.items():
        if not isinstance(name, str) or not name:
            raise ValidationError(f"profiles key {name!r} must be a non-empty str")
        if not isinstance(value, Sequence) or len(value) != 2:
            raise ValidationError(f"profiles[{name!r}] must be a pair (t, qd), got "
                                  f"{type(value).__name__}")
        tt = time_axis(f"profiles[{name!r}] t", value[0])
        qd = per_time(f"profiles[{name!r}] qd", value[1], tt.size, N_JOINTS, unit="rad/s",
                       allow_nan=False)
        data[name] = (tt, qd)
    lim = float_array("limits_rad_s", limits_rad_s)
    if lim.shape != (N_JOINTS,):
        raise ShapeError.expected("limits_rad_s", lim.shape, f"({N_JOINTS},)")
    bad = np.flatnonzero(~np.isfinite(lim) | (lim <= 0))
    if bad.size:
        k = int(bad[0])
        raise ValidationError(f"limits_rad_s[{k}] = {lim[k]} rad/s must be finite and > 0")
    lim_deg = np.degrees(lim)

    plt = pyplot()
    fig, axes = plt.subplots(4, 2, sharex=True, figsize=(10, 9), layout="constrained")
    cells = axes.ravel()
    handles: list[Any] = []
    for k in range(N_JOINTS):
        ax = cells[k]
        top = lim_deg[k]
        for c, (name, (tt, qd)) in enumerate(data.items()):
            speed = np.degrees(np.abs(qd[:, k]))
            top = max(top, float(speed.max()))  # a violation stays visible
            (line,) = ax.plot(tt, speed, color=f"C{c}", lw=1.0, label=name)
            if k == 0:
                handles.append(line)
        limit = ax.axhline(lim_deg[k], color="k", ls="--", lw=1.0,
                           label="velocity limit")
        if k == 0:
            handles.append(limit)
        ax.set_title(f"joint {k + 1} (limit {lim_deg[k]:.0f} deg/s)", fontsize=9)
        ax.set_ylabel(rf"$|\dot q_{k + 1}|$ (deg/s)")
        ax.set_ylim(0, 1.08 * top)
        ax.grid(alpha=GRID_ALPHA)
    legend_cell = cells[N_JOINTS]
    legend_cell.axis("off")
    legend_cell.legend(handles=handles, loc="center", fontsize=9, title="trajectory")
    # the legend cell shares x but draws no axis: label the lowest drawn panel instead
    cells[N_JOINTS - 1].set_xlabel("time (s)")
    cells[N_JOINTS - 2].set_xlabel("time (s)")
    cells[N_JOINTS - 2].xaxis.set_tick_params(labelbottom=True)
    fig.suptitle(title or "Absolute joint speed per joint against the velocity limit")
    return save(fig, plt, out)


# ---------------------------------------------------------------------------- Table V
def _row_time(rows_index: int, row: Mapping[str, Any], key: str) -> float | None:
    value = row.get(key)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValidationError(f"rows[{rows_index}][{key!r}] = {value!r} must be a time in s "
                              "or None")
    x = float(value)
    if not np.isfinite(x) or x <= 0:
        raise ValidationError(f"rows[{rows_index}][{key!r}] = {x:g} s must be finite and > 0 "
                              "(or None when missing)")
    return x


def _first(values: list[float | None], task: str, key: str) -> float | None:
    """First non-None value; a logged warning if the packages of one task disagree."""
    present = [v for v in values if v is not None]
    if not present:
        return None
    if any(v != present[0] for v in present):
        logger.warning("task %s: %s differs between packages (%s); using the first, %g s",
                       task, key, sorted(set(present)), present[0])
    return present[0]


def transport_time_summary(rows: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per-task summary of Table V rows: what :func:`plot_transport_times` draws.

    Parameters
    ----------
    rows : sequence of dict
        One row per (task, package) with ``"task"`` (str), ``"package"`` (str) and the
        transport times ``"fast_s"``, ``"conservative_s"``, ``"optimized_s"`` and,
        optionally, ``"oracle_s"``, s (a positive float, or None when missing).

    Returns
    -------
    dict of str to dict
        Per task, in order of first appearance, with float values in s or None:
        ``fast`` and ``conservative`` (the first non-None value of the task's rows: they
        are per-task quantities), ``optimized_mean``, ``optimized_min``,
        ``optimized_max``, ``oracle_mean``, ``oracle_min``, ``oracle_max`` (over the
        packages whose value is present), and ``improvement_percent``,
        ``100 (conservative - optimized_mean) / conservative``. Because conservative is
        common to the task this equals the mean over packages of the per-package
        improvement (as in :func:`fosplan.evaluation.table5.table_five`); it is None if
        either time is missing. Positive means optimized is faster.

    Raises
    ------
    ValidationError
        If ``rows`` is empty, a row lacks a required key, ``task`` or ``package`` is not
        a non-empty str, or a time is not a positive finite number or None.
    """
    if isinstance(rows, Mapping | str) or not isinstance(rows, Sequence) or not rows:
        raise ValidationError(f"rows must be a non-empty list of dicts, got "
                              f"{type(rows).__name__} {rows!r:.60}")
    grouped: dict[str, dict[str, list[float | None]]] = {}
    for i, row in enumerate(rows):
        if not isinstance(row, Mapping):
            raise ValidationError(f"rows[{i}] = {row!r} must be a dict")
        missing = [k for k in TRANSPORT_KEYS if k not in row]
        if missing:
            raise ValidationError(f"rows[{i}] lacks the key(s) {missing}; required: "
                                  f"{list(TRANSPORT_KEYS)}, optional: ['oracle_s']")
        for key in ("task", "package"):
            if not isinstance(row[key], str) or not row[key]:
                raise ValidationError(f"rows[{i}][{key!r}] = {row[key]!r} must be a "
                                      "non-empty str")
        g = grouped.setdefault(row["task"], {k: [] for k in _TIME_KEYS})
        for key in _TIME_KEYS:
            g[key].append(_row_time(i, row, key))

    def stats(values: list[float | None]) -> tuple[float | None, ...]:
        v = [x for x in values if x is not None]
        if not v:
            return None, None, None
        return float(np.mean(v)), float(min(v)), float(max(v))

    summary: dict[str, dict[str, Any]] = {}
    for task, g in grouped.items():
        fast = _first(g["fast_s"], task, "fast_s")
        cons = _first(g["conservative_s"], task, "conservative_s")
        opt_mean, opt_min, opt_max = stats(g["optimized_s"])
        orc_mean, orc_min, orc_max = stats(g["oracle_s"])
        improvement = (100.0 * (cons - opt_mean) / cons
                       if cons is not None and opt_mean is not None else None)
        summary[task] = {"fast": fast, "conservative": cons, "optimized_mean": opt_mean,
                         "optimized_min": opt_min, "optimized_max": opt_max,
                         "oracle_mean": orc_mean, "oracle_min": orc_min,
                         "oracle_max": orc_max, "improvement_percent": improvement}
    return summary


def improvement_label(percent: float) -> str:
    """Annotation text of an improvement: ``"21.9 % faster"`` or ``"3.0 % slower"``."""
    return f"{percent:.1f} % faster" if percent >= 0 else f"{-percent:.1f} % slower"


def plot_transport_times(
    rows: Sequence[Mapping[str, Any]],
    out: Path,
    *,
    title: str = "",
) -> Path:
    """Grouped bars of the transport times per task (Table V).

    Per task: fast, conservative, the mean over packages of optimized and, if any row
    has one, of oracle, the latter two with error bars from the minimum to the maximum
    over packages. The improvement of optimized over conservative (see
    :func:`transport_time_summary`) is written above each group. A missing (None) time
    is a missing bar.

    Parameters
    ----------
    rows : sequence of dict
        Rows as described in :func:`transport_time_summary`; times in s.
    out : Path
        Destination ``.png``; its directory must exist.
    title : str, optional
        Figure title; a default one is used when empty.

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    ValidationError
        If ``rows`` is malformed (see :func:`transport_time_summary`) or ``out`` is not
        a ``.png``.
    """
    out = check_out(out)
    summary = transport_time_summary(rows)
    tasks = list(summary)
    series = [("fast", "fast", None, None, "C3"),
              ("conservative", "conservative", None, None, "C0"),
              ("optimized_mean", "optimized (mean over packages)", "optimized_min",
               "optimized_max", "C2")]
    if any(s["oracle_mean"] is not None for s in summary.values()):
        series.append(("oracle_mean", "oracle (mean over packages)", "oracle_min",
                       "oracle_max", "0.55"))
    width = 0.8 / len(series)
    x = np.arange(len(tasks), dtype=np.float64)

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(max(6.0, 1.5 * len(tasks) + 2.0), 5), layout="constrained")
    tops = np.zeros(len(tasks))
    for k, (key, label, kmin, kmax, color) in enumerate(series):
        idx = [i for i, task in enumerate(tasks) if summary[task][key] is not None]
        if not idx:
            continue
        xs = x[idx] + (k - (len(series) - 1) / 2) * width
        h = np.array([summary[tasks[i]][key] for i in idx])
        yerr = None
        if kmin is not None:
            lo = np.array([summary[tasks[i]][kmin] for i in idx])
            hi = np.array([summary[tasks[i]][kmax] for i in idx])
            yerr = np.vstack([h - lo, hi - h])
            tops[idx] = np.maximum(tops[idx], hi)
        tops[idx] = np.maximum(tops[idx], h)
        ax.bar(xs, h, width=width, color=color, label=label, yerr=yerr, capsize=3,
               error_kw={"lw": 0.9})
    ymax = float(tops.max()) if tops.max() > 0 else 1.0
    for i, task in enumerate(tasks):
        imp = summary[task]["improvement_percent"]
        if imp is not None:
            ax.text(x[i], tops[i] + 0.03 * ymax, improvement_label(imp), ha="center",
                    va="bottom", fontsize=8)
        elif summary[task]["conservative"] is None:
            # no uniform scaling dropped none: say so where its bar would be
            ax.text(x[i] + (1 - (len(series) - 1) / 2) * width, 0.02 * ymax,
                    "no safe\nscaling", ha="center", va="bottom", fontsize=7,
                    rotation=90, color="C0")
    ax.set_ylim(0, 1.12 * ymax)
    ax.set_xticks(x, [task_label(task) for task in tasks])
    ax.set_xlabel("task (path)")
    ax.set_ylabel("transport time (s)")
    ax.set_title(title or "Transport time per task; text: optimized vs conservative")
    ax.grid(alpha=GRID_ALPHA, axis="y")
    ax.set_axisbelow(True)
    fig.legend(fontsize=8, loc="outside lower center", ncol=2)
    return save(fig, plt, out)
