"""Phase-averaged waveforms and cycle means against the noise-free truth."""

import numpy as np
import pytest

from ornithopter.data.ensemble import cycle_means, harmonics, phase_average, stroke_products
from ornithopter.data.strokes import StrokeTable
from ornithopter.errors import LogError

FS = 500.0


def _wave(phi):
    return 2.0 + 3.0 * np.cos(2 * np.pi * phi) + 1.5 * np.cos(4 * np.pi * phi + 0.7) \
        + 0.4 * np.sin(6 * np.pi * phi)


def _flight(k=60, sigma=0.5, seed=0):
    # strokes with slowly varying period; truth known at every sample
    rng = np.random.default_rng(seed)
    periods = 0.25 * (1 + 0.1 * np.sin(np.arange(k) / 7.0))
    edges = np.concatenate([[0.0], np.cumsum(periods)])
    t = np.arange(0, edges[-1] + 2 / FS, 1 / FS)
    k_i = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, k - 1)
    phi = (t - edges[k_i]) / periods[k_i]
    table = StrokeTable(edges, periods, 1 / periods, np.ones(k, bool), "wing_angle", "test")
    return t, _wave(phi), _wave(phi) + sigma * rng.standard_normal(t.size), table, edges


def test_phase_average_recovers_the_noise_free_waveform_within_sigma_over_sqrt_k():
    sigma, k = 0.5, 60
    t, _clean, noisy, table, _ = _flight(k=k, sigma=sigma)
    wf = phase_average(t, noisy, table, n_phase=100)
    assert wf.n_strokes == k
    err = wf.mean - _wave(wf.phase)
    se = sigma / np.sqrt(k)
    # the interpolation at 500 Hz of a 4 Hz waveform adds < 1e-3; noise dominates
    assert np.sqrt(np.mean(err**2)) < 1.25 * se
    assert np.max(np.abs(err)) < 4.0 * se
    assert np.all(np.abs(wf.standard_error / se - 1) < 0.5)
    # the band is the scatter across strokes (interpolated noise: between 0.7 and 1 sigma)
    assert 0.65 * sigma < np.mean(wf.std) < 1.02 * sigma
    # harmonic content of the mean against the closed form
    h = wf.harmonics
    assert h.amplitude[0] == pytest.approx(2.0, abs=3 * se)
    assert h.amplitude[1:4] == pytest.approx([3.0, 1.5, 0.4], abs=4 * se)
    assert h.phase[2] == pytest.approx(0.7, abs=0.05)
    assert wf.amplitude > 0


def test_noise_free_waveform_is_reproduced_exactly_up_to_interpolation():
    t, clean, _, table, _ = _flight(k=10, sigma=0.0)
    wf = phase_average(t, clean, table, n_phase=64)
    assert np.max(np.abs(wf.mean - _wave(wf.phase))) < 2e-3
    assert np.max(wf.std) < 2e-3


def test_cycle_means_one_value_per_stroke_equal_the_time_average():
    t, _, _, table, _edges = _flight(k=20, sigma=0.0)
    ramp = 0.3 * t  # cycle mean of a ramp = its value at mid-stroke
    x = np.column_stack([_wave(np.zeros_like(t)) * 0 + 1.0, ramp])
    cm = cycle_means(t, x, table)
    assert cm.value.shape == (20, 2)
    np.testing.assert_allclose(cm.value[:, 0], 1.0, atol=1e-12)
    np.testing.assert_allclose(cm.value[:, 1], 0.3 * cm.t_mid, atol=1e-6)
    # the stroke waveform's own mean (A_0 = 2) is its cycle mean
    _, clean, _, table, _ = _flight(k=20, sigma=0.0)
    np.testing.assert_allclose(cycle_means(t, clean, table).value, 2.0, atol=2e-3)


def test_harmonics_closed_form_and_validation():
    phi = np.arange(32) / 32
    h = harmonics(1.0 + 2.0 * np.cos(2 * np.pi * 3 * phi - 0.4), n_harmonics=4)
    np.testing.assert_allclose(h.amplitude, [1, 0, 0, 2, 0], atol=1e-12)
    assert h.phase[3] == pytest.approx(-0.4)
    with pytest.raises(LogError):
        harmonics(np.ones(8), n_harmonics=4)


def test_gaps_drop_strokes_and_too_few_strokes_raise():
    t, _, noisy, table, _ = _flight(k=12, sigma=0.1)
    x = noisy.copy()
    x[(t > 1.0) & (t < 1.3)] = np.nan
    with pytest.warns(Warning, match="dropped"):
        wf = phase_average(t, x, table)
    assert wf.n_strokes < 12
    few = StrokeTable(table.t_start[:3], table.period[:2], table.frequency[:2],
                      np.ones(2, bool), "wing_angle", "test")
    with pytest.raises(LogError, match="usable strokes"):
        phase_average(t, noisy, few)


def test_stroke_products_on_a_mapping_log():
    t, clean, noisy, table, _ = _flight(k=15, sigma=0.1)
    out = stroke_products({"t": t, "q": noisy, "acc_z": 2 * clean}, table, ["q", "acc_z"])
    assert set(out.waveforms) == {"q", "acc_z"}
    assert out.cycle_means["q"].value.shape == (15,)
    with pytest.raises(LogError):
        stroke_products({"t": t}, table, ["q"])
