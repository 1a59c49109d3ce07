"""PX4 ULog: a tiny .ulg written here with a minimal writer of the published format
(PX4 developer guide, "ULog File Format": 16-byte header, then messages
``uint16 msg_size, uint8 msg_type, payload``: 'B' flag bits, 'I' info, 'F' formats,
'A' subscriptions, 'D' data), read through pyulog and our reader."""

from __future__ import annotations

import struct

import numpy as np
import pytest

import ornithopter as orn
from ornithopter.data.io.ulog import read_ulog
from ornithopter.rotations import euler_to_quat, quat_angle

_FORMATS = {
    "vehicle_attitude": [("uint64_t", "timestamp", 1), ("float", "q", 4)],
    "sensor_combined": [("uint64_t", "timestamp", 1), ("float", "gyro_rad", 3),
                        ("float", "accelerometer_m_s2", 3)],
    "vehicle_local_position": [("uint64_t", "timestamp", 1)]
    + [("float", k, 1) for k in ("x", "y", "z", "vx", "vy", "vz")],
    "vehicle_magnetometer": [("uint64_t", "timestamp", 1), ("float", "magnetometer_ga", 3)],
    "actuator_outputs": [("uint64_t", "timestamp", 1), ("uint32_t", "noutputs", 1),
                         ("float", "output", 16)],
}
_PACK = {"uint64_t": "Q", "uint32_t": "I", "float": "f"}


def _msg(kind: str, payload: bytes) -> bytes:
    return struct.pack("<HB", len(payload), ord(kind)) + payload


def write_ulog(path, start_us: int, streams: dict[str, list[tuple]]) -> None:
    """Minimal ULog v1 writer: ``streams[topic]`` is a list of flat field tuples."""
    out = bytearray(b"ULog\x01\x12\x35" + bytes([1]) + struct.pack("<Q", start_us))
    out += _msg("B", bytes(8) + bytes(8) + struct.pack("<3Q", 0, 0, 0))
    key = b"char[9] sys_name"
    out += _msg("I", bytes([len(key)]) + key + b"test_rig1")
    for name, fields in _FORMATS.items():
        text = name + ":" + "".join(
            f"{ty}[{n}] {fname};" if n > 1 else f"{ty} {fname};" for ty, fname, n in fields)
        out += _msg("F", text.encode())
    for msg_id, name in enumerate(_FORMATS):
        out += _msg("A", struct.pack("<BH", 0, msg_id) + name.encode())
    # data messages in time order across topics, as a logger writes them
    events = []
    for msg_id, name in enumerate(_FORMATS):
        fmt = "<" + "".join(_PACK[ty] * n for ty, _, n in _FORMATS[name])
        for values in streams.get(name, []):
            events.append((values[0], msg_id, struct.pack(fmt, *values)))
    for _, msg_id, data in sorted(events, key=lambda e: (e[0], e[1])):
        out += _msg("D", struct.pack("<H", msg_id) + data)
    path.write_bytes(bytes(out))


def _flight(tmp_path):
    rng = np.random.default_rng(7)
    t_att = 1_000_000 + np.arange(0, 20) * 20_000  # 50 Hz
    t_imu = 1_000_000 + np.arange(0, 80) * 5_000  # 200 Hz
    t_pos = 1_000_000 + np.arange(0, 8) * 50_000  # 20 Hz
    eul = np.column_stack([rng.uniform(-1, 1, 20), rng.uniform(-1, 1, 20),
                           rng.uniform(-3, 3, 20)])
    q = euler_to_quat(eul).astype(np.float32)
    gyro = rng.normal(size=(80, 3)).astype(np.float32)
    acc = (rng.normal(size=(80, 3)) + np.array([0.0, 0.0, -9.8])).astype(np.float32)
    pos = rng.normal(size=(8, 6)).astype(np.float32)
    mag = (rng.normal(size=(8, 3)) * 0.3).astype(np.float32)
    pwm = np.full((8, 16), 0.0, np.float32)
    pwm[:, 0] = np.linspace(1000, 2000, 8)
    streams = {
        "vehicle_attitude": [(int(ti), *qi) for ti, qi in zip(t_att, q.tolist())],
        "sensor_combined": [(int(ti), *g, *a) for ti, g, a in
                            zip(t_imu, gyro.tolist(), acc.tolist())],
        "vehicle_local_position": [(int(ti), *p) for ti, p in zip(t_pos, pos.tolist())],
        "vehicle_magnetometer": [(int(ti), *m) for ti, m in zip(t_pos, mag.tolist())],
        "actuator_outputs": [(int(ti), 4, *o) for ti, o in zip(t_pos, pwm.tolist())],
    }
    path = tmp_path / "flight.ulg"
    write_ulog(path, 999_000, streams)
    return path, dict(t_att=t_att, t_imu=t_imu, t_pos=t_pos, q=q, gyro=gyro, acc=acc, pos=pos,
                      mag=mag, pwm=pwm)


def test_pyulog_reads_our_minimal_file(tmp_path):
    from pyulog import ULog

    path, truth = _flight(tmp_path)
    ulog = ULog(str(path))
    att = ulog.get_dataset("vehicle_attitude")
    assert np.array_equal(att.data["timestamp"], truth["t_att"])
    assert np.array_equal(att.data["q[2]"], truth["q"][:, 2])
    assert ulog.msg_info_dict["sys_name"] == "test_rig1"


def test_read_ulg_maps_px4_topics(tmp_path):
    path, tr = _flight(tmp_path)
    log = orn.read_log(path)
    t_all = np.union1d(np.union1d(tr["t_att"], tr["t_imu"]), tr["t_pos"]) * 1e-6
    assert np.allclose(log.t, t_all, rtol=0, atol=1e-12)
    # multi-rate: each channel sampled at its own topic's instants, NaN elsewhere
    at_att = np.isin(np.round(log.t * 1e6), tr["t_att"])
    assert np.array_equal(np.isfinite(log["q0"]), at_att)
    q = np.column_stack([log[f"q{k}"] for k in range(4)])[at_att]
    q_true = tr["q"].astype(float)
    q_true /= np.linalg.norm(q_true, axis=1, keepdims=True)
    assert quat_angle(q, q_true).max() < 1e-6  # float32 data
    at_imu = np.isin(np.round(log.t * 1e6), tr["t_imu"])
    assert np.array_equal(log["gyro_y"][at_imu], tr["gyro"][:, 1].astype(float))
    assert np.array_equal(log["acc_z"][at_imu], tr["acc"][:, 2].astype(float))
    at_pos = np.isin(np.round(log.t * 1e6), tr["t_pos"])
    assert np.array_equal(log["vd"][at_pos], tr["pos"][:, 5].astype(float))
    assert np.allclose(log["mag_x"][at_pos], tr["mag"][:, 0] * 1e-4, rtol=1e-15)  # gauss -> T
    assert np.allclose(log["actuator_out_0"][at_pos], np.linspace(0, 1, 8))
    assert np.isfinite(log["psi"][at_att]).all()
    assert log.meta["ulog_sys_name"] == "test_rig1"
    assert log.meta["ulog_start_timestamp_us"] == 999_000
    assert "vectors.rates" in log.meta["column_map_skipped"]  # no vehicle_angular_velocity
    # channels on their own time bases come together on request
    r = log.resample(rate=50.0)
    assert np.isfinite(r["gyro_x"][1:-1]).all() and np.isfinite(r["q0"][:-3]).all()


def test_read_ulg_raw_topics_with_a_column_map(tmp_path):
    path, tr = _flight(tmp_path)
    raw = read_ulog(path, topics=["sensor_combined"])
    assert set(raw.columns) >= {"timestamp", "sensor_combined.gyro_rad[0]"}
    spec = {"time": {"column": "timestamp", "unit": "us", "zero": True},
            "channels": {"u": {"column": "vehicle_local_position.vx", "unit": "m/s"}}}
    log = orn.read_log(path, columns=spec)
    # only the topic the map uses is read: its 8 samples at 20 Hz, not the 80-row union
    assert log.t[0] == 0.0 and len(log) == 8
    assert np.array_equal(log["u"], tr["pos"][:, 3].astype(float))


def test_px4_topics_match_the_shipped_map():
    from ornithopter.data.io.columns import load_column_map
    from ornithopter.data.io.ulog import PX4_TOPICS, topics_of

    assert set(topics_of(load_column_map("px4").source_columns())) == set(PX4_TOPICS)
    assert topics_of(["sensor_accel_1.x", "timestamp"]) == ["sensor_accel_1", "sensor_accel"]


def test_truncated_ulg(tmp_path):
    path, _ = _flight(tmp_path)
    data = path.read_bytes()
    cut = tmp_path / "cut.ulg"
    cut.write_bytes(data[:10])
    with pytest.raises(orn.errors.LogError, match=r"cut\.ulg"):
        orn.read_log(cut)
    # a log cut in its data section (power loss) still gives the data before the cut
    cut.write_bytes(data[: len(data) * 2 // 3])
    log = orn.read_log(cut)
    assert 0 < len(log) < len(orn.read_log(path))
