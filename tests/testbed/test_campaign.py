"""Campaigns: deterministic given the seed, whatever runs them."""

from __future__ import annotations

import numpy as np
import pytest

from fosplan.errors import ValidationError
from fosplan.planning import joint_path, list_tasks, load_task, time_optimal
from fosplan.robot import Robot
from fosplan.testbed.campaign import (
    PATH_PREFIX,
    PATH_SPEEDS,
    SPEEDS,
    ExperimentSpec,
    _trajectory,
    build_campaign,
    campaign_moves,
    run_experiments,
)


def _specs() -> list[ExperimentSpec]:
    return [
        ExperimentSpec("a", "P1", "transport", "short-roll30", 1.0, 1),
        ExperimentSpec("b", "P1", "transport", "short-roll30", 2.0, 1),  # same pickup
        ExperimentSpec("c", "P9", "transport", "long-roll0", 1.25, 2),
        ExperimentSpec("d", "P9", "static", "static-x30", 8.0, 0),
    ]


def _same(r1, r2) -> None:
    assert [r.experiment_id for r in r1] == [r.experiment_id for r in r2]
    for a, b in zip(r1, r2, strict=True):
        np.testing.assert_array_equal(a.curvature, b.curvature)
        assert (a.dropped, a.drop_time_s) == (b.dropped, b.drop_time_s)
        assert a.observation.mass_estimate_kg == b.observation.mass_estimate_kg


def test_same_seed_same_result_in_any_chunking_and_process_count() -> None:
    one = run_experiments(_specs(), 7, workers=1)
    _same(one, run_experiments(_specs(), 7, workers=2, chunk=1))
    _same(one, run_experiments(list(reversed(_specs())), 7, chunk=3)[::-1])
    other = run_experiments(_specs(), 8)
    assert not np.array_equal(one[0].curvature, other[0].curvature)
    # experiments sharing a pickup share the physical package: same pickup cloud
    np.testing.assert_array_equal(one[0].observation.point_cloud, one[1].observation.point_cloud)
    assert one[0].metadata["slowdown"] == 1.0 and one[3].metadata["family"] == "static"


def test_dask_local_cluster_gives_the_same_result() -> None:
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        got = run_experiments(_specs(), 7, scheduler=cluster.scheduler_address, chunk=2)
    _same(run_experiments(_specs(), 7), got)


def test_campaign_structure() -> None:
    moves = campaign_moves()
    train = build_campaign("training")
    ids = [s.experiment_id for s in train]
    assert len(ids) == len(set(ids))
    assert {s.family for s in train} == {"static", "transport"}
    assert all(s.move in moves for s in train)
    transport = [s for s in train if s.family == "transport"]
    assert len(transport) == 10 * 2 * 4 * len(SPEEDS)
    with_paths = build_campaign("training", paths=True)
    assert [s for s in with_paths if s.family != "paths"] == train
    paths = [s for s in with_paths if s.family == "paths"]
    assert len(paths) == 10 * len(list_tasks()) * len(PATH_SPEEDS)
    assert {s.move for s in paths} == {f"{PATH_PREFIX}{t}" for t in list_tasks()}
    # outcomes that flip between two speeds add boundary repeats between them
    flips = {s.experiment_id: s.slowdown < 1.6 for s in transport}
    boundary = [s for s in build_campaign("training", flips) if s.family == "boundary"]
    assert boundary and all(1.5 < s.slowdown < 2.0 for s in boundary)
    assert {s.package for s in build_campaign("evaluation")} == {f"P{i}" for i in range(11, 20)}
    with pytest.raises(ValidationError, match="campaign = 'tests'"):
        build_campaign("tests")


def test_path_moves_are_the_planner_timing_scaled() -> None:
    robot = Robot()
    path = joint_path(robot, load_task("tau5")).path
    fast = time_optimal(path, robot.limits).trajectory
    for slowdown in (1.0, 2.0):
        tr = _trajectory(f"{PATH_PREFIX}tau5", slowdown, robot)
        # the same geometric path, end to end, within the scaled limits
        np.testing.assert_allclose(tr.q[0], path(0.0, 0), atol=1e-9)
        np.testing.assert_allclose(tr.q[-1], path(1.0, 0), atol=1e-9)
        assert np.all(np.abs(tr.qd) <= robot.limits.velocity / slowdown * (1 + 1e-6))
        assert np.all(np.abs(tr.qdd) <= robot.limits.acceleration / slowdown * (1 + 1e-6))
        assert tr.duration >= fast.duration * (1 if slowdown == 1 else 1.2) - 1e-9
    recs = run_experiments([ExperimentSpec("p", "P9", "paths", f"{PATH_PREFIX}tau5", 2.0, 1)], 3)
    assert recs[0].metadata["move"] == f"{PATH_PREFIX}tau5"
