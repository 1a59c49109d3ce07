"""estimate_attitude on FlightLogs: channel handling, multi-rate NaNs, stroke detection."""

import warnings

import numpy as np
import pytest

from ornithopter.errors import LogError, OrnithopterWarning
from ornithopter.estimation import estimate_attitude
from ornithopter.log import FlightLog

from ._flight import MAG_NED, angle_error, flapping_flight


def _log(fl, *, mag_every=2):
    ch = {}
    for i, c in enumerate("xyz"):
        ch[f"gyro_{c}"] = fl.gyro[:, i]
        ch[f"acc_{c}"] = fl.acc[:, i]
        m = np.full(fl.t.size, np.nan)
        m[::mag_every] = fl.mag[::mag_every, i]  # a slower magnetometer (multi-rate NaNs)
        ch[f"mag_{c}"] = m
    return FlightLog.from_arrays(fl.t, ch)


def test_estimate_attitude_from_a_log_without_wing_channel():
    fl = flapping_flight(duration=30.0, seed=11)
    log = _log(fl)
    est = estimate_attitude(log, mag_ref=MAG_NED, gyro_noise=fl.gyro_noise,
                            acc_noise=fl.acc_noise, mag_noise=1e-6)
    e = np.rad2deg(angle_error(est.q, fl.q))
    assert est.reference == "cycle_mean"
    assert np.sqrt(np.mean(e[fl.t > 10] ** 2)) <= 2.0
    cf = estimate_attitude(log, mag_ref=MAG_NED, method="complementary", ki=0.1)
    assert np.sqrt(np.mean(np.rad2deg(angle_error(cf.q, fl.q))[fl.t > 20] ** 2)) < 3.0


def test_missing_reference_field_warns_and_missing_imu_raises():
    fl = flapping_flight(duration=8.0, seed=12)
    log = _log(fl)
    with pytest.warns(OrnithopterWarning, match="no reference field"):
        est = estimate_attitude(log, flap_frequency=fl.f_flap, q0=fl.q[0])
    assert est.q.shape == (fl.t.size, 4)
    with pytest.raises(LogError, match="gyro"):
        estimate_attitude(FlightLog.from_arrays(fl.t, {"q": fl.omega[:, 1]}))
    with pytest.raises(TypeError), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        estimate_attitude(log, mag_ref=MAG_NED, flap_frequency=4.0, no_such_option=1)


@pytest.mark.slow
def test_default_vehicle_trimmed_flight_with_default_sensors():
    # issue 4: on the default vehicle's simulated (trimmed, periodic) flight with the
    # default avionics noise, the MEKF attitude RMS error is at most 2 degrees
    import ornithopter as orn

    veh = orn.load_vehicle()
    model = orn.FlightModel(veh)
    trim = orn.trim(model)
    log = orn.simulate(model, duration=10.0, x0=trim.state0, controls=trim.controls, seed=0)
    rows = np.isfinite(log["gyro_x"])
    q_true = np.column_stack([log[c] for c in ("q0", "q1", "q2", "q3")])[rows]
    est = estimate_attitude(log, vehicle=veh)
    e = np.rad2deg(angle_error(est.q, q_true))
    assert np.sqrt(np.mean(e**2)) <= 2.0
    assert est.n_rejected == 0
    cf = estimate_attitude(log, vehicle=veh, method="complementary")
    assert np.sqrt(np.mean(np.rad2deg(angle_error(cf.q, q_true)) ** 2)) <= 3.0
    strokes = orn.data.detect_strokes(log)
    assert strokes.method == "wing_angle" and strokes.n_strokes >= 30
    np.testing.assert_allclose(strokes.period, trim.period, rtol=0.02)
