"""Figures of the reports (matplotlib, imported lazily, Agg backend)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from fosplan.core.io import atomic_write

if TYPE_CHECKING:
    from fosplan.data.mocap import MocapRun
    from fosplan.models.training import AmplitudeRows
    from fosplan.perception.mocap import CurvatureSeries

__all__ = ["plot_curvature_series", "plot_envelope"]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_curvature_series(series: CurvatureSeries, run: MocapRun, out: Path) -> None:
    """Draw θ1..θ4 over time with the tool speed beneath, written atomically to ``out``."""
    plt = _pyplot()
    fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(9, 5.5),
                                   gridspec_kw={"height_ratios": [2.2, 1]})
    for j in range(4):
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
    with atomic_write(out, "wb") as fh:
        fig.savefig(fh, format=out.suffix.lstrip(".") or "png", dpi=120)
    plt.close(fig)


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
    plt = _pyplot()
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
    with atomic_write(out, "wb") as fh:
        fig.savefig(fh, format=out.suffix.lstrip(".") or "png", dpi=120)
    plt.close(fig)
