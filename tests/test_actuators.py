"""Actuators: closed-form step responses, limits, crank kinematics (chain rule)."""

import dataclasses
import math

import numpy as np
import pytest

from ornithopter.actuators import (
    ActuatorModel,
    crank_wing_k,
    servo_derivative_k,
    validate_actuators,
    waveform_coefficients,
)
from ornithopter.errors import VehicleError
from ornithopter.vehicle import load_vehicle
from ornithopter.vehicle.model import Actuator, Stroke


def rk4(f, x0, dt, n):
    x = np.array(x0, float)
    out = [x.copy()]
    for _ in range(n):
        k1 = f(x)
        k2 = f(x + 0.5 * dt * k1)
        k3 = f(x + 0.5 * dt * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(x.copy())
    return np.array(out)


@pytest.fixture(scope="module")
def act() -> ActuatorModel:
    return validate_actuators(load_vehicle())


def test_drive_first_order_step_and_crank_phase_closed_form(act):
    d = act.drive
    f0 = 0.0
    fc = d.frequency_command(0.7)
    tau = d.time_constant
    dt, n = 1e-3, 2000
    u = np.zeros(len(act.servos))
    x0 = act.steady_state(throttle=0.0)
    x0[0] = f0
    traj = rk4(lambda x: act.derivatives(x, throttle=0.7, servo_u=u)[0], x0, dt, n)
    t = dt * np.arange(n + 1)
    f_exact = fc + (f0 - fc) * np.exp(-t / tau)
    phi_exact = fc * t + (f0 - fc) * tau * (1 - np.exp(-t / tau))
    assert traj[:, 0] == pytest.approx(f_exact, abs=1e-9)
    assert traj[:, 1] == pytest.approx(phi_exact, abs=1e-9)


def test_drive_limits(act):
    d = act.drive
    assert d.frequency_command(5.0) == d.frequency_command(1.0) <= d.max_frequency
    assert d.frequency_command(-1.0) == d.frequency_command(0.0) >= d.min_frequency
    th = d.throttle_for(0.5 * (d.min_frequency + d.max_frequency))
    assert d.frequency_command(th) == pytest.approx(0.5 * (d.min_frequency + d.max_frequency))


def test_crank_waveform_matches_stroke_and_chain_rule():
    stroke = Stroke(4.0, 0.6, 0.2, ((0.05, -0.03), (0.01, 0.02)))
    mean, a, b = waveform_coefficients(stroke)
    # at constant frequency: the vehicle Stroke's own derivatives (a separate implementation)
    for s in np.linspace(0, 1, 7):
        th, thd, thdd = crank_wing_k(s, 4.0, 0.0, mean, a, b)
        assert (th, thd, thdd) == pytest.approx(stroke.derivatives(s), rel=1e-12, abs=1e-12)
    # with a changing frequency f(t) = 3 + 2 t: finite differences of theta(phi(t))
    h = 1e-5
    for t in (0.1, 0.37, 0.8):
        def theta(tt):
            phi = 3 * tt + tt**2
            return crank_wing_k(phi, 3 + 2 * tt, 2.0, mean, a, b)[0]
        phi = 3 * t + t**2
        _, thd, thdd = crank_wing_k(phi, 3 + 2 * t, 2.0, mean, a, b)
        assert thd == pytest.approx((theta(t + h) - theta(t - h)) / (2 * h), rel=1e-7)
        assert thdd == pytest.approx((theta(t + h) - 2 * theta(t) + theta(t - h)) / h**2,
                                     rel=1e-4)


def servo_run(par, u, x0=0.0, dt=1e-4, n=5000):
    def f(x):
        xd, vd, _ = servo_derivative_k(par, x[0], x[1], u)
        return np.array([xd, vd])
    return dt * np.arange(n + 1), rk4(f, [x0, 0.0], dt, n)


def test_servo_underdamped_step_closed_form():
    wn, zeta = 40.0, 0.5
    par = np.array([wn, zeta, 1e6, -1.0, 1.0])
    t, x = servo_run(par, 0.3)
    wd = wn * math.sqrt(1 - zeta**2)
    exact = 0.3 * (1 - np.exp(-zeta * wn * t) * (np.cos(wd * t)
                                                 + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t)))
    assert x[:, 0] == pytest.approx(exact, abs=1e-8)
    overshoot = x[:, 0].max() / 0.3 - 1
    assert overshoot == pytest.approx(math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2)),
                                      rel=1e-4)


def test_servo_rate_limit_gives_a_ramp():
    par = np.array([40.0, 0.8, 2.0, -1.0, 1.0])
    t, x = servo_run(par, 0.8, n=10000)
    mid = (x[:, 0] > 0.1) & (x[:, 0] < 0.6)
    slope = np.diff(x[mid, 0]) / np.diff(t[mid])
    assert slope == pytest.approx(2.0, rel=1e-9)
    assert x[-1, 0] == pytest.approx(0.8, abs=1e-3)
    assert np.all(np.abs(np.diff(x[:, 0]) / 1e-4) <= 2.0 + 1e-9)


def test_servo_position_limits():
    par = np.array([40.0, 0.3, 100.0, -0.5, 0.5])
    _, x = servo_run(par, 2.0)  # command beyond the stop, lightly damped
    assert x[:, 0].max() <= 0.5 + 100.0 * 1e-4  # at most one step past the hard stop
    assert x[-1, 0] == pytest.approx(0.5, abs=1e-3)
    xd, _, acc = servo_derivative_k(par, 0.5, 1.0, 2.0)
    assert xd == 0.0 and acc == 0.0


def test_validation_names_file_and_field():
    veh = load_vehicle()
    bad = tuple(
        Actuator(a.name, a.kind, {**a.params, "damping_ratio": -1.0}) if a.kind == "servo"
        else a for a in veh.actuators)

    with pytest.raises(VehicleError) as err:
        validate_actuators(dataclasses.replace(veh, actuators=bad, source="x.toml"))
    assert err.value.file == "x.toml" and err.value.field.endswith(".damping_ratio")
    typo = (*veh.actuators, Actuator("s", "servo", {"joint": "tail_pitch", "inptu": "x"}))
    with pytest.raises(VehicleError):
        validate_actuators(dataclasses.replace(veh, actuators=typo))
    with pytest.raises(VehicleError, match="flapping_drive"):
        validate_actuators(dataclasses.replace(veh, actuators=()))


def test_default_vehicle_actuators(act):
    assert {s.role for s in act.servos} == {"tail_pitch", "tail_roll"}
    assert act.state_names[:2] == ("flap_freq", "crank_phase")
    # the default stroke frequency is reachable
    veh = load_vehicle()
    th = act.drive.throttle_for(veh.stroke.frequency)
    assert 0 < th < 1
