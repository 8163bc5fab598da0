"""Figures of the models' inputs and outputs: curvature, its envelope, Model 2's fit."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from fosplan.core.constants import N_EDGES
from fosplan.evaluation.figures.canvas import (
    GRID_ALPHA,
    check_out,
    per_time,
    pyplot,
    save,
    time_axis,
)

if TYPE_CHECKING:
    from fosplan.data.mocap import MocapRun
    from fosplan.models.training import AmplitudeRows
    from fosplan.perception.mocap import CurvatureSeries

__all__ = ["plot_curvature_amplitude", "plot_curvature_series", "plot_envelope"]


def plot_curvature_amplitude(
    t: np.ndarray,
    theta: np.ndarray,
    theta_static: np.ndarray,
    amplitude: np.ndarray,
    out: Path,
    *,
    title: str = "",
) -> Path:
    """Static and dynamic edge curvature (top) and oscillation envelope (bottom).

    Two stacked panels share the time axis; each edge keeps one colour in both. NaN
    values are gaps: the lines break there.

    Parameters
    ----------
    t : ndarray, shape (T,)
        Times, s; finite and non-decreasing.
    theta : ndarray, shape (T, 4)
        Dynamic edge curvature θ̂ per edge, rad (solid); NaN allowed.
    theta_static : ndarray, shape (T, 4)
        Static edge curvature θ^s per edge, rad (dashed); NaN allowed.
    amplitude : ndarray, shape (T, 4)
        Oscillation envelope A per edge, rad; NaN allowed.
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
        If a value is infinite, ``t`` decreases or ``out`` is not a ``.png``.
    """
    out = check_out(out)
    tt = time_axis("t", t)
    n = tt.size
    th = per_time("theta", theta, n, N_EDGES, unit="rad", allow_nan=True)
    ts = per_time("theta_static", theta_static, n, N_EDGES, unit="rad", allow_nan=True)
    amp = per_time("amplitude", amplitude, n, N_EDGES, unit="rad", allow_nan=True)

    plt = pyplot()
    fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(9, 6), layout="constrained",
                                   gridspec_kw={"height_ratios": [1.6, 1]})
    for j in range(N_EDGES):
        color = f"C{j}"
        ax1.plot(tt, ts[:, j], color=color, ls="--", lw=1.0, label=rf"$\theta^s$, edge {j + 1}")
        ax1.plot(tt, th[:, j], color=color, ls="-", lw=1.1, label=rf"$\hat\theta$, edge {j + 1}")
        ax2.plot(tt, amp[:, j], color=color, lw=1.1, label=f"edge {j + 1}")
    ax1.set_ylabel("edge curvature (rad)")
    ax1.set_title(title or r"Static $\theta^s$ (dashed) and dynamic $\hat\theta$ (solid) "
                  "edge curvature")
    ax1.legend(ncol=4, fontsize=7, loc="best")
    ax1.grid(alpha=GRID_ALPHA)
    ax2.set_ylabel("envelope A (rad)")
    ax2.set_xlabel("time (s)")
    ax2.legend(ncol=4, fontsize=8, loc="best")
    ax2.grid(alpha=GRID_ALPHA)
    return save(fig, plt, out)


def plot_curvature_series(series: CurvatureSeries, run: MocapRun, out: Path) -> None:
    """Draw θ1..θ4 over time with the tool speed beneath, written atomically to ``out``."""
    plt = pyplot()
    fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(9, 5.5),
                                   gridspec_kw={"height_ratios": [2.2, 1]})
    for j in range(N_EDGES):
        ax1.plot(series.t, series.theta[:, j], lw=0.9, label=f"θ{j + 1}")
    ax1.set_ylabel("edge curvature θ (rad)")
    ax1.legend(ncol=4, fontsize=8, loc="upper left")
    ax1.set_title(f"{run.name}: {run.mass_kg:.3f} kg, edge curvature from MoCap markers")
    ax1.grid(alpha=0.3)
    ax2.plot(series.t, series.tool_speed, color="k", lw=0.9)
    ax2.set_ylabel("tool speed (m/s)")
    ax2.set_xlabel("time (s)")
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    save(fig, plt, Path(out))


def plot_envelope(rows: AmplitudeRows, predictions: dict[str, np.ndarray], out: Path,
                  title: str) -> None:
    """Measured vs predicted envelope A over time, one panel per edge, written atomically.

    Parameters
    ----------
    rows : AmplitudeRows
        Rows of one experiment (``t``, ``edge``, measured ``A``).
    predictions : dict of str to ndarray, shape (N,)
        Predicted A per model name (``sindy``, ``ridge``, ``mean``), rad.
    """
    plt = pyplot()
    edges = sorted(set(rows.edge.tolist()))
    fig, axes = plt.subplots(len(edges), 1, sharex=True, figsize=(9, 1.9 * len(edges) + 0.8),
                             squeeze=False)
    styles = {"sindy": ("C3", "-", "SINDy (Model 2)"), "ridge": ("C0", "--", "ridge"),
              "mean": ("0.5", ":", "mean")}
    for ax, j in zip(axes[:, 0], edges, strict=True):
        m = rows.edge == j
        order = np.argsort(rows.t[m])
        t = rows.t[m][order]
        # break the lines where rows are missing (envelope gaps, discarded ends)
        step = np.diff(t)
        gap = step > 1.5 * np.median(step) if step.size else np.zeros(0, dtype=bool)

        def broken(v: np.ndarray, gap: np.ndarray = gap) -> np.ndarray:
            return np.insert(np.asarray(v, dtype=np.float64), np.flatnonzero(gap) + 1, np.nan)

        tb = broken(t)
        ax.plot(tb, broken(rows.A[m][order]), color="k", lw=1.2, label="measured (Hilbert)")
        for name, pred in predictions.items():
            color, ls, label = styles.get(name, ("C2", "-", name))
            ax.plot(tb, broken(np.asarray(pred)[m][order]), color=color, ls=ls, lw=1.0,
                    label=label)
        ax.set_ylabel(f"A, edge {j + 1} (rad)")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(ncol=4, fontsize=8, loc="upper right")
    axes[0, 0].set_title(title)
    axes[-1, 0].set_xlabel("time (s)")
    fig.tight_layout()
    save(fig, plt, Path(out))
