"""Actuator workflows: flapping drive from stroke timing, servos from command and angle."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

import ornithopter as orn
from ornithopter.errors import IdentificationError
from ornithopter.log import FlightLog
from ornithopter.sim.inputs import Doublet
from ornithopter.sysid.workflows.actuator import identify_drive, identify_servo

DT = 1e-3  # simulation step [s]; the sensors' anti-alias filters run at this rate
# the default vehicle file's drive (gain [Hz per unit throttle], offset [Hz], tau [s]);
# servos wn 35 rad/s, zeta 0.7
_D = next(a.params for a in orn.load_vehicle().actuators if a.kind == "flapping_drive")
DRIVE = np.array([_D["gain"], _D["offset"], _D["time_constant"]])
F_CRUISE = _D["gain"] * 0.8 + _D["offset"]  # flapping frequency at the 0.8 throttle cruise [Hz]


def _throttle(t):
    return 0.1 * ((t >= 1.0) & (t < 2.5)) - 0.1 * ((t >= 2.5) & (t < 4.0)) + 0.05 * (t >= 5.0)


def _held(sig, period=0.005):
    """The command as the avionics send it: sampled and held at 200 Hz (so the logged
    command at 200 Hz is exactly what the servo saw)."""
    return lambda t: sig(np.floor(np.asarray(t) / period + 1e-6) * period)


@pytest.fixture(scope="module")
def flight():
    model = orn.FlightModel()
    x0 = model.initial_state(airspeed=5.0, pitch=0.4, throttle=0.8)
    inputs = {"throttle": _throttle, "elevator": _held(Doublet(0.1, 0.3, start=0.5)),
              "rudder": _held(Doublet(0.1, 0.2, start=2.0))}
    return orn.simulate(model, 6.0, inputs=inputs, controls={"throttle": 0.8, "elevator": -0.25},
                        x0=x0, dt=DT, seed=2)


def _wing_sensor_delay(f_flap):
    """Phase delay [s] at f_flap of the 2nd-order Butterworth anti-alias filter of the
    default wing-angle sensor (cutoff 50 Hz, run at the simulation rate), from scipy."""
    sos = signal.butter(2, 50.0, fs=1 / DT, output="sos")
    _w, h = signal.sosfreqz(sos, worN=[f_flap], fs=1 / DT)
    return float(-np.angle(h[0]) / (2 * np.pi * f_flap))


def test_drive_true_wing_angle_recovers_file_values(flight):
    d = identify_drive(flight, wing_channel="wing_angle")
    assert np.all(np.abs(d.theta - DRIVE) < 3 * d.std_err), (d.theta, d.std_err)
    assert np.all(d.std_err < [0.05, 0.05, 0.005])
    assert d.oe.converged
    # the stroke-mean frequency reproduces the measured one
    assert np.max(np.abs(d.stroke_frequency - d.model_frequency)) < 0.01


def test_drive_from_noisy_sensor_with_filter_delay(flight):
    d = identify_drive(flight, edge_delay=_wing_sensor_delay(F_CRUISE))
    assert np.all(np.abs(d.theta - DRIVE) < 3 * d.std_err), (d.theta, d.std_err)
    # without the delay correction the lag comes out longer by about the delay
    d0 = identify_drive(flight)
    lag = _wing_sensor_delay(F_CRUISE)
    assert d0.time_constant - d.time_constant == pytest.approx(lag, rel=0.5)
    assert "tau" in d.table()


@pytest.mark.parametrize("cmd,ang", [("elevator", "tail_pitch"), ("rudder", "tail_roll")])
def test_servo_from_noisy_200hz_angle(flight, cmd, ang):
    rng = np.random.default_rng(11)
    k = slice(0, None, 5)  # 200 Hz
    t = flight.t[k]
    angle = flight[ang][k] + 0.002 * rng.standard_normal(t.size)
    log = FlightLog(t, {cmd: flight[cmd][k], ang: angle})
    s = identify_servo(log, command=cmd, angle=ang)
    assert abs(s.natural_frequency - 35.0) < 3 * s.std_err[0], (s.natural_frequency, s.std_err)
    assert abs(s.damping_ratio - 0.7) < 3 * s.std_err[1], (s.damping_ratio, s.std_err)
    # equation error on smoothed derivatives lands near, not on, the answer
    assert s.wn_equation_error == pytest.approx(35.0, rel=0.35)  # smoothing bias: a start
    rms = np.sqrt(np.mean((s.angle - s.model_angle) ** 2))
    assert rms == pytest.approx(0.002, rel=0.15)
    assert "zeta" in s.table()


def test_bad_input(flight):
    with pytest.raises(IdentificationError):
        identify_drive(FlightLog(flight.t, {"wing_angle": flight["wing_angle"]}))
    const = FlightLog(flight.t, {"throttle": np.full(flight.t.size, 0.8),
                                 "wing_angle": flight["wing_angle"]})
    with pytest.raises(IdentificationError, match="constant"):
        identify_drive(const)
    with pytest.raises(IdentificationError):
        identify_servo(flight, command="nope")
    with pytest.raises(TypeError):
        identify_servo(flight, comand="elevator")
