"""FlightLog: construction, units, immutability, slicing, resampling, pandas."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ornithopter.errors import LogError
from ornithopter.log import CHANNELS, UNITS, FlightLog, convert_to_si, parse_unit


def _log(n=11, **extra):
    t = np.linspace(0.0, 1.0, n)
    ch = {"q": np.sin(t), "acc_z": -9.80665 + 0 * t, **extra}
    return FlightLog.from_arrays(t, ch)


# ---------------------------------------------------------------- units
def test_unit_conversions_match_definitions():
    # independent figures: 1 deg = pi/180 rad, g0 = 9.80665 m/s^2 (CGPM 1901),
    # 1 gauss = 1e-4 T, 1 kn = 1852 m / 3600 s, RC pulse 1000..2000 us -> 0..1
    assert convert_to_si([180.0], "deg")[0][0] == pytest.approx(math.pi, rel=1e-15)
    assert convert_to_si([1.0], "g")[0][0] == 9.80665
    assert convert_to_si([1.0], "gauss") == (pytest.approx([1e-4]), "T")
    assert convert_to_si([50.0], "uT")[0][0] == pytest.approx(5e-5)
    assert convert_to_si([1.0], "kn")[0][0] == pytest.approx(0.514444, rel=1e-6)
    assert convert_to_si([36.0], "km/h")[0][0] == pytest.approx(10.0)
    assert list(convert_to_si([1000.0, 1500.0, 2000.0], "PWM-us")[0]) == [0.0, 0.5, 1.0]
    assert convert_to_si([0.0], "degC")[0][0] == 273.15
    assert convert_to_si([120.0], "rpm") == (pytest.approx([2.0]), "Hz")
    assert convert_to_si([250.0], "ms")[0][0] == 0.25
    assert convert_to_si([50.0], "%")[0][0] == 0.5
    assert parse_unit("m/s²").name == "m/s^2" and parse_unit("µs").name == "us"
    for u in UNITS.values():  # every foreign unit converts to an SI unit of the table
        assert UNITS[u.si].is_si


def test_unknown_unit_suggests_close_spellings():
    with pytest.raises(LogError, match=r"unknown unit 'deg/sec'.*deg/s"):
        parse_unit("deg/sec")


def test_foreign_units_are_converted_on_construction():
    log = FlightLog.from_arrays([0.0, 1.0], {"q": [0.0, 90.0], "acc_z": [-1.0, -1.0]},
                                units={"q": "deg/s", "acc_z": "g"})
    assert log.units["q"] == "rad/s" and log.units["acc_z"] == "m/s^2"
    assert log["q"][1] == pytest.approx(math.pi / 2)
    assert log["acc_z"][0] == -9.80665


def test_standard_channel_with_wrong_dimension_raises():
    with pytest.raises(LogError, match=r"'q'.*not convertible.*rad/s"):
        FlightLog.from_arrays([0.0], {"q": [1.0]}, units={"q": "m/s"})


def test_extra_channel_needs_unit_and_gets_frame():
    with pytest.raises(LogError, match=r"'lift'.*unit must be given"):
        FlightLog.from_arrays([0.0], {"lift": [1.0]})
    log = FlightLog.from_arrays([0.0], {"lift": [1.0]}, units={"lift": "N"},
                                frames={"lift": "body"})
    assert log.units["lift"] == "N" and log.frames["lift"] == "body"
    assert log.info("lift") is None


def test_registry_has_design_channels():
    design = ("t x y z q0 q1 q2 q3 phi theta psi u v w p q r airspeed alpha beta wing_angle "
              "wing_angle_left wing_angle_right flap_freq stroke_phase throttle elevator rudder "
              "tail_pitch tail_roll gyro_x gyro_y gyro_z acc_x acc_y acc_z mag_x mag_y mag_z "
              "wing_angle_meas").split()
    for name in design:
        assert name in CHANNELS
        assert UNITS[CHANNELS[name].unit].is_si
    assert CHANNELS["mag_x"].unit == "T" and CHANNELS["flap_freq"].unit == "Hz"
    assert CHANNELS["x"].frame == "ned" and CHANNELS["p"].frame == "body"


# ---------------------------------------------------------------- time vector
@pytest.mark.parametrize(
    ("t", "match"),
    [
        ([0.0, np.nan, 2.0], "NaN time at sample 1"),
        ([0.0, 1.0, 1.0], "duplicated time at sample 2"),
        ([0.0, 2.0, 1.0], "non-monotonic"),
        ([0.0, np.inf], "infinite time"),
        ([], "at least one sample"),
    ],
)
def test_bad_time_raises(t, match):
    with pytest.raises(LogError, match=match):
        FlightLog.from_arrays(t, {})


def test_inf_value_and_length_mismatch_raise():
    with pytest.raises(LogError, match="'q': infinite value at sample 1"):
        FlightLog.from_arrays([0.0, 1.0], {"q": [0.0, np.inf]})
    with pytest.raises(LogError, match="'q': has 1 samples, t has 2"):
        FlightLog.from_arrays([0.0, 1.0], {"q": [0.0]})
    with pytest.raises(LogError, match="real numbers"):
        FlightLog.from_arrays([0.0], {"q": ["a"]})
    with pytest.raises(LogError, match="invalid channel name"):
        FlightLog.from_arrays([0.0], {"gyro.x": [0.0]}, units={"gyro.x": "rad/s"})


# ---------------------------------------------------------------- access, immutability
def test_access_and_close_names():
    log = _log()
    assert "q" in log and "t" in log and "p" not in log
    assert len(log) == 11 and list(log.channels) == ["q", "acc_z"]
    assert log.duration == 1.0 and log.rate == pytest.approx(10.0)
    with pytest.raises(KeyError, match="close names: gyro_x"):
        log.with_channels(gyro_x=np.zeros(11))["gyro_xx"]


def test_log_is_immutable_and_never_aliases_inputs():
    q = np.arange(3.0)
    log = FlightLog.from_arrays([0.0, 1.0, 2.0], {"q": q})
    q[0] = 99.0  # the caller's array changes; the log must not
    assert log["q"][0] == 0.0
    with pytest.raises(ValueError):
        log["q"][0] = 1.0
    with pytest.raises(ValueError):
        log.t[0] = 1.0
    with pytest.raises(AttributeError):
        log.t = np.zeros(3)
    with pytest.raises(TypeError):
        log.units["q"] = "deg/s"
    with pytest.raises(TypeError):
        log.channels["p"] = q
    with pytest.raises(TypeError):
        hash(log)


def test_pickle_and_copy_round_trip():
    import copy
    import pickle

    log = FlightLog.from_arrays([0.0, 0.5], {"q": [1.0, np.nan], "lift": [2.0, 3.0]},
                                units={"lift": "N"}, frames={"lift": "body"}, meta={"k": [1]})
    back = pickle.loads(pickle.dumps(log))
    assert back == log and not back["q"].flags.writeable
    assert copy.deepcopy(log) == log


def test_meta_must_be_json_and_is_frozen():
    log = FlightLog.from_arrays([0.0], {}, meta={"seed": 3, "tags": ["a", "b"], "d": {"k": 1}})
    assert log.meta["tags"] == ("a", "b") and log.meta["d"]["k"] == 1
    with pytest.raises(TypeError):
        log.meta["d"]["k"] = 2
    with pytest.raises(LogError, match="not JSON-compatible"):
        FlightLog.from_arrays([0.0], {}, meta={"x": object()})


def test_slice_select_drop_with_channels():
    log = _log()
    s = log.slice(0.2, 0.5)
    assert np.allclose(s.t, [0.2, 0.3, 0.4, 0.5])
    assert np.array_equal(s["q"], log["q"][2:6])
    with pytest.raises(LogError, match="no samples"):
        log.slice(2.0, 3.0)
    assert list(log.select(["acc_z"]).channels) == ["acc_z"]
    assert list(log.drop("acc_z").channels) == ["q"]
    with pytest.raises(KeyError):
        log.select(["nope"])
    new = log.with_channels(lift=np.ones(11), q=np.zeros(11), units={"lift": "N"})
    assert new.units["lift"] == "N" and np.all(new["q"] == 0) and np.all(log["q"] == np.sin(log.t))
    deg = log.with_channels(q=np.full(11, 180.0), units={"q": "deg/s"})
    assert deg["q"][0] == pytest.approx(math.pi)
    with pytest.raises(LogError, match="needs a unit"):
        log.with_channels(lift=np.ones(11))
    with pytest.raises(LogError):  # a misspelled option is not silently ignored
        log.with_channels(lift=np.ones(11), unit={"lift": "N"})
    with pytest.raises(TypeError):
        log.resample(rate=10.0, methd="linear")


# ---------------------------------------------------------------- resample
def test_resample_linear_is_exact_for_linear_signals():
    t = np.array([0.0, 0.1, 0.25, 0.3, 0.7, 1.0])
    log = FlightLog.from_arrays(t, {"u": 3.0 * t - 1.0})
    r = log.resample(rate=50.0)
    assert r.t.size == 51 and r.t[-1] == pytest.approx(1.0)
    assert np.allclose(r["u"], 3.0 * r.t - 1.0, atol=1e-14)


def test_resample_multirate_uses_each_channels_own_samples():
    # two sensors on interleaved clocks: a at even rows, b at odd rows; NaN elsewhere
    t = np.arange(20) * 0.01
    a = np.where(np.arange(20) % 2 == 0, 2.0 * t, np.nan)
    b = np.where(np.arange(20) % 2 == 1, 5.0 - t, np.nan)
    log = FlightLog.from_arrays(t, {"u": a, "v": b})
    r = log.resample(t)
    even, odd = slice(0, None, 2), slice(1, None, 2)
    assert np.allclose(r["u"][:-1], 2.0 * t[:-1])  # filled between its own samples
    assert np.isnan(r["u"][-1])  # after u's last sample: no extrapolation
    assert np.allclose(r["v"][1:], 5.0 - t[1:]) and np.isnan(r["v"][0])
    assert np.array_equal(r["u"][even], a[even]) and np.array_equal(r["v"][odd], b[odd])


def test_resample_previous_and_nearest_by_hand():
    log = FlightLog.from_arrays([0.0, 1.0, 2.0], {"u": [10.0, 20.0, 30.0]})
    tn = [0.0, 0.4, 0.6, 1.0, 1.9, 2.0]
    assert list(log.resample(tn, method="previous")["u"]) == [10, 10, 10, 20, 20, 30]
    assert list(log.resample(tn, method="nearest")["u"]) == [10, 10, 20, 20, 30, 30]
    with pytest.raises(LogError, match="unknown method"):
        log.resample(tn, method="spline")
    with pytest.raises(LogError, match="exactly one"):
        log.resample(tn, rate=10.0)


def test_merge_logs_on_their_own_clocks_then_resample():
    # an IMU at 100 Hz and a magnetometer at 30 Hz, both sampling linear signals
    t_imu, t_mag = np.arange(101) / 100.0, np.arange(31) / 30.0 + 0.002
    imu = FlightLog.from_arrays(t_imu, {"gyro_x": 0.5 * t_imu}, meta={"imu": 1})
    mag = FlightLog.from_arrays(t_mag, {"mag_x": 1e-5 * (1 + t_mag)}, meta={"mag": 2})
    both = imu.merge(mag)
    assert len(both) == 101 + 31 and dict(both.meta) == {"imu": 1, "mag": 2}
    assert np.isfinite(both["gyro_x"]).sum() == 101 and np.isfinite(both["mag_x"]).sum() == 31
    r = both.resample(rate=50.0)
    ok = np.isfinite(r["mag_x"])
    assert np.allclose(r["gyro_x"], 0.5 * r.t) and ok.sum() == 50
    assert np.allclose(r["mag_x"][ok], 1e-5 * (1 + r.t[ok]), rtol=1e-13)
    with pytest.raises(LogError, match="'gyro_x' is in logs 0 and 1"):
        imu.merge(imu)


def test_resample_unwraps_heading():
    log = FlightLog.from_arrays([0.0, 1.0], {"psi": [3.1, -3.1]})
    mid = log.resample([0.5])["psi"][0]
    assert abs(abs(mid) - math.pi) < 1e-12  # through +-pi, not through 0
    # the stroke phase wraps from 1 to 0 at the top of each stroke
    t = np.arange(9) * 0.1
    ph = np.mod(0.3 * np.arange(9), 1.0)  # 0.3 of a stroke per sample
    r = FlightLog.from_arrays(t, {"stroke_phase": ph}).resample(t[:-1] + 0.05)
    assert np.allclose(r["stroke_phase"], np.mod(0.3 * np.arange(8) + 0.15, 1.0))


def test_resample_quaternion_nlerp_close_to_slerp_and_sign_invariant():
    # constant-rate rotation about a fixed axis: exact attitude q(t) = (cos(wt/2), sin(wt/2) n)
    w, n = 2.0, np.array([1.0, 2.0, 2.0]) / 3.0
    t = np.arange(11) * 0.05  # 0.1 rad between samples

    def q_of(tt):
        return np.column_stack([np.cos(w * tt / 2), np.sin(w * tt / 2)[:, None] * n])

    q = q_of(t)
    q[1::2] *= -1.0  # q and -q are the same attitude: alternate the signs
    log = FlightLog.from_arrays(t, {f"q{k}": q[:, k] for k in range(4)})
    tn = np.linspace(0.0, 0.5, 37)
    r = log.resample(tn)
    qi = np.column_stack([r[f"q{k}"] for k in range(4)])
    exact = q_of(tn)
    angle = 2.0 * np.arccos(np.clip(np.abs(np.sum(qi * exact, axis=1)), 0.0, 1.0))
    assert np.all(np.abs(np.linalg.norm(qi, axis=1) - 1) < 1e-14)
    assert angle.max() < 1e-4  # nlerp error ~ dtheta^3 / 32 for dtheta = 0.1 rad
    on_sample = np.isin(tn, t)
    assert np.all(qi[~on_sample, 0] >= 0)  # interpolated values are canonical (q0 >= 0)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(st.lists(st.floats(-1e6, 1e6), min_size=1, max_size=30), st.integers(0, 2))
def test_resample_onto_own_time_is_identity(values, m):
    t = np.cumsum(np.full(len(values), 0.01))
    log = FlightLog.from_arrays(t, {"u": values})
    method = ("linear", "nearest", "previous")[m]
    assert log.resample(t, method=method) == log


# ---------------------------------------------------------------- pandas
def test_pandas_round_trip_and_from_pandas_column_t():
    import pandas as pd

    log = FlightLog.from_arrays(np.linspace(0, 1, 5), {"q": np.arange(5.0), "lift": np.ones(5)},
                                units={"lift": "N"}, frames={"lift": "body"}, meta={"a": 1})
    df = log.to_pandas()
    assert df.index.name == "t" and list(df.columns) == ["q", "lift"]
    assert FlightLog.from_pandas(df) == log
    df2 = pd.DataFrame({"t": [0.0, 1.0], "q": [0.0, 1.0]})
    assert FlightLog.from_pandas(df2, units={"q": "deg/s"})["q"][1] == pytest.approx(math.pi / 180)
    with pytest.raises(LogError, match="no time"):
        FlightLog.from_pandas(pd.DataFrame({"q": [1.0]}))


def test_data_package_exports_lazily():
    import ornithopter as orn
    from ornithopter.data.io import read_log, validate_log

    assert orn.read_log is read_log and orn.data.read_log is read_log
    assert orn.data.validate_log is validate_log and orn.data.FlightLog is FlightLog
    with pytest.raises(AttributeError):
        orn.data.no_such_function  # noqa: B018
    code = "import ornithopter.data, sys; print('pandas' in sys.modules, 'h5py' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


def test_import_log_is_light():
    code = ("import ornithopter.log, sys; "
            "print(any(m in sys.modules for m in ('pandas', 'pyarrow', 'h5py', 'matplotlib')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
