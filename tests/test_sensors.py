"""Sensors: lever arm in a steady turn, rest, quantisation, delay, filter, saturation, seeds."""

import dataclasses

import numpy as np
import pytest

from ornithopter.errors import ModelError, VehicleError
from ornithopter.sensors import (
    ChannelSpec,
    ImuSpec,
    MagnetometerSpec,
    WingAngleSpec,
    apply_channel,
    measure,
    specific_force,
    validate_sensors,
)
from ornithopter.vehicle import load_vehicle
from ornithopter.vehicle.model import Sensor

IDEAL = ChannelSpec(rate=1000.0, range=1e3, bits=0)


def level(n):
    return np.tile([1.0, 0, 0, 0], (n, 1))


def test_at_rest_level_the_accelerometer_reads_minus_g():
    f = specific_force(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)), level(1),
                       np.array([0.1, 0.2, 0.3]))
    assert f[0] == pytest.approx([0, 0, -9.80665], abs=1e-12)
    # nose up 30 deg: q = (cos 15, 0, sin 15, 0) (DESIGN.md); gravity in body axes
    th = np.radians(30)
    q = np.array([[np.cos(th / 2), 0, np.sin(th / 2), 0]])
    f = specific_force(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)), q, np.zeros(3))
    assert f[0] == pytest.approx([9.80665 * np.sin(th), 0, -9.80665 * np.cos(th)], abs=1e-12)


def test_lever_arm_in_a_steady_level_turn():
    # flying at V along body x while yawing at Omega: a_ref = omega x v = (0, Omega V, 0);
    # a sensor r_x ahead adds the centripetal -Omega^2 r_x along x (closed form)
    V, Om, rx, ry = 5.0, 0.8, 0.2, -0.05
    a_ref = np.array([[0.0, Om * V, 0.0]])
    w = np.array([[0.0, 0.0, Om]])
    f = specific_force(a_ref, w, np.zeros((1, 3)), level(1), np.array([rx, ry, 0.0]))
    assert f[0] == pytest.approx([-Om**2 * rx, Om * V - Om**2 * ry, -9.80665], abs=1e-12)
    # angular acceleration about z: the tangential term omega_dot x r
    f2 = specific_force(np.zeros((1, 3)), np.zeros((1, 3)), np.array([[0, 0, 2.0]]), level(1),
                        np.array([rx, 0, 0]))
    assert f2[0] == pytest.approx([0, 2.0 * rx, -9.80665], abs=1e-12)


def test_quantisation_error_is_bounded_and_uniform():
    t = np.arange(20001) / 1000.0
    x = 3.0 * np.sin(2 * np.pi * 0.37 * t)
    spec = ChannelSpec(rate=1000.0, range=4.0, bits=8)
    _, y = apply_channel(t, x, spec, rng=np.random.default_rng(0))
    lsb = 8.0 / 256
    err = y[:, 0] - x
    assert np.max(np.abs(err)) <= lsb / 2 + 1e-12
    assert np.var(err) == pytest.approx(lsb**2 / 12, rel=0.1)  # Widrow's uniform model
    assert np.allclose(np.round(y / lsb), y / lsb, atol=1e-9)


def test_delay_shifts_a_sinusoid_and_sampling_rate():
    t = np.arange(10001) / 1000.0
    f0, tau = 2.0, 0.013
    spec = ChannelSpec(rate=200.0, range=10.0, bits=0, delay=tau)
    ts, y = apply_channel(t, np.sin(2 * np.pi * f0 * t), spec, rng=np.random.default_rng(0))
    assert np.diff(ts) == pytest.approx(1 / 200.0)
    ok = ts > 0.05
    assert y[ok, 0] == pytest.approx(np.sin(2 * np.pi * f0 * (ts[ok] - tau)), abs=1e-3)


def test_anti_alias_filter_gain_at_cutoff_and_saturation():
    t = np.arange(40001) / 2000.0
    fc = 50.0
    spec = ChannelSpec(rate=2000.0, range=10.0, bits=0, cutoff=fc)
    _, y = apply_channel(t, np.sin(2 * np.pi * fc * t), spec, rng=np.random.default_rng(0))
    amp = np.max(np.abs(y[len(t) // 2:, 0]))
    assert amp == pytest.approx(1 / np.sqrt(2), rel=0.01)  # Butterworth: -3 dB at cutoff
    sat = ChannelSpec(rate=2000.0, range=0.5, bits=0)
    _, ys = apply_channel(t, np.sin(t), sat, rng=np.random.default_rng(0))
    assert ys.max() == 0.5 and ys.min() == -0.5


def test_bias_scale_factor_misalignment_and_noise_statistics():
    n = 20001
    t = np.arange(n) / 1000.0
    x = np.tile([1.0, 2.0, -3.0], (n, 1))
    spec = ChannelSpec(rate=1000.0, range=100.0, bits=0, noise=0.1, bias=np.array([0.1, 0, 0]),
                       scale_factor=np.array([0.01, 0.0, -0.02]),
                       misalignment=np.array([0.0, 0.0, np.pi / 2]))
    _, y = apply_channel(t, x, spec, rng=np.random.default_rng(3))
    # rotate 90 deg about z: (1, 2, -3) -> (-2, 1, -3); then scale, then bias
    expect = np.array([-2 * 1.01 + 0.1, 1.0, -3 * 0.98])
    assert y.mean(axis=0) == pytest.approx(expect, abs=0.005)
    assert y.std(axis=0) == pytest.approx([0.1, 0.1, 0.1], rel=0.03)


def test_measure_default_suite_seeded():
    veh = load_vehicle()
    suite = validate_sensors(veh)
    assert [type(s) for s in suite] == [ImuSpec, MagnetometerSpec, WingAngleSpec]
    imu = suite[0]
    assert imu.gyro.range >= 5.62 and imu.accel.range >= 6 * 9.80665
    n = 2001
    t = np.arange(n) / 1000.0
    w = np.zeros((n, 3))
    w[:, 1] = 5.0 * np.sin(2 * np.pi * 4 * t)
    kw = dict(t=t, quat=level(n), omega=w, accel=np.zeros((n, 3)),
              wing_angle_right=0.3 * np.cos(8 * np.pi * t),
              wing_angle_left=0.3 * np.cos(8 * np.pi * t))
    a = measure(suite, seed=5, **kw)
    b = measure(suite, seed=5, **kw)
    c = measure(suite, seed=6, **kw)
    ta, az = a.channel("acc_z")
    assert np.array_equal(az, b.channel("acc_z")[1])
    assert not np.array_equal(az, c.channel("acc_z")[1])
    assert np.diff(ta) == pytest.approx(1 / imu.accel.rate)
    assert np.mean(az) == pytest.approx(-9.80665, abs=0.1)
    _, mz = a.channel("mag_z")
    assert np.mean(mz) == pytest.approx(suite[1].field_ned[2], rel=0.02)
    _, wa = a.channel("wing_angle_meas")
    assert np.max(np.abs(wa)) == pytest.approx(0.3, abs=0.02)
    with pytest.raises(ModelError):
        measure(suite, seed=0, t=t, quat=level(n), omega=w)  # IMU without accel


def test_validation_names_file_and_field():
    veh = load_vehicle()
    sens = list(veh.sensors)
    sens[0] = Sensor(sens[0].name, sens[0].kind, {**sens[0].params, "gyro_range": -1.0})
    with pytest.raises(VehicleError) as err:
        validate_sensors(dataclasses.replace(veh, sensors=tuple(sens), source="v.toml"))
    assert err.value.file == "v.toml" and err.value.field == "sensors[0].gyro_range"
    sens = list(veh.sensors)
    sens[1] = Sensor(sens[1].name, sens[1].kind, {**sens[1].params, "field_ned": [20e3, 0, 0]})
    with pytest.raises(VehicleError, match="tesla"):
        validate_sensors(dataclasses.replace(veh, sensors=tuple(sens)))
    sens = [Sensor("x", "imu", {"rate": 100.0, "location": [0, 0, 0], "gyro_rnage": 1.0})]
    with pytest.raises(VehicleError):
        validate_sensors(dataclasses.replace(veh, sensors=tuple(sens)))


def test_non_uniform_grid_is_rejected():
    t = np.array([0.0, 0.001, 0.003, 0.004])
    with pytest.raises(ModelError):
        apply_channel(t, np.zeros(4), IDEAL, rng=np.random.default_rng(0))


def test_bias_random_walk_variance_grows_linearly():
    # Var[b(T) - b(0)] = q^2 T for a random walk of intensity q (closed form), 400 runs
    t = np.arange(2001) / 1000.0
    spec = ChannelSpec(rate=1000.0, range=100.0, bits=0, bias_walk=0.3)
    rng = np.random.default_rng(8)
    ends = []
    for _ in range(400):
        _, y = apply_channel(t, np.zeros(t.size), spec, rng=rng)
        ends.append(y[-1, 0] - y[0, 0])
    assert np.var(ends) == pytest.approx(0.3**2 * 2.0, rel=0.15)
