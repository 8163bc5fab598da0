"""The suction gripper: cup layout, vacuum and its share of the robot's payload.

Every size is bounded by physics, so that a value in the wrong unit is refused with a
hint: cup lips of :data:`MIN_CUP_RADIUS_M` to :data:`MAX_CUP_RADIUS_M`, at most
:data:`MAX_CUPS` cups within :data:`MAX_CUP_OFFSET_M` of the TCP, a vacuum below one
atmosphere, a supply pressure up to :data:`MAX_SUPPLY_PRESSURE_KPA` and a gripper
lighter than the robot's rated payload (:data:`~fosplan.core.package.IIWA7_PAYLOAD_KG`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

import numpy as np

from fosplan.core.checks import as_array
from fosplan.core.package import IIWA7_PAYLOAD_KG, LENGTH_UNITS, check_bounds, check_real
from fosplan.errors import ValidationError

__all__ = [
    "ATMOSPHERE_KPA",
    "MAX_CUPS",
    "MAX_CUP_OFFSET_M",
    "MAX_CUP_RADIUS_M",
    "MAX_SUPPLY_PRESSURE_KPA",
    "MIN_CUP_RADIUS_M",
    "PSI_TO_KPA",
    "GripperSpec",
]

#: Standard atmosphere, kPa: the largest pressure difference a vacuum cup can hold.
ATMOSPHERE_KPA = 101.325
#: 1 psi in kPa (exact by definition of the pound-force and inch).
PSI_TO_KPA = 6.894757293168361
#: Smallest cup lip radius, m: 1 mm (micro cups of 2 mm diameter).
MIN_CUP_RADIUS_M: Final = 0.001
#: Largest cup lip radius, m: 0.1 m (the largest flat and bellows cups of the common
#: catalogues are 200 mm across).
MAX_CUP_RADIUS_M: Final = 0.1
#: Farthest cup centre from the TCP along any axis, m: 0.4 m, half the longest package
#: edge (:data:`~fosplan.core.package.MAX_PACKAGE_EDGE_M`); a cup farther out could not
#: touch any package.
MAX_CUP_OFFSET_M: Final = 0.4
#: Most cups on one gripper: 64 (area grippers of this size carry a few dozen).
MAX_CUPS: Final = 64
#: Highest supply pressure of the vacuum ejector, kPa gauge: 1000 kPa (10 bar, the top of
#: the usual compressed-air network range; ejectors run at 4-6 bar).
MAX_SUPPLY_PRESSURE_KPA: Final = 1000.0
_PRESSURE_UNITS: Final = (("Pa", 1e-3),)


@dataclass(frozen=True, eq=False)
class GripperSpec:
    """A multi-cup suction gripper.

    Parameters
    ----------
    cup_positions_m : ndarray, shape (n_cups, 3)
        Cup centres in the TCP frame, m, each coordinate within
        :data:`MAX_CUP_OFFSET_M` of the TCP, 1 to :data:`MAX_CUPS` cups. The TCP z axis
        points out of the suction face, so every cup lies at z = 0 on a flat gripper.
    cup_radius_m : float
        Radius of each cup's sealing lip, m, in [:data:`MIN_CUP_RADIUS_M`,
        :data:`MAX_CUP_RADIUS_M`].
    vacuum_kpa : float
        Pressure difference across a sealed cup, kPa (0 < vacuum < 101.325).
    supply_pressure_kpa : float
        Gauge pressure feeding the vacuum ejector, kPa, in (0,
        :data:`MAX_SUPPLY_PRESSURE_KPA`] (the paper's cell: 25 psi).
    mass_kg : float, default 0.0
        Mass of the gripper, kg, in [0, 7): it counts against the rated payload of the
        KUKA LBR iiwa 7 R800 (7 kg, datasheet), so a package may weigh at most
        :attr:`payload_left_kg`. 0 when unknown.

    Raises
    ------
    ValidationError
        A non-number, a wrong shape or a value outside its bounds (naming the field,
        value, bound and unit, and a likely unit when the value fits one).
    """

    cup_positions_m: np.ndarray
    cup_radius_m: float
    vacuum_kpa: float
    supply_pressure_kpa: float = 25.0 * PSI_TO_KPA
    mass_kg: float = 0.0

    def __post_init__(self) -> None:
        cups = as_array("cup_positions_m", self.cup_positions_m, (None, 3), unit="m")
        if cups.shape[0] < 1:
            raise ValidationError("cup_positions_m holds no cup; a gripper needs at least one")
        if cups.shape[0] > MAX_CUPS:
            raise ValidationError(f"cup_positions_m holds {cups.shape[0]} cups; a gripper has "
                                  f"at most {MAX_CUPS}")
        check_bounds("cup_positions_m", cups, -MAX_CUP_OFFSET_M, MAX_CUP_OFFSET_M, unit="m",
                     reason="cups within half the longest package edge of the TCP",
                     units=LENGTH_UNITS)
        object.__setattr__(self, "cup_positions_m", cups)
        r = check_real("cup_radius_m", self.cup_radius_m, unit="m")
        check_bounds("cup_radius_m", r, MIN_CUP_RADIUS_M, MAX_CUP_RADIUS_M, unit="m",
                     reason="suction cups of 2 mm to 200 mm diameter", units=LENGTH_UNITS)
        object.__setattr__(self, "cup_radius_m", r)
        v = check_real("vacuum_kpa", self.vacuum_kpa, unit="kPa")
        if not 0 < v < ATMOSPHERE_KPA:
            hint = ": is it in Pa?" if 0 < v * 1e-3 < ATMOSPHERE_KPA else ""
            raise ValidationError(
                f"vacuum_kpa = {v:g} kPa is outside the valid range (0, {ATMOSPHERE_KPA:g}) kPa "
                f"(a vacuum below one atmosphere){hint}")
        object.__setattr__(self, "vacuum_kpa", v)
        s = check_real("supply_pressure_kpa", self.supply_pressure_kpa, unit="kPa")
        if s <= 0:
            raise ValidationError(f"supply_pressure_kpa = {s:g} kPa must be > 0 kPa")
        check_bounds("supply_pressure_kpa", s, 0.0, MAX_SUPPLY_PRESSURE_KPA, unit="kPa",
                     reason="compressed air of at most 10 bar", units=_PRESSURE_UNITS)
        object.__setattr__(self, "supply_pressure_kpa", s)
        m = check_real("mass_kg", self.mass_kg, unit="kg")
        if not 0 <= m < IIWA7_PAYLOAD_KG:
            raise ValidationError(
                f"mass_kg = {m:g} kg is outside the valid range [0, {IIWA7_PAYLOAD_KG:g}) kg "
                "(a gripper lighter than the 7 kg rated payload of the KUKA LBR iiwa 7 R800)")
        object.__setattr__(self, "mass_kg", m)
        d = np.linalg.norm(cups[:, None, :2] - cups[None, :, :2], axis=-1)
        np.fill_diagonal(d, np.inf)
        if cups.shape[0] > 1 and d.min() < 2 * r:
            raise ValidationError(
                f"cups overlap: closest centres {d.min():.4g} m apart < 2 x cup_radius_m "
                f"= {2 * r:.4g} m"
            )

    @property
    def payload_left_kg(self) -> float:
        """What the robot can still lift with this gripper: 7 kg - ``mass_kg``, kg."""
        return IIWA7_PAYLOAD_KG - self.mass_kg

    def check_payload(self, package_mass_kg: float) -> float:
        """Refuse a package heavier than :attr:`payload_left_kg`.

        Parameters
        ----------
        package_mass_kg : float
            The package's mass, kg (``PackageSpec.mass_kg``).

        Returns
        -------
        float
            The mass, kg.

        Raises
        ------
        ValidationError
            ``mass_kg = 6.5 kg exceeds the payload left by the gripper: ...``.
        """
        m = check_real("mass_kg", package_mass_kg, unit="kg")
        if m > self.payload_left_kg:
            raise ValidationError(
                f"mass_kg = {m:g} kg exceeds the payload left by the gripper: "
                f"{IIWA7_PAYLOAD_KG:g} kg rated payload of the KUKA LBR iiwa 7 R800 minus "
                f"{self.mass_kg:g} kg of gripper = {self.payload_left_kg:g} kg")
        return m

    @classmethod
    def paper_cell(cls) -> GripperSpec:
        """Six cups in a 3 x 2 grid fed at 25 psi, as in the paper's cell (Sec. III-B).

        The paper gives the cup count and supply pressure only. The grid pitch
        (40 mm along x, 40 mm along y), the 12 mm lip radius and the 45 kPa vacuum
        at the cup are this project's assumptions, typical of bellows cups on a
        compact venturi ejector fed at about 1.7 bar; so is the 1 kg mass (a plate
        with six cups, the ejector and its fittings), which leaves 6 kg of the
        iiwa 7's rated payload for the package.
        """
        xs = np.array([-0.04, 0.0, 0.04])
        ys = np.array([-0.02, 0.02])
        cups = np.array([[x, y, 0.0] for y in ys for x in xs])
        return cls(cups, cup_radius_m=0.012, vacuum_kpa=45.0, mass_kg=1.0)

    @property
    def n_cups(self) -> int:
        """Number of cups."""
        return int(self.cup_positions_m.shape[0])

    @property
    def cup_area_m2(self) -> float:
        """Sealed area of one cup, m^2."""
        return float(np.pi * self.cup_radius_m**2)

    def reach_m(self, direction: np.ndarray) -> float:
        """Distance from the TCP to the farthest cup lip along ``direction`` (d_c of Eq. 1).

        Parameters
        ----------
        direction : ndarray, shape (3,)
            Direction in the TCP frame (normalised here).
        """
        v = np.asarray(direction, dtype=np.float64)
        n = np.linalg.norm(v)
        if v.shape != (3,) or not np.isfinite(n) or n == 0:
            raise ValidationError(f"direction = {v} is not a finite non-zero 3-vector")
        return float((self.cup_positions_m @ (v / n)).max() + self.cup_radius_m)
