"""What the cell cannot observe of a package: its hidden parameters and their prior.

A :class:`~fosplan.core.PackageSpec` is what a real cell can observe (mass, size, grasp,
edges). The testbed adds what it cannot observe: the envelope's bending rigidity, how
tightly the content is packed, the damping of its swing, how well the envelope surface
seals and how the content's inertia departs from a uniform block. Those are
:class:`HiddenParameters`; :class:`PackagePrior` draws them for *any* observable
package, with defaults fitted to real recordings for the :data:`CALIBRATED_KINDS`.
:class:`~fosplan.testbed.package.PackageInstance` turns them into the physics.

Every equation is derived in ``docs/testbed.md`` ("Package").
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Final

import numpy as np

from fosplan.core import PackageSpec
from fosplan.core.checks import as_array, check_positive
from fosplan.errors import ValidationError

__all__ = [
    "CALIBRATED_KINDS",
    "HiddenParameters",
    "PackagePrior",
    "calibrated_defaults",
    "package_kind",
]

logger = logging.getLogger(__name__)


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
