"""Data compatibility on a simulated trimmed flight of the default vehicle (issue 4 item 4).

The sensors are re-applied to the simulated true trajectory with the default avionics
error model (sensors.py) and biases drawn from a seeded generator, so the truth of every
instrument error is known. References: motion-capture-like position (3 mm) and attitude
(5 mrad) at 100 Hz with seeded white noise.
"""

import dataclasses

import numpy as np
import pytest

import ornithopter as orn
from ornithopter.errors import EstimationError
from ornithopter.estimation.compatibility import (
    TimeSkew,
    data_compatibility,
    lever_arm_correction,
    reconstruct_flight_path,
    strapdown,
    time_skew,
)
from ornithopter.sensors import ChannelSpec, ImuSpec, apply_channel, measure, validate_sensors

G = 9.80665


def _qmul(a, b):
    a0, a1, a2, a3 = a.T
    b0, b1, b2, b3 = b.T
    return np.column_stack([a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
                            a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
                            a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
                            a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0])


def _dcm(q):  # C_nb, DESIGN.md
    q0, q1, q2, q3 = q.T
    return np.stack([
        np.stack([1 - 2 * (q2**2 + q3**2), 2 * (q1 * q2 - q0 * q3), 2 * (q1 * q3 + q0 * q2)], -1),
        np.stack([2 * (q1 * q2 + q0 * q3), 1 - 2 * (q1**2 + q3**2), 2 * (q2 * q3 - q0 * q1)], -1),
        np.stack([2 * (q1 * q3 - q0 * q2), 2 * (q2 * q3 + q0 * q1), 1 - 2 * (q1**2 + q2**2)], -1),
    ], -2)


@pytest.fixture(scope="module")
def flight():
    veh = orn.load_vehicle()
    model = orn.FlightModel(veh)
    trim = orn.trim(model)
    log = orn.simulate(model, duration=10.0, x0=trim.state0, controls=trim.controls, seed=0)
    imu = next(s for s in validate_sensors(veh) if isinstance(s, ImuSpec))
    return veh, log, imu


def _truth(log):
    t = log.t
    q = np.column_stack([log[c] for c in ("q0", "q1", "q2", "q3")])
    om = np.column_stack([log[c] for c in "pqr"])
    omd = np.column_stack([log[c] for c in ("pdot", "qdot", "rdot")])
    vb = np.column_stack([log[c] for c in "uvw"])
    ab = np.column_stack([log[c] for c in ("udot", "vdot", "wdot")]) + np.cross(om, vb)
    return t, q, om, omd, ab


def _imu(log, spec, seed):
    t, q, om, omd, ab = _truth(log)
    rd = measure([spec], t=t, quat=q, omega=om, omega_dot=omd, accel=ab, seed=seed)
    g, a = rd.sensors[f"{spec.name}.gyro"], rd.sensors[f"{spec.name}.accel"]
    return g.t, g.values, a.values


def _references(log, seed):
    rng = np.random.default_rng(seed)
    t, q, *_ = _truth(log)
    m = slice(None, None, 10)  # 100 Hz
    tr = t[m]
    pos = np.column_stack([log[c] for c in "xyz"])[m] + 0.003 * rng.standard_normal((tr.size, 3))
    dth = 0.005 * rng.standard_normal((tr.size, 3))
    qa = _qmul(q[m], np.column_stack([np.ones(tr.size), 0.5 * dth]))
    return (tr, pos), (tr, qa / np.linalg.norm(qa, axis=1, keepdims=True))


def test_lever_arm_correction_recovers_reference_point_specific_force(flight):
    # independent route: differentiate the NED positions of the IMU point and of the
    # reference point twice (central differences on the 1 kHz truth), rotate a - g to body
    _veh, log, imu = flight
    t, q, om, omd, _ = _truth(log)
    h = t[1] - t[0]
    C = _dcm(q)
    r = np.column_stack([log[c] for c in "xyz"])
    r_imu = r + np.einsum("nij,j->ni", C, imu.location)

    def body_sf(p):
        a = (p[2:] - 2 * p[1:-1] + p[:-2]) / h**2 - np.array([0.0, 0.0, G])
        return np.einsum("nji,nj->ni", C[1:-1], a)

    f_imu, f_ref = body_sf(r_imu), body_sf(r)
    corrected = lever_arm_correction(f_imu, om[1:-1], omd[1:-1], imu.location)
    err = corrected - f_ref
    lever_effect = f_imu - f_ref
    assert np.max(np.abs(lever_effect)) > 1.0  # the correction matters (rad/s^2 * 3 cm)
    # (the 1 kHz central difference truncates by (omega h)^2 / 12 on each harmonic: 2.5e-3
    # on the 5th of the 5.5 Hz flapping line)
    assert np.max(np.abs(err)) < 3e-3 * np.max(np.abs(lever_effect)) + 2e-3


def test_strapdown_closed_forms():
    # constant yaw rate: q(t) = (cos(wt/2), 0, 0, sin(wt/2)); constant body specific force
    # while yawing at rest-level gravity: f = (0, 0, -g) gives no motion
    t = np.linspace(0.0, 4.0, 801)
    w = 0.7
    om = np.tile([0.0, 0.0, w], (t.size, 1))
    f = np.tile([0.0, 0.0, -G], (t.size, 1))
    path = strapdown(t, om, f, q0=[1, 0, 0, 0], v0=[1.0, 0, 0])
    qe = np.column_stack([np.cos(w * t / 2), 0 * t, 0 * t, np.sin(w * t / 2)])
    np.testing.assert_allclose(path.q, qe, atol=1e-12)
    np.testing.assert_allclose(path.position[:, 0], t, atol=1e-9)
    # constant NED acceleration from a fixed attitude: r = v0 t + a t^2 / 2
    f2 = np.tile([1.5, 0.0, -G], (t.size, 1))
    p2 = strapdown(t, 0 * om, f2, q0=[1, 0, 0, 0])
    np.testing.assert_allclose(p2.position[:, 0], 0.75 * t**2, atol=1e-9)


def test_time_skew_of_a_deliberately_delayed_channel(flight):
    _veh, log, _imu = flight
    t, _q, om, *_ = _truth(log)
    delay = 0.0123  # 2.46 samples at 200 Hz
    spec = ChannelSpec(rate=200.0, range=10.0, bits=16, noise=0.005, delay=delay)
    rng = np.random.default_rng(5)
    ts, y = apply_channel(t, om[:, 1], spec, rng=rng)
    ts0, x = apply_channel(t, om[:, 1], dataclasses.replace(spec, delay=0.0), rng=rng)
    res = time_skew(ts0, x[:, 0], y[:, 0], t_y=ts, max_delay=0.05)
    assert isinstance(res, TimeSkew)
    assert abs(res.delay - delay) < 2e-4  # 1/25 of a sample
    assert res.integer_lag in (2, 3)
    back = time_skew(ts, y[:, 0], x[:, 0], t_y=ts0, max_delay=0.05)
    assert abs(back.delay + delay) < 2e-4


def test_estimated_biases_match_the_simulated_ones(flight):
    _veh, log, imu = flight
    rng = np.random.default_rng(2024)
    bg, ba = rng.normal(0.0, 0.005, 3), rng.normal(0.0, 0.05, 3)  # the default's bias_std
    spec = dataclasses.replace(
        imu, gyro=dataclasses.replace(imu.gyro, bias=bg, bias_std=0.0),
        accel=dataclasses.replace(imu.accel, bias=ba, bias_std=0.0))
    t, gyro, acc = _imu(log, spec, seed=7)
    pos, att = _references(log, seed=3)
    res = reconstruct_flight_path(t, gyro, acc, position=pos, attitude=att,
                                  lever_arm=imu.location,
                                  estimate=("gyro_bias", "acc_bias", "delay"),
                                  gyro_noise=imu.gyro.noise, acc_noise=imu.accel.noise)
    zg = (res.gyro_bias - bg) / res.gyro_bias_std
    za = (res.acc_bias - ba) / res.acc_bias_std
    assert np.all(np.abs(zg) < 3.0), (res.gyro_bias, bg, res.gyro_bias_std)
    assert np.all(np.abs(za) < 3.0), (res.acc_bias, ba, res.acc_bias_std)
    # the test has teeth: the bounds are far tighter than the biases themselves
    assert np.all(res.gyro_bias_std < 5e-4) and np.all(res.acc_bias_std < 1e-2)
    # the 50 Hz 2nd-order anti-alias filter delays the IMU by about sqrt(2)/(2 pi 50) s
    assert abs(res.delay - np.sqrt(2) / (2 * np.pi * 50.0)) < 1e-3
    # the residuals are at the reference noise levels (3 mm, 5 mrad)
    assert np.all(res.noise_std["position"] < 0.006)
    assert np.all(res.noise_std["attitude"] < 0.0065)
    assert res.q.shape == (t.size, 4)


def test_imu_time_skew_recovered_by_the_reconstruction(flight):
    _veh, log, imu = flight
    spec = dataclasses.replace(
        imu, gyro=dataclasses.replace(imu.gyro, cutoff=0.0, delay=0.02, bias_std=0.0),
        accel=dataclasses.replace(imu.accel, cutoff=0.0, delay=0.02, bias_std=0.0))
    t, gyro, acc = _imu(log, spec, seed=11)
    pos, att = _references(log, seed=4)
    res = reconstruct_flight_path(t, gyro, acc, position=pos, attitude=att,
                                  lever_arm=imu.location,
                                  estimate=("gyro_bias", "acc_bias", "delay"),
                                  gyro_noise=imu.gyro.noise, acc_noise=imu.accel.noise)
    assert abs(res.delay - 0.02) < 3 * res.delay_std
    assert res.delay_std < 1e-3


def test_simulators_own_seeded_biases_from_the_log(flight):
    # orn.simulate(seed=0) draws the IMU turn-on biases from default_rng(0): the gyro's
    # three first, then its white noise, then the accelerometer's (sensors.apply_channel)
    veh, log, imu = flight
    m = int(np.count_nonzero(np.isfinite(log["gyro_x"])))
    rng = np.random.default_rng(0)
    bg = imu.gyro.bias_std * rng.standard_normal(3)
    rng.standard_normal((m, 3))
    ba = imu.accel.bias_std * rng.standard_normal(3)
    # references: the log's true position and attitude
    res = data_compatibility(log, vehicle=veh, estimate=("gyro_bias", "acc_bias", "delay"),
                             gyro_noise=imu.gyro.noise, acc_noise=imu.accel.noise)
    assert res.names[-1] == "imu_delay"
    assert np.all(np.abs(res.gyro_bias - bg) < 3 * res.gyro_bias_std)
    assert np.all(np.abs(res.acc_bias - ba) < 3 * res.acc_bias_std)
    assert np.all(res.gyro_bias_std < 5e-4) and np.all(res.acc_bias_std < 1e-2)
    assert abs(res.delay - np.sqrt(2) / (2 * np.pi * 50.0)) < 3e-4


def test_bad_input(flight):
    _veh, log, _imu = flight
    short = log.slice(0.0, 3.0)
    t, gyro, acc = short.t, *(np.column_stack([short[f"{k}_{c}"] for c in "xyz"])
                              for k in ("gyro", "acc"))
    with pytest.raises(EstimationError, match="reference"):
        reconstruct_flight_path(t, gyro, acc)
    with pytest.raises(EstimationError, match="unknown estimate"):
        reconstruct_flight_path(t, gyro, acc, position=(t, np.zeros((t.size, 3))),
                                estimate=("gyro_bais",))
    with pytest.raises(TypeError):
        reconstruct_flight_path(t, gyro, acc, position=(t, np.zeros((t.size, 3))), tol2=1)
    with pytest.raises(EstimationError):
        time_skew(t, np.ones(t.size), np.ones(t.size))
    with pytest.raises(EstimationError):
        lever_arm_correction(np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3)), [0, 0])


def test_scale_factors_on_the_excited_axes(flight):
    # trimmed symmetric flight excites pitch rate (gyro y) and heave (accelerometer z);
    # the z scale factor is nearly confounded with the z bias through gravity (s_z g), so
    # the z-bias bound widens: the test checks both are reported consistently
    _veh, log, imu = flight
    rng = np.random.default_rng(77)
    bg, ba = rng.normal(0.0, 0.005, 3), rng.normal(0.0, 0.05, 3)
    sg, sa = np.array([0.0, 0.02, 0.0]), np.array([0.0, 0.0, -0.02])
    spec = dataclasses.replace(
        imu, gyro=dataclasses.replace(imu.gyro, bias=bg, bias_std=0.0, scale_factor=sg),
        accel=dataclasses.replace(imu.accel, bias=ba, bias_std=0.0, scale_factor=sa))
    t, gyro, acc = _imu(log, spec, seed=8)
    pos, att = _references(log, seed=9)
    res = reconstruct_flight_path(
        t, gyro, acc, position=pos, attitude=att, lever_arm=imu.location,
        estimate=("gyro_bias", "acc_bias", "gyro_scale_y", "acc_scale_z", "delay"),
        gyro_noise=imu.gyro.noise, acc_noise=imu.accel.noise)
    assert np.all(np.abs(res.gyro_bias - bg) < 3 * res.gyro_bias_std)
    assert np.all(np.abs(res.acc_bias - ba) < 3 * res.acc_bias_std)
    assert abs(res.gyro_scale[1] - sg[1]) < 3 * res.gyro_scale_std[1]
    assert abs(res.acc_scale[2] - sa[2]) < 3 * res.acc_scale_std[2]
    assert res.gyro_scale_std[1] < 0.01 and res.acc_scale_std[2] < 0.02
    assert np.isnan(res.gyro_scale_std[0]) and res.gyro_scale[0] == 0.0  # not estimated


def test_noise_figures_estimated_from_the_data(flight):
    # without the sensor-noise figures they are estimated from the IMU's fourth
    # differences; the coloured-residual bounds (Morelli & Klein 1997), reported for
    # comparison, are narrower than the propagated sensor noise over this short record
    _veh, log, imu = flight
    rng = np.random.default_rng(31)
    bg = rng.normal(0.0, 0.005, 3)
    spec = dataclasses.replace(imu, gyro=dataclasses.replace(imu.gyro, bias=bg, bias_std=0.0))
    t, gyro, acc = _imu(log, spec, seed=12)
    pos, att = _references(log, seed=13)
    res = reconstruct_flight_path(t, gyro, acc, position=pos, attitude=att,
                                  lever_arm=imu.location, estimate=("gyro_bias", "acc_bias",
                                                                    "delay"))
    # the estimator holds where the signal's own fourth difference is small next to the
    # noise (its documented validity); the calibrated default's 5.5 Hz pitch-rate and
    # heave oscillations (and their harmonics) violate it on gyro y and accelerometer x, z,
    # where the estimate may only come out larger than the noise. Which axes are which is
    # read from the noise-free sensor outputs.
    quiet = dataclasses.replace(
        spec, gyro=dataclasses.replace(spec.gyro, noise=0.0, bias=np.zeros(3)),
        accel=dataclasses.replace(spec.accel, noise=0.0, bias=np.zeros(3), bias_std=0.0))
    _t0, g0, a0 = _imu(log, quiet, seed=12)
    for est, clean, sigma in ((res.gyro_noise, g0, imu.gyro.noise),
                              (res.acc_noise, a0, imu.accel.noise)):
        d4 = np.diff(clean, n=4, axis=0)
        signal = 1.4826 * np.median(np.abs(d4 - np.median(d4, axis=0)), axis=0) / np.sqrt(70)
        small = signal < 0.1 * sigma
        assert small.any()
        np.testing.assert_allclose(est[small], sigma, rtol=0.15)
        assert np.all(est[~small] > 0.85 * sigma)
    i = [res.names.index(f"gyro_bias_{c}") for c in "xyz"]
    assert np.all(res.std_error[i] > res.std_error_crb[i])
    assert np.all(res.std_error_coloured[i] < res.std_error[i])
    assert np.all(np.abs(res.gyro_bias - bg) < 3 * res.gyro_bias_std)
