"""The testbed's swing against MuJoCo: the same pendulum, free and driven (bench anchor).

The model and the drive are those of ``benchmarks/bench_anchors.py`` (an MJCF body on
two hinges; a base whose six joints oscillate under a huge armature). Skipped when
MuJoCo is not installed (it is a ``dev`` extra, never a dependency of fosplan).

Tolerances, over ``T = 1 s`` from (a, b) = (0.3, -0.2) rad at rest, the check pendulum
swinging at ``ω ≈ 12.7 rad/s`` (its largest small-swing frequency):

* Same equations, both RK4 at ``h = 1/2400 s``: each engine's global error on an
  oscillation is about ``A ω T (ω h)^4 / 120`` ≈ 3e-11 rad (A = 0.3 rad the amplitude),
  so 1e-9 rad bounds the free swing with a margin for round-off. Driven, the testbed
  also interpolates its drive linearly at RK4's half steps: an error of ``h^2 / 8``
  times the drive's second derivative (base joints ``Q ν^4`` ≤ 0.2 x 5.2^4 ≈ 150 in SI
  units) ≈ 3e-6 m/s^2, which moves the swing by about ``3e-6 / (L ω^2)`` ≈ 4e-7 rad;
  the bound is 1e-6 rad. The base's reaction to the swing is ``m / A`` = 1e-10 of its
  motion, negligible.
* The cell's integrator (midpoint rule at ``h = 1/1200 s``, drive sampled at 240 Hz):
  the midpoint rule's phase error per step is ``(ω h)^3 / 6``, so the angles differ by
  at most ``A ω T (ω h)^2 / 6`` ≈ 7e-5 rad; the 240-Hz interpolation of the drive adds
  ``(ν / 240)^2 / 8`` ≈ 6e-5 of the drive's forcing (about 1e-5 rad). Bound:
  ``A ω T (ω h)^2 / 6 + 2e-5`` rad.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mujoco")

_BENCH = Path(__file__).resolve().parents[2] / "benchmarks"


@pytest.fixture(scope="module")
def anchors():
    spec = importlib.util.spec_from_file_location("bench_anchors_under_test",
                                                  _BENCH / "bench_anchors.py")
    mod = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    sys.modules[spec.name] = mod       # dataclasses resolve their module by name
    try:
        spec.loader.exec_module(mod)
        yield mod
    finally:
        sys.modules.pop(spec.name, None)


T_S = 1.0
AMPLITUDE_RAD = 0.3


def _omega(p) -> float:
    """Largest small-swing angular frequency of experiment 0, rad/s (Eq. S6's f)."""
    mgl = p.mass_kg[0] * 9.80665 * p.length_m[0]
    inertia = p.mass_kg[0] * p.length_m[0] ** 2 + p.inertia_kgm2[0, [1, 0]]
    return float(np.max(np.sqrt((p.stiffness_nm_rad[0] + mgl) / inertia)))


def test_mjcf_body_follows_eq_s1(anchors) -> None:
    """MuJoCo's content body sits at r = p0 + L u and turns by R_tool Ry(a) Rx(-b)."""
    import mujoco

    p = anchors.check_pendulum()
    motion = anchors.TRANSPORT
    model = mujoco.MjModel.from_xml_string(anchors.swing_mjcf(p, 0, motion=motion,
                                                              dt_s=1e-3))
    data = mujoco.MjData(model)
    q = np.array([0.1, -0.2, 0.05, 0.3, -0.25, 0.4, 0.35, -0.45])
    data.qpos[:] = q
    mujoco.mj_forward(model, data)
    rot = anchors.axis_rotation
    wrist = rot(2, q[3]) @ rot(1, q[4]) @ rot(0, q[5])
    tool = wrist @ anchors.TOOL_FLIP
    tcp = q[:3] + wrist @ np.array(motion.tool_offset_m)
    a, b = q[6], q[7]
    u = np.array([np.sin(a) * np.cos(b), np.sin(b), np.cos(a) * np.cos(b)])   # Eq. S1
    body = model.body("content").id
    np.testing.assert_allclose(data.xipos[body], tcp + tool @ (p.pivot_m[0] + p.length_m[0] * u),
                               atol=1e-14)
    np.testing.assert_allclose(data.ximat[body].reshape(3, 3),
                               tool @ rot(1, a) @ rot(0, -b), atol=1e-14)


def test_analytic_drive_is_consistent(anchors) -> None:
    """base_drive's velocities and accelerations are the derivatives of its poses."""
    t = np.linspace(0.0, 2.0, 2001)
    h = t[1] - t[0]
    d = anchors.base_drive(anchors.TRANSPORT, t)
    r = d["rotation"]
    # ω from the rotations: [ω]x = Ṙ R^T (central differences, error h^2 ω^3 ~ 1e-5)
    rdot = (r[2:] - r[:-2]) / (2 * h)
    skew = rdot @ np.swapaxes(r[1:-1], 1, 2)
    w = np.stack([skew[:, 2, 1], skew[:, 0, 2], skew[:, 1, 0]], axis=1)
    np.testing.assert_allclose(w, d["angular_velocity"][1:-1], atol=1e-4)
    alpha = (d["angular_velocity"][2:] - d["angular_velocity"][:-2]) / (2 * h)
    np.testing.assert_allclose(alpha, d["angular_acceleration"][1:-1], atol=1e-3)


@pytest.mark.parametrize("driven", [False, True], ids=["free", "driven"])
def test_swing_matches_mujoco(anchors, driven: bool) -> None:
    """Same angles as MuJoCo within the integrators' error bounds (module docstring)."""
    p = anchors.check_pendulum()
    motion = anchors.TRANSPORT if driven else None
    ag = anchors.agreement(motion, duration_s=T_S, initial=(AMPLITUDE_RAD, -0.2, 0.0, 0.0),
                           params=p)
    omega = _omega(p)
    assert ag.reference_rad <= (1e-6 if driven else 1e-9), ag
    h = 1.0 / (anchors.CELL_RATE_HZ * anchors.CELL_SUBSTEPS)
    bound = AMPLITUDE_RAD * omega * T_S * (omega * h) ** 2 / 6.0 + 2e-5
    assert ag.cell_rad <= bound, (ag, bound)
    assert ag.amplitude_rad >= 0.29       # the swing really swung
