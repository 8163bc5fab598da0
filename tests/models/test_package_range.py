"""The training packages' range: what no model input accounts for, named and saved."""

from __future__ import annotations

import numpy as np
import pytest

from fosplan.core import PackageSpec
from fosplan.errors import ArtifactError, ValidationError
from fosplan.models.package_range import LENGTH_TOLERANCE_M, PackageRange
from fosplan.testbed import table_one

#: Table I's training packages (P1-P10) are the training campaign's.
TRAINING = [f"P{k}" for k in range(1, 11)]


def _spec(height: float, edges: tuple[float, float] = (0.09, 0.09)) -> PackageSpec:
    lx, ly = edges
    return PackageSpec("X", 1.5, [0.08 + 2 * lx, 0.04 + 2 * ly],
                       [0.06 + 2 * lx, 0.02 + 2 * ly, height], [lx, ly, lx, ly])


def test_the_range_of_table_one_is_that_of_its_packages() -> None:
    specs = [table_one()[p] for p in TRAINING]
    rng = PackageRange.from_specs(specs)
    heights = [s.content_m[2] for s in specs]
    assert rng.content_height_m == (min(heights), max(heights))
    # Table I's shape rule: 750 kg/m^3 in the envelope less 10 mm a side
    p10 = table_one()["P10"]
    assert rng.content_height_m[1] == pytest.approx(
        1.8 / (750.0 * (p10.envelope_m[0] - 0.02) * (p10.envelope_m[1] - 0.02)), rel=1e-12)
    assert rng.edge_distance_m == (0.065, 0.1025)


def test_outside_names_a_taller_content_and_a_shorter_edge_with_value_bound_and_unit() -> None:
    rng = PackageRange((0.026, 0.084), (0.065, 0.1025))
    assert rng.outside(0.05, np.array([0.09, 0.065, 0.09, 0.065])) == ()
    assert rng.outside(0.3, np.full(4, 0.09)) == (
        "the content height 0.3 m exceeds the training packages' 0.084 m by more than 5 mm",)
    assert rng.outside(0.05, np.array([0.09, 0.034, 0.09, 0.04])) == (
        "the edge distance l of edge 2 0.034 m is shorter than the training packages' "
        "0.065 m by more than 5 mm",)
    # within the tolerance of a package's dimensions (5 mm) a length counts as inside
    tol = LENGTH_TOLERANCE_M
    assert rng.outside(0.084 + tol - 1e-9, np.full(4, 0.065 - tol + 1e-9)) == ()
    assert len(rng.outside(0.084 + tol + 1e-9, np.full(4, 0.065 - tol - 1e-9))) == 2
    assert rng.outside(0.0845, np.full(4, 0.09), tolerance_m=0.0) != ()
    with pytest.raises(ValidationError, match="tolerance_m"):
        rng.outside(0.05, np.full(4, 0.09), tolerance_m=-0.001)
    assert len(rng.outside(0.3, np.array([0.09, 0.09, 0.02, 0.09]))) == 2
    # a flatter content and a longer edge are not findings of this range (a longer edge
    # is Model 2's input, checked by FOSPredictor.beyond_training); an unknown height
    # is not checked
    assert rng.outside(0.001, np.full(4, 0.2)) == ()
    assert rng.outside(None, np.full(4, 0.09)) == ()


def test_params_round_trip_and_malformed_params_are_refused() -> None:
    rng = PackageRange.from_specs([_spec(0.03), _spec(0.07, (0.065, 0.1))])
    assert PackageRange.from_params(rng.to_params()) == rng
    good = rng.to_params()
    for bad in ({"edge_distance_m": good["edge_distance_m"]},
                {**good, "content_height_m": [0.07, 0.03]},
                {**good, "content_height_m": [-0.01, 0.03]},
                {**good, "edge_distance_m": [0.065]},
                {**good, "edge_distance_m": "0.065-0.1"},
                {**good, "content_height_m": [0.03, float("nan")]},
                [0.03, 0.07]):
        with pytest.raises(ArtifactError):
            PackageRange.from_params(bad)


def test_an_empty_or_inverted_range_is_refused() -> None:
    with pytest.raises(ValidationError, match="no package"):
        PackageRange.from_specs([])
    with pytest.raises(ValidationError, match="content_height_m"):
        PackageRange((0.08, 0.03), (0.065, 0.1))
