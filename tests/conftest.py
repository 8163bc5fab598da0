"""Fixtures shared by every test folder."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fosplan.data.mocap import MOCAP_DIR_ENV, default_mocap_dir, find_mocap_dir


@pytest.fixture(scope="session")
def mocap_dir() -> Path:
    """Directory of the real recordings; skips the test when it is absent.

    ``FOSPLAN_MOCAP_DIR`` wins when set (and must then exist: a misspelt variable
    fails instead of silently skipping); otherwise ``../shared/data/mocap-rros``
    beside the repository is used if present.
    """
    found = find_mocap_dir(Path(__file__))
    if default_mocap_dir() is not None and not found.is_dir():
        pytest.fail(f"{MOCAP_DIR_ENV}={found} is not a directory")
    if found is None:
        pytest.skip("real MoCap recordings not found beside the repository "
                    "(../shared/data/mocap-rros) and FOSPLAN_MOCAP_DIR is not set")
    return found


def _still_mocap_run(folder: Path, n: int, markers: int, name: str = "LMMHL") -> Path:
    """A MoCap run of ``n`` frames at 240 Hz of a still tool, ``markers`` markers a frame.

    24 frames (0.1 s) are too short to hold still for the quasi-static rule's 0.25 s, so
    no frame is quasi-static; with 120 frames (0.5 s) the later ones are, and with two
    markers a frame no edge holds the points a curvature estimate needs.
    """
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(3)
    t = np.arange(n) / 240.0
    pos = np.tile([0.2, 0.4, -0.45], (n, 1))
    xz = rng.uniform(-0.12, 0.12, (n * markers, 2))
    marker_xyz = np.c_[xz[:, 0], -0.14 - 0.3 * (xz**2).sum(axis=1), xz[:, 1]] + pos[0]
    zeros = np.zeros((n, 3))
    np.savez(folder / f"{name}.npz", t=t, tool_pos=pos,
             tool_quat_xyzw=np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)),
             tool_vel=np.zeros((n, 6)), tool_acc=np.zeros((n, 6)),
             object_pos=pos + np.array([0.0, -0.17, 0.0]), object_vel=zeros,
             object_acc=zeros, marker_xyz=marker_xyz,
             marker_offsets=np.arange(0, markers * n + 1, markers, dtype=np.int64),
             suction_cup_pos0=pos[0] + np.array([0.02, -0.139, 0.0]))
    levels = dict(zip(("package_size", "object_size", "object_mass", "velocity",
                       "final_orientation"), ("low", "medium", "medium", "high", "low"),
                      strict=True))
    (folder / f"{name}.json").write_text(json.dumps({
        "run": name, "source": "synthetic test run", "frame_rate_hz": 240.0, "n_frames": n,
        "duration_s": float(t[-1]), "total_mass_kg": 0.448194, "envelope_mass_kg": 0.022,
        "inner_object_mass_kg": 0.426194, "envelope_dims_m": [0.254, 0.3048],
        "inner_object": "3D-printed disc with added weight", "inner_object_diameter_m": 0.16,
        "levels": levels, "outcome": "success"}))
    return folder / f"{name}.npz"


@pytest.fixture(scope="session")
def write_still_mocap_run():
    """Writer of a synthetic still-tool MoCap run: ``(folder, n, markers, name) -> npz``."""
    return _still_mocap_run


class SyntheticMocap:
    """A MoCap run with analytic motion, for the recording importers' round trips.

    The tool oscillates along ``AMP`` at ``FREQ`` (well below the importers' 25 Hz
    low-pass) and turns at ``OMEGA`` about world z, carrying a rigid sagging grid of
    36 envelope markers; the cup sits at ``cup_tool`` in the tool frame, as in the
    real runs.
    """

    rate = 240.0
    amp = np.array([0.15, 0.05, 0.10])  # m
    freq = 0.5  # Hz
    omega = np.array([0.0, 0.0, 0.4])  # rad/s, constant, about world z
    cup_tool = np.array([0.02, -0.139, 0.0])  # m

    @staticmethod
    def info(name: str = "SYNTH"):
        """The run information a recording does not hold (RunInfo)."""
        from fosplan.data.mocap.build import RunInfo

        return RunInfo(name=name, envelope_mass_kg=0.022, inner_object_mass_kg=0.426194,
                       envelope_dims_m=(0.254, 0.3048), inner_object_diameter_m=0.16,
                       levels={"package_size": "low", "object_size": "medium",
                               "object_mass": "medium", "velocity": "high",
                               "final_orientation": "low"}, source="synthetic test run")

    def run(self, n: int = 480, *, rng: np.random.Generator, occlude: float = 0.2,
            name: str = "SYNTH"):
        """A run of ``n`` frames; ``occlude`` of the envelope markers hidden at random."""
        from scipy.spatial.transform import Rotation

        from fosplan.data.mocap import MocapRun

        t = np.arange(n) / self.rate
        w = 2 * np.pi * self.freq
        p0 = np.array([0.2, 0.4, -0.45])
        pos = p0 + self.amp * np.sin(w * t)[:, None]
        vel = self.amp * w * np.cos(w * t)[:, None]
        acc = -self.amp * w**2 * np.sin(w * t)[:, None]
        rot = Rotation.from_rotvec(t[:, None] * self.omega)
        gx, gz = np.meshgrid(np.linspace(-0.12, 0.12, 6), np.linspace(-0.12, 0.12, 6))
        grid = np.c_[gx.ravel(), -0.14 - 0.3 * (gx.ravel() ** 2 + gz.ravel() ** 2), gz.ravel()]
        seen = rng.random((n, grid.shape[0])) >= occlude
        markers = [rot[i].apply(grid[seen[i]]) + pos[i] for i in range(n)]
        obj = pos + rot.apply(np.array([0.0, -0.17, 0.0]))
        meta = self.info(name).metadata(t, self.rate, "synthetic")
        return MocapRun(
            name=name, t=t, tool_pos=pos, tool_quat_xyzw=rot.as_quat(),
            tool_vel=np.c_[vel, np.tile(self.omega, (n, 1))],
            tool_acc=np.c_[acc, np.zeros((n, 3))],
            object_pos=obj, object_vel=np.zeros((n, 3)), object_acc=np.zeros((n, 3)),
            marker_xyz=np.concatenate(markers),
            marker_offsets=np.r_[0, np.cumsum(seen.sum(axis=1))].astype(np.int64),
            suction_cup_pos0=pos[0] + rot[0].apply(self.cup_tool), metadata=meta)


@pytest.fixture(scope="session")
def synthetic_mocap() -> SyntheticMocap:
    """Builder of analytic MoCap runs (:class:`SyntheticMocap`)."""
    return SyntheticMocap()
