"""Column maps: foreign names, units, signs and axis conventions converted on read.

The expected values are worked out by hand in each test (frame changes written as
explicit matrices or closed-form angle relations), independently of the map code.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import ornithopter as orn
from ornithopter.data.io._raw import RawTable
from ornithopter.data.io.columns import (
    axes_matrix,
    column_map_path,
    load_column_map,
    shipped_column_maps,
)
from ornithopter.errors import LogError
from ornithopter.rotations import dcm_to_quat, euler_to_quat, quat_angle, quat_to_dcm

G0 = 9.80665
SEED = 20260314


def _truth(rng, n=40):
    t = 12.0 + np.arange(n) * 0.01
    eul = np.column_stack([rng.uniform(-1.2, 1.2, n), rng.uniform(-1.2, 1.2, n),
                           rng.uniform(-3.1, 3.1, n)])
    return t, eul, rng.normal(size=(n, 3)), rng.normal(size=(n, 3))


def _csv(path, columns: dict[str, np.ndarray]):
    names = list(columns)
    rows = np.column_stack([columns[k] for k in names])
    with open(path, "w") as fh:
        fh.write(",".join(names) + "\n")
        for row in rows.tolist():
            fh.write(",".join(repr(x) for x in row) + "\n")
    return path


def test_axes_matrix_by_hand():
    assert np.array_equal(axes_matrix("FLU", kind="body"), np.diag([1.0, -1.0, -1.0]))
    assert np.array_equal(axes_matrix("FRD", kind="body"), np.eye(3))
    # ENU -> NED: north = y_enu, east = x_enu, down = -z_enu
    assert np.array_equal(axes_matrix("ENU", kind="world"),
                          np.array([[0.0, 1, 0], [1, 0, 0], [0, 0, -1]]))
    with pytest.raises(LogError, match="left-handed"):
        axes_matrix("FRU", kind="body")
    with pytest.raises(LogError, match="names an axis twice"):
        axes_matrix("FBU", kind="body")
    with pytest.raises(LogError, match="three of the letters"):
        axes_matrix("NED", kind="body")


def test_crazyflie_log(tmp_path):
    rng = np.random.default_rng(SEED)
    t, eul, rates, acc = _truth(rng)
    phi, theta, psi = eul.T
    n = t.size
    x_ned = rng.normal(size=(n, 3))
    mag = rng.normal(size=(n, 3)) * 3e-5
    thr = rng.uniform(0, 1, n)
    # the Crazyflie's view: FLU body = diag(1,-1,-1) FRD, NWU world = diag(1,-1,-1) NED;
    # conjugating by the half turn about x gives C_cf = Rz(-psi) Ry(-theta) Rx(phi), and
    # the firmware logs pitch with the opposite sign, so logged pitch = +theta.
    cols = {
        "timestamp": np.round(t * 1000.0),
        "gyro.x": np.degrees(rates[:, 0]), "gyro.y": -np.degrees(rates[:, 1]),
        "gyro.z": -np.degrees(rates[:, 2]),
        "acc.x": acc[:, 0] / G0, "acc.y": -acc[:, 1] / G0, "acc.z": -acc[:, 2] / G0,
        "mag.x": mag[:, 0] / 1e-4, "mag.y": -mag[:, 1] / 1e-4, "mag.z": -mag[:, 2] / 1e-4,
        "stateEstimate.x": x_ned[:, 0], "stateEstimate.y": -x_ned[:, 1],
        "stateEstimate.z": -x_ned[:, 2],
        "stateEstimate.roll": np.degrees(phi), "stateEstimate.pitch": np.degrees(theta),
        "stateEstimate.yaw": -np.degrees(psi),
        "motor.m1": thr * 65535.0,
    }
    log = orn.read_log(_csv(tmp_path / "cf.csv", cols), columns="crazyflie.toml")
    assert np.allclose(log.t, np.round(t * 1000.0) / 1000.0, atol=0, rtol=1e-15)
    assert np.allclose(np.column_stack([log["gyro_x"], log["gyro_y"], log["gyro_z"]]), rates,
                       atol=1e-14)
    assert np.allclose(np.column_stack([log["acc_x"], log["acc_y"], log["acc_z"]]), acc,
                       atol=1e-14)
    assert np.allclose(np.column_stack([log["mag_x"], log["mag_y"], log["mag_z"]]), mag,
                       atol=1e-19)
    assert np.allclose(np.column_stack([log["x"], log["y"], log["z"]]), x_ned, atol=1e-15)
    assert np.allclose(log["phi"], phi, atol=1e-12)
    assert np.allclose(log["theta"], theta, atol=1e-12)
    d_psi = np.angle(np.exp(1j * (log["psi"] - psi)))
    assert np.abs(d_psi).max() < 1e-12
    q = np.column_stack([log[f"q{k}"] for k in range(4)])
    assert quat_angle(q, euler_to_quat(eul)).max() < 1e-12
    assert np.allclose(log["throttle"], thr, atol=1e-15)
    assert log.units["gyro_x"] == "rad/s" and log.frames["acc_x"] == "imu"
    assert set(log.meta["column_map_skipped"]) == {"vectors.velocity", "channels.battery_voltage"}


def test_crazyflie_at_rest_reads_minus_g():
    raw = RawTable("rest.csv", {"timestamp": [0.0, 10.0], "acc.x": [0.0, 0.0],
                                "acc.y": [0.0, 0.0], "acc.z": [1.0, 1.0]})
    log = load_column_map("crazyflie").apply(raw)
    assert list(log["acc_z"]) == [-G0, -G0]  # DESIGN.md: at rest, level, acc_z = -9.81


def test_quaternion_in_other_frames_and_orders():
    rng = np.random.default_rng(SEED)
    t, eul, _, _ = _truth(rng)
    q_nb = euler_to_quat(eul)
    # NWU/FLU: conjugation by the half turn about x: (q0, q1, -q2, -q3)
    q_cf = q_nb * np.array([1.0, 1.0, -1.0, -1.0])
    raw = RawTable("q.csv", {"t": t, "qw": q_cf[:, 0], "qx": q_cf[:, 1], "qy": q_cf[:, 2],
                             "qz": q_cf[:, 3]})
    spec = {"time": {"column": "t"},
            "attitude": {"world": "NWU", "body": "FLU",
                         "quaternion": {"columns": ["qw", "qx", "qy", "qz"]}}}
    log = load_column_map(spec).apply(raw)
    q = np.column_stack([log[f"q{k}"] for k in range(4)])
    assert quat_angle(q, q_nb).max() < 1e-12
    assert np.allclose(log["theta"], eul[:, 1], atol=1e-12)
    # scalar-last, world-to-body (conjugate) quaternion in our own frames
    conj = q_nb * np.array([1.0, -1.0, -1.0, -1.0])
    raw = RawTable("q2.csv", {"t": t, "a": conj[:, 1], "b": conj[:, 2], "c": conj[:, 3],
                              "d": conj[:, 0]})
    spec = {"time": {"column": "t"},
            "attitude": {"outputs": ["quaternion"],
                         "quaternion": {"columns": ["a", "b", "c", "d"], "order": "xyzw",
                                        "rotates": "world_to_body"}}}
    log = load_column_map(spec).apply(raw)
    assert "phi" not in log
    q = np.column_stack([log[f"q{k}"] for k in range(4)])
    assert quat_angle(q, q_nb).max() < 1e-12


def test_mocap_yup_map(tmp_path):
    rng = np.random.default_rng(SEED)
    t, eul, _, _ = _truth(rng)
    q_nb = euler_to_quat(eul)
    pos = rng.normal(size=(t.size, 3))
    # room axes: x west, y up, z north; body at rest: x left, y up, z forward.
    # A = the source axes in our axes (columns), the same matrix for world and body here
    A = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    q_src = dcm_to_quat(A.T @ quat_to_dcm(q_nb) @ A)
    cols = {"time": t + 100.0, "x": -pos[:, 1], "y": -pos[:, 2], "z": pos[:, 0],
            "qx": q_src[:, 1], "qy": q_src[:, 2], "qz": q_src[:, 3], "qw": q_src[:, 0]}
    log = orn.read_log(_csv(tmp_path / "mocap.csv", cols), columns="mocap_yup.toml")
    assert log.t[0] == 0.0  # zero = true
    assert np.allclose(np.column_stack([log["x"], log["y"], log["z"]]), pos, atol=1e-15)
    q = np.column_stack([log[f"q{k}"] for k in range(4)])
    assert quat_angle(q, q_nb).max() < 1e-12
    # a rigid body at its rest pose (identity in the room) is level, nose north
    raw = RawTable("rest", {"time": [0.0], "x": [0.0], "y": [0.0], "z": [0.0], "qx": [0.0],
                            "qy": [0.0], "qz": [0.0], "qw": [1.0]})
    rest = load_column_map("mocap_yup").apply(raw)
    assert np.allclose([rest["q0"][0], rest["phi"][0], rest["theta"][0], rest["psi"][0]],
                       [1.0, 0.0, 0.0, 0.0], atol=1e-15)


def test_enu_flu_euler_closed_form():
    # REP-103 style ENU/FLU yaw-pitch-roll: phi = roll, theta = -pitch, psi = pi/2 - yaw
    n = 30
    rng = np.random.default_rng(SEED)
    yaw, pitch, roll = (rng.uniform(-3, 3, n), rng.uniform(-1.2, 1.2, n),
                        rng.uniform(-3, 3, n))
    raw = RawTable("enu", {"t": np.arange(n) * 1.0, "Y": np.degrees(yaw),
                           "P": np.degrees(pitch), "R": np.degrees(roll)})
    spec = {"time": {"column": "t"},
            "attitude": {"world": "ENU", "body": "FLU", "outputs": ["euler"],
                         "euler": {"columns": ["Y", "P", "R"], "sequence": "ZYX",
                                   "unit": "deg"}}}
    log = load_column_map(spec).apply(raw)

    def wrap(a):
        return np.angle(np.exp(1j * a))

    assert np.abs(wrap(log["phi"] - roll)).max() < 1e-12
    assert np.abs(log["theta"] + pitch).max() < 1e-12
    assert np.abs(wrap(log["psi"] - (np.pi / 2 - yaw))).max() < 1e-12


def test_extrinsic_xyz_equals_intrinsic_zyx():
    # rotating about fixed x, y, z by (phi, theta, psi) = Rz Ry Rx = our 3-2-1 attitude
    rng = np.random.default_rng(SEED)
    t, eul, _, _ = _truth(rng)
    raw = RawTable("e", {"t": t, "r": eul[:, 0], "p": eul[:, 1], "y": eul[:, 2]})
    spec = {"time": {"column": "t"},
            "attitude": {"euler": {"columns": ["r", "p", "y"], "sequence": "xyz"}}}
    log = load_column_map(spec).apply(raw)
    assert np.allclose(np.column_stack([log["phi"], log["theta"], log["psi"]]), eul,
                       atol=1e-12)


def test_vectors_scalars_scale_offset_sign():
    n = 5
    rng = np.random.default_rng(SEED)
    vel_enu = rng.normal(size=(n, 3))
    raw = RawTable("v", {"ts": np.arange(n) * 2000.0, "ve": vel_enu[:, 0], "vn": vel_enu[:, 1],
                         "vu": vel_enu[:, 2], "pwm": np.linspace(1000, 2000, n),
                         "tail": np.linspace(-10, 10, n), "volt_mv": np.full(n, 3700.0)})
    spec = {
        "time": {"column": "ts", "unit": "us"},
        "vectors": {"vel": {"channels": ["vn", "ve", "vd"], "columns": ["ve", "vn", "vu"],
                            "unit": "m/s", "frame": "ENU"}},
        "channels": {"throttle": {"column": "pwm", "unit": "PWM-us"},
                     "elevator": {"column": "tail", "unit": "deg", "sign": -1, "scale": 0.5,
                                  "offset": 1.0},
                     "vbat": {"column": "volt_mv", "unit": "mV", "frame": ""}},
    }
    log = load_column_map(spec).apply(raw)
    assert np.allclose(log.t, np.arange(n) * 2e-3)
    assert np.allclose(np.column_stack([log["vn"], log["ve"], log["vd"]]),
                       np.column_stack([vel_enu[:, 1], vel_enu[:, 0], -vel_enu[:, 2]]))
    assert np.allclose(log["throttle"], np.linspace(0, 1, n))
    assert np.allclose(log["elevator"], np.radians(-0.5 * np.linspace(-10, 10, n) + 1.0))
    assert log["vbat"][0] == pytest.approx(3.7) and log.units["vbat"] == "V"


@pytest.mark.parametrize(
    ("spec", "match"),
    [
        ({"time": {"column": "t", "unti": "s"}}, r"unknown key 'time\.unti'.*did you mean unit"),
        ({"channels": {}}, r"\[time\] is required"),
        ({"time": {"column": "t", "unit": "m"}}, r"'time\.unit'.*not a time unit"),
        ({"time": {"column": "t"}, "channels": {"q": {"column": "a", "unit": "furlong"}}},
         r"'channels\.q\.unit'.*unknown unit"),
        ({"time": {"column": "t"}, "channels": {"q": {"column": "a", "unit": "m"}}},
         r"'channels\.q\.unit'.*does not convert to 'rad/s'"),
        ({"time": {"column": "t"},
          "vectors": {"g": {"channels": ["gyro_x", "gyro_y", "gyro_z"],
                            "columns": ["a", "b", "c"], "frame": "FLX"}}},
         r"'vectors\.g\.frame'.*three of the letters"),
        ({"time": {"column": "t"},
          "vectors": {"g": {"channels": ["gyro_x", "gyro_y"], "columns": ["a", "b"],
                            "frame": "FLU"}}},
         r"'vectors\.g\.channels'.*list of 3"),
        ({"time": {"column": "t"}, "channels": {"q": {"column": "a"}},
          "vectors": {"g": {"channels": ["p", "q", "r"], "columns": ["a", "b", "c"],
                            "frame": "FLU"}}},
         r"channel 'q' is mapped twice"),
        ({"time": {"column": "t"},
          "attitude": {"euler": {"columns": ["a", "b", "c"], "sequence": "ZZX"}}},
         r"'attitude\.euler\.sequence'"),
        ({"time": {"column": "t"}, "attitude": {}}, r"exactly one of 'quaternion' or 'euler'"),
        ({"time": {"column": "t"}, "channels": {"q": {"column": "a", "scale": "2"}}},
         r"'channels\.q\.scale': must be a finite number"),
        ({"time": {"column": "t"}, "map": {"missing": "ignore"}},
         r"'map\.missing': must be one of error, skip"),
    ],
)
def test_map_validation_names_map_and_key(spec, match):
    with pytest.raises(LogError, match=match):
        load_column_map(spec)


def test_map_files_and_missing_columns(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[time\ncolumn = 't'\n")
    with pytest.raises(LogError, match=r"bad\.toml: column map is not valid TOML"):
        load_column_map(bad)
    unknown = tmp_path / "u.toml"
    unknown.write_text("[time]\ncolumn = 't'\n[channels.q]\ncolum = 'x'\n")
    with pytest.raises(LogError, match=r"u\.toml: unknown key 'channels\.q\.colum'"):
        load_column_map(unknown)
    with pytest.raises(LogError, match=r"no shipped column map 'nope'.*crazyflie\.toml"):
        load_column_map("nope")
    good = tmp_path / "g.toml"
    good.write_text("[time]\ncolumn = 'time'\n[channels.q]\ncolumn = 'gyro.y'\nunit = 'deg/s'\n")
    raw = RawTable("f.csv", {"time": [0.0, 1.0], "gyro_y": [1.0, 2.0]})
    with pytest.raises(LogError, match=r"f\.csv: column map .*channels\.q: column\(s\) "
                                       r"'gyro\.y' not in the file; .*close columns: gyro_y"):
        load_column_map(good).apply(raw)
    keep = load_column_map({"time": {"column": "time"}, "map": {"keep_unmapped": True}})
    assert list(keep.apply(RawTable("k", {"time": [0.0], "u": [1.0], "odd.name": [2.0]}))
                .channels) == ["u"]


def test_shipped_maps_load():
    names = shipped_column_maps()
    assert {"crazyflie.toml", "mocap_yup.toml", "px4.toml"} <= set(names)
    for name in names:
        cmap = load_column_map(column_map_path(name))
        assert cmap.name and cmap.time.column
    assert math.isclose(load_column_map("crazyflie").scalars[0].scale, 1 / 65535)


# ---------------------------------------------------------------- fuzzing map specs
_leaf = (st.none() | st.booleans() | st.integers(-3, 3) | st.floats(allow_nan=True)
         | st.sampled_from(["t", "deg", "FLU", "NED", "ZYX", "wxyz", "q", "gyro_x", "a", ""]))
_keys = st.sampled_from(["map", "time", "channels", "vectors", "attitude", "column", "columns",
                         "unit", "frame", "channels", "quaternion", "euler", "sequence", "q",
                         "world", "body", "outputs", "missing", "scale", "signs", "x"])
_spec = st.recursive(_leaf, lambda kids: st.lists(kids, max_size=4)
                     | st.dictionaries(_keys, kids, max_size=5), max_leaves=25)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(spec=st.dictionaries(_keys, _spec, max_size=5), valid_time=st.booleans(),
       section=st.sampled_from(["channels", "vectors", "attitude"]),
       body=st.dictionaries(_keys, _spec, max_size=4))
def test_random_map_specs_raise_only_log_error(spec, valid_time, section, body):
    if valid_time:  # get past the time table to the channel, vector and attitude checks
        spec = {**spec, "time": {"column": "t"}, section: body}
    try:
        cmap = load_column_map(spec)
    except LogError:
        return
    raw = RawTable("r", {"t": [0.0, 1.0], "a": [1.0, 2.0], "q": [0.5, 0.5]})
    try:
        cmap.apply(raw)
    except LogError:
        pass
