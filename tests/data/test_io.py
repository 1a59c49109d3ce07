"""Log readers and writers: exact round trips, CSV details, validation, atomic writes."""

from __future__ import annotations

import math
import os
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import ornithopter as orn
from ornithopter.data.io import read_table
from ornithopter.data.io._raw import atomic_write
from ornithopter.errors import LogError, LogWarning
from ornithopter.log import CHANNELS, FRAMES, UNITS, FlightLog

EXTS = ("csv", "parquet", "h5", "mat")


# ---------------------------------------------------------------- strategies
_names = st.from_regex(r"[A-Za-z][A-Za-z0-9_]{0,62}", fullmatch=True).filter(
    lambda s: s not in CHANNELS
)
_values = st.floats(allow_nan=True, allow_infinity=False, width=64)
_json_scalar = (
    st.none()
    | st.booleans()
    | st.integers(-(2**53), 2**53)
    | st.floats(allow_nan=False, allow_infinity=False)
    | st.text(max_size=20)
)
_meta = st.dictionaries(
    st.text(min_size=1, max_size=10),
    _json_scalar | st.lists(_json_scalar, max_size=4),
    max_size=4,
)


@st.composite
def flight_logs(draw):
    n = draw(st.integers(1, 30))
    t0 = draw(st.floats(-1e3, 1e3))
    steps = draw(st.lists(st.floats(1e-3, 10.0), min_size=n, max_size=n))
    t = t0 + np.cumsum(steps)
    std = draw(st.lists(st.sampled_from(["u", "acc_z", "mag_x", "throttle", "flap_freq", "q"]),
                        unique=True, max_size=3))
    extra = draw(st.lists(_names, unique=True, max_size=4))
    channels, units, frames = {}, {}, {}
    for name in std + extra:
        channels[name] = np.array(draw(st.lists(_values, min_size=n, max_size=n)))
    for name in extra:
        units[name] = draw(st.sampled_from(sorted(u for u in UNITS if UNITS[u].is_si)))
        frames[name] = draw(st.sampled_from(FRAMES))
    return FlightLog.from_arrays(t, channels, units=units, frames=frames, meta=draw(_meta))


@pytest.mark.parametrize("ext", EXTS)
@settings(max_examples=25, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(log=flight_logs())
def test_round_trip_is_exact(ext, log):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / f"log.{ext}"
        orn.write_log(log, path)
        back = orn.read_log(path, validate=False)
        assert back == log  # bit-exact data (NaN = NaN), units, frames, meta, order
        assert os.listdir(d) == [f"log.{ext}"]  # no temp files left behind


def _demo_log():
    t = np.arange(200) * 0.005
    phase = 2 * np.pi * 4.0 * t
    ch = {
        "q": 5.62 * np.sin(phase),
        "acc_z": -9.80665 + 46.1 * np.cos(phase),
        "theta": 0.1 * np.sin(phase),
        "wing_angle": 0.6 * np.cos(phase),
        "mag_x": np.where(np.arange(200) % 4 == 0, 2.1e-5, np.nan),  # multi-rate channel
        "lift": np.ones(200),
    }
    return FlightLog.from_arrays(t, ch, units={"lift": "N"}, frames={"lift": "body"},
                                 meta={"vehicle": "slowhawk2", "seed": 0})


@pytest.mark.parametrize("ext", EXTS)
def test_round_trip_validated_demo_log(tmp_path, ext):
    log = _demo_log()
    path = orn.write_log(log, tmp_path / f"f.{ext}")
    before = (path.read_bytes(), path.stat().st_mtime_ns)
    back = orn.read_log(path, required=["q", "acc_z"])
    assert back == log
    assert (path.read_bytes(), path.stat().st_mtime_ns) == before  # reading never writes


def test_write_replaces_atomically_and_keeps_old_file_on_failure(tmp_path):
    dest = tmp_path / "f.csv"
    dest.write_text("old")

    def failing(tmp):
        Path(tmp).write_text("partial")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        atomic_write(dest, failing)
    assert dest.read_text() == "old" and os.listdir(tmp_path) == ["f.csv"]
    orn.write_log(_demo_log(), dest)
    assert orn.read_log(dest) == _demo_log() and os.listdir(tmp_path) == ["f.csv"]
    with pytest.raises(LogError, match="cannot write ulog"):
        orn.write_log(_demo_log(), tmp_path / "f.ulg")
    with pytest.raises(LogError, match="unknown log format"):
        orn.write_log(_demo_log(), tmp_path / "f.xyz")
    with pytest.raises(LogError, match="does not exist"):
        orn.write_log(_demo_log(), tmp_path / "nodir" / "f.csv")


# ---------------------------------------------------------------- CSV details
def _write(tmp_path, text, name="f.csv"):
    p = tmp_path / name
    p.write_bytes(text.encode() if isinstance(text, str) else text)
    return p


def test_csv_header_units_are_converted(tmp_path):
    p = _write(tmp_path, "t [ms],q [deg/s],acc_z [g],mag_x [uT]\n0,180,-1,20\n10,90,-1,21\n")
    log = orn.read_log(p)
    assert np.allclose(log.t, [0.0, 0.01])
    assert log["q"][0] == pytest.approx(math.pi) and log["acc_z"][0] == -9.80665
    assert log["mag_x"][1] == pytest.approx(21e-6)
    assert dict(log.units) == {"t": "s", "q": "rad/s", "acc_z": "m/s^2", "mag_x": "T"}


def test_csv_without_units_assumes_si_only_for_standard_channels(tmp_path):
    log = orn.read_log(_write(tmp_path, "t;q;u\n0;1;2\n1;3;4\n"))  # ';' delimiter
    assert list(log["u"]) == [2.0, 4.0]
    with pytest.raises(LogError, match=r"f\.csv: channel 'lift': no unit"):
        orn.read_log(_write(tmp_path, "t,lift\n0,1\n"))
    with pytest.raises(LogError, match=r"no time column 't'"):
        orn.read_log(_write(tmp_path, "time_us,q\n0,1\n"))
    with pytest.raises(LogError, match=r"column 'gyro\.x'.*column map"):
        orn.read_log(_write(tmp_path, "t,gyro.x [rad/s]\n0,1\n"))


def test_csv_truncated_last_line_is_dropped_with_warning(tmp_path):
    p = _write(tmp_path, "t [s],q [rad/s],u [m/s]\n0,1,2\n0.1,1.5,2.5\n0.2,1.")
    with pytest.warns(LogWarning, match=r"line 4: truncated last line dropped"):
        log = orn.read_log(p)
    assert len(log) == 2 and log["u"][1] == 2.5
    # zero-filled tail of an SD-card block after the cut
    p = _write(tmp_path, b"t,q\n0,1\n1,2\n2," + b"\x00" * 512)
    with pytest.warns(LogWarning):
        assert len(orn.read_log(p)) == 2
    # a complete last line without a final newline is kept, silently
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert len(orn.read_log(_write(tmp_path, "t,q\n0,1\n1,2"))) == 2


def test_csv_bad_middle_line_is_an_error_naming_line_and_column(tmp_path):
    p = _write(tmp_path, "t,q\n0,1\n1,abc\n2,3\n")
    with pytest.raises(LogError, match=r"f\.csv, line 3, column 2: not a number: 'abc'"):
        orn.read_log(p)
    p = _write(tmp_path, "t,q\n0,1\n1\n2,3\n")
    with pytest.raises(LogError, match=r"line 3: 1 fields, the header has 2"):
        orn.read_log(p)


def test_tsv_with_empty_last_field(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        log = orn.read_log(_write(tmp_path, "t\tq\tu\n0\t1\t2\n1\t3\t\n", "f.tsv"))
    assert len(log) == 2 and np.isnan(log["u"][1])


def test_csv_quoted_fields(tmp_path):
    log = orn.read_log(_write(tmp_path, '"t [s]","q [rad/s]"\n"0","1.5"\n"1",""\n'))
    assert log["q"][0] == 1.5 and np.isnan(log["q"][1])


def test_csv_crlf_bom_and_comments(tmp_path):
    p = _write(tmp_path, b"\xef\xbb\xbf# a tool\r\nt [s],q [deg/s]\r\n0,90\r\n1,180\r\n")
    log = orn.read_log(p)
    assert list(log.t) == [0.0, 1.0] and log["q"][1] == pytest.approx(math.pi)
    with pytest.raises(LogError, match=r"line 2: not UTF-8"):
        orn.read_log(_write(tmp_path, b"# ok\n\xff\xfe,q\n0,1\n"))


def test_csv_empty_fields_are_nan_multirate(tmp_path):
    log = orn.read_log(_write(tmp_path, "t,q,u\n0,1,\n1,,5\n2,3,\n"))
    assert np.isnan(log["q"][1]) and np.isnan(log["u"][0])
    assert np.allclose(log.resample([0.5, 1.5])["q"], [1.5, 2.5])


# ---------------------------------------------------------------- validation
@pytest.mark.parametrize(
    ("body", "match"),
    [
        ("t,q\n0,1\n0,2\n", r"f\.csv: channel 't': duplicated time at sample 1"),
        ("t,q\n0,1\n1,2\n0.5,3\n", r"f\.csv: channel 't': non-monotonic"),
        ("t,q\n0,1\n,2\n", r"f\.csv: channel 't': NaN time at sample 1"),
        ("t,q\n0,1\n1,inf\n", r"f\.csv: channel 'q': infinite value at sample 1"),
        ("t,q,u\n0,1,\n1,2,\n", r"f\.csv: channel 'u' is entirely NaN"),
        ("t,q [furlong/s]\n0,1\n", r"f\.csv: channel 'q': unknown unit 'furlong/s'"),
        ("t,theta\n0,10\n1,45\n", r"f\.csv: channel 'theta'.*looks like degrees"),
        ("t,q [rad/s]\n0,10\n1,322\n", r"f\.csv: channel 'q'.*looks like deg/s"),
        ("t,q0,q1,q2,q3\n0,1,0,0,0\n1,0.9,0,0,0\n", r"f\.csv: channels q0\.\.q3: not a unit"),
    ],
)
def test_validation_errors_name_file_and_channel(tmp_path, body, match):
    with pytest.raises(LogError, match=match):
        orn.read_log(_write(tmp_path, body))


def test_degrees_are_fine_when_labelled(tmp_path):
    log = orn.read_log(_write(tmp_path, "t,theta [deg],q [deg/s]\n0,10,300\n1,45,-300\n"))
    assert log["theta"][1] == pytest.approx(math.pi / 4)


def test_required_and_jitter(tmp_path):
    t = np.r_[np.arange(50) * 0.01, 0.49 + 0.013]
    log = FlightLog.from_arrays(t, {"q": np.zeros(51)})
    p = tmp_path / "j.parquet"
    orn.write_log(log, p)
    orn.read_log(p)  # jitter is not checked by default
    orn.read_log(p, max_jitter=0.5)
    with pytest.raises(LogError, match=r"j\.parquet: channel 'q': sample-interval jitter 0\.3"):
        orn.read_log(p, max_jitter=0.1)
    with pytest.raises(LogError, match=r"missing required channel\(s\) acc_z"):
        orn.read_log(p, required=["q", "acc_z"])
    from ornithopter.data.io.validate import sample_jitter

    rep = sample_jitter(log, "q")
    assert rep.median_dt == pytest.approx(0.01) and rep.max_jitter == pytest.approx(0.3)
    assert rep.index == 50


def test_multirate_jitter_is_judged_per_channel():
    # a at 100 Hz, b at 30 Hz on the union time base: each regular on its own clock
    ta, tb = np.arange(100) / 100.0, np.arange(30) / 30.0 + 0.001
    t = np.union1d(ta, tb)
    a = np.where(np.isin(t, ta), 1.0, np.nan)
    b = np.where(np.isin(t, tb), 2.0, np.nan)
    log = FlightLog.from_arrays(t, {"u": a, "v": b})
    orn.data.validate_log(log, max_jitter=1e-6)


# ---------------------------------------------------------------- corrupt files
@pytest.mark.parametrize("ext", EXTS)
def test_truncated_binary_files_raise_log_error(tmp_path, ext):
    p = tmp_path / f"f.{ext}"
    orn.write_log(_demo_log(), p)
    data = p.read_bytes()
    if ext == "csv":
        return  # a truncated CSV is repaired (tested above)
    for cut in (len(data) // 2, 20, 0):
        q = tmp_path / f"cut{cut}.{ext}"
        q.write_bytes(data[:cut])
        with pytest.raises(LogError, match=str(q.name)):
            orn.read_log(q)


@pytest.mark.parametrize("ext", (*EXTS, "ulg"))
def test_garbage_and_missing_files_raise_log_error(tmp_path, ext):
    p = tmp_path / f"g.{ext}"
    p.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(LogError, match=r"g\."):
        orn.read_log(p)
    with pytest.raises(LogError, match="no such file"):
        orn.read_log(tmp_path / f"missing.{ext}")


def test_foreign_hdf5_and_mat_tables(tmp_path):
    import h5py
    import scipy.io

    n = 5
    with h5py.File(tmp_path / "x.h5", "w") as fh:
        fh["time"] = np.arange(n) * 0.1
        g = fh.create_group("imu")
        g["gyro"] = np.arange(3 * n, dtype=float).reshape(n, 3)
        g["gyro"].attrs["unit"] = "deg/s"
        fh["short"] = np.zeros(2)
    with pytest.warns(LogWarning, match="short"):
        raw = read_table(tmp_path / "x.h5")
    assert list(raw.columns) == ["imu/gyro[0]", "imu/gyro[1]", "imu/gyro[2]", "time"]
    assert raw.units["imu/gyro[1]"] == "deg/s" and raw.columns["imu/gyro[2]"][1] == 5.0
    scipy.io.savemat(tmp_path / "y.mat", {"t": np.arange(n) * 0.1,
                                           "imu": {"acc": np.ones((n, 3))}})
    raw = read_table(tmp_path / "y.mat")
    assert set(raw.columns) == {"t", "imu.acc[0]", "imu.acc[1]", "imu.acc[2]"}
