"""The paper's Table I packages as observable specs, and the rigid box of a package.

The paper (Table I) gives each package's mass and the distance l from the cup nearest
an edge to that edge; :func:`table_spec` completes such a row into a full
:class:`~fosplan.core.PackageSpec` (envelope, content), :func:`table_one` builds the
nineteen packages and :func:`rigid_box` the rigid twin of any package.
"""

from __future__ import annotations

import logging
from typing import Final

import numpy as np

from fosplan.core import GripperSpec, PackageSpec

__all__ = [
    "CONTENT_DENSITY_KG_M3",
    "ENVELOPE_MARGIN_M",
    "TABLE_ONE_EDGE_DISTANCES_M",
    "TABLE_ONE_MASSES_KG",
    "rigid_box",
    "table_one",
    "table_spec",
]

logger = logging.getLogger(__name__)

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


def table_spec(name: str, mass_kg: float, edge_distance_m: float,
               gripper: GripperSpec) -> PackageSpec:
    """A package built as the rows of Table I are, from its mass and edge distance.

    The envelope is the outermost cup centres plus l on every side, so that the cup
    nearest each edge lies exactly l from it (``PackageSpec.edge_distances_m``); the
    rigid content fills the envelope less :data:`ENVELOPE_MARGIN_M` per side, with the
    height that :data:`CONTENT_DENSITY_KG_M3` gives the mass.

    Parameters
    ----------
    name : str
        Package name.
    mass_kg : float
        Package mass, kg.
    edge_distance_m : float
        l: distance from the cup nearest each edge to that edge, m (the same on all
        four edges).
    gripper : GripperSpec
        Cup layout the distance refers to.

    Returns
    -------
    PackageSpec
    """
    cups = gripper.cup_positions_m
    half = np.abs(cups[:, :2]).max(axis=0) + edge_distance_m
    env = 2.0 * half
    foot = env - 2.0 * ENVELOPE_MARGIN_M
    height = mass_kg / (CONTENT_DENSITY_KG_M3 * foot[0] * foot[1])
    return PackageSpec(name=name, mass_kg=mass_kg, envelope_m=env,
                       content_m=np.array([foot[0], foot[1], height]),
                       edge_distances_m=np.full(4, edge_distance_m))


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
            out[f"P{k}"] = table_spec(f"P{k}", m, le, g)
            k += 1
    out["P10"] = table_spec("P10", TABLE_ONE_MASSES_KG["train"][3],
                            TABLE_ONE_EDGE_DISTANCES_M[0], g)
    k = 11
    for m in TABLE_ONE_MASSES_KG["eval"]:
        for le in TABLE_ONE_EDGE_DISTANCES_M:
            out[f"P{k}"] = table_spec(f"P{k}", m, le, g)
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
