"""Fit the testbed's swing model to a real motion-capture recording.

The recordings in ``../shared/data/mocap-rros`` track the rigid disc inside the envelope
(``object_pos``) and the suction tool (pose, velocity, acceleration). Expressed in the
tool frame, the disc's displacement from its rest position *is* the content swing. This
module drives the pendulum of :mod:`fosplan.testbed.swing` with the recorded tool motion
and fits four numbers by least squares on the simulated against the measured
displacement: the pivot length L, the static gain ρ = m g L / (k + m g L), the small-swing
natural frequency f and the damping ratio ζ. It is the seed of the testbed's calibration
(``docs/testbed.md``, "Calibration against the recordings").

Frames: the recordings' world is y-up, and in the tool frame the package hangs along
-y. The fit works in a *hang frame* whose z axis points along the package axis (like the
TCP z axis of the cell) and whose x axis is the tool x axis.
"""

from __future__ import annotations

import logging
from dataclasses import asdict, dataclass
from typing import Any, Final

import numpy as np

from fosplan.core.checks import as_array, readonly
from fosplan.core.numerics import ForwardDifferences
from fosplan.data.mocap import MocapRun
from fosplan.errors import ValidationError
from fosplan.testbed.pendulum import SwingParameters, ToolDrive
from fosplan.testbed.sag import GRAVITY_M_S2
from fosplan.testbed.swing import DEFAULT_SUBSTEPS, simulate_swing, static_equilibrium

__all__ = [
    "FIT_BOUNDS",
    "REPLAY_BOUNDS",
    "REPLAY_EDGE_DIRECTIONS",
    "MocapReplayData",
    "MocapSwingData",
    "ReplayParameters",
    "SwingFit",
    "fit_swing",
    "mocap_drive",
    "replay_curvature",
    "replay_data",
]

logger = logging.getLogger(__name__)

#: Bounds of the fitted parameters (L m, ρ, f / f_max, ζ); f_max is the natural
#: frequency of a point mass on the same pendulum.
FIT_BOUNDS: Final = (np.array([0.01, 0.02, 0.05, 0.01]), np.array([0.30, 0.98, 0.999, 5.0]))


@dataclass(frozen=True, eq=False)
class MocapSwingData:
    """A recording prepared for the swing fit (hang frame, arrays read-only).

    Parameters
    ----------
    name : str
        Run name.
    rate_hz : float
        Frame rate, Hz.
    t : ndarray, shape (N,)
        Frame times, s.
    drive : ToolDrive
        Tool motion in hang-frame axes (B = 1).
    displacement : ndarray, shape (N, 3)
        Measured content displacement from rest, hang frame, m.
    rest_m : ndarray, shape (3,)
        Rest position of the content relative to the tool origin, hang frame, m.
    mass_kg : float
        Total mass of the package, kg.
    """

    name: str
    rate_hz: float
    t: np.ndarray
    drive: ToolDrive
    displacement: np.ndarray
    rest_m: np.ndarray
    mass_kg: float


def mocap_drive(run: MocapRun, *, up_world: tuple[float, float, float] = (0.0, 1.0, 0.0),
                package_axis: tuple[float, float, float] = (0.0, -1.0, 0.0),
                rest_frames: int = 10, window_s: tuple[float, float] | None = None
                ) -> MocapSwingData:
    """Tool drive and measured swing of a recording, in the hang frame.

    Parameters
    ----------
    run : MocapRun
        The recording.
    up_world : tuple of float, default (0, 1, 0)
        World direction opposite to gravity (the recordings are y-up).
    package_axis : tuple of float, default (0, -1, 0)
        Direction from the tool towards the package, tool frame (the recordings: -y).
    rest_frames : int, default 10
        Frames averaged for the rest position (the package hangs still at the start).
    window_s : (float, float), optional
        Keep only frames with ``t0 <= t <= t1``; the fit then starts at rest at t0.
    """
    if not isinstance(run, MocapRun):
        raise ValidationError(f"run must be a MocapRun, got {type(run).__name__}")
    n = as_array("package_axis", package_axis, (3,))
    n = n / np.linalg.norm(n)
    x = np.array([1.0, 0.0, 0.0]) - n[0] * n
    if np.linalg.norm(x) < 1e-6:
        raise ValidationError("package_axis is parallel to the tool x axis; the hang frame "
                              "needs another x axis")
    x = x / np.linalg.norm(x)
    C = np.stack([x, np.cross(n, x), n])          # rows: hang axes in tool coordinates
    up = as_array("up_world", up_world, (3,))
    g = -GRAVITY_M_S2 * up / np.linalg.norm(up)
    sel = np.ones(run.n_frames, dtype=bool)
    if window_s is not None:
        t0, t1 = (float(v) for v in window_s)
        sel = (run.t >= t0) & (run.t <= t1)
        if sel.sum() < max(rest_frames, 2) + 1:
            raise ValidationError(f"window_s = ({t0:g}, {t1:g}) s keeps {int(sel.sum())} frames "
                                  f"of run {run.name!r}; too few")
    R = run.tool_rotation().as_matrix()[sel]      # tool -> world
    Rh = R @ C.T                                  # hang axes in world coordinates
    rel = np.einsum("nji,nj->ni", R, run.object_pos[sel] - run.tool_pos[sel]) @ C.T
    k = max(int(rest_frames), 1)
    rest = rel[:k].mean(axis=0)
    drive = ToolDrive.from_rotations(run.frame_rate_hz, Rh[None], run.tool_acc[sel][None, :, :3],
                                     run.tool_vel[sel][None, :, 3:], run.tool_acc[sel][None, :, 3:],
                                     g)
    return MocapSwingData(run.name, run.frame_rate_hz, readonly(run.t[sel] - run.t[sel][0]),
                          drive, readonly(rel - rest), readonly(rest), run.mass_kg)


def _simulate_rows(
    data: MocapSwingData, L: np.ndarray, rho: np.ndarray, xf: np.ndarray, zeta: np.ndarray
) -> tuple[SwingParameters, ToolDrive, object, np.ndarray]:
    """Simulate B pendulums driven by one recording, one per parameter row.

    L: pivot length (m); ρ: static gain; xf: frequency as a fraction of the point-mass
    limit f_max; ζ: damping ratio; each of shape (B,). Each pendulum starts at rest in
    its static equilibrium, placed so that the content's rest position is the
    recording's. Returns the parameters, the drive, the trajectory and the unit
    rest direction of each rod, shape (B, 3).
    """
    B = L.shape[0]
    m = np.full(B, data.mass_kg)
    mgl = m * GRAVITY_M_S2 * L
    k = mgl * (1.0 / rho - 1.0)
    inertia = m * L**2 * (1.0 / xf**2 - 1.0)        # f = xf * f_max
    c = 2.0 * zeta * np.sqrt((k + mgl) * (m * L**2 + inertia))
    rep = lambda a: np.repeat(a, B, axis=0)  # noqa: E731
    drive = ToolDrive(data.rate_hz, rep(data.drive.gravity), rep(data.drive.linear_acceleration),
                      rep(data.drive.angular_velocity), rep(data.drive.angular_acceleration))
    inert = np.column_stack([inertia, inertia, 2.0 * inertia])
    zeros = np.zeros(B, dtype=bool)
    p = SwingParameters(m, np.zeros((B, 3)), L, inert, np.column_stack([k, k]),
                        np.column_stack([c, c]), zeros)
    a, b = static_equilibrium(p, drive.gravity[:, 0]).T
    u0 = np.column_stack([np.sin(a) * np.cos(b), np.sin(b), np.cos(a) * np.cos(b)])
    p = SwingParameters(m, data.rest_m[None, :] - L[:, None] * u0, L, inert,
                        p.stiffness_nm_rad, p.damping_nms_rad, zeros)
    tr = simulate_swing(p, drive, substeps=DEFAULT_SUBSTEPS, store_every=DEFAULT_SUBSTEPS)
    return p, drive, tr, u0


def _batch(data: MocapSwingData, X: np.ndarray) -> np.ndarray:
    """Simulated displacement for parameter rows X = (L, ρ, f/f_max, ζ), shape (B, N, 3)."""
    X = np.atleast_2d(np.asarray(X, dtype=np.float64))
    L, rho, xf, zeta = X.T
    _, _, tr, u0 = _simulate_rows(data, L, rho, xf, zeta)
    a, b = tr.angle[..., 0], tr.angle[..., 1]
    u = np.stack([np.sin(a) * np.cos(b), np.sin(b), np.cos(a) * np.cos(b)], axis=-1)
    return L[:, None, None] * (u - u0[:, None, :])


@dataclass(frozen=True)
class SwingFit:
    """Result of :func:`fit_swing` (all lengths in m).

    Parameters
    ----------
    run : str
    mass_kg : float
    pivot_length_m : float
        L.
    static_gain : float
        ρ = m g L / (k + m g L): swing per rad of tilt at rest.
    natural_frequency_hz : float
        Small-swing natural frequency, Hz.
    damping_ratio : float
        ζ.
    stiffness_nm_rad : float
        k = m g L (1/ρ - 1), N·m/rad.
    inertia_kgm2 : float
        Content inertia about the swing axes through its centre of mass, kg·m^2.
    rms_error_m : float
        Root-mean-square of simulated minus measured displacement (3 components), m.
    rms_signal_m : float
        Root-mean-square of the measured displacement (the error of predicting no swing), m.
    explained : float
        1 - (rms_error / rms_signal)^2.
    n_frames : int
    n_evaluations : int
        Batched simulations used.
    converged : bool
    message : str
    """

    run: str
    mass_kg: float
    pivot_length_m: float
    static_gain: float
    natural_frequency_hz: float
    damping_ratio: float
    stiffness_nm_rad: float
    inertia_kgm2: float
    rms_error_m: float
    rms_signal_m: float
    explained: float
    n_frames: int
    n_evaluations: int
    converged: bool
    message: str

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return asdict(self)


def fit_swing(run: MocapRun | MocapSwingData, *, x0: np.ndarray | None = None,
              max_nfev: int = 30, window_s: tuple[float, float] | None = None) -> SwingFit:
    """Fit L, ρ, f and ζ of the swing to one recording by least squares.

    A coarse grid (64 parameter sets in one batched simulation) picks the start unless
    ``x0`` is given; then a trust-region least-squares fit (scipy ``least_squares``)
    refines it. Each residual evaluation simulates the point and its four forward-
    difference perturbations in one batch, so the Jacobian comes for free.

    Parameters
    ----------
    run : MocapRun or MocapSwingData
        The recording (prepared with :func:`mocap_drive` defaults if a MocapRun).
    x0 : ndarray, shape (4,), optional
        Start (L m, ρ, f/f_max, ζ).
    max_nfev : int, default 30
        Budget of residual evaluations.
    window_s : (float, float), optional
        Passed to :func:`mocap_drive`.

    Returns
    -------
    SwingFit
    """
    from scipy.optimize import least_squares

    data = run if isinstance(run, MocapSwingData) else mocap_drive(run, window_s=window_s)
    meas = data.displacement
    n_eval = 0
    lo, hi = FIT_BOUNDS
    if x0 is None:
        grid = np.array([(L, rho, xf, z) for L in (0.04, 0.07) for rho in (0.3, 0.5, 0.7, 0.85)
                         for xf in (0.4, 0.75) for z in (0.1, 0.3, 1.0, 2.5)])
        err = ((_batch(data, grid) - meas[None]) ** 2).mean(axis=(1, 2))
        n_eval += 1
        start = grid[int(np.argmin(err))]
    else:
        start = np.clip(as_array("x0", x0, (4,)), lo, hi)

    # One batched simulation of x and its four forward steps (a batch of 5 costs about
    # as much as one run) gives the residuals and their Jacobian.
    fd = ForwardDifferences(lambda X: _batch(data, X).reshape(5, -1) - meas.ravel()[None],
                            hi, min_step=1e-5)
    sol = least_squares(fd.residuals, start, jac=fd.jacobian, bounds=(lo, hi),
                        max_nfev=int(max_nfev), x_scale=np.array([0.01, 0.1, 0.1, 0.1]))
    L, rho, xf, zeta = (float(v) for v in sol.x)
    m = data.mass_kg
    mgl = m * GRAVITY_M_S2 * L
    k = mgl * (1.0 / rho - 1.0)
    inertia = m * L**2 * (1.0 / xf**2 - 1.0)
    f = float(np.sqrt((k + mgl) / (m * L**2 + inertia)) / (2 * np.pi))
    rms_err = float(np.sqrt(np.mean(sol.fun**2)))
    rms_sig = float(np.sqrt(np.mean(meas**2)))
    fit = SwingFit(run=data.name, mass_kg=m, pivot_length_m=L, static_gain=rho,
                   natural_frequency_hz=f, damping_ratio=zeta, stiffness_nm_rad=float(k),
                   inertia_kgm2=float(inertia), rms_error_m=rms_err, rms_signal_m=rms_sig,
                   explained=1.0 - (rms_err / rms_sig) ** 2 if rms_sig > 0 else 0.0,
                   n_frames=int(meas.shape[0]), n_evaluations=n_eval + fd.n_evaluations,
                   converged=bool(sol.status > 0), message=str(sol.message))
    logger.info("swing fit %s: L %.3f m, rho %.2f, f %.2f Hz, zeta %.2f, rms %.2f mm of %.2f mm",
                data.name, L, rho, f, zeta, rms_err * 1e3, rms_sig * 1e3)
    return fit


# --------------------------------------------------------------------------- curvature replay

#: Edge directions v_1..v_4 of the perception layout of the recordings
#: (``fosplan.perception.mocap.MocapLayout`` defaults: tool +x, -z, -x, +z), in the hang
#: frame of :func:`mocap_drive` (x = tool x, y = tool z, z = tool -y, the package axis).
REPLAY_EDGE_DIRECTIONS: Final = readonly(np.array(
    [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]))

#: Bounds of the curvature-replay parameters in the fit's coordinates
#: (ρ, f / f_max, ζ, c_sag rad/N, swing gain g).
REPLAY_BOUNDS: Final = (np.array([0.02, 0.05, 0.02, 0.0, -3.0]),
                        np.array([0.98, 0.999, 8.0, 0.2, 3.0]))


@dataclass(frozen=True)
class ReplayParameters:
    """Parameters of the testbed's curvature model for one kind of package.

    Parameters
    ----------
    natural_frequency_hz : float
        Small-swing natural frequency with the tool level, Hz (> 0, below the
        point-mass frequency ``sqrt(g / (ρ L)) / 2π``).
    damping_ratio : float
        ζ of the swing (> 0).
    static_gain : float
        ρ = m g L / (k + m g L): swing per rad of tilt at rest, in (0, 1) (Eq. P7).
    sag_compliance_rad_n : float
        c: load number per newton of axial load, rad/N (>= 0), so that the overhang's
        load number is ``β = c m g`` (Eq. P3 gives ``c = (1 - τ) l_o² / (γ K_Θ D P)``).
    pivot_length_m : float, default 0.05
        L, m (> 0): pivot to the content's centre of mass.
    swing_gain : float, default 1.0
        g: curvature change per rad of swing projected on the edge (Eq. C3 has g = 1;
        |g| <= 10). Negative when the content flattens the edge it moves towards (a
        flat disc in a loose mailer, ``docs/testbed.md``, "Calibration on real
        recordings").
    """

    natural_frequency_hz: float
    damping_ratio: float
    static_gain: float
    sag_compliance_rad_n: float
    pivot_length_m: float = 0.05
    swing_gain: float = 1.0

    def __post_init__(self) -> None:
        L = float(self.pivot_length_m)
        rho = float(self.static_gain)
        checks = {"natural_frequency_hz": ("Hz", self.natural_frequency_hz > 0),
                  "damping_ratio": ("", self.damping_ratio > 0),
                  "pivot_length_m": ("m", L > 0),
                  "sag_compliance_rad_n": ("rad/N", self.sag_compliance_rad_n >= 0),
                  "swing_gain": ("", abs(self.swing_gain) <= 10)}
        for name, (unit, ok) in checks.items():
            if not ok or not np.isfinite(float(getattr(self, name))):
                raise ValidationError(f"{name} = {getattr(self, name)!r} {unit} is out of range "
                                      "(must be finite and > 0; c >= 0; |g| <= 10)")
        if not 0 < rho < 1:
            raise ValidationError.out_of_range("static_gain", rho, lower=0.0, upper=1.0)
        f_max = self.point_mass_frequency_hz
        if self.natural_frequency_hz >= f_max:
            raise ValidationError(
                f"natural_frequency_hz = {self.natural_frequency_hz:g} Hz exceeds {f_max:.4g} Hz, "
                f"the frequency of a point mass on a {L:g} m pendulum with static gain {rho:g}")

    @property
    def point_mass_frequency_hz(self) -> float:
        """f_max = sqrt(g / (ρ L)) / 2π, Hz: the natural frequency with no content inertia."""
        return float(np.sqrt(GRAVITY_M_S2 / (self.static_gain * self.pivot_length_m))
                     / (2 * np.pi))

    def to_vector(self) -> np.ndarray:
        """Fit coordinates (ρ, f / f_max, ζ, c_sag, g), shape (5,)."""
        return np.array([self.static_gain, self.natural_frequency_hz / self.point_mass_frequency_hz,
                         self.damping_ratio, self.sag_compliance_rad_n, self.swing_gain])

    @classmethod
    def from_vector(cls, x: np.ndarray, pivot_length_m: float = 0.05) -> ReplayParameters:
        """Inverse of :meth:`to_vector` for a pivot length L, m."""
        rho, xf, zeta, c, g = (float(v) for v in as_array("x", x, (5,)))
        f_max = np.sqrt(GRAVITY_M_S2 / (rho * pivot_length_m)) / (2 * np.pi)
        return cls(float(xf * f_max), zeta, rho, c, float(pivot_length_m), g)

    def to_dict(self) -> dict[str, float]:
        """JSON-ready dict."""
        return {k: float(v) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: Any) -> ReplayParameters:
        """Inverse of :meth:`to_dict`; unknown keys are rejected."""
        if not isinstance(d, dict):
            raise ValidationError(
                f"replay parameters must be a JSON object, got {type(d).__name__}")
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValidationError(
                f"unknown replay-parameter keys {unknown}; valid: {sorted(known)}")
        return cls(**{k: float(v) for k, v in d.items()})


@dataclass(frozen=True, eq=False)
class MocapReplayData:
    """A recording prepared for the curvature replay.

    Parameters
    ----------
    swing : MocapSwingData
        Tool drive, rest position and mass in the hang frame (:func:`mocap_drive`).
    wall_spacing_m : ndarray, shape (4,)
        Envelope size along each edge direction, m (the first envelope dimension lies
        along tool x, the second along tool z, as the markers show).
    """

    swing: MocapSwingData
    wall_spacing_m: np.ndarray

    @property
    def n_frames(self) -> int:
        """Number of frames N."""
        return int(self.swing.t.shape[0])


def replay_data(run: MocapRun) -> MocapReplayData:
    """Prepare a recording for :func:`replay_curvature` (the whole run, rest at its start)."""
    swing = mocap_drive(run)
    ex, ez = run.envelope_m
    spacing = np.array([ex, ez, ex, ez], dtype=np.float64)
    return MocapReplayData(swing, readonly(spacing))


def replay_batch(data: MocapReplayData, X: np.ndarray, pivot_length_m: float) -> np.ndarray:
    """Testbed curvature θ_j for rows X = (ρ, f/f_max, ζ, c_sag, g), shape (B, N, 4), rad."""
    from fosplan.testbed.interface import EdgeModel, edge_curvature
    from fosplan.testbed.loads import content_loads

    X = np.atleast_2d(np.asarray(X, dtype=np.float64))
    rho, xf, zeta, csag, gain = X.T
    sw = data.swing
    B = X.shape[0]
    L = np.full(B, float(pivot_length_m))
    m = np.full(B, sw.mass_kg)
    zeros = np.zeros(B, dtype=bool)
    p, drive, tr, _ = _simulate_rows(sw, L, rho, xf, zeta)
    loads = content_loads(p, drive, tr)
    beta = csag * m * GRAVITY_M_S2
    edges = EdgeModel(
        load_number=np.repeat(beta[:, None], 4, axis=1),
        hanging_share=np.zeros((B, 4)), hinge_stiffness_nm_rad=np.zeros((B, 4)),
        sheet_rigidity_nm2=np.zeros((B, 4)),
        directions=np.repeat(np.asarray(REPLAY_EDGE_DIRECTIONS)[None], B, axis=0),
        wall_spacing_m=np.repeat(data.wall_spacing_m[None], B, axis=0),
        content_center_m=np.repeat(sw.rest_m[None], B, axis=0), mass_kg=m, rigid=zeros)
    theta = edge_curvature(edges, loads).curvature                    # Eq. C3, gain 1
    swing = np.arcsin(np.clip(np.einsum("bnk,jk->bnj", loads.rod, REPLAY_EDGE_DIRECTIONS),
                              -1.0, 1.0))
    return theta + (gain[:, None, None] - 1.0) * swing


def replay_curvature(run: MocapRun | MocapReplayData, params: ReplayParameters) -> np.ndarray:
    """Testbed edge curvature along a real recording's tool motion, shape (N, 4), rad.

    The pendulum of :mod:`fosplan.testbed.swing` (mass of the run, pivot length L,
    stiffness from ρ, isotropic content inertia from f, damper from ζ, Eq. S6) is driven
    by the recorded tool motion (:func:`mocap_drive`, hang frame) from static
    equilibrium at the first frame; the curvature is Eq. C1-C3 of ``docs/testbed.md``:
    ``θ_j = Θ(β λ ω_j) + g arcsin(u · v_j)`` with ``β = c m g`` on every edge, λ the
    axial load factor, ω_j the lever-rule share over the envelope's wall spacing and g
    the swing gain (1 in the cell).

    Edges: column j is the edge ``j + 1`` of the perception layout of the recordings
    (:data:`REPLAY_EDGE_DIRECTIONS`): tool +x, tool -z, tool -x, tool +z, i.e. the
    columns of ``fosplan.perception.mocap.mocap_curvature_series(run).theta``.

    Parameters
    ----------
    run : MocapRun or MocapReplayData
        The recording (prepared with :func:`replay_data` if a MocapRun).
    params : ReplayParameters

    Returns
    -------
    ndarray, shape (N, 4)
        θ_1..θ_4, rad. Compare its change from frame 0 with the measured change: the
        static offset of a real envelope (its shape at pickup) is not modelled here.
    """
    if not isinstance(params, ReplayParameters):
        raise ValidationError(f"params must be ReplayParameters, got {type(params).__name__}")
    data = run if isinstance(run, MocapReplayData) else replay_data(run)
    return readonly(replay_batch(data, params.to_vector()[None], params.pivot_length_m)[0])
