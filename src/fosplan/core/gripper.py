"""The suction gripper: cup layout and vacuum."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fosplan.core.checks import as_array, check_positive
from fosplan.errors import ValidationError

__all__ = ["ATMOSPHERE_KPA", "PSI_TO_KPA", "GripperSpec"]

#: Standard atmosphere, kPa: the largest pressure difference a vacuum cup can hold.
ATMOSPHERE_KPA = 101.325
#: 1 psi in kPa (exact by definition of the pound-force and inch).
PSI_TO_KPA = 6.894757293168361


@dataclass(frozen=True, eq=False)
class GripperSpec:
    """A multi-cup suction gripper.

    Parameters
    ----------
    cup_positions_m : ndarray, shape (n_cups, 3)
        Cup centres in the TCP frame, m. The TCP z axis points out of the suction
        face, so every cup lies at z = 0 on a flat gripper.
    cup_radius_m : float
        Radius of each cup's sealing lip, m.
    vacuum_kpa : float
        Pressure difference across a sealed cup, kPa (0 < vacuum < 101.325).
    supply_pressure_kpa : float
        Gauge pressure feeding the vacuum ejector, kPa (the paper's cell: 25 psi).
    """

    cup_positions_m: np.ndarray
    cup_radius_m: float
    vacuum_kpa: float
    supply_pressure_kpa: float = 25.0 * PSI_TO_KPA

    def __post_init__(self) -> None:
        cups = as_array("cup_positions_m", self.cup_positions_m, (None, 3), unit="m")
        if cups.shape[0] < 1:
            raise ValidationError("cup_positions_m holds no cup; a gripper needs at least one")
        object.__setattr__(self, "cup_positions_m", cups)
        r = check_positive("cup_radius_m", self.cup_radius_m, unit="m")
        object.__setattr__(self, "cup_radius_m", r)
        v = check_positive("vacuum_kpa", self.vacuum_kpa, unit="kPa")
        if v >= ATMOSPHERE_KPA:
            raise ValidationError.out_of_range(
                "vacuum_kpa", v, lower=0.0, upper=ATMOSPHERE_KPA, unit="kPa"
            )
        object.__setattr__(self, "vacuum_kpa", v)
        s = check_positive("supply_pressure_kpa", self.supply_pressure_kpa, unit="kPa")
        object.__setattr__(self, "supply_pressure_kpa", s)
        d = np.linalg.norm(cups[:, None, :2] - cups[None, :, :2], axis=-1)
        np.fill_diagonal(d, np.inf)
        if cups.shape[0] > 1 and d.min() < 2 * r:
            raise ValidationError(
                f"cups overlap: closest centres {d.min():.4g} m apart < 2 x cup_radius_m "
                f"= {2 * r:.4g} m"
            )

    @classmethod
    def paper_cell(cls) -> GripperSpec:
        """Six cups in a 3 x 2 grid fed at 25 psi, as in the paper's cell (Sec. III-B).

        The paper gives the cup count and supply pressure only. The grid pitch
        (40 mm along x, 40 mm along y), the 12 mm lip radius and the 45 kPa vacuum
        at the cup are this project's assumptions, typical of bellows cups on a
        compact venturi ejector fed at about 1.7 bar.
        """
        xs = np.array([-0.04, 0.0, 0.04])
        ys = np.array([-0.02, 0.02])
        cups = np.array([[x, y, 0.0] for y in ys for x in xs])
        return cls(cups, cup_radius_m=0.012, vacuum_kpa=45.0)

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
