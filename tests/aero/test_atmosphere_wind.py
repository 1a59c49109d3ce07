"""Atmosphere and wind: published ISA values, gust shape, Dryden statistics (seeded)."""

import numpy as np
import pytest
from scipy import signal

from ornithopter.aero.atmosphere import isa, isa_k
from ornithopter.aero.wind import (
    WindField,
    constant_wind,
    discrete_gust,
    dryden_parameters,
    dryden_psd,
    dryden_turbulence,
    wind_at_k,
)
from ornithopter.errors import ModelError

# U.S. Standard Atmosphere 1976 tables (geopotential altitude): T [K], p [Pa], rho [kg/m^3]
ISA_TABLE = [
    (0.0, 288.15, 101325.0, 1.2250, 340.294),
    (1000.0, 281.65, 89874.6, 1.11166, 336.435),
    (5000.0, 255.65, 54019.9, 0.736116, 320.529),
    (11000.0, 216.65, 22632.1, 0.363918, 295.070),
    (15000.0, 216.65, 12044.6, 0.193674, 295.070),
]


@pytest.mark.parametrize("h, t, p, rho, a", ISA_TABLE)
def test_isa_matches_published_table(h, t, p, rho, a):
    atm = isa(h)
    assert atm.temperature == pytest.approx(t, abs=0.01)
    assert atm.pressure == pytest.approx(p, rel=2e-5)
    assert atm.density == pytest.approx(rho, rel=2e-4)
    assert atm.speed_of_sound == pytest.approx(a, rel=1e-5)
    tk, pk, rk, ak = isa_k(h)
    assert (tk, pk, rk, ak) == pytest.approx((t, p, rho, a), rel=2e-4)


def test_isa_rejects_out_of_range():
    with pytest.raises(ModelError):
        isa(25000.0)
    with pytest.raises(ModelError):
        isa(np.nan)


def test_isa_is_continuous_at_tropopause():
    lo, hi = isa(11000.0 - 1e-6), isa(11000.0 + 1e-6)
    assert lo.pressure == pytest.approx(hi.pressure, rel=1e-9)
    assert lo.density == pytest.approx(hi.density, rel=1e-9)


def test_constant_wind_and_interpolation():
    w = constant_wind((-3.0, 1.0, 0.0))
    assert np.allclose(w.at([0.0, 5.0]), [[-3, 1, 0], [-3, 1, 0]])
    assert np.allclose(wind_at_k(w.t0, w.dt, w.values, 7.3), [-3, 1, 0])
    ramp = WindField(0.0, 0.5, np.outer(np.arange(5.0), [1.0, 2.0, 3.0]))
    assert np.allclose(wind_at_k(ramp.t0, ramp.dt, ramp.values, 0.75), [1.5, 3.0, 4.5])
    assert np.allclose(ramp.at(0.75), [1.5, 3.0, 4.5])
    assert np.allclose(wind_at_k(ramp.t0, ramp.dt, ramp.values, 10.0), ramp.values[-1])
    both = ramp + w
    assert np.allclose(both.values[2], [2 - 3, 4 + 1, 6])


def test_gust_shape_closed_form():
    v, d, vm = 4.0, 2.0, 1.5
    g = discrete_gust(amplitude=vm, gradient_distance=d, airspeed=v, start=1.0,
                      duration=4.0, dt=0.01)
    t = g.times
    up = -g.values[:, 2]  # default direction: updraft (-z NED)
    assert np.allclose(g.values[:, :2], 0.0)
    assert np.all(up[t < 1.0] == 0.0)
    t_peak = 1.0 + d / v
    assert up[np.argmin(abs(t - t_peak))] == pytest.approx(vm, abs=1e-12)
    assert np.all(up[t > 1.0 + 2 * d / v + 1e-9] == 0.0)
    tm = 1.0 + 0.5 * d / v  # quarter of the wave: (1 - cos(pi/2)) / 2 = 1/2
    assert up[np.argmin(abs(t - tm))] == pytest.approx(0.5 * vm, abs=1e-12)
    hold = discrete_gust(amplitude=vm, gradient_distance=d, airspeed=v, start=1.0,
                         duration=4.0, dt=0.01, hold=True)
    assert np.allclose(-hold.values[t > t_peak, 2], vm)


def test_dryden_low_altitude_scales():
    h = 100 * 0.3048
    par = dryden_parameters(altitude=h, wind_20ft=15 * 0.514444)
    k = 0.177 + 0.000823 * 100
    assert par.length[2] == pytest.approx(h)
    assert par.length[0] == pytest.approx(100 / k**1.2 * 0.3048)
    assert par.sigma[2] == pytest.approx(0.1 * 15 * 0.514444)
    assert par.sigma[0] == pytest.approx(par.sigma[2] / k**0.4)


def test_dryden_psd_integrates_to_variance():
    w = np.linspace(0, 2e4, 2_000_001)
    for comp in "uvw":
        phi = dryden_psd(w, sigma=1.3, length=20.0, airspeed=5.0, component=comp)
        # tail beyond 2e4 rad/s ~ (2 or 3) sigma^2 V / (pi L w)
        assert np.trapezoid(phi, w) == pytest.approx(1.69, rel=2e-3)


def test_dryden_series_matches_analytic_spectrum_and_autocorrelation():
    sigma, length, v, dt = (1.0, 0.8, 0.5), (30.0, 30.0, 10.0), 5.0, 0.02
    turb = dryden_turbulence(airspeed=v, duration=4000.0, dt=dt, seed=7, sigma=sigma,
                             length=length, heading=0.0)
    x = turb.values
    fs = 1.0 / dt
    for i, comp in enumerate("uvw"):
        assert np.std(x[:, i]) == pytest.approx(sigma[i], rel=0.08)
        f, pxx = signal.welch(x[:, i], fs=fs, nperseg=4096)
        band = (f > 0.02) & (f < 2.0)
        analytic = 2 * np.pi * dryden_psd(2 * np.pi * f[band], sigma=sigma[i],
                                          length=length[i], airspeed=v, component=comp)
        ratio = pxx[band] / analytic
        assert np.mean(ratio) == pytest.approx(1.0, abs=0.08)
        assert np.all(np.abs(np.log(ratio)) < 0.5)
    # closed-form normalised autocorrelations: rho_u = exp(-V tau / L),
    # rho_w = (1 - V tau / (2 L)) exp(-V tau / L)
    for lag in (5, 20, 50):
        tau = lag * dt
        ru = np.mean(x[:-lag, 0] * x[lag:, 0]) / np.mean(x[:, 0] ** 2)
        rw = np.mean(x[:-lag, 2] * x[lag:, 2]) / np.mean(x[:, 2] ** 2)
        assert ru == pytest.approx(np.exp(-v * tau / length[0]), abs=0.01)
        assert rw == pytest.approx(
            (1 - v * tau / (2 * length[2])) * np.exp(-v * tau / length[2]), abs=0.01)


def test_dryden_is_seeded_and_heading_rotates():
    kw = dict(airspeed=5.0, duration=5.0, dt=0.01, sigma=(1, 1, 1), length=(10, 10, 5))
    a = dryden_turbulence(seed=3, **kw)
    b = dryden_turbulence(seed=3, **kw)
    c = dryden_turbulence(seed=3, heading=np.pi / 2, **kw)
    assert np.array_equal(a.values, b.values)
    # heading east: turbulence u (along track) appears as east wind, v (right) as -north
    assert np.allclose(c.values[:, 1], a.values[:, 0])
    assert np.allclose(c.values[:, 0], -a.values[:, 1])
    assert not np.array_equal(a.values, dryden_turbulence(seed=4, **kw).values)


def test_wind_validation():
    with pytest.raises(ModelError):
        dryden_turbulence(airspeed=5.0, duration=1.0, dt=0.01, seed=0)
    with pytest.raises(ModelError):
        discrete_gust(amplitude=1.0, gradient_distance=-1.0, airspeed=5.0, duration=1, dt=0.1)
    with pytest.raises(TypeError):
        discrete_gust(1.0, 1.0, 5.0)  # keyword-only


def test_dryden_rotary_gusts_match_their_closed_form_spectra():
    """p_g, q_g, r_g (MIL-F-8785C Table IV) against the analytic one-sided spectra, the
    translational part is dryden_turbulence's series, and q_g, r_g follow +dw/dx, -dv/dx."""
    from ornithopter.aero.wind import dryden_rotary_turbulence

    sigma, length, v, dt, span = (1.0, 0.8, 0.5), (30.0, 30.0, 10.0), 5.0, 0.02, 1.2
    kw = dict(airspeed=v, duration=4000.0, dt=dt, sigma=sigma, length=length)
    g = dryden_rotary_turbulence(span=span, seed=11, **kw)
    np.testing.assert_array_equal(g.wind.values, dryden_turbulence(seed=11, **kw).values)
    assert g.rates.shape == g.mil.shape == g.wind.values.shape
    # heading 0: turbulence axes = NED, the air's angular velocity is (p_g, -q_g, -r_g)
    np.testing.assert_array_equal(g.rates, g.mil * np.array([1.0, -1.0, -1.0]))
    fs = 1.0 / dt
    for i, (comp, src) in enumerate((("p", 2), ("q", 2), ("r", 1))):
        w = np.linspace(0.0, 2e4, 2_000_001)
        phi = dryden_psd(w, sigma=sigma[src], length=length[src], airspeed=v,
                         component=comp, span=span)
        var = np.trapezoid(phi, w)
        assert np.var(g.mil[:, i]) == pytest.approx(var, rel=0.1), comp
        f, pxx = signal.welch(g.mil[:, i], fs=fs, nperseg=4096)
        band = (f > 0.05) & (f < 2.0)
        analytic = 2 * np.pi * dryden_psd(2 * np.pi * f[band], sigma=sigma[src],
                                          length=length[src], airspeed=v, component=comp,
                                          span=span)
        ratio = pxx[band] / analytic
        assert np.mean(ratio) == pytest.approx(1.0, abs=0.08), comp
        assert np.all(np.abs(np.log(ratio)) < 0.5), comp
    # q_g and r_g come from the w and v gusts' own noise: correlated with the along-track
    # differences +dw/dx and -dv/dx (independent noise would give |corr| ~ 0.002 here)
    x, h = g.wind.values, 10
    assert np.corrcoef(g.mil[h:-h, 1], x[2 * h:, 2] - x[:-2 * h, 2])[0, 1] > 0.4
    assert np.corrcoef(g.mil[h:-h, 2], x[:-2 * h, 1] - x[2 * h:, 1])[0, 1] > 0.4
    with pytest.raises(ModelError):
        dryden_rotary_turbulence(span=0.0, seed=1, **kw)
    with pytest.raises(ModelError):
        dryden_psd(1.0, sigma=1.0, length=1.0, airspeed=1.0, component="p")
