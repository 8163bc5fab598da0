"""What a real cell can observe of a package: mass, size, grasp and edges.

Every size of a :class:`PackageSpec` is bounded by physics, so that a value in the
wrong unit (an envelope in cm, a mass in g) is refused with a hint instead of being
planned, or imaged at 2.5 mm pitch until the memory runs out:

* mass: :data:`MIN_PACKAGE_MASS_KG` to :data:`MAX_PACKAGE_MASS_KG`, the rated payload of
  the KUKA LBR iiwa 7 R800 (datasheet: 7 kg, gripper included, so a real gripper
  leaves less: :meth:`fosplan.core.GripperSpec.check_payload`);
* envelope edges: :data:`MIN_ENVELOPE_EDGE_M` to :data:`MAX_PACKAGE_EDGE_M`; content
  sizes: :data:`MIN_CONTENT_SIZE_M` to the envelope (height to
  :data:`MAX_PACKAGE_EDGE_M`);
* mass per content volume at most :data:`MAX_CONTENT_DENSITY_KG_M3`;
* names: :data:`NAME_PATTERN` (they end up in file names, tables and log lines).
"""

from __future__ import annotations

import math
import numbers
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Final

import numpy as np

from fosplan.core.checks import as_array
from fosplan.errors import ValidationError

__all__ = [
    "DEFAULT_EDGE_DIRECTIONS",
    "IIWA7_PAYLOAD_KG",
    "LENGTH_UNITS",
    "MASS_UNITS",
    "MAX_CONTENT_DENSITY_KG_M3",
    "MAX_NAME_LENGTH",
    "MAX_PACKAGE_EDGE_M",
    "MAX_PACKAGE_MASS_KG",
    "MIN_CONTENT_SIZE_M",
    "MIN_ENVELOPE_EDGE_M",
    "MIN_PACKAGE_MASS_KG",
    "NAME_PATTERN",
    "PackageSpec",
    "check_bounds",
    "check_name",
    "check_real",
]

#: Edge directions v_1..v_4 in the TCP frame: +x, +y, -x, -y (the TCP z axis points
#: out of the suction face, so the package lies in the TCP x-y plane).
DEFAULT_EDGE_DIRECTIONS = np.array(
    [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]
)
DEFAULT_EDGE_DIRECTIONS.setflags(write=False)

#: Rated payload of the KUKA LBR iiwa 7 R800, kg, the gripper included (KUKA LBR iiwa
#: datasheet: "rated payload 7 kg").
IIWA7_PAYLOAD_KG: Final = 7.0
#: Heaviest package, kg: the robot's whole rated payload (a gripper leaves less).
MAX_PACKAGE_MASS_KG: Final = IIWA7_PAYLOAD_KG
#: Lightest package, kg: 10 g, about an empty C4 paper envelope (0.15 m^2 of 80-90
#: g/m^2 paper), and the order of the offset of a joint-torque payload estimate.
MIN_PACKAGE_MASS_KG: Final = 0.01
#: Longest envelope edge or content size, m: 0.8 m, the reach of the iiwa 7 R800
#: (datasheet: 800 mm). A soft package held at one grasp overhangs the gripper by up to
#: half of it; a longer one could not be carried clear of the arm. Soft mailers
#: stay well below (the paper's largest envelope is 0.285 m).
MAX_PACKAGE_EDGE_M: Final = 0.8
#: Shortest envelope edge, m: 2 cm, the smallest that a suction cup of 10 mm lip
#: diameter can seal on with a rim around it.
MIN_ENVELOPE_EDGE_M: Final = 0.02
#: Smallest content size, m: 1 mm (a sheet of card).
MIN_CONTENT_SIZE_M: Final = 0.001
#: Largest mass per content volume, kg/m^3: osmium, the densest element (22.59 g/cm^3,
#: CRC Handbook of Chemistry and Physics); a denser package has a wrong mass or size.
MAX_CONTENT_DENSITY_KG_M3: Final = 22_590.0
#: Other units a length may have been given in, with their factor to m.
LENGTH_UNITS: Final = (("cm", 0.01), ("mm", 0.001))
#: Other units a mass may have been given in, with their factor to kg.
MASS_UNITS: Final = (("g", 0.001),)
#: Longest package name, characters.
MAX_NAME_LENGTH: Final = 64
#: Package names: letters, digits and ``_ . + -``, starting with a letter or digit.
NAME_PATTERN: Final = rf"^[A-Za-z0-9][A-Za-z0-9_.+-]{{0,{MAX_NAME_LENGTH - 1}}}$"
_NAME = re.compile(NAME_PATTERN)


def _invalid(field: str, message: str) -> ValidationError:
    """A ValidationError whose :attr:`~fosplan.errors.FosplanError.field` is ``field``."""
    err = ValidationError(message)
    err.field = field
    return err


def check_name(field: str, value: object) -> str:
    """Return ``value`` if it is a safe name (:data:`NAME_PATTERN`), else raise.

    A name ends up in file names, CSV cells and log lines: a newline or a path
    separator in it would inject lines or escape a folder.

    Parameters
    ----------
    field : str
        Name of the field, for the message.
    value : object
        The candidate name.

    Returns
    -------
    str

    Raises
    ------
    ValidationError
        Not a string of 1-64 characters of letters, digits and ``_ . + -`` starting
        with a letter or digit.
    """
    if not isinstance(value, str) or not _NAME.fullmatch(value):
        shown = repr(value[:40]) + ("..." if len(value) > 40 else "") \
            if isinstance(value, str) else repr(value)
        raise _invalid(field, f"{field} = {shown} must be 1-{MAX_NAME_LENGTH} characters of "
                       "letters, digits and _ . + -, starting with a letter or digit")
    return value


def check_real(field: str, value: object, *, unit: str) -> float:
    """``value`` as a finite float, refusing strings, booleans and other non-numbers.

    ``float("1.4")`` and ``float(True)`` succeed; a package file that says
    ``"mass_kg": "1.4"`` or ``true`` is nevertheless wrong, so they are refused.

    Parameters
    ----------
    field : str
        Name of the field, for the message.
    value : object
        An int or float (Python or numpy), not a bool.
    unit : str
        Unit of the value, for the message.

    Returns
    -------
    float

    Raises
    ------
    ValidationError
        A string, boolean or other non-number, or NaN or infinity.
    """
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        raise _invalid(field, f"{field} = {value!r} is not a number ({unit})")
    v = float(value)
    if not math.isfinite(v):
        raise _invalid(field, f"{field} = {v:g} {unit} is not finite")
    return v


def _numeric_array(field: str, value: object) -> np.ndarray:
    """``value`` as an array of integers or floats, refusing strings and booleans."""
    if isinstance(value, str | bytes):
        raise _invalid(field, f"{field} = {value!r} is not numeric")
    stack = [value]
    while stack:  # a list mixing True and floats would silently become floats
        item = stack.pop()
        if isinstance(item, list | tuple):
            stack.extend(item)
        elif isinstance(item, bool | np.bool_ | str | bytes):
            raise _invalid(field, f"{field} holds {item!r}, expected numbers")
    try:
        a = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise _invalid(field, f"{field} is not numeric: {exc}") from None
    if a.dtype.kind not in "iuf":
        kind = "booleans" if a.dtype.kind == "b" else f"dtype {a.dtype}"
        raise _invalid(field, f"{field} holds {kind}, expected numbers")
    return a


def _unit_hint(value: float, lower: float, upper: float,
               units: tuple[tuple[str, float], ...]) -> str:
    """``": is it in cm or mm?"`` for the units in which ``value`` would fit the bounds."""
    fits = [name for name, factor in units if lower <= value * factor <= upper]
    return f": is it in {' or '.join(fits)}?" if fits else ""


def check_bounds(field: str, value: object, lower: float, upper: float, *, unit: str,
                 reason: str, units: tuple[tuple[str, float], ...] = ()) -> np.ndarray:
    """Refuse any entry of ``value`` outside ``[lower, upper]``, hinting at a wrong unit.

    Parameters
    ----------
    field : str
        Name in the message (``"envelope_m"``).
    value : float or ndarray
        Finite value(s) in ``unit``.
    lower, upper : float
        The physical bounds, inclusive, in ``unit``.
    unit : str
        Unit of ``value`` and the bounds.
    reason : str
        Where the bounds come from, for the message.
    units : tuple of (str, float)
        Other units the value may have been written in, with their factor to
        ``unit``; those in which it would fall inside the bounds are suggested.

    Returns
    -------
    ndarray
        ``value`` as a float64 array.

    Raises
    ------
    ValidationError
        ``envelope_m[0] = 100 m: is it in mm? It must lie in [0.02, 0.8] m (...)``, or
        ``... is outside the valid range [...]`` when no other unit fits.
    """
    a = np.asarray(value, dtype=np.float64)
    bad = (a < lower) | (a > upper)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        v = float(a[idx])
        name = f"{field}[{', '.join(map(str, idx))}]" if idx else field
        hint = _unit_hint(v, lower, upper, units)
        bound = f"[{lower:g}, {upper:g}] {unit} ({reason})"
        if hint:
            raise _invalid(field, f"{name} = {v:g} {unit}{hint} It must lie in {bound}")
        raise _invalid(field, f"{name} = {v:g} {unit} is outside the valid range {bound}")
    return a


@dataclass(frozen=True, eq=False)
class PackageSpec:
    """Observable description of a deformable package held by the gripper.

    Parameters
    ----------
    name : str
        Identifier (for example ``"P11"``): :data:`NAME_PATTERN`, at most
        :data:`MAX_NAME_LENGTH` characters.
    mass_kg : float
        Total mass, kg, in [:data:`MIN_PACKAGE_MASS_KG`, :data:`MAX_PACKAGE_MASS_KG`]
        (0.01 to 7 kg), at most :data:`MAX_CONTENT_DENSITY_KG_M3` times the content
        volume.
    envelope_m : ndarray, shape (2,)
        Envelope length along TCP x and width along TCP y, m, each in
        [:data:`MIN_ENVELOPE_EDGE_M`, :data:`MAX_PACKAGE_EDGE_M`] (0.02 to 0.8 m).
    content_m : ndarray, shape (3,)
        Length, width and height of the rigid content, m, each at least
        :data:`MIN_CONTENT_SIZE_M`; must fit in the envelope (the height at most
        :data:`MAX_PACKAGE_EDGE_M`).
    edge_distances_m : ndarray, shape (4,)
        l_j: distance from the suction cup nearest to edge j to that edge, m (Table I).
    grasp_point_m : ndarray, shape (2,)
        Grasp centre relative to the envelope centre, in the TCP x-y plane, m.
    edge_directions : ndarray, shape (4, 3)
        Unit vectors v_j in the TCP frame, perpendicular to the TCP z axis.

    Raises
    ------
    ValidationError
        A string, boolean or non-finite number where a number belongs, a wrong shape,
        or a size outside its bounds; the message names the field, the value, the
        bound, its reason and, when the value fits another unit, asks whether it is in
        that unit (``envelope_m[0] = 100 m: is it in mm? It must lie in [0.02, 0.8] m``).
    """

    name: str
    mass_kg: float
    envelope_m: np.ndarray
    content_m: np.ndarray
    edge_distances_m: np.ndarray
    grasp_point_m: np.ndarray = field(default_factory=lambda: np.zeros(2))
    edge_directions: np.ndarray = field(default_factory=lambda: DEFAULT_EDGE_DIRECTIONS)

    def __post_init__(self) -> None:
        check_name("name", self.name)
        mass = check_real("mass_kg", self.mass_kg, unit="kg")
        check_bounds("mass_kg", mass, MIN_PACKAGE_MASS_KG, MAX_PACKAGE_MASS_KG, unit="kg",
                     reason="a package the KUKA LBR iiwa 7 R800 can lift: rated payload 7 kg",
                     units=MASS_UNITS)
        object.__setattr__(self, "mass_kg", mass)
        env = as_array("envelope_m", _numeric_array("envelope_m", self.envelope_m), (2,),
                       unit="m")
        content = as_array("content_m", _numeric_array("content_m", self.content_m), (3,),
                           unit="m")
        lj = _numeric_array("edge_distances_m", self.edge_distances_m).astype(np.float64)
        if lj.ndim == 0:
            lj = np.full(4, float(lj))
        lj = as_array("edge_distances_m", lj, (4,), unit="m")
        grasp = as_array("grasp_point_m", _numeric_array("grasp_point_m", self.grasp_point_m),
                         (2,), unit="m")
        dirs = as_array("edge_directions",
                        _numeric_array("edge_directions", self.edge_directions), (4, 3))
        check_bounds("envelope_m", env, MIN_ENVELOPE_EDGE_M, MAX_PACKAGE_EDGE_M, unit="m",
                     reason="envelope edges an iiwa 7 gripper can plausibly carry",
                     units=LENGTH_UNITS)
        check_bounds("content_m", content, MIN_CONTENT_SIZE_M, MAX_PACKAGE_EDGE_M, unit="m",
                     reason="content sizes of a package an iiwa 7 gripper can carry",
                     units=LENGTH_UNITS)
        if (lj <= 0).any():
            i = int(np.argmax(lj <= 0))
            raise ValidationError(f"edge_distances_m[{i}] = {lj[i]:g} m must be > 0 m")
        for i in range(2):
            if content[i] > env[i]:
                raise ValidationError(
                    f"content_m[{i}] = {content[i]:g} m exceeds envelope_m[{i}] = {env[i]:g} m"
                )
            if abs(grasp[i]) >= env[i] / 2:
                raise ValidationError.out_of_range(
                    f"grasp_point_m[{i}]", grasp[i], lower=-env[i] / 2, upper=env[i] / 2, unit="m"
                )
        density = mass / float(np.prod(content))
        if density > MAX_CONTENT_DENSITY_KG_M3:
            raise _invalid(
                "mass_kg", f"mass_kg = {mass:g} kg in a content of {np.prod(content):.3g} m^3 "
                f"is {density:.3g} kg/m^3, denser than osmium ({MAX_CONTENT_DENSITY_KG_M3:g} "
                "kg/m^3, the densest element): is the mass or a content size in the wrong "
                "unit?")
        norms = np.linalg.norm(dirs, axis=1)
        if not np.allclose(norms, 1.0, atol=1e-9) or not np.allclose(dirs[:, 2], 0.0, atol=1e-9):
            raise ValidationError(
                "edge_directions must be unit vectors in the TCP x-y plane (z = 0); got "
                f"norms {np.round(norms, 6).tolist()} and z {np.round(dirs[:, 2], 6).tolist()}"
            )
        object.__setattr__(self, "envelope_m", env)
        object.__setattr__(self, "content_m", content)
        object.__setattr__(self, "grasp_point_m", grasp)
        object.__setattr__(self, "edge_directions", dirs)
        reach = self._edge_extent(env, grasp, dirs)
        if (lj > reach).any():
            j = int(np.argmax(lj > reach))
            raise ValidationError(
                f"edge_distances_m[{j}] = {lj[j]:g} m exceeds the distance {reach[j]:.4g} m "
                f"from the grasp centre to edge {j + 1} of a {env[0]:g} x {env[1]:g} m envelope"
            )
        object.__setattr__(self, "edge_distances_m", lj)

    @staticmethod
    def _edge_extent(env: np.ndarray, grasp: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        # Ray from the grasp point along v_j to the envelope rectangle's boundary.
        half = env / 2
        out = np.empty(len(dirs))
        for j, v in enumerate(dirs[:, :2]):
            ts = [
                (np.sign(v[k]) * half[k] - grasp[k]) / v[k] for k in range(2) if abs(v[k]) > 1e-12
            ]
            out[j] = min(ts)
        return out

    @property
    def edge_extent_m(self) -> np.ndarray:
        """d_f of Eq. 1: distance from the grasp centre to the envelope edge along v_j, m."""
        return self._edge_extent(self.envelope_m, self.grasp_point_m, self.edge_directions)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> PackageSpec:
        """Build from the JSON form ``{"name", "mass_kg", "envelope_m", "content_m",
        "edge_distances_m", ["grasp_point_m"]}``; one number for ``edge_distances_m``
        means all four edges. Unknown keys other than ``testbed`` are rejected."""
        if not isinstance(d, Mapping):
            raise ValidationError(f"a package description must be a JSON object, got {type(d)}")
        known = {"name", "mass_kg", "envelope_m", "content_m", "edge_distances_m",
                 "grasp_point_m", "testbed"}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValidationError(f"unknown package keys {unknown}; valid keys: {sorted(known)}")
        required = {"name", "mass_kg", "envelope_m", "content_m", "edge_distances_m"}
        missing = sorted(required - set(d))
        if missing:
            raise ValidationError(f"package description lacks {missing}")
        kwargs = {k: d[k] for k in known - {"testbed"} if k in d}
        return cls(**kwargs)

    def to_dict(self) -> dict[str, Any]:
        """The JSON form read by :meth:`from_dict`."""
        return {
            "name": self.name,
            "mass_kg": self.mass_kg,
            "envelope_m": self.envelope_m.tolist(),
            "content_m": self.content_m.tolist(),
            "edge_distances_m": self.edge_distances_m.tolist(),
            "grasp_point_m": self.grasp_point_m.tolist(),
        }

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, PackageSpec):
            return NotImplemented
        return self.name == other.name and self.to_dict() == other.to_dict() and bool(
            np.array_equal(self.edge_directions, other.edge_directions)
        )

    __hash__ = None  # type: ignore[assignment]


