"""Commands on real recordings: ``curvature``, ``model1``, ``amplitude``, ``calibrate``.

They read point clouds and the recorded MoCap runs (``NAME.npz`` + ``NAME.json``,
``docs/data-format.md``), or a simulated dataset for ``amplitude --dataset``.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from fosplan.cli.common import (
    JsonOption,
    check_output_file,
    reports_errors,
    seed_option,
    stderr_console,
)
from fosplan.errors import FosplanError, ValidationError

if TYPE_CHECKING:
    import numpy as np

    from fosplan.data.mocap import MocapRun
    from fosplan.evaluation.amplitude import AmplitudeEvaluation
    from fosplan.perception import CurvatureEstimate

__all__ = ["MAX_ABS_YAW_DEG", "amplitude", "calibrate", "curvature", "model1"]

logger = logging.getLogger(__name__)

#: Largest ``|--yaw|``, deg: one turn either way (the library's bound,
#: :data:`fosplan.perception.grasp.MAX_ABS_YAW_RAD`, in the option's unit).
MAX_ABS_YAW_DEG = 360.0
#: Model 2 defaults of ``fosplan amplitude`` (the held-out figures behind them are in
#: docs/models.md, "Model 2 on real recordings"); the same values as
#: :data:`fosplan.evaluation.amplitude.DEFAULT_FEATURES` and ``DEFAULT_OPTIMIZER``.
DEFAULT_FEATURES = "inertial"
DEFAULT_OPTIMIZER = "stlsq"

#: A cloud wider than this, m, is taken for one in millimetres in the message of a
#: cloud with no estimable edge: no package on a suction cup spans 20 m.
MM_CLOUD_SPAN_M = 20.0


@reports_errors()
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
    yaw: Annotated[float, typer.Option(
        help="Rotation of the edges +x,+y,-x,-y about z, deg, within ±360.")] = 0.0,
    half_width: Annotated[float, typer.Option(help="Strip half-width across an edge, m.")]
    = 0.015,
    mocap: Annotated[
        Path | None, typer.Option(help="A MoCap recording (NAME.npz) instead of a cloud.")
    ] = None,
    plot: Annotated[
        Path | None, typer.Option(help="With --mocap: write θ1..θ4 and tool speed (PNG).")
    ] = None,
    as_json: JsonOption = False,
) -> None:
    """Edge curvatures θ1..θ4 (rad, > 0 for sag) of a point cloud or of a MoCap run (Eq. 1)."""
    if (cloud is None) == (mocap is None):
        raise ValidationError("give either a point cloud file or --mocap RUN.npz, not both")
    if plot is not None and mocap is None:
        raise ValidationError("--plot draws a MoCap time series; use it with --mocap",
                              field="--plot")
    if plot is not None:
        check_output_file(plot, "--plot", suffixes=(".png",))
    if cloud is not None:
        _cloud_curvature(cloud, grasp, dc=dc, df=df, yaw_deg=yaw, half_width=half_width,
                         as_json=as_json)
    else:
        _mocap_curvature(mocap, plot, as_json=as_json)


def _cloud_curvature(cloud: Path, grasp: tuple[float, float, float] | None, *, dc: float,
                     df: float, yaw_deg: float, half_width: float, as_json: bool) -> None:
    """Print θ1..θ4 of one point cloud (``fosplan curvature CLOUD``).

    Parameters
    ----------
    cloud : Path
        Point cloud file (.ply or .pcd), m.
    grasp : tuple of 3 float or None
        Grasp centre in the cloud's frame, m (required).
    dc, df : float
        Grasp centre to the outer cup lip and to the package edge, m.
    yaw_deg : float
        Rotation of the edges about z, deg.
    half_width : float
        Strip half-width across an edge, m.
    as_json : bool
        Print the estimate as JSON.
    """
    import numpy as np

    from fosplan.data import read_point_cloud
    from fosplan.perception import estimate_curvature

    if grasp is None:
        raise ValidationError("--grasp X Y Z is required with a point cloud", field="--grasp")
    if not abs(yaw_deg) <= MAX_ABS_YAW_DEG:
        raise ValidationError.out_of_range("--yaw", yaw_deg, lower=-MAX_ABS_YAW_DEG,
                                           upper=MAX_ABS_YAW_DEG, unit="deg")
    points = read_point_cloud(cloud)
    est = estimate_curvature(points, np.array(grasp), d_c=dc, d_f=df,
                             yaw_rad=np.deg2rad(yaw_deg), half_width=half_width)
    if not any(e.ok for e in est.edges):
        raise ValidationError(_no_edge_message(cloud, points, np.array(grasp), est, df=df))
    if as_json:
        typer.echo(json.dumps(est.to_dict()))
        return
    for e in est.edges:
        value = f"{e.theta_rad:+.4f} ± {e.stderr_rad:.4f} rad" if e.ok else "-"
        typer.echo(f"θ{e.edge}: {value:>24}  {e.n_points:5d} points  {e.status.value}")


def _no_edge_message(cloud: Path, points: np.ndarray, grasp: np.ndarray,
                     est: CurvatureEstimate, *, df: float) -> str:
    """Why no edge of a cloud could be estimated, with the likeliest cause first.

    Parameters
    ----------
    cloud : Path
        The cloud's file, for the message.
    points : ndarray, shape (N, 3)
        The cloud, m (as read).
    grasp : ndarray, shape (3,)
        ``--grasp``, m.
    est : CurvatureEstimate
        The estimate, no edge OK.
    df : float
        ``--df``, m.

    Returns
    -------
    str
    """
    import numpy as np

    statuses = ", ".join(sorted({e.status.value for e in est.edges}))
    span = float(np.max(np.ptp(points, axis=0))) if points.size else 0.0
    near = (float(np.min(np.hypot(*(points[:, :2] - grasp[:2]).T))) if points.size
            else float("inf"))
    head = f"{cloud}: no edge curvature could be estimated ({statuses})"
    if span > MM_CLOUD_SPAN_M:
        return (f"{head}; the cloud spans {span:g} units: is it in millimetres? Clouds are "
                "read in metres (scale it by 0.001, and --grasp, --dc, --df with it)")
    if near > df:
        return (f"{head}; the nearest point lies {near:g} m (horizontally) from --grasp, "
                f"beyond --df = {df:g} m: is the grasp centre in the cloud's frame and in "
                "metres?")
    return (f"{head}; check --grasp, --dc, --df, --yaw and --half-width against the cloud "
            "(metres, z up)")


def _mocap_curvature(mocap: Path, plot: Path | None, *, as_json: bool) -> None:
    """Print the initial θ1..θ4 of one MoCap run (``fosplan curvature --mocap RUN``).

    Parameters
    ----------
    mocap : Path
        The run (``NAME.npz``).
    plot : Path or None
        PNG of the curvature time series and tool speed, if given.
    as_json : bool
        Print the summary as JSON.
    """
    import numpy as np

    from fosplan.data import read_mocap_run
    from fosplan.perception.mocap import mocap_curvature_series

    run = read_mocap_run(mocap)
    series = mocap_curvature_series(run)
    if not series.ok.any():
        raise ValidationError(f"{mocap}: no edge curvature could be estimated in any of the "
                              f"{run.n_frames} frames (too few markers around the cup?)")
    theta0, spread = series.initial()
    if plot is not None:
        from fosplan.evaluation.figures import plot_curvature_series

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


@reports_errors()
def model1(
    mocap_dir: Annotated[Path, typer.Option(help="Folder of MoCap recordings (NAME.npz/json).")],
    as_json: JsonOption = False,
) -> None:
    """Fit Model 1 (κ of Eq. 2-3) on the quasi-static frames of MoCap recordings."""
    from fosplan.data.mocap import list_mocap_runs, read_mocap_run
    from fosplan.evaluation.realdata import model1_on_runs

    runs = [read_mocap_run(p) for p in list_mocap_runs(mocap_dir)]
    _check_quasi_static(mocap_dir, runs)
    try:
        report = model1_on_runs(runs).to_dict()
    except ValueError as exc:
        if isinstance(exc, FosplanError) or _has_model1_samples(runs):
            raise
        raise ValidationError(
            f"--mocap-dir {mocap_dir}: no quasi-static frame of the {len(runs)} runs has an "
            "estimable edge curvature (too few markers around the cup?), so Model 1 has no "
            "sample to fit", field="--mocap-dir") from None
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


def _check_quasi_static(mocap_dir: Path, runs: list[MocapRun]) -> None:
    """Refuse recordings without a quasi-static frame, on which Model 1 has no sample.

    Parameters
    ----------
    mocap_dir : Path
        The folder, for the message.
    runs : list of MocapRun
        Its recordings.

    Raises
    ------
    ValidationError
        If no frame of any run is quasi-static (:func:`fosplan.core.motion.quasi_static_frames`).
    """
    from fosplan.core.motion import (
        QUASI_STATIC_HOLD_S,
        QUASI_STATIC_MAX_ANGULAR_SPEED,
        QUASI_STATIC_MAX_LINEAR_ACC,
    )
    from fosplan.perception.mocap import quasi_static_mask

    if any(quasi_static_mask(run).any() for run in runs):
        return
    longest = max(float(run.t[-1] - run.t[0]) if run.n_frames else 0.0 for run in runs)
    raise ValidationError(
        f"--mocap-dir {mocap_dir}: none of the {len(runs)} runs has a quasi-static frame "
        f"(TCP acceleration < {QUASI_STATIC_MAX_LINEAR_ACC:g} m/s^2 and angular speed < "
        f"{QUASI_STATIC_MAX_ANGULAR_SPEED:g} rad/s held for {QUASI_STATIC_HOLD_S:g} s; the "
        f"longest run lasts {longest:.3g} s), so Model 1 has no sample to fit",
        field="--mocap-dir")


def _has_model1_samples(runs: list[MocapRun]) -> bool:
    """Whether some quasi-static frame of ``runs`` has an estimated edge curvature.

    Parameters
    ----------
    runs : list of MocapRun

    Returns
    -------
    bool
        False when Model 1 has no sample: every (run, edge) lacks a frame that is both
        quasi-static and estimated (:func:`fosplan.evaluation.realdata.model1_on_runs`
        fits on exactly those).
    """
    from fosplan.perception.mocap import mocap_curvature_series, quasi_static_mask

    return any((quasi_static_mask(run)[:, None] & mocap_curvature_series(run).ok).any()
               for run in runs)


def _error_cell(e: dict) -> str:
    return f"{e['mse']:.4f} / {e['mae']:.4f}"


@reports_errors(ValueError)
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
    features: Annotated[str, typer.Option(
        help="Model 2's control features: 'inertial' (tool-frame load history, 8 waypoints "
             "0.05 s apart) or 'paper' (Eq. 4, 5 waypoints 0.02 s apart).")] = DEFAULT_FEATURES,
    optimizer: Annotated[str, typer.Option(
        help="SINDy optimizer: 'stlsq' or 'ensemble' (bagged STLSQ, median "
             "coefficients).")] = DEFAULT_OPTIMIZER,
    envelope: Annotated[str, typer.Option(
        help="Envelope the model learns: 'hilbert' or 'peaks' (peak-interpolated).")
    ] = "hilbert",
    seed: Annotated[int, seed_option("Seeds the split, subsampling and bootstrap.")] = 0,
    as_json: JsonOption = False,
) -> None:
    """Fit Models 1-2 and report Model 2's envelope errors (MSE rad^2, MAE rad) vs baselines.

    Leave-one-run-out (no --test) also reports a 95 % bootstrap interval over the
    held-out runs and how stable SINDy's active terms are across folds.
    """
    from fosplan.evaluation.amplitude import MODELS, PAPER_TABLE_II

    if (train is None) == (dataset is None):
        raise ValidationError("give exactly one of --train (MoCap recordings) and --dataset")
    if dataset is not None and test is not None:
        raise ValidationError("--test goes with --train; a --dataset is split by experiment")
    if plot is not None:
        check_output_file(plot, "--plot", suffixes=(".png",))
    from fosplan.models.amplitude import CONTROL_FEATURES, OPTIMIZERS
    from fosplan.models.envelope import ENVELOPE_METHODS

    for name, value, valid in (("--features", features, CONTROL_FEATURES),
                               ("--optimizer", optimizer, OPTIMIZERS),
                               ("--envelope", envelope, ENVELOPE_METHODS)):
        if value not in valid:
            raise ValidationError(f"{name} {value!r}; valid: {', '.join(valid)}",
                                  field=name.lstrip("-"))
    ev = _evaluate_amplitude(train, test, dataset, seed=seed, features=features,
                             optimizer=optimizer, envelope=envelope)
    report = ev.to_dict()
    if plot is not None:
        report["plot"] = _plot_held_out(ev, plot, plot_run)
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


def _evaluate_amplitude(train: Path | None, test: Path | None, dataset: Path | None, *,
                        seed: int, features: str = DEFAULT_FEATURES,
                        optimizer: str = DEFAULT_OPTIMIZER,
                        envelope: str = "hilbert") -> AmplitudeEvaluation:
    """Fit and score Models 1-2 with a progress bar on stderr.

    Parameters
    ----------
    train, test : Path or None
        Folders of MoCap recordings to fit on and to score on (``test`` None:
        leave-one-run-out over ``train``).
    dataset : Path or None
        Instead of ``train``: a simulated dataset, split by experiment.
    seed : int
        Seeds the split, subsampling and bootstrap.
    features, optimizer, envelope : str
        Model 2's control feature set, SINDy optimizer and target envelope.

    Returns
    -------
    AmplitudeEvaluation
        The fitted models' scores and the held-out predictions.
    """
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    from fosplan.evaluation.amplitude import (
        evaluate_on_mocap,
        evaluate_on_recordings,
        prepare_mocap_run,
    )

    with Progress("[progress.description]{task.description}", BarColumn(),
                  MofNCompleteColumn(), TimeElapsedColumn(), transient=True,
                  console=stderr_console()) as bar:
        if dataset is not None:
            from fosplan.data import read_dataset

            task = bar.add_task("reading the dataset", total=None)
            ds = read_dataset(dataset)
            bar.update(task, description="fitting Models 1-2", total=1)
            ev = evaluate_on_recordings(ds, seed=seed, features=features,
                                        model_kwargs={"optimizer": optimizer},
                                        envelope=envelope)
            bar.update(task, completed=1)
            return ev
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
        return evaluate_on_mocap(runs, test_runs or None, seed=seed, features=features,
                                 model_kwargs={"optimizer": optimizer}, envelope=envelope,
                                 progress=lambda d, n: bar.update(fit, completed=d, total=n))


def _plot_held_out(ev: AmplitudeEvaluation, plot: Path, plot_run: str | None) -> dict:
    """Draw measured vs predicted envelope of one held-out run (``--plot``).

    Parameters
    ----------
    ev : AmplitudeEvaluation
        The evaluation with its held-out predictions.
    plot : Path
        PNG to write.
    plot_run : str or None
        Run to draw; None: the held-out run with the largest peak TCP acceleration.

    Returns
    -------
    dict
        ``{"path": str, "run": str}`` for the report.

    Raises
    ------
    ValueError
        If there is no held-out run or ``plot_run`` is not one.
    """
    import numpy as np

    from fosplan.evaluation.figures import plot_envelope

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
    return {"path": str(plot), "run": name}


@reports_errors()
def calibrate(
    mocap_dir: Annotated[Path, typer.Option(help="Folder of MoCap recordings (NAME.npz/json).")],
    out: Annotated[
        Path | None, typer.Option(help="Write the fitted testbed defaults (JSON) here.")
    ] = None,
    as_json: JsonOption = False,
) -> None:
    """Fit the testbed's swing and curvature parameters to real MoCap recordings."""
    from fosplan.core.io import atomic_write
    from fosplan.data.mocap import list_mocap_runs
    from fosplan.evaluation.calibration import calibrate_on_runs, regenerate_command

    if out is not None:
        check_output_file(out, "--out")
    report = calibrate_on_runs(list_mocap_runs(mocap_dir)).to_dict()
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
