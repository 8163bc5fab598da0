"""Eq. 9: pseudo load, lateral and axial loads on hand-computed cases."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation as R

from fosplan.core import DEFAULT_EDGE_DIRECTIONS, TcpMotion
from fosplan.errors import ShapeError, ValidationError
from fosplan.models.loads import Loads, package_loads

G = 9.80665  # standard gravity, as the models use
LEVEL = R.from_euler("x", 180, degrees=True)  # TCP z down: package held from above


def _motion(rot: R, acc: np.ndarray) -> TcpMotion:
    acc = np.atleast_2d(np.asarray(acc, dtype=float))
    n = acc.shape[0]
    mats = rot.as_matrix()
    mats = np.broadcast_to(mats, (n, 3, 3)) if mats.ndim == 2 else mats
    zeros = np.zeros((n, 3))
    return TcpMotion(position=zeros, rotation=mats, linear_velocity=zeros,
                     angular_velocity=zeros, linear_acceleration=acc,
                     angular_acceleration=zeros)


def test_level_package_at_rest_pulls_axially_with_its_weight() -> None:
    loads = package_loads(_motion(LEVEL, [[0.0, 0.0, 0.0]]), 1.5)
    assert isinstance(loads, Loads)
    np.testing.assert_allclose(loads.axial, [1.5 * G], rtol=1e-12)
    np.testing.assert_allclose(loads.lateral, np.zeros((1, 4)), atol=1e-12)
    np.testing.assert_allclose(loads.phi, [[0.0, 0.0, 1.5 * G]], atol=1e-12)


def test_upward_acceleration_adds_to_the_axial_load() -> None:
    # φ = m (g - a) = m (0, 0, -9.81 - 2): L_a = m (9.81 + 2).
    loads = package_loads(_motion(LEVEL, [[0.0, 0.0, 2.0]]), 1.2)
    np.testing.assert_allclose(loads.axial, [1.2 * (G + 2.0)], rtol=1e-12)
    np.testing.assert_allclose(loads.lateral, np.zeros((1, 4)), atol=1e-12)


def test_tool_rolled_90_deg_puts_the_weight_on_the_edge_pointing_down() -> None:
    # A world rotation about +y by 90° turns TCP x (edge 1) straight down (see
    # test_static): the whole weight is lateral, toward edge 1 and away from edge 3.
    rot = R.from_euler("y", 90, degrees=True) * LEVEL
    np.testing.assert_allclose(rot.apply([1.0, 0.0, 0.0]), [0, 0, -1], atol=1e-12)
    m = 0.8
    loads = package_loads(_motion(rot, [[0.0, 0.0, 0.0]]), m)
    np.testing.assert_allclose(loads.lateral, [[m * G, 0.0, -m * G, 0.0]], atol=1e-12)
    np.testing.assert_allclose(loads.axial, [0.0], atol=1e-12)


def test_horizontal_acceleration_loads_the_trailing_edge() -> None:
    # TCP accelerating along world +x (= TCP x for the level tool): the package lags,
    # φ = m (-3, 0, -9.81): -3 m toward edge 1, +3 m toward edge 3 (trailing).
    m = 2.0
    loads = package_loads(_motion(LEVEL, [[3.0, 0.0, 0.0]]), m)
    np.testing.assert_allclose(loads.lateral, [[-3 * m, 0.0, 3 * m, 0.0]], atol=1e-12)
    np.testing.assert_allclose(loads.axial, [m * G], rtol=1e-12)


def test_rotation_preserves_the_magnitude_and_splits_it_into_the_tcp_axes() -> None:
    rng = np.random.default_rng(3)
    rots = R.random(50, random_state=4)
    acc = rng.normal(scale=4.0, size=(50, 3))
    m = 1.3
    loads = package_loads(_motion(rots, acc), m)
    want = m * np.linalg.norm(np.array([0, 0, -G]) - acc, axis=1)
    np.testing.assert_allclose(np.linalg.norm(loads.phi, axis=1), want, rtol=1e-12)
    # Edges 1, 2 are TCP x, y: with the axial (TCP z) part they rebuild |φ|.
    rebuilt = np.sqrt(loads.lateral[:, 0] ** 2 + loads.lateral[:, 1] ** 2 + loads.axial**2)
    np.testing.assert_allclose(rebuilt, want, rtol=1e-12)
    np.testing.assert_allclose(loads.lateral[:, 2], -loads.lateral[:, 0], atol=1e-12)
    assert loads.lateral.shape == (50, 4) and loads.axial.shape == (50,)
    assert not loads.phi.flags.writeable


def test_custom_edge_directions_and_gravity() -> None:
    diag = np.array([[1.0, 1.0, 0.0]]) / np.sqrt(2)
    rot = R.from_euler("y", 90, degrees=True) * LEVEL  # TCP x points down
    loads = package_loads(_motion(rot, [[0.0, 0.0, 0.0]]), 1.0, edge_directions=diag,
                          gravity=(0.0, 0.0, -1.62))  # the Moon
    np.testing.assert_allclose(loads.lateral, [[1.62 / np.sqrt(2)]], rtol=1e-12)


@pytest.mark.parametrize("mass", [0.0, -1.0, float("nan"), "heavy"])
def test_bad_mass_is_rejected(mass: object) -> None:
    with pytest.raises(ValidationError, match="mass_kg"):
        package_loads(_motion(LEVEL, [[0.0, 0.0, 0.0]]), mass)  # type: ignore[arg-type]


def test_bad_edge_directions_and_gravity_are_rejected() -> None:
    tcp = _motion(LEVEL, [[0.0, 0.0, 0.0]])
    with pytest.raises(ValidationError, match="unit vectors"):
        package_loads(tcp, 1.0, edge_directions=2 * DEFAULT_EDGE_DIRECTIONS)
    with pytest.raises(ValidationError, match="x-y plane"):
        package_loads(tcp, 1.0, edge_directions=[[0.0, 0.0, 1.0]])
    with pytest.raises(ShapeError, match="edge_directions"):
        package_loads(tcp, 1.0, edge_directions=[1.0, 0.0, 0.0])
    with pytest.raises(ShapeError, match="gravity"):
        package_loads(tcp, 1.0, gravity=(0.0, -9.81))
    with pytest.raises(ValidationError, match="TcpMotion"):
        package_loads(np.zeros((3, 3)), 1.0)  # type: ignore[arg-type]


def test_angular_motion_is_neglected() -> None:
    # Point-mass model at the TCP: ω and ω̇ (centripetal and Euler terms of the
    # package's offset from the TCP) do not enter φ.
    still = _motion(LEVEL, [[0.5, 0.0, 1.0]])
    spinning = TcpMotion(position=still.position, rotation=still.rotation,
                         linear_velocity=still.linear_velocity,
                         angular_velocity=[[0.0, 0.0, 3.0]],
                         linear_acceleration=still.linear_acceleration,
                         angular_acceleration=[[1.0, 2.0, 0.0]])
    np.testing.assert_array_equal(package_loads(spinning, 1.0).phi,
                                  package_loads(still, 1.0).phi)
