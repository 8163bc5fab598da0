"""The compiled swing kernel against the numpy reference: the same arithmetic, the same states.

The kernel writes out :func:`fosplan.testbed.pendulum.swing_accelerations` term for term
and interpolates the drive the same way, so its states equal the numpy integrator's to
round-off on any batch: random pendulums (locked ones included) under a random smooth
drive, and a free swing whose energy the damping-free pendulum conserves.
"""

from __future__ import annotations

import numpy as np
import pytest

from fosplan.errors import ValidationError
from fosplan.testbed import (
    GRAVITY_M_S2,
    SwingParameters,
    ToolDrive,
    simulate_swing,
    swing_energy,
)
from fosplan.testbed.swing import kernel_available

pytestmark = pytest.mark.skipif(not kernel_available(), reason="numba not installed")


def _batch(B: int, rng: np.random.Generator) -> SwingParameters:
    locked = np.zeros(B, dtype=bool)
    locked[::7] = True
    return SwingParameters(rng.uniform(0.5, 2, B), rng.normal(0, 0.02, (B, 3)),
                           rng.uniform(0.03, 0.1, B), rng.uniform(0.001, 0.01, (B, 3)),
                           rng.uniform(0.1, 1.0, (B, 2)), rng.uniform(0.0, 0.1, (B, 2)),
                           locked)


def _drive(B: int, seconds: float, rng: np.random.Generator) -> ToolDrive:
    K = round(seconds * 240) + 1
    t = np.arange(K) / 240.0
    f = rng.uniform(0.3, 3.0, (B, 1, 3))
    ph = rng.uniform(0, 2 * np.pi, (B, 1, 3))
    wave = np.sin(2 * np.pi * f * t[None, :, None] + ph)
    g = np.array([0.0, 0.0, GRAVITY_M_S2]) + 2.0 * wave
    return ToolDrive(240.0, g, 3.0 * wave, 1.5 * np.cos(wave), 4.0 * wave ** 2)


def test_the_kernel_reproduces_the_numpy_integrator() -> None:
    rng = np.random.default_rng(3)
    p, d = _batch(23, rng), _drive(23, 2.0, rng)
    ref = simulate_swing(p, d, store_every=5, kernel="numpy")
    out = simulate_swing(p, d, store_every=5, kernel="numba")
    assert out.angle.shape == ref.angle.shape and out.dt_s == ref.dt_s
    for k in ("angle", "rate", "acceleration"):
        np.testing.assert_allclose(getattr(out, k), getattr(ref, k), rtol=0, atol=1e-9)
    assert np.abs(ref.angle).max() > 0.01  # the drive really swings them
    assert (out.angle[::7] == 0).all()  # locked pendulums stay put


def test_a_free_swing_keeps_its_energy_in_the_kernel() -> None:
    B, seconds = 4, 10.0
    p = SwingParameters(np.full(B, 1.5), np.tile([0.0, 0.0, -0.015], (B, 1)), np.full(B, 0.065),
                        np.tile([0.005, 0.007, 0.011], (B, 1)), np.tile([0.45, 0.55], (B, 1)),
                        np.zeros((B, 2)), np.zeros(B, dtype=bool))
    K = round(seconds * 240) + 1
    g = np.zeros((B, K, 3))
    g[...] = [0.0, 0.0, GRAVITY_M_S2]
    z = np.zeros_like(g)
    start = np.c_[np.linspace(0.05, 0.3, B), np.linspace(0.2, -0.1, B), np.zeros((B, 2))]
    tr = simulate_swing(p, ToolDrive(240.0, g, z, z, z), initial=start, store_every=5,
                        kernel="numba")
    e = swing_energy(p, tr.angle, tr.rate, g[:, 0])
    swing = e.max(axis=1) - e.min(axis=1) + np.abs(e[:, 0])
    # the midpoint rule at 1.2 kHz keeps the energy of a free swing (docs/testbed.md:
    # about 1e-5 relative in 10 s at 2 Hz); 1e-3 would already be a broken integrator
    assert (np.abs(e - e[:, :1]).max(axis=1) < 1e-3 * swing).all()


def test_kernel_choice_is_checked(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(0)
    p, d = _batch(2, rng), _drive(2, 0.1, rng)
    with pytest.raises(ValidationError, match="kernel = 'gpu'"):
        simulate_swing(p, d, kernel="gpu")
    monkeypatch.setattr("fosplan.testbed.swing.kernel_available", lambda: False)
    with pytest.raises(ValidationError, match="needs numba"):
        simulate_swing(p, d, kernel="numba")
    # "auto" falls back to the numpy reference
    assert simulate_swing(p, d, kernel="auto").angle.shape[0] == 2


def test_the_kernel_forms_the_drive_channels_as_numpy_does() -> None:
    # c0 = a - g + alpha x p0 + omega x (omega x p0), then omega and alpha: numpy's
    # operations in numpy's order, so the channels are equal bit for bit
    from fosplan.testbed.swing_kernel import hot_samples

    rng = np.random.default_rng(5)
    B = 9
    d = _drive(B, 1.0, rng)
    p0 = rng.normal(0, 0.05, (3, B))
    g, acc, w, e = (x.transpose(1, 2, 0) for x in (d.gravity, d.linear_acceleration,
                                                    d.angular_velocity,
                                                    d.angular_acceleration))
    p = p0[None]
    c0 = acc - g + np.cross(e, p, axis=1) + np.cross(w, np.cross(w, p, axis=1), axis=1)
    ref = np.concatenate([c0, w, e], axis=1)
    out = hot_samples(d.gravity, d.linear_acceleration, d.angular_velocity,
                      d.angular_acceleration, p0)
    assert out.shape == (d.n_samples, 9, B)
    np.testing.assert_array_equal(out, ref)
