"""Physical packages of the virtual cell: hidden parameters, their prior, derived physics.

A :class:`~fosplan.core.PackageSpec` is what a real cell can observe (mass, size, grasp,
edges). The testbed adds what it cannot observe: the envelope's bending rigidity, how
tightly the content is packed, the damping of its swing, how well the envelope surface
seals and how the content's inertia departs from a uniform block. Those are
:class:`HiddenParameters`; :class:`PackagePrior` draws them for *any* observable package,
and :class:`PackageInstance` turns spec + hidden parameters + gripper into the quantities
the dynamics need (static sag per edge, hinge and swing stiffness, pivot, inertia).

Every equation is derived in ``docs/testbed.md`` ("Package"); the numbers in comments
refer to its equations.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any, Final

import numpy as np

from fosplan.core import GripperSpec, PackageSpec
from fosplan.core._checks import as_array, check_positive, readonly
from fosplan.errors import ValidationError

__all__ = [
    "CALIBRATED_KINDS",
    "CONTENT_DENSITY_KG_M3",
    "ENVELOPE_MARGIN_M",
    "GRAVITY_M_S2",
    "PRB_GAMMA",
    "PRB_K_THETA",
    "TABLE_ONE_EDGE_DISTANCES_M",
    "TABLE_ONE_MASSES_KG",
    "HiddenParameters",
    "PackageInstance",
    "PackagePrior",
    "calibrated_defaults",
    "package_kind",
    "rigid_box",
    "sag_angle",
    "table_one",
]

logger = logging.getLogger(__name__)

#: Standard gravity, m/s^2 (CGPM 1901, exact by definition).
GRAVITY_M_S2: Final = 9.80665

#: Pseudo-rigid-body characteristic radius factor of a cantilever with an end force
#: (L. L. Howell, "Compliant Mechanisms", Wiley 2001, Sec. 5.1: gamma = 0.85).
PRB_GAMMA: Final = 0.85
#: Pseudo-rigid-body stiffness coefficient of the same cantilever (Howell 2001:
#: K_Theta = 2.65); the hinge stiffness is K = gamma K_Theta EI / l.
PRB_K_THETA: Final = 2.65

#: Density of the rigid content of the paper's packages, kg/m^3, used to give each
#: Table I package a content height (packed paper or books: 700-900 kg/m^3).
CONTENT_DENSITY_KG_M3: Final = 750.0
#: Gap between the content's footprint and the envelope edge on every side, m (a
#: mailer's seam allowance).
ENVELOPE_MARGIN_M: Final = 0.010

#: Masses of Table I of the paper, kg: training P1-P10 and evaluation P11-P19.
TABLE_ONE_MASSES_KG: Final = {"train": (1.150, 1.277, 1.500, 1.800), "eval": (1.200, 1.400, 1.600)}
#: Suction-cup-to-edge distances l_j of Table I, m.
TABLE_ONE_EDGE_DISTANCES_M: Final = (0.065, 0.090, 0.1025)

# Inverse of the large-deflection sag equation theta / cos(theta) = beta (Eq. P3),
# tabulated once; beta grows monotonically on [0, pi/2).
_THETA_GRID: Final = np.linspace(0.0, 1.5, 3001)
_BETA_GRID: Final = _THETA_GRID / np.cos(_THETA_GRID)


def sag_angle(beta: np.ndarray | float) -> np.ndarray:
    """Solve ``θ / cos θ = β`` for the large-deflection hinge angle θ (Eq. P3).

    Parameters
    ----------
    beta : float or ndarray
        Load number ``β = F l / K`` (dimensionless, >= 0; negative values give 0).

    Returns
    -------
    ndarray
        θ, rad, in [0, 1.5] (β beyond the table saturates at 1.5 rad).
    """
    b = np.clip(np.asarray(beta, dtype=np.float64), 0.0, _BETA_GRID[-1])
    return np.interp(b, _BETA_GRID, _THETA_GRID)


# --------------------------------------------------------------------------- hidden


@dataclass(frozen=True, eq=False)
class HiddenParameters:
    """What the method layer never sees of one physical package instance.

    Parameters
    ----------
    bending_rigidity_nm : float
        Flexural rigidity per unit width of the envelope sheet, ``D = E t^3 / 12``,
        N·m (> 0). Paperboard of 0.5-0.6 mm with E = 3-5 GPa gives 0.03-0.09 N·m.
    tightness : ndarray, shape (4,)
        Packing tightness per edge, dimensionless in [0, 1): the share of the load on
        edge j's overhang that the content carries by bearing directly on the gripped
        patch. 0 = loose (the whole share hangs from the envelope), near 1 = tight.
    damping_ratio : float
        Damping ratio ζ of the content swing (dimensionless, > 0).
    seal_quality : float
        Fraction of the nominal cup force ``ΔP·A`` that this envelope surface reaches
        with a flat, sealed cup (porosity, wrinkles), in (0, 1].
    inertia_factor : float
        Content inertia relative to a uniform solid block of the content's size (> 0).
    rigid : bool, default False
        A rigid box: no sag, no swing, full seal (``seal_quality`` is ignored).
    """

    bending_rigidity_nm: float
    tightness: np.ndarray
    damping_ratio: float
    seal_quality: float
    inertia_factor: float = 1.0
    rigid: bool = False

    def __post_init__(self) -> None:
        d = check_positive("bending_rigidity_nm", self.bending_rigidity_nm, unit="N·m")
        object.__setattr__(self, "bending_rigidity_nm", d)
        tau = np.asarray(self.tightness, dtype=np.float64)
        if tau.ndim == 0:
            tau = np.full(4, float(tau))
        tau = as_array("tightness", tau, (4,))
        if ((tau < 0) | (tau >= 1)).any():
            j = int(np.argmax((tau < 0) | (tau >= 1)))
            raise ValidationError.out_of_range(f"tightness[{j}]", tau[j], lower=0.0, upper=1.0)
        object.__setattr__(self, "tightness", tau)
        z = check_positive("damping_ratio", self.damping_ratio, unit="(dimensionless)")
        object.__setattr__(self, "damping_ratio", z)
        s = check_positive("seal_quality", self.seal_quality, unit="(dimensionless)")
        if s > 1:
            raise ValidationError.out_of_range("seal_quality", s, lower=0.0, upper=1.0)
        object.__setattr__(self, "seal_quality", s)
        f = check_positive("inertia_factor", self.inertia_factor, unit="(dimensionless)")
        object.__setattr__(self, "inertia_factor", f)
        if not isinstance(self.rigid, bool | np.bool_):
            raise ValidationError(f"rigid = {self.rigid!r} must be a bool")
        object.__setattr__(self, "rigid", bool(self.rigid))

    def to_dict(self) -> dict[str, Any]:
        """JSON form (the ``"testbed"`` section of a package file)."""
        return {
            "bending_rigidity_nm": self.bending_rigidity_nm,
            "tightness": self.tightness.tolist(),
            "damping_ratio": self.damping_ratio,
            "seal_quality": self.seal_quality,
            "inertia_factor": self.inertia_factor,
            "rigid": self.rigid,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> HiddenParameters:
        """Inverse of :meth:`to_dict`; unknown keys are rejected."""
        if not isinstance(d, Mapping):
            raise ValidationError(f"hidden parameters must be a JSON object, got {type(d)}")
        known = {"bending_rigidity_nm", "tightness", "damping_ratio", "seal_quality",
                 "inertia_factor", "rigid"}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValidationError(
                f"unknown hidden-parameter keys {unknown}; valid: {sorted(known)}")
        missing = sorted({"bending_rigidity_nm", "tightness", "damping_ratio",
                          "seal_quality"} - set(d))
        if missing:
            raise ValidationError(f"hidden parameters lack {missing}")
        return cls(**d)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, HiddenParameters):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]


# --------------------------------------------------------------------------- prior

#: Package kinds with defaults fitted to real recordings (``testbed/calibrated/KIND.json``,
#: written by ``fosplan calibrate``): kind -> (envelope sides m, tolerance m, mass bound kg).
#: "mailer-envelope": a 0.254 x 0.3048 m mailer (either way round, ±2 cm) below 0.7 kg,
#: the packages of the ``mocap-rros`` recordings (0.31-0.59 kg).
CALIBRATED_KINDS: Final = {"mailer-envelope": ((0.254, 0.3048), 0.02, 0.7)}


def calibrated_defaults(kind: str) -> dict[str, Any]:
    """The shipped calibration file of a package kind (parameters, errors, split, command).

    Parameters
    ----------
    kind : str
        One of :data:`CALIBRATED_KINDS`.

    Returns
    -------
    dict
        The parsed JSON (``docs/testbed.md``, "Calibration on real recordings").
    """
    from importlib.resources import files

    if kind not in CALIBRATED_KINDS:
        raise ValidationError(f"unknown package kind {kind!r}; valid: {sorted(CALIBRATED_KINDS)}")
    text = files("fosplan.testbed").joinpath("calibrated", f"{kind}.json").read_text("utf-8")
    return json.loads(text)


def package_kind(spec: PackageSpec) -> str | None:
    """The calibrated kind a package belongs to, or None (see :data:`CALIBRATED_KINDS`)."""
    env = sorted(float(v) for v in spec.envelope_m[:2])
    for kind, (sides, tol, mass_max) in CALIBRATED_KINDS.items():
        if spec.mass_kg < mass_max and all(abs(a - b) <= tol
                                           for a, b in zip(env, sorted(sides), strict=True)):
            return kind
    return None


def _identity_seed(spec: PackageSpec, salt: int) -> int:
    """A stable 64-bit seed from a package's description (name included) and a salt."""
    text = json.dumps({"package": spec.to_dict(), "salt": int(salt)}, sort_keys=True)
    return int.from_bytes(hashlib.sha256(text.encode("utf-8")).digest()[:8], "little")


@dataclass(frozen=True)
class PackagePrior:
    """Distribution of the hidden parameters of any observable package.

    The *material* of a package (bending rigidity, damping, seal quality, inertia
    factor) belongs to the package itself: it is drawn from a generator seeded by the
    package's description and ``material_salt``, so every pickup of ``P8`` uses the
    same envelope. The *packing state* (tightness per edge) is drawn anew at every
    pickup from the caller's generator, as the paper repacked its packages between
    runs (Sec. VI-E).

    Parameters
    ----------
    rigidity_median_nm : float, default 0.04
        Median of the log-normal bending rigidity D, N·m (0.47 mm paperboard at
        E = 4.6 GPa: D = E t^3 / 12 = 0.040 N·m).
    rigidity_log_sd : float, default 0.05
        Standard deviation of ln D between packages (one board grade: ±5 %).
    tightness_mean : float, default 0.65
        Mean of the Beta-distributed packing tightness of a pickup (the paper's
        packages are "tightly packed", Sec. III-A).
    tightness_concentration : float, default 110.0
        α + β of that Beta distribution (110 gives a standard deviation of 0.045), fitted
        to the curvature spread of Table VI (``benchmarks/fit_packing_prior.py``).
    tightness_edge_sd : float, default 0.03
        Standard deviation of each edge's tightness about the pickup's value.
    damping_median : float, default 0.15
        Median of the log-normal damping ratio ζ of the swing: the paper's packages
        oscillate for several cycles (Sec. IV-B, Fig. 6: Model 2 tracks an envelope
        over the oscillation), which a swing that loses 85 % of its amplitude per cycle
        (ζ = 0.3) does not; at 0.15 it loses 61 % (docs/testbed.md, "Cell priors").
    damping_log_sd : float, default 0.2
        Standard deviation of ln ζ.
    seal_quality_range : tuple of float, default (0.90, 1.00)
        Bounds of the uniform seal quality.
    inertia_factor_range : tuple of float, default (0.9, 1.1)
        Bounds of the uniform inertia factor.
    material_salt : int, default 0
        Mixed into the material seed: another salt gives another population of
        envelopes for the same package descriptions.
    """

    rigidity_median_nm: float = 0.04
    rigidity_log_sd: float = 0.05
    tightness_mean: float = 0.65
    tightness_concentration: float = 110.0
    tightness_edge_sd: float = 0.03
    damping_median: float = 0.15
    damping_log_sd: float = 0.2
    seal_quality_range: tuple[float, float] = (0.90, 1.00)
    inertia_factor_range: tuple[float, float] = (0.9, 1.1)
    material_salt: int = 0

    def __post_init__(self) -> None:
        check_positive("rigidity_median_nm", self.rigidity_median_nm, unit="N·m")
        check_positive("rigidity_log_sd", self.rigidity_log_sd, unit="", strict=False)
        if not 0 < self.tightness_mean < 1:
            raise ValidationError.out_of_range("tightness_mean", self.tightness_mean,
                                               lower=0.0, upper=1.0)
        check_positive("tightness_concentration", self.tightness_concentration, unit="")
        check_positive("tightness_edge_sd", self.tightness_edge_sd, unit="", strict=False)
        check_positive("damping_median", self.damping_median, unit="")
        check_positive("damping_log_sd", self.damping_log_sd, unit="", strict=False)
        for name in ("seal_quality_range", "inertia_factor_range"):
            lo, hi = (float(v) for v in getattr(self, name))
            if not (0 < lo <= hi) or (name == "seal_quality_range" and hi > 1):
                raise ValidationError(f"{name} = ({lo:g}, {hi:g}) is not an interval in (0, "
                                      f"{'1' if name == 'seal_quality_range' else 'inf'}]")

    @classmethod
    def calibrated(cls, kind: str = "mailer-envelope", **overrides: Any) -> PackagePrior:
        """The prior with the damping fitted to real recordings of ``kind``.

        The damping median becomes the fitted ζ of :func:`calibrated_defaults`; the
        other fields keep their defaults (the recordings constrain neither the board's
        rigidity nor the packing). ``overrides`` set any field.
        """
        d = calibrated_defaults(kind)
        values: dict[str, Any] = {"damping_median": float(d["parameters"]["damping_ratio"])}
        values.update(overrides)
        return cls(**values)

    @classmethod
    def for_package(cls, spec: PackageSpec) -> PackagePrior:
        """:meth:`calibrated` for a package of a calibrated kind, the default prior else.

        The paper's 1.1-1.8 kg packages keep the default (ζ = 0.15): they oscillate.
        """
        kind = package_kind(spec)
        return cls() if kind is None else cls.calibrated(kind)

    def material(self, spec: PackageSpec) -> dict[str, float]:
        """The package-level draws of ``spec`` (deterministic for a given description).

        Returns
        -------
        dict
            ``bending_rigidity_nm``, ``damping_ratio``, ``seal_quality``, ``inertia_factor``.
        """
        rng = np.random.default_rng(_identity_seed(spec, self.material_salt))
        d = self.rigidity_median_nm * math.exp(self.rigidity_log_sd * rng.standard_normal())
        z = self.damping_median * math.exp(self.damping_log_sd * rng.standard_normal())
        s = float(rng.uniform(*self.seal_quality_range))
        f = float(rng.uniform(*self.inertia_factor_range))
        return {"bending_rigidity_nm": d, "damping_ratio": z, "seal_quality": s,
                "inertia_factor": f}

    def draw(self, spec: PackageSpec, rng: np.random.Generator, *, rigid: bool = False,
             overrides: Mapping[str, Any] | None = None) -> HiddenParameters:
        """Hidden parameters of one pickup of ``spec``.

        Parameters
        ----------
        spec : PackageSpec
            The observable package.
        rng : numpy.random.Generator
            Source of the packing state (tightness) of this pickup.
        rigid : bool, default False
            Draw a rigid box (the material draws are kept for the record).
        overrides : Mapping, optional
            Values that replace the draws, with the keys of
            :meth:`HiddenParameters.to_dict` (the ``"testbed"`` section of a package
            JSON file, which :meth:`PackageSpec.from_dict` accepts and ignores).
        """
        mat = self.material(spec)
        a = self.tightness_mean * self.tightness_concentration
        b = (1.0 - self.tightness_mean) * self.tightness_concentration
        tau = float(rng.beta(a, b))
        edges = np.clip(tau + self.tightness_edge_sd * rng.standard_normal(4), 0.0, 0.95)
        values: dict[str, Any] = {"tightness": edges, "rigid": rigid, **mat}
        if overrides is not None:
            if not isinstance(overrides, Mapping):
                raise ValidationError(
                    f"overrides must be a mapping, got {type(overrides).__name__}")
            unknown = sorted(set(overrides) - set(values))
            if unknown:
                raise ValidationError(f"unknown hidden-parameter keys {unknown}; valid: "
                                      f"{sorted(values)}")
            values.update(overrides)
        return HiddenParameters(**values)


# --------------------------------------------------------------------------- instance


@dataclass(frozen=True, eq=False)
class PackageInstance:
    """One physical package on the gripper: spec + hidden parameters + derived physics.

    Construction computes, from the observable geometry and the hidden parameters, the
    quantities of ``docs/testbed.md`` ("Package"). All derived arrays are read-only;
    edge arrays follow ``spec.edge_directions`` (edges 1..4).

    Parameters
    ----------
    spec : PackageSpec
        Observable description.
    hidden : HiddenParameters
        Hidden physical parameters.
    gripper : GripperSpec
        The gripper that holds the package (cup reach d_c per edge).

    Attributes
    ----------
    cup_reach_m : ndarray, shape (4,)
        d_c: grasp centre to the farthest cup lip along v_j, m.
    overhang_m : ndarray, shape (4,)
        l_o = d_f - d_c: free envelope beyond the lip, m (Eq. P1).
    hinge_stiffness_nm_rad : ndarray, shape (4,)
        K_j = γ K_Θ D b_j / l_o,j, N·m/rad (Eq. P2).
    load_number : ndarray, shape (4,)
        β_j of the level package at rest (Eq. P3).
    sag0_rad : ndarray, shape (4,)
        θ_j^s(0): static sag per edge with the tool level and at rest, rad (Eq. P3).
    content_m : ndarray, shape (3,)
        Size of the swinging content (the rigid box: the whole box), m.
    content_center_xy_m : ndarray, shape (2,)
        Content centre in the TCP x-y plane, m (``-grasp_point_m``).
    pivot_depth_m : float
        z_p: depth of the swing pivot below the suction face along TCP z, m; negative =
        above the face (Eq. P5).
    com_depth_m : float
        Depth of the content's centre of mass at rest, m (Eq. P4).
    pivot_length_m : float
        L = com_depth - pivot_depth, m.
    inertia_kgm2 : ndarray, shape (3,)
        Principal inertia of the content about its centre of mass, body axes, kg·m^2.
    swing_stiffness_nm_rad : ndarray, shape (2,)
        k_x, k_y: torsional stiffness against swing towards TCP x and y, N·m/rad (Eq. P6).
    swing_damping_nms_rad : ndarray, shape (2,)
        c = 2 ζ sqrt((k + m g L)(m L^2 + I)), N·m·s/rad (Eq. S6).
    natural_frequency_hz : ndarray, shape (2,)
        Small-swing natural frequencies with the tool level, Hz.
    static_gain : ndarray, shape (2,)
        ρ = m g L / (k + m g L): swing per tilt at small tilt, rad/rad (Eq. P7).
    wall_spacing_m : ndarray, shape (4,)
        Envelope size along v_j (distance between the walls of edges j and j + 2), m.
    side_m : ndarray, shape (4,)
        b_j: length of the envelope side of edge j (across v_j), m.
    wall_share : ndarray, shape (4,)
        w_j = b_j / Σ b: share of the hanging load carried by the wall of edge j (Eq. P3);
        0 for a rigid box.
    hanging_share : ndarray, shape (4,)
        (1 - τ_j) w_j: share of the axial load that reaches the gripper through the wall
        and overhang of edge j (Eq. W3); 0 for a rigid box.
    """

    spec: PackageSpec
    hidden: HiddenParameters
    gripper: GripperSpec = field(default_factory=GripperSpec.paper_cell)

    def __post_init__(self) -> None:
        if not isinstance(self.spec, PackageSpec):
            raise ValidationError(f"spec must be a PackageSpec, got {type(self.spec).__name__}")
        if not isinstance(self.hidden, HiddenParameters):
            raise ValidationError(
                f"hidden must be HiddenParameters, got {type(self.hidden).__name__}")
        if not isinstance(self.gripper, GripperSpec):
            raise ValidationError(
                f"gripper must be a GripperSpec, got {type(self.gripper).__name__}")
        spec, hid = self.spec, self.hidden
        dirs = spec.edge_directions
        d_c = np.array([self.gripper.reach_m(v) for v in dirs])
        d_f = spec.edge_extent_m
        l_o = d_f - d_c
        if (l_o <= 1e-3).any():
            j = int(np.argmax(l_o <= 1e-3))
            raise ValidationError(
                f"edge {j + 1} of {spec.name}: the envelope edge is {d_f[j]:.4g} m from the grasp "
                f"centre but the cups reach {d_c[j]:.4g} m; the cups must lie inside the "
                "envelope by more than 1 mm")
        env = spec.envelope_m
        # Side length of the envelope wall of edge j (across v_j) and wall spacing along v_j.
        side = np.abs(dirs[:, 1]) * env[0] + np.abs(dirs[:, 0]) * env[1]
        spacing = np.abs(dirs[:, 0]) * env[0] + np.abs(dirs[:, 1]) * env[1]
        perimeter = float(side.sum())
        m = spec.mass_kg
        self._set("cup_reach_m", d_c)
        share = side / perimeter
        self._set("wall_share", np.zeros(4) if hid.rigid else share)
        self._set("hanging_share", np.zeros(4) if hid.rigid else (1.0 - hid.tightness) * share)
        self._set("overhang_m", l_o)
        self._set("wall_spacing_m", spacing)
        self._set("side_m", side)
        centre = -spec.grasp_point_m
        self._set("content_center_xy_m", centre)
        if hid.rigid:
            box = np.array([env[0], env[1], spec.content_m[2]])
            self._set("content_m", box)
            self._set("hinge_stiffness_nm_rad", np.full(4, np.inf))
            self._set("load_number", np.zeros(4))
            self._set("sag0_rad", np.zeros(4))
            object.__setattr__(self, "pivot_depth_m", 0.0)
            object.__setattr__(self, "com_depth_m", float(box[2] / 2))
            self._set("swing_stiffness_nm_rad", np.full(2, np.inf))
        else:
            content = spec.content_m
            self._set("content_m", content)
            D = hid.bending_rigidity_nm
            K = PRB_GAMMA * PRB_K_THETA * D * side / l_o  # Eq. P2
            beta = (1.0 - hid.tightness) * m * GRAVITY_M_S2 * l_o**2 / (
                PRB_GAMMA * PRB_K_THETA * D * perimeter)  # Eq. P3
            theta0 = sag_angle(beta)
            self._set("hinge_stiffness_nm_rad", K)
            self._set("load_number", beta)
            self._set("sag0_rad", theta0)
            # Eq. P4: the content top hangs at the level of the overhang tips.
            drop = float(np.mean(l_o * np.sin(theta0)))
            object.__setattr__(self, "com_depth_m", drop + float(content[2]) / 2)
            # Eq. P5: instant centre of the four overhang links (above the face).
            object.__setattr__(self, "pivot_depth_m", -float(np.mean(d_c * np.tan(theta0))))
            # Eq. P6: swing towards v resists with sum_j K_j (v_j . v)^2.
            kx = float(np.sum(K * dirs[:, 0] ** 2))
            ky = float(np.sum(K * dirs[:, 1] ** 2))
            self._set("swing_stiffness_nm_rad", np.array([kx, ky]))
        L = self.com_depth_m - self.pivot_depth_m
        object.__setattr__(self, "pivot_length_m", float(L))
        c = self.content_m
        block = m / 12.0 * np.array([c[1] ** 2 + c[2] ** 2, c[0] ** 2 + c[2] ** 2,
                                     c[0] ** 2 + c[1] ** 2])
        inertia = block * (1.0 if hid.rigid else hid.inertia_factor)
        self._set("inertia_kgm2", inertia)
        if hid.rigid:
            self._set("swing_damping_nms_rad", np.zeros(2))
            self._set("natural_frequency_hz", np.full(2, np.inf))
            self._set("static_gain", np.zeros(2))
        else:
            k = self.swing_stiffness_nm_rad
            mgl = m * GRAVITY_M_S2 * L
            # swing towards x turns about body y (I_y), towards y about body x (I_x)
            i_eff = m * L**2 + np.array([inertia[1], inertia[0]])
            self._set("swing_damping_nms_rad", 2.0 * hid.damping_ratio * np.sqrt((k + mgl) * i_eff))
            self._set("natural_frequency_hz", np.sqrt((k + mgl) / i_eff) / (2 * np.pi))
            self._set("static_gain", mgl / (k + mgl))

    def _set(self, name: str, value: np.ndarray) -> None:
        object.__setattr__(self, name, readonly(value))

    @property
    def rigid(self) -> bool:
        """True for a rigid box."""
        return self.hidden.rigid

    @property
    def mass_kg(self) -> float:
        """Total mass, kg (all of it swings with the content; the envelope is light)."""
        return self.spec.mass_kg

    def rigid_twin(self) -> PackageInstance:
        """The rigid box of the same mass and size (:func:`rigid_box`), on the same gripper."""
        return PackageInstance(rigid_box(self.spec), replace(self.hidden, rigid=True),
                               self.gripper)

    def describe(self) -> dict[str, Any]:
        """JSON-ready summary of the derived physics (for logs and reports)."""
        def arr(a: np.ndarray) -> list[float | None]:
            return [None if not np.isfinite(x) else float(x) for x in np.asarray(a).ravel()]
        return {
            "name": self.spec.name,
            "rigid": self.rigid,
            "mass_kg": self.mass_kg,
            "sag0_rad": arr(self.sag0_rad),
            "overhang_m": arr(self.overhang_m),
            "hinge_stiffness_nm_rad": arr(self.hinge_stiffness_nm_rad),
            "pivot_depth_m": self.pivot_depth_m,
            "pivot_length_m": self.pivot_length_m,
            "swing_stiffness_nm_rad": arr(self.swing_stiffness_nm_rad),
            "natural_frequency_hz": arr(self.natural_frequency_hz),
            "static_gain": arr(self.static_gain),
            "hidden": self.hidden.to_dict(),
        }


# --------------------------------------------------------------------------- catalogue


def _table_spec(name: str, mass: float, l_edge: float, gripper: GripperSpec) -> PackageSpec:
    # Envelope: the outermost cup centres plus l on every side, so that the cup nearest
    # each edge lies exactly l from it (PackageSpec.edge_distances_m).
    cups = gripper.cup_positions_m
    half = np.abs(cups[:, :2]).max(axis=0) + l_edge
    env = 2.0 * half
    foot = env - 2.0 * ENVELOPE_MARGIN_M
    height = mass / (CONTENT_DENSITY_KG_M3 * foot[0] * foot[1])
    return PackageSpec(name=name, mass_kg=mass, envelope_m=env,
                       content_m=np.array([foot[0], foot[1], height]),
                       edge_distances_m=np.full(4, l_edge))


def table_one(gripper: GripperSpec | None = None) -> dict[str, PackageSpec]:
    """The paper's Table I packages as observable specs, ``{"P1": ..., "P19": ...}``.

    P1-P9 cross the training masses 1150/1277/1500 g with l = 6.5/9/10.25 cm; P10 is
    1800 g at 6.5 cm; P11-P19 cross the evaluation masses 1200/1400/1600 g with the same
    distances (row-major as in the table: P11-P13 are 1200 g). The envelope puts the cup
    nearest to each edge exactly l from it; the rigid content fills the envelope less a
    10 mm margin per side, with a height from a density of 750 kg/m^3.

    Parameters
    ----------
    gripper : GripperSpec, optional
        Cup layout the distances refer to (default: ``GripperSpec.paper_cell()``).
    """
    g = GripperSpec.paper_cell() if gripper is None else gripper
    out: dict[str, PackageSpec] = {}
    k = 1
    for m in TABLE_ONE_MASSES_KG["train"][:3]:
        for le in TABLE_ONE_EDGE_DISTANCES_M:
            out[f"P{k}"] = _table_spec(f"P{k}", m, le, g)
            k += 1
    out["P10"] = _table_spec("P10", TABLE_ONE_MASSES_KG["train"][3],
                             TABLE_ONE_EDGE_DISTANCES_M[0], g)
    k = 11
    for m in TABLE_ONE_MASSES_KG["eval"]:
        for le in TABLE_ONE_EDGE_DISTANCES_M:
            out[f"P{k}"] = _table_spec(f"P{k}", m, le, g)
            k += 1
    return out


def rigid_box(spec: PackageSpec) -> PackageSpec:
    """The observable spec of a rigid box with the mass and size of ``spec``.

    The box fills the envelope's footprint and has the content's height; its name is
    ``spec.name + "-box"``. Pick it up with ``rigid=True`` (:meth:`VirtualCell.pickup`).
    """
    env = spec.envelope_m
    return PackageSpec(name=f"{spec.name}-box", mass_kg=spec.mass_kg, envelope_m=env,
                       content_m=np.array([env[0], env[1], spec.content_m[2]]),
                       edge_distances_m=spec.edge_distances_m, grasp_point_m=spec.grasp_point_m,
                       edge_directions=spec.edge_directions)
