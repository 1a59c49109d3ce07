"""Stroke mass-property analysis against closed forms."""

from __future__ import annotations

import numpy as np
import pytest

import ornithopter as orn
from ornithopter.errors import VehicleError
from ornithopter.vehicle import vehicle_from_dict
from ornithopter.vehicle.analysis import stroke_mass_variation, stroke_positions

M_F, M_W, R_W, A_ISO = 0.3, 0.05, 0.4, 1e-5
F = (1e-3, 4e-3, 4.5e-3)


def two_point_wings(amplitude=0.5, mean=0.2):
    """Fuselage at the origin, wings as isotropic blobs at y = +-R on hinges at the origin."""
    wing = {"mass": M_W, "inertia": np.diag([A_ISO] * 3).tolist()}
    return vehicle_from_dict({
        "schema_version": 1, "name": "points",
        "stroke": {"frequency": 4.0, "amplitude": amplitude, "mean": mean},
        "bodies": [
            {"name": "fuselage", "mass": M_F, "com": [0, 0, 0], "inertia": np.diag(F).tolist()},
            {"name": "r", "parent": "fuselage", "com": [0, R_W, 0], **wing,
             "joint": {"axis": [-1, 0, 0], "origin": [0, 0, 0], "role": "wing_right"}},
            {"name": "l", "parent": "fuselage", "com": [0, -R_W, 0], **wing,
             "joint": {"axis": [1, 0, 0], "origin": [0, 0, 0], "role": "wing_left"}},
        ],
    })


def test_closed_form_excursion_and_yaw_inertia():
    amp, mean = 0.5, 0.2
    veh = two_point_wings(amp, mean)
    var = stroke_mass_variation(veh, orn.MultibodySystem(veh).mass_properties, n_phase=200)
    M = M_F + 2 * M_W
    # wing CoMs at z = -R sin(theta) (tip up = -z), y cancels: CoM moves along z only
    hi, lo = mean + amp, mean - amp
    assert var.com_excursion == pytest.approx(2 * M_W * R_W * (np.sin(hi) - np.sin(lo)) / M,
                                              rel=1e-12)
    np.testing.assert_allclose(var.com[:, :2], 0.0, atol=1e-15)
    # yaw: Izz = F_z + 2 a + 2 m R^2 cos^2(theta), max at theta = 0, min at the largest |theta|
    izz = lambda th: F[2] + 2 * A_ISO + 2 * M_W * R_W**2 * np.cos(th) ** 2  # noqa: E731
    expected = (izz(0.0) - izz(hi)) / izz(hi)
    assert var.inertia_change[2] == pytest.approx(expected, rel=1e-3)  # sampled at 200 phases
    assert var.max_inertia_change == var.inertia_change.max()
    assert var.phase.shape == (200,) and var.com.shape == (200, 3)


def test_stroke_positions():
    veh = two_point_wings(0.5, 0.2)
    p = stroke_positions(veh, 0.0)
    np.testing.assert_array_equal(p[:7], [0, 0, 0, 1, 0, 0, 0])
    np.testing.assert_allclose(p[7:], 0.7)  # phase 0: top of the stroke
    np.testing.assert_allclose(stroke_positions(veh, 0.5)[7:], -0.3)
    np.testing.assert_allclose(stroke_positions(veh, None)[7:], 0.2)
    np.testing.assert_allclose(stroke_positions(veh, 0.3, wing_angle=0.1)[7:], 0.1)


def test_bad_inputs():
    veh = two_point_wings()
    mp = orn.MultibodySystem(veh).mass_properties
    with pytest.raises(VehicleError):
        stroke_mass_variation(veh, mp, n_phase=2)
    with pytest.raises(TypeError):
        stroke_mass_variation(veh, mp, 10)  # keyword-only
    no_wings = vehicle_from_dict({
        "schema_version": 1, "name": "rigid", "stroke": {"frequency": 1.0, "amplitude": 0.0},
        "bodies": [{"name": "f", "mass": 1.0, "com": [0, 0, 0],
                    "inertia": np.eye(3).tolist()}]})
    with pytest.raises(VehicleError, match="wing_right"):
        stroke_positions(no_wings, 0.0)
