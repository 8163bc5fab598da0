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


def plot_testbed_check(result: dict, out: Path) -> None:
    """Drops and smallest true margin against the uniform scaling, one panel per path.

    ``result`` is the output of :func:`fosplan.evaluation.testbed_check.testbed_check`;
    the total drops of P11-P19 and those of P16 and P19 are drawn against the factor,
    with the smallest true margin on a second axis and the conservative factor marked.
    Written atomically to ``out``.
    """
    plt = _pyplot()
    paths = result["paths"]
    n = max(len(paths), 1)
    cols = min(n, 3)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False)
    for ax, (task, row) in zip(axes.flat, paths.items(), strict=False):
        f = [c["factor"] for c in row["curve"]]
        ax.plot(f, [c["drops"] for c in row["curve"]], "o-", color="k", label="P11-P19")
        for name, colour in (("P16", "tab:blue"), ("P19", "tab:red")):
            ax.plot(f, [c["drops_by_package"][name] for c in row["curve"]], ".--",
                    color=colour, label=name)
        if row["conservative_factor"] is not None:
            ax.axvline(row["conservative_factor"], color="tab:green", lw=1,
                       label="conservative")
        ax.set_xlim(1.02, min(f) - 0.02)
        ax.set_ylim(-0.3, max(1, max(c["drops"] for c in row["curve"])) + 0.5)
        ax.yaxis.get_major_locator().set_params(integer=True)
        ax.set_xlabel("uniform limit scaling")
        ax.set_ylabel("drops")
        ax.set_title(f"{task}: fast {row['fast_s']:.2f} s")
        ax.grid(alpha=0.3)
        twin = ax.twinx()
        twin.plot(f, [c["min_margin"] for c in row["curve"]], color="tab:orange", lw=1)
        twin.axhline(1.0, color="tab:orange", lw=0.6, ls=":")
        twin.set_ylabel("smallest true margin", color="tab:orange")
        ax.legend(fontsize=7, loc="upper right")
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    fig.suptitle(f"virtual cell, prior {result['prior']['name']}, seed {result['seed']}: "
                 f"drops of {result['repeats']} pickups per package")
    fig.tight_layout()
    with atomic_write(out, "wb") as fh:
        fig.savefig(fh, format=out.suffix.lstrip(".") or "png", dpi=110)
    plt.close(fig)
