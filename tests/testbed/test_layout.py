"""Names that moved to their own modules keep the import paths other code uses."""

from __future__ import annotations

import importlib

import pytest

MOVED = [
    ("package", "sag", ("GRAVITY_M_S2", "PRB_GAMMA", "PRB_K_THETA", "sag_angle")),
    ("package", "hidden", ("CALIBRATED_KINDS", "HiddenParameters", "PackagePrior",
                           "calibrated_defaults", "package_kind")),
    ("package", "catalogue", ("CONTENT_DENSITY_KG_M3", "ENVELOPE_MARGIN_M",
                              "TABLE_ONE_EDGE_DISTANCES_M", "TABLE_ONE_MASSES_KG", "rigid_box",
                              "table_one", "table_spec")),
    ("swing", "pendulum", ("SwingParameters", "ToolDrive", "swing_energy")),
    ("cell", "pickup", ("Pickup",)),
    ("cell", "execution", ("GRAVITY_BASE", "REST_TOLERANCE_RAD_S", "Execution", "RunTruth")),
]


@pytest.mark.parametrize(("old", "home", "names"), MOVED, ids=lambda v: str(v)[:24])
def test_moved_names_are_the_same_objects_under_their_old_module(
        old: str, home: str, names: tuple[str, ...]) -> None:
    was = importlib.import_module(f"fosplan.testbed.{old}")
    now = importlib.import_module(f"fosplan.testbed.{home}")
    for name in names:
        assert getattr(was, name) is getattr(now, name), name
        assert name in was.__all__ and name in now.__all__, name
