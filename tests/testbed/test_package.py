"""Packages: Table I, hidden parameters and their prior, the static sag in closed form."""

from __future__ import annotations

import numpy as np
import pytest

from fosplan.core import GripperSpec, PackageSpec
from fosplan.errors import ValidationError
from fosplan.testbed import (
    GRAVITY_M_S2,
    HiddenParameters,
    PackageInstance,
    PackagePrior,
    rigid_box,
    sag_angle,
    table_one,
)
from fosplan.testbed.catalogue import table_spec
from fosplan.testbed.package import PRB_GAMMA, PRB_K_THETA


def hidden(tau: float = 0.6, d: float = 0.035, **kw: object) -> HiddenParameters:
    args = {"bending_rigidity_nm": d, "tightness": np.full(4, tau), "damping_ratio": 0.3,
            "seal_quality": 0.95, "inertia_factor": 1.0, **kw}
    return HiddenParameters(**args)


def test_table_one_matches_the_paper(specs: dict[str, PackageSpec]) -> None:
    assert list(specs) == [f"P{k}" for k in range(1, 20)]
    masses = {k: round(s.mass_kg * 1000) for k, s in specs.items()}
    assert [masses[f"P{k}"] for k in range(1, 10)] == [1150] * 3 + [1277] * 3 + [1500] * 3
    assert masses["P10"] == 1800
    assert [masses[f"P{k}"] for k in range(11, 20)] == [1200] * 3 + [1400] * 3 + [1600] * 3
    ls = [round(specs[f"P{k}"].edge_distances_m[0] * 1000, 1) for k in range(1, 10)]
    assert ls == [65.0, 90.0, 102.5] * 3
    assert specs["P10"].edge_distances_m[0] == pytest.approx(0.065)


def test_table_one_geometry_is_consistent_with_the_gripper(specs: dict[str, PackageSpec]) -> None:
    cups = GripperSpec.paper_cell().cup_positions_m
    for s in specs.values():
        # the cup nearest each edge lies exactly l_j from it
        for j, v in enumerate(s.edge_directions):
            nearest = (cups @ v).max()
            assert s.edge_extent_m[j] - nearest == pytest.approx(s.edge_distances_m[j])
        assert (s.content_m[:2] < s.envelope_m).all()
        assert 0.02 < s.content_m[2] < 0.1


def test_table_spec_builds_the_rows_of_table_one(specs: dict[str, PackageSpec]) -> None:
    row = table_spec("P5", 1.277, 0.090, GripperSpec.paper_cell())
    assert row.to_dict() == specs["P5"].to_dict()
    # content height from the density: m = rho x footprint x height
    foot = row.envelope_m - 2 * 0.010
    assert row.content_m[2] * foot[0] * foot[1] * 750.0 == pytest.approx(1.277)


def test_hidden_parameters_validate_and_round_trip() -> None:
    h = hidden()
    assert HiddenParameters.from_dict(h.to_dict()) == h
    with pytest.raises(ValidationError, match="tightness"):
        hidden(tau=1.0)
    with pytest.raises(ValidationError, match="seal_quality"):
        hidden(seal_quality=1.2)
    with pytest.raises(ValidationError, match="bending_rigidity_nm"):
        hidden(d=-1.0)
    with pytest.raises(ValidationError, match="unknown"):
        HiddenParameters.from_dict({**h.to_dict(), "colour": "brown"})


def test_prior_material_is_fixed_by_identity_and_packing_by_the_generator(
        specs: dict[str, PackageSpec]) -> None:
    prior = PackagePrior()
    a = prior.draw(specs["P8"], np.random.default_rng(1))
    b = prior.draw(specs["P8"], np.random.default_rng(2))
    c = prior.draw(specs["P8"], np.random.default_rng(1))
    assert a.bending_rigidity_nm == b.bending_rigidity_nm       # same envelope
    assert not np.array_equal(a.tightness, b.tightness)          # repacked
    assert a == c                                                # seeded
    other = PackagePrior(material_salt=7).draw(specs["P8"], np.random.default_rng(1))
    assert other.bending_rigidity_nm != a.bending_rigidity_nm


def test_prior_works_for_an_uncatalogued_package() -> None:
    spec = PackageSpec("odd", 0.9, [0.30, 0.18], [0.27, 0.15, 0.04], [0.11, 0.05, 0.11, 0.05])
    inst = PackageInstance(spec, PackagePrior().draw(spec, np.random.default_rng(0)))
    assert np.isfinite(inst.sag0_rad).all() and (inst.sag0_rad > 0).all()
    assert inst.sag0_rad[0] > inst.sag0_rad[1]      # the longer overhang sags more


def test_cups_outside_the_envelope_are_rejected() -> None:
    spec = PackageSpec("tiny", 0.5, [0.09, 0.06], [0.08, 0.05, 0.03], 0.004)
    with pytest.raises(ValidationError, match="cups reach"):
        PackageInstance(spec, hidden())


def test_static_sag_matches_its_closed_form(specs: dict[str, PackageSpec]) -> None:
    spec, h = specs["P8"], hidden(tau=0.6)
    inst = PackageInstance(spec, h)
    g = GripperSpec.paper_cell()
    l_o = spec.edge_extent_m - np.array([g.reach_m(v) for v in spec.edge_directions])
    perimeter = 2 * spec.envelope_m.sum()
    beta = 0.4 * spec.mass_kg * GRAVITY_M_S2 * l_o**2 / (
        PRB_GAMMA * PRB_K_THETA * h.bending_rigidity_nm * perimeter)
    th = inst.sag0_rad
    # large-deflection pseudo-rigid-body equilibrium K θ = F l cos θ, i.e. θ / cos θ = β
    np.testing.assert_allclose(th / np.cos(th), beta, rtol=1e-6)
    # for a small load it tends to the linear cantilever end slope β
    assert sag_angle(1e-4) == pytest.approx(1e-4, rel=1e-6)
    np.testing.assert_allclose(inst.overhang_m, l_o)


def test_sag_grows_with_mass_and_overhang_and_falls_with_tightness(
        specs: dict[str, PackageSpec]) -> None:
    h = hidden(tau=0.6)
    sag = {k: PackageInstance(specs[k], h).sag0_rad.mean() for k in ("P1", "P3", "P7", "P9")}
    assert sag["P1"] < sag["P7"] and sag["P3"] < sag["P9"]       # heavier sags more
    assert sag["P1"] < sag["P3"] and sag["P7"] < sag["P9"]       # longer overhang sags more
    tight = PackageInstance(specs["P9"], hidden(tau=0.9)).sag0_rad.mean()
    assert tight < sag["P9"]


def test_prior_sag_is_in_the_papers_range(specs: dict[str, PackageSpec]) -> None:
    rng = np.random.default_rng(0)
    prior = PackagePrior()
    for name in ("P7", "P8", "P19"):  # the packages of Table VI: 0.29-0.42 rad
        th = [PackageInstance(specs[name], prior.draw(specs[name], rng)).sag0_rad.min()
              for _ in range(200)]
        assert 0.15 < np.median(th) < 0.45, name
    th_all = [PackageInstance(s, prior.draw(s, rng)).sag0_rad.min() for s in specs.values()]
    assert 0.1 < min(th_all) and max(th_all) < 0.6


def test_derived_pendulum_is_consistent(specs: dict[str, PackageSpec]) -> None:
    inst = PackageInstance(specs["P8"], hidden())
    m, L = inst.mass_kg, inst.pivot_length_m
    assert inst.pivot_depth_m < 0 < inst.com_depth_m          # instant centre above the face
    k = inst.swing_stiffness_nm_rad
    np.testing.assert_allclose(k, [inst.hinge_stiffness_nm_rad[[0, 2]].sum(),
                                   inst.hinge_stiffness_nm_rad[[1, 3]].sum()])
    i_eff = m * L**2 + inst.inertia_kgm2[[1, 0]]
    f = np.sqrt((k + m * GRAVITY_M_S2 * L) / i_eff) / (2 * np.pi)
    np.testing.assert_allclose(inst.natural_frequency_hz, f)
    assert ((1.0 < f) & (f < 4.0)).all()
    assert ((0.3 < inst.static_gain) & (inst.static_gain < 0.95)).all()


def test_rigid_twin_has_no_sag_and_no_swing(specs: dict[str, PackageSpec]) -> None:
    inst = PackageInstance(specs["P8"], hidden())
    twin = inst.rigid_twin()
    assert twin.rigid and twin.mass_kg == inst.mass_kg
    np.testing.assert_array_equal(twin.sag0_rad, 0.0)
    np.testing.assert_array_equal(twin.hanging_share, 0.0)
    assert twin.com_depth_m == pytest.approx(specs["P8"].content_m[2] / 2)
    box = rigid_box(specs["P8"])
    assert box.name == "P8-box"
    np.testing.assert_array_equal(box.content_m[:2], specs["P8"].envelope_m)
    assert table_one()["P8"] == specs["P8"]


def test_a_package_file_may_fix_some_hidden_parameters(specs: dict[str, PackageSpec]) -> None:
    d = {**specs["P8"].to_dict(), "testbed": {"tightness": 0.8, "damping_ratio": 0.5}}
    spec = PackageSpec.from_dict(d)
    h = PackagePrior().draw(spec, np.random.default_rng(0), overrides=d["testbed"])
    np.testing.assert_array_equal(h.tightness, 0.8)
    assert h.damping_ratio == 0.5
    assert h.bending_rigidity_nm == PackagePrior().material(spec)["bending_rigidity_nm"]
    with pytest.raises(ValidationError, match="unknown"):
        PackagePrior().draw(spec, np.random.default_rng(0), overrides={"stiffness": 1.0})
