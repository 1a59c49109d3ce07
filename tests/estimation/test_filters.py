"""Attitude filters on a synthetic flapping flight (closed-form truth, MEMS-class noise)."""

import warnings

import numpy as np
import pytest

from ornithopter.errors import EstimationError, OrnithopterWarning
from ornithopter.estimation import MEKF, ComplementaryFilter, complementary_filter, mekf
from ornithopter.estimation.references import window_weights

from ._flight import MAG_NED, angle_error, flapping_flight


@pytest.fixture(scope="module")
def flight():
    return flapping_flight(duration=40.0, seed=0)


def _kw(fl):
    return dict(gyro_noise=fl.gyro_noise, bias_walk=fl.bias_walk, acc_noise=fl.acc_noise,
                mag_noise=4 * fl.mag_noise)


def _rms_deg(q, fl, t_min=10.0):
    e = np.rad2deg(angle_error(q, fl.q))[fl.t > t_min]
    return float(np.sqrt(np.mean(e**2)))


def test_window_weights_integrate_piecewise_linear_exactly():
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.004, 0.006, 2000))
    edges = t[10] + 0.2537 * np.arange(30)
    f = np.sin(3.0 * t) + 0.5 * t
    close, w_old, w_new, w_prev = window_weights(t, edges)
    dt_med = np.median(np.diff(t))
    # replay the accumulation order of the kernels and compare with exact integrals of
    # the linear interpolant (fine quadrature of np.interp)
    sums, acc = [], 0.0
    for k in range(t.size):
        acc += w_old[k] * f[k]
        if close[k]:
            sums.append(acc)
            acc = w_prev[k] * f[k - 1] + w_new[k] * f[k]
    sums = np.array(sums[1:]) * dt_med  # the first closes the partial pre-window
    fine = np.linspace(edges[0], edges[-1], 2_000_001)
    lin = np.interp(fine, t, f)
    cum = np.concatenate([[0], np.cumsum(0.5 * (lin[1:] + lin[:-1]) * np.diff(fine))])
    exact = np.diff(np.interp(edges, fine, cum))
    np.testing.assert_allclose(sums[: exact.size], exact, rtol=0, atol=1e-8)


def test_mekf_cycle_mean_under_flapping_meets_2_degrees_and_finds_the_bias(flight):
    fl = flight
    est = mekf(fl.t, fl.gyro, fl.acc, fl.mag, mag_ref=MAG_NED, flap_frequency=fl.f_flap,
               **_kw(fl))
    assert est.reference == "cycle_mean" and est.n_rejected == 0
    assert _rms_deg(est.q, fl) <= 2.0
    b_err = est.gyro_bias[-1] - fl.bias[-1]
    assert np.all(np.abs(b_err) < 2e-3)  # from an initial error of 0.01-0.02 rad/s
    assert np.all(np.abs(b_err) < 5 * est.bias_std[-1] + 2e-4)
    # the reported attitude sigma is of the right size (not over- or under-confident x10)
    e = angle_error(est.q, fl.q)[fl.t > 10]
    sig = np.linalg.norm(est.attitude_std[fl.t > 10], axis=1)
    assert 0.1 < np.sqrt(np.mean(e**2)) / np.sqrt(np.mean(sig**2)) < 3.0


def test_rts_smoother_improves_on_the_filter(flight):
    fl = flight
    kw = dict(mag_ref=MAG_NED, flap_frequency=fl.f_flap, **_kw(fl))
    filt = mekf(fl.t, fl.gyro, fl.acc, fl.mag, **kw)
    smo = mekf(fl.t, fl.gyro, fl.acc, fl.mag, smooth=True, **kw)
    assert smo.smoothed
    e_f = np.rad2deg(angle_error(filt.q, fl.q))
    e_s = np.rad2deg(angle_error(smo.q, fl.q))
    assert np.sqrt(np.mean(e_s**2)) < np.sqrt(np.mean(e_f**2))
    # the smoother also fixes the start, where the filter is still converging
    early = fl.t < 5
    assert np.sqrt(np.mean(e_s[early] ** 2)) < 0.7 * np.sqrt(np.mean(e_f[early] ** 2))
    assert np.all(smo.attitude_std <= filt.attitude_std + 1e-12)


def test_mekf_without_magnetometer_levels_the_attitude(flight):
    fl = flight
    est = mekf(fl.t, fl.gyro, fl.acc, flap_frequency=fl.f_flap, q0=fl.q[0], **_kw(fl))
    # tilt is observable from gravity; compare the body-axis down directions
    from scipy.spatial.transform import Rotation

    d_est = Rotation.from_quat(est.q[:, [1, 2, 3, 0]]).inv().apply([0, 0, 1.0])
    d_true = Rotation.from_quat(fl.q[:, [1, 2, 3, 0]]).inv().apply([0, 0, 1.0])
    tilt = np.rad2deg(np.arccos(np.clip(np.sum(d_est * d_true, axis=1), -1, 1)))
    assert np.sqrt(np.mean(tilt[fl.t > 10] ** 2)) < 1.0


def test_raw_accelerometer_is_useless_under_flapping(flight):
    # the reason for the cycle-mean reference: raw specific force as "gravity" either
    # makes the gate reject everything (EstimationError) or rejects much and lands far off
    fl = flight
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            est = mekf(fl.t, fl.gyro, fl.acc, fl.mag, mag_ref=MAG_NED, reference="raw",
                       **_kw(fl))
        except EstimationError:
            return
    assert _rms_deg(est.q, fl) > 5.0 or any("rejected" in str(w.message) for w in caught)


def test_lowpass_reference_on_gently_flapping_vehicle():
    fl = flapping_flight(duration=30.0, seed=3, pitch_amp=0.02, heave_amp=5.0)
    est = mekf(fl.t, fl.gyro, fl.acc, fl.mag, mag_ref=MAG_NED, reference="lowpass",
               flap_frequency=fl.f_flap, **_kw(fl))
    assert est.reference == "lowpass"
    assert _rms_deg(est.q, fl) < 2.0


def test_magnetometer_disturbance_is_gated_and_reported(flight):
    fl = flight
    mag = fl.mag.copy()
    bad = (fl.t > 20) & (fl.t < 22)
    mag[bad] += np.array([3e-5, -2e-5, 1e-5])  # a motor-current disturbance of ~70 %
    with pytest.warns(OrnithopterWarning, match="rejected"):
        est = mekf(fl.t, fl.gyro, fl.acc, mag, mag_ref=MAG_NED, flap_frequency=fl.f_flap,
                   **_kw(fl))
    assert est.n_rejected >= 0.9 * np.count_nonzero(bad)
    assert _rms_deg(est.q, fl) <= 2.0


def test_divergence_raises_with_figures(flight):
    fl = flight
    acc = fl.acc.copy()
    acc[fl.t > 15] *= -1.0  # an upside-down accelerometer half way: gravity now points up
    with pytest.raises(EstimationError) as info, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mekf(fl.t, fl.gyro, acc, flap_frequency=fl.f_flap, **_kw(fl))
    assert info.value.residual is not None and info.value.residual > 21.0


def test_mekf_validates_inputs(flight):
    fl = flight
    with pytest.raises(EstimationError):
        mekf(fl.t[::-1], fl.gyro, fl.acc)
    gyro = fl.gyro.copy()
    gyro[5] = np.nan
    with pytest.raises(EstimationError, match="non-finite"):
        mekf(fl.t, gyro, fl.acc)
    with pytest.raises(EstimationError, match="mag_ref"):
        mekf(fl.t, fl.gyro, fl.acc, fl.mag)
    with pytest.raises(TypeError):
        mekf(fl.t, fl.gyro, fl.acc, gyro_nois=1.0)


@pytest.mark.filterwarnings("ignore::ornithopter.errors.OrnithopterWarning")
def test_streaming_mekf_matches_the_batch_filter_sample_by_sample():
    fl = flapping_flight(duration=4.0, seed=4, pitch_amp=0.0, heave_amp=0.0)
    kw = _kw(fl)
    est = mekf(fl.t, fl.gyro, fl.acc, fl.mag, mag_ref=MAG_NED, reference="raw", q0=fl.q[0],
               ref_noise=0.5, **kw)
    f = MEKF(fl.q[0], mag_ref=MAG_NED, ref_noise=0.5, **kw)
    qs = np.array([f.update(fl.t[k] - fl.t[k - 1] if k else 0.0, fl.gyro[k], fl.acc[k],
                            fl.mag[k]) for k in range(fl.t.size)])
    np.testing.assert_allclose(qs, est.q, atol=1e-9)
    np.testing.assert_allclose(f.gyro_bias, est.gyro_bias[-1], atol=1e-9)


def test_streaming_mekf_with_stroke_window_under_flapping(flight):
    fl = flight
    n_win = round(1 / (fl.f_flap * (fl.t[1] - fl.t[0])))
    f = MEKF(fl.q[0], window=n_win, mag_ref=MAG_NED, **_kw(fl))
    qs = np.array([f.update(0.005, fl.gyro[k], fl.acc[k], fl.mag[k])
                   for k in range(fl.t.size)])
    assert _rms_deg(qs, fl) <= 2.0


def test_complementary_filter_under_flapping(flight):
    fl = flight
    est = complementary_filter(fl.t, fl.gyro, fl.acc, fl.mag, mag_ref=MAG_NED,
                               flap_frequency=fl.f_flap, ki=0.1)
    assert est.attitude_std is None and est.reference == "cycle_mean"
    assert _rms_deg(est.q, fl, t_min=20.0) < 3.0
    assert np.all(np.abs(est.gyro_bias[-1] - fl.bias[-1]) < 5e-3)


def test_streaming_complementary_matches_batch_raw():
    fl = flapping_flight(duration=3.0, seed=5, pitch_amp=0.0, heave_amp=0.0)
    est = complementary_filter(fl.t, fl.gyro, fl.acc, fl.mag, mag_ref=MAG_NED,
                               reference="raw", q0=fl.q[0])
    f = ComplementaryFilter(fl.q[0], mag_ref=MAG_NED)
    qs = np.array([f.update(fl.t[k] - fl.t[k - 1] if k else 0.005, fl.gyro[k], fl.acc[k],
                            fl.mag[k]) for k in range(fl.t.size)])
    np.testing.assert_allclose(qs, est.q, atol=1e-9)


def test_flapping_frequency_found_in_the_gyro_when_not_given(flight):
    fl = flight
    est = mekf(fl.t, fl.gyro, fl.acc, fl.mag, mag_ref=MAG_NED, **_kw(fl))
    assert est.reference == "cycle_mean"
    assert _rms_deg(est.q, fl) <= 2.0


def test_no_flapping_falls_back_to_raw_with_a_warning():
    fl = flapping_flight(duration=10.0, seed=7, pitch_amp=0.0, heave_amp=0.0)
    rng = np.random.default_rng(8)
    # a vehicle at rest: constant attitude, only sensor noise
    n = fl.t.size
    gyro = fl.bias[0] + 0.004 * rng.standard_normal((n, 3))
    acc = np.array([0.0, 0.0, -9.80665]) + 0.05 * rng.standard_normal((n, 3))
    with pytest.warns(OrnithopterWarning, match="no flapping frequency"):
        est = mekf(fl.t, gyro, acc)
    assert est.reference == "raw"
    tilt = np.rad2deg(2 * np.arccos(np.clip(est.q[-1, 0] ** 2 + est.q[-1, 3] ** 2, 0, 1) ** 0.5))
    assert tilt < 1.0


def test_invalid_windows_get_no_weight():
    t = np.arange(0, 2.0, 0.01)
    edges = np.arange(0, 2.01, 0.25)
    valid = np.ones(8, bool)
    valid[3] = False
    _close, w_old, w_new, _w_prev = window_weights(t, edges, valid)
    inside = (t > 0.76) & (t < 0.99)
    assert np.all(w_old[inside] == 0) and np.all(w_new[inside] == 0)
    assert np.all(w_old[(t > 0.26) & (t < 0.49)] > 0)
