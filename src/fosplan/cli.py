"""The ``fosplan`` command line.

Only this module configures logging handlers and prints; the library logs.
"""

from __future__ import annotations

import json
import logging
import os
import sys
from pathlib import Path
from typing import Annotated

import typer

from fosplan import __version__
from fosplan.errors import FosplanError

logger = logging.getLogger(__name__)

app = typer.Typer(
    name="fosplan",
    help=(
        "Plan fast and safe suction transport of deformable packages: a trajectory is as "
        "fast as the robot allows while the predicted Factor of Safety (FOS) stays above a "
        "threshold on every package edge."
    ),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"fosplan {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option("--version", callback=_version, is_eager=True, help="Print the version."),
    ] = False,
    verbose: Annotated[
        int, typer.Option("--verbose", "-v", count=True, help="More log output (-vv: debug).")
    ] = 0,
) -> None:
    level = logging.WARNING - 10 * min(verbose, 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")


def _fail(exc: Exception) -> typer.Exit:
    typer.secho(f"error: {exc}", err=True, fg=typer.colors.RED)
    return typer.Exit(code=2)


@app.command()
def robot(
    as_json: Annotated[bool, typer.Option("--json", help="Machine-readable output.")] = False,
) -> None:
    """Print the robot model: joint limits (deg, deg/s, deg/s^2) and the TCP offset (m)."""
    from fosplan.robot import Robot

    try:
        info = Robot().describe()
    except FosplanError as exc:
        raise _fail(exc) from None
    if as_json:
        typer.echo(json.dumps(info, indent=2))
        return
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"{info['model']} (TCP {info['tcp_offset_m']:.3f} m beyond the flange)")
    for col in ("joint", "min deg", "max deg", "vel deg/s", "acc deg/s^2"):
        table.add_column(col, justify="right")
    for j in info["joints"]:
        table.add_row(
            j["name"],
            f"{j['lower_deg']:.1f}",
            f"{j['upper_deg']:.1f}",
            f"{j['velocity_deg_s']:.1f}",
            f"{j['acceleration_deg_s2']:.1f}",
        )
    Console().print(table)


@app.command()
def curvature(
    cloud: Annotated[
        Path | None, typer.Argument(help="Point cloud (.ply or .pcd), m, z axis up.")
    ] = None,
    grasp: Annotated[
        tuple[float, float, float] | None,
        typer.Option(help="Grasp centre X Y Z in the cloud's frame, m."),
    ] = None,
    dc: Annotated[float, typer.Option(help="Grasp centre to the outer cup lip, m.")] = 0.05,
    df: Annotated[float, typer.Option(help="Grasp centre to the package edge, m.")] = 0.25,
    yaw: Annotated[float, typer.Option(help="Rotation of the edges +x,+y,-x,-y about z, deg.")]
    = 0.0,
    half_width: Annotated[float, typer.Option(help="Strip half-width across an edge, m.")]
    = 0.015,
    mocap: Annotated[
        Path | None, typer.Option(help="A MoCap recording (NAME.npz) instead of a cloud.")
    ] = None,
    plot: Annotated[
        Path | None, typer.Option(help="With --mocap: write θ1..θ4 and tool speed (PNG).")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Machine-readable output.")] = False,
) -> None:
    """Edge curvatures θ1..θ4 (rad, > 0 for sag) of a point cloud or of a MoCap run (Eq. 1)."""
    import numpy as np

    from fosplan.data import read_mocap_run, read_point_cloud
    from fosplan.perception import estimate_curvature

    if (cloud is None) == (mocap is None):
        raise _fail(ValueError("give either a point cloud file or --mocap RUN.npz, not both"))
    if plot is not None and mocap is None:
        raise _fail(ValueError("--plot draws a MoCap time series; use it with --mocap"))
    try:
        if cloud is not None:
            if grasp is None:
                raise _fail(ValueError("--grasp X Y Z is required with a point cloud"))
            est = estimate_curvature(read_point_cloud(cloud), np.array(grasp), d_c=dc, d_f=df,
                                     yaw_rad=np.deg2rad(yaw), half_width=half_width)
            if as_json:
                typer.echo(json.dumps(est.to_dict()))
                return
            for e in est.edges:
                value = f"{e.theta_rad:+.4f} ± {e.stderr_rad:.4f} rad" if e.ok else "-"
                typer.echo(f"θ{e.edge}: {value:>24}  {e.n_points:5d} points  {e.status.value}")
            return
        from fosplan.perception.mocap import mocap_curvature_series

        run = read_mocap_run(mocap)
        series = mocap_curvature_series(run)
        theta0, spread = series.initial()
        if plot is not None:
            from fosplan.evaluation.plots import plot_curvature_series

            plot_curvature_series(series, run, plot)
        out = {
            "run": run.name,
            "frames": run.n_frames,
            "theta0_rad": [None if np.isnan(x) else float(x) for x in theta0],
            "theta0_spread_rad": [None if np.isnan(x) else float(x) for x in spread],
            "valid_fraction": series.ok.mean(axis=0).tolist(),
            "plot": None if plot is None else str(plot),
        }
        if as_json:
            typer.echo(json.dumps(out))
            return
        typer.echo(f"{run.name}: {run.n_frames} frames, {run.mass_kg:.3f} kg")
        for j in range(4):
            v = "-" if np.isnan(theta0[j]) else f"{theta0[j]:+.4f} (spread {spread[j]:.4f}) rad"
            typer.echo(f"θ{j + 1}(0): {v:>34}  valid in {series.ok[:, j].mean():.0%} of frames")
        if plot is not None:
            typer.echo(f"plot: {plot}")
    except (FosplanError, OSError) as exc:
        raise _fail(exc) from None


@app.command()
def model1(
    mocap_dir: Annotated[Path, typer.Option(help="Folder of MoCap recordings (NAME.npz/json).")],
    as_json: Annotated[bool, typer.Option("--json", help="Machine-readable output.")] = False,
) -> None:
    """Fit Model 1 (κ of Eq. 2-3) on the quasi-static frames of MoCap recordings."""
    from fosplan.evaluation.realdata import model1_on_runs

    try:
        report = model1_on_runs(mocap_dir).to_dict()
    except FosplanError as exc:
        raise _fail(exc) from None
    if as_json:
        typer.echo(json.dumps(report, indent=2))
        return
    m = report["model1"]
    for r in report["runs"]:
        th = ", ".join("-" if x is None else f"{x:+.3f}" for x in r["theta0_rad"])
        typer.echo(f"{r['run']}: θ(0) = [{th}] rad, {r['quasi_static_frames']} quasi-static "
                   "frames")
    typer.echo(
        f"κ = {m['kappa']:.4f} (95% CI {m['kappa_ci'][0]:.4f}..{m['kappa_ci'][1]:.4f}), "
        f"RMSE {m['rmse_rad']:.4f} rad on {m['n_samples']} samples; world-referenced "
        f"κ = {report['kappa_world_referenced']:.4f} (paper: {report['paper']['kappa']}, RMSE "
        f"{report['paper']['rmse_rad']} rad)"
    )


def _error_cell(e: dict) -> str:
    return f"{e['mse']:.4f} / {e['mae']:.4f}"


@app.command()
def amplitude(
    train: Annotated[Path | None, typer.Option(
        help="Folder of MoCap recordings (NAME.npz/json) to fit Models 1 and 2 on.")] = None,
    test: Annotated[Path | None, typer.Option(
        help="Folder of MoCap recordings to score on; omitted: leave-one-run-out over --train."
    )] = None,
    dataset: Annotated[Path | None, typer.Option(
        help="Instead of --train: a dataset written by 'fosplan simulate', split by experiment "
             "60/20/20 into train/validation/test (Table II).")] = None,
    plot: Annotated[Path | None, typer.Option(
        help="PNG of measured vs predicted envelope for one held-out run.")] = None,
    plot_run: Annotated[str | None, typer.Option(
        help="Run (or experiment id) to plot; default: the held-out run with the largest "
             "TCP acceleration.")] = None,
    seed: Annotated[int, typer.Option(help="Seeds the split, subsampling and bootstrap.")] = 0,
    as_json: Annotated[bool, typer.Option("--json", help="Machine-readable output.")] = False,
) -> None:
    """Fit Models 1-2 and report Model 2's envelope errors (MSE rad^2, MAE rad) vs baselines."""
    import numpy as np
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    from fosplan.evaluation.amplitude import (
        MODELS,
        PAPER_TABLE_II,
        evaluate_on_mocap,
        evaluate_on_recordings,
        prepare_mocap_run,
    )

    if (train is None) == (dataset is None):
        raise _fail(ValueError("give exactly one of --train (MoCap recordings) and --dataset"))
    if dataset is not None and test is not None:
        raise _fail(ValueError("--test goes with --train; a --dataset is split by experiment"))
    if plot is not None and plot.suffix.lower() != ".png":
        raise _fail(ValueError(f"--plot {plot}: the figure is written as PNG (name it *.png)"))
    try:
        with Progress("[progress.description]{task.description}", BarColumn(),
                      MofNCompleteColumn(), TimeElapsedColumn(), transient=True,
                      console=_stderr_console()) as bar:
            if dataset is not None:
                from fosplan.data import read_dataset

                task = bar.add_task("reading the dataset", total=None)
                ds = read_dataset(dataset)
                bar.update(task, description="fitting Models 1-2", total=1)
                ev = evaluate_on_recordings(ds, seed=seed)
                bar.update(task, completed=1)
            else:
                from fosplan.data.mocap import list_mocap_runs

                paths = list_mocap_runs(train)
                test_paths = list_mocap_runs(test) if test is not None else []
                task = bar.add_task("curvature from markers", total=len(paths) + len(test_paths))
                runs, test_runs = [], []
                for p in paths:
                    runs.append(prepare_mocap_run(p))
                    bar.advance(task)
                for p in test_paths:
                    test_runs.append(prepare_mocap_run(p))
                    bar.advance(task)
                fit = bar.add_task("fitting Models 1-2", total=1 if test else len(runs))
                ev = evaluate_on_mocap(runs, test_runs or None, seed=seed,
                                       progress=lambda d, n: bar.update(fit, completed=d,
                                                                        total=n))
        report = ev.to_dict()
        if plot is not None:
            from fosplan.evaluation.plots import plot_envelope

            if not ev.predictions:
                raise ValueError("no held-out run to plot")
            # default: the held-out run with the hardest motion (peak TCP acceleration,
            # columns ddx[0], ddy[0], ddz[0] of U)
            name = plot_run or max(ev.predictions, key=lambda k: float(
                np.max(np.linalg.norm(ev.predictions[k][0].U[:, 12:15], axis=1), initial=0.0)))
            if name not in ev.predictions:
                raise ValueError(f"--plot-run {name!r} is not a held-out run; choose one of "
                                 f"{', '.join(sorted(ev.predictions))}")
            rows, preds = ev.predictions[name]
            plot_envelope(rows, preds, plot, f"{name}: amplitude envelope, held out")
            report["plot"] = {"path": str(plot), "run": name}
    except (FosplanError, ValueError, OSError) as exc:
        raise _fail(exc) from None
    if as_json:
        typer.echo(json.dumps(report, indent=2))
        return
    m1 = report["model1"]
    typer.echo(f"Model 1: κ = {m1['kappa']:.4f} (95% CI {m1['kappa_ci'][0]:.4f}.."
               f"{m1['kappa_ci'][1]:.4f}), RMSE {m1['rmse_rad']:.4f} rad")
    sd = report["sindy"]
    typer.echo(f"Model 2: {sd['active_terms']} of {sd['library_terms']} terms active, "
               f"λ = {sd['threshold']:g}, fit {sd['fit_seconds']:.1f} s")
    if report["runs"]:
        typer.echo(f"{'held-out run':14} " + " ".join(f"{m + ' MSE / MAE':>17}" for m in MODELS))
        for r in report["runs"]:
            typer.echo(f"{r['run']:14} " + " ".join(f"{_error_cell(r[m]):>17}" for m in MODELS))
    typer.echo(f"{'split':14} " + " ".join(f"{m + ' MSE / MAE':>17}" for m in MODELS)
               + f" {'paper (Table II)':>17}")
    for split in report["table"]["sindy"]:
        paper = (f"{PAPER_TABLE_II['mse'][split]:.4f} / {PAPER_TABLE_II['mae'][split]:.4f}"
                 if split in PAPER_TABLE_II["mse"] else "")
        typer.echo(f"{split:14} " + " ".join(f"{_error_cell(report['table'][m][split]):>17}"
                                             for m in MODELS) + f" {paper:>17}")
    if "plot" in report:
        typer.echo(f"wrote {report['plot']['path']} ({report['plot']['run']})")


def _stderr_console():
    from rich.console import Console

    return Console(stderr=True)


@app.command()
def calibrate(
    mocap_dir: Annotated[Path, typer.Option(help="Folder of MoCap recordings (NAME.npz/json).")],
    out: Annotated[
        Path | None, typer.Option(help="Write the fitted testbed defaults (JSON) here.")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Machine-readable output.")] = False,
) -> None:
    """Fit the testbed's swing and curvature parameters to real MoCap recordings."""
    from fosplan.core.io import atomic_write
    from fosplan.data.mocap import list_mocap_runs
    from fosplan.evaluation.calibration import calibrate_on_runs, regenerate_command

    try:
        report = calibrate_on_runs(list_mocap_runs(mocap_dir)).to_dict()
    except FosplanError as exc:
        raise _fail(exc) from None
    report["command"] = regenerate_command(mocap_dir, out) if out is not None else None
    if out is not None:
        with atomic_write(out) as fh:
            fh.write(json.dumps(report, indent=2) + "\n")
    if as_json:
        typer.echo(json.dumps(report, indent=2))
        return
    typer.echo(f"{'run':6} {'role':5} {'vel':6} {'edges':8} {'model':>8} {'θ0 only':>8}"
               "  (RMS, rad)")
    for r in report["runs"]:
        edges = ",".join(str(j) for j in r["edges"])
        typer.echo(f"{r['run']:6} {r['role']:5} {r['velocity']:6} {edges:8} "
                   f"{r['rms_model_rad']:8.4f} {r['rms_baseline_rad']:8.4f}")
    e, p = report["rms_rad"], report["parameters"]
    typer.echo(f"train {e['train_model']:.4f} vs {e['train_baseline']:.4f} rad, test "
               f"{e['test_model']:.4f} vs {e['test_baseline']:.4f} rad; f = "
               f"{p['natural_frequency_hz']:.2f} Hz, ζ = {p['damping_ratio']:.2f}, c = "
               f"{p['sag_compliance_rad_n']:.4f} rad/N, g = {p['swing_gain']:+.3f}")
    if out is not None:
        typer.echo(f"wrote {out}")


@app.command()
def simulate(
    campaign: Annotated[str, typer.Option(help="Experiment campaign: training or evaluation.")],
    out: Annotated[Path, typer.Option(help="Dataset folder to write (must not exist).")],
    seed: Annotated[int, typer.Option(help="Root seed of every random stream.")] = 0,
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
    prior: Annotated[str, typer.Option(
        help="Cell prior of the virtual cell: paper (the paper-faithful default) or stress "
             "(harsher; docs/testbed.md, 'Cell priors').")] = "paper",
    overwrite: Annotated[bool, typer.Option(help="Replace an existing dataset.")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Machine-readable summary.")] = False,
) -> None:
    """Run a campaign of the paper's experiment families on the virtual cell."""
    import time

    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    from fosplan.data import write_dataset
    from fosplan.testbed.campaign import CAMPAIGNS, run_campaign

    if campaign not in CAMPAIGNS:
        raise _fail(ValueError(f"--campaign {campaign!r}: choose one of {', '.join(CAMPAIGNS)}"))
    _check_prior(prior)
    _check_output_folder(out, overwrite)
    t0 = time.perf_counter()
    try:
        with Progress("[progress.description]{task.description}", BarColumn(),
                      MofNCompleteColumn(), TimeElapsedColumn(), transient=as_json) as bar:
            task = bar.add_task(f"{campaign} campaign", total=None)

            def progress(done: int, total: int) -> None:
                bar.update(task, completed=done, total=max(total, done))

            recs = run_campaign(campaign, seed, workers=workers, scheduler=scheduler,
                                progress=progress, paths=with_paths, prior=prior,
                                generated=with_generated, derate=derate)
        write_dataset(out, recs, overwrite=overwrite,
                      metadata={"campaign": campaign, "seed": seed, "source": "virtual cell",
                                "paths_family": with_paths, "generated_family": with_generated,
                                "derating": derate, "prior": prior})
    except FosplanError as exc:
        raise _fail(exc) from None
    elapsed = time.perf_counter() - t0
    summary = {"campaign": campaign, "experiments": len(recs),
               "dropped": int(sum(r.dropped for r in recs)), "out": str(out),
               "seconds": round(elapsed, 2)}
    if as_json:
        typer.echo(json.dumps(summary))
    else:
        typer.echo(f"{summary['experiments']} experiments, {summary['dropped']} dropped, "
                   f"written to {out} in {elapsed:.1f} s")


@app.command()
def train(
    data: Annotated[Path, typer.Option(help="Dataset folder of recorded experiments "
                                            "('fosplan simulate' or a real cell's, converted).")],
    out: Annotated[Path, typer.Option(help="Model folder to write (artifact + report.json).")],
    seed: Annotated[int, typer.Option(help="Seeds the hold-out split, subsampling and the "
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
    import time

    from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    from fosplan.core.io import atomic_write
    from fosplan.data import read_dataset
    from fosplan.models.fos import LOWER_BOUND_Z
    from fosplan.models.pipeline import evaluate_rules, fit_predictor

    _check_output_folder(out, overwrite)
    _check_fos_model(fos_model)
    z = _decision_z(decision)
    t0 = time.perf_counter()
    try:
        with Progress(SpinnerColumn(), TextColumn("{task.description}"), TimeElapsedColumn(),
                      transient=True, console=_stderr_console()) as bar:
            task = bar.add_task(f"reading {data}", total=None)
            recs = list(read_dataset(data).recordings())
            predictor, report = fit_predictor(
                recs, seed=seed, conservative_z=z, fos_model=fos_model,
                progress=lambda stage: bar.update(task, description=stage))
            del recs
            if evaluation is not None:
                bar.update(task, description=f"Table III on {evaluation}")
                ev_recs = list(read_dataset(evaluation).recordings())
                report["evaluation"] = {"dataset": str(evaluation)} | evaluate_rules(
                    predictor, ev_recs, {rule: (z, report["thresholds"][rule])
                                         for rule, z in (("mean", None),
                                                         ("lower_bound", LOWER_BOUND_Z))})
                for rule in ("mean", "lower_bound"):
                    report["evaluation"][rule].pop("per_experiment")
                del ev_recs
            report["data"] = str(data)
            report["seconds"]["total"] = round(time.perf_counter() - t0, 1)
            predictor.report = report
            bar.update(task, description=f"writing {out}")
            predictor.save(out, overwrite=overwrite)
            with atomic_write(out / "report.json") as fh:
                fh.write(json.dumps(report, indent=2) + "\n")
    except (FosplanError, ValueError, OSError) as exc:
        raise _fail(exc) from None
    if as_json:
        typer.echo(json.dumps(report, indent=2))
        return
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
    typer.echo(f"wrote {out} in {report['seconds']['total']:.0f} s")


@app.command()
def evaluate(
    model: Annotated[Path, typer.Option(help="Model folder written by 'fosplan train'.")],
    out: Annotated[Path, typer.Option(help="Folder for evaluation.json and report.md.")],
    seed: Annotated[int, typer.Option(help="Seeds the evaluation campaign and executions; "
                                           "use another than the training seed.")] = 1,
    repeats: Annotated[int, typer.Option(help="Executions per trajectory (Tables IV-V).")] = 10,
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
    from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    from fosplan.evaluation.report import evaluate_model

    if repeats < 1:
        raise _fail(ValueError(f"--repeats {repeats} must be >= 1"))
    if fos_model is not None:
        _check_fos_model(fos_model)
    workers = _workers(workers)
    try:
        with Progress(SpinnerColumn(), TextColumn("{task.description}"), TimeElapsedColumn(),
                      transient=True, console=_stderr_console()) as bar:
            task = bar.add_task("loading the model", total=None)
            res = evaluate_model(model, out, seed=seed, repeats=repeats, quick=quick,
                                 workers=workers, fos_model=fos_model,
                                 stage=lambda name: bar.update(task, description=name))
    except (FosplanError, ValueError, OSError) as exc:
        raise _fail(exc) from None
    if as_json:
        typer.echo(json.dumps(res, indent=2))
        return
    typer.echo((out / "report.md").read_text())


@app.command()
def pickup(
    package: Annotated[Path, typer.Option(help="Package file (JSON): name, mass_kg, envelope_m, "
                                               "content_m, edge_distances_m [, testbed].")],
    out: Annotated[Path, typer.Option(help="Pickup folder to write.")],
    seed: Annotated[int, typer.Option(help="Seeds the packing state, cloud and mass.")] = 0,
    prior: Annotated[str, typer.Option(
        help="Cell prior of the virtual cell: paper (the paper-faithful default) or stress "
             "(harsher; docs/testbed.md, 'Cell priors').")] = "paper",
    overwrite: Annotated[bool, typer.Option(help="Replace an existing pickup folder.")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Machine-readable output.")] = False,
) -> None:
    """Pick a package up on the virtual cell: write the cloud (PLY) and observation.json."""
    from fosplan.testbed import VirtualCell
    from fosplan.testbed.files import OBSERVATION_FILE, read_package_file, write_pickup

    _check_output_folder(out, overwrite)
    _check_prior(prior)
    try:
        spec, hidden = read_package_file(package)
        cell = VirtualCell(prior=prior)
        pick = cell.pickup(spec, seed, hidden=hidden)
        write_pickup(out, pick, seed=seed, prior=prior)
    except (FosplanError, OSError) as exc:
        raise _fail(exc) from None
    info = {"package": spec.name, "mass_estimate_kg": pick.mass_estimate_kg,
            "points": int(pick.point_cloud.shape[0]), "observation": str(out / OBSERVATION_FILE),
            "seed": seed}
    if as_json:
        typer.echo(json.dumps(info))
    else:
        typer.echo(f"picked up {spec.name}: {pick.mass_estimate_kg:.3f} kg estimated, "
                   f"{info['points']} points; wrote {info['observation']}")




@app.command()
def plan(
    observation: Annotated[Path, typer.Option(help="observation.json of the held package.")],
    path: Annotated[str, typer.Option(help="Transport task: a shipped name (tau1..tau6) or a "
                                           "task JSON file.")],
    out: Annotated[Path, typer.Option(help="Trajectory file to write (CSV or JSON; with "
                                           "per-edge FOS).")],
    model: Annotated[Path | None, typer.Option(
        help="Model folder ('fosplan train'); default: the embedded model.")] = None,
    strategy: Annotated[str, typer.Option(
        help="optimized (FOS-constrained), fast (robot limits), uniform (limits x --scale), "
             "or one refinement: retime, sqp.")] = "optimized",
    scale: Annotated[float | None, typer.Option(
        help="Limit scaling in (0, 1] for --strategy uniform.")] = None,
    threshold: Annotated[float | None, typer.Option(
        help="FOS threshold (dimensionless); default: the model's own (1.06 or the trained "
             "one for the paper's model, 1.0 for the calibrated margin model).")] = None,
    fos_model: Annotated[str | None, typer.Option(
        help="paper (Model 3) or margin (measured-margin model with its calibrated "
             "offset); default: the model's own.")] = None,
    decision: Annotated[str | None, typer.Option(
        help="FOS used against the threshold: mean (the GPR mean, the paper's rule) or "
             "lower-bound (mean - 1.645 std: safer, slower, seconds of planning); default: "
             "the model's own.")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Machine-readable output.")] = False,
) -> None:
    """Plan a transport: the fastest trajectory whose predicted FOS stays >= THRESHOLD.

    Exit code 0: planned (file written); 1: infeasible (reason printed, nothing
    written); 2: invalid input.
    """
    from fosplan.data.observation import read_observation
    from fosplan.models.predictor import FOSPredictor, PackageState
    from fosplan.planning import STRATEGIES, resolve_task
    from fosplan.planning import plan as plan_transport
    from fosplan.robot import Robot

    if strategy not in STRATEGIES:
        raise _fail(ValueError(f"--strategy {strategy!r}: choose one of {', '.join(STRATEGIES)}"))
    if strategy == "uniform" and scale is None:
        raise _fail(ValueError("--strategy uniform needs --scale F, 0 < F <= 1"))
    if scale is not None and not 0 < scale <= 1:
        raise _fail(ValueError(f"--scale {scale:g} is outside (0, 1]"))
    if threshold is not None and not threshold > 0:
        raise _fail(ValueError(f"--threshold {threshold:g} must be > 0"))
    if fos_model is not None:
        _check_fos_model(fos_model)
    if out.suffix.lower() not in (".csv", ".json"):
        raise _fail(ValueError(f"--out {out}: write a .csv or .json trajectory"))
    z = _decision_z(decision) if decision is not None else "keep"
    try:
        obs = read_observation(observation)
        predictor = FOSPredictor.load(model) if model is not None else FOSPredictor.default()
        predictor = predictor.with_options(threshold=threshold, conservative_z=z,
                                           fos_model=fos_model)
        threshold = predictor.active_threshold
        state = PackageState.from_observation(obs)
        task = resolve_task(path)
        robot = Robot()
        res = plan_transport(robot, task, predictor.for_planning(state), strategy=strategy,
                             threshold=threshold, scale=scale)
        if res.trajectory is not None:
            res.trajectory.write(out)
    except (FosplanError, OSError) as exc:
        raise _fail(exc) from None
    info = res.to_dict()
    info["fos_model"] = predictor.fos_model
    if res.trajectory is not None:
        info["out"] = str(out)
    if as_json:
        typer.echo(json.dumps(info))
    elif res.trajectory is not None:
        typer.echo(f"{task.name}, {obs.spec.name}: {info['duration_s']:.3f} s, minimum FOS "
                   f"{info['min_fos']:.3f} (threshold {threshold:g}), planned in "
                   f"{1e3 * info['planning_time_s']:.0f} ms ({strategy}); wrote {out}")
    else:
        typer.secho(f"infeasible: {info['reason']}", err=True, fg=typer.colors.YELLOW)
    if res.trajectory is None:
        raise typer.Exit(code=1)


@app.command()
def execute(
    pickup_dir: Annotated[Path, typer.Option("--pickup", help="Pickup folder ('fosplan pickup').")],
    trajectory: Annotated[Path, typer.Option(help="Joint trajectory (CSV or JSON).")],
    repeats: Annotated[int, typer.Option(help="Executions of the trajectory.")] = 1,
    seed: Annotated[int, typer.Option(help="Seeds the executions.")] = 0,
    as_json: Annotated[bool, typer.Option("--json", help="Machine-readable output.")] = False,
) -> None:
    """Execute a trajectory on the virtual cell with the picked package, REPEATS times.

    The cell runs the cell prior the package was picked up on (``fosplan pickup
    --prior``). ``margins`` in the JSON output are the runs' true Factors of Safety
    (noise-free, evaluation only).
    """
    import numpy as np

    from fosplan.core import Trajectory
    from fosplan.testbed import VirtualCell
    from fosplan.testbed.files import pickup_prior, read_pickup

    if repeats < 1:
        raise _fail(ValueError(f"--repeats {repeats} must be >= 1"))
    try:
        cell = VirtualCell(prior=pickup_prior(pickup_dir))
        pick = read_pickup(pickup_dir, cell)
        traj = Trajectory.read(trajectory, limits=cell.robot.limits)
        rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(repeats)]
        runs = cell.run_batch([pick] * repeats, traj, rngs)
    except (FosplanError, OSError) as exc:
        raise _fail(exc) from None
    drops = [e.recording.drop_time_s for e in runs if e.recording.dropped]
    info = {"successes": repeats - len(drops), "drops": len(drops),
            "drop_times_s": [round(float(t), 4) for t in drops],
            "duration_s": traj.duration, "package": pick.spec.name,
            "prior": cell.prior_name,
            "margins": [round(float(e.truth.margin), 4) for e in runs]}
    if as_json:
        typer.echo(json.dumps(info))
    else:
        times = ", ".join(f"{t:.3f} s" for t in info["drop_times_s"]) or "-"
        typer.echo(f"{pick.spec.name}: {info['successes']} of {repeats} held, "
                   f"{info['drops']} dropped (at {times}); trajectory {traj.duration:.3f} s")


@app.command()
def demo(
    out: Annotated[Path, typer.Option(help="Folder for report.md, figures and files.")] = Path(
        "demo-output"
    ),
    quick: Annotated[bool, typer.Option(
        help="Use the embedded model and reduced tables (under a minute).")] = False,
    mocap_dir: Annotated[
        Path | None, typer.Option(help="Real MoCap recordings; found beside the repo if omitted.")
    ] = None,
    seed: Annotated[int, typer.Option(help="Training seed; the evaluation uses seed + 1.")] = 0,
    workers: Annotated[int | None, typer.Option(
        help="Processes for the simulation and the Table V planning (default: the CPU "
             "count).")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print evaluation.json.")] = False,
) -> None:
    """Simulate, train, plan τ1-τ6 for P11-P19, execute, and report Tables II-VI."""
    import time

    from rich.console import Console

    from fosplan.evaluation.demo import run_demo

    workers = _workers(workers)
    console = Console(stderr=True)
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

        try:
            res = run_demo(out, quick=quick, mocap_dir=mocap_dir, seed=seed, workers=workers,
                           stage=stage)
        except (FosplanError, OSError) as exc:
            raise _fail(exc) from None
    if as_json:
        typer.echo(json.dumps(res.figures, indent=2, default=float))
        return
    typer.echo((out / "report.md").read_text())
    typer.echo(f"report: {out / 'report.md'} ({time.perf_counter() - t_start:.1f} s)")


#: ``--decision`` values: the GPR mean, or its lower confidence bound.
DECISIONS = ("mean", "lower-bound")


def _check_fos_model(name: str) -> None:
    from fosplan.models.predictor import FOS_MODELS

    if name not in FOS_MODELS:
        raise _fail(ValueError(f"--fos-model {name!r}: choose one of {', '.join(FOS_MODELS)}"))


def _check_output_folder(out: Path, overwrite: bool) -> None:
    """Refuse to write into a non-empty folder unless ``--overwrite`` was given."""
    if out.exists() and (not out.is_dir() or any(out.iterdir())) and not overwrite:
        what = "is not a folder" if not out.is_dir() else "exists and is not empty"
        raise _fail(ValueError(f"{out} {what}; pass --overwrite to replace it"))


def _check_prior(prior: str) -> None:
    from fosplan.testbed import CELL_PRIORS

    if prior not in CELL_PRIORS:
        raise _fail(ValueError(f"--prior {prior!r}: choose one of {', '.join(CELL_PRIORS)}"))


@app.command("testbed-check")
def testbed_check(
    seed: Annotated[int, typer.Option(help="Seeds every pickup and execution.")] = 1,
    prior: Annotated[str, typer.Option(
        help="Cell prior of the virtual cell: paper (the paper-faithful default) or stress "
             "(harsher; docs/testbed.md, 'Cell priors').")] = "paper",
    repeats: Annotated[int, typer.Option(
        help="Pickups per package and path (the paper: 10).")] = 10,
    plot: Annotated[Path | None, typer.Option(
        help="PNG of drops and true margin against the uniform scaling, per path.")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Machine-readable output.")] = False,
) -> None:
    """Measure the virtual cell against the paper's cell (Tables V-VI, Sec. VI-D/E).

    Prints the packing spread per package, per path the fast trajectory's drops and
    smallest true margin, the conservative uniform scaling and its duration, the share
    of pickups that cannot be held at rest, and the rigid-vs-deformable contrast, each
    next to the paper's figure.
    """
    from fosplan.evaluation.testbed_check import testbed_check as check

    _check_prior(prior)
    if repeats < 1:
        raise _fail(ValueError(f"--repeats {repeats} must be >= 1"))
    if plot is not None and plot.suffix.lower() != ".png":
        raise _fail(ValueError(f"--plot {plot}: write a .png file"))
    try:
        res = check(prior=prior, seed=seed, repeats=repeats,
                    progress=lambda msg: None if as_json else typer.echo(msg, err=True))
        if plot is not None:
            from fosplan.evaluation.plots import plot_testbed_check

            plot_testbed_check(res, plot)
    except (FosplanError, OSError) as exc:
        raise _fail(exc) from None
    if as_json:
        typer.echo(json.dumps(res, indent=2))
        return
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


def _decision_z(decision: str) -> float | None:
    """The z of ``--decision`` (None: the mean)."""
    if decision not in DECISIONS:
        raise _fail(ValueError(f"--decision {decision!r}: choose one of "
                               f"{', '.join(DECISIONS)}"))
    from fosplan.models.fos import LOWER_BOUND_Z

    return None if decision == "mean" else LOWER_BOUND_Z


def _workers(workers: int | None) -> int:
    """``--workers``: validated, or the CPU count when omitted."""
    if workers is None:
        return max(1, os.cpu_count() or 1)
    if workers < 1:
        raise _fail(ValueError(f"--workers {workers} must be >= 1"))
    return workers


def main() -> None:
    """Entry point of the ``fosplan`` console script."""
    try:
        app()
    except FosplanError as exc:  # a library error that a command did not catch itself
        typer.secho(f"error: {exc}", err=True, fg=typer.colors.RED)
        sys.exit(2)


if __name__ == "__main__":
    main()
