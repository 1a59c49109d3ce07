"""Signal tools against closed forms: sinusoids, polynomials, white noise."""

import warnings

import numpy as np
import pytest

from ornithopter.data.signal import (
    fourier_smooth,
    resample_uniform,
    savgol_smooth,
    smooth_derivative,
    zero_phase_filter,
)
from ornithopter.errors import LogError, LogWarning

FS = 200.0
T = np.arange(0, 10.0, 1 / FS)


def test_zero_phase_filter_passes_low_sinusoid_without_phase_and_kills_high():
    low = np.sin(2 * np.pi * 1.0 * T + 0.3)
    high = 0.5 * np.sin(2 * np.pi * 40.0 * T)
    y = zero_phase_filter(low + high, FS, 5.0)
    core = slice(200, -200)
    # |H(1 Hz)|^2 for a 4th-order Butterworth at 5 Hz, zero phase: 1/(1+(1/5)^8)
    gain = 1.0 / (1.0 + (1.0 / 5.0) ** 8)
    assert np.max(np.abs(y[core] - gain * low[core])) < 1e-4
    # odd-reflection padding continues value and slope: a small end error only
    y_low = zero_phase_filter(low, FS, 5.0)
    assert np.max(np.abs(y_low - gain * low)) < 5e-3
    # Gustafsson's initial states: forward-backward == backward-forward
    y_g = zero_phase_filter(low, FS, 5.0, edge="gust")
    y_g_rev = zero_phase_filter(low[::-1], FS, 5.0, edge="gust")[::-1]
    assert np.max(np.abs(y_g - y_g_rev)) < 1e-9  # (odd padding: ~1e-3)


def test_zero_phase_filter_bandpass_and_channels():
    x = np.column_stack([np.sin(2 * np.pi * 4 * T), np.sin(2 * np.pi * 0.2 * T)])
    y = zero_phase_filter(x, FS, (2.0, 8.0), btype="bandpass", edge="odd")
    core = slice(400, -400)
    assert np.max(np.abs(y[core, 0] - x[core, 0])) < 0.02
    assert np.max(np.abs(y[core, 1])) < 0.02


@pytest.mark.parametrize("bad", [{"cutoff": 150.0}, {"cutoff": (3.0, 1.0), "btype": "bandpass"}])
def test_zero_phase_filter_rejects_bad_cutoff(bad):
    with pytest.raises(LogError):
        zero_phase_filter(np.zeros(100), FS, **bad)


def test_zero_phase_filter_rejects_nan_and_unknown_option():
    x = np.ones(100)
    x[5] = np.nan
    with pytest.raises(LogError, match="non-finite"):
        zero_phase_filter(x, FS, 5.0)
    with pytest.raises(TypeError):
        zero_phase_filter(np.ones(100), FS, 5.0, ordr=3)


def test_fourier_smooth_recovers_sinusoids_and_derivative_from_noise():
    rng = np.random.default_rng(1)
    truth = 1.0 + 0.5 * T + np.sin(2 * np.pi * 1.3 * T) + 0.3 * np.cos(2 * np.pi * 4.1 * T)
    dtruth = 0.5 + 2 * np.pi * 1.3 * np.cos(2 * np.pi * 1.3 * T) - 0.3 * 2 * np.pi * 4.1 * np.sin(
        2 * np.pi * 4.1 * T
    )
    sigma = 0.1
    res = fourier_smooth(truth + sigma * rng.standard_normal(T.size), 1 / FS)
    err = res.x - truth
    assert np.sqrt(np.mean(err**2)) < 0.3 * sigma
    assert abs(res.noise_std - sigma) < 0.05 * sigma
    assert 4.1 <= res.cutoff < 10.0
    derr = (res.dxdt - dtruth)[50:-50]
    # raw finite differences would have noise ~ sigma*sqrt(2)*FS = 28 units
    assert np.sqrt(np.mean(derr**2)) < 0.15 * np.std(dtruth)


def test_fourier_smooth_noise_free_polynomial_and_gain_range():
    x = 2.0 - T + 0.3 * T**2
    res = fourier_smooth(x, 1 / FS, cutoff=10.0)
    assert np.max(np.abs(res.x - x)) < 1e-3 * np.ptp(x)
    assert np.all((res.gain >= 0) & (res.gain <= 1))


def test_savgol_exact_for_polynomials_of_its_degree():
    x = 1.0 + 2 * T - 0.5 * T**2 + 0.05 * T**3
    dx = 2 - T + 0.15 * T**2
    assert np.max(np.abs(savgol_smooth(x, 1 / FS, window=0.2, polyorder=3) - x)) < 1e-9
    d = smooth_derivative(x, 1 / FS, method="savgol", window=0.2)
    assert np.max(np.abs(d - dx)) < 1e-7


def test_savgol_noise_reduction_matches_theory():
    # SG smoothing of white noise with a 2nd-order, 2m+1 window has variance gain
    # 3(3m^2+3m-1)/((2m-1)(2m+1)(2m+3)) (Savitzky & Golay 1964 / Schafer 2011)
    rng = np.random.default_rng(2)
    e = rng.standard_normal(200_000)
    m = 10
    y = savgol_smooth(e, 1.0, window=2 * m + 1, polyorder=2)
    theory = 3 * (3 * m**2 + 3 * m - 1) / ((2 * m - 1) * (2 * m + 1) * (2 * m + 3))
    assert np.var(y[m:-m]) == pytest.approx(theory, rel=0.02)


def test_smooth_derivative_fourier_matches_closed_form():
    x = np.sin(2 * np.pi * 0.7 * T)
    d = smooth_derivative(x, 1 / FS)
    assert np.max(np.abs(d - 2 * np.pi * 0.7 * np.cos(2 * np.pi * 0.7 * T))) < 0.05


def test_resample_multirate_nan_aware():
    t = np.arange(0, 2.0, 0.002)  # 500 Hz
    fast = np.sin(2 * np.pi * 2 * t)
    slow = np.full_like(t, np.nan)
    slow[::10] = np.cos(2 * np.pi * 1 * t[::10])  # 50 Hz channel
    with pytest.warns(LogWarning):  # the slow channel's last valid sample is before t_end
        res = resample_uniform(t, np.column_stack([fast, slow]), rate=100.0, method="cubic")
    assert res.dt == pytest.approx(0.01)
    assert np.all(np.isfinite(res.x[:-1]))
    np.testing.assert_allclose(res.x[:, 0], np.sin(2 * np.pi * 2 * res.t), atol=1e-6)
    ok = np.isfinite(res.x[:, 1])
    np.testing.assert_allclose(res.x[ok, 1], np.cos(2 * np.pi * res.t[ok]), atol=1e-4)


def test_resample_leaves_long_gaps_nan_and_warns():
    t = np.arange(0, 1.0, 0.01)
    x = t.copy()
    x[30:60] = np.nan
    with pytest.warns(LogWarning, match="NaN"):
        res = resample_uniform(t, x, rate=100.0)
    gap = (res.t > 0.295) & (res.t < 0.595)
    assert np.all(np.isnan(res.x[gap]))
    np.testing.assert_allclose(res.x[~np.isnan(res.x)], res.t[~np.isnan(res.x)], atol=1e-12)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res2 = resample_uniform(t, x, rate=100.0, max_gap=0.5)
    np.testing.assert_allclose(res2.x, res2.t, atol=1e-12)


def test_resample_rejects_non_monotonic_time():
    with pytest.raises(LogError):
        resample_uniform([0.0, 1.0, 0.5], [1.0, 2.0, 3.0])
