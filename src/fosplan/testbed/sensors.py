"""Sensors of the virtual cell: depth camera, motion capture, mass and wrench estimates.

Each sensor is a frozen dataclass holding its noise parameters; its methods take the
true quantity and a seeded :class:`numpy.random.Generator` and return the measurement,
as a real sensor would deliver it (noise models in ``docs/testbed.md``, "Sensors").
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Final

import numpy as np

from fosplan.core.checks import check_positive
from fosplan.errors import ShapeError, ValidationError
from fosplan.testbed.package import PackageInstance

__all__ = [
    "MOCAP_RATE_HZ",
    "DepthCamera",
    "MassSensor",
    "MotionCapture",
    "WrenchSensor",
]

logger = logging.getLogger(__name__)

#: Frame rate of the motion-capture system, Hz (OptiTrack in the paper's cell).
MOCAP_RATE_HZ: Final = 240.0


def _nonneg(name: str, value: float, unit: str) -> float:
    return check_positive(name, value, unit=unit, strict=False)


@dataclass(frozen=True)
class DepthCamera:
    """A tool-mounted depth camera looking along TCP z at the envelope top at pickup.

    The cloud is returned in the TCP frame (z out of the suction face, i.e. *down*
    into the package at pickup), in metres. Pixels fall on a jittered grid of pitch
    ``pitch_m`` over the envelope; the gripper plate hides the cups and a margin around
    them; ``n_holes`` discs of missing pixels (glare, tape) are cut out; depth noise is
    Gaussian along z and a fraction of pixels are flying-pixel outliers.

    Parameters
    ----------
    pitch_m : float, default 0.0025
        Pixel spacing on the package, m (a 640 px wide sensor at 0.6 m).
    depth_sd_m : float, default 0.0015
        Standard deviation of the depth noise along TCP z, m (structured-light sensors
        at 0.5-0.8 m: 1-2 mm).
    lateral_sd_m : float, default 0.0005
        Standard deviation of the lateral noise, m.
    outlier_fraction : float, default 0.05
        Share of pixels displaced along z by 5-40 mm (flying pixels, edges).
    n_holes : int, default 3
        Discs of missing pixels.
    hole_radius_m : tuple of float, default (0.008, 0.02)
        Range of their radii, m.
    occlusion_margin_m : float, default 0.005
        Margin of the gripper plate beyond the cup lips, m.
    wrinkle_amplitude_m : float, default 0.0008
        Amplitude of the envelope's wrinkles, m: the real surface departs from the
        hinged-link shape by a smooth random field (three plane waves of 3-8 cm
        wavelength), so Eq. 1 on a perfect cloud is not exact either.
    """

    pitch_m: float = 0.0025
    depth_sd_m: float = 0.0015
    lateral_sd_m: float = 0.0005
    outlier_fraction: float = 0.05
    n_holes: int = 3
    hole_radius_m: tuple[float, float] = (0.008, 0.02)
    occlusion_margin_m: float = 0.005
    wrinkle_amplitude_m: float = 0.0008

    def __post_init__(self) -> None:
        check_positive("pitch_m", self.pitch_m, unit="m")
        _nonneg("depth_sd_m", self.depth_sd_m, "m")
        _nonneg("lateral_sd_m", self.lateral_sd_m, "m")
        if not 0 <= self.outlier_fraction < 0.5:
            raise ValidationError.out_of_range("outlier_fraction", self.outlier_fraction,
                                               lower=0.0, upper=0.5)
        if isinstance(self.n_holes, bool) or int(self.n_holes) != self.n_holes or self.n_holes < 0:
            raise ValidationError(f"n_holes = {self.n_holes!r} must be an integer >= 0")
        lo, hi = self.hole_radius_m
        if not 0 < lo <= hi:
            raise ValidationError(f"hole_radius_m = ({lo:g}, {hi:g}) m is not an interval > 0")
        _nonneg("occlusion_margin_m", self.occlusion_margin_m, "m")
        _nonneg("wrinkle_amplitude_m", self.wrinkle_amplitude_m, "m")

    def surface(self, instance: PackageInstance, x: np.ndarray, y: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Deform flat envelope coordinates into the sagging surface (Eq. P8).

        Beyond the cup lip of edge j (``w = p · v_j > d_c``) the overhang is a rigid
        link hinged at the lip at angle θ_j^s(0): a material point at ``w`` moves to
        ``d_c + (w - d_c) cos θ`` outward and ``(w - d_c) sin θ`` down.

        Parameters
        ----------
        instance : PackageInstance
        x, y : ndarray, shape (N,)
            Material coordinates in the TCP x-y plane, m.

        Returns
        -------
        x, y, z : ndarray, shape (N,)
            Surface points in the TCP frame, m (z > 0 below the suction face).
        """
        dirs = instance.spec.edge_directions[:, :2]
        pts = np.column_stack([x, y])
        z = np.zeros(len(x))
        for j in range(len(dirs)):
            s = np.maximum(pts @ dirs[j] - instance.cup_reach_m[j], 0.0)
            th = instance.sag0_rad[j]
            pts = pts - np.outer(s * (1.0 - np.cos(th)), dirs[j])
            z = z + s * np.sin(th)
        return pts[:, 0], pts[:, 1], z

    def capture(self, instance: PackageInstance, rng: np.random.Generator) -> np.ndarray:
        """Point cloud of the envelope top of a package hanging level and at rest.

        Parameters
        ----------
        instance : PackageInstance
            The package on the gripper (its ``sag0_rad`` shapes the surface).
        rng : numpy.random.Generator
            Noise source.

        Returns
        -------
        ndarray, shape (N, 3)
            Points in the TCP frame, m.
        """
        spec = instance.spec
        half = spec.envelope_m / 2
        c = -spec.grasp_point_m
        nx = int(np.ceil(spec.envelope_m[0] / self.pitch_m))
        ny = int(np.ceil(spec.envelope_m[1] / self.pitch_m))
        gx = c[0] - half[0] + (np.arange(nx) + 0.5) * spec.envelope_m[0] / nx
        gy = c[1] - half[1] + (np.arange(ny) + 0.5) * spec.envelope_m[1] / ny
        X, Y = (a.ravel() for a in np.meshgrid(gx, gy, indexing="ij"))
        jitter = 0.25 * self.pitch_m
        X = X + rng.uniform(-jitter, jitter, X.size)
        Y = Y + rng.uniform(-jitter, jitter, Y.size)
        cups = instance.gripper.cup_positions_m[:, :2]
        pad = instance.gripper.cup_radius_m + self.occlusion_margin_m
        lo, hi = cups.min(axis=0) - pad, cups.max(axis=0) + pad
        keep = ~((X > lo[0]) & (X < hi[0]) & (Y > lo[1]) & (Y < hi[1]))
        for _ in range(int(self.n_holes)):
            cx = rng.uniform(c[0] - half[0], c[0] + half[0])
            cy = rng.uniform(c[1] - half[1], c[1] + half[1])
            rad = rng.uniform(*self.hole_radius_m)
            keep &= (X - cx) ** 2 + (Y - cy) ** 2 > rad**2
        X, Y = X[keep], Y[keep]
        x, y, z = self.surface(instance, X, Y)
        if self.wrinkle_amplitude_m > 0:
            for _ in range(3):
                k = 2 * np.pi / rng.uniform(0.03, 0.08)
                phi = rng.uniform(0, 2 * np.pi)
                ang = rng.uniform(0, np.pi)
                z = z + self.wrinkle_amplitude_m / np.sqrt(3) * np.sin(
                    k * (X * np.cos(ang) + Y * np.sin(ang)) + phi)
        n = x.size
        x = x + self.lateral_sd_m * rng.standard_normal(n)
        y = y + self.lateral_sd_m * rng.standard_normal(n)
        z = z + self.depth_sd_m * rng.standard_normal(n)
        out = rng.random(n) < self.outlier_fraction
        k = int(out.sum())
        z[out] += rng.choice([-1.0, 1.0], size=k) * rng.uniform(0.005, 0.04, size=k)
        return np.column_stack([x, y, z])


@dataclass(frozen=True)
class MotionCapture:
    """Edge curvatures from motion-capture markers at 240 Hz.

    Parameters
    ----------
    noise_sd_rad : float, default 0.008
        White noise of each frame's curvature, rad (markers ±0.2 mm over a 6 cm strip
        give about 0.005 rad; the strip fit adds the rest).
    bias_sd_rad : float, default 0.004
        Per-run, per-edge constant offset, rad (marker placement).
    rate_hz : float, default 240
        Frame rate, Hz.
    """

    noise_sd_rad: float = 0.008
    bias_sd_rad: float = 0.004
    rate_hz: float = MOCAP_RATE_HZ

    def __post_init__(self) -> None:
        _nonneg("noise_sd_rad", self.noise_sd_rad, "rad")
        _nonneg("bias_sd_rad", self.bias_sd_rad, "rad")
        check_positive("rate_hz", self.rate_hz, unit="Hz")

    def measure(self, curvature: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Noisy curvatures of one run.

        Parameters
        ----------
        curvature : ndarray, shape (T, 4)
            True θ_j at the MoCap frames, rad (NaN rows stay NaN).
        rng : numpy.random.Generator

        Returns
        -------
        ndarray, shape (T, 4)
        """
        th = np.asarray(curvature, dtype=np.float64)
        if th.ndim != 2:
            raise ShapeError.expected("curvature", th.shape, "(T, 4)")
        bias = self.bias_sd_rad * rng.standard_normal(th.shape[1])
        return th + bias + self.noise_sd_rad * rng.standard_normal(th.shape)

    def marker_clouds(
        self,
        instance: PackageInstance,
        curvature: np.ndarray,
        rng: np.random.Generator,
        *,
        pitch_m: float = 0.04,
        visible: float = 0.7,
        noise_m: float = 3e-4,
    ) -> list[np.ndarray]:
        """Unlabelled marker clouds of the envelope top, one per frame, TCP frame, m.

        Markers sit on a square grid of ``pitch_m`` over the envelope (at a random
        offset, the same for every frame of the run). In the quarter
        plane facing edge j the surface drops at the frame's θ_j beyond the cup lip
        (``z = tan θ_j · (r - d_c,j)``, z down into the package, r the distance from the
        grasp centre), the shape whose Eq. 1 regression with sector regions returns θ_j.
        Each marker is seen in a frame with probability ``visible`` (occlusion) and
        carries isotropic noise of ``noise_m``. Frames whose curvature is NaN (after a
        drop) have no markers.

        Parameters
        ----------
        instance : PackageInstance
            The package on the gripper (envelope size, grasp point, cup reach).
        curvature : ndarray, shape (T, 4)
            θ_j per frame, rad (for example the true dynamic curvature of a run).
        rng : numpy.random.Generator

        Returns
        -------
        list of ndarray, shape (K_t, 3)
        """
        th = np.asarray(curvature, dtype=np.float64)
        if th.ndim != 2 or th.shape[1] != 4:
            raise ShapeError.expected("curvature", th.shape, "(T, 4)")
        spec = instance.spec
        half = spec.envelope_m / 2
        gx, gy = spec.grasp_point_m
        # the grid sits at a random sub-pitch offset: markers glued by hand, and no
        # marker exactly on a diagonal between two edges' sectors
        ox, oy = rng.uniform(0.1, 0.9, 2) * pitch_m
        xs = np.arange(-half[0] + ox, half[0], pitch_m) - gx
        ys = np.arange(-half[1] + oy, half[1], pitch_m) - gy
        grid = np.array([(x, y) for x in xs for y in ys])  # grasp-centred, TCP x-y, m
        dirs = spec.edge_directions[:, :2]
        along = grid @ dirs.T
        quadrant = np.argmax(along, axis=1)
        r = np.hypot(grid[:, 0], grid[:, 1])
        reach = np.asarray(instance.cup_reach_m)[quadrant]
        drop = np.clip(r - reach, 0.0, None)
        out = []
        for row in th:
            if not np.isfinite(row).all():
                out.append(np.empty((0, 3)))
                continue
            z = np.tan(row[quadrant]) * drop
            pts = np.column_stack([grid, z]) + noise_m * rng.standard_normal((len(grid), 3))
            out.append(pts[rng.random(len(grid)) < visible])
        return out


@dataclass(frozen=True)
class MassSensor:
    """Payload mass estimated from the joint torque sensors after pickup.

    ``m̂ = m (1 + ε_r) + ε_a`` with ``ε_r ~ N(0, relative_sd)``, ``ε_a ~ N(0, absolute_sd_kg)``.

    Parameters
    ----------
    relative_sd : float, default 0.025
        Relative standard deviation (torque-sensor load identification: 2-3 %).
    absolute_sd_kg : float, default 0.010
        Absolute standard deviation, kg (offset drift of the sensors).
    """

    relative_sd: float = 0.025
    absolute_sd_kg: float = 0.010

    def __post_init__(self) -> None:
        _nonneg("relative_sd", self.relative_sd, "")
        _nonneg("absolute_sd_kg", self.absolute_sd_kg, "kg")

    def measure(self, mass_kg: float, rng: np.random.Generator) -> float:
        """One estimate, kg (at least 1 g)."""
        m = float(mass_kg)
        est = m * (1.0 + self.relative_sd * rng.standard_normal()) + (
            self.absolute_sd_kg * rng.standard_normal())
        return max(est, 1e-3)


@dataclass(frozen=True)
class WrenchSensor:
    """External wrench at the TCP estimated from the joint torques, tool axes.

    Parameters
    ----------
    force_sd_n : float, default 1.0
        Standard deviation of each force component, N.
    moment_sd_nm : float, default 0.1
        Standard deviation of each moment component, N·m.
    """

    force_sd_n: float = 1.0
    moment_sd_nm: float = 0.1

    def __post_init__(self) -> None:
        _nonneg("force_sd_n", self.force_sd_n, "N")
        _nonneg("moment_sd_nm", self.moment_sd_nm, "N·m")

    def measure(self, wrench: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Noisy wrench of one run.

        Parameters
        ----------
        wrench : ndarray, shape (T, 6)
            True force (N) and moment (N·m) of the package on the gripper, tool axes.

        Returns
        -------
        ndarray, shape (T, 6)
        """
        w = np.asarray(wrench, dtype=np.float64)
        if w.ndim != 2 or w.shape[1] != 6:
            raise ShapeError.expected("wrench", w.shape, "(T, 6)")
        sd = np.array([self.force_sd_n] * 3 + [self.moment_sd_nm] * 3)
        return w + sd * rng.standard_normal(w.shape)
