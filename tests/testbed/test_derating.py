"""Vacuum derating on the virtual cell: the measured critical vacuum fraction v* against
the run's true margin and against runs on a cell whose supply vacuum is really lowered."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fosplan.core import PackageSpec
from fosplan.data import VacuumDerating, bisect_vacuum
from fosplan.errors import ValidationError
from fosplan.robot import Robot
from fosplan.testbed import Execution, HiddenParameters, SuctionModel, VirtualCell

TOL = 0.01
TAUS = (0.3, 0.4, 0.5, 0.6, 0.7)
MOVES = ("reach", "reach_wrist", "tilt", "base")


def hidden(cell: VirtualCell, spec: PackageSpec, tau: float) -> HiddenParameters:
    """Hidden parameters of ``spec`` with a uniform tightness and the cell's material."""
    return HiddenParameters(tightness=np.full(4, tau), **cell.prior.material(spec))


def grid_batch(cell: VirtualCell, specs: dict[str, PackageSpec], move,
               packages: tuple[str, ...] = ("P1", "P8", "P19")) -> list[Execution]:
    """Every package x tightness x test move at full speed, derated (60 runs: 2 chunks)."""
    picks, trajs = [], []
    for i, name in enumerate(packages):
        for tau in TAUS:
            for m in MOVES:
                picks.append(cell.pickup(specs[name], i, hidden=hidden(cell, specs[name], tau)))
                trajs.append(move(m))
    return cell.run_batch(picks, trajs, 3, derate=True)


def test_without_friction_or_vacuum_noise_the_measured_margin_is_the_true_margin(
        robot: Robot, specs: dict[str, PackageSpec], move) -> None:
    # Every cup's lip-opening ratio scales as 1 / v with the vacuum, so the demand does
    # too when friction never binds (mu = 50): the run holds at v exactly when v >= its
    # held peak demand = 1 / margin. The bisection brackets that to TOL.
    cell = VirtualCell(robot, suction=SuctionModel(run_sd=0.0, cup_sd=0.0,
                                                   friction_coefficient=50.0))
    batch = grid_batch(cell, specs, move)
    d = [e.recording.derating for e in batch]
    margin = np.array([e.truth.margin for e in batch])
    status = np.array([x.status for x in d])
    v = np.array([x.critical_fraction for x in d])
    assert set(status) == {"bracketed", "drops_at_full", "holds_at_min"}
    np.testing.assert_array_equal(status == "drops_at_full", margin < 1)
    np.testing.assert_array_equal(status == "holds_at_min", margin >= 1 / 0.3)
    br = status == "bracketed"
    assert br.sum() >= 20
    np.testing.assert_array_less(np.abs(v[br] - 1 / margin[br]), TOL / 2)
    for x, m in zip(d, margin, strict=True):
        lo, hi = x.log_fos_bounds()
        assert lo <= np.log(m) <= hi
    # the recorded outcome is the derating's outcome at full vacuum
    assert all(e.recording.dropped == (x.status == "drops_at_full")
               for e, x in zip(batch, d, strict=True))


def test_friction_makes_the_measured_margin_conservative(
        robot: Robot, specs: dict[str, PackageSpec], move) -> None:
    # Group friction (Eq. V4) is not linear in the vacuum: a pulled cup keeps N = vV - f_n,
    # less than v (V - f_n), so lowering the vacuum raises the friction ratio faster than
    # 1 / v and the run may slip above 1 / margin. The measured FOS 1 / v* is then at most
    # the true margin (within the bracket); where a cup ratio binds they agree to TOL / 2.
    cell = VirtualCell(robot, suction=SuctionModel(run_sd=0.0, cup_sd=0.0))
    batch = grid_batch(cell, specs, move)
    margin = np.array([e.truth.margin for e in batch])
    d = [e.recording.derating for e in batch]
    br = np.array([x.status == "bracketed" for x in d])
    v = np.array([x.critical_fraction for x in d])
    assert np.all(v[br] >= 1 / margin[br] - TOL / 2)
    close = np.abs(v[br] - 1 / margin[br]) <= TOL / 2
    assert close.mean() >= 0.9, f"{(~close).sum()} of {br.sum()} runs off by more than TOL/2"


def lowered(cell: VirtualCell, fraction: float) -> VirtualCell:
    """The same cell with its supply vacuum really lowered to ``fraction`` of nominal."""
    g = dataclasses.replace(cell.gripper, vacuum_kpa=cell.gripper.vacuum_kpa * fraction)
    fields = {f.name: getattr(cell.suction, f.name) for f in dataclasses.fields(SuctionModel)
              if f.name != "gripper"}
    return VirtualCell(cell.robot, g, suction=SuctionModel(g, **fields))


@pytest.fixture(scope="module")
def three(cell: VirtualCell, specs: dict[str, PackageSpec], move) -> tuple[list, list]:
    """Three pickups near mid-range margins on the paper cell (with vacuum noise)."""
    cases = (("P8", 0.45, "reach_wrist"), ("P1", 0.3, "reach"), ("P12", 0.45, "base"))
    picks = [cell.pickup(specs[n], 10 + i, hidden=hidden(cell, specs[n], tau))
             for i, (n, tau, _) in enumerate(cases)]
    return picks, [move(m) for *_, m in cases]


def test_holding_is_monotone_in_the_vacuum_and_flips_inside_the_bracket(
        cell: VirtualCell, three: tuple[list, list]) -> None:
    # Direct evaluation: the same pickups, trajectories and execution seeds (so the same
    # capacity factors) on cells whose supply vacuum is lowered to v.
    picks, trajs = three
    seeds = [21, 22, 23]
    derated = [e.recording.derating for e in cell.run_batch(picks, trajs, seeds, derate=True)]
    assert [x.status for x in derated] == ["bracketed"] * 3
    grid = np.round(np.arange(0.30, 1.0001, 0.1), 2)
    held = np.array([[not r.dropped for r in lowered(cell, v).execute_batch(picks, trajs, seeds)]
                     for v in grid])                                         # (levels, 3)
    for k, x in enumerate(derated):
        col = held[:, k]
        # holding at v implies holding at every v' > v
        assert np.all(np.diff(col.astype(int)) >= 0), col
        np.testing.assert_array_equal(col[np.abs(grid - x.critical_fraction) > TOL / 2],
                                      grid[np.abs(grid - x.critical_fraction) > TOL / 2]
                                      > x.critical_fraction)
    # just outside the bracket, on either side
    below = [lowered(cell, x.critical_fraction - 0.006).execute_batch([p], [t], [s])[0]
             for p, t, s, x in zip(picks, trajs, seeds, derated, strict=True)]
    above = [lowered(cell, x.critical_fraction + 0.006).execute_batch([p], [t], [s])[0]
             for p, t, s, x in zip(picks, trajs, seeds, derated, strict=True)]
    assert all(r.dropped for r in below) and not any(r.dropped for r in above)


def test_the_vectorised_bisection_is_the_protocol_run_on_a_lowered_cell(
        cell: VirtualCell, three: tuple[list, list]) -> None:
    picks, trajs = three
    got = cell.run_batch(picks[:1], trajs[:1], [21], derate=True)[0].recording.derating

    def holds(v: float) -> bool:
        return not lowered(cell, v).execute_batch(picks[:1], trajs[:1], [21])[0].dropped

    want = bisect_vacuum(holds)
    assert want.status == got.status == "bracketed"
    assert got.critical_fraction == pytest.approx(want.critical_fraction, abs=1e-12)


def test_statuses_where_expected(cell: VirtualCell, specs: dict[str, PackageSpec],
                                 move) -> None:
    tight_light = cell.pickup(specs["P1"], 0, hidden=hidden(cell, specs["P1"], 0.7))
    loose_heavy = cell.pickup(specs["P19"], 1, hidden=hidden(cell, specs["P19"], 0.3))
    runs = cell.run_batch([tight_light, loose_heavy], [move("base", 2.0), move("reach")], 5,
                          derate=True)
    slow, fast = (e.recording for e in runs)
    assert slow.derating == VacuumDerating(0.3, "holds_at_min") and not slow.dropped
    assert fast.derating == VacuumDerating(1.0, "drops_at_full") and fast.dropped


def test_derating_is_off_by_default_and_changes_nothing_else(
        cell: VirtualCell, three: tuple[list, list]) -> None:
    picks, trajs = three
    plain = cell.execute_batch(picks, trajs, 4)
    derated = cell.execute_batch(picks, trajs, 4, derate=True, derate_bounds=(0.5, 0.95),
                                 derate_tol=0.02)
    assert all(r.derating is None for r in plain)
    for a, b in zip(plain, derated, strict=True):
        np.testing.assert_array_equal(a.curvature, b.curvature)
        np.testing.assert_array_equal(a.wrench, b.wrench)
        assert (a.dropped, a.drop_time_s) == (b.dropped, b.drop_time_s)
        x = b.derating
        assert (x.lower, x.upper, x.tolerance) == (0.5, 0.95, 0.02)
        assert 0.5 <= x.critical_fraction <= 0.95
    with pytest.raises(ValidationError, match="lower fraction must be below"):
        cell.run_batch(picks, trajs, 4, derate=True, derate_bounds=(0.6, 0.5))
    with pytest.raises(ValidationError, match=r"derate_tol = 0 "):
        cell.run_batch(picks, trajs, 4, derate=True, derate_tol=0.0)
    with pytest.raises(ValidationError, match="derate = 'yes'"):
        cell.run_batch(picks, trajs, 4, derate="yes")  # type: ignore[arg-type]
