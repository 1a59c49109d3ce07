"""Section curves: thin-airfoil slope, flat plate at 90 deg, continuity over +-180 deg."""

import numpy as np
import pytest

from ornithopter.aero.sections import helmbold_slope, section_coefficients


def test_small_angle_slope_is_the_given_slope():
    a = 0.01
    c = section_coefficients(np.array([-a, a]), lift_slope=2 * np.pi)
    assert (c.lift[1] - c.lift[0]) / (2 * a) == pytest.approx(2 * np.pi, rel=1e-3)
    assert c.moment == pytest.approx([0, 0], abs=1e-4)  # quarter chord = aerodynamic centre


def test_flat_plate_at_90_degrees():
    c = section_coefficients(np.pi / 2, cd0=0.02, cd90=1.98)
    assert float(c.lift) == pytest.approx(0.0, abs=1e-12)
    assert float(c.drag) == pytest.approx(2.0, abs=1e-9)
    # broadside the normal force acts at mid-chord: C_m,c/4 = -C_N / 4
    assert float(c.moment) == pytest.approx(-2.0 / 4, abs=1e-9)


def test_post_stall_follows_the_normal_force_plate():
    # far from stall the blend weight is ~1: C_N = C_D90 sin(alpha) (Hoerner), plus C_D0 sin
    al = np.radians([40.0, 60.0, 120.0, -50.0])
    c = section_coefficients(al, cd0=0.0, cd90=1.8)
    cn = c.lift * np.cos(al) + c.drag * np.sin(al)
    ct = -c.lift * np.sin(al) + c.drag * np.cos(al)
    assert cn == pytest.approx(1.8 * np.sin(al), rel=1e-6)
    assert ct == pytest.approx(0.0, abs=1e-6)  # a plate without friction: no chord force


def test_reversed_flow_acts_like_attached_flow_backwards():
    eps = 0.05
    fwd = section_coefficients(eps)
    rev = section_coefficients(np.pi + eps)
    # flow from the trailing edge at small incidence: same lift magnitude, centre of
    # pressure at the three-quarter chord
    assert float(rev.lift) == pytest.approx(float(fwd.lift), rel=1e-9)
    cn = float(rev.lift) * np.cos(np.pi + eps) + float(rev.drag) * np.sin(np.pi + eps)
    assert float(rev.moment) == pytest.approx(-cn * 0.5, rel=2e-3)


def test_continuity_over_the_whole_circle():
    al = np.linspace(-np.pi, np.pi, 200001)
    c = section_coefficients(al, alpha_zero=0.05, cm0=-0.05, k_drag=0.1)
    for y in (c.lift, c.drag, c.moment):
        assert np.max(np.abs(np.diff(y))) < 5e-4  # step 3.1e-5 rad: no jumps anywhere
        assert y[0] == pytest.approx(y[-1], abs=1e-12)
    wrapped = section_coefficients(al[::1000] + 2 * np.pi, alpha_zero=0.05, cm0=-0.05,
                                   k_drag=0.1)
    assert wrapped.lift == pytest.approx(c.lift[::1000], abs=1e-12)


def test_helmbold_limits():
    assert helmbold_slope(1e6) == pytest.approx(2 * np.pi, rel=1e-5)
    # slender-wing limit pi AR / 2 (R. T. Jones) for small AR
    assert helmbold_slope(0.01) == pytest.approx(np.pi * 0.01 / 2, rel=1e-3)
