"""Benchmark of Models 2-3 and the predictor: training once, prediction along a trajectory.

The training campaign (seed 0) is simulated; Model 2's fit is timed once with its peak
traced memory, and so is the whole predictor's training (``fit_predictor``). The
predictions for a 200-waypoint trajectory on four edges are timed ``repeats`` times:
Model 2's envelope (control features of Eq. 4, package features, the active SINDy
terms), and the whole FOS chain (Models 1-3 and loads) with the GPR mean and with the
lower confidence bound (which needs the posterior std). The embedded predictor
(``FOSPredictor.default()``) is timed as the planner calls it
(``for_planning(state)(t, q, qd, qdd)``, TCP motion included) with each of its deciding
models: the margin model it ships with, Model 3's GPR mean and its lower bound; Model 3
(of the embedded and of the trained predictor) also on the 600 samples at dt = 4 ms of a
planner refinement.
"""

from __future__ import annotations

import time
import tracemalloc

import numpy as np
from timing import row, time_call  # benchmarks/timing.py

from fosplan.models import AmplitudeModel, control_features, package_features
from fosplan.models.pipeline import fit_predictor
from fosplan.models.predictor import FOSPredictor, PackageState
from fosplan.models.training import amplitude_rows, static_samples
from fosplan.planning import min_jerk_move
from fosplan.robot import Robot
from fosplan.testbed.campaign import run_campaign

WAYPOINTS = 200
#: θ_j^s(0) of the benchmark package, rad.
THETA0 = (0.3, 0.1, 0.25, 0.12)


def run(repeats: int = 7) -> list[dict[str, object]]:
    """Rows: Model 2 fit (one run) and prediction for 200 waypoints x 4 edges."""
    recs = run_campaign("training", 0, workers=2)
    t0 = time.perf_counter()
    predictor, _ = fit_predictor(recs, seed=0)
    t_train = time.perf_counter() - t0
    model1 = static_samples(recs).fit(random_state=0)
    t0 = time.perf_counter()
    rows = amplitude_rows(recs, model1).finite()
    t_rows = time.perf_counter() - t0
    del recs
    model = AmplitudeModel(threshold=None, random_state=0)
    tracemalloc.start()
    t0 = time.perf_counter()
    model.fit(rows.X, rows.U, rows.A, groups=rows.group)
    t_fit = time.perf_counter() - t0
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    out = [row("Model 2 rows from the training campaign", [t_rows], rows=len(rows),
               row_mb=round((rows.X.nbytes + rows.U.nbytes) / 2**20, 1)),
           row("Model 2 fit (λ by validation, 6 values)", [t_fit],
               peak_traced_mb=round(peak / 2**20), fit_rows=model.n_samples_,
               active_terms=len(model.active_terms_), library_terms=len(model.feature_names_))]

    robot = Robot()
    q0 = np.deg2rad([0, 30, 0, -90, 0, 60, 0])
    traj = min_jerk_move(q0, q0 + np.deg2rad([40, 20, 0, 20, 0, 30, 45]), robot.limits)
    t = np.linspace(0, traj.duration, WAYPOINTS)
    q, qd, qdd = traj.sample(t)
    tcp = robot.tcp_motion(q, qd, qdd)
    theta0 = np.array(THETA0)
    l_j = np.array([0.09, 0.065, 0.09, 0.065])

    def predict() -> np.ndarray:
        u = control_features(t, tcp)
        x = package_features(1.4, theta0, l_j)
        return model.predict(np.repeat(x, WAYPOINTS, axis=0), np.tile(u, (4, 1)))

    out.append(row(f"Model 2 predict, {WAYPOINTS} waypoints x 4 edges",
                   time_call(predict, repeats), target_s=0.002))
    out.append(row("FOS predictor training (fit_predictor, training campaign)", [t_train]))
    state = PackageState.from_spec(robot_spec(), theta0)
    mean_only = predictor.with_options(conservative_z=None)
    sub = traj.resample(n=WAYPOINTS)
    out.append(row(f"FOS predict (mean), {WAYPOINTS} waypoints x 4 edges",
                   time_call(lambda: mean_only.predict(state, sub), repeats), target_s=0.005))
    out.append(row(f"FOS predict (lower bound), {WAYPOINTS} waypoints x 4 edges",
                   time_call(lambda: predictor.predict(state, sub), repeats)))
    out += planner_rows(predictor, "trained predictor", repeats)
    return out + default_rows(repeats)


def default_rows(repeats: int = 7) -> list[dict[str, object]]:
    """The embedded predictor as the planner calls it: 200 waypoints x 4 edges.

    Targets: 1 ms for the margin model and the GPR mean, 2 ms for the GPR's lower bound
    (its posterior std is a triangular product of 336^2 x 800 / 2 multiply-adds). The
    GPR is also timed on a refinement's length: 600 samples at dt = 4 ms.
    """
    predictor = FOSPredictor.default()
    out = planner_rows(predictor, "FOSPredictor.default()", repeats,
                       (("margin model (shipped)", "margin", None, 0.001),))
    out += planner_rows(predictor, "FOSPredictor.default()", repeats)
    # the posterior alone: Model 3's mean and std at the 800 inputs of those waypoints
    robot = Robot()
    q0 = np.deg2rad([0, 30, 0, -90, 0, 60, 0])
    traj = min_jerk_move(q0, q0 + np.deg2rad([40, 20, 0, 20, 0, 30, 45]), robot.limits)
    t = np.linspace(0, traj.duration, WAYPOINTS)
    state = PackageState.from_spec(robot_spec(), np.array(THETA0))
    feats = predictor.features(state, t, robot.tcp_motion(*traj.sample(t)))[0]
    fos = predictor.fos
    out.append(row(f"FOSPredictor.default() Model 3 posterior mean + std alone "
                   f"(FOSModel.predict, {feats.size // feats.shape[-1]} inputs of "
                   f"{WAYPOINTS} waypoints x 4 edges, {fos.n_train_} training points)",
                   time_call(lambda: fos.predict(feats, return_std=True), repeats),
                   target_s=0.002))
    return out


#: The deciding models of :func:`planner_rows`: label, fos_model, conservative z and the
#: target for 200 waypoints (s).
GPR_DECISIONS = (("Model 3 GPR mean", "paper", None, 0.001),
                 ("Model 3 GPR lower bound, z = 1.645", "paper", 1.645, 0.002))
#: Samples of a planner refinement (2.4 s at dt = 4 ms).
LONG_SAMPLES = 600


def planner_rows(predictor: FOSPredictor, name: str, repeats: int,
                 decisions: tuple[tuple[str, str, float | None, float], ...] = GPR_DECISIONS,
                 ) -> list[dict[str, object]]:
    """``for_planning(state)(t, q, qd, qdd)`` of ``predictor`` (TCP motion included) with
    each deciding model: 200 waypoints of the benchmark move and, for Model 3,
    :data:`LONG_SAMPLES` at dt = 4 ms of the same move slowed to 2.4 s."""
    robot = Robot()
    q0 = np.deg2rad([0, 30, 0, -90, 0, 60, 0])
    dq = np.deg2rad([40, 20, 0, 20, 0, 30, 45])
    traj = min_jerk_move(q0, q0 + dq, robot.limits)
    t = np.linspace(0, traj.duration, WAYPOINTS)
    long = min_jerk_move(q0, q0 + dq, robot.limits, duration=LONG_SAMPLES * 0.004)
    t_long = np.arange(LONG_SAMPLES) * 0.004
    samplings = [(f"{WAYPOINTS} waypoints", t, *traj.sample(t)),
                 (f"{LONG_SAMPLES} samples at 4 ms", t_long, *long.sample(t_long))]
    state = PackageState.from_spec(robot_spec(), np.array(THETA0))
    out = []
    for label, model, z, target in decisions:
        fos = predictor.with_options(fos_model=model, conservative_z=z).for_planning(state)
        for i, (size, tt, q, qd, qdd) in enumerate(samplings):
            if model == "margin" and i > 0:
                continue
            extra = {"target_s": target} if i == 0 else {}
            out.append(row(f"{name} for_planning, {label}, {size} x 4 edges (TCP motion "
                           "included)",
                           time_call(lambda f=fos, a=(tt, q, qd, qdd): f(*a), repeats),
                           **extra))
    return out


def robot_spec():
    """P8 of Table I (1.5 kg, 9 cm): the package of the prediction benchmarks."""
    from fosplan.testbed import table_one

    return table_one()["P8"]


if __name__ == "__main__":
    for r in run():
        print(r)
