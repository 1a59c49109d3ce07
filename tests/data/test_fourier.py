"""Finite Fourier integral (simple and cubic) and chirp-z zoom spectra vs closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from ornithopter.data.fourier import czt_spectrum, fourier_transform
from ornithopter.errors import ModelError


def _poly_moment(n_max, s, T):
    """I_n = ∫_0^T t^n e^{-st} dt, closed-form recursion I_n = -T^n e^{-sT}/s + n/s I_{n-1}."""
    out = [(1 - np.exp(-s * T)) / s]
    for n in range(1, n_max + 1):
        out.append(-(T**n) * np.exp(-s * T) / s + n / s * out[-1])
    return out


def test_cubic_is_exact_for_cubic_polynomials():
    dt, n = 0.01, 501
    t = np.arange(n) * dt
    T = t[-1]
    x = 1 + 2 * t - t**2 + 0.5 * t**3
    f = np.array([0.13, 0.5, 1.7, 3.3, 11.0, 31.0])  # incl. |ωΔt| < 0.05 (series branch)
    ft = fourier_transform(x, dt, f)
    s = 2j * np.pi * f
    m = _poly_moment(3, s, T)
    exact = m[0] + 2 * m[1] - m[2] + 0.5 * m[3]
    np.testing.assert_allclose(ft.values, exact, rtol=1e-10)
    assert ft.duration == pytest.approx(T)


def test_zero_frequency_is_the_integral():
    t = np.arange(101) * 0.02
    ft = fourier_transform(t**3, 0.02, [0.0])
    assert ft.values[0].real == pytest.approx(t[-1] ** 4 / 4, rel=1e-12)


def test_fourth_order_convergence_on_a_decaying_sinusoid():
    a, w0, T = 0.7, 5.0, 4.0
    f = np.array([0.4, 0.8, 1.6, 2.5])

    def exact(freq):
        s = a + 2j * np.pi * freq
        # x = e^{-at} sin(w0 t): ∫ = Im-part form via two complex exponentials
        def g(z):
            return (1 - np.exp(-z * T)) / z
        return (g(s - 1j * w0) - g(s + 1j * w0)) / 2j

    errs, errs_simple = [], []
    for n in (201, 401, 801):
        dt = T / (n - 1)
        t = np.arange(n) * dt
        x = np.exp(-a * t) * np.sin(w0 * t)
        errs.append(np.max(np.abs(fourier_transform(x, dt, f).values - exact(f))))
        errs_simple.append(np.max(np.abs(fourier_transform(x, dt, f, method="simple").values
                                         - exact(f))))
    order = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(order > 3.7), order
    assert errs[-1] < 1e-8
    order_simple = np.log2(np.array(errs_simple[:-1]) / np.array(errs_simple[1:]))
    assert np.all(np.abs(order_simple - 2.0) < 0.3) or np.all(np.abs(order_simple - 1.0) < 0.3)


def test_weights_match_high_precision_closed_form_on_both_branches():
    import mpmath as mp

    from ornithopter.data.fourier import _weights

    mp.mp.dps = 40

    def exact(th):
        th = mp.mpf(th)
        t2, t4 = th**2, th**4
        c, s, c2, s2 = mp.cos(th), mp.sin(th), mp.cos(2 * th), mp.sin(2 * th)
        return [
            (6 + t2) / (3 * t4) * (3 - 4 * c + c2),
            mp.mpc((-42 + 5 * t2) + (6 + t2) * (8 * c - c2), (-12 * th + 6 * th**3)
                   + (6 + t2) * s2) / (6 * t4),
            mp.mpc(14 * (3 - t2) - 7 * (6 + t2) * c, 30 * th - 5 * (6 + t2) * s) / (6 * t4),
            mp.mpc(-4 * (3 - t2) + 2 * (6 + t2) * c, -12 * th + 2 * (6 + t2) * s) / (3 * t4),
            mp.mpc(2 * (3 - t2) - (6 + t2) * c, 6 * th - (6 + t2) * s) / (6 * t4),
        ]

    for th in (-0.3, -0.0999, 0.001, 0.0999, 0.1001, 0.7, 2.5):
        got = _weights(np.array([th]))
        for g, e in zip(got, exact(th)):
            assert abs(complex(g[0]) - complex(e)) < 5e-11, (th, g, e)


def test_channels_and_simple_method_definition():
    rng = np.random.default_rng(0)
    x = rng.standard_normal((64, 3))
    dt = 0.05
    f = np.array([0.3, 1.1, 2.9])
    simple = fourier_transform(x, dt, f, method="simple").values
    t = np.arange(64) * dt
    direct = dt * np.exp(-2j * np.pi * np.outer(f, t)) @ x
    np.testing.assert_allclose(simple, direct, rtol=1e-12)
    cubic = fourier_transform(x, dt, f).values
    assert cubic.shape == (3, 3)
    np.testing.assert_allclose(cubic[:, 1], fourier_transform(x[:, 1], dt, f).values, rtol=1e-12)


def test_fourier_errors():
    with pytest.raises(ModelError):
        fourier_transform(np.ones(10), 0.1, [6.0])  # above Nyquist
    with pytest.raises(ModelError):
        fourier_transform(np.ones(5), 0.1, [1.0])  # too short for cubic
    with pytest.raises(ModelError):
        fourier_transform(np.ones(10), -0.1, [1.0])
    with pytest.raises(ModelError):
        fourier_transform(np.ones(10), 0.1, [1.0], method="fft")
    with pytest.raises(TypeError):
        fourier_transform(np.ones(10), 0.1, [1.0], window="hann")


def test_czt_matches_direct_sum_and_finds_off_bin_line():
    dt, n = 0.005, 2000  # 10 s
    t = np.arange(n) * dt
    f0 = 4.137  # not a multiple of 1/T = 0.1 Hz
    x = 1.3 * np.sin(2 * np.pi * f0 * t + 0.4)
    z = czt_spectrum(x, dt, f_start=3.5, f_stop=4.5, n_points=2001)
    direct = np.exp(-2j * np.pi * np.outer(z.frequency, t)) @ x
    np.testing.assert_allclose(z.values / dt, direct, rtol=1e-8, atol=1e-8)
    assert abs(z.frequency[np.argmax(z.amplitude)] - f0) < 1e-3
    on_bin = czt_spectrum(1.3 * np.sin(2 * np.pi * 4.1 * t), dt, f_start=4.0, f_stop=4.2,
                          n_points=3)
    assert on_bin.amplitude[1] == pytest.approx(1.3, rel=1e-9)
    with pytest.raises(ModelError):
        czt_spectrum(x, dt, f_start=5.0, f_stop=4.0, n_points=10)
