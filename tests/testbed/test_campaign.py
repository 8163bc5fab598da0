"""Campaigns: deterministic given the seed, whatever runs them."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fosplan.data import DERATING_STATUSES, VacuumDerating
from fosplan.errors import FosplanError, ValidationError
from fosplan.planning import joint_path, list_tasks, load_task, time_optimal
from fosplan.robot import Robot
from fosplan.testbed.campaign import (
    GENERATED_BOX_M,
    GENERATED_HOLD,
    GENERATED_MAX_TILT_DEG,
    GENERATED_MAX_TURN_DEG,
    GENERATED_MIN_DISTANCE_M,
    GENERATED_SEED,
    GENERATED_SPEEDS,
    GENERATED_START_RPY_DEG,
    N_GENERATED,
    PATH_PREFIX,
    PATH_SPEEDS,
    SPEEDS,
    ExperimentSpec,
    _cached_trajectory,
    _chunk_cell,
    _task_path,
    _trajectory,
    build_campaign,
    campaign_moves,
    generated_task_names,
    generated_tasks,
    run_experiments,
    useful_workers,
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


def test_same_seed_same_result_in_any_chunking_and_process_count(monkeypatch) -> None:
    one = run_experiments(_specs(), 7, workers=1)
    # four experiments would run in this process; a free start makes two processes run them
    monkeypatch.setattr("fosplan.testbed.campaign.WORKER_STARTUP_S", 0.0)
    _same(one, run_experiments(_specs(), 7, workers=2, chunk=1))
    _same(one, run_experiments(list(reversed(_specs())), 7, chunk=3)[::-1])
    other = run_experiments(_specs(), 8)
    assert not np.array_equal(one[0].curvature, other[0].curvature)
    # experiments sharing a pickup share the physical package: same pickup cloud
    np.testing.assert_array_equal(one[0].observation.point_cloud, one[1].observation.point_cloud)
    assert one[0].metadata["slowdown"] == 1.0 and one[3].metadata["family"] == "static"


def test_chunks_in_threads_give_the_same_result(caplog) -> None:
    # too little work for worker processes: with workers=2 the chunks run in two threads
    # of this process (the kernels release the GIL), each with its own robot
    one = run_experiments(_specs(), 7, workers=1)
    with caplog.at_level("INFO", logger="fosplan.testbed.campaign"):
        two = run_experiments(_specs(), 7, workers=2, chunk=1)
    assert "in 2 thread(s)" in caplog.text
    _same(one, two)
    assert one[0].trajectory is two[0].trajectory  # timed once, by the calling thread


def test_dask_local_cluster_gives_the_same_result() -> None:
    LocalCluster = pytest.importorskip("dask.distributed").LocalCluster
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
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


# --------------------------------------------------------------------------- generated


def test_generated_family_ids_are_unique_deterministic_and_keyed_like_paths() -> None:
    base = build_campaign("training")
    with_gen = build_campaign("training", generated=True)
    assert with_gen == build_campaign("training", generated=True)
    assert [s for s in with_gen if s.family != "generated"] == base
    gen = [s for s in with_gen if s.family == "generated"]
    ids = [s.experiment_id for s in with_gen]
    assert len(ids) == len(set(ids))
    speeds = (*GENERATED_SPEEDS, GENERATED_HOLD)
    assert len(gen) == 10 * N_GENERATED * len(speeds) == 600
    names = generated_task_names(N_GENERATED)
    assert {s.move for s in gen} == {f"{PATH_PREFIX}{n}" for n in names}
    assert {s.slowdown for s in gen} == set(speeds)
    assert all(s.experiment_id == f"{s.package}-{s.move}-s{s.slowdown:g}" for s in gen)
    assert {s.pickup for s in gen} == {1, 2, 3}
    # with paths too: the families do not collide
    both = build_campaign("evaluation", paths=True, generated=True)
    assert len({s.experiment_id for s in both}) == len(both)
    # the boundary family also brackets the generated moves' flips
    flips = {s.experiment_id: s.slowdown < 2.0 for s in gen}
    boundary = [s for s in build_campaign("training", flips, generated=True)
                if s.family == "boundary"]
    assert boundary and {s.move for s in boundary} == {s.move for s in gen}
    assert all(1.6 < s.slowdown < 2.5 for s in boundary)


def test_generated_tasks_are_reachable_new_and_inside_the_workspace() -> None:
    robot = Robot()
    tasks = generated_tasks(N_GENERATED, GENERATED_SEED, robot=robot)
    assert [t.name for t in tasks] == generated_task_names(N_GENERATED)
    shipped = [load_task(n) for n in list_tasks()]
    level = Rotation.from_euler("xyz", GENERATED_START_RPY_DEG, degrees=True)
    box = np.array(GENERATED_BOX_M)
    for t in tasks:
        assert joint_path(robot, t).success
        assert t.n_waypoints == 2
        assert np.all((t.positions >= box[:, 0]) & (t.positions <= box[:, 1]))
        assert t.straight_distance_m >= GENERATED_MIN_DISTANCE_M
        np.testing.assert_allclose(t.rotations[0], level.as_matrix(), atol=1e-12)
        goal = Rotation.from_matrix(t.rotations[1])
        # tilt: the angle between the package normals; turn: what is left about base z
        z0, z1 = level.apply([0, 0, 1]), goal.apply([0, 0, 1])
        tilt = np.degrees(np.arccos(np.clip(z0 @ z1, -1, 1)))
        assert tilt <= GENERATED_MAX_TILT_DEG + 1e-9
        assert t.rotation_angle_deg <= GENERATED_MAX_TILT_DEG + GENERATED_MAX_TURN_DEG + 1e-9
        for s in shipped:
            same = (s.n_waypoints == t.n_waypoints and np.allclose(s.positions, t.positions,
                                                                   atol=1e-3))
            assert not same, f"{t.name} repeats {s.name}"
    # reproducible, a prefix of a longer draw, and another seed draws other paths
    again = generated_tasks(3, GENERATED_SEED)
    for a, b in zip(again, tasks[:3], strict=True):
        np.testing.assert_array_equal(a.positions, b.positions)
        np.testing.assert_array_equal(a.rotations, b.rotations)
    other = generated_tasks(3, 7)
    assert [t.name for t in other] == ["gen7-00", "gen7-01", "gen7-02"]
    assert not np.allclose(other[0].positions, tasks[0].positions)
    with pytest.raises(ValidationError, match="n = 0"):
        generated_tasks(0)
    with pytest.raises(ValidationError, match="seed = -1"):
        generated_tasks(2, -1)


def test_generated_trajectories_respect_the_joint_limits() -> None:
    robot = _chunk_cell()[0]  # the campaign's own caches: later tests reuse the timings
    lim = robot.limits
    for name in generated_task_names(N_GENERATED):
        path = _task_path(name, robot)
        full = None
        for slowdown in (*GENERATED_SPEEDS, GENERATED_HOLD):
            tr = _cached_trajectory(f"{PATH_PREFIX}{name}", slowdown, robot)
            np.testing.assert_allclose(tr.q[0], path(0.0, 0), atol=1e-9)
            np.testing.assert_allclose(tr.q[-1], path(1.0, 0), atol=1e-9)
            assert np.all((tr.q >= lim.lower - 1e-9) & (tr.q <= lim.upper + 1e-9))
            assert np.all(np.abs(tr.qd) <= lim.velocity / slowdown * (1 + 1e-6))
            assert np.all(np.abs(tr.qdd) <= lim.acceleration / slowdown * (1 + 1e-6))
            assert np.abs(tr.qd[[0, -1]]).max() <= 1e-9  # rest to rest
            full = tr.duration if full is None else full
            assert tr.duration >= full - 1e-9
        # the hold is slow: at least sqrt(10) times the full-speed duration
        assert tr.duration >= full * np.sqrt(GENERATED_HOLD) - 1e-6


# --------------------------------------------------------------------------- derating


def _derate_specs() -> list[ExperimentSpec]:
    g = f"{PATH_PREFIX}{generated_task_names(N_GENERATED)[4]}"
    return [ExperimentSpec("t", "P9", "transport", "long-roll45", 1.0, 1),
            ExperimentSpec("s", "P1", "static", "static-y45", 8.0, 0),
            ExperimentSpec("g", "P8", "generated", g, 1.0, 2),
            ExperimentSpec("h", "P8", "generated", g, GENERATED_HOLD, 2)]


def test_derate_fills_every_recording_and_changes_nothing_else() -> None:
    plain = run_experiments(_derate_specs(), 5)
    derated = run_experiments(_derate_specs(), 5, derate=True, chunk=3)
    assert all(r.derating is None for r in plain)
    assert all(isinstance(r.derating, VacuumDerating) for r in derated)
    _same(plain, derated)
    for r in derated:
        assert r.derating.status in DERATING_STATUSES
        assert r.dropped == (r.derating.status == "drops_at_full")
        assert r.metadata["family"] in ("transport", "static", "generated")
    with pytest.raises(ValidationError, match="derate = 1"):
        run_experiments(_derate_specs(), 5, derate=1)  # type: ignore[arg-type]


def test_run_campaign_passes_derate_and_generated_through(monkeypatch) -> None:
    import fosplan.testbed.campaign as campaign

    seen = []
    real = campaign.build_campaign

    def small(name, outcomes=None, *, paths=False, generated=False):
        seen.append(generated)
        specs = [s for s in real(name, outcomes, paths=paths, generated=generated)
                 if s.package == "P8" and (s.family == "boundary" or s.slowdown in (1.0, 10.0))]
        return specs[:3] + [s for s in specs if s.family == "generated"][:2] + [
            s for s in specs if s.family == "boundary"][:2]

    monkeypatch.setattr(campaign, "build_campaign", small)
    recs = campaign.run_campaign("training", 2, workers=1, generated=True, derate=True)
    assert seen and all(seen)
    assert any(r.metadata["family"] == "generated" for r in recs)
    assert all(r.derating is not None for r in recs)
    recs = campaign.run_campaign("training", 2, workers=1)
    assert all(r.derating is None for r in recs) and not any(seen[-2:])


def test_each_thread_runs_chunks_on_its_own_robot() -> None:
    # a Robot's kinematics scratch data is not thread-safe (Dask workers run threads)
    import threading

    seen = []
    t = threading.Thread(target=lambda: seen.append(_chunk_cell()[0]))
    t.start()
    t.join()
    assert seen[0] is not _chunk_cell()[0] and _chunk_cell()[0] is _chunk_cell()[0]


def test_a_scheduler_without_dask_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "dask.distributed", None)   # import raises ImportError
    with pytest.raises(ValidationError, match=r"fosplan\[cluster\]"):
        run_experiments(_specs()[:1], 7, scheduler="tcp://127.0.0.1:8786")


def test_a_cell_file_sets_the_robot_and_gripper_of_the_campaign(tmp_path) -> None:
    from importlib import resources

    specs = _specs()[:3]
    # the shipped cell, named explicitly, is the default: the same recordings
    shipped = tmp_path / "shipped.toml"
    shipped.write_text(resources.files("fosplan.data").joinpath("cells/iiwa7.toml")
                       .read_text())
    default = run_experiments(specs, 7, derate=True)
    _same(default, run_experiments(specs, 7, derate=True, cell_config=shipped))
    # a weaker vacuum holds less: every transport needs a larger share of its supply
    weak = tmp_path / "weak.toml"
    weak.write_text("[gripper]\nvacuum_kpa = 30.0\n")
    weaker = run_experiments(specs, 7, derate=True, cell_config=weak)
    for a, b in zip(default, weaker, strict=True):
        assert b.derating.critical_fraction >= a.derating.critical_fraction
    assert any(b.derating.critical_fraction > a.derating.critical_fraction
               for a, b in zip(default, weaker, strict=True))
    with pytest.raises(FosplanError, match="colour"):
        run_experiments(specs, 7, cell_config=_bad(tmp_path))


def _bad(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("colour = 1\n")
    return p


def test_worker_processes_are_used_only_when_they_pay() -> None:
    from fosplan.testbed.campaign import WORKER_STARTUP_S

    # P processes take start + W / P against W in one: worth it once W (1 - 1/P) > start
    assert useful_workers(4, 0.5 * WORKER_STARTUP_S) == 1
    assert useful_workers(2, 2.0 * WORKER_STARTUP_S) == 1  # saves exactly the start
    assert useful_workers(2, 2.1 * WORKER_STARTUP_S) == 2
    assert useful_workers(4, 1.4 * WORKER_STARTUP_S) == 4  # 1.4 (1 - 1/4) = 1.05 > 1
    assert useful_workers(4, 1.3 * WORKER_STARTUP_S) == 1  # 1.3 (1 - 1/4) = 0.975 < 1
    assert useful_workers(1, 100 * WORKER_STARTUP_S) == 1
