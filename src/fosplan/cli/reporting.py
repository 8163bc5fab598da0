"""Commands that regenerate the paper's tables: ``evaluate``, ``demo``, ``testbed-check``.

``evaluate`` scores a trained model (Tables III-VI), ``demo`` runs the whole chain
from simulation to report, ``testbed-check`` measures the virtual cell itself.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Annotated

import typer

from fosplan.cli.common import (
    MAX_REPEATS,
    JsonOption,
    PriorOption,
    check_folder_path,
    check_fos_model,
    check_output_file,
    check_prior,
    check_repeats,
    reports_errors,
    resolve_workers,
    seed_option,
    stage_spinner,
    stderr_console,
)

__all__ = ["demo", "evaluate", "testbed_check"]

logger = logging.getLogger(__name__)


@reports_errors(ValueError)
def evaluate(
    model: Annotated[Path, typer.Option(help="Model folder written by 'fosplan train'.")],
    out: Annotated[Path, typer.Option(help="Folder for evaluation.json and report.md.")],
    seed: Annotated[int, seed_option("Seeds the evaluation campaign and executions; use "
                                     "another than the training seed.")] = 1,
    repeats: Annotated[int, typer.Option(
        help=f"Executions per trajectory (Tables IV-V), 1 to {MAX_REPEATS}.")] = 10,
    quick: Annotated[bool, typer.Option(help="Reduced tables for a first look.")] = False,
    workers: Annotated[int | None, typer.Option(
        help="Processes for the Table V planning (default: the CPU count).")] = None,
    fos_model: Annotated[str | None, typer.Option(
        help="paper or margin: the model that plans (default: the model's own).")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print evaluation.json.")] = False,
) -> None:
    """Regenerate every table (III-VI) and figure of the report for a trained model.

    The JSON output carries a summary: ``table5`` (optimized_drops,
    optimized_executions, improvement_percent, infeasible, tasks) and ``table3``.
    """
    from fosplan.evaluation.report import evaluate_model

    check_repeats(repeats)
    if fos_model is not None:
        check_fos_model(fos_model)
    workers = resolve_workers(workers)
    check_folder_path(out, "--out")
    with stage_spinner("loading the model") as stage:
        res = evaluate_model(model, out, seed=seed, repeats=repeats, quick=quick,
                             workers=workers, fos_model=fos_model, stage=stage)
    if as_json:
        typer.echo(json.dumps(res, indent=2))
        return
    typer.echo((out / "report.md").read_text())


@reports_errors()
def demo(
    out: Annotated[Path, typer.Option(help="Folder for report.md, figures and files.")] = Path(
        "demo-output"
    ),
    quick: Annotated[bool, typer.Option(
        help="Use the embedded model and reduced tables (under a minute).")] = False,
    mocap_dir: Annotated[
        Path | None, typer.Option(help="Real MoCap recordings; found beside the repo if omitted.")
    ] = None,
    seed: Annotated[int, seed_option("Training seed; the evaluation uses seed + 1.")] = 0,
    workers: Annotated[int | None, typer.Option(
        help="Processes for the simulation and the Table V planning (default: the CPU "
             "count).")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print evaluation.json.")] = False,
) -> None:
    """Simulate, train, plan τ1-τ6 for P11-P19, execute, and report Tables II-VI."""
    import time

    from fosplan.evaluation.demo import run_demo

    workers = resolve_workers(workers)
    check_folder_path(out, "--out")
    console = stderr_console()
    console.print(
        "[bold]fosplan demo[/bold]: " + (
            "quick run on the embedded model (reduced tables)" if quick else
            "the training campaign on the virtual cell, Models 1-3 trained from it, then "
            "τ1-τ6 planned for P11-P19 and executed; every table next to the paper's"))
    t_start = time.perf_counter()
    with console.status("starting") as status:

        def stage(name: str) -> None:
            console.print(f"  [{time.perf_counter() - t_start:6.1f} s] {name}")
            status.update(name)

        res = run_demo(out, quick=quick, mocap_dir=mocap_dir, seed=seed, workers=workers,
                       stage=stage)
    if as_json:
        typer.echo(json.dumps(res.figures, indent=2, default=float))
        return
    typer.echo((out / "report.md").read_text())
    typer.echo(f"report: {out / 'report.md'} ({time.perf_counter() - t_start:.1f} s)")


@reports_errors()
def testbed_check(
    seed: Annotated[int, seed_option("Seeds every pickup and execution.")] = 1,
    prior: PriorOption = "paper",
    repeats: Annotated[int, typer.Option(
        help=f"Pickups per package and path (the paper: 10), 1 to {MAX_REPEATS}.")] = 10,
    plot: Annotated[Path | None, typer.Option(
        help="PNG of drops and true margin against the uniform scaling, per path.")] = None,
    as_json: JsonOption = False,
) -> None:
    """Measure the virtual cell against the paper's cell (Tables V-VI, Sec. VI-D/E).

    Prints the packing spread per package, per path the fast trajectory's drops and
    smallest true margin, the conservative uniform scaling and its duration, the share
    of pickups that cannot be held at rest, and the rigid-vs-deformable contrast, each
    next to the paper's figure.
    """
    from fosplan.evaluation.testbed_check import testbed_check as check

    check_prior(prior)
    check_repeats(repeats)
    if plot is not None:
        check_output_file(plot, "--plot", suffixes=(".png",))
    res = check(prior=prior, seed=seed, repeats=repeats,
                progress=lambda msg: None if as_json else typer.echo(msg, err=True))
    if plot is not None:
        from fosplan.evaluation.figures import plot_testbed_check

        plot_testbed_check(res, plot)
    if as_json:
        typer.echo(json.dumps(res, indent=2))
        return
    _print_testbed_check(res, prior=prior, seed=seed, repeats=repeats, plot=plot)


def _print_testbed_check(res: dict, *, prior: str, seed: int, repeats: int,
                         plot: Path | None) -> None:
    """Print a testbed check next to the paper's figures (``fosplan testbed-check``).

    Parameters
    ----------
    res : dict
        As returned by :func:`fosplan.evaluation.testbed_check.testbed_check`.
    prior : str
        Cell prior checked.
    seed : int
        Seed of the check.
    repeats : int
        Pickups per package and path.
    plot : Path or None
        The figure written, if any.
    """
    typer.echo(f"cell prior {prior}, seed {seed}, {repeats} pickups per package "
               f"({res['elapsed_s']:.0f} s)")
    paper = res["paper"]
    typer.echo("\npacking spread (min initial curvature over the edges, rad):")
    for name, row in res["packing_spread_rad"].items():
        ref = paper["packing_spread_rad"].get(name)
        typer.echo(f"  {name:>4}: {row['median_rad']:.3f} ± {row['sd_rad']:.3f} (observed "
                   f"± {row['observed_sd_rad']:.3f})"
                   + (f"   paper ± {ref:.3f}" if ref is not None else ""))
    typer.echo("\npath  fast s (paper)  drops  min margin  unsafe  conservative  cons. s "
               "(paper)  unholdable at rest")
    for task, row in res["paths"].items():
        p = row["paper"] or {}
        cons = (f"x{row['conservative_factor']:<5g}" if row["conservative_factor"]
                else "none  ")
        cons_s = (f"{row['conservative_s']:6.2f}" if row["conservative_s"] else "     -")
        typer.echo(f"{task:5} {row['fast_s']:6.2f} ({p.get('fast_s', float('nan')):4.2f}) "
                   f"{row['fast_drops']:6d} {row['fast_min_margin']:11.3f}  "
                   f"{'yes' if row['fast_unsafe'] else 'NO':>6}  {cons:>12}  {cons_s} "
                   f"({p.get('conservative_s', float('nan')):5.2f})  "
                   f"{row['unholdable_pickups']}/{row['rest_pickups']}")
    typer.echo("\nrigid vs deformable at full speed (paper: 48 % vs 0 % fail):")
    for key, row in res["ablation"].items():
        fr = row["fail_rad"]
        sr = row["success_rad"]
        typer.echo(f"  {key}: deformable {100 * row['deformable_fail_share']:.0f} % fail, "
                   f"rigid {100 * row['rigid_fail_share']:.0f} %; θ0 success "
                   + (f"{sr[0]:.2f}±{sr[1]:.2f}" if sr else "-") + ", fail "
                   + (f"{fr[0]:.2f}±{fr[1]:.2f}" if fr else "-"))
    if plot is not None:
        typer.echo(f"\nwrote {plot}")
