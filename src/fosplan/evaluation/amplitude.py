"""Model 2 evaluation: the paper's Table II on testbed campaigns and on real MoCap runs.

Every split is by experiment (run), never by frame: frames of one experiment are
strongly correlated, and a frame split would leak the test envelope into training.
Three baselines are scored on the same rows: the mean training amplitude, ridge
regression on the raw features [X, U] (standardised, its penalty chosen on the same
validation rows as SINDy's λ, or on a split of the training runs), and gradient-boosted
trees on [X, U] (scikit-learn's ``HistGradientBoostingRegressor``, fixed settings).
Leave-one-run-out results carry a bootstrap interval over the held-out runs.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import numpy as np

from fosplan.core import TcpMotion
from fosplan.core.constants import GRAVITY_M_S2
from fosplan.core.initial_state import THETA0_FRAMES
from fosplan.data.mocap import MocapRun, read_mocap_run
from fosplan.data.recording import Recording
from fosplan.errors import ValidationError
from fosplan.models.amplitude import AmplitudeModel
from fosplan.models.amplitude_inputs import default_history
from fosplan.models.static import StaticCurvatureModel
from fosplan.models.training import (
    AmplitudeRows,
    StaticSamples,
    amplitude_rows,
    amplitude_rows_from_arrays,
    quasi_static_samples,
    static_samples,
)
from fosplan.perception.mocap import (
    MocapLayout,
    edge_reach,
    mocap_curvature_series,
    quasi_static_mask,
)

if TYPE_CHECKING:
    from fosplan.data.dataset import Dataset

__all__ = [
    "DEFAULT_FEATURES",
    "DEFAULT_OPTIMIZER",
    "MODEL2_SETTINGS",
    "MODELS",
    "PAPER_TABLE_II",
    "AmplitudeEvaluation",
    "Errors",
    "GradientBoostingBaseline",
    "MeanBaseline",
    "PreparedRun",
    "RidgeBaseline",
    "evaluate_on_mocap",
    "evaluate_on_recordings",
    "prepare_mocap_run",
    "run_bootstrap",
    "split_experiments",
    "term_stability",
]

logger = logging.getLogger(__name__)

#: Table II of the paper (Model 2, MSE in rad^2 and MAE in rad), for comparison only.
PAPER_TABLE_II: Final = {
    "mse": {"train": 0.0012, "test": 0.0020, "validation": 0.0015},
    "mae": {"train": 0.0248, "test": 0.0331, "validation": 0.0274},
}
#: Names of the scored models, in table order.
MODELS: Final = ("sindy", "mean", "ridge", "gboost")
#: Model 2's default control features and optimizer for evaluations, chosen by the
#: leave-one-run-out figures of docs/models.md ("Model 2 on real recordings").
DEFAULT_FEATURES: Final = "inertial"
DEFAULT_OPTIMIZER: Final = "stlsq"
#: SINDy settings that go with each control feature set in the evaluations (explicit
#: ``model_kwargs`` override them). The inertial set's library drops the sine terms (sin
#: of an acceleration in m/s^2 has no physical meaning), keeps the ridge-shrunk
#: coefficients (``unbias=False``) and picks λ on a 5-fold split by run: with 12
#: training runs one validation split rests on two of them. Choosing the STLSQ penalty
#: on the same folds (``alphas=(0.01, 0.1, 1)``) took 2.7 times as long and moved the
#: real runs' held-out MSE by 1 % (docs/models.md), so it is not the default.
MODEL2_SETTINGS: Final = {
    "paper": {},
    "inertial": {"degree": 2, "fourier_frequencies": 0, "unbias": False, "cv": 5},
}
#: Bootstrap resamples of the held-out runs for the intervals of leave-one-run-out.
N_BOOTSTRAP: Final = 2000


@dataclass(frozen=True)
class Errors:
    """Mean squared (rad^2) and mean absolute (rad) error over ``n`` rows."""

    mse: float
    mae: float
    n: int

    @classmethod
    def of(cls, pred: np.ndarray, a: np.ndarray) -> Errors:
        ok = np.isfinite(a)
        e = np.asarray(pred)[ok] - np.asarray(a)[ok]
        if e.size == 0:
            return cls(float("nan"), float("nan"), 0)
        return cls(float(np.mean(e**2)), float(np.mean(np.abs(e))), int(e.size))

    def to_dict(self) -> dict[str, float | int]:
        return {"mse": self.mse, "mae": self.mae, "n": self.n}


class MeanBaseline:
    """Predicts the mean training amplitude everywhere."""

    def fit(self, rows: AmplitudeRows) -> MeanBaseline:
        a = rows.A[np.isfinite(rows.A)]
        if a.size == 0:
            raise ValidationError("no finite amplitude to average")
        self.mean_ = float(a.mean())
        return self

    def predict(self, rows: AmplitudeRows) -> np.ndarray:
        return np.full(len(rows), self.mean_)


class RidgeBaseline:
    """Ridge regression on the standardised raw features [X, U].

    Parameters
    ----------
    alphas : sequence of float
        Penalties tried. With validation rows, the one with the lowest validation MSE
        is kept; without them, the one with the lowest pooled MSE of a group k-fold over
        the training runs (k = min(5, runs); every run is held out once), the same
        information SINDy's λ is chosen from. With fewer than 3 runs, the median.
    """

    def __init__(self, *, alphas: Sequence[float] = (0.1, 1.0, 10.0, 100.0, 1e3, 1e4, 1e5)
                 ) -> None:
        self.alphas = alphas

    @staticmethod
    def _pipe(alpha: float):
        from sklearn.linear_model import Ridge
        from sklearn.pipeline import make_pipeline
        from sklearn.preprocessing import StandardScaler

        return make_pipeline(StandardScaler(), Ridge(alpha=float(alpha)))

    def fit(self, rows: AmplitudeRows, validation: AmplitudeRows | None = None) -> RidgeBaseline:
        from sklearn.linear_model import Ridge
        from sklearn.pipeline import make_pipeline
        from sklearn.preprocessing import StandardScaler

        r = rows.finite()
        z = np.hstack([r.X, r.U])
        scores: dict[float, float] = {}
        # The scaler of each fit depends on its rows only, not on the penalty: it is
        # fitted once per row set and every penalty's Ridge reads the same scaled rows
        # (what the pipeline of each penalty would compute).
        fitted: dict[float, Any] = {}
        if validation is not None and len(validation.finite()):
            v = validation.finite()
            scaler = StandardScaler().fit(z)
            zs, zv = scaler.transform(z), scaler.transform(np.hstack([v.X, v.U]))
            for a in self.alphas:
                m = Ridge(alpha=float(a)).fit(zs, r.A)
                scores[float(a)] = float(np.mean((m.predict(zv) - v.A) ** 2))
                fitted[float(a)] = make_pipeline(scaler, m)
            del zs, zv
        elif len(r.groups) >= 3:
            from sklearn.model_selection import GroupKFold

            folds = list(GroupKFold(n_splits=min(5, len(r.groups))).split(z, r.A, r.group))
            sse = {float(a): 0.0 for a in self.alphas}
            for tr, te in folds:
                scaler = StandardScaler().fit(z[tr])
                zs, zt = scaler.transform(z[tr]), scaler.transform(z[te])
                for a in self.alphas:
                    pred = Ridge(alpha=float(a)).fit(zs, r.A[tr]).predict(zt)
                    sse[float(a)] += float(np.sum((pred - r.A[te]) ** 2))
            scores = {a: v / r.A.size for a, v in sse.items()}
        self.alpha_ = (min(scores, key=scores.__getitem__) if scores
                       else float(np.median(self.alphas)))
        self.model_ = (fitted[self.alpha_] if self.alpha_ in fitted
                       else self._pipe(self.alpha_).fit(z, r.A))
        return self

    def predict(self, rows: AmplitudeRows) -> np.ndarray:
        return self.model_.predict(np.hstack([rows.X, rows.U]))


class GradientBoostingBaseline:
    """Gradient-boosted regression trees on the raw features [X, U].

    A flexible non-linear baseline: if it beats SINDy, the library misses structure
    that is in the data; if SINDy beats it, the trees overfit the training runs.
    Settings are fixed (200 trees of at most 15 leaves, learning rate 0.05, at least 40
    rows per leaf) rather than tuned on the held-out runs.

    Parameters
    ----------
    random_state : int
        Seeds the trees' binning subsample.
    """

    def __init__(self, *, random_state: int = 0) -> None:
        self.random_state = random_state

    def fit(self, rows: AmplitudeRows, validation: AmplitudeRows | None = None
            ) -> GradientBoostingBaseline:
        from sklearn.ensemble import HistGradientBoostingRegressor

        r = rows.finite()
        self.model_ = HistGradientBoostingRegressor(
            max_iter=200, learning_rate=0.05, max_leaf_nodes=15, min_samples_leaf=40,
            early_stopping=False, random_state=self.random_state,
        ).fit(_columns(r), r.A)
        return self

    def predict(self, rows: AmplitudeRows) -> np.ndarray:
        return self.model_.predict(_columns(rows))


def _columns(rows: AmplitudeRows) -> np.ndarray:
    """[X, U] of ``rows`` in column-major order, shape (N, p + q).

    The trees read one feature of every row at a time (the binning, and each split of
    a prediction), so the columns are laid out contiguously; scikit-learn takes the
    array as it is and compares the same numbers (same trees, same predictions).
    Predicting the 130,000 training rows of Table II took 1.9 s from the row-major
    copy of ~100 float64 columns and 0.4 s from this one.
    """
    n_x = rows.X.shape[1]
    z = np.empty((len(rows), n_x + rows.U.shape[1]), order="F")
    z[:, :n_x] = rows.X
    z[:, n_x:] = rows.U
    return z


def split_experiments(
    groups: Sequence[str], fractions: tuple[float, float, float] = (0.6, 0.2, 0.2),
    seed: int = 0,
) -> dict[str, list[str]]:
    """Shuffle experiment ids into train / validation / test lists by ``fractions``."""
    g = list(dict.fromkeys(groups))
    if len(g) < 3:
        raise ValidationError(f"{len(g)} experiment(s); a train/validation/test split needs >= 3")
    f = np.asarray(fractions, dtype=np.float64)
    if f.shape != (3,) or (f <= 0).any() or not np.isclose(f.sum(), 1.0):
        raise ValidationError(f"fractions = {fractions} must be three positive shares summing to 1")
    order = np.random.default_rng(seed).permutation(len(g))
    n_tr = max(1, round(f[0] * len(g)))
    n_va = max(1, round(f[1] * len(g)))
    n_tr = min(n_tr, len(g) - 2)
    ids = [g[i] for i in order]
    return {"train": ids[:n_tr], "validation": ids[n_tr:n_tr + n_va],
            "test": ids[n_tr + n_va:]}


@dataclass(frozen=True, eq=False)
class AmplitudeEvaluation:
    """Model 1 and 2 fitted and scored on one split (or leave-one-run-out folds).

    Attributes
    ----------
    source : str
        ``"testbed"`` or ``"mocap"``.
    kappa : float
        Model 1's κ fitted on the training experiments (the last fold's for LORO).
    table : dict
        ``table[model][split]`` -> :class:`Errors`, model in ``sindy``, ``mean``,
        ``ridge``; split in ``train``, ``validation``, ``test`` (LORO: ``test`` pools
        the held-out runs, ``train`` averages the folds).
    runs : list of dict
        Per held-out run: ``{"run", "sindy", "mean", "ridge"}`` (LORO) or empty.
    model : AmplitudeModel
        The fitted SINDy model (of the last fold for LORO).
    fit_seconds : float
        Wall time of the Model 2 fit(s), s.
    """

    source: str
    kappa: float
    table: dict[str, dict[str, Errors]]
    runs: list[dict[str, Any]]
    model: AmplitudeModel
    model1: StaticCurvatureModel
    fit_seconds: float
    n_rows: dict[str, int] = field(default_factory=dict)
    split: dict[str, list[str]] = field(default_factory=dict)
    #: Held-out rows and predictions per test run: ``{run: (rows, {model: pred})}``.
    predictions: dict[str, tuple[AmplitudeRows, dict[str, np.ndarray]]] = field(
        default_factory=dict, repr=False)
    #: Control feature set of Model 2 and its history (waypoints, spacing in s).
    features: str = "paper"
    history: tuple[int, float] = (5, 0.02)
    #: Bootstrap over the held-out runs (:func:`run_bootstrap`); empty for one split.
    bootstrap: dict[str, Any] = field(default_factory=dict)
    #: Active terms across folds (:func:`term_stability`).
    stability: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The JSON of ``fosplan amplitude --json``."""
        return {
            "source": self.source,
            "kappa": self.kappa,
            "model1": self.model1.to_dict(),
            "test": {m: self.table[m]["test"].to_dict() for m in MODELS},
            "table": {m: {s: e.to_dict() for s, e in self.table[m].items()} for m in MODELS},
            "runs": [{"run": r["run"], **{m: r[m].to_dict() for m in MODELS}}
                     for r in self.runs],
            "sindy": {"threshold": self.model.threshold_,
                      "active_terms": len(self.model.active_terms_),
                      "library_terms": len(self.model.feature_names_),
                      "terms": list(self.model.active_terms_),
                      "optimizer": self.model.optimizer,
                      "fit_seconds": self.fit_seconds},
            "features": {"set": self.features, "waypoints": self.history[0],
                         "step_s": self.history[1]},
            "bootstrap": self.bootstrap,
            "term_stability": self.stability,
            "rows": self.n_rows,
            "paper_table_ii": PAPER_TABLE_II,
        }


def _predict(models: dict[str, Any], rows: AmplitudeRows) -> dict[str, np.ndarray]:
    """Every model's envelope on ``rows``, rad."""
    return {m: (models[m].predict(rows.X, rows.U) if m == "sindy" else models[m].predict(rows))
            for m in MODELS}


def _score(models: dict[str, Any], rows: AmplitudeRows) -> dict[str, Errors]:
    r = rows.finite()
    return {m: Errors.of(p, r.A) for m, p in _predict(models, r).items()}


def _fit_all(train: AmplitudeRows, validation: AmplitudeRows | None,
             model_kwargs: dict[str, Any], seed: int = 0) -> tuple[dict[str, Any], float]:
    kw = {"threshold": None, "random_state": seed, **model_kwargs}
    tr = train.finite()
    t0 = time.perf_counter()
    sindy = AmplitudeModel(**kw)
    if validation is not None:
        v = validation.finite()
        sindy.fit(tr.X, tr.U, tr.A, validation=(v.X, v.U, v.A))
    else:
        sindy.fit(tr.X, tr.U, tr.A, groups=tr.group)
    seconds = time.perf_counter() - t0
    return {"sindy": sindy, "mean": MeanBaseline().fit(tr),
            "ridge": RidgeBaseline().fit(tr, validation),
            "gboost": GradientBoostingBaseline(random_state=seed).fit(tr)}, seconds


def run_bootstrap(per_run: Sequence[dict[str, Any]], *, n_bootstrap: int = N_BOOTSTRAP,
                  seed: int = 0) -> dict[str, Any]:
    """Bootstrap over held-out runs of the pooled MSE of each model and of SINDy's lead.

    Runs are resampled with replacement (a run's rows stay together: frames of one run
    are correlated), and the pooled MSE is recomputed from each run's squared-error
    sum and row count.

    Parameters
    ----------
    per_run : sequence of dict
        ``{"run", model: Errors, ...}`` per held-out run.
    n_bootstrap : int
        Resamples.
    seed : int
        Seeds the resampling.

    Returns
    -------
    dict
        ``mse[model] = [low, high]`` (95 % percentile interval, rad^2);
        ``sindy_minus[baseline] = {"mean", "ci", "p_sindy_better"}``: the difference of
        pooled MSE, SINDy minus the baseline (negative: SINDy better), its interval and
        the share of resamples in which SINDy has the lower MSE; ``n_runs``.
    """
    runs = [r for r in per_run if r["sindy"].n > 0]
    if len(runs) < 2:
        return {"n_runs": len(runs), "n_bootstrap": 0, "mse": {}, "sindy_minus": {}}
    n = np.array([r["sindy"].n for r in runs], dtype=np.float64)
    sse = {m: np.array([r[m].mse * r[m].n for r in runs]) for m in MODELS}
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(runs), size=(int(n_bootstrap), len(runs)))
    nb = n[idx].sum(axis=1)
    mse = {m: sse[m][idx].sum(axis=1) / nb for m in MODELS}
    out: dict[str, Any] = {"n_runs": len(runs), "n_bootstrap": int(n_bootstrap), "mse": {},
                           "sindy_minus": {}}
    for m in MODELS:
        out["mse"][m] = [float(v) for v in np.percentile(mse[m], [2.5, 97.5])]
    for m in MODELS[1:]:
        d = mse["sindy"] - mse[m]
        point = float(sse["sindy"].sum() / n.sum() - sse[m].sum() / n.sum())
        out["sindy_minus"][m] = {"mean": point,
                                 "ci": [float(v) for v in np.percentile(d, [2.5, 97.5])],
                                 "p_sindy_better": float(np.mean(d < 0))}
    return out


def term_stability(term_sets: Sequence[Sequence[str]]) -> dict[str, Any]:
    """How stable the active terms of SINDy are across folds.

    Returns
    -------
    dict
        ``folds``; ``terms``: each term kept in any fold with the share of folds that
        kept it, most frequent first; ``jaccard``: the mean Jaccard index of the
        active sets over pairs of folds (1: every fold keeps the same terms);
        ``active_per_fold``.
    """
    sets = [set(t) for t in term_sets]
    k = len(sets)
    counts: dict[str, int] = {}
    for s in sets:
        for t in s:
            counts[t] = counts.get(t, 0) + 1
    pairs = [(a, b) for i, a in enumerate(sets) for b in sets[i + 1:]]
    jac = [len(a & b) / len(a | b) if a | b else 1.0 for a, b in pairs]
    order = sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))
    return {"folds": k,
            "terms": [[t, c / k] for t, c in order],
            "jaccard": float(np.mean(jac)) if jac else 1.0,
            "active_per_fold": [len(s) for s in sets]}


def evaluate_on_recordings(
    recordings: Sequence[Recording] | Dataset,
    *,
    seed: int = 0,
    fractions: tuple[float, float, float] = (0.6, 0.2, 0.2),
    stride: int = 6,
    model_kwargs: dict[str, Any] | None = None,
    features: str = DEFAULT_FEATURES,
    envelope: str = "hilbert",
) -> AmplitudeEvaluation:
    """Table II on recordings (a testbed campaign): one split by experiment.

    Model 1 is fitted on the quasi-static frames of the training experiments only;
    its θ^s feeds the envelope of every split. SINDy's λ and the ridge penalty are
    chosen on the validation experiments.

    Parameters
    ----------
    recordings : sequence of Recording, or Dataset
        A :class:`~fosplan.data.Dataset` is read one experiment at a time (each is
        rebuilt twice, for Model 1 and for the rows), so only the rows stay in memory.
    """
    from fosplan.data.dataset import Dataset

    if isinstance(recordings, Dataset):
        ds = recordings
        ids = [str(i) for i in ds.experiments["experiment_id"]]

        def load(which: Sequence[str]) -> Iterator[Recording]:
            return (ds.recording(i) for i in which)
    else:
        recs = list(recordings)
        ids = [r.experiment_id or f"#{i}" for i, r in enumerate(recs)]
        by_id = dict(zip(ids, recs, strict=False))

        def load(which: Sequence[str]) -> Iterator[Recording]:
            return (by_id[i] for i in which)
    if len(set(ids)) != len(ids):
        raise ValidationError("experiment ids are not unique; the split needs one id per recording")
    split = split_experiments(ids, fractions, seed)
    n_wp, step_s = default_history(features)
    model1 = static_samples(load(split["train"])).fit(random_state=seed)
    rows = {s: amplitude_rows(load(split[s]), model1, stride=stride, n=n_wp, step_s=step_s,
                              features=features, envelope=envelope)
            for s in ("train", "validation", "test")}
    # the rows where the envelope is defined, selected once per split
    rows = {s: r.finite() for s, r in rows.items()}
    models, seconds = _fit_all(rows["train"], rows["validation"],
                               {**MODEL2_SETTINGS[features], **(model_kwargs or {}),
                                "features": features}, seed)
    # one prediction of the test rows, split by run below (tree ensembles cost per call)
    test = rows["test"]
    test_preds = _predict(models, test)
    scores = {s: _score(models, rows[s]) for s in ("train", "validation")}
    scores["test"] = {m: Errors.of(p, test.A) for m, p in test_preds.items()}
    table = {m: {s: scores[s][m] for s in rows} for m in MODELS}
    predictions = {}
    per_run = []
    run_ids, run_of_row = np.unique(test.group, return_inverse=True)
    run_index = {str(g): i for i, g in enumerate(run_ids)}
    for gid in split["test"]:
        sel = run_of_row == run_index.get(gid, -1)
        r = test.select(sel)
        preds = {m: p[sel] for m, p in test_preds.items()}
        predictions[gid] = (r, preds)
        per_run.append({"run": gid, **{m: Errors.of(p, r.A) for m, p in preds.items()}})
    return AmplitudeEvaluation("testbed", model1.kappa_, table, [], models["sindy"], model1,
                               seconds, {s: len(rows[s]) for s in rows}, split,
                               predictions, features, (n_wp, step_s),
                               run_bootstrap(per_run, seed=seed),
                               term_stability([models["sindy"].active_terms_]))


# ------------------------------------------------------------------------- MoCap runs


@dataclass(frozen=True, eq=False)
class PreparedRun:
    """A MoCap run reduced to what Models 1 and 2 need (computed once per run)."""

    name: str
    t: np.ndarray
    theta: np.ndarray        # (T, 4) rad, NaN where not valid
    tilt: np.ndarray         # (T, 4) rad
    theta0: np.ndarray       # (4,) rad
    tcp: TcpMotion
    mass_kg: float
    l_j: np.ndarray          # (4,) m
    quasi_static: np.ndarray  # (T,) bool
    fs_hz: float
    gravity: np.ndarray = field(default_factory=lambda: np.array([0.0, -GRAVITY_M_S2, 0.0]))

    def static_samples(self) -> StaticSamples:
        """Model 1's samples of this run (:func:`~fosplan.models.training.quasi_static_samples`)."""
        return quasi_static_samples(self.t, self.theta, self.tilt, self.quasi_static,
                                    self.theta0, group=self.name)

    def rows(self, model1: StaticCurvatureModel, stride: int = 6,
             features: str = "paper", envelope: str = "hilbert") -> AmplitudeRows:
        """Model 2 rows of this run with the default history of ``features``."""
        n_wp, step_s = default_history(features)
        return amplitude_rows_from_arrays(
            self.t, self.theta, self.tcp, self.tilt, self.theta0, self.mass_kg, self.l_j,
            model1, group=self.name, stride=stride, fs_hz=self.fs_hz, n=n_wp,
            step_s=step_s, features=features, gravity=self.gravity, envelope=envelope)


def prepare_mocap_run(run: MocapRun | str | Path, layout: MocapLayout | None = None,
                      *, n_initial: int = THETA0_FRAMES) -> PreparedRun:
    """Curvature from the markers, tool motion, mass (metadata) and edge reach of a run.

    Tool motion comes from the recording's rigid-body pose, velocity and acceleration
    in the MoCap frame (y up; gravity along -``layout.world_up``); X uses the metadata
    mass and, for l_j, the distance from the grasp centre to the envelope rim measured
    from the markers (:func:`~fosplan.perception.edge_reach`).
    """
    run = run if isinstance(run, MocapRun) else read_mocap_run(run)
    layout = layout or MocapLayout()
    series = mocap_curvature_series(run, layout)
    theta = np.where(series.ok, series.theta, np.nan)
    theta0, _ = series.initial(n_initial)
    vel = np.asarray(run.tool_vel)
    acc = np.asarray(run.tool_acc)
    tcp = TcpMotion(position=np.asarray(run.tool_pos), rotation=run.tool_rotation().as_matrix(),
                    linear_velocity=vel[:, :3], angular_velocity=vel[:, 3:],
                    linear_acceleration=acc[:, :3], angular_acceleration=acc[:, 3:])
    up = np.asarray(layout.world_up, dtype=np.float64)
    return PreparedRun(run.name, np.asarray(run.t), theta, np.asarray(series.tilt), theta0,
                       tcp, run.mass_kg, edge_reach(run, layout), quasi_static_mask(run),
                       run.frame_rate_hz, -GRAVITY_M_S2 * up / np.linalg.norm(up))


def _fit_model1(runs: Sequence[PreparedRun], seed: int) -> StaticCurvatureModel:
    pooled = StaticSamples.concat(r.static_samples() for r in runs)
    th0, tilt, theta, groups = pooled.theta0, pooled.tilt, pooled.theta, pooled.groups
    if th0.size < 2 or not np.any(np.abs(tilt) > 1e-3):
        raise ValidationError(
            f"the training runs ({', '.join(r.name for r in runs)}) hold no quasi-static frame "
            "with the tool tilted (> 1e-3 rad): Model 1's κ cannot be fitted; include a run "
            "that tilts the package slowly")
    grouped = np.unique(groups).size >= 2
    return StaticCurvatureModel(random_state=seed).fit(th0, tilt, theta,
                                                       groups=groups if grouped else None)


def evaluate_on_mocap(
    train: Sequence[PreparedRun],
    test: Sequence[PreparedRun] | None = None,
    *,
    seed: int = 0,
    stride: int = 6,
    model_kwargs: dict[str, Any] | None = None,
    features: str = DEFAULT_FEATURES,
    envelope: str = "hilbert",
    progress: Callable[[int, int], None] = lambda done, total: None,
) -> AmplitudeEvaluation:
    """Models 1 and 2 on MoCap runs: fit on ``train``, score on ``test``.

    Without ``test``, leave-one-run-out over ``train``: each run is held out in turn,
    Models 1 and 2 and the baselines are fitted on the others (SINDy's λ on a group
    split of the training runs), and the held-out errors are pooled. The result
    carries a bootstrap interval over the held-out runs (:func:`run_bootstrap`) and the
    stability of SINDy's active terms across folds (:func:`term_stability`).

    Parameters
    ----------
    train, test : sequence of PreparedRun
        Runs to fit on, and to score on (None: leave-one-run-out over ``train``).
    seed : int
        Seeds SINDy's subsampling and split, the trees and the bootstrap.
    stride : int
        Keep every ``stride``-th frame.
    model_kwargs : dict, optional
        Extra :class:`AmplitudeModel` parameters.
    features : {"paper", "inertial"}
        Control feature set of Model 2, with its default history and the SINDy
        settings of :data:`MODEL2_SETTINGS`.
    envelope : {"hilbert", "peaks"}
        Envelope estimator of the target A.
    progress : callable
        Called with (folds done, folds).
    """
    train = list(train)
    folds: list[tuple[list[PreparedRun], list[PreparedRun]]]
    if test is None:
        if len(train) < 3:
            raise ValidationError(f"{len(train)} run(s); leave-one-run-out needs >= 3")
        folds = [([r for r in train if r is not held], [held]) for held in train]
    else:
        if not train or not list(test):
            raise ValidationError("both the training and the test runs must be non-empty")
        folds = [(train, list(test))]
    runs: list[dict[str, Any]] = []
    pooled: dict[str, list[np.ndarray]] = {m: [] for m in MODELS}
    pooled_a: list[np.ndarray] = []
    train_err: dict[str, list[Errors]] = {m: [] for m in MODELS}
    seconds = 0.0
    model1: StaticCurvatureModel | None = None
    models: dict[str, Any] = {}
    predictions: dict[str, tuple[AmplitudeRows, dict[str, np.ndarray]]] = {}
    term_sets: list[list[str]] = []
    kwargs = {**MODEL2_SETTINGS[features], **(model_kwargs or {}), "features": features}
    for k, (tr, te) in enumerate(folds):
        model1 = _fit_model1(tr, seed)
        rows_tr = AmplitudeRows.concat(r.rows(model1, stride, features, envelope) for r in tr)
        models, s = _fit_all(rows_tr, None, kwargs, seed)
        seconds += s
        term_sets.append(list(models["sindy"].active_terms_))
        for m, e in _score(models, rows_tr).items():
            train_err[m].append(e)
        for run in te:
            rows = run.rows(model1, stride, features, envelope).finite()
            entry: dict[str, Any] = {"run": run.name}
            preds = _predict(models, rows)
            for m in MODELS:
                entry[m] = Errors.of(preds[m], rows.A)
                pooled[m].append(preds[m])
            pooled_a.append(rows.A)
            runs.append(entry)
            predictions[run.name] = (rows, preds)
        progress(k + 1, len(folds))
        logger.info("fold %d/%d: test %s", k + 1, len(folds), ", ".join(r.name for r in te))
    a_all = np.concatenate(pooled_a)
    table = {m: {"train": Errors(float(np.mean([e.mse for e in train_err[m]])),
                                 float(np.mean([e.mae for e in train_err[m]])),
                                 int(np.mean([e.n for e in train_err[m]]))),
                 "test": Errors.of(np.concatenate(pooled[m]), a_all)} for m in MODELS}
    return AmplitudeEvaluation("mocap", model1.kappa_, table, runs, models["sindy"], model1,
                               seconds, {"test": int(np.isfinite(a_all).sum())},
                               predictions=predictions, features=features,
                               history=default_history(features),
                               bootstrap=run_bootstrap(runs, seed=seed),
                               stability=term_stability(term_sets))


