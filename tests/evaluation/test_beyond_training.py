"""The paper's Model 3 beyond its training data, executed on the virtual cell.

The GPR mean reverts towards its prior far from the training points, so a plan on the
mean for a package heavier than every training package is fast and drops; the planner
decides on the lower bound for such a package instead
(:meth:`fosplan.models.predictor.FOSPredictor.for_planning`).
"""

from __future__ import annotations

import numpy as np
import pytest

from fosplan.core import PackageSpec
from fosplan.evaluation.fos import out_of_range_packages
from fosplan.models.predictor import FOSPredictor, PackageState, PlannerFOS
from fosplan.planning import plan
from fosplan.robot import Robot
from fosplan.testbed import VirtualCell, table_one

REPEATS = 3


@pytest.fixture(scope="module")
def setup() -> tuple[Robot, VirtualCell, FOSPredictor]:
    robot = Robot()
    return robot, VirtualCell(robot), FOSPredictor.default().with_options(fos_model="paper")


def _drops(cell: VirtualCell, pick, traj) -> int:
    return sum(e.recording.dropped for e in cell.run_batch([pick] * REPEATS,
                                                           [traj] * REPEATS, 0))


def test_a_package_heavier_than_training_is_not_planned_on_the_mean(setup) -> None:
    robot, cell, paper = setup
    spec = out_of_range_packages()["2.2kg-10.25cm"]          # Table I's heaviest: 1.8 kg
    pick = cell.pickup(spec, np.random.default_rng(0))
    state = PackageState.from_observation(pick.observation)
    assert paper.beyond_training(state)[0].startswith("the mass estimate ")
    published = plan(robot, "tau2", PlannerFOS(paper, state))   # the mean, as published
    assert published.ok and _drops(cell, pick, published.trajectory) > 0
    planned = plan(robot, "tau2", paper.for_planning(state))
    assert "decided on Model 3's lower bound" in planned.reason
    assert not planned.ok or _drops(cell, pick, planned.trajectory) == 0


def test_inside_the_training_data_the_plan_is_the_papers(setup) -> None:
    robot, cell, paper = setup
    pick = cell.pickup(table_one()["P15"], np.random.default_rng(0))
    state = PackageState.from_observation(pick.observation)
    assert paper.beyond_training(state) == ()
    published = plan(robot, "tau2", PlannerFOS(paper, state))
    planned = plan(robot, "tau2", paper.for_planning(state))
    assert planned.ok and planned.duration_s == published.duration_s
    np.testing.assert_array_equal(planned.trajectory.q, published.trajectory.q)


def test_a_content_taller_than_every_training_package_is_refused(setup) -> None:
    # 1.6 kg, l = 6.5 cm as P17, but 0.45 m high (Table I's: at most 0.084 m): its
    # centre of mass lies far below the cups, which no model input describes
    robot, cell, _ = setup
    default = FOSPredictor.default()
    spec = PackageSpec("tall", 1.6, [0.21, 0.17], [0.19, 0.15, 0.45], [0.065] * 4)
    pick = cell.pickup(spec, np.random.default_rng(1))
    state = PackageState.from_observation(pick.observation)
    refused = plan(robot, "tau4", default.for_planning(state))
    assert not refused.ok
    assert "refused: the content height 0.45 m exceeds the training packages' " in refused.reason
    # planned on the model anyway, it is planned as safe and drops
    allowed = plan(robot, "tau4",
                   default.with_options(allow_outside_training=True).for_planning(state))
    assert allowed.ok and allowed.min_fos >= allowed.threshold
    assert "planned outside the training packages" in allowed.reason
    assert _drops(cell, pick, allowed.trajectory) > 0
