"""The assembled flight model and the simulator (issue 3, items 4 and 7)."""

from __future__ import annotations

import numpy as np
import pytest

import ornithopter as orn
from ornithopter.errors import ModelError
from ornithopter.sim.flight import N_BASE, flight_rhs_k, rk4_k
from ornithopter.sim.inputs import Doublet

from ._parts import (
    CRUISE,
    cruise_input,
    cruise_state,
    joint_motion,
    random_state,
    xdot_from_parts,
)


@pytest.fixture(scope="module")
def model() -> orn.FlightModel:
    return orn.FlightModel()


_x0, _u, _random_state = cruise_state, cruise_input, random_state


def test_rhs_equals_assembly_from_public_parts(model):
    """The compiled RHS = multibody prescribed dynamics + aero + actuators, assembled here
    from the validated Python APIs of each part (a second assembly of the same model)."""
    rng = np.random.default_rng(7)
    for _ in range(10):
        x = _random_state(model, rng)
        u = _u(model) + rng.normal(0, 0.1, model.n_u)
        xdot = model.rhs(0.3, x, u)
        act_dot, wing, p, v, thdd = joint_motion(model, x, u)
        bv = model.system.body_velocities(p, v)
        rho = orn.aero.atmosphere.isa(-x[2]).density
        phase = x[N_BASE + 1] % 1.0
        wr = model.aero.wrenches(bv, rho=float(rho), phase=phase, wing_angle=wing[0],
                                 wing_rate=wing[1])
        expect = xdot_from_parts(model, x, p, v, thdd, wr, act_dot)
        np.testing.assert_allclose(xdot, expect, rtol=1e-10, atol=1e-10)


def _rk4_errors(model, dts, *, T=0.25, dt_ref=6.25e-5):
    x0 = _x0(model)
    u = _u(model)

    def final(dt):
        n = round(T / dt)
        X, ok = rk4_k(x0, 0.0, dt, n, np.tile(u, (2 * n + 1, 1)), model.params)
        assert ok
        return X[-1]

    ref = final(dt_ref)
    return [float(np.linalg.norm(final(dt) - ref)) for dt in dts]


def test_rk4_converges_at_fourth_order_in_vacuum():
    """Multibody + actuators alone: the asymptotic RK4 error ratio 16 per halving."""
    e1, e2 = _rk4_errors(orn.FlightModel(density=0.0), (2e-3, 1e-3))
    assert 12.0 < e1 / e2 < 20.0, e1 / e2


def test_rk4_keeps_its_order_with_aerodynamics(model):
    """With the strip wings (stall crossed twice a stroke by every strip) the RHS is smooth
    (C-infinity section blend), so RK4 converges at least at fourth order; at 1 ms the
    state error over a quarter second is small."""
    e1, e2 = _rk4_errors(model, (1e-3, 5e-4))
    assert e1 / e2 > 12.0, e1 / e2
    assert e1 < 1e-5


def test_dop853_reference_agrees_with_rk4(model):
    x0 = _x0(model)
    a = orn.simulate(model, 0.2, controls=CRUISE, x0=x0, sensors=False)
    b = orn.simulate(model, 0.2, controls=CRUISE, x0=x0, sensors=False, method="dop853")
    for ch in ("u", "w", "q", "theta", "z"):
        np.testing.assert_allclose(a[ch], b[ch], atol=1e-5)


def test_mirror_symmetric_flight_stays_symmetric(model):
    log = orn.simulate(model, 1.0, controls=CRUISE, x0=_x0(model), sensors=False)
    for ch in ("v", "p", "r", "phi", "psi", "y", "aero_fy", "aero_mx", "aero_mz"):
        assert np.max(np.abs(log[ch])) < 1e-9, ch
    assert np.max(np.abs(log["q"])) > 0.1  # while the longitudinal motion is lively


def test_flying_check_ten_seconds(model):
    """Constant throttle and tail from a hand-tuned start: it flaps forward for 10 s at a few
    m/s without crashing, pitch and heave oscillating at the flapping frequency."""
    log = orn.simulate(model, 10.0, controls=CRUISE, x0=_x0(model), seed=3)
    V = log["airspeed"]
    assert 2.0 < V.min() and V.max() < 15.0
    assert abs(log["z"][-1] - log["z"][0]) < 10.0  # no crash, no runaway climb
    assert np.max(np.abs(log["theta"])) < 1.2
    f_flap = np.mean(log["flap_freq"][-5000:])
    f_cmd = float(model.actuators.drive.frequency_command(CRUISE["throttle"]))
    assert 3.0 < f_flap < 6.0 and f_flap == pytest.approx(f_cmd, rel=0.01)
    # dominant line of q and of the heave acceleration over the last 5 s
    t = log.t[-5000:]
    for ch in ("q", "wdot"):
        y = log[ch][-5000:] - log[ch][-5000:].mean()
        f = np.fft.rfftfreq(t.size, t[1] - t[0])
        spec = np.abs(np.fft.rfft(y * np.hanning(t.size)))
        band = f > 1.0
        f_peak = f[band][np.argmax(spec[band])]
        assert abs(f_peak - f_flap) < 0.3 or abs(f_peak - 2 * f_flap) < 0.3, (ch, f_peak)
    # the oscillation is large, like the book's (pitch rate of order rad/s)
    assert np.ptp(log["q"][-1000:]) > 1.0


def test_wing_angle_follows_the_crank(model):
    log = orn.simulate(model, 0.5, controls=CRUISE, x0=_x0(model), sensors=False)
    s = model.vehicle.stroke
    np.testing.assert_allclose(log["wing_angle"], s.angle(log["crank_phase"]), atol=1e-12)
    assert np.all((log["stroke_phase"] >= 0) & (log["stroke_phase"] < 1))


def test_inputs_move_the_tail(model):
    dbl = Doublet(amplitude=0.1, width=0.2, start=0.1)
    log = orn.simulate(model, 0.6, {"elevator": dbl}, controls=CRUISE, x0=_x0(model),
                       sensors=False)
    np.testing.assert_allclose(log["elevator"], CRUISE["elevator"] + dbl(log.t), atol=1e-12)
    # the servo follows the command with a lag: tail pitch moves up then down
    tp = log["tail_pitch"]
    assert tp[log.t < 0.3].max() > CRUISE["elevator"] + 0.05
    assert tp[(log.t > 0.3) & (log.t < 0.55)].min() < CRUISE["elevator"] - 0.05


def test_sensors_sampled_at_their_rates(model):
    log = orn.simulate(model, 1.0, controls=CRUISE, x0=_x0(model), seed=5)
    gy = log["gyro_y"]
    sampled = np.isfinite(gy)
    imu_rate = model.sensors[0].gyro.rate
    assert sampled.sum() == pytest.approx(imu_rate * 1.0, abs=2)
    # gyro = true pitch rate + small errors (noise, bias, filter lag)
    err = gy[sampled] - log["q"][sampled]
    assert np.sqrt(np.mean(err**2)) < 0.3 * np.std(log["q"])
    # accelerometer = specific force at the IMU, rebuilt here from the logged truth
    from ornithopter.rotations import quat_to_dcm

    imu = model.sensors[0]
    nu = np.stack([log[c] for c in "uvw"], axis=1)
    w = np.stack([log[c] for c in "pqr"], axis=1)
    wd = np.stack([log[c] for c in ("pdot", "qdot", "rdot")], axis=1)
    a = np.stack([log[c] for c in ("udot", "vdot", "wdot")], axis=1) + np.cross(w, nu)
    r = np.asarray(imu.location)
    C = quat_to_dcm(np.stack([log[f"q{i}"] for i in range(4)], axis=1))
    g_b = np.einsum("nji,j->ni", C, [0.0, 0.0, 9.80665])
    f = a + np.cross(wd, r) + np.cross(w, np.cross(w, r)) - g_b
    acc = np.stack([log[f"acc_{c}"] for c in "xyz"], axis=1)
    ok = np.isfinite(acc[:, 0])
    ok[: int(0.05 / 1e-3)] = False  # anti-alias filter start-up
    err = acc[ok] - f[ok]
    # (the 50 Hz anti-alias filter lags the 5.6 Hz flapping line and its harmonics)
    assert np.sqrt(np.mean(err**2)) < 0.25 * np.std(f[ok])


def test_bad_arguments_raise(model):
    with pytest.raises(ModelError):
        orn.simulate(model, -1.0)
    with pytest.raises(ModelError):
        orn.simulate(model, 1.0, {"aileron": 0.1})
    with pytest.raises(ModelError):
        orn.simulate(model, 1.0, controls={"flaps": 1.0})
    with pytest.raises(ModelError):
        orn.simulate(model, 1.0, x0=np.zeros(3))
    with pytest.raises(ModelError):
        orn.simulate(model, 1.0, method="euler")
    with pytest.raises(TypeError):
        orn.simulate(model, 1.0, controlz=CRUISE)
    with pytest.raises(ModelError):
        model.rhs(0.0, np.zeros(model.n_x), _u(model))  # zero quaternion


def test_compiled_rhs_direct_call_matches_wrapper(model):
    x = _x0(model)
    u = _u(model)
    np.testing.assert_array_equal(model.rhs(0.0, x, u), flight_rhs_k(0.0, x, u, model.params))


# ---------------------------------------------------------------- added mass in the RHS

@pytest.fixture(scope="module")
def added_model() -> orn.FlightModel:
    """The default vehicle with ``added_mass = true`` on both strip wings."""
    import dataclasses

    veh0 = orn.load_vehicle()
    surfs = tuple(dataclasses.replace(s, params={**s.params, "added_mass": True})
                  if s.kind == "strip_wing" else s for s in veh0.surfaces)
    return orn.FlightModel(dataclasses.replace(veh0, surfaces=surfs))


def test_added_mass_rhs_satisfies_the_full_newton_euler_balance(model, added_model):
    """With added mass the RHS's accelerations close the equations of motion assembled here
    in matrix form from the public parts: (M + M_add) v_dot + C v + g + b_add = a_aero on
    the fuselage rows, and the logged joint torques are the joint rows' remainder, where
    M_add, b_add (aero.strip.added_mass_terms_k) is the added-mass wrench -M_a (J v_dot +
    Jdot v) of every wing evaluated with the accelerations the RHS returned."""
    from ornithopter.aero.strip import added_mass_terms_k
    from ornithopter.multibody.kernels import jacobian_derivatives_k

    m = added_model
    sysm = m.system
    tree = sysm.tree
    assert m.params.added_mass.shape == (sysm.n_b, 6, 6)
    assert model.params.added_mass.shape[0] == 0  # off by default: nothing to evaluate
    rng = np.random.default_rng(23)
    changed = 0.0
    for _ in range(8):
        x = _random_state(m, rng)
        u = _u(m) + rng.normal(0, 0.1, m.n_u)
        xdot = m.rhs(0.3, x, u)
        out = m.outputs(0.3, x, u)
        _d, wing, servo = m.actuators.derivatives(x[N_BASE:], throttle=u[0], servo_u=u[1:])
        theta, thd = m.joint_state(x, u)
        thdd = np.zeros(sysm.n_j)
        for j in m.params.wing_joints:
            thdd[j] = wing[2]
        for i, s in enumerate(m.actuators.servos):
            thdd[s.joint] = servo[i, 2]
        p = np.concatenate([x[0:3], x[3:7] / np.linalg.norm(x[3:7]), theta])
        v = np.concatenate([x[7:13], thd])
        vdot = np.concatenate([xdot[7:13], thdd])
        rho = float(orn.aero.atmosphere.isa(-x[2]).density)
        wr = m.aero.wrenches(sysm.body_velocities(p, v), rho=rho, phase=x[N_BASE + 1] % 1.0,
                             wing_angle=wing[0], wing_rate=wing[1])
        ext = sysm.generalized_force(p, wr)
        J = sysm.frame_jacobians(p)
        m_add, b_add = added_mass_terms_k(m.aero.added_mass(rho=rho), J,
                                          jacobian_derivatives_k(tree, theta), v)
        lhs = (sysm.mass_matrix(p) + m_add) @ vdot + sysm.bias(p, v) + b_add
        scale = np.abs(sysm.mass_matrix(p) @ vdot).max() + np.abs(ext).max()
        np.testing.assert_allclose(lhs[:6], ext[:6], atol=1e-10 * scale)
        tau = np.array([out[f"tau_{n}"] for n in m.joint_names])
        expect = lhs[6:] - ext[6:] + tree.stiffness * theta + tree.damping * thd
        np.testing.assert_allclose(tau, expect, atol=1e-10 * scale)
        # and the term matters: the same state without added mass accelerates differently
        changed = max(changed, float(np.abs(model.rhs(0.3, x, u)[7:13] - xdot[7:13]).max()))
    assert changed > 1e-3, changed


def test_added_mass_keeps_rk4_order(added_model):
    """Over two halvings (2 ms -> 0.5 ms) the error falls by more than 2**3.5: fourth order
    (a third-order scheme would give 64). The per-halving ratios from the 8 m/s cruise are
    not yet monotone (about 14.7, then 11.1), so the test spans both."""
    e1, _e2, e3 = _rk4_errors(added_model, (2e-3, 1e-3, 5e-4))
    assert e1 / e3 > 2.0**7, e1 / e3
