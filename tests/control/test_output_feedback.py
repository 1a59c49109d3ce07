"""Output feedback (periodic LQG on the avionics) and lateral control of the flight model.

Oracles: the avionics output map of the filter's design model against central differences
of the nonlinear measurement function flown in the loop (a second derivation of C and D:
the loop's compiled measurement and the flight model's RHS, not the linearization's output
code); the truth (true deviation from the orbit) for the estimate; the linear sampled
closed loop's multipliers (separation: controller ∪ estimator) for the nonlinear decay.
Everything is derived from the computed trim (the vehicle may be recalibrated).
"""

import numpy as np
import pytest
from _control_cases import flight_dx0, strokes_needed

import ornithopter as orn
from ornithopter.aero.wind import discrete_gust
from ornithopter.control.design import BRYSON, LATERAL_STATES, design, measurement_model
from ornithopter.errors import ModelError
from ornithopter.linear.linearization import retract
from ornithopter.sim.closed_loop import (
    AVIONICS_CHANNELS,
    avionics,
    avionics_outputs,
    reduced_names,
    simulate_closed_loop,
)

N_STEPS = 100


@pytest.fixture(scope="module")
def setup():
    from ornithopter.linear.linearization import linearize
    from ornithopter.linear.periodic_trim import trim

    model = orn.FlightModel()
    tr = trim(model, n_steps=N_STEPS)
    ltp = linearize(model, tr)
    lon = design(model, tr, ltp, "periodic_lqg")
    return model, tr, ltp, lon


def _scale(fb):
    return np.array([BRYSON[s] for s in fb.states])


def test_measurement_model_matches_finite_differences_of_the_loop_measurement(setup):
    model, tr, ltp, _ = setup
    from ornithopter.control.design import reduced_plant

    names = reduced_names(model)
    states = tuple(s for s in names if s not in ("x", "y", "z", "crank_phase"))
    red = reduced_plant(ltp, states=states, inputs=model.input_names)
    mm = measurement_model(model, tr, red, AVIONICS_CHANNELS)
    av = avionics(model)
    h = 1e-6
    full = [names.index(s) for s in states]
    for k in (0, 23, 61):
        xb = np.array(tr.states[k])
        u = np.array(tr.u)
        C = np.empty((9, len(states)))
        for c, i in enumerate(full):
            e = np.zeros(model.n_x - 1)
            e[i] = h
            yp = [avionics_outputs(av, x, model.rhs(0.0, x, u))
                  for x in (retract(xb, e), retract(xb, -e))]
            C[:, c] = (yp[0] - yp[1]) / (2 * h)
        D = np.empty((9, model.n_u))
        for j in range(model.n_u):
            du = np.zeros(model.n_u)
            du[j] = h
            yp = [avionics_outputs(av, xb, model.rhs(0.0, xb, u + s * du)) for s in (1, -1)]
            D[:, j] = (yp[0] - yp[1]) / (2 * h)
        scale = np.abs(C).max(axis=1, keepdims=True) + 1e-3
        np.testing.assert_allclose(mm.C[k] / scale, C / scale, atol=2e-5)
        np.testing.assert_allclose(mm.D[k], D, atol=2e-5 * max(1.0, np.abs(D).max()))


def test_on_the_orbit_the_filter_sees_nothing(setup):
    model, tr, _, lon = setup
    r = simulate_closed_loop(model, lon.feedback, 2 * tr.period, trim=tr,
                             sensor_errors="none")
    assert np.abs(r.measurements).max() < 1e-6
    assert np.abs(r.estimate).max() < 1e-6
    np.testing.assert_allclose(r.commands[:, :2], np.broadcast_to(tr.u[:2], (len(r.commands), 2)),
                               atol=1e-6)


def test_noise_free_estimate_converges_to_the_truth_and_loop_returns(setup):
    model, tr, _, lon = setup
    d = lon
    assert d.stable and d.estimator.stable
    n = strokes_needed(d.spectral_radius, 0.05)
    r = simulate_closed_loop(model, d.feedback, n * tr.period + 1e-9, trim=tr,
                             dx0=flight_dx0(model, w=1.0, att_y=0.1), sensor_errors="none")
    sc = _scale(d.feedback)
    err = np.sqrt(np.mean(((r.estimate - r.deviation) / sc) ** 2, axis=1))
    dev0 = np.sqrt(np.mean((r.deviation[0] / sc) ** 2))
    K = d.feedback.samples_per_stroke
    assert err[0] > 0.1 * dev0                 # one sample does not tell the state
    assert np.all(err[2 * K:] < 0.05 * dev0)   # and knows the state after two strokes
    e = r.stroke_error(sc)
    p = np.arange(1, 6)
    # decay within the linear LQG loop's envelope (separation: max(regulator, estimator))
    assert np.all(e[p] <= 2.0 * d.spectral_radius ** p * e[0] + 1e-3)
    assert e[-1] < 0.15 * e[0] and not r.diverged


def test_sensor_noise_and_bias_the_loop_rides_out_a_gust(setup):
    model, tr, _, lon = setup
    T = tr.period
    n = 4 + strokes_needed(lon.spectral_radius, 0.01)   # the gust lasts about 4 strokes
    wind = discrete_gust(amplitude=1.5, gradient_distance=2.0, airspeed=tr.mean_airspeed,
                         start=T, duration=(n + 1) * T, dt=T / N_STEPS)
    sc = _scale(lon.feedback)
    exact = simulate_closed_loop(model, lon.feedback, n * T + 1e-9, trim=tr, wind=wind,
                                 sensor_errors="none")
    noisy = simulate_closed_loop(model, lon.feedback, n * T + 1e-9, trim=tr, wind=wind,
                                 sensor_errors="model", seed=3)
    for r in (exact, noisy):
        e = r.stroke_error(sc)
        assert not r.diverged
        assert e.max() > 0.2                    # the gust did disturb the vehicle
    assert exact.stroke_error(sc)[-1] < 0.01 * exact.stroke_error(sc).max()
    # with noise and biases the loop returns to a band about the orbit set by the sensor
    # errors: no wider than with the same sensors and no gust
    quiet = simulate_closed_loop(model, lon.feedback, n * T + 1e-9, trim=tr,
                                 sensor_errors="model", seed=3)
    band = quiet.stroke_error(sc)[4:].max()
    assert noisy.stroke_error(sc)[-3:].max() < 2.0 * band + 0.01
    assert band < 0.25 * noisy.stroke_error(sc).max()


def test_measurements_are_seeded(setup):
    model, tr, _, lon = setup
    runs = [simulate_closed_loop(model, lon.feedback, 2 * tr.period, trim=tr, seed=s)
            for s in (5, 5, 6)]
    np.testing.assert_array_equal(runs[0].commands, runs[1].commands)
    np.testing.assert_array_equal(runs[0].measurements, runs[1].measurements)
    assert not np.allclose(runs[0].measurements, runs[2].measurements)
    white = simulate_closed_loop(model, lon.feedback, 2 * tr.period, trim=tr, seed=5,
                                 sensor_errors="noise")
    av = avionics(model)
    sig = av.noise[[AVIONICS_CHANNELS.index(c) for c in lon.feedback.channels]]
    # on the orbit with white noise only, the first measurement is the seed's first draws
    expect = sig * np.random.default_rng(5).standard_normal((len(white.t_samples),
                                                            sig.size))[0]
    np.testing.assert_allclose(white.measurements[0], expect, atol=1e-7)


def test_lateral_perturbation_returns_to_the_orbit(setup):
    """The full (lateral + longitudinal) designs with the rudder: the periodic LQR and the
    periodic LQG stabilise the sampled LTP loop and bring a roll/sideslip/yaw perturbation
    back in the nonlinear loop (heading held too)."""
    model, tr, ltp, _ = setup
    T = tr.period
    dx0 = flight_dx0(model, v=1.0, att_x=0.1, r=0.3)
    for kind in ("periodic", "periodic_lqg"):
        d = design(model, tr, ltp, kind, axes="full")
        assert "rudder" in d.feedback.inputs and "att_z" in d.feedback.states
        assert d.stable and d.spectral_radius < 1.0
        kw = {"sensor_errors": "none"} if kind == "periodic_lqg" else {}
        n = strokes_needed(d.spectral_radius, 0.05, extra=2)
        r = simulate_closed_loop(model, d.feedback, n * T + 1e-9, trim=tr, dx0=dx0, **kw)
        lat = [d.feedback.states.index(s) for s in (*LATERAL_STATES, "att_z")]
        sc = _scale(d.feedback)[lat]
        e = np.sqrt(np.mean((r.stroke_deviation[:, lat] / sc) ** 2, axis=1))
        assert not r.diverged
        assert e[-1] < 0.1 * e[0], (kind, e)
        assert e[-1] <= 3.0 * d.spectral_radius ** (e.size - 1) * e[0] + 2e-3


def test_bad_inputs(setup):
    model, tr, ltp, lon = setup
    with pytest.raises(ModelError, match="noise="):
        simulate_closed_loop(model, lon.feedback, tr.period, trim=tr, noise=0.1)
    with pytest.raises(ModelError, match="sensor_errors"):
        simulate_closed_loop(model, lon.feedback, tr.period, trim=tr, sensor_errors="some")
    with pytest.raises(ModelError, match="channels"):
        design(model, tr, ltp, "periodic_lqg", channels=("airspeed",))
    with pytest.raises(ModelError, match="axes"):
        design(model, tr, ltp, "periodic", axes="lateral")
