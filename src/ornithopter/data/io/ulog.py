"""PX4 ULog (.ulg) files, read directly with pyulog.

:func:`read_ulog` returns every numeric field of the chosen topics as raw columns named
``topic.field`` (array fields as ``topic.field[k]``; instance k > 0 of a multi-instance
topic as ``topic_k.field``), all on the union of the topics' time stamps, with NaN where a
topic has no sample (a multi-rate log), plus the union time ``timestamp`` [us].
:func:`read_ulog_log` maps the standard topics to our channels with the shipped column
map ``px4.toml``: PX4 already uses FRD body and NED local frames and Hamilton
scalar-first quaternions rotating body (FRD) vectors into NED, so the map mostly renames
and converts units (gauss to tesla, PWM microseconds to a 0..1 fraction).

Topics and fields used (PX4 uORB message definitions, ``msg/*.msg`` of PX4-Autopilot):
``vehicle_attitude.q``, ``vehicle_angular_velocity.xyz``,
``sensor_combined.gyro_rad / accelerometer_m_s2`` (specific force, FRD),
``vehicle_local_position.x y z vx vy vz``, ``vehicle_magnetometer.magnetometer_ga``,
``airspeed_validated.true_airspeed_m_s``, ``actuator_outputs.output``.
"""

from __future__ import annotations

import contextlib
import io
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from ornithopter.data.io._raw import RawTable, existing_source
from ornithopter.errors import LogError
from ornithopter.log import FlightLog

__all__ = ["PX4_TOPICS", "read_ulog", "read_ulog_log", "topics_of"]

#: Topics read by :func:`read_ulog_log` (those the shipped px4.toml map uses).
PX4_TOPICS = (
    "vehicle_attitude",
    "vehicle_angular_velocity",
    "sensor_combined",
    "vehicle_local_position",
    "vehicle_magnetometer",
    "airspeed_validated",
    "actuator_outputs",
)


def topics_of(columns: Iterable[str]) -> list[str]:
    """The ULog topics behind raw column names ``topic.field`` / ``topic_k.field``.

    A name ending in ``_<digits>`` may be instance k of a multi-instance topic, so both it
    and its base name are listed (pyulog's filter ignores names that are not in the file).
    """
    out: dict[str, None] = {}
    for col in columns:
        if "." not in col:
            continue
        topic = col.split(".", 1)[0]
        out[topic] = None
        base, _, k = topic.rpartition("_")
        if base and k.isdigit():
            out[base] = None
    return list(out)


def read_ulog(path: str | Path, *, topics: Iterable[str] | None = None) -> RawTable:
    """Read a ULog file's topics into a :class:`RawTable` (see the module docstring).

    Parameters
    ----------
    path : path-like
        The .ulg file.
    topics : iterable of str, optional
        Topics to read (default: all).

    Returns
    -------
    RawTable
        Columns ``timestamp`` [us] and ``topic.field``; meta holds the ULog start time
        stamp and the string info messages (sys_name, ver_hw, ...).

    Raises
    ------
    LogError
        Missing or corrupt file, or none of the topics present.
    """
    from pyulog import ULog

    src = existing_source(path)
    topic_list = list(topics) if topics is not None else None
    try:
        # pyulog prints diagnostics on damaged files; keep them off our stdout
        with contextlib.redirect_stdout(io.StringIO()):
            ulog = ULog(str(path), message_name_filter_list=topic_list)
    except Exception as exc:  # pyulog raises ULogException, struct.error, ValueError...
        raise LogError(f"{src}: not a readable ULog file ({type(exc).__name__}: {exc})") from exc
    series: list[tuple[str, np.ndarray, dict[str, np.ndarray]]] = []
    for d in ulog.data_list:
        name = d.name if d.multi_id == 0 else f"{d.name}_{d.multi_id}"
        if "timestamp" not in d.data:
            continue
        ts = np.asarray(d.data["timestamp"], dtype=np.float64)
        fields = {}
        for fname, values in d.data.items():
            if fname == "timestamp" or fname.startswith("_padding"):
                continue
            arr = np.asarray(values)
            if arr.dtype.kind not in "biuf":
                continue
            fields[f"{name}.{fname}"] = arr.astype(np.float64)
        series.append((name, ts, fields))
    if not series:
        wanted = f" (wanted {', '.join(topic_list)})" if topic_list else ""
        raise LogError(f"{src}: no data in the ULog file{wanted}")
    t_all = np.unique(np.concatenate([ts for _, ts, _ in series]))
    columns: dict[str, np.ndarray] = {"timestamp": t_all}
    units: dict[str, str | None] = {"timestamp": "us"}
    for _, ts, fields in series:
        # keep the last sample of duplicated time stamps within a topic
        order = np.argsort(ts, kind="stable")
        ts_sorted = ts[order]
        keep = np.r_[ts_sorted[1:] != ts_sorted[:-1], True]
        idx = np.searchsorted(t_all, ts_sorted[keep])
        for cname, values in fields.items():
            col = np.full(t_all.shape, np.nan)
            col[idx] = values[order][keep]
            columns[cname] = col
            units[cname] = None
    meta: dict = {"source_format": "ulog", "ulog_start_timestamp_us": int(ulog.start_timestamp)}
    for key, value in ulog.msg_info_dict.items():
        if isinstance(value, str) and len(value) < 200:
            meta[f"ulog_{key}"] = value
    return RawTable(src, columns, units, meta=meta, time="timestamp")


def read_ulog_log(path: str | Path) -> FlightLog:
    """Read a PX4 .ulg file into a :class:`FlightLog` with our standard channels.

    Uses the shipped column map ``px4.toml`` (topics :data:`PX4_TOPICS`); channels whose
    topics are absent are left out (listed in ``meta["column_map_skipped"]``).

    Parameters
    ----------
    path : path-like
        The .ulg file.

    Returns
    -------
    FlightLog
        Time ``t`` = PX4 time since boot [s]; a multi-rate log (NaN = not sampled).
    """
    from ornithopter.data.io.columns import load_column_map

    raw = read_ulog(path, topics=PX4_TOPICS)
    return load_column_map("px4.toml").apply(raw)
