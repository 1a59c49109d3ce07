"""Stroke detection and phase averaging on the default vehicle's simulated trimmed flight,
against the periodic trim orbit (an independent product of the trim solver)."""

import numpy as np
import pytest

from ornithopter.data.ensemble import phase_average
from ornithopter.data.strokes import strokes_from_wing_angle


@pytest.fixture(scope="module")
def trimmed_flight():
    import ornithopter as orn

    model = orn.FlightModel(orn.load_vehicle())
    trim = orn.trim(model)
    log = orn.simulate(model, duration=10.0, x0=trim.state0, controls=trim.controls, seed=0)
    return trim, log


@pytest.mark.slow
def test_strokes_and_phase_average_match_the_trim_orbit(trimmed_flight):
    trim, log = trimmed_flight
    st = strokes_from_wing_angle(log.t, log["wing_angle"])
    assert st.n_strokes >= 30
    # each edge is timed by interpolation between 1 ms samples: a period is within a tenth
    # of a sample of the trim's (the errors alternate with the sampling phase), their mean
    # much closer
    np.testing.assert_allclose(st.period, trim.period, atol=1e-4)
    assert abs(np.mean(st.period) - trim.period) < 1e-5
    orbit = trim.orbit
    ph = (orbit.t - orbit.t[0]) / trim.period
    for ch in ("q", "wing_angle"):
        wf = phase_average(log.t, log[ch], st, n_phase=100)
        ref = np.interp(wf.phase, ph, orbit[ch])
        # phase 0 of the detected strokes is the trim's phase 0 (top of stroke)
        assert np.max(np.abs(wf.mean - ref)) < 5e-3 * np.ptp(ref)


@pytest.mark.slow
def test_phase_average_of_a_noisy_channel_within_sigma_over_sqrt_k(trimmed_flight):
    _, log = trimmed_flight
    st = strokes_from_wing_angle(log.t, log["wing_angle"])
    sigma = 0.3
    noisy = log["q"] + sigma * np.random.default_rng(5).standard_normal(log.t.size)
    clean = phase_average(log.t, log["q"], st)
    wf = phase_average(log.t, noisy, st)
    se = sigma / np.sqrt(wf.n_strokes)
    err = wf.mean - clean.mean
    assert np.sqrt(np.mean(err**2)) < 1.25 * se
    assert np.max(np.abs(err)) < 4.0 * se
