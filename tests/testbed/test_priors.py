"""Cell priors ("paper", "stress"), the sheet span of Eq. W5, the held demand of the drop
rule and the run's true margin."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

import fosplan.testbed as testbed
from fosplan.core import DEFAULT_EDGE_DIRECTIONS, GripperSpec, PackageSpec, Trajectory
from fosplan.errors import ValidationError
from fosplan.robot import Robot
from fosplan.testbed import (
    CELL_PRIORS,
    DEFAULT_CELL_PRIOR,
    CellPrior,
    Execution,
    HiddenParameters,
    PackagePrior,
    SuctionModel,
    VirtualCell,
    cell_prior,
)
from fosplan.testbed import priors as priors_module
from fosplan.testbed.interface import SHEET_SPANS

DIRS = np.asarray(DEFAULT_EDGE_DIRECTIONS)
#: MoCap frame step of the cell, s: the step of RunTruth's demand series.
FRAME_DT = 1 / 240
#: Tightness grid of the noise-free batch: from loose (drops at full speed) to tight
#: (holds); the ``boundary`` fixture refines it to the drop boundary of P8.
TAU_GRID = np.round(np.arange(0.30, 0.70, 0.03), 2)
GRID_PACKAGES = ("P19", "P8", "P9")


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def stress_cell(robot: Robot) -> VirtualCell:
    return VirtualCell(robot, prior="stress")


@pytest.fixture(scope="module")
def exact_cell(robot: Robot) -> VirtualCell:
    """The paper cell without run-to-run or cup-to-cup vacuum variation."""
    return VirtualCell(robot, suction=SuctionModel(run_sd=0.0, cup_sd=0.0))


@pytest.fixture(scope="module")
def still(robot: Robot) -> Trajectory:
    """The start pose with the wrist (joint 6) tilted by 45 deg more, held for 0.1 s."""
    q = np.deg2rad([0.0, 30.0, 0.0, -90.0, 0.0, 60.0 + 45.0, 0.0])
    return Trajectory(np.array([0.0, 0.1]), np.stack([q, q]), np.zeros((2, 7)),
                      np.zeros((2, 7)))


def hidden(cell: VirtualCell, spec: PackageSpec, tau: float) -> HiddenParameters:
    """Hidden parameters of ``spec`` with a uniform tightness and the cell's material."""
    return HiddenParameters(tightness=np.full(4, tau), **cell.prior.material(spec))


@pytest.fixture(scope="module")
def grid_pickups(cell: VirtualCell, specs: dict[str, PackageSpec]) -> list:
    return [cell.pickup(specs[name], i, hidden=hidden(cell, specs[name], float(tau)))
            for i, (name, tau) in enumerate((n, t) for n in GRID_PACKAGES for t in TAU_GRID)]


@pytest.fixture(scope="module")
def exact_batch(exact_cell: VirtualCell, grid_pickups: list, move) -> list[Execution]:
    return exact_cell.run_batch(grid_pickups, move("reach_wrist"), 3)


def bisect_tightness(margin, lo: float, hi: float, tol: float) -> tuple[float, float]:
    """Tightness bracket ``(lo, hi)`` of the drop boundary, ``hi - lo <= tol``.

    ``margin(tau)`` must rise with tau, with ``margin(lo) < 1 <= margin(hi)``.
    """
    assert margin(lo) < 1 <= margin(hi), f"no drop boundary in [{lo}, {hi}]"
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if margin(mid) < 1 else (lo, mid)
    return lo, hi


@pytest.fixture(scope="module")
def boundary(exact_cell: VirtualCell, specs: dict[str, PackageSpec], exact_batch: list,
             move) -> list[Execution]:
    """P8 on reach_wrist just below and just above its drop boundary (noise-free cell).

    The boundary is bracketed by the grid points around margin 1 and refined by bisection
    to 5e-4 in tightness (the margin rises by about 4 per unit of tightness there, so the
    two runs lie within about 0.2 % of margin 1).
    """
    spec, traj = specs["P8"], move("reach_wrist")
    p = GRID_PACKAGES.index("P8")
    margin = [e.truth.margin for e in exact_batch[p * len(TAU_GRID) : (p + 1) * len(TAU_GRID)]]
    k = int(np.argmax(np.array(margin) >= 1))
    assert margin[k] >= 1 and k > 0, "the grid does not bracket P8's drop boundary"

    def run(tau: float) -> Execution:
        return exact_cell.run(exact_cell.pickup(spec, 0, hidden=hidden(exact_cell, spec, tau)),
                              traj, 3)

    lo, hi = bisect_tightness(lambda tau: run(tau).truth.margin, float(TAU_GRID[k - 1]),
                              float(TAU_GRID[k]), 5e-4)
    return [run(lo), run(hi)]


# --------------------------------------------------------------------------- the priors


def suction_fields(model: SuctionModel) -> dict:
    """The scalar settings of a suction model (all its fields but the gripper)."""
    return {f.name: getattr(model, f.name) for f in dataclasses.fields(model)
            if f.name != "gripper"}


def test_the_two_worlds_are_registered_and_reexported() -> None:
    assert set(CELL_PRIORS) == {"paper", "stress"} and DEFAULT_CELL_PRIOR == "paper"
    assert testbed.CellPrior is priors_module.CellPrior
    assert testbed.cell_prior is priors_module.cell_prior
    for name, world in CELL_PRIORS.items():
        assert isinstance(world, CellPrior) and world.name == name
        assert cell_prior(name) is world and cell_prior(world) is world
    paper, stress = CELL_PRIORS["paper"], CELL_PRIORS["stress"]
    assert paper.package == PackagePrior()
    assert paper.package.tightness_concentration == 110 and paper.package.damping_median == 0.15
    assert paper.suction["sheet_span"] == "restrained"
    # the paper world's suction model is the default one
    assert suction_fields(paper.suction_model()) == suction_fields(SuctionModel())
    # the testbed's earlier assumptions, exactly: a free sheet span, k_t = 0.03 N·m/rad
    assert stress.package == PackagePrior(tightness_concentration=40.0, damping_median=0.3)
    assert stress.suction["sheet_span"] == "free"
    assert suction_fields(stress.suction_model()) == suction_fields(
        SuctionModel(sheet_span="free", cup_tilt_stiffness_nm_rad=0.03))
    with pytest.raises(dataclasses.FrozenInstanceError):
        paper.name = "other"  # type: ignore[misc]


def test_an_unknown_prior_name_lists_the_valid_ones() -> None:
    for bad in ("Paper", "harsh", ""):
        with pytest.raises(ValidationError, match="valid: paper, stress"):
            cell_prior(bad)
    with pytest.raises(ValidationError, match="not a cell prior"):
        cell_prior(3)  # type: ignore[arg-type]


def test_suction_model_and_json_form_of_a_prior() -> None:
    stress = CELL_PRIORS["stress"]
    m = stress.suction_model()
    assert isinstance(m, SuctionModel) and m.sheet_span == "free"
    np.testing.assert_array_equal(m.gripper.cup_positions_m,
                                  GripperSpec.paper_cell().cup_positions_m)
    assert m.run_sd == SuctionModel().run_sd          # only the named fields change
    g = GripperSpec(np.array([[-0.03, 0.0, 0.0], [0.03, 0.0, 0.0]]), 0.012, 40.0)
    assert stress.suction_model(g).gripper is g
    d = stress.to_dict()
    assert json.loads(json.dumps(d)) == d
    assert d["name"] == "stress" and d["description"] == stress.description
    assert d["tightness_concentration"] == 40.0 and d["damping_median"] == 0.3
    assert d["tightness_mean"] == 0.65 and d["tightness_edge_sd"] == 0.03
    assert d["sheet_span"] == "free"
    assert CELL_PRIORS["paper"].to_dict()["sheet_span"] == "restrained"


def test_the_worlds_share_envelopes_and_differ_in_damping(specs: dict[str, PackageSpec]) -> None:
    paper, stress = (CELL_PRIORS[n].package.material(specs["P19"]) for n in ("paper", "stress"))
    # same material seed, so the same normal draws: only the damping median scales
    assert stress["bending_rigidity_nm"] == paper["bending_rigidity_nm"]
    assert stress["seal_quality"] == paper["seal_quality"]
    assert stress["damping_ratio"] == pytest.approx(2.0 * paper["damping_ratio"], rel=1e-12)


# --------------------------------------------------------------------------- the cell


def test_cell_takes_a_prior_by_name_object_or_package_prior(robot: Robot,
                                                            cell: VirtualCell) -> None:
    assert cell.prior_name == "paper" and cell.prior == PackagePrior()
    assert cell.suction.sheet_span == "restrained"
    stress = VirtualCell(robot, prior="stress")
    assert stress.prior_name == "stress"
    assert stress.prior.tightness_concentration == 40 and stress.prior.damping_median == 0.3
    assert stress.suction.sheet_span == "free"
    by_object = VirtualCell(robot, prior=CELL_PRIORS["stress"])
    assert by_object.prior_name == "stress" and by_object.suction.sheet_span == "free"
    # a package prior alone: custom, with the default suction model
    custom = VirtualCell(robot, prior=PackagePrior(tightness_concentration=20.0))
    assert custom.prior_name == "custom" and custom.prior.tightness_concentration == 20.0
    assert custom.suction.sheet_span == "restrained"
    # an explicit suction model overrides the world's and makes the cell custom
    mixed = VirtualCell(robot, prior="stress", suction=SuctionModel(sheet_span="restrained"))
    assert mixed.prior_name == "custom" and mixed.suction.sheet_span == "restrained"
    assert mixed.prior.tightness_concentration == 40.0      # the package prior is kept
    assert VirtualCell(robot, suction=SuctionModel()).prior_name == "custom"
    with pytest.raises(ValidationError, match="valid: paper, stress"):
        VirtualCell(robot, prior="loose")
    for bad in (3, {"tightness_concentration": 40.0}):
        with pytest.raises(ValidationError, match="prior must be"):
            VirtualCell(robot, prior=bad)  # type: ignore[arg-type]


def test_recordings_carry_the_prior_name(cell: VirtualCell, stress_cell: VirtualCell,
                                         exact_cell: VirtualCell, specs: dict[str, PackageSpec],
                                         still: Trajectory) -> None:
    for c, name in ((cell, "paper"), (stress_cell, "stress"), (exact_cell, "custom")):
        rec = c.execute(c.pickup(specs["P8"], 0), still, 0)
        assert rec.metadata["prior"] == name


def test_packing_spread_follows_the_beta_concentration(
        cell: VirtualCell, stress_cell: VirtualCell, specs: dict[str, PackageSpec]) -> None:
    m, edge_sd = 0.65, 0.03
    spreads = {}
    for c, conc in ((cell, 110.0), (stress_cell, 40.0)):
        g = np.random.default_rng(2024)
        tau = np.array([c.pickup(specs["P19"], g).instance.hidden.tightness.mean()
                        for _ in range(300)])
        beta_sd = math.sqrt(m * (1 - m) / (conc + 1))        # 0.0453 (paper), 0.0745 (stress)
        # the mean of the 4 edges adds the edge jitter sd / 2 = 0.015 in quadrature
        # (clipping at 0 and 0.95 is > 4 sd away and negligible)
        want = math.hypot(beta_sd, edge_sd / 2)
        # the sd of 300 draws has a relative sampling error 1/sqrt(2 x 299) = 4.1 %:
        # 12 % is 3 of them (and 0.0477 x 1.12 < 0.0760 x 0.88: the two worlds are told apart)
        assert tau.std(ddof=1) == pytest.approx(want, rel=0.12)
        assert tau.mean() == pytest.approx(m, abs=0.015)   # 3.5 standard errors of the mean
        spreads[conc] = tau.std(ddof=1)
    assert spreads[40.0] > 1.3 * spreads[110.0]              # expected ratio 1.59


# --------------------------------------------------------------------------- Eq. W5


def sheet_stiffness(span: str, db: np.ndarray, s: float, n_next: np.ndarray,
                    k_t: float) -> np.ndarray:
    """K_s of Eq. W5: a (4 - 4 a / (4 a + n' k_t)) restrained, a free, a = D b / s."""
    a = db / s
    return a * (4 - 4 * a / (4 * a + n_next * k_t)) if span == "restrained" else a


def test_lip_share_matches_its_closed_form() -> None:
    cups = GripperSpec.paper_cell().cup_positions_m
    # rows of the paper cell: +x and -x edges meet 2 cups, +y and -y edges 3 cups; the next
    # row inward is 0.04 m away in both directions and has as many cups as the outer row
    rows = SuctionModel().outer_rows(DIRS)
    n_row = rows.sum(axis=1)
    assert n_row.tolist() == [2, 3, 2, 3]
    n_next = []
    for v in DIRS:
        proj = np.round(cups @ v, 9)
        levels = np.unique(proj)
        assert levels[-1] - levels[-2] == pytest.approx(0.04)
        n_next.append(int((proj == levels[-2]).sum()))
    n_next = np.array(n_next)
    assert n_next.tolist() == [2, 3, 2, 3]
    s = 0.04
    # two experiments: D b = 0.01 N·m^2 on every edge, and unequal values; the default
    # cup tilt stiffness and two others
    db = np.array([[0.01] * 4, [0.004, 0.02, 0.008, 0.001]])
    for k_t in (SuctionModel().cup_tilt_stiffness_nm_rad, 0.03, 0.1):
        for span in ("restrained", "free"):
            model = SuctionModel(sheet_span=span, cup_tilt_stiffness_nm_rad=k_t)
            chi = model.lip_share(np.stack([DIRS, DIRS]), db)
            assert chi.shape == (2, 4)
            want = n_row * k_t / (n_row * k_t + sheet_stiffness(span, db, s, n_next, k_t))
            np.testing.assert_allclose(chi, want, rtol=1e-12)
    # by hand for D b = 0.01 (a = 0.25) and k_t = 0.03: restrained,
    # K_s = 0.25 (4 - 1 / (1 + n' 0.03)): 0.81 / 1.06 on the x edges (n = n' = 2),
    # 0.84 / 1.09 on the y edges (n = n' = 3)
    chi_r = SuctionModel(cup_tilt_stiffness_nm_rad=0.03).lip_share(DIRS[None], db[:1])[0]
    np.testing.assert_allclose(chi_r, [0.06 / (0.06 + 0.81 / 1.06),
                                       0.09 / (0.09 + 0.84 / 1.09)] * 2, rtol=1e-12)
    # free, K_s = a = 0.25
    chi_f = SuctionModel(sheet_span="free", cup_tilt_stiffness_nm_rad=0.03).lip_share(
        DIRS[None], db[:1])[0]
    np.testing.assert_allclose(chi_f, [0.06 / 0.31, 0.09 / 0.34] * 2, rtol=1e-12)
    assert (chi_f > chi_r).all()     # a softer sheet span leaves more moment to the lips
    # the restrained span lies between a pinned (3 a) and a clamped (4 a) far end
    for span_db in db:
        k_s = sheet_stiffness("restrained", span_db, s, n_next, 0.03)
        assert ((3 * span_db / s < k_s) & (k_s < 4 * span_db / s)).all()
    # rigid boxes (D b = 0): the lips take the whole moment in both models
    for span in SHEET_SPANS:
        np.testing.assert_array_equal(
            SuctionModel(sheet_span=span).lip_share(DIRS[None], np.zeros((1, 4))), 1.0)


def test_lip_share_of_a_row_without_inner_neighbour_is_one() -> None:
    line = GripperSpec(np.array([[-0.04, 0.0, 0.0], [0.0, 0.0, 0.0], [0.04, 0.0, 0.0]]),
                       0.012, 45.0)
    # along ±x the end cup alone (n = 1, pitch 0.04 m, the middle cup as next row, n' = 1);
    # along ±y the whole line, no next row. D b = 0.01, k_t = 0.03: a = 0.25, restrained
    # K_s = 0.25 (4 - 1 / 1.03) = 0.78 / 1.03, free K_s = 0.25
    for span, k_s in (("restrained", 0.78 / 1.03), ("free", 0.25)):
        model = SuctionModel(line, sheet_span=span, cup_tilt_stiffness_nm_rad=0.03)
        chi = model.lip_share(DIRS[None], np.full((1, 4), 0.01))[0]
        np.testing.assert_allclose(chi, [0.03 / (0.03 + k_s), 1.0, 0.03 / (0.03 + k_s), 1.0],
                                   rtol=1e-12)


def test_sheet_span_is_restrained_or_free() -> None:
    assert SHEET_SPANS == ("restrained", "free")
    assert SuctionModel().sheet_span == "restrained"
    for span in SHEET_SPANS:
        assert SuctionModel(sheet_span=span).sheet_span == span
    for bad in ("Restrained", "clamped", "", 4.0, None):
        with pytest.raises(ValidationError, match="valid: restrained, free"):
            SuctionModel(sheet_span=bad)  # type: ignore[arg-type]
    with pytest.raises(TypeError):
        SuctionModel(sheet_end_coefficient=4.0)  # type: ignore[call-arg]


# --------------------------------------------------------------------------- held demand


def held_reference(d: np.ndarray, n: int) -> np.ndarray:
    """max over k >= n of min(d[k - n .. k]), by loops (0 if no full window)."""
    out = np.zeros(d.shape[0])
    for b in range(d.shape[0]):
        levels = [d[b, k - n : k + 1].min() for k in range(n, d.shape[1])]
        out[b] = max(levels) if levels else 0.0
    return out


def test_held_demand_of_hand_made_series() -> None:
    model = SuctionModel()                       # dwell 20 ms: n = round(4.8) = 5 frames
    d = np.full((5, 40), 0.2)
    d[0, 10:15] = 1.5                            # 5 frames (16.7 ms) above 1: not held
    d[1, 10:16] = 1.2                            # 6 frames (20.8 ms): held at 1.2
    d[2, 10:30] = 1.1                            # a plateau with a 3-frame spike on it
    d[2, 18:21] = 3.0
    d[3, 5:11] = 1.3                             # a held plateau and a taller, short one
    d[3, 20:25] = 1.6
    d[4, 10:30] = 0.9                            # below 1 with a spike: holds
    d[4, 20:23] = 5.0
    held = model.held_demand(d, FRAME_DT)
    np.testing.assert_allclose(held, [0.2, 1.2, 1.1, 1.3, 0.9])
    np.testing.assert_array_equal(held > 1, model.first_drop(d, FRAME_DT) >= 0)
    assert model.first_drop(d, FRAME_DT).tolist() == [-1, 15, 15, 10, -1]
    # at a finer step the same 20 ms are 24 steps: a 10-step plateau is not held
    fine = np.full((1, 100), 0.5)
    fine[0, 30:40] = 2.0
    assert model.held_demand(fine, 1 / 1200)[0] == 0.5
    fine[0, 30:55] = 2.0                         # 25 steps: held
    assert model.held_demand(fine, 1 / 1200)[0] == 2.0
    # no dwell: the peak itself; a series shorter than the window: nothing is held
    assert SuctionModel(dwell_s=0.0).held_demand(d, FRAME_DT).tolist() == [1.5, 1.2, 3.0, 1.6,
                                                                           5.0]
    assert model.held_demand(np.full((2, 5), 3.0), FRAME_DT).tolist() == [0.0, 0.0]


@pytest.mark.parametrize("dt", [FRAME_DT, 1 / 1200, 0.015, 0.05])   # n = 5, 24, 1, 0
def test_held_demand_agrees_with_first_drop_on_random_series(dt: float) -> None:
    model = SuctionModel()
    n = round(model.dwell_s / dt)
    g = np.random.default_rng(7)
    # AR(1) series about 1 with per-run offsets: runs of exceedances of all lengths
    B, N = 300, 80
    e = g.standard_normal((B, N))
    d = np.empty((B, N))
    d[:, 0] = e[:, 0]
    for k in range(1, N):
        d[:, k] = 0.8 * d[:, k - 1] + 0.6 * e[:, k]
    d = 1.0 + 0.15 * d + g.uniform(-0.6, 0.25, (B, 1))
    held = model.held_demand(d, dt)
    np.testing.assert_array_equal(held, held_reference(d, n))
    first = model.first_drop(d, dt)
    drops = held > 1
    np.testing.assert_array_equal(drops, first >= 0)
    assert 0.05 < drops.mean() < 0.95                     # both outcomes are exercised
    # the drop happens at the first full window whose minimum exceeds 1
    for b in np.flatnonzero(drops)[:50]:
        k = n + int(np.argmax([d[b, i - n : i + 1].min() > 1 for i in range(n, N)]))
        assert first[b] == k


# --------------------------------------------------------------------------- true margin


def test_noise_free_margin_decides_every_drop(exact_batch: list[Execution],
                                              boundary: list[Execution]) -> None:
    dropped = np.array([e.recording.dropped for e in exact_batch])
    margin = np.array([e.truth.margin for e in exact_batch])
    assert dropped.any() and not dropped.all()
    np.testing.assert_array_equal(dropped, margin < 1)
    # right at the boundary: the run just below margin 1 drops, the one just above holds
    below, above = boundary
    assert below.truth.margin < 1 <= above.truth.margin
    assert abs(below.truth.margin - 1) < 0.01 and abs(above.truth.margin - 1) < 0.01
    assert below.recording.dropped and not above.recording.dropped
    model = SuctionModel()
    for e in (*exact_batch, *boundary):
        tr = e.truth
        np.testing.assert_array_equal(tr.capacity_factors, 1.0)
        np.testing.assert_array_equal(tr.nominal_demand, tr.demand)
        assert tr.nominal_demand.shape == tr.t.shape and not tr.nominal_demand.flags.writeable
        assert tr.held_peak_demand == model.held_demand(tr.nominal_demand[None], FRAME_DT)[0]
        assert tr.margin == 1.0 / tr.held_peak_demand
        assert tr.held_peak_demand <= tr.nominal_demand.max()
        assert e.recording.metadata["prior"] == "custom"
    # looser packing, smaller margin, for each package of the grid
    for p in range(len(GRID_PACKAGES)):
        assert (np.diff(margin[p * len(TAU_GRID) : (p + 1) * len(TAU_GRID)]) > 0).all()


def test_margin_does_not_depend_on_the_execution_generator(
        cell: VirtualCell, grid_pickups: list, exact_batch: list[Execution], move) -> None:
    traj = move("reach_wrist")
    a = cell.run_batch(grid_pickups, traj, np.random.default_rng(11))
    b = cell.run_batch(grid_pickups, traj, np.random.default_rng(12))
    for ea, eb, ex in zip(a, b, exact_batch, strict=True):
        assert not np.allclose(ea.truth.capacity_factors, eb.truth.capacity_factors)
        assert not np.array_equal(ea.truth.demand, ea.truth.nominal_demand)
        np.testing.assert_array_equal(ea.truth.nominal_demand, eb.truth.nominal_demand)
        assert ea.truth.margin == eb.truth.margin
        # the noise sd does not enter the nominal demand: the noise-free cell's margin
        # (1e-12: the same arithmetic, only the batch partner arrays differ)
        assert ea.truth.margin == pytest.approx(ex.truth.margin, rel=1e-12)
    # away from the boundary the margin decides the drop despite the vacuum noise: the
    # capacity factors (3 % run, 2 % cup: 3.6 % combined) would have to err by 17 % (4.6 sd)
    for e in (*a, *b):
        if abs(e.truth.margin - 1) > 0.2:
            assert e.recording.dropped == (e.truth.margin < 1)


def test_a_single_run_has_the_same_margin_with_any_generator(
        cell: VirtualCell, specs: dict[str, PackageSpec], move) -> None:
    pick = cell.pickup(specs["P19"], 0, hidden=hidden(cell, specs["P19"], 0.45))
    r1, r2 = (cell.run(pick, move("reach_wrist"), np.random.default_rng(s)) for s in (1, 2))
    assert not np.allclose(r1.truth.capacity_factors, r2.truth.capacity_factors)
    assert r1.truth.margin == r2.truth.margin
    # loosely packed P19 at full speed: it drops, far from the boundary
    assert r1.truth.margin < 0.8 and r1.recording.dropped and r2.recording.dropped
    tight = cell.pickup(specs["P19"], 0, hidden=hidden(cell, specs["P19"], 0.85))
    rt = cell.run(tight, move("reach_wrist"), 1)
    assert rt.truth.margin > 2 and not rt.recording.dropped


# --------------------------------------------------------------------------- the physics


def static_run(cell: VirtualCell, spec: PackageSpec, h: HiddenParameters,
               still: Trajectory) -> Execution:
    return cell.run(cell.pickup(spec, 0, hidden=h), still, 5)


def test_stress_world_demands_more_of_a_loose_package_at_rest(
        robot: Robot, cell: VirtualCell, stress_cell: VirtualCell,
        specs: dict[str, PackageSpec], still: Trajectory) -> None:
    spec = specs["P19"]
    h = hidden(cell, spec, 0.45)                  # the same envelope in both worlds
    paper, stress = (static_run(c, spec, h, still) for c in (cell, stress_cell))
    for r in (paper, stress):
        nd = r.truth.nominal_demand
        # at rest the demand is constant (1e-9: round-off of the pendulum at equilibrium),
        # so the held demand is that constant
        np.testing.assert_allclose(nd, nd[0], rtol=1e-9)
        assert r.truth.held_peak_demand == pytest.approx(nd[0], rel=1e-9)
    p0, s0 = paper.truth.nominal_demand[0], stress.truth.nominal_demand[0]
    # a stiffer sheet span takes more of the hinge moment off the outer lips
    assert s0 > 1.3 * p0                          # observed 1.42 vs 1.07
    # the suction model alone makes the difference: the stress world with the paper's
    # suction model is the paper world for this given envelope
    back = VirtualCell(robot, prior="stress", suction=CELL_PRIORS["paper"].suction_model())
    np.testing.assert_allclose(static_run(back, spec, h, still).truth.nominal_demand,
                               paper.truth.nominal_demand, rtol=1e-12)
    # and the restrained span demands less than the free one at the same cup tilt
    # stiffness: the default's (the paper world's model) and the stress world's
    demand = {span: static_run(VirtualCell(robot, suction=SuctionModel(sheet_span=span)),
                               spec, h, still).truth.nominal_demand[0]
              for span in SHEET_SPANS}
    assert demand["restrained"] == pytest.approx(p0, rel=1e-12)
    assert demand["restrained"] < demand["free"]
    restrained = dataclasses.replace(CELL_PRIORS["stress"].suction_model(),
                                     sheet_span="restrained")
    assert static_run(VirtualCell(robot, prior="stress", suction=restrained), spec, h,
                      still).truth.nominal_demand[0] < s0
    # a loose P19 at rest in the 45 deg tilt that the paper world holds and the stress
    # world cannot: the stress world needs a tighter packing to hold it (bisection of the
    # noise-free margin, which rises with the tightness); midway between the two
    # boundaries both margins are more than 10 % from 1, 2.8 sd of the 3.6 % vacuum
    # noise, so the recordings agree with them
    tau = {}
    for c in (cell, stress_cell):
        lo, hi = bisect_tightness(
            lambda t, c=c: static_run(c, spec, hidden(cell, spec, t), still).truth.margin,
            0.3, 0.8, 1e-3)
        tau[c.prior_name] = 0.5 * (lo + hi)
    assert tau["paper"] < tau["stress"]
    h_mid = hidden(cell, spec, 0.5 * (tau["paper"] + tau["stress"]))
    paper, stress = (static_run(c, spec, h_mid, still) for c in (cell, stress_cell))
    assert paper.truth.margin > 1.1 and not paper.recording.dropped
    assert stress.truth.margin < 0.9 and stress.recording.dropped
