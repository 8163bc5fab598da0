"""Value types: limits, gripper and package validate their fields with clear messages."""

from __future__ import annotations

import numpy as np
import pytest

from fosplan.core import GripperSpec, JointLimits, PackageSpec
from fosplan.core.gripper import PSI_TO_KPA
from fosplan.errors import JointLimitError, ShapeError, ValidationError


def _limits() -> JointLimits:
    return JointLimits(-np.ones(3), np.ones(3), np.full(3, 2.0), np.full(3, 5.0), ("a", "b", "c"))


def test_limits_check_names_joint_value_and_bound() -> None:
    lim = _limits()
    lim.check(np.zeros((4, 3)), np.ones((4, 3)), np.ones((4, 3)))
    q = np.zeros((4, 3))
    q[2, 1] = 1.5
    with pytest.raises(JointLimitError, match=r"sample 2: joint 2 \(b\) violates position limits "
                       r"-1 <= 1.5 <= 1 rad"):
        lim.check(q)
    with pytest.raises(JointLimitError, match="velocity limits .* rad/s"):
        lim.check(np.zeros((1, 3)), np.array([[0.0, 0.0, -2.5]]))
    with pytest.raises(JointLimitError, match=r"acceleration limits .* rad/s\^2"):
        lim.check(np.zeros((1, 3)), None, np.array([[6.0, 0.0, 0.0]]))


def test_limits_reject_bad_fields() -> None:
    with pytest.raises(ValidationError, match=r"velocity\[1\] = 0 rad/s must be > 0"):
        JointLimits(-np.ones(2), np.ones(2), np.array([1.0, 0.0]), np.ones(2))
    with pytest.raises(ValidationError, match="upper"):
        JointLimits(np.ones(2), -np.ones(2), np.ones(2), np.ones(2))
    with pytest.raises(ShapeError, match=r"upper has shape \(3,\), expected \(2\)"):
        JointLimits(-np.ones(2), np.ones(3), np.ones(2), np.ones(2))
    with pytest.raises(ValidationError, match="not finite"):
        JointLimits(np.array([-1.0, np.nan]), np.ones(2), np.ones(2), np.ones(2))


def test_limits_scaled_and_readonly() -> None:
    lim = _limits().scaled(0.5)
    np.testing.assert_array_equal(lim.velocity, 1.0)
    np.testing.assert_array_equal(lim.acceleration, 2.5)
    np.testing.assert_array_equal(lim.upper, 1.0)
    with pytest.raises(ValueError, match="read-only"):
        lim.upper[0] = 3.0
    with pytest.raises(ValidationError, match=r"outside \(0, 1\]"):
        _limits().scaled(1.5)


def test_paper_gripper_has_six_cups_at_25_psi() -> None:
    g = GripperSpec.paper_cell()
    assert g.n_cups == 6
    assert g.supply_pressure_kpa == pytest.approx(25 * 6.894757, rel=1e-6)
    # 1 psi = 0.45359237 kg * 9.80665 m/s^2 / (0.0254 m)^2, by definition.
    assert pytest.approx(0.45359237 * 9.80665 / 0.0254**2 / 1000, rel=1e-12) == PSI_TO_KPA
    # Reach along +x: outermost cup centre at 0.04 m plus the lip radius.
    assert g.reach_m(np.array([2.0, 0.0, 0.0])) == pytest.approx(0.04 + g.cup_radius_m)
    assert g.cup_area_m2 == pytest.approx(np.pi * 0.012**2)


def test_gripper_rejects_bad_values() -> None:
    cups = np.zeros((1, 3))
    with pytest.raises(ValidationError, match=r"vacuum_kpa = 120 kPa is outside .*101.325"):
        GripperSpec(cups, 0.01, 120.0)
    with pytest.raises(ValidationError, match=r"cup_radius_m = -0.01 m is outside the valid "
                       r"range \[0.001, 0.1\] m"):
        GripperSpec(cups, -0.01, 40.0)
    with pytest.raises(ValidationError, match="cups overlap"):
        GripperSpec(np.array([[0, 0, 0], [0.01, 0, 0]]), 0.01, 40.0)


def _pkg(**kw) -> PackageSpec:
    d = {"name": "P1", "mass_kg": 1.15, "envelope_m": [0.30, 0.25],
         "content_m": [0.16, 0.16, 0.05], "edge_distances_m": 0.065}
    d.update(kw)
    return PackageSpec.from_dict(d)


def test_package_edge_extent_from_geometry() -> None:
    p = _pkg(grasp_point_m=[0.02, -0.01])
    # +x edge at 0.15 - 0.02, +y at 0.125 + 0.01, -x at 0.15 + 0.02, -y at 0.125 - 0.01
    np.testing.assert_allclose(p.edge_extent_m, [0.13, 0.135, 0.17, 0.115])
    np.testing.assert_array_equal(p.edge_distances_m, [0.065] * 4)
    assert PackageSpec.from_dict(p.to_dict()) == p


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"mass_kg": -1.0}, r"mass_kg = -1 kg is outside the valid range \[0.01, 7\] kg"),
        ({"mass_kg": float("nan")}, "mass_kg = nan kg is not finite"),
        ({"envelope_m": [0.3]}, r"envelope_m has shape \(1,\), expected \(2\)"),
        ({"content_m": [0.4, 0.1, 0.05]},
         r"content_m\[0\] = 0.4 m exceeds envelope_m\[0\] = 0.3 m"),
        ({"edge_distances_m": [0.065, 0.2, 0.065, 0.065]},
         r"edge_distances_m\[1\] = 0.2 m exceeds the distance 0.125 m"),
        ({"grasp_point_m": [0.2, 0.0]}, r"grasp_point_m\[0\] = 0.2 m is outside"),
        ({"name": ""}, "name = '' must be 1-64 characters of letters, digits"),
        ({"colour": "red"}, r"unknown package keys \['colour'\]"),
    ],
)
def test_package_rejects_bad_values(kw: dict, message: str) -> None:
    with pytest.raises(ValidationError, match=message):
        _pkg(**kw)


def test_package_edge_directions_must_be_planar_units() -> None:
    dirs = np.array([[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -0.5, 0.0]])
    with pytest.raises(ValidationError, match="unit vectors in the TCP x-y plane"):
        PackageSpec("P", 1.0, [0.3, 0.2], [0.1, 0.1, 0.05], 0.05, edge_directions=dirs)


# ------------------------------------------------------------------ physical bounds


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        # a value in another unit is refused with a question about that unit
        ({"envelope_m": [100.0, 100.0], "content_m": [90.0, 90.0, 0.03]},
         r"envelope_m\[0\] = 100 m: is it in mm\? It must lie in \[0.02, 0.8\] m"),
        ({"envelope_m": [28.5, 24.5], "content_m": [25.0, 20.0, 3.0]},
         r"envelope_m\[0\] = 28.5 m: is it in cm or mm\?"),
        ({"mass_kg": 1150.0}, r"mass_kg = 1150 kg: is it in g\? It must lie in \[0.01, 7\] kg"),
        ({"content_m": [0.16, 0.16, 5.0]}, r"content_m\[2\] = 5 m: is it in cm or mm\?"),
        # out of any unit: the bound and its reason
        ({"mass_kg": 1e6}, r"mass_kg = 1e\+06 kg is outside the valid range \[0.01, 7\] kg "
                           r"\(a package the KUKA LBR iiwa 7 R800 can lift: rated payload 7 kg"),
        ({"mass_kg": 0.001}, r"mass_kg = 0.001 kg is outside the valid range \[0.01, 7\]"),
        ({"envelope_m": [0.01, 0.25]}, r"envelope_m\[0\] = 0.01 m is outside the valid range"),
        # 7 kg in 0.1 x 0.1 x 0.001 m: denser than osmium
        ({"mass_kg": 7.0, "content_m": [0.1, 0.1, 0.001]}, "denser than osmium"),
        # no coercion: strings and booleans are not numbers
        ({"mass_kg": "1.4"}, r"mass_kg = '1.4' is not a number \(kg\)"),
        ({"mass_kg": True}, r"mass_kg = True is not a number \(kg\)"),
        ({"envelope_m": [True, 0.25]}, r"envelope_m holds True, expected numbers"),
        ({"envelope_m": ["0.3", 0.25]}, r"envelope_m holds '0.3', expected numbers"),
        ({"edge_distances_m": "0.065"}, r"edge_distances_m = '0.065' is not numeric"),
        ({"mass_kg": 1e400}, "mass_kg = inf kg is not finite"),
        # safe names only
        ({"name": "P19\nerror: injected"}, r"name = 'P19\\nerror: injected' must be 1-64"),
        ({"name": "P1\n"}, "must be 1-64 characters"),
        ({"name": "../P1"}, "must be 1-64 characters"),
        ({"name": "x" * 65}, r"name = 'x{40}'\.\.\. must be 1-64 characters"),
        ({"name": 7}, "name = 7 must be"),
    ],
)
def test_package_sizes_are_bounded_by_physics(kw: dict, message: str) -> None:
    with pytest.raises(ValidationError, match=message):
        _pkg(**kw)


def test_package_bounds_accept_the_plausible_range() -> None:
    for name in ("P1", "P19-box", "mailer_2.5+x"):
        assert _pkg(name=name).name == name
    light = _pkg(mass_kg=0.01, envelope_m=[0.05, 0.05], content_m=[0.04, 0.04, 0.005],
                 edge_distances_m=0.005)
    assert light.mass_kg == 0.01
    big = _pkg(mass_kg=7.0, envelope_m=[0.8, 0.8], content_m=[0.7, 0.7, 0.3],
               edge_distances_m=0.3)
    assert big.envelope_m.tolist() == [0.8, 0.8]
    assert _pkg(mass_kg=np.float32(1.5), envelope_m=np.array([0.3, 0.25])).mass_kg == 1.5


def test_gripper_sizes_are_bounded_and_units_hinted() -> None:
    cups = GripperSpec.paper_cell().cup_positions_m
    with pytest.raises(ValidationError, match=r"cup_radius_m = 12 m: is it in mm\?"):
        GripperSpec(cups, 12.0, 45.0)
    with pytest.raises(ValidationError, match=r"vacuum_kpa = 45000 kPa .*: is it in Pa\?"):
        GripperSpec(cups, 0.012, 45000.0)
    with pytest.raises(ValidationError, match=r"supply_pressure_kpa = 172369 kPa: is it in Pa"):
        GripperSpec(cups, 0.012, 45.0, supply_pressure_kpa=172369.0)
    with pytest.raises(ValidationError, match=r"cup_positions_m\[0, 0\] = -40 m: is it in cm"):
        GripperSpec(cups * 1000, 0.012, 45.0)
    with pytest.raises(ValidationError, match="holds 65 cups; a gripper has at most 64"):
        GripperSpec(np.c_[np.arange(65) * 0.005 - 0.16, np.zeros((65, 2))], 0.001, 45.0)
    with pytest.raises(ValidationError, match=r"mass_kg = 7 kg is outside the valid range "
                       r"\[0, 7\) kg"):
        GripperSpec(cups, 0.012, 45.0, mass_kg=7.0)
    with pytest.raises(ValidationError, match=r"cup_radius_m = '0.012' is not a number"):
        GripperSpec(cups, "0.012", 45.0)


def test_the_gripper_takes_its_share_of_the_payload() -> None:
    g = GripperSpec.paper_cell()
    assert g.mass_kg == 1.0 and g.payload_left_kg == 6.0
    assert g.check_payload(6.0) == 6.0
    with pytest.raises(ValidationError, match=r"mass_kg = 6.5 kg exceeds the payload left by "
                       r"the gripper: 7 kg rated payload of the KUKA LBR iiwa 7 R800 minus 1 kg"):
        g.check_payload(6.5)
    # an unknown gripper mass leaves the whole rated payload
    assert GripperSpec(np.zeros((1, 3)), 0.01, 40.0).payload_left_kg == 7.0
