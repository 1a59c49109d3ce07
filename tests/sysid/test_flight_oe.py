"""Nonlinear output error on the full flight model (FlightOutputErrorModel)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import ornithopter as orn
from ornithopter.errors import ModelError
from ornithopter.log import FlightLog
from ornithopter.sysid import Manoeuvre, output_error
from ornithopter.sysid.workflows.flight_oe import FlightOutputErrorModel

SURF = ["wing_right", "wing_left", "tail_poly"]
DT = 0.01  # 100 Hz record


@pytest.fixture(scope="module")
def setup():
    fm = orn.FlightModel(surfaces=SURF)
    x0 = fm.initial_state(airspeed=5.0, pitch=0.4, throttle=0.8)
    t = np.arange(201) * DT
    elev = -0.25 + 0.1 * np.sin(2 * np.pi * 0.9 * t) + 0.05 * np.sin(2 * np.pi * 2.3 * t + 1)
    cmds = FlightLog(t, {"throttle": np.full(t.size, 0.8), "elevator": elev,
                         "rudder": np.zeros(t.size)})
    return fm, x0, t, cmds


def test_simulation_matches_orn_simulate(setup):
    """The adapter's compiled run equals orn.simulate (independent input table and driver)
    flown with the same commands (a log of commands is interpolated linearly by both)."""
    fm, x0, t, cmds = setup
    log = orn.simulate(fm, 2.0, inputs=cmds, x0=x0, dt=DT, sensors=False)
    outs = ["u", "w", "q", "theta", "qdot", "tail_pitch", "alpha"]
    oe = FlightOutputErrorModel(fm, ["tail_poly.Cm.alpha"], outs)
    man = Manoeuvre(t, np.column_stack([cmds[k] for k in fm.input_names]),
                    np.zeros((t.size, len(outs))), x0=x0)
    y = oe.simulate(oe.theta0, man)
    for j, ch in enumerate(outs):
        np.testing.assert_allclose(y[:, j], log[ch], rtol=0, atol=1e-10)
    # the parameter really is the one the file gives, and changing it changes the flight
    assert oe.theta0[0] == pytest.approx(-3.32)
    y2 = oe.simulate(np.array([-2.5]), man)
    assert np.max(np.abs(y2[:, 2] - y[:, 2])) > 0.05
    # the model's own parameters are untouched
    assert fm.params.aero.r_coef[0].min() == pytest.approx(-3.32)


def test_recovers_tail_coefficients_within_three_sigma(setup):
    fm, x0, t, cmds = setup
    names = ["tail_poly.Cm.alpha", "tail_poly.CZ.alpha", "flap_drive.time_constant"]
    oe = FlightOutputErrorModel(fm, names, ["q", "theta", "w", "flap_freq"])
    u = np.column_stack([cmds[k] for k in fm.input_names])
    u[:, 0] = 0.8 + 0.1 * (t > 0.5)  # a throttle step excites the drive
    clean = oe.simulate(oe.theta0, Manoeuvre(t, u, np.zeros((t.size, 4)), x0=x0))
    rng = np.random.default_rng(4)
    sig = np.array([0.02, 0.002, 0.02, 0.01])
    man = Manoeuvre(t, u, clean + sig * rng.standard_normal(clean.shape), x0=x0)
    start = oe.theta0 * np.array([0.8, 1.2, 1.3])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = output_error(oe, man, start, max_iter=20)
    assert res.converged
    err = res.theta - oe.theta0
    assert np.all(np.abs(err) < 3 * res.std_err), (err, res.std_err)
    assert np.all(res.std_err < 0.05 * np.abs(oe.theta0))
    np.testing.assert_allclose(np.sqrt(np.diag(res.noise_cov)), sig, rtol=0.2)


def test_bad_parameters(setup):
    fm = setup[0]
    with pytest.raises(ModelError, match="no term"):
        FlightOutputErrorModel(fm, ["tail_poly.Cm.q"], ["q"])
    # a term row of the file carries all six outputs: Cm.beta exists (as 0)
    assert FlightOutputErrorModel(fm, ["tail_poly.Cm.beta"], ["q"]).theta0[0] == 0.0
    with pytest.raises(ModelError, match="unknown parameter"):
        FlightOutputErrorModel(fm, ["nose.gain"], ["q"])
    with pytest.raises(ModelError, match="unknown outputs"):
        FlightOutputErrorModel(fm, ["flap_drive.gain"], ["qq"])
    m = FlightOutputErrorModel(fm, ["flap_drive.time_constant"], ["q"])
    with pytest.raises(ModelError):
        m.params_for(np.array([-1.0]))
    with pytest.raises(TypeError):
        FlightOutputErrorModel(fm, ["flap_drive.gain"], ["q"], sub_steps=2)
