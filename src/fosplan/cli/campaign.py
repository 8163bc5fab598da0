"""Commands of simulation and training: ``simulate``, ``train``.

``simulate`` runs an experiment campaign on the virtual cell and writes a dataset;
``train`` fits the predictor on one (:func:`fosplan.cli.training.train_model`).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Annotated

import typer

from fosplan.cli.common import (
    Campaign,
    ConfigOption,
    PriorOption,
    check_fos_model,
    check_output_folder,
    check_prior,
    decision_z,
    load_cell,
    reports_errors,
    resolve_workers,
    seed_option,
    stage_spinner,
    stderr_console,
)
from fosplan.errors import ValidationError

__all__ = ["simulate", "train"]

logger = logging.getLogger(__name__)


@reports_errors()
def simulate(
    campaign: Annotated[Campaign, typer.Option(help="Experiment campaign.")],
    out: Annotated[Path, typer.Option(help="Dataset folder to write (must not exist).")],
    seed: Annotated[int, seed_option("Root seed of every random stream.")] = 0,
    workers: Annotated[
        int | None, typer.Option(help="Local worker processes (default: CPU count).")
    ] = None,
    scheduler: Annotated[
        str | None, typer.Option(help="Dask scheduler address, e.g. tcp://10.0.0.5:8786.")
    ] = None,
    with_paths: Annotated[bool, typer.Option(
        help="Add the paths family: τ1-τ6 timed by TOPP-RA at seven speeds.")] = False,
    with_generated: Annotated[bool, typer.Option(
        help="Add the generated family: 12 seeded random transport tasks (not τ1-τ6) timed "
             "by TOPP-RA at four speeds plus a slow tilted hold.")] = False,
    derate: Annotated[bool, typer.Option(
        help="Measure every experiment's margin by vacuum derating (bisection of the "
             "critical vacuum fraction between 30 % and 100 %; docs/campaigns.md).")] = False,
    prior: PriorOption = "paper",
    config: ConfigOption = None,
    overwrite: Annotated[bool, typer.Option(help="Replace an existing dataset.")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Machine-readable summary.")] = False,
) -> None:
    """Run a campaign of the paper's experiment families on the virtual cell.

    With ``--config`` the cell runs that cell file's robot and gripper, so that a model
    trained on the dataset (``fosplan train``) knows that gripper.
    """
    import time

    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    from fosplan.data import write_dataset
    from fosplan.testbed.campaign import CAMPAIGNS, run_campaign

    if campaign not in CAMPAIGNS:
        raise ValidationError(f"--campaign {campaign!r}: choose one of {', '.join(CAMPAIGNS)}",
                              field="--campaign")
    check_prior(prior)
    check_output_folder(out, overwrite)
    cell_name = load_cell(config).name
    workers = resolve_workers(workers)
    if scheduler is not None:
        _check_scheduler(scheduler)
    t0 = time.perf_counter()
    with Progress("[progress.description]{task.description}", BarColumn(),
                  MofNCompleteColumn(), TimeElapsedColumn(), transient=as_json,
                  console=stderr_console()) as bar:
        task = bar.add_task(f"{campaign} campaign", total=None)

        def progress(done: int, total: int) -> None:
            bar.update(task, completed=done, total=max(total, done))

        recs = run_campaign(campaign, seed, workers=workers, scheduler=scheduler,
                            progress=progress, paths=with_paths, prior=prior,
                            generated=with_generated, derate=derate,
                            cell_config=config)
    t_run = time.perf_counter()
    write_dataset(out, recs, overwrite=overwrite,
                  metadata={"campaign": campaign, "seed": seed, "source": "virtual cell",
                            "paths_family": with_paths, "generated_family": with_generated,
                            "derating": derate, "prior": prior,
                            "cell": cell_name})
    t_end = time.perf_counter()
    elapsed = t_end - t0
    # where the time went: the campaign (the moves' inverse kinematics, the kernels'
    # loading, the pickups and the executions) and the dataset's files
    summary = {"campaign": campaign, "experiments": len(recs),
               "dropped": int(sum(r.dropped for r in recs)), "out": str(out),
               "seconds": round(elapsed, 2), "campaign_s": round(t_run - t0, 3),
               "write_s": round(t_end - t_run, 3)}
    if as_json:
        typer.echo(json.dumps(summary))
    else:
        typer.echo(f"{summary['experiments']} experiments, {summary['dropped']} dropped, "
                   f"written to {out} in {elapsed:.1f} s (campaign {t_run - t0:.1f} s, "
                   f"dataset files {t_end - t_run:.1f} s)")


def _check_scheduler(address: str) -> None:
    """Check ``--scheduler``: a Dask address with a host and a port, before any work.

    Parameters
    ----------
    address : str
        The option's value, e.g. ``tcp://10.0.0.5:8786``.

    Raises
    ------
    ValidationError
        If Dask cannot read a host and a port (0 to 65535) from ``address``.
    """
    try:
        from distributed.comm import get_address_host_port
    except ImportError:
        raise ValidationError("--scheduler needs Dask: pip install 'fosplan[cluster]'",
                              field="--scheduler") from None

    try:
        _, port = get_address_host_port(address)
        problem = None if 0 <= int(port) <= 65535 else f"port {port} is outside [0, 65535]"
    except (ValueError, TypeError) as exc:
        problem = str(exc)
    if problem is not None:
        raise ValidationError(f"--scheduler {address!r} is not the address of a Dask "
                              f"scheduler ({problem}); e.g. tcp://10.0.0.5:8786",
                              field="--scheduler")


@reports_errors(ValueError)
def train(
    data: Annotated[Path, typer.Option(help="Dataset folder of recorded experiments "
                                            "('fosplan simulate' or a real cell's, converted).")],
    out: Annotated[Path, typer.Option(help="Model folder to write (artifact + report.json).")],
    seed: Annotated[int, seed_option("Seeds the hold-out split, subsampling and the "
                                     "Bayesian optimisation.")] = 0,
    evaluation: Annotated[Path | None, typer.Option(
        help="A second dataset, never used in fitting, scored as the paper's Table III."
    )] = None,
    decision: Annotated[str, typer.Option(
        help="Decision rule stored with the model: mean (the GPR mean, the paper's rule) "
             "or lower-bound (mean - 1.645 std). Thresholds are chosen and reported for "
             "both.")] = "mean",
    fos_model: Annotated[str, typer.Option(
        help="Model that decides by default: paper (Model 3, the paper's method) or margin "
             "(fitted to measured margins; needs a dataset simulated with --derate). Both "
             "are trained when the labels exist.")] = "paper",
    overwrite: Annotated[bool, typer.Option(help="Replace an existing model folder.")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print report.json.")] = False,
) -> None:
    """Fit Models 1-3 and the FOS threshold from a dataset; write MODEL_DIR and its report.

    When the dataset carries measured margins (vacuum derating), the margin model and
    its calibrated offset are fitted too.
    """
    from fosplan.cli.training import train_model

    check_output_folder(out, overwrite)
    check_fos_model(fos_model)
    z = decision_z(decision)
    if evaluation is not None and not evaluation.is_dir():
        # read after the fit: a missing folder would cost the whole training first
        raise ValidationError(f"--evaluation {evaluation} is not a dataset folder",
                              field="--evaluation")
    with stage_spinner(f"reading {data}") as stage:
        report = train_model(data, out, seed=seed, conservative_z=z, fos_model=fos_model,
                             evaluation=evaluation, overwrite=overwrite, progress=stage)
    if as_json:
        typer.echo(json.dumps(report, indent=2))
        return
    _print_training_report(report, out)


def _print_training_report(report: dict, out: Path) -> None:
    """Print the summary of a training report (``fosplan train`` without ``--json``).

    Parameters
    ----------
    report : dict
        As returned by :func:`fosplan.cli.training.train_model`.
    out : Path
        The model folder written.
    """
    m1, m2, m3 = report["model1"], report["model2"], report["model3"]
    typer.echo(f"Model 1: κ = {m1['kappa']:.3f}, RMSE {m1['rmse_rad']:.4f} rad")
    typer.echo(f"Model 2: {m2['active_terms']} of {m2['library_terms']} terms, λ = "
               f"{m2['threshold']:g}")
    typer.echo(f"Model 3: E = [{', '.join(f'{e:.2f}' for e in m3['E'])}] (paper "
               f"[{', '.join(f'{e:.2f}' for e in m3['paper_E'])}]), "
               f"{m3['critical_points']} critical points")
    typer.echo(f"decision: {report['decision']} (z = {report['conservative_z']}), thresholds "
               + ", ".join(f"{k} {v:.2f}" for k, v in report["thresholds"].items())
               + f" ({report['threshold_rule']})")
    for name in ("held_out", "evaluation"):
        block = report.get(name)
        if block is None:
            continue
        for rule in ("mean", "lower_bound"):
            c = block[rule]
            c = c.get("confusion", c)
            typer.echo(f"{name} ({rule}): safe & survived {c['safe_and_survived']}, safe but "
                       f"dropped {c['safe_but_dropped']}, unsafe but survived "
                       f"{c['unsafe_but_survived']}, unsafe & dropped "
                       f"{c['unsafe_and_dropped']}, F1 {c['f1']:.2f}")
    if report.get("margin"):
        mg = report["margin"]
        typer.echo(f"margin model: {mg['experiments']} experiments with measured margins, "
                   f"offset {mg['offset']:.3f} (safety factor {mg['safety_factor']:.3f}); "
                   "held-out coverage " + ", ".join(
                       f"{k} {v.get('coverage_with_offset', float('nan')):.3f}"
                       for k, v in mg["held_out"].items()))
    if report.get("package_range"):
        from fosplan.models.package_range import LENGTH_TOLERANCE_M

        pr = report["package_range"]
        (h0, h1), (l0, l1) = pr["content_height_m"], pr["edge_distance_m"]
        typer.echo(f"training packages: content height {h0:.4g}-{h1:.4g} m, edge distance "
                   f"{l0:.4g}-{l1:.4g} m ('fosplan plan' refuses a higher content or a "
                   f"shorter edge, by more than {1e3 * LENGTH_TOLERANCE_M:g} mm)")
    typer.echo(f"wrote {out} in {report['seconds']['total']:.0f} s")
