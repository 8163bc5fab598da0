"""Figures of the virtual cell's own check (drops against the uniform scaling)."""

from __future__ import annotations

from pathlib import Path

from fosplan.evaluation.figures.canvas import pyplot, save

__all__ = ["plot_testbed_check"]


def plot_testbed_check(result: dict, out: Path) -> None:
    """Drops and smallest true margin against the uniform scaling, one panel per path.

    ``result`` is the output of :func:`fosplan.evaluation.testbed_check.testbed_check`;
    the total drops of P11-P19 and those of P16 and P19 are drawn against the factor,
    with the smallest true margin on a second axis and the conservative factor marked.
    Written atomically to ``out``.
    """
    plt = pyplot()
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
    save(fig, plt, Path(out), dpi=110)
