"""Rotary gusts in the flight model's RHS: the air's angular velocity (WindField.rates)."""

from __future__ import annotations

import numpy as np
import pytest

import ornithopter as orn
from ornithopter.aero.wind import WindField, dryden_rotary_turbulence, dryden_turbulence
from ornithopter.errors import ModelError
from ornithopter.rotations import quat_to_dcm
from ornithopter.sim.flight import N_BASE, flight_rhs_k, outputs_k, rk4_k

from ._parts import CRUISE, cruise_input, cruise_state, joint_motion, random_state, xdot_from_parts

AERO = ("aero_fx", "aero_fy", "aero_fz", "aero_mx", "aero_my", "aero_mz")


@pytest.fixture(scope="module")
def model() -> orn.FlightModel:
    return orn.FlightModel()


_u, _random_state = cruise_input, random_state


def _x0(model, **kw):
    """The cruise start with wings level (pitch 0), heading north."""
    return cruise_state(model, **{"pitch": 0.0, **kw})


def _aero(model, x, u, P=None):
    out = model.outputs(0.0, x, u, P)
    return np.array([out[k] for k in AERO])


def test_rhs_with_rotating_air_equals_assembly_from_public_parts(model):
    """Second derivation: the air velocity w + Omega x r evaluated at every body's origin
    from the public body poses (NED -> fuselage -> body), the body twists relative to the
    air handed to the public aero wrapper, then generalized force and prescribed dynamics."""
    rng = np.random.default_rng(3)
    sysm = model.system
    for _ in range(6):
        x = _random_state(model, rng)
        u = _u(model) + rng.normal(0, 0.1, model.n_u)
        w_ned = rng.normal(0.0, 2.0, 3)
        om_ned = rng.normal(0.0, 1.0, 3)
        P = model.params_with_wind(WindField(0.0, 1.0, w_ned[None], om_ned[None]))
        xdot = model.rhs(0.3, x, u, P)
        act_dot, wing, p, v, thdd = joint_motion(model, x, u)
        bv = sysm.body_velocities(p, v)
        poses = sysm.body_poses(p)
        c_nb = quat_to_dcm(x[3:7] / np.linalg.norm(x[3:7]))
        w_f, om_f = c_nb.T @ w_ned, c_nb.T @ om_ned  # fuselage axes
        rel = bv.copy()
        wind_b = np.empty((sysm.n_b, 3))
        for i in range(sysm.n_b):
            R = poses.rotation[i]  # body i -> fuselage
            wind_b[i] = R.T @ (w_f + np.cross(om_f, poses.origin[i]))
            rel[i, 3:] -= R.T @ om_f
        rho = float(orn.aero.atmosphere.isa(-x[2]).density)
        wr = model.aero.wrenches(rel, rho=rho, wind_b=wind_b, phase=x[N_BASE + 1] % 1.0,
                                 wing_angle=wing[0], wing_rate=wing[1])
        expect = xdot_from_parts(model, x, p, v, thdd, wr, act_dot)
        np.testing.assert_allclose(xdot, expect, rtol=1e-10, atol=1e-10)


def test_rotating_air_equals_counter_rotating_body(model):
    """Galilean/rigid-motion equivalence: with wind w and air rotation Omega (NED), the
    aerodynamic wrench at body velocity (v, omega) equals the still-air one at
    (v - C^T w, omega - C^T Omega), same joint state (only the relative motion matters)."""
    rng = np.random.default_rng(5)
    u = _u(model)
    for k in range(8):
        x = _random_state(model, rng)
        om = rng.normal(0.0, 1.5, 3)
        w = np.zeros(3) if k < 4 else rng.normal(0.0, 2.0, 3)  # rotation alone, then both
        P = model.params_with_wind(WindField(0.0, 1.0, w[None], om[None]))
        c_nb = quat_to_dcm(x[3:7] / np.linalg.norm(x[3:7]))
        xs = x.copy()
        xs[7:10] -= c_nb.T @ w
        xs[10:13] -= c_nb.T @ om
        a_gust = _aero(model, x, u, P)
        a_still = _aero(model, xs, u)
        np.testing.assert_allclose(a_gust, a_still, rtol=1e-12, atol=1e-12 * np.abs(a_still).max())
        assert np.abs(a_gust - _aero(model, x, u)).max() > 1e-3  # the gust does something


def test_zero_rates_are_bit_identical_to_no_rates(model):
    """A zero rate table costs a flag test and changes nothing, bit for bit: interpolated
    (a many-row zero table in FlightParams) or dropped by params_with_wind."""
    rng = np.random.default_rng(9)
    turb = dryden_turbulence(airspeed=8.0, duration=0.5, dt=1e-3, seed=4,
                             sigma=(0.5, 0.5, 0.5), length=(20.0, 20.0, 10.0))
    P0 = model.params_with_wind(turb)
    zeros = np.zeros_like(turb.values)
    Pz = model.params_with_wind(WindField(turb.t0, turb.dt, turb.values, zeros))
    assert Pz.wind_rates.shape == (1, 3)
    zeros.setflags(write=False)  # typed like the model's tables: no new compilation
    Pt = P0._replace(wind_rates=zeros)  # the RHS interpolates zeros and skips
    u = _u(model)
    for _ in range(4):
        x = _random_state(model, rng)
        for P in (Pz, Pt):
            np.testing.assert_array_equal(flight_rhs_k(0.123, x, u, P),
                                          flight_rhs_k(0.123, x, u, P0))
    x0 = _x0(model)
    U = np.tile(u, (2 * 200 + 1, 1))
    X0, ok0 = rk4_k(x0, 0.0, 1e-3, 200, U, P0)
    Xt, okt = rk4_k(x0, 0.0, 1e-3, 200, U, Pt)
    assert ok0 and okt
    np.testing.assert_array_equal(Xt, X0)
    T = np.arange(201) * 1e-3
    np.testing.assert_array_equal(outputs_k(T, Xt, U[::2], Pt), outputs_k(T, X0, U[::2], P0))


def test_roll_gust_moment_sign_and_size(model):
    """p_g = dw_g/dy > 0: the air at the right wing (y > 0) moves down relative to the left,
    so the right wing's angle of attack falls (its relative wind comes from above), its lift
    falls and the left wing's rises: a positive (right-wing-down) rolling moment. That is
    the roll damping of a body rate p = -p_g. Checked with the wings held still (flapping
    frequency zero) at eight crank angles, where the strips are in their attached-flow
    range, and as the stroke average of the flapping wing."""
    u = _u(model)
    x = _x0(model)  # wings level, heading north: body axes = turbulence axes = NED
    pg = 0.3
    P = model.params_with_wind(WindField(0.0, 1.0, np.zeros((1, 3)), np.array([[pg, 0, 0]])))
    dl_frozen, dl_flap = [], []
    for ph in np.linspace(0.0, 1.0, 8, endpoint=False):
        for freq, acc in ((0.0, dl_frozen), (x[N_BASE], dl_flap)):
            xs = x.copy()
            xs[N_BASE], xs[N_BASE + 1] = freq, ph
            a_g = model.outputs(0.0, xs, u, P)
            a_0 = model.outputs(0.0, xs, u)
            xb = xs.copy()
            xb[10] = -pg
            a_b = model.outputs(0.0, xb, u)
            acc.append(a_g["aero_mx"] - a_0["aero_mx"])
            assert a_g["aero_mx"] == pytest.approx(a_b["aero_mx"], rel=1e-12, abs=1e-14)
    assert min(dl_frozen) > 0.0
    assert np.mean(dl_flap) > 0.0
    # small gusts: linear in p_g (the moment is a damping derivative times p_g)
    xs = x.copy()
    xs[N_BASE] = 0.0
    P2 = model.params_with_wind(WindField(0.0, 1.0, np.zeros((1, 3)),
                                          np.array([[pg / 10, 0, 0]])))
    d1 = model.outputs(0.0, xs, u, P)["aero_mx"] - model.outputs(0.0, xs, u)["aero_mx"]
    d2 = model.outputs(0.0, xs, u, P2)["aero_mx"] - model.outputs(0.0, xs, u)["aero_mx"]
    assert d2 == pytest.approx(d1 / 10, rel=0.05)


def test_dryden_rates_are_the_mil_gradients_of_the_air_velocity():
    """Finite differences of the air velocity field the stored rates define
    (WindField.air_velocity = w + Omega x r, as the RHS applies it) along the turbulence
    axes reproduce the MIL-F-8785C definitions p_g = dw/dy, q_g = dw/dx, r_g = -dv/dx."""
    heading = 0.7
    g = dryden_rotary_turbulence(airspeed=8.0, span=1.2, duration=2.0, dt=0.01, seed=21,
                                 sigma=(1.0, 1.0, 1.0), length=(30.0, 30.0, 10.0),
                                 heading=heading)
    f = g.field
    assert f.rates is not None and np.array_equal(f.values, g.wind.values)
    ch, sh = np.cos(heading), np.sin(heading)
    ex = np.array([ch, sh, 0.0])  # turbulence x (flight direction), NED
    ey = np.array([-sh, ch, 0.0])  # turbulence y (right)
    ez = np.array([0.0, 0.0, 1.0])
    h = 0.05
    for k in (0, 37, 150):
        t = f.times[k]

        def air(r, t=t):
            vel = f.air_velocity(t, r)
            return np.array([vel @ ex, vel @ ey, vel @ ez])  # turbulence axes

        dwdy = (air(h * ey)[2] - air(-h * ey)[2]) / (2 * h)
        dwdx = (air(h * ex)[2] - air(-h * ex)[2]) / (2 * h)
        dvdx = (air(h * ex)[1] - air(-h * ex)[1]) / (2 * h)
        scale = np.abs(g.mil[k]).max()
        np.testing.assert_allclose([dwdy, dwdx, -dvdx], g.mil[k], rtol=1e-9,
                                   atol=1e-12 * scale)
        assert scale > 0.0


def test_windfield_rates_api():
    w = WindField(0.0, 0.5, np.zeros((3, 3)), [[0, 0, 0], [1, 2, 3], [0, 0, 0]])
    np.testing.assert_allclose(w.rates_at(0.75), [0.5, 1.0, 1.5])
    np.testing.assert_allclose(w.at(0.75), 0.0)
    assert WindField(0.0, 1.0, np.zeros((1, 3))).rates_at([0.0, 1.0]).shape == (2, 3)
    s = w + WindField(0.0, 1.0, [[1.0, 0, 0]], [[0, 0, 1.0]])
    np.testing.assert_allclose(s.rates[1], [1, 2, 4])
    np.testing.assert_allclose(s.values[:, 0], 1.0)
    with pytest.raises(ModelError, match="shape"):
        WindField(0.0, 1.0, np.zeros((3, 3)), np.zeros((2, 3)))
    with pytest.raises(ModelError, match="finite"):
        WindField(0.0, 1.0, np.zeros((1, 3)), [[np.nan, 0, 0]])
    g = dryden_rotary_turbulence(airspeed=8.0, span=1.0, duration=0.1, dt=0.01, seed=1,
                                 sigma=(1, 1, 1), length=(10, 10, 10))
    with pytest.raises(ModelError, match="field"):
        orn.FlightModel().params_with_wind(g)


def test_dryden_gusts_flown_through_simulate(model):
    """Flown through orn.simulate(wind=gusts.field): the roll rate departs from the flight
    with the translational gusts only, and (small gusts) that departure superposes with
    the response to the rotation alone, p(trans + rot) - p(trans) = p(rot) - p(still), up
    to a residual of second order in the gust: its relative size falls in proportion to
    the gust intensity (here 0.1 -> 0.03 m/s, ratio 3.3)."""
    T = 0.5
    x0 = _x0(model, pitch=0.1)
    rel = {}
    for s in (0.1, 0.03):
        g = dryden_rotary_turbulence(airspeed=8.0, span=float(model.vehicle.reference["span"]),
                                     duration=T, dt=1e-3, seed=8, sigma=(s, s, s),
                                     length=(20.0, 20.0, 5.0))
        rot_only = WindField(g.wind.t0, g.wind.dt, np.zeros_like(g.wind.values), g.rates)
        runs = {}
        for name, wind in (("full", g.field), ("trans", g.wind), ("rot", rot_only),
                           ("still", None)):
            log = orn.simulate(model, T, wind=wind, x0=x0, controls=CRUISE, sensors=False)
            runs[name] = np.asarray(log["p"])
        d_full = runs["full"] - runs["trans"]
        d_rot = runs["rot"] - runs["still"]
        rms = np.sqrt(np.mean(d_full**2))
        # the rotation matters: comparable to the translational gusts' own roll response
        assert rms > 0.3 * np.sqrt(np.mean((runs["trans"] - runs["still"]) ** 2))
        rel[s] = np.sqrt(np.mean((d_full - d_rot) ** 2)) / rms
    assert rel[0.03] < 0.15
    assert 2.0 < rel[0.1] / rel[0.03] < 4.5
