"""The cell API: pickups, recordings, batches, randomness, validation."""

from __future__ import annotations

import numpy as np
import pytest

from fosplan.core import PackageSpec, Trajectory
from fosplan.data import Recording
from fosplan.errors import ShapeError, ValidationError
from fosplan.testbed import DEFAULT_SETTLE_S, HiddenParameters, VirtualCell
from fosplan.testbed.interface import SuctionModel


def test_pickup_observes_a_cloud_and_a_mass(cell: VirtualCell,
                                            specs: dict[str, PackageSpec]) -> None:
    p = cell.pickup(specs["P8"], np.random.default_rng(0))
    assert p.point_cloud.shape[1] == 3 and not p.point_cloud.flags.writeable
    assert p.mass_estimate_kg == pytest.approx(1.5, rel=0.15)
    obs = p.observation
    assert obs.spec == specs["P8"] and obs.point_cloud_frame == "tcp"
    assert not hasattr(obs, "instance")            # nothing hidden leaks into it
    same = cell.pickup(specs["P8"], np.random.default_rng(0))
    assert same.instance.hidden == p.instance.hidden
    with pytest.raises(ValidationError, match="Generator"):
        cell.pickup(specs["P8"], None)  # type: ignore[arg-type]


def test_execute_returns_what_a_cell_records(cell: VirtualCell, specs: dict[str, PackageSpec],
                                             move) -> None:
    traj = move("reach", 1.5)
    rec = cell.execute(cell.pickup(specs["P8"], 1), traj, 2)
    assert isinstance(rec, Recording)
    n = int(np.floor((traj.duration + DEFAULT_SETTLE_S) * 240 + 1e-9)) + 1
    assert rec.n_frames == n and rec.frame_rate_hz == 240.0
    np.testing.assert_allclose(np.diff(rec.t), 1 / 240)
    assert rec.curvature.shape == (n, 4) and rec.wrench.shape == (n, 6)
    assert len(rec.tcp) == n and rec.trajectory is traj
    assert not rec.dropped and rec.drop_time_s is None
    # the TCP motion at the frames is the robot's, then held at the goal
    p, _ = cell.robot.tcp_pose(traj.q[-1])
    np.testing.assert_allclose(rec.tcp.position[-1], p, atol=1e-12)
    np.testing.assert_array_equal(rec.tcp.linear_velocity[-1], 0.0)
    # the package hangs at rest at the start: MoCap sees the sag (plus noise)
    pick = cell.pickup(specs["P8"], 1)
    np.testing.assert_allclose(rec.initial_curvature, pick.instance.sag0_rad, atol=0.05)


def test_a_drop_ends_the_curvature_series(cell: VirtualCell, specs: dict[str, PackageSpec],
                                          move) -> None:
    h = HiddenParameters(0.035, np.full(4, 0.45), 0.3, 0.95)
    run = cell.run(cell.pickup(specs["P9"], 0, hidden=h), move("reach"), 0)
    rec = run.recording
    assert rec.dropped and run.truth.drop_cause is not None
    k = int(np.searchsorted(rec.t, rec.drop_time_s))
    assert np.isnan(rec.curvature[k:]).all() and np.isfinite(rec.curvature[:k]).all()
    assert np.abs(rec.wrench[k:, :3]).mean() < 2.0       # only sensor noise is left
    assert run.truth.peak_demand > 1.0
    # the dwell, exactly: the drop comes round(20 ms x 240 Hz) = 5 frames after the first
    # exceedance of the run that ends in it (6 frames above 1), not earlier, not later
    assert SuctionModel().dwell_s == 0.020
    n = round(0.020 * 240)
    assert (run.truth.demand[k - n : k + 1] > 1.0).all()
    assert run.truth.demand[k - n - 1] <= 1.0


def test_repeats_differ_only_by_run_to_run_noise(cell: VirtualCell, specs: dict[str, PackageSpec],
                                                 move) -> None:
    pick = cell.pickup(specs["P8"], 3)
    a, b = (cell.run(pick, move("base"), s) for s in (10, 11))
    np.testing.assert_allclose(a.truth.curvature, b.truth.curvature, atol=1e-12)
    np.testing.assert_allclose(a.truth.wrench, b.truth.wrench, atol=1e-9)
    assert not np.allclose(a.truth.capacity_factors, b.truth.capacity_factors)
    assert not np.allclose(a.recording.curvature, b.recording.curvature)
    c = cell.run(pick, move("base"), 10)
    np.testing.assert_array_equal(a.recording.curvature, c.recording.curvature)


def test_batch_equals_single_runs(cell: VirtualCell, specs: dict[str, PackageSpec],
                                  move) -> None:
    picks = [cell.pickup(specs[n], i) for i, n in enumerate(("P1", "P9", "P17"))]
    trajs = [move("reach"), move("tilt", 2.0), move("reach")]
    gens = [np.random.default_rng(100 + i) for i in range(3)]
    batch = cell.run_batch(picks, trajs, gens)
    for i in range(3):
        one = cell.run(picks[i], trajs[i], np.random.default_rng(100 + i))
        assert one.recording.n_frames == batch[i].recording.n_frames
        np.testing.assert_allclose(one.truth.curvature, batch[i].truth.curvature, atol=1e-9)
        assert one.recording.dropped == batch[i].recording.dropped
    # experiment i of a batch depends on its own generator only
    assert batch[0].recording.n_frames != batch[1].recording.n_frames


def test_rigid_twin_does_not_deform(cell: VirtualCell, specs: dict[str, PackageSpec],
                                    move) -> None:
    pick = cell.pickup(specs["P19"], 4)
    twin = cell.rigid_twin(pick, 5)
    assert twin.instance.rigid and twin.spec.name == "P19-box"
    run = cell.run(twin, move("reach"), 6)
    np.testing.assert_array_equal(run.truth.curvature, 0.0)
    np.testing.assert_array_equal(run.truth.swing, 0.0)
    assert not run.recording.dropped


def test_invalid_trajectories_are_rejected(cell: VirtualCell, specs: dict[str, PackageSpec],
                                           move) -> None:
    pick = cell.pickup(specs["P1"], 0)
    tr = move("base")
    moving = Trajectory(tr.t[:50], tr.q[:50], tr.qd[:50], tr.qdd[:50])
    with pytest.raises(ValidationError, match="at rest"):
        cell.execute(pick, moving, 0)
    six = Trajectory(tr.t, tr.q[:, :6], tr.qd[:, :6], tr.qdd[:, :6])
    with pytest.raises(ShapeError, match="joints"):
        cell.execute(pick, six, 0)
    with pytest.raises(ShapeError, match="trajectories"):
        cell.execute_batch([pick, pick], [tr], 0)
    with pytest.raises(ValidationError, match="substeps"):
        VirtualCell(cell.robot, substeps=2)


def test_the_cell_refuses_what_the_robot_cannot_execute(cell: VirtualCell,
                                                        specs: dict[str, PackageSpec],
                                                        move) -> None:
    # two samples 1 ms apart, 2 rad apart on joint 1, at rest: the samples are within
    # the limits, the motion between them is not (3750 rad/s)
    pick = cell.pickup(specs["P1"], 0)
    q = np.tile(np.deg2rad([0.0, 30.0, 0.0, -90.0, 0.0, 60.0, 0.0]), (2, 1))
    q[1, 0] += 2.0
    jump = Trajectory(np.array([0.0, 0.001]), q, np.zeros_like(q), np.zeros_like(q))
    with pytest.raises(ValidationError, match=r"trajectories\[0\]: joint 1 .* qd disagrees"):
        cell.execute(pick, jump, 0)
    # ... in a batch, naming the one that fails
    with pytest.raises(ValidationError, match=r"trajectories\[1\]"):
        cell.run_batch([pick, pick], [move("base"), jump], 0)
    # the same move at its own pace runs
    assert not cell.execute(pick, move("base"), 0).dropped


def test_the_cell_caps_durations_and_batches(cell: VirtualCell, specs: dict[str, PackageSpec],
                                             move) -> None:
    from fosplan.testbed.cell import MAX_BATCH_FRAMES, MAX_EXECUTION_DURATION_S

    pick = cell.pickup(specs["P1"], 0)
    q = np.tile(np.deg2rad([0.0, 30.0, 0.0, -90.0, 0.0, 60.0, 0.0]), (2, 1))
    still = Trajectory(np.array([0.0, MAX_EXECUTION_DURATION_S + 1.0]), q, np.zeros_like(q),
                       np.zeros_like(q))
    with pytest.raises(ValidationError, match=r"lasts 121 s, longer than the 120 s"):
        cell.execute(pick, still, 0)
    tr = move("base")
    frames = int(np.floor((tr.duration + DEFAULT_SETTLE_S) * 240 + 1e-9)) + 1
    too_many = MAX_BATCH_FRAMES // frames + 1
    with pytest.raises(ValidationError, match=r"MoCap frames .* more than the 2500000"):
        cell.run_batch([pick] * too_many, tr, 0)


def test_a_package_beyond_the_payload_left_by_the_gripper_is_not_picked_up() -> None:
    from dataclasses import replace

    from fosplan.testbed import table_one

    cell = VirtualCell()
    spec = table_one()["P19"]
    left = cell.gripper.payload_left_kg
    # a dense package (same size) just over what the iiwa 7 can still lift
    heavy = replace(spec, mass_kg=left + 0.1)
    with pytest.raises(ValidationError, match="exceeds the payload left by the gripper"):
        cell.pickup(heavy, 0)
    cell.pickup(replace(spec, mass_kg=min(left, 5.0)), 0)   # at the payload: picked up


def test_execute_batch_records_what_run_batch_records(cell: VirtualCell,
                                                      specs: dict[str, PackageSpec],
                                                      move) -> None:
    # execute_batch skips the ground truth; the recordings are the same numbers
    picks = [cell.pickup(specs[name], k) for k, name in enumerate(("P1", "P9", "P10"))]
    trajs = [move("reach"), move("tilt", 2.0), move("reach")]
    recs = cell.execute_batch(picks, trajs, 5, ids=["a", "b", "c"], derate=True,
                              metadata=[{"k": k} for k in range(3)])
    runs = cell.run_batch(picks, trajs, 5, ids=["a", "b", "c"], derate=True,
                          metadata=[{"k": k} for k in range(3)])
    for k, (rec, run) in enumerate(zip(recs, runs, strict=True)):
        ref = run.recording
        np.testing.assert_array_equal(rec.curvature, ref.curvature)
        np.testing.assert_array_equal(rec.wrench, ref.wrench)
        assert (rec.dropped, rec.drop_time_s, rec.derating) == (ref.dropped, ref.drop_time_s,
                                                                ref.derating)
        assert rec.experiment_id == ref.experiment_id and rec.metadata["k"] == k
        assert rec.metadata["source"] == "fosplan.testbed.VirtualCell"
        assert run.pickup is picks[k] and run.truth.t is not None
    with pytest.raises(ShapeError, match="2 metadata entries for 3 pickups"):
        cell.execute_batch(picks, trajs, 5, metadata=[{}, {}])
    with pytest.raises(ValidationError, match=r"metadata\[1\] is a int, not a mapping"):
        cell.execute_batch(picks, trajs, 5, metadata=[{}, 3, {}])
