"""What a real cell can observe of a package: mass, size, grasp and edges."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fosplan.core.checks import as_array, check_positive
from fosplan.errors import ValidationError

__all__ = ["DEFAULT_EDGE_DIRECTIONS", "PackageSpec"]

#: Edge directions v_1..v_4 in the TCP frame: +x, +y, -x, -y (the TCP z axis points
#: out of the suction face, so the package lies in the TCP x-y plane).
DEFAULT_EDGE_DIRECTIONS = np.array(
    [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]
)
DEFAULT_EDGE_DIRECTIONS.setflags(write=False)


@dataclass(frozen=True, eq=False)
class PackageSpec:
    """Observable description of a deformable package held by the gripper.

    Parameters
    ----------
    name : str
        Identifier (for example ``"P11"``).
    mass_kg : float
        Total mass, kg (> 0).
    envelope_m : ndarray, shape (2,)
        Envelope length along TCP x and width along TCP y, m.
    content_m : ndarray, shape (3,)
        Length, width and height of the rigid content, m; must fit in the envelope.
    edge_distances_m : ndarray, shape (4,)
        l_j: distance from the suction cup nearest to edge j to that edge, m (Table I).
    grasp_point_m : ndarray, shape (2,)
        Grasp centre relative to the envelope centre, in the TCP x-y plane, m.
    edge_directions : ndarray, shape (4, 3)
        Unit vectors v_j in the TCP frame, perpendicular to the TCP z axis.
    """

    name: str
    mass_kg: float
    envelope_m: np.ndarray
    content_m: np.ndarray
    edge_distances_m: np.ndarray
    grasp_point_m: np.ndarray = field(default_factory=lambda: np.zeros(2))
    edge_directions: np.ndarray = field(default_factory=lambda: DEFAULT_EDGE_DIRECTIONS)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise ValidationError(f"name = {self.name!r} must be a non-empty string")
        object.__setattr__(self, "mass_kg", check_positive("mass_kg", self.mass_kg, unit="kg"))
        env = as_array("envelope_m", self.envelope_m, (2,), unit="m")
        content = as_array("content_m", self.content_m, (3,), unit="m")
        lj = np.asarray(self.edge_distances_m, dtype=np.float64)
        if lj.ndim == 0:
            lj = np.full(4, float(lj))
        lj = as_array("edge_distances_m", lj, (4,), unit="m")
        grasp = as_array("grasp_point_m", self.grasp_point_m, (2,), unit="m")
        dirs = as_array("edge_directions", self.edge_directions, (4, 3))
        for fname, a in (("envelope_m", env), ("content_m", content), ("edge_distances_m", lj)):
            if (a <= 0).any():
                i = int(np.argmax(a <= 0))
                raise ValidationError(f"{fname}[{i}] = {a[i]:g} m must be > 0 m")
        for i in range(2):
            if content[i] > env[i]:
                raise ValidationError(
                    f"content_m[{i}] = {content[i]:g} m exceeds envelope_m[{i}] = {env[i]:g} m"
                )
            if abs(grasp[i]) >= env[i] / 2:
                raise ValidationError.out_of_range(
                    f"grasp_point_m[{i}]", grasp[i], lower=-env[i] / 2, upper=env[i] / 2, unit="m"
                )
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


