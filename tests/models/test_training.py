"""Training samples for Models 1-2 built from recordings, against synthetic ground truth."""

from __future__ import annotations

import numpy as np
import pytest

from fosplan.core import PackageSpec, TcpMotion
from fosplan.data.recording import PackageObservation, Recording
from fosplan.errors import ValidationError
from fosplan.models import StaticCurvatureModel, edge_tilt
from fosplan.models.training import (
    AmplitudeRows,
    amplitude_rows,
    quiet_frames,
    static_samples,
)
from fosplan.planning import min_jerk_move
from fosplan.robot import Robot

ROBOT = Robot()
FS = 240.0
SPEC = PackageSpec("P8", 1.5, [0.30, 0.25], [0.16, 0.14, 0.05], [0.09, 0.065, 0.09, 0.065])
Q0 = np.deg2rad([0, 30, 0, -90, 0, 60, 0])
PRE = 0.3  # s at rest before the move: θ(0) is measured there


def _recording(eid: str, *, kappa: float, amp: float, theta0: np.ndarray, hold_s: float = 2.0,
               drop_at: float | None = None) -> tuple[Recording, np.ndarray]:
    """Rest for ``PRE`` s, a tilting move, then a hold; after the move
    θ = θ0 + κ Δα + amp e^{-t'/1.5} sin(2π 3 t'), before it θ = θ0 + κ Δα.

    Returns the recording and the true envelope, shape (T, 4).
    """
    traj = min_jerk_move(Q0, Q0 + np.deg2rad([10, 0, 0, 0, 0, 25, 0]), ROBOT.limits, scale=0.5)
    t = np.arange(0, PRE + traj.duration + hold_s, 1 / FS)
    q, qd, qdd = traj.sample(np.clip(t - PRE, 0, traj.duration))
    moving = (t > PRE) & (t < PRE + traj.duration)
    qd, qdd = qd * moving[:, None], qdd * moving[:, None]
    tcp = ROBOT.tcp_motion(q, qd, qdd)
    alpha = edge_tilt(tcp.rotation, SPEC.edge_directions)
    dalpha = alpha - alpha[0]
    after = t >= PRE + traj.duration
    tp = np.clip(t - PRE - traj.duration, 0, None)
    env = np.where(after, amp * np.exp(-tp / 1.5), 0.0)[:, None] * np.ones(4)
    theta = theta0 + kappa * dalpha + env * np.sin(2 * np.pi * 3.0 * tp)[:, None]
    if drop_at is not None:
        theta[t >= drop_at] = np.nan
    obs = PackageObservation(SPEC, 1.47)
    rec = Recording(t=t, curvature=theta, tcp=tcp, trajectory=traj, dropped=drop_at is not None,
                    drop_time_s=drop_at, observation=obs, experiment_id=eid)
    return rec, env


def _tcp(acc: np.ndarray) -> TcpMotion:
    n = acc.shape[0]
    z = np.zeros((n, 3))
    return TcpMotion(position=z, rotation=np.tile(np.eye(3), (n, 1, 1)), linear_velocity=z,
                     angular_velocity=z, linear_acceleration=acc, angular_acceleration=z)


def test_quiet_frames_wait_hold_s_after_the_last_motion() -> None:
    t = np.arange(0, 2, 1 / FS)
    acc = np.zeros((t.size, 3))
    acc[(t > 0.5) & (t < 0.8), 0] = 2.0  # a push from 0.5 to 0.8 s
    q = quiet_frames(t, _tcp(acc), hold_s=0.25)
    assert q[(t >= 0.25) & (t <= 0.5)].all()
    assert not q[t < 0.25 - 1e-9].any()          # not calm for 0.25 s yet
    assert not q[(t > 0.5) & (t < 0.8 + 0.25 - 1 / FS)].any()
    assert q[t >= 0.8 + 0.25 + 1 / FS].all()


def test_static_samples_recover_kappa() -> None:
    th0 = np.array([0.30, 0.10, 0.25, 0.12])
    recs = [_recording(f"e{i}", kappa=0.7, amp=0.0, theta0=th0 + 0.01 * i)[0] for i in range(3)]
    samples = static_samples(recs)
    assert len(samples) > 0
    # labelled by experiment and 1-s block (the clusters of Model 1's bootstrap)
    assert {g.split(":")[0] for g in samples.groups} == {"e0", "e1", "e2"}
    assert all(g.split(":")[1].isdigit() for g in samples.groups)
    model = samples.fit(random_state=0)
    # θ is exactly θ0 + κ Δα on the quiet frames, so the fit is exact up to rounding
    assert model.kappa_ == pytest.approx(0.7, abs=1e-9)


def test_amplitude_rows_recover_the_envelope() -> None:
    th0 = np.array([0.30, 0.10, 0.25, 0.12])
    rec, env = _recording("e0", kappa=0.7, amp=0.08, theta0=th0)
    m1 = StaticCurvatureModel().fit(np.zeros(3), np.array([0.1, 0.2, 0.3]),
                                    0.7 * np.array([0.1, 0.2, 0.3]))
    rows = amplitude_rows(rec, m1, stride=4)
    frames = np.arange(0, rec.n_frames, 4)
    assert len(rows) == 4 * frames.size
    np.testing.assert_array_equal(rows.edge, np.repeat(np.arange(4), frames.size))
    np.testing.assert_allclose(rows.X[:, 0], 1.47)                     # mass estimate
    np.testing.assert_allclose(rows.X[:, 1], np.repeat(th0, frames.size))
    np.testing.assert_allclose(rows.X[:, 2], np.repeat(SPEC.edge_distances_m, frames.size))
    assert rows.U.shape == (len(rows), 95)
    # away from the ends of the hold (0.5 s) the envelope is that of the decaying sine
    # (the tolerance of amplitude_envelope's docstring: 5 % of the initial amplitude)
    t_move = PRE + rec.trajectory.duration
    far = (rows.t > t_move + 0.5) & (rows.t < rec.t[-1] - 0.5)
    truth = env[frames][:, 0]
    np.testing.assert_allclose(rows.A[far], np.tile(truth, 4)[far], atol=0.05 * 0.08)
    # θ^s follows Model 1 (κ = 0.7): θ0 + κ Δα, so θ - θ^s is the oscillation alone
    alpha = edge_tilt(rec.tcp.rotation, SPEC.edge_directions)
    expected = th0 + 0.7 * (alpha - alpha[0])
    np.testing.assert_allclose(rows.theta_static, expected[frames].T.ravel(), atol=1e-12)
    assert set(rows.groups) == {"e0"}


def test_amplitude_rows_leave_out_frames_after_a_drop_and_unknown_edges() -> None:
    th0 = np.array([0.30, np.nan, 0.25, 0.12])
    rec, _ = _recording("d", kappa=0.5, amp=0.05, theta0=th0, drop_at=2.3)
    rec_theta = rec.curvature.copy()
    assert np.isnan(rec_theta[:, 1]).all()
    m1 = StaticCurvatureModel().fit(np.zeros(2), np.array([0.1, 0.2]), np.array([0.05, 0.1]))
    rows = amplitude_rows(rec, m1)
    assert set(rows.edge.tolist()) == {0, 2, 3}     # edge 2 (index 1) never measured
    assert np.isnan(rows.A[rows.t >= 2.3]).all()
    assert np.isfinite(rows.A[(rows.t > 1.3) & (rows.t < 2.1)]).all()


def test_rows_select_and_concat() -> None:
    n = 6
    rows = AmplitudeRows(np.zeros((n, 3)), np.zeros((n, 19)), np.arange(n, dtype=float),
                         np.array(list("aabbcc")), np.zeros(n, dtype=int),
                         np.arange(n, dtype=float), np.zeros(n))
    assert rows.of_groups(["b"]).A.tolist() == [2.0, 3.0]
    both = AmplitudeRows.concat([rows.of_groups(["a"]), rows.of_groups(["c"])])
    assert both.groups == ["a", "c"] and len(both) == 4
    with pytest.raises(ValidationError, match="no rows"):
        AmplitudeRows.concat([])
    # finite() keeps the rows with an envelope; the read-only rows themselves when all have
    assert rows.finite() is rows
    gappy = AmplitudeRows(rows.X, rows.U, np.where(rows.A == 2.0, np.nan, rows.A), rows.group,
                          rows.edge, rows.t, rows.theta_static)
    assert gappy.finite().A.tolist() == [0.0, 1.0, 3.0, 4.0, 5.0]
    assert gappy.finite().finite() is not gappy and not rows.finite().A.flags.writeable
    # copy=False makes new float64 arrays read-only in place; views and others are copied
    u = np.ones((n, 19))
    kept = AmplitudeRows(rows.X[:, :2], u, rows.A, rows.group, rows.edge, rows.t,
                         rows.theta_static, copy=False)
    assert kept.U is u and not u.flags.writeable and kept.X.flags.owndata
    copied = AmplitudeRows(rows.X, np.ones((n, 19)), rows.A, rows.group, rows.edge, rows.t,
                           rows.theta_static)
    assert not np.shares_memory(copied.X, rows.X) and not copied.U.flags.writeable
