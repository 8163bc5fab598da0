"""Named worlds of the virtual cell: the paper-faithful default and a harsher stress test.

A *cell prior* fixes what the testbed assumes about the population of packages and
about the suction physics where the paper gives no number: the packing prior (how the
content's tightness spreads between pickups) and the seal-erosion law of the cups.

``"paper"`` (the default) is chosen so that the virtual cell shows what the paper's
cell showed (``docs/testbed.md``, "Cell priors"): the packing spread of Table VI,
every package of Table I held still in every pose of the shipped paths, a
path-specific conservative uniform speed on every path (Sec. VI-D). ``"stress"`` keeps
the testbed's earlier assumptions, a looser packing spread and a softer sheet span
between the cup rows (so the outer lips take more of the overhang's bending moment),
under which some heavy, loosely packed pickups cannot be held even at rest on the
tilted paths: a harsher world, useful to test that a planner refuses what it cannot
carry.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Final

from fosplan.core import GripperSpec
from fosplan.errors import ValidationError
from fosplan.testbed.hidden import PackagePrior
from fosplan.testbed.interface import SuctionModel

__all__ = ["CELL_PRIORS", "DEFAULT_CELL_PRIOR", "CellPrior", "cell_prior"]


@dataclass(frozen=True)
class CellPrior:
    """A named world of the virtual cell.

    Parameters
    ----------
    name : str
        Identifier (``--prior NAME`` on the command line).
    description : str
        One line on what the world assumes.
    package : PackagePrior
        Prior of the hidden package parameters.
    suction : dict
        Keyword arguments of :class:`~fosplan.testbed.SuctionModel` other than the
        gripper.
    """

    name: str
    description: str
    package: PackagePrior
    suction: dict[str, Any] = field(default_factory=dict)

    def suction_model(self, gripper: GripperSpec | None = None) -> SuctionModel:
        """The suction model of this world for ``gripper`` (default: the paper cell)."""
        return SuctionModel(GripperSpec.paper_cell() if gripper is None else gripper,
                            **self.suction)

    def to_dict(self) -> dict[str, Any]:
        """JSON form (for reports and recording metadata)."""
        p = self.package
        return {"name": self.name, "description": self.description,
                "tightness_mean": p.tightness_mean,
                "tightness_concentration": p.tightness_concentration,
                "tightness_edge_sd": p.tightness_edge_sd, "damping_median": p.damping_median,
                **self.suction}


#: The worlds the cell knows, by name.
CELL_PRIORS: Final = {
    "paper": CellPrior(
        "paper",
        "paper-faithful: Table VI packing spread (Beta concentration 110), the sheet span "
        "between cup rows held by the next row, cup tilt stiffness 0.045 N·m/rad, "
        "oscillating swing (median damping ratio 0.15)",
        PackagePrior(),
        {"sheet_span": "restrained", "cup_tilt_stiffness_nm_rad": 0.045}),
    "stress": CellPrior(
        "stress",
        "harsher (the testbed's earlier assumptions): looser packing spread (Beta "
        "concentration 40), a sheet span free at the next cup row, cup tilt stiffness "
        "0.03 N·m/rad, damping ratio 0.3; some heavy, loose pickups cannot be held at rest "
        "on tilted paths",
        PackagePrior(tightness_concentration=40.0, damping_median=0.3),
        {"sheet_span": "free", "cup_tilt_stiffness_nm_rad": 0.03}),
}
#: The world used when none is named.
DEFAULT_CELL_PRIOR: Final = "paper"


def cell_prior(name: str | CellPrior) -> CellPrior:
    """The named world ``name`` (a :class:`CellPrior` is returned as it is).

    Raises
    ------
    ValidationError
        For an unknown name; the message lists the valid ones.
    """
    if isinstance(name, CellPrior):
        return name
    if not isinstance(name, str) or name not in CELL_PRIORS:
        raise ValidationError(f"prior = {name!r} is not a cell prior; valid: "
                              f"{', '.join(CELL_PRIORS)}")
    return CELL_PRIORS[name]
