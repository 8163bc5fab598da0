"""The batched surface fit against its frame-by-frame reference, and on exact surfaces.

:meth:`SurfaceFitEstimator._estimate_frames` fits many frames at once on padded
stacks; :meth:`SurfaceFitEstimator._estimate_frames_one_by_one` (one
:meth:`SurfaceFitEstimator._fit` per frame) is the reference it must reproduce: the
same statuses and counts, θ and its standard error to round-off, whatever the other
frames of the batch are.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pytest

from fosplan.perception import EdgeStatus, GraspFrame, StripGeometry
from fosplan.perception import surface as surface_module
from fosplan.perception.base import LocalCloud
from fosplan.perception.results import CurvatureEstimate
from fosplan.perception.surface import SurfaceFitEstimator

D_C, D_F = 0.02, 0.15
STRIPS = StripGeometry(d_c=D_C, d_f=np.array([0.15, 0.12, 0.14, 0.13]))
GRASP = GraspFrame(center=np.zeros(3))
TOL = 1e-12  # rad: round-off of a different summation order
S = EdgeStatus


def _quadratic(xy: np.ndarray, c: np.ndarray) -> np.ndarray:
    x, y = xy[:, 0], xy[:, 1]
    return np.c_[np.ones_like(x), x, y, x * x, x * y, y * y] @ c


def _random_frames(rng: np.random.Generator, n_frames: int) -> list[np.ndarray]:
    """Noisy quadratic surfaces with outliers, from 0 to 60 points a frame."""
    frames = []
    for _ in range(n_frames):
        n = int(rng.integers(0, 61))
        xy = rng.uniform(-D_F, D_F, (n, 2))
        c = rng.normal(0, [0.005, 0.2, 0.2, 2.0, 2.0, 2.0])
        h = _quadratic(xy, c) + rng.normal(0, 1e-3, n)
        bad = rng.random(n) < 0.1
        h[bad] += rng.choice([-0.02, 0.02], int(bad.sum()))
        frames.append(np.c_[xy, h])
    return frames


def _degenerate_frames(rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Frames that exercise every status but OK, and the exact-fit stop."""
    line = np.linspace(0.03, 0.15, 20)
    spread = rng.uniform(-D_F, D_F, (40, 2))
    c = np.array([0.0, -0.1, 0.05, -1.5, 0.4, -0.8])
    three_sectors = spread[~((spread[:, 1] < -np.abs(spread[:, 0])) & (spread[:, 1] < -D_C))]
    near_cup = np.r_[spread[~(spread[:, 1] > np.abs(spread[:, 0]))],
                     [[0.0, 0.03], [0.005, 0.04], [-0.004, 0.045]]]
    return {
        # all on the x axis: y, xy and y^2 vanish, the normal matrix is singular
        "collinear": np.c_[line, 0 * line, -0.1 * line],
        # singular as well, with one point on -x: edge 3 has too few points for an angle
        "collinear_one_behind": np.c_[np.r_[line, -0.1], np.zeros(21), np.zeros(21)],
        "too_few": np.c_[spread[:5], np.zeros(5)],
        "empty": np.zeros((0, 3)),
        "inside_cup": np.c_[rng.uniform(-0.01, 0.01, (30, 2)), np.zeros(30)],
        "right_half_only": np.c_[spread, np.zeros(len(spread))][spread[:, 0] > 0.03],
        # edge 4 (-y) keeps a single point: fewer than min_edge_points
        "one_in_sector": np.r_[np.c_[three_sectors, _quadratic(three_sectors, c)],
                               [[0.0, -0.1, -0.01]]],
        # every point of edge 2 (+y) near the cup: the sector does not reach d_f
        "short_sector": np.c_[near_cup, _quadratic(near_cup, c)],
        # noise-free quadratic: residual scale 0, the first least-squares fit stands
        "exact": np.c_[spread, _quadratic(spread, c)],
    }


def _local(clouds: Sequence[np.ndarray]) -> list[LocalCloud]:
    return [LocalCloud(f"clouds[{i}]", np.asarray(p, float), 0) for i, p in enumerate(clouds)]


def assert_same(got: Sequence[CurvatureEstimate], ref: Sequence[CurvatureEstimate]) -> None:
    assert len(got) == len(ref)
    for i, (g, r) in enumerate(zip(got, ref, strict=True)):
        assert g.status == r.status, f"frame {i}"
        assert [(e.n_points, e.n_candidates) for e in g.edges] == [
            (e.n_points, e.n_candidates) for e in r.edges], f"frame {i}"
        assert g.n_dropped == r.n_dropped
        np.testing.assert_allclose(g.theta, r.theta, rtol=0, atol=TOL, err_msg=f"frame {i}")
        np.testing.assert_allclose(g.stderr, r.stderr, rtol=0, atol=TOL, err_msg=f"frame {i}")


def test_degenerate_frames_get_their_status() -> None:
    frames = _degenerate_frames(np.random.default_rng(1))
    est = SurfaceFitEstimator()
    got = dict(zip(frames, est._estimate_frames(_local(list(frames.values())), STRIPS),
                   strict=True))
    assert got["collinear"].status == (S.FIT_FAILED, S.EMPTY_STRIP, S.EMPTY_STRIP, S.EMPTY_STRIP)
    assert got["collinear_one_behind"].status == (
        S.FIT_FAILED, S.EMPTY_STRIP, S.TOO_FEW_POINTS, S.EMPTY_STRIP)
    assert set(got["too_few"].status) <= {S.TOO_FEW_POINTS, S.EMPTY_STRIP}
    assert S.TOO_FEW_POINTS in got["too_few"].status
    assert got["empty"].status == (S.EMPTY_STRIP,) * 4
    assert got["inside_cup"].status == (S.EMPTY_STRIP,) * 4
    assert got["right_half_only"].status[2] is S.EMPTY_STRIP
    assert got["right_half_only"].status[0] is S.OK
    assert got["one_in_sector"].status == (S.OK, S.OK, S.OK, S.TOO_FEW_POINTS)
    assert got["one_in_sector"].edges[3].n_candidates == 1
    assert got["short_sector"].status[1] is S.DEGENERATE
    assert got["exact"].all_ok


@pytest.mark.parametrize("params", [
    {},
    {"n_iter": 1},  # the covariance takes the weights updated after the only solve
    {"n_iter": 2, "epsilon": 1.1},
    {"n_iter": 50},  # every frame converges
    {"min_points": 12, "min_edge_points": 4, "min_reach_fraction": 0.8},
    {"n_iter": 0},  # no solve at all: every fit fails
])
def test_batched_frames_equal_the_frame_by_frame_reference(params: dict) -> None:
    rng = np.random.default_rng(7)
    clouds = _random_frames(rng, 300)
    degenerate = list(_degenerate_frames(rng).values())
    for k, d in enumerate(degenerate):  # spread over the batch, among the random frames
        clouds.insert(37 * k, d)
    est = SurfaceFitEstimator(**params)
    got = est._estimate_frames(_local(clouds), STRIPS)
    assert_same(got, est._estimate_frames_one_by_one(_local(clouds), STRIPS))
    n_ok = sum(int(e.ok.sum()) for e in got)
    assert (n_ok == 0) if params.get("n_iter") == 0 else (n_ok > 500)


def test_a_frame_does_not_depend_on_the_rest_of_its_batch() -> None:
    rng = np.random.default_rng(11)
    clouds = _random_frames(rng, 60)
    alone = [SurfaceFitEstimator()._estimate_frames(_local([c]), STRIPS)[0] for c in clouds]
    # a singular frame and a large one in the same batch change nothing for the others
    big = np.c_[rng.uniform(-D_F, D_F, (500, 2)), rng.normal(0, 1e-3, 500)]
    mixed = [*clouds[:30], _degenerate_frames(rng)["collinear"], big, *clouds[30:]]
    got = SurfaceFitEstimator()._estimate_frames(_local(mixed), STRIPS)
    assert got[30].status[0] is S.FIT_FAILED and got[31].all_ok
    assert_same(got[:30] + got[32:], alone)


def test_batches_split_by_frames_and_padded_points(monkeypatch: pytest.MonkeyPatch) -> None:
    batches = list(surface_module._batches([5, 5, 30, 1, 1, 1, 0, 2], 3, 40))
    assert batches == [(0, 2), (2, 3), (3, 6), (6, 8)]
    assert list(surface_module._batches([100], 3, 40)) == [(0, 1)]  # too large: alone
    assert list(surface_module._batches([], 3, 40)) == []
    rng = np.random.default_rng(5)
    clouds = _random_frames(rng, 120)
    est = SurfaceFitEstimator()
    whole = est._estimate_frames(_local(clouds), STRIPS)
    monkeypatch.setattr(surface_module, "FIT_BATCH_FRAMES", 7)
    monkeypatch.setattr(surface_module, "FIT_BATCH_POINTS", 150)
    assert_same(est._estimate_frames(_local(clouds), STRIPS), whole)


@pytest.mark.parametrize("n", [7, 8, 9, 24, 25])
def test_masked_median_is_numpy_median(n: int) -> None:
    rng = np.random.default_rng(n)
    v = rng.normal(size=(5, 30))
    mask = np.zeros((5, 30), dtype=bool)
    for row in range(5):
        mask[row, rng.choice(30, n - row % 2, replace=False)] = True
    got = surface_module._masked_median(v, mask)
    assert got.tolist() == [float(np.median(v[i][mask[i]])) for i in range(5)]


def test_fit_many_equals_fit_per_frame() -> None:
    rng = np.random.default_rng(3)
    clouds = [c for c in _random_frames(rng, 80) if len(c) >= 8]
    clouds.append(_degenerate_frames(rng)["collinear"])
    n_max = max(len(c) for c in clouds)
    pts = np.zeros((len(clouds), n_max, 3))
    mask = np.zeros((len(clouds), n_max), dtype=bool)
    for i, c in enumerate(clouds):
        pts[i, : len(c)], mask[i, : len(c)] = c, True
    mask[:, 3] = False  # a hole inside the frames: that row is not used
    est = SurfaceFitEstimator()
    coef, cov, ok = est._fit_many(pts[..., :2], pts[..., 2], mask)
    assert ok.tolist() == [True] * (len(clouds) - 1) + [False]
    assert np.isnan(coef[-1]).all() and np.isnan(cov[-1]).all()
    for i in range(len(clouds) - 1):
        ref = est._fit(pts[i, mask[i], :2], pts[i, mask[i], 2])
        assert ref is not None
        scale = np.abs(ref[0]).max()
        np.testing.assert_allclose(coef[i], ref[0], rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(cov[i], ref[1], rtol=0, atol=1e-10 * np.abs(ref[1]).max())


@pytest.mark.parametrize("yaw", [0.0, 0.4])
def test_exact_quadratic_surfaces_come_back_to_round_off(yaw: float) -> None:
    # h = c . [1, x, y, x^2, xy, y^2]: along v_j the profile is a_j w^2 + b_j w + c_0
    # with a_j = c_3 v_x^2 + c_4 v_x v_y + c_5 v_y^2 and b_j = c_1 v_x + c_2 v_y, and the
    # least-squares line over [d_c, d_f] has slope b_j + a_j (d_c + d_f).
    rng = np.random.default_rng(9)
    d_f = np.array([0.15, 0.12, 0.14, 0.13])
    strips = StripGeometry(d_c=D_C, d_f=d_f, yaw_rad=yaw)
    coefs = rng.normal(0, [0.005, 0.2, 0.2, 2.0, 2.0, 2.0], (12, 6))
    clouds = []
    for i, c in enumerate(coefs):
        xy = rng.uniform(-D_F, D_F, (20 + 3 * i, 2))
        clouds.append(np.c_[xy, _quadratic(xy, c)])
    est = SurfaceFitEstimator(min_reach_fraction=0.0)
    got = est.estimate_many(clouds, GRASP, strips)
    for c, e in zip(coefs, got, strict=True):
        assert e.all_ok
        expected = []
        for j in range(4):
            vx, vy = math.cos(yaw + j * math.pi / 2), math.sin(yaw + j * math.pi / 2)
            a = c[3] * vx * vx + c[4] * vx * vy + c[5] * vy * vy
            b = c[1] * vx + c[2] * vy
            expected.append(math.atan(-(b + a * (D_C + d_f[j]))))
        np.testing.assert_allclose(e.theta, expected, rtol=0, atol=1e-11)
        np.testing.assert_allclose(e.stderr, 0.0, atol=1e-11)  # no residual left
    # the coefficients themselves
    n_max = max(len(c) for c in clouds)
    pts = np.zeros((len(clouds), n_max, 3))
    mask = np.zeros((len(clouds), n_max), dtype=bool)
    for i, c in enumerate(clouds):
        pts[i, : len(c)], mask[i, : len(c)] = c, True
    coef, _, ok = est._fit_many(pts[..., :2], pts[..., 2], mask)
    assert ok.all()
    np.testing.assert_allclose(coef, coefs, rtol=0, atol=1e-11)
