"""The evaluation report of a trained predictor: Tables II-VI and the figures.

:func:`build_report` is shared by ``fosplan evaluate --model DIR`` (any trained model)
and ``fosplan demo`` (which first simulates the training campaign and trains). It
writes ``OUT/evaluation.json`` (every figure), ``OUT/report.md`` (each table next to the
paper's) and PNG figures:

* II: Model 2 on a split of the training recordings, with the two baselines (when
  training recordings are given);
* III: predicted safe / unsafe against survived / dropped on a freshly simulated
  evaluation campaign (P11-P19), for the GPR mean and its lower confidence bound;
* IV: success counts of trajectories chosen in each predicted-FOS band;
* V: fast, conservative, optimized (and oracle) transport times on τ1-τ6 × P11-P19;
* VI: the curvature ablation (deformable vs rigid at critical speed);
* beyond the paper: mean vs lower bound on packages outside the training range.
"""

from __future__ import annotations

import contextlib
import json
import logging
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Final

import numpy as np

from fosplan.core.constants import PAPER_FOS_THRESHOLD
from fosplan.core.io import atomic_write
from fosplan.data.recording import Recording
from fosplan.evaluation.amplitude import PAPER_TABLE_II, evaluate_on_recordings
from fosplan.evaluation.fos import PAPER_TABLE_VI, conservative_study, table_four, table_six
from fosplan.evaluation.table5 import (
    EVALUATION_PACKAGES,
    PAPER_TABLE_V,
    BackgroundPlanning,
    stop_pool,
    table_five,
)
from fosplan.models.fos import LOWER_BOUND_Z
from fosplan.models.fos_calibration import confusion
from fosplan.models.pipeline import evaluate_rules
from fosplan.models.predictor import FOSPredictor, PackageState

__all__ = ["PAPER_TABLE_III", "BackgroundTableTwo", "build_report", "evaluate_model",
           "render_markdown"]

logger = logging.getLogger(__name__)

#: Table III of the paper (percent of 627 evaluation experiments at threshold 1.06).
PAPER_TABLE_III: Final = {"safe_and_survived": 53.9, "safe_but_dropped": 0.0,
                          "unsafe_but_survived": 24.7, "unsafe_and_dropped": 21.3,
                          "f1": 0.81, "threshold": PAPER_FOS_THRESHOLD}
CELLS: Final = ("safe_and_survived", "safe_but_dropped", "unsafe_but_survived",
                "unsafe_and_dropped")


def _table_two(training: Sequence[Recording], quick: bool) -> dict[str, Any]:
    """Table II's figures: Model 2 and its baselines on a split of ``training``."""
    kw = {"max_samples": 3000, "thresholds": (0.002, 0.005, 0.02)} if quick else {}
    d = evaluate_on_recordings(training, seed=0, model_kwargs=kw).to_dict()
    return {"table": d["table"], "kappa": d["kappa"], "sindy": d["sindy"], "rows": d["rows"]}


def _table_two_job(campaign_seed: int, quick: bool) -> dict[str, Any]:
    """In a worker: simulate the training campaign again (deterministic) and Table II."""
    from threadpoolctl import threadpool_limits

    from fosplan.testbed.campaign import run_campaign

    with threadpool_limits(1):  # the other processes use the other core
        return _table_two(run_campaign("training", campaign_seed, workers=1), quick)


class BackgroundTableTwo:
    """Table II computed in a worker process while the models are trained.

    Table II needs the training recordings only, not the trained models: ``fosplan
    demo`` starts it right after the training campaign, so that it runs on the second
    core while Models 1-3 are fitted on the first. The worker simulates the training
    campaign again from its seed (a few seconds; the campaign is deterministic, so the
    recordings are the same) rather than receiving them. Use it as a context manager
    (or call :meth:`close`).

    Parameters
    ----------
    campaign_seed : int
        Seed of the training campaign (:func:`fosplan.testbed.campaign.run_campaign`).
    quick : bool
        The reduced Model 2 settings of the quick report.
    """

    def __init__(self, campaign_seed: int, *, quick: bool = False) -> None:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        self._pool = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"))
        self._future = self._pool.submit(_table_two_job, int(campaign_seed), bool(quick))

    def result(self) -> dict[str, Any]:
        """Table II's figures (waits for the worker)."""
        return self._future.result()

    def close(self, *, kill: bool = False) -> None:
        """Stop the worker (a pending table is cancelled; with ``kill`` a running one)."""
        stop_pool(self._pool, kill=kill)

    def __enter__(self) -> BackgroundTableTwo:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        self.close(kill=exc_type is not None)


def _figures(predictor: FOSPredictor, t5: dict[str, Any], out: Path, seed: int
             ) -> dict[str, str]:
    """FOS profile, curvature/envelope and joint speeds of one plan; Table V bars."""
    from fosplan.evaluation.figures import (
        plot_curvature_amplitude,
        plot_fos_profile,
        plot_joint_speeds,
        plot_transport_times,
    )
    from fosplan.models.predictor import PackageState
    from fosplan.planning import joint_path, load_task, plan, time_optimal, uniform
    from fosplan.robot import Robot
    from fosplan.testbed import VirtualCell, table_one

    files = {}
    files["transport_times"] = str(plot_transport_times(
        t5["rows"], out / "transport-times.png", title="Table V: transport time per path"))
    # the plan whose refinement shortened it most against the conservative timing
    rows = [r for r in t5["rows"] if r.get("optimized_s") and r.get("conservative_s")]
    if not rows:
        return files
    pick = max(rows, key=lambda r: r["conservative_s"] - r["optimized_s"])
    robot = Robot()
    cell = VirtualCell(robot)
    spec = table_one()[pick["package"]]
    obs = cell.pickup(spec, np.random.default_rng([seed, 11])).observation
    state = PackageState.from_observation(obs)
    jp = joint_path(robot, load_task(pick["task"]))
    res = plan(robot, jp.path, predictor.for_planning(state))
    if res.trajectory is None:
        return files
    traj = res.trajectory
    p = predictor.predict(state, traj, return_std=True)
    name = f"{pick['task']}-{pick['package']}"
    files["fos_profile"] = str(plot_fos_profile(
        p.t, p.fos, predictor.active_threshold, out / f"fos-{name}.png",
        title=f"Predicted FOS along the optimized {pick['task']}, {pick['package']}",
        std=p.std if predictor.conservative_z is None else None,
        lower=None))
    f = p.features
    files["curvature_amplitude"] = str(plot_curvature_amplitude(
        p.t, f[..., 0], p.theta_static, f[..., 1], out / f"curvature-amplitude-{name}.png",
        title=f"Models 1-2 along the optimized {pick['task']}, {pick['package']}"))
    fast = time_optimal(jp.path, robot.limits).trajectory
    cons_factor = t5["tasks"][pick["task"]]["conservative_factor"]
    profiles = {"fast": (fast.t, fast.qd)}
    if cons_factor:
        cons = uniform(jp.path, robot.limits, cons_factor).trajectory
        profiles["conservative"] = (cons.t, cons.qd)
    profiles["optimized"] = (traj.t, traj.qd)
    files["joint_speeds"] = str(plot_joint_speeds(
        profiles, robot.limits.velocity, out / f"joint-speeds-{pick['task']}.png",
        title=f"Joint speeds on {pick['task']} ({pick['package']})"))
    return files


def build_report(
    predictor: FOSPredictor,
    out: str | Path,
    *,
    training: Sequence[Recording] | None = None,
    seed: int = 1,
    repeats: int = 10,
    quick: bool = False,
    model_name: str = "",
    workers: int = 1,
    out_of_range: bool = True,
    table_two: BackgroundTableTwo | None = None,
    stage: Callable[[str], None] = lambda name: None,
) -> dict[str, Any]:
    """Compute Tables II-VI and the figures for ``predictor``; write them into ``out``.

    Parameters
    ----------
    predictor : FOSPredictor
    out : path
        Output folder (created).
    training : sequence of Recording, optional
        The training recordings, for Table II (skipped without them).
    seed : int
        Seeds the evaluation campaign and every execution (use another seed than the
        training campaign's).
    repeats : int
        Executions per trajectory (Tables IV-V).
    quick : bool
        A reduced run for a first look: a tenth of the evaluation campaign, τ1 and τ6
        with P11 and P19 and 3 repeats for Table V, Tables IV and VI and the
        out-of-range study skipped.
    workers : int
        Processes for the Table V planning (the tables do not depend on it).
    out_of_range : bool
        Also run the study beyond the paper, mean vs lower bound on packages outside
        the training range (about 25 s; not in quick mode).
    table_two : BackgroundTableTwo, optional
        Table II already started in a worker for the campaign ``training`` came from
        (its result replaces computing Table II from ``training`` here).
    """
    t0 = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    thresholds = predictor.report.get("thresholds", {})
    res: dict[str, Any] = {
        "model": model_name, "seed": seed, "repeats": repeats, "quick": quick,
        "decision": "mean" if predictor.conservative_z is None else "lower_bound",
        "conservative_z": predictor.conservative_z, "threshold": predictor.active_threshold,
        "training": {k: predictor.report.get(k) for k in ("model1", "model2", "model3",
                                                           "thresholds", "seconds")}}
    with contextlib.ExitStack() as stack:
        background = None
        if not quick and workers > 1:
            # Table V's 540 plans are the longest stage: start them in worker processes
            # now and compute Tables II-IV meanwhile (same results as planning later).
            stage(f"Table V: planning started in {workers} background processes")
            background = stack.enter_context(BackgroundPlanning(
                predictor, packages=EVALUATION_PACKAGES, repeats=repeats, seed=seed,
                workers=workers))
        _tables_two_to_five(predictor, res, training, thresholds, quick=quick, seed=seed,
                            repeats=repeats, workers=workers, background=background,
                            table_two=table_two, stage=stage)
    mean_pred = predictor.with_options(conservative_z=None,
                                       threshold=float(thresholds.get("mean", PAPER_FOS_THRESHOLD)))
    if not quick:
        stage("Table VI: curvature ablation at critical speed")
        res["table_vi"] = table_six(seed=seed)
    if not quick and out_of_range:
        stage("Beyond the paper: mean vs lower bound outside the training range")
        res["conservative"] = conservative_study(
            mean_pred, repeats=repeats, seed=seed, z=predictor.conservative_z or LOWER_BOUND_Z)
    stage("figures")
    res["figures"] = _figures(predictor, res["table_v"], out, seed)
    res["seconds"] = round(time.perf_counter() - t0, 1)
    t5 = res["table_v"]
    res["fos_model"] = predictor.fos_model
    res["table5"] = {k: t5[k] for k in ("optimized_drops", "optimized_executions",
                                         "improvement_percent", "oracle_gap_percent",
                                         "improvement_ceiling_percent", "infeasible", "plans",
                                         "planning_latency_s", "tasks", "fos_model", "threshold")}
    res["table3"] = {rule: ev["confusion"] for rule, ev in res["table_iii"].items()}
    with atomic_write(out / "evaluation.json") as fh:
        fh.write(json.dumps(res, indent=2, default=float) + "\n")
    with atomic_write(out / "report.md") as fh:
        fh.write(render_markdown(res))
    return res


def _tables_two_to_five(predictor: FOSPredictor, res: dict[str, Any],
                        training: Sequence[Recording] | None, thresholds: dict[str, float],
                        *, quick: bool, seed: int, repeats: int, workers: int,
                        background: BackgroundPlanning | None,
                        table_two: BackgroundTableTwo | None,
                        stage: Callable[[str], None]) -> None:
    """Tables II-V of :func:`build_report` into ``res``."""
    from fosplan.testbed.campaign import build_campaign, run_campaign, run_experiments

    if table_two is not None:
        stage("Table II: Model 2 on a split of the training campaign (background process)")
        res["table_ii"] = table_two.result()
    elif training is not None:
        stage("Table II: Model 2 on a split of the training campaign")
        res["table_ii"] = _table_two(training, quick)
    stage("Table III: evaluation campaign on the virtual cell")
    if quick:
        specs = build_campaign("evaluation")[::10]
        recs = run_experiments(specs, seed)
    else:
        recs = run_campaign("evaluation", seed)
    z_lower = predictor.conservative_z or LOWER_BOUND_Z
    rules = {rule: (z, float(thresholds.get(rule, predictor.threshold)))
             for rule, z in (("mean", None), ("lower_bound", z_lower))}
    res["table_iii"] = evaluate_rules(predictor, recs, rules)
    for ev in res["table_iii"].values():
        ev.pop("per_experiment")
    if predictor.margin is not None:
        # the margin model with its calibrated offset, on the same experiments
        view = predictor.with_options(fos_model="margin")
        mins = np.array([view.predict_motion(PackageState.from_observation(r.observation),
                                             r.t, r.tcp).min_fos for r in recs])
        drops = np.array([r.dropped for r in recs])
        conf = confusion(mins, drops, view.active_threshold)
        res["table_iii"]["margin"] = {"threshold": view.active_threshold,
                                      "experiments": len(recs), "confusion": conf}
    del recs
    mean_pred = predictor.with_options(conservative_z=None,
                                       threshold=float(thresholds.get("mean", PAPER_FOS_THRESHOLD)))
    if not quick:
        stage("Table IV: trajectories per predicted-FOS band")
        res["table_iv"] = table_four(mean_pred, repeats=repeats, seed=seed)
    stage("Table V: fast, conservative and optimized transports, "
          + ("τ1, τ6 × P11, P19 (quick)" if quick else "τ1-τ6 × P11-P19"))
    if quick:
        res["table_v"] = table_five(predictor, tasks=("tau1", "tau6"),
                                    packages=("P11", "P19"), repeats=3, seed=seed,
                                    workers=workers)
    else:
        res["table_v"] = table_five(predictor, packages=EVALUATION_PACKAGES, repeats=repeats,
                                    seed=seed, workers=workers, background=background,
                                    progress=stage)


def evaluate_model(model_dir: str | Path, out: str | Path, *, seed: int = 1,
                   repeats: int = 10, quick: bool = False, workers: int = 1,
                   fos_model: str | None = None,
                   stage: Callable[[str], None] = lambda name: None) -> dict[str, Any]:
    """``fosplan evaluate``: :func:`build_report` for a model folder (no Table II).

    ``fos_model`` ("paper" or "margin") chooses the model that plans (default: the
    model's own).
    """
    predictor = FOSPredictor.load(model_dir)
    if fos_model is not None:
        predictor = predictor.with_options(fos_model=fos_model)
    return build_report(predictor, out, seed=seed, repeats=repeats, quick=quick,
                        model_name=str(model_dir), workers=workers, stage=stage)


def _pct(conf: dict[str, Any], n: int) -> str:
    return " | ".join(f"{100.0 * conf[c] / n:.1f} % ({conf[c]})" for c in CELLS)


def _fmt(v: float | None, spec: str = ".2f") -> str:
    return "-" if v is None else format(v, spec)


def _ms(v: list[float] | None) -> str:
    return "-" if v is None else f"{v[0]:.2f}±{v[1]:.3f}"


def render_markdown(res: dict[str, Any]) -> str:
    """Every table as Markdown, next to the paper's figures."""
    L = ["# fosplan evaluation report", "",
         f"Model `{res['model'] or 'trained in this run'}`; decision rule "
         f"{res['decision']} (z = {res['conservative_z']}), threshold "
         f"{res['threshold']:.2f}; evaluation seed {res['seed']}, {res['repeats']} executions "
         "per trajectory" + (" (quick run: reduced tables)" if res["quick"] else "") + ".", ""]
    tr = res.get("training") or {}
    if tr.get("model3"):
        m3 = tr["model3"]
        L += [f"Model 1: κ = {tr['model1']['kappa']:.3f}. Model 2: "
              f"{tr['model2']['active_terms']} of {tr['model2']['library_terms']} SINDy terms. "
              f"Model 3: E = [{', '.join(f'{e:.2f}' for e in m3['E'])}] for [θ, A, L_l, L_a] "
              f"(paper [0.28, 1, 0.73, 1.04]), {m3['critical_points']} critical points.", ""]
    if "table_ii" in res:
        t = res["table_ii"]["table"]
        L += ["## Table II: Model 2 (MSE rad² / MAE rad), split by experiment", "",
              "| split | SINDy | mean | ridge | paper (SINDy) |", "|---|---|---|---|---|"]
        for split in ("train", "validation", "test"):
            if split not in t["sindy"]:
                continue
            cells = " | ".join(f"{t[m][split]['mse']:.4f} / {t[m][split]['mae']:.4f}"
                               for m in ("sindy", "mean", "ridge"))
            L.append(f"| {split} | {cells} | {PAPER_TABLE_II['mse'][split]:.4f} / "
                     f"{PAPER_TABLE_II['mae'][split]:.4f} |")
        L.append("")
    L += ["## Table III: predicted safe vs outcome (evaluation campaign, P11-P19)", "",
          "| decision | threshold | safe & survived | safe but dropped | unsafe but survived "
          "| unsafe & dropped | F1 |", "|---|---|---|---|---|---|---|"]
    for rule, ev in res["table_iii"].items():
        c = ev["confusion"]
        L.append(f"| {rule} | {ev['threshold']:.2f} | {_pct(c, ev['experiments'])} | "
                 f"{c['f1']:.2f} |")
    p = PAPER_TABLE_III
    L += [f"| paper (mean) | {p['threshold']:.2f} | " + " | ".join(
        f"{p[c]:.1f} %" for c in CELLS) + f" | {p['f1']:.2f} |", ""]
    if "table_iv" in res:
        t4 = res["table_iv"]
        L += ["## Table IV: successes per predicted-FOS band (GPR mean)", "",
              "Each cell: successes / executions (limit scaling, predicted minimum FOS); "
              "n/a: no scaling of the path falls in the band.", "",
              "| package | path | FOS < 1 | 1 <= FOS < thr | FOS >= thr |", "|---|---|---|---|---|"]
        for c in t4["cells"]:
            def cell(v: dict[str, Any] | None) -> str:
                if v is None:
                    return "n/a"
                return (f"{v['successes']}/{v['repeats']} (×{v['factor']:.2f}, "
                        f"{v['predicted_min_fos']:.2f})")
            L.append(f"| {c['package']} | {c['task']} | {cell(c['below_1'])} | "
                     f"{cell(c['between'])} | {cell(c['above_threshold'])} |")
        s = t4["summary"]
        L += ["| **all** | | " + " | ".join(
            f"{s[b]['successes']}/{s[b]['executions']}" for b in
            ("below_1", "between", "above_threshold")) + " |",
              "", "Paper: every trajectory above the threshold succeeded; 93.4 % of those "
              "below 1 dropped.", ""]
    t5 = res["table_v"]
    L += ["## Table V: transport time (s), fast / conservative / optimized / oracle", "",
          "| path | package | fast | conservative | optimized (mean of plans) | oracle | "
          "min FOS | optimized drops | planning, median (ms) |",
          "|---|---|---|---|---|---|---|---|---|"]
    for r in t5["rows"]:
        drops = ("-" if r["optimized_drops"] is None
                 else f"{r['optimized_drops']}/{r['optimized_executions']}")
        opt = _fmt(r["optimized_s"], ".3f") if r["optimized_s"] else f"infeasible: {r['reason']}"
        if r["optimized_s"] and r.get("infeasible_plans"):
            opt += f" ({r['infeasible_plans']} of {r['plans']} plans infeasible)"
        L.append(f"| {r['task']} | {r['package']} | {r['fast_s']:.3f} | "
                 f"{_fmt(r['conservative_s'], '.3f')} | {opt} | {_fmt(r['oracle_s'], '.3f')} | "
                 f"{_fmt(r['min_fos'], '.3f')} | {drops} | {1e3 * r['planning_time_s']:.0f} |")
    imp, gap, lat = t5["improvement_percent"], t5["oracle_gap_percent"], t5["planning_latency_s"]
    L += ["", f"- Optimized vs conservative: **{_fmt(imp['mean'], '.2f')} % ± "
          f"{_fmt(imp['std'], '.2f')} %** faster over {imp['n']} plans (paper: "
          f"{PAPER_TABLE_V['improvement_percent_mean']} % ± "
          f"{PAPER_TABLE_V['improvement_percent_std']} %). Reachable at all on this cell: "
          f"{_fmt(t5['improvement_ceiling_percent']['fast'], '.1f')} % (every plan "
          f"time-optimal), {_fmt(t5['improvement_ceiling_percent']['oracle'], '.1f')} % "
          "(every plan the oracle's scaling).",
          f"- Optimized drops: **{t5['optimized_drops']} of {t5['optimized_executions']}** "
          f"executions (paper: none); infeasible plans: {t5['infeasible']} of "
          f"{t5['plans']}"
          + (" (each pickup planned from its own observation)." if t5["plan_per_pickup"]
             else " (one plan per package and path, from its first pickup)."),
          "- Optimized vs oracle (fastest uniform scaling the testbed shows safe): "
          + (f"{abs(gap['mean']):.1f} % {'slower' if gap['mean'] >= 0 else 'faster'} on "
             f"average (most slower: {_fmt(gap['max'], '.1f')} %)." if gap["mean"] is not None
             else "-."),
          f"- Planning latency over {lat['n']} plans: median {1e3 * lat['median']:.0f} ms, "
          f"95th percentile {1e3 * lat['p95']:.0f} ms"
          + (f"; {lat['unrefined_n']} needed no refinement, median "
             f"{1e3 * lat['unrefined_median']:.0f} ms." if lat["unrefined_n"] else "."), ""]
    figs = res.get("figures", {})
    for key, caption in (("transport_times", "Table V"), ("fos_profile", "FOS per edge"),
                         ("curvature_amplitude", "curvature and amplitude"),
                         ("joint_speeds", "joint speeds")):
        if key in figs:
            L += [f"![{caption}]({Path(figs[key]).name})", ""]
    if "table_vi" in res:
        L += ["## Table VI: curvature ablation at critical speed (min θ^s(0) over the edges)", "",
              "| package / path | critical scaling | deformable drops | rigid drops | "
              "success (rad) | fail (rad) | p-value | paper |", "|---|---|---|---|---|---|---|---|"]
        paper = {(r["package"], r["task"]): r for r in PAPER_TABLE_VI}
        for r in res["table_vi"]["rows"]:
            pr = paper.get((r["package"], r["task"]))
            L.append(f"| {r['package']} / {r['task']} | ×{r['critical_factor']:.2f} | "
                     f"{r['deformable_drops']}/{r['deformable']} | "
                     f"{r['rigid_drops']}/{r['rigid']} "
                     f"| {_ms(r['success_rad'])} | {_ms(r['fail_rad'])} | "
                     f"{_fmt(r['p_value'], '.2g')} | "
                     + (f"{pr['success']} vs {pr['fail']}, p {pr['p_value']:.2g}" if pr else "")
                     + " |")
        L.append("")
    if "conservative" in res:
        cs = res["conservative"]
        L += ["## Beyond the paper: GPR mean vs lower bound outside the training range", "",
              "Fastest uniform scaling predicted safe by each rule; drops / executions.", "",
              "| package | path | mean | lower bound |", "|---|---|---|---|"]
        for r in cs["rows"]:
            def cc(v: dict[str, Any] | None) -> str:
                if v is None:
                    return "no safe scaling"
                return f"{v['drops']}/{v['repeats']} (×{v['factor']:.2f}, {v['duration_s']:.2f} s)"
            L.append(f"| {r['package']} | {r['task']} | {cc(r['mean'])} | "
                     f"{cc(r['lower_bound'])} |")
        sm = cs["summary"]
        L += ["| **all** | | " + " | ".join(f"{sm[k]['drops']}/{sm[k]['executions']}"
                                          for k in ("mean", "lower_bound")) + " |", ""]
    elif not res.get("quick"):
        L += ["The study beyond the paper (GPR mean vs lower bound on packages outside the "
              "training range) is in `fosplan evaluate --model MODEL --out DIR`.", ""]
    L += [f"Report built in {res['seconds']:.0f} s.", ""]
    return "\n".join(L)
