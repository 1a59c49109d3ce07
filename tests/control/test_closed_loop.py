"""Closed-loop control on the nonlinear flight model (issue 6 items 7 and 8).

Oracles: the zero-gain loop against the open-loop ``simulate`` (an independent integration
path); the ZOH/delay/saturation timing against the recorded samples; the nonlinear decay
of the phase-0 deviation against the *linear* closed-loop Floquet multipliers of the sampled
LTP model (linearize + discretize + periodic multipliers: a second derivation).
"""

import dataclasses

import numpy as np
import pytest
from _control_cases import flight_dx0, strokes_needed

import ornithopter as orn
from ornithopter.aero.wind import discrete_gust
from ornithopter.control.design import (
    BRYSON,
    compare_flight_designs,
    design,
    disperse_robustness,
    tail_cramer_rao,
)
from ornithopter.errors import ModelError
from ornithopter.sim.closed_loop import (
    SampledFeedback,
    _retract,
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
    designs = {k: design(model, tr, ltp, k) for k in ("lqr", "periodic", "filtered")}
    return model, tr, ltp, designs


def test_zero_gain_loop_reproduces_open_loop_simulate(setup):
    model, tr, _, _ = setup
    fb = SampledFeedback(np.zeros((1, 2, 4)), ("att_y", "u", "w", "q"),
                         ("throttle", "elevator"), 20, delay=2 * tr.period / N_STEPS)
    dx0 = flight_dx0(model, w=0.5, att_y=0.05)
    duration = 3 * tr.period
    r = simulate_closed_loop(model, fb, duration, trim=tr, dx0=dx0)
    log = orn.simulate(model, duration, controls=tr.controls, x0=_retract(tr.states[0], dx0),
                       dt=tr.period / N_STEPS, sensors=False)
    assert r.log.t.size == log.t.size
    for ch in ("u", "w", "q", "theta", "z", "flap_freq"):
        np.testing.assert_allclose(r.log[ch], log[ch], rtol=0, atol=1e-12)
    assert not r.saturated.any() and not r.diverged


def test_zoh_delay_and_saturation_timing(setup):
    model, tr, _, _ = setup
    dt = tr.period / N_STEPS
    d = 2
    # a large elevator gain on the pitch rate: commands saturate part of the time
    G = np.zeros((1, 2, 1))
    G[0, 1, 0] = 0.5
    fb = SampledFeedback(G, ("q",), ("throttle", "elevator"), 10, delay=d * dt)
    r = simulate_closed_loop(model, fb, 2 * tr.period, trim=tr, dx0=flight_dx0(model, q=2.0))
    u_bar = np.asarray(tr.u)
    lo, hi = model.actuators.servos[0].position_limits
    raw = u_bar[1] - 0.5 * r.deviation[:, 0]
    np.testing.assert_allclose(r.commands_unsaturated[:, 1], raw, atol=1e-14)
    np.testing.assert_allclose(r.commands[:, 1], np.clip(raw, lo, hi), atol=1e-14)
    assert r.saturated[:, 1].any() and (~r.saturated[:, 1]).any()
    np.testing.assert_array_equal(r.saturated[:, 1], (raw < lo) | (raw > hi))
    # the deviation of q is measured against the orbit at the same stroke phase
    k_phase0 = np.flatnonzero(np.isclose(r.phase, 0.0, atol=1e-9) | np.isclose(r.phase, 1.0))
    for k in k_phase0[1:]:
        i = round(r.t_samples[k] / dt)
        assert r.deviation[k, 0] == pytest.approx(r.log["q"][i] - tr.states[0, 11], abs=1e-9)
    # the command of sample k acts from t_k + tau until t_{k+1} + tau
    elev = r.log["elevator"]
    s_h = N_STEPS // 10
    for k in range(1, r.t_samples.size - 1):
        i0 = k * s_h
        np.testing.assert_allclose(elev[i0:i0 + d], r.commands[k - 1, 1], atol=0)
        np.testing.assert_allclose(elev[i0 + d:i0 + s_h], r.commands[k, 1], atol=0)
    assert np.all(np.asarray(r.log["throttle"]) == u_bar[0])


@pytest.mark.parametrize("kind", ["lqr", "periodic", "filtered"])
def test_nonlinear_decay_bounded_by_linear_multipliers(setup, kind):
    """From δw = 1 m/s, δθ = 0.1 rad the phase-0 deviation of the nonlinear loop decays at
    least as fast as the sampled linear closed loop's largest multiplier predicts,
    e_p <= 2 ρ^p e_0 (modes transient aside), down to the floor set by the trim grid."""
    model, tr, _, designs = setup
    d = designs[kind]
    assert d.stable and d.spectral_radius < d.open_loop_radius
    n = strokes_needed(d.spectral_radius, 0.05)
    r = simulate_closed_loop(model, d.feedback, n * tr.period + 1e-9, trim=tr,
                             dx0=flight_dx0(model, w=1.0, att_y=0.1))
    scale = np.array([BRYSON[s] for s in d.feedback.states])
    e = r.stroke_error(scale)
    assert e.size >= n - 1 and not r.diverged
    p = np.arange(1, 6)
    assert np.all(e[p] <= 2.0 * d.spectral_radius ** p * e[0] + 1e-3)
    assert e[-1] < 0.15 * e[0]


def test_designs_beat_open_loop_and_periodic_costs_least(setup):
    model, tr, _, designs = setup
    ds = [designs["lqr"], designs["periodic"]]
    open_fb = dataclasses.replace(designs["lqr"].feedback,
                                  gains=np.zeros_like(designs["lqr"].feedback.gains),
                                  name="open")
    open_d = dataclasses.replace(designs["lqr"], feedback=open_fb, kind="open")
    n = strokes_needed(max(d.spectral_radius for d in ds), 0.05)
    rows, _runs = compare_flight_designs(model, tr, [*ds, open_d], strokes=n)
    by = {r.kind: r for r in rows}
    assert by["lqr"].converged and by["periodic"].converged
    # the open loop settles slower (it may still settle: the orbit can be stable)
    for k in ("lqr", "periodic"):
        assert by[k].decay_per_stroke < by["open"].decay_per_stroke
        assert by[k].final_error < by["open"].final_error
    # the periodic LQR is optimal for the sampled LTP cost: no other gain costs less
    assert designs["periodic"].cost <= designs["lqr"].cost * (1 + 1e-9)
    # LQR's return-difference guarantee on the averaged model: PM >= 60 deg, infinite GM
    assert by["lqr"].phase_margin_deg >= 60.0 and by["lqr"].gain_margin_db == np.inf


def test_recovers_from_a_gust(setup):
    model, tr, _, designs = setup
    T = tr.period
    wind = discrete_gust(amplitude=1.5, gradient_distance=2.0, airspeed=tr.mean_airspeed,
                         start=T, duration=13 * T, dt=T / N_STEPS)
    d = designs["periodic"]
    n = 4 + strokes_needed(d.spectral_radius, 0.02)   # the gust lasts about 4 strokes
    wind = discrete_gust(amplitude=1.5, gradient_distance=2.0, airspeed=tr.mean_airspeed,
                         start=T, duration=(n + 1) * T, dt=T / N_STEPS)
    r = simulate_closed_loop(model, d.feedback, n * T + 1e-9, trim=tr, wind=wind)
    scale = np.array([BRYSON[s] for s in d.feedback.states])
    e = r.stroke_error(scale)
    assert not r.diverged
    assert e.max() > 0.02                     # the gust did disturb the vehicle
    assert e[-1] < 0.05 * e.max()             # and the loop brought it back to the orbit


def test_tail_cramer_rao_recovers_the_file_coefficients():
    """Least squares on the simulated balance recovers the vehicle file's plate
    coefficients within 3 sigma; sigma shrinks as 1/sqrt of the noise power."""
    veh = orn.load_vehicle()
    plate = next(s for s in veh.surfaces if s.name == "tail")
    truth = np.array([plate.params["cn_alpha"], plate.params["cd90"], plate.params["cd0"]])
    ident = tail_cramer_rao(veh, seed=1)
    assert ident.r2 > 0.999
    assert np.all(np.abs(ident.theta - truth) < 3 * ident.std_err)
    quiet = tail_cramer_rao(veh, seed=1, force_noise=0.0005)
    np.testing.assert_allclose(quiet.std_err / ident.std_err, 0.25, rtol=0.1)
    assert set(ident.std(["tail.cn_alpha"])) == {"tail.cn_alpha"}
    with pytest.raises(ModelError):
        tail_cramer_rao(veh, surface="wing_right")


def test_dispersed_tail_coefficients(setup):
    model, tr, _, designs = setup
    std = tail_cramer_rao(model.vehicle).std(["tail.cn_alpha", "tail.cd90"])
    res = disperse_robustness(model, tr, designs["periodic"], std=std, n=2, strokes=6, seed=3)
    assert res.samples.shape == (2, 2)
    assert not np.allclose(res.samples, res.nominal)
    assert res.fraction_converged == 1.0
    with pytest.raises(ModelError):
        disperse_robustness(model, tr, designs["periodic"], std={"tail.nope": 0.1}, n=1)


def test_bad_inputs(setup):
    model, tr, _, designs = setup
    fb = designs["lqr"].feedback
    with pytest.raises(ModelError):
        SampledFeedback(np.zeros((1, 2, 3)), ("q",), ("elevator",), 10)
    with pytest.raises(ModelError):
        SampledFeedback(np.zeros((3, 1, 1)), ("q",), ("elevator",), 10)
    with pytest.raises(ModelError, match="unknown state"):
        simulate_closed_loop(model, SampledFeedback(np.zeros((1, 1)), ("nope",),
                                                    ("elevator",), 10), 0.1, trim=tr)
    with pytest.raises(ModelError, match="integration steps"):
        simulate_closed_loop(model, dataclasses.replace(fb, delay=1e-4), 0.5, trim=tr)
    with pytest.raises(ModelError, match="integration steps"):
        simulate_closed_loop(model, dataclasses.replace(fb, samples_per_stroke=7,
                                                        gains=fb.gains), 0.5, trim=tr)
    with pytest.raises(ModelError):
        simulate_closed_loop(model, fb, -1.0, trim=tr)
    with pytest.raises(TypeError):
        simulate_closed_loop(model, fb, 0.5, trim=tr, bogus=1)
    with pytest.raises(ModelError):
        design(model, tr, designs["lqr"].plant, "lqr", states=("nope",))
    with pytest.raises(ModelError):
        design(model, tr, designs["lqr"].plant, "pid")


def test_measurement_noise_is_seeded(setup):
    model, tr, _, designs = setup
    fb = designs["lqr"].feedback
    sig = np.full(len(fb.states), 0.01)
    runs = [simulate_closed_loop(model, fb, 2 * tr.period, trim=tr, noise=sig, seed=s)
            for s in (5, 5, 6)]
    np.testing.assert_array_equal(runs[0].commands, runs[1].commands)
    assert not np.allclose(runs[0].commands, runs[2].commands)
    quiet = simulate_closed_loop(model, fb, 2 * tr.period, trim=tr)
    np.testing.assert_allclose(quiet.deviation, 0.0, atol=1e-6)  # on the orbit
    # at the first sample (state still on the orbit) the measurement is pure noise: the
    # first standard-normal draws of the seed, scaled by sigma
    expect = 0.01 * np.random.default_rng(5).standard_normal(len(fb.states))
    np.testing.assert_allclose(runs[0].deviation[0] - quiet.deviation[0], expect, atol=1e-12)
