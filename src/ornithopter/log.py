"""FlightLog: an immutable, time-indexed table of channels with units and frames.

A flight log holds a strictly increasing time vector ``t`` [s] and any number of
float64 channels of the same length. Every channel carries an SI unit and a frame
("body", "imu", "ned", or "" for scalars without one). NaN means "not sampled": a
multi-rate log keeps all its channels on the union of their time bases, with NaN where a
channel has no sample, and :meth:`FlightLog.resample` interpolates each channel from its
own samples.

The standard channels (DESIGN.md, "FlightLog channels") are listed in :data:`CHANNELS`
with their SI units, frames and descriptions; other channels are allowed when their unit is
given explicitly. Units are strings from :data:`UNITS`: the SI units the library works in,
plus foreign units (g, deg, ms, uT, gauss, PWM-us, rpm, ...) that are converted to SI
whenever a log is built, so a ``FlightLog`` always holds SI values.

This module is deliberately light: it imports numpy only (pandas lazily, in
:meth:`FlightLog.to_pandas` and :meth:`FlightLog.from_pandas`).
"""

from __future__ import annotations

import difflib
import json
import math
import re
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np

from ornithopter.errors import LogError

__all__ = [
    "CHANNELS",
    "UNITS",
    "ChannelInfo",
    "FlightLog",
    "Unit",
    "convert_to_si",
    "parse_unit",
]

STANDARD_GRAVITY = 9.80665  # [m/s^2], CGPM 1901 / ISO 80000-3


# --------------------------------------------------------------------------------------
# units
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Unit:
    """A unit string and its affine map to SI: ``si_value = value * scale + offset``.

    Parameters
    ----------
    name : str
        Canonical spelling, e.g. ``"deg/s"``.
    si : str
        The SI unit it converts to, e.g. ``"rad/s"``; equal to ``name`` for SI units.
    scale : float
        Multiplier to SI [si / unit].
    offset : float
        Added after scaling [si] (non-zero only for degC and PWM-us).
    description : str
        What the unit is.
    """

    name: str
    si: str
    scale: float = 1.0
    offset: float = 0.0
    description: str = ""

    @property
    def is_si(self) -> bool:
        """True when the unit is one of the SI units the library works in."""
        return self.name == self.si

    def to_si(self, values: np.ndarray) -> np.ndarray:
        """Convert ``values`` (in this unit) to SI; returns a new float64 array."""
        out = np.array(values, dtype=np.float64, copy=True)
        if self.scale != 1.0:
            out *= self.scale
        if self.offset != 0.0:
            out += self.offset
        return out


def _build_units() -> dict[str, Unit]:
    deg = math.pi / 180.0
    table = [
        # SI units used by the library (scale 1)
        Unit("s", "s", description="second"),
        Unit("m", "m", description="metre"),
        Unit("m/s", "m/s", description="metre per second"),
        Unit("m/s^2", "m/s^2", description="metre per second squared"),
        Unit("rad", "rad", description="radian"),
        Unit("rad/s", "rad/s", description="radian per second"),
        Unit("rad/s^2", "rad/s^2", description="radian per second squared"),
        Unit("Hz", "Hz", description="hertz (cycles per second)"),
        Unit("T", "T", description="tesla"),
        Unit("N", "N", description="newton"),
        Unit("N m", "N m", description="newton metre"),
        Unit("kg", "kg", description="kilogram"),
        Unit("kg m^2", "kg m^2", description="kilogram metre squared"),
        Unit("kg/m^3", "kg/m^3", description="kilogram per cubic metre"),
        Unit("Pa", "Pa", description="pascal"),
        Unit("K", "K", description="kelvin"),
        Unit("W", "W", description="watt"),
        Unit("J", "J", description="joule"),
        Unit("V", "V", description="volt"),
        Unit("A", "A", description="ampere"),
        Unit("-", "-", description="dimensionless"),
        # foreign units, converted on read
        Unit("ms", "s", 1e-3, description="millisecond (e.g. logger ticks)"),
        Unit("us", "s", 1e-6, description="microsecond"),
        Unit("ns", "s", 1e-9, description="nanosecond"),
        Unit("min", "s", 60.0, description="minute"),
        Unit("h", "s", 3600.0, description="hour"),
        Unit("mm", "m", 1e-3, description="millimetre"),
        Unit("cm", "m", 1e-2, description="centimetre"),
        Unit("km", "m", 1e3, description="kilometre"),
        Unit("ft", "m", 0.3048, description="international foot"),
        Unit("mm/s", "m/s", 1e-3, description="millimetre per second"),
        Unit("cm/s", "m/s", 1e-2, description="centimetre per second"),
        Unit("km/h", "m/s", 1.0 / 3.6, description="kilometre per hour"),
        Unit("ft/s", "m/s", 0.3048, description="foot per second"),
        Unit("kn", "m/s", 1852.0 / 3600.0, description="knot"),
        Unit("mph", "m/s", 0.44704, description="mile per hour"),
        Unit("g", "m/s^2", STANDARD_GRAVITY, description="standard gravity (not gram)"),
        Unit("mm/s^2", "m/s^2", 1e-3, description="millimetre per second squared"),
        Unit("ft/s^2", "m/s^2", 0.3048, description="foot per second squared"),
        Unit("deg", "rad", deg, description="degree"),
        Unit("mrad", "rad", 1e-3, description="milliradian"),
        Unit("deg/s", "rad/s", deg, description="degree per second"),
        Unit("deg/s^2", "rad/s^2", deg, description="degree per second squared"),
        Unit("rpm", "Hz", 1.0 / 60.0, description="revolutions per minute (to Hz)"),
        Unit("mT", "T", 1e-3, description="millitesla"),
        Unit("uT", "T", 1e-6, description="microtesla"),
        Unit("nT", "T", 1e-9, description="nanotesla"),
        Unit("gauss", "T", 1e-4, description="gauss"),
        Unit("mG", "T", 1e-7, description="milligauss"),
        Unit("%", "-", 1e-2, description="percent (to a fraction)"),
        Unit(
            "PWM-us",
            "-",
            1e-3,
            -1.0,
            description="RC pulse width [us], 1000..2000 us mapped to 0..1",
        ),
        Unit("kPa", "Pa", 1e3, description="kilopascal"),
        Unit("hPa", "Pa", 1e2, description="hectopascal"),
        Unit("mbar", "Pa", 1e2, description="millibar"),
        Unit("degC", "K", 1.0, 273.15, description="degree Celsius"),
        Unit("mV", "V", 1e-3, description="millivolt"),
        Unit("mA", "A", 1e-3, description="milliampere"),
        Unit("gram", "kg", 1e-3, description="gram"),
    ]
    return {u.name: u for u in table}


#: Accepted unit strings (canonical spellings) -> :class:`Unit`.
UNITS: Mapping[str, Unit] = MappingProxyType(_build_units())

_UNIT_ALIASES = {
    "sec": "s",
    "second": "s",
    "seconds": "s",
    "µs": "us",
    "μs": "us",
    "m/s2": "m/s^2",
    "m/s**2": "m/s^2",
    "m/s²": "m/s^2",
    "m s^-2": "m/s^2",
    "rad/s2": "rad/s^2",
    "rad/s**2": "rad/s^2",
    "rad/s²": "rad/s^2",
    "deg/s2": "deg/s^2",
    "deg/s²": "deg/s^2",
    "°": "deg",
    "°/s": "deg/s",
    "dps": "deg/s",
    "degrees": "deg",
    "radians": "rad",
    "Nm": "N m",
    "N*m": "N m",
    "N.m": "N m",
    "kg*m^2": "kg m^2",
    "kg.m^2": "kg m^2",
    "kgm^2": "kg m^2",
    "tesla": "T",
    "G": "gauss",
    "Ga": "gauss",
    "µT": "uT",
    "μT": "uT",
    "1": "-",
    "none": "-",
    "rev/min": "rpm",
    "kph": "km/h",
    "kt": "kn",
    "knots": "kn",
    "°C": "degC",
    "C": "degC",
    "pwm_us": "PWM-us",
    "pwm-us": "PWM-us",
}


def parse_unit(unit: str, *, where: str = "") -> Unit:
    """Look up a unit string (canonical spelling or a common alias).

    Parameters
    ----------
    unit : str
        The unit, e.g. ``"deg/s"``, ``"m/s^2"``, ``"uT"``.
    where : str
        Context for the error message (file and channel).

    Returns
    -------
    Unit

    Raises
    ------
    LogError
        If the unit is unknown (the message lists close known spellings).
    """
    if not isinstance(unit, str):
        raise LogError(f"{where}unit must be a string, got {type(unit).__name__}")
    key = unit.strip()
    if key in UNITS:
        return UNITS[key]
    if key in _UNIT_ALIASES:
        return UNITS[_UNIT_ALIASES[key]]
    close = difflib.get_close_matches(key, [*UNITS, *_UNIT_ALIASES], n=4, cutoff=0.5)
    hint = f" (did you mean {', '.join(repr(c) for c in close)}?)" if close else ""
    raise LogError(f"{where}unknown unit {unit!r}{hint}; known units: {', '.join(UNITS)}")


def convert_to_si(values: Any, unit: str, *, where: str = "") -> tuple[np.ndarray, str]:
    """Convert ``values`` given in ``unit`` to SI.

    Parameters
    ----------
    values : array_like
        Values in ``unit``.
    unit : str
        A unit of :data:`UNITS` (or an alias).
    where : str
        Context for error messages.

    Returns
    -------
    values : numpy.ndarray
        New float64 array in SI.
    si : str
        The SI unit.
    """
    u = parse_unit(unit, where=where)
    return u.to_si(values), u.si


# --------------------------------------------------------------------------------------
# the registry of standard channels
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ChannelInfo:
    """A standard channel: its SI unit, frame, kind and description.

    ``kind`` drives validation: "attitude" and "angle" channels are checked for degrees
    passed as radians (|value| > 2 pi), "rate" channels for rates far beyond physical,
    "wrapped" angles (period 2 pi) and the "phase" (period 1) are unwrapped before
    interpolation.

    Attributes
    ----------
    name : str
        Channel name.
    unit : str
        SI unit.
    frame : str
        Frame of the channel (e.g. "NED", "body").
    description : str
        What the channel is.
    kind : str
        Validation kind (above).
    """

    name: str
    unit: str
    frame: str
    description: str
    kind: str = ""


def _build_channels() -> dict[str, ChannelInfo]:
    c = ChannelInfo
    rows = [
        c("t", "s", "", "time", "time"),
        c("x", "m", "ned", "north position of the reference point"),
        c("y", "m", "ned", "east position of the reference point"),
        c("z", "m", "ned", "down position of the reference point"),
        c("vn", "m/s", "ned", "north velocity"),
        c("ve", "m/s", "ned", "east velocity"),
        c("vd", "m/s", "ned", "down velocity"),
        c("q0", "-", "ned/body", "attitude quaternion q_nb, scalar part", "quaternion"),
        c("q1", "-", "ned/body", "attitude quaternion q_nb, x part", "quaternion"),
        c("q2", "-", "ned/body", "attitude quaternion q_nb, y part", "quaternion"),
        c("q3", "-", "ned/body", "attitude quaternion q_nb, z part", "quaternion"),
        c("phi", "rad", "ned/body", "roll angle (3-2-1 Euler)", "wrapped"),
        c("theta", "rad", "ned/body", "pitch angle (3-2-1 Euler)", "attitude"),
        c("psi", "rad", "ned/body", "yaw (heading) angle (3-2-1 Euler)", "wrapped"),
        c("u", "m/s", "body", "forward velocity in body axes"),
        c("v", "m/s", "body", "side velocity in body axes"),
        c("w", "m/s", "body", "down velocity in body axes"),
        c("p", "rad/s", "body", "roll rate", "rate"),
        c("q", "rad/s", "body", "pitch rate", "rate"),
        c("r", "rad/s", "body", "yaw rate", "rate"),
        c("airspeed", "m/s", "", "true airspeed at the reference point"),
        c("alpha", "rad", "body", "angle of attack", "angle"),
        c("beta", "rad", "body", "sideslip angle", "angle"),
        c("wing_angle", "rad", "", "mean wing angle of both wings (tip up +)", "angle"),
        c("wing_angle_left", "rad", "", "left wing angle (tip up +)", "angle"),
        c("wing_angle_right", "rad", "", "right wing angle (tip up +)", "angle"),
        c("flap_freq", "Hz", "", "flapping frequency"),
        c("stroke_phase", "-", "", "stroke phase in [0, 1), 0 at the top of the stroke",
          "phase"),
        c("throttle", "-", "", "throttle command in [0, 1]"),
        c("elevator", "rad", "", "tail pitch command", "angle"),
        c("rudder", "rad", "", "tail roll command", "angle"),
        c("tail_pitch", "rad", "", "tail pitch angle", "angle"),
        c("tail_roll", "rad", "", "tail roll angle", "angle"),
        c("gyro_x", "rad/s", "imu", "gyro, x axis", "rate"),
        c("gyro_y", "rad/s", "imu", "gyro, y axis", "rate"),
        c("gyro_z", "rad/s", "imu", "gyro, z axis", "rate"),
        c("acc_x", "m/s^2", "imu", "specific force at the IMU, x axis"),
        c("acc_y", "m/s^2", "imu", "specific force at the IMU, y axis"),
        c("acc_z", "m/s^2", "imu", "specific force at the IMU, z axis (-9.81 at rest)"),
        c("mag_x", "T", "imu", "magnetic field, x axis"),
        c("mag_y", "T", "imu", "magnetic field, y axis"),
        c("mag_z", "T", "imu", "magnetic field, z axis"),
        c("wing_angle_meas", "rad", "", "measured wing angle (Hall / encoder)", "angle"),
    ]
    return {row.name: row for row in rows}


#: The standard channels (DESIGN.md) -> :class:`ChannelInfo`.
CHANNELS: Mapping[str, ChannelInfo] = MappingProxyType(_build_channels())

#: Frames a channel may be given in.
FRAMES = ("", "body", "imu", "ned", "ned/body")

_NAME_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]{0,62}$")
_QUAT = ("q0", "q1", "q2", "q3")


def _check_name(name: Any) -> str:
    if not isinstance(name, str) or not _NAME_RE.match(name) or name == "t":
        raise LogError(
            f"invalid channel name {name!r}: use a letter then letters, digits or '_' "
            "(at most 63 characters; 't' is the time vector)"
        )
    return name


def _freeze_json(value: Any, where: str) -> Any:
    """Canonical immutable form of JSON-compatible metadata (dict -> mapping, list -> tuple)."""
    if isinstance(value, Mapping):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise LogError(f"meta key {k!r} in {where or 'meta'} must be a string")
            out[k] = _freeze_json(v, f"{where}.{k}" if where else k)
        return MappingProxyType(out)
    if isinstance(value, list | tuple):
        return tuple(_freeze_json(v, where) for v in value)
    if value is None or isinstance(value, bool | str):
        return value
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return float(value)
    raise LogError(
        f"meta value {where or 'meta'} = {value!r} is not JSON-compatible "
        "(str, int, float, bool, None, lists and string-keyed mappings only)"
    )


def _thaw_json(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {k: _thaw_json(v) for k, v in value.items()}
    if isinstance(value, tuple):
        return [_thaw_json(v) for v in value]
    return value


def meta_to_json(meta: Mapping[str, Any]) -> str:
    """Serialise a log's ``meta`` mapping to a JSON string (used by the writers)."""
    return json.dumps(_thaw_json(meta), sort_keys=True, allow_nan=True)


def _as_1d_float(values: Any, name: str, n: int | None) -> np.ndarray:
    try:
        arr = np.asarray(values)
    except Exception as exc:  # any conversion failure is the user's input
        raise LogError(f"channel {name!r}: cannot convert to an array ({exc})") from exc
    if arr.dtype.kind not in "biuf":
        raise LogError(f"channel {name!r}: values must be real numbers, got dtype {arr.dtype}")
    if arr.ndim != 1:
        raise LogError(f"channel {name!r}: expected a 1-D array, got shape {arr.shape}")
    if n is not None and arr.shape[0] != n:
        raise LogError(f"channel {name!r}: has {arr.shape[0]} samples, t has {n}")
    return np.array(arr, dtype=np.float64, copy=True)


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr.setflags(write=False)
    return arr


def check_time(t: np.ndarray, where: str = "") -> None:
    """Raise :class:`LogError` unless ``t`` is finite and strictly increasing.

    The message names the first offending sample (index and value) and whether the
    problem is a NaN, an infinity, a duplicated or a decreasing time stamp.
    """
    bad = ~np.isfinite(t)
    if bad.any():
        i = int(np.argmax(bad))
        kind = "NaN" if np.isnan(t[i]) else "infinite"
        raise LogError(f"{where}channel 't': {kind} time at sample {i}")
    if t.size > 1:
        dt = np.diff(t)
        if (dt <= 0).any():
            i = int(np.argmax(dt <= 0))
            kind = "duplicated" if dt[i] == 0 else "non-monotonic (decreasing)"
            raise LogError(
                f"{where}channel 't': {kind} time at sample {i + 1}: "
                f"t[{i}] = {t[i]!r}, t[{i + 1}] = {t[i + 1]!r}"
            )


def _close(name: str, names: Iterable[str]) -> str:
    close = difflib.get_close_matches(name, list(names), n=5, cutoff=0.6)
    return f"; close names: {', '.join(close)}" if close else ""


# --------------------------------------------------------------------------------------
# FlightLog
# --------------------------------------------------------------------------------------
class FlightLog:
    """An immutable, time-indexed table of channels with units and frames.

    Parameters
    ----------
    t : array_like, shape (N,)
        Strictly increasing, finite time [s]; N >= 1.
    channels : mapping of str to array_like (N,)
        Channel values; copied to read-only float64 arrays. NaN = not sampled.
    units : mapping of str to str, optional
        Unit of each channel (and optionally of ``"t"``). A standard channel
        (:data:`CHANNELS`) defaults to its SI unit; any other channel must be given one.
        Foreign units (deg, g, ms, ...) are converted to SI, so ``log.units`` holds SI
        units only. A standard channel's unit must convert to its registered SI unit.
    frames : mapping of str to str, optional
        Frame of each channel: one of ``FRAMES``; standard channels default to theirs,
        others to "".
    meta : mapping, optional
        JSON-compatible metadata (source file, vehicle, seed, ...), stored immutably.

    Raises
    ------
    LogError
        On a bad time vector (NaN, infinite, duplicated or decreasing), mismatched
        lengths, non-numeric data, infinite values, unknown units or invalid names.

    Notes
    -----
    Equality (``==``) compares time, channels (NaN equal to NaN), units, frames and
    meta exactly. Logs are unhashable.

    Examples
    --------
    >>> import numpy as np
    >>> log = FlightLog.from_arrays(np.arange(3) * 0.01, {"q": [0.0, 10.0, 20.0]},
    ...                             units={"q": "deg/s"})
    >>> log.units["q"], round(float(log["q"][1]), 6)
    ('rad/s', 0.174533)
    """

    __slots__ = ("_channels", "_frames", "_meta", "_t", "_units")
    __hash__ = None  # type: ignore[assignment]

    def __init__(
        self,
        t: Any,
        channels: Mapping[str, Any] | None = None,
        *,
        units: Mapping[str, str] | None = None,
        frames: Mapping[str, str] | None = None,
        meta: Mapping[str, Any] | None = None,
    ) -> None:
        channels = dict(channels or {})
        units = dict(units or {})
        frames = dict(frames or {})
        for key in (*units, *frames):
            if key != "t" and key not in channels:
                raise LogError(f"unit or frame given for {key!r}, which is not a channel")
        t_arr = _as_1d_float(t, "t", None)
        t_unit = units.get("t", "s")
        u = parse_unit(t_unit, where="channel 't': ")
        if u.si != "s":
            raise LogError(f"channel 't': unit {t_unit!r} is not a time unit")
        if not u.is_si:
            t_arr = u.to_si(t_arr)
        if t_arr.size == 0:
            raise LogError("channel 't': a log needs at least one sample")
        check_time(t_arr)
        if "t" in frames and frames["t"] != "":
            raise LogError("channel 't' has no frame")
        n = t_arr.size
        data: dict[str, np.ndarray] = {}
        si_units: dict[str, str] = {}
        out_frames: dict[str, str] = {}
        for name, values in channels.items():
            _check_name(name)
            arr = _as_1d_float(values, name, n)
            info = CHANNELS.get(name)
            unit = units.get(name)
            if unit is None:
                if info is None:
                    raise LogError(
                        f"channel {name!r}: not a standard channel, so its unit must be given "
                        "(units={...})"
                    )
                unit = info.unit
            uu = parse_unit(unit, where=f"channel {name!r}: ")
            if info is not None and uu.si != info.unit:
                raise LogError(
                    f"channel {name!r}: unit {unit!r} is not convertible to its standard unit "
                    f"{info.unit!r}"
                )
            if not uu.is_si:
                arr = uu.to_si(arr)  # (arr is already a private copy otherwise)
            inf = np.isinf(arr)
            if inf.any():
                i = int(np.argmax(inf))
                raise LogError(
                    f"channel {name!r}: infinite value at sample {i} (t = {t_arr[i]!r} s)"
                )
            frame = frames.get(name, info.frame if info is not None else "")
            if frame not in FRAMES:
                raise LogError(f"channel {name!r}: unknown frame {frame!r}; known: {FRAMES}")
            data[name] = _readonly(arr)
            si_units[name] = uu.si
            out_frames[name] = frame
        setattr_ = object.__setattr__
        setattr_(self, "_t", _readonly(t_arr))
        setattr_(self, "_channels", MappingProxyType(data))
        setattr_(self, "_units", MappingProxyType({"t": "s", **si_units}))
        setattr_(self, "_frames", MappingProxyType({"t": "", **out_frames}))
        setattr_(self, "_meta", _freeze_json(dict(meta or {}), ""))

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(f"FlightLog is immutable (cannot set {name!r})")

    def __delattr__(self, name: str) -> None:
        raise AttributeError(f"FlightLog is immutable (cannot delete {name!r})")

    def __reduce__(self) -> tuple[Any, ...]:
        # pickling (e.g. Dask workers) rebuilds the log through the validating constructor
        return (
            _rebuild,
            (
                np.array(self._t),
                {k: np.array(v) for k, v in self._channels.items()},
                dict(self._units),
                dict(self._frames),
                _thaw_json(self._meta),
            ),
        )

    # ---- construction -------------------------------------------------------------
    @classmethod
    def from_arrays(
        cls,
        t: Any,
        channels: Mapping[str, Any],
        *,
        units: Mapping[str, str] | None = None,
        frames: Mapping[str, str] | None = None,
        meta: Mapping[str, Any] | None = None,
    ) -> FlightLog:
        """Build a log from a time vector and a mapping of channel arrays.

        Parameters
        ----------
        t : array_like, shape (N,)
            Time [s] (or in ``units["t"]``).
        channels : mapping of str to array_like (N,)
            Channel values in the units given (SI by default for standard channels).
        units, frames, meta
            As for :class:`FlightLog`.

        Returns
        -------
        FlightLog
        """
        return cls(t, channels, units=units, frames=frames, meta=meta)

    @classmethod
    def from_pandas(
        cls,
        df: Any,
        *,
        units: Mapping[str, str] | None = None,
        frames: Mapping[str, str] | None = None,
        meta: Mapping[str, Any] | None = None,
    ) -> FlightLog:
        """Build a log from a pandas DataFrame.

        Time is the column ``"t"`` if present, else the index if it is named ``"t"``.
        Units, frames and meta are taken from ``df.attrs`` (as written by
        :meth:`to_pandas`) and updated by the arguments.

        Parameters
        ----------
        df : pandas.DataFrame
            Numeric columns only.
        units, frames, meta
            As for :class:`FlightLog`; override ``df.attrs``.

        Returns
        -------
        FlightLog
        """
        import pandas as pd

        if not isinstance(df, pd.DataFrame):
            raise LogError(f"from_pandas expects a pandas DataFrame, got {type(df).__name__}")
        attrs = df.attrs or {}
        all_units = {**dict(attrs.get("units", {})), **dict(units or {})}
        all_frames = {**dict(attrs.get("frames", {})), **dict(frames or {})}
        all_meta = {**dict(attrs.get("meta", {})), **dict(meta or {})}
        cols = [str(c) for c in df.columns]
        if len(set(cols)) != len(cols):
            raise LogError("from_pandas: duplicated column names")
        if "t" in cols:
            t = df["t"].to_numpy()
            names = [c for c in cols if c != "t"]
        elif df.index.name == "t":
            t = df.index.to_numpy()
            names = cols
        else:
            raise LogError("from_pandas: no time: need a column 't' or an index named 't'")
        channels = {name: df[name].to_numpy() for name in names}
        keep = set(names) | {"t"}
        all_units = {k: v for k, v in all_units.items() if k in keep}
        all_frames = {k: v for k, v in all_frames.items() if k in keep}
        return cls(t, channels, units=all_units, frames=all_frames, meta=all_meta)

    # ---- mapping-like access ------------------------------------------------------
    @property
    def t(self) -> np.ndarray:
        """Time [s], shape (N,), read-only."""
        return self._t

    @property
    def channels(self) -> Mapping[str, np.ndarray]:
        """Read-only mapping channel name -> values (N,); iterating gives the names."""
        return self._channels

    @property
    def units(self) -> Mapping[str, str]:
        """Read-only mapping name -> SI unit (includes ``"t": "s"``)."""
        return self._units

    @property
    def frames(self) -> Mapping[str, str]:
        """Read-only mapping name -> frame (includes ``"t": ""``)."""
        return self._frames

    @property
    def meta(self) -> Mapping[str, Any]:
        """Read-only JSON-compatible metadata."""
        return self._meta

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "t":
            return self._t
        try:
            return self._channels[name]
        except (KeyError, TypeError):
            raise KeyError(
                f"no channel {name!r} in the log{_close(str(name), ['t', *self._channels])}"
            ) from None

    def __contains__(self, name: object) -> bool:
        return name == "t" or name in self._channels

    def __iter__(self) -> Iterator[str]:
        return iter(self._channels)

    def __len__(self) -> int:
        return int(self._t.size)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, FlightLog):
            return NotImplemented
        if not np.array_equal(self._t, other._t):
            return False
        if list(self._channels) != list(other._channels):
            return False
        if dict(self._units) != dict(other._units) or dict(self._frames) != dict(other._frames):
            return False
        if meta_to_json(self._meta) != meta_to_json(other._meta):
            return False
        return all(
            np.array_equal(self._channels[k], other._channels[k], equal_nan=True)
            for k in self._channels
        )

    def __repr__(self) -> str:
        names = ", ".join(self._channels)
        if len(names) > 200:
            names = names[:200] + "..."
        dur = self.duration
        return (
            f"FlightLog(N={len(self)}, t=[{self._t[0]:.6g}, {self._t[-1]:.6g}] s, "
            f"duration={dur:.6g} s, channels=[{names}])"
        )

    # ---- derived figures ----------------------------------------------------------
    @property
    def duration(self) -> float:
        """t[-1] - t[0] [s]."""
        return float(self._t[-1] - self._t[0])

    @property
    def rate(self) -> float:
        """Sample rate [Hz]: 1 / median(diff(t)); NaN for a single sample."""
        if self._t.size < 2:
            return math.nan
        return float(1.0 / np.median(np.diff(self._t)))

    def info(self, name: str) -> ChannelInfo | None:
        """The registry entry of a standard channel, or None for an extra channel."""
        self[name]  # raises KeyError with close names
        return CHANNELS.get(name)

    # ---- new logs -----------------------------------------------------------------
    def _new(
        self,
        t: np.ndarray,
        channels: Mapping[str, np.ndarray],
        names: Iterable[str] | None = None,
    ) -> FlightLog:
        names = list(channels) if names is None else list(names)
        units = {k: self._units[k] for k in names}
        frames = {k: self._frames[k] for k in names}
        return FlightLog(t, channels, units=units, frames=frames, meta=_thaw_json(self._meta))

    def slice(self, t0: float | None = None, t1: float | None = None) -> FlightLog:
        """The samples with ``t0 <= t <= t1`` [s] as a new log (None = open end).

        Raises
        ------
        LogError
            If no sample falls in the interval.
        """
        lo = -np.inf if t0 is None else float(t0)
        hi = np.inf if t1 is None else float(t1)
        mask = (self._t >= lo) & (self._t <= hi)
        if not mask.any():
            raise LogError(
                f"slice({t0}, {t1}): no samples in the interval; the log spans "
                f"[{self._t[0]:.6g}, {self._t[-1]:.6g}] s"
            )
        return self._new(self._t[mask], {k: v[mask] for k, v in self._channels.items()})

    def select(self, names: Iterable[str]) -> FlightLog:
        """A new log with only the channels ``names`` (time is always kept)."""
        if isinstance(names, str):
            names = [names]
        chosen = [n for n in names if n != "t"]
        for n in chosen:
            self[n]  # KeyError with close names
        return self._new(self._t, {n: self._channels[n] for n in chosen})

    def drop(self, names: Iterable[str]) -> FlightLog:
        """A new log without the channels ``names``."""
        if isinstance(names, str):
            names = [names]
        names = set(names)
        for n in names:
            self[n]
        return self._new(self._t, {k: v for k, v in self._channels.items() if k not in names})

    def with_channels(
        self,
        channels: Mapping[str, Any] | None = None,
        /,
        *,
        units: Mapping[str, str] | None = None,
        frames: Mapping[str, str] | None = None,
        meta: Mapping[str, Any] | None = None,
        **arrays: Any,
    ) -> FlightLog:
        """A new log with channels added or replaced.

        Parameters
        ----------
        channels : mapping, optional
            Channel arrays (N,) by name (positional), merged with ``**arrays``.
        units : mapping, optional
            Units of the new channels; replaced channels keep their unit unless given,
            standard channels default to their SI unit.
        frames : mapping, optional
            Frames of the new channels.
        meta : mapping, optional
            Entries merged into the log's meta.
        **arrays
            More channels by keyword.

        Returns
        -------
        FlightLog
        """
        new = {**dict(channels or {}), **arrays}
        units = dict(units or {})
        frames = dict(frames or {})
        all_ch = dict(self._channels)
        all_units = {k: self._units[k] for k in self._channels}
        all_frames = {k: self._frames[k] for k in self._channels}
        for name, arr in new.items():
            all_ch[name] = arr
            if name in units:
                all_units[name] = units[name]
            elif name not in all_units and name in CHANNELS:
                all_units[name] = CHANNELS[name].unit
            elif name not in all_units:
                raise LogError(f"with_channels: channel {name!r} needs a unit (units={{...}})")
            if name in frames:
                all_frames[name] = frames[name]
            elif name not in all_frames:
                all_frames[name] = CHANNELS[name].frame if name in CHANNELS else ""
        for key in (*units, *frames):
            if key not in new:
                raise LogError(f"with_channels: unit or frame for {key!r}, not a new channel")
        merged_meta = {**_thaw_json(self._meta), **dict(meta or {})}
        return FlightLog(self._t, all_ch, units=all_units, frames=all_frames, meta=merged_meta)

    def merge(self, *others: FlightLog) -> FlightLog:
        """Combine logs recorded on their own time bases into one multi-rate log.

        The result's time is the union of all the logs' time stamps; each channel keeps
        its own samples and is NaN ("not sampled") at the other instants. Use
        :meth:`resample` afterwards to bring every channel onto one time base.

        Parameters
        ----------
        *others : FlightLog
            Logs whose channel names differ from this log's and from each other's.

        Returns
        -------
        FlightLog
            Meta is this log's, updated by the others' in order.

        Raises
        ------
        LogError
            If a channel appears in more than one log.
        """
        logs = (self, *others)
        for other in others:
            if not isinstance(other, FlightLog):
                raise LogError(f"merge expects FlightLogs, got {type(other).__name__}")
        seen: dict[str, int] = {}
        for k, lg in enumerate(logs):
            for name in lg.channels:
                if name in seen:
                    raise LogError(f"merge: channel {name!r} is in logs {seen[name]} and {k}")
                seen[name] = k
        t = self._t
        for lg in others:
            t = np.union1d(t, lg._t)
        channels: dict[str, np.ndarray] = {}
        units: dict[str, str] = {}
        frames: dict[str, str] = {}
        meta: dict[str, Any] = {}
        for lg in logs:
            idx = np.searchsorted(t, lg._t)
            for name, values in lg._channels.items():
                col = np.full(t.shape, np.nan)
                col[idx] = values
                channels[name] = col
                units[name] = lg._units[name]
                frames[name] = lg._frames[name]
            meta.update(_thaw_json(lg._meta))
        return FlightLog(t, channels, units=units, frames=frames, meta=meta)

    def with_meta(self, **entries: Any) -> FlightLog:
        """A new log (sharing no arrays) whose meta is updated with ``entries``."""
        return self.with_channels(meta=entries)

    def resample(
        self,
        t_new: Any = None,
        *,
        rate: float | None = None,
        method: str = "linear",
    ) -> FlightLog:
        """Interpolate every channel onto a new time base.

        Each channel is interpolated from its own samples (its non-NaN values), so a
        multi-rate log (NaN = not sampled) resamples correctly; outside the span of a
        channel's own samples the result is NaN (no extrapolation).

        Parameters
        ----------
        t_new : array_like, optional
            The new, strictly increasing time vector [s].
        rate : float, optional
            Instead of ``t_new``: a uniform rate [Hz] from ``t[0]`` to ``t[-1]``.
        method : {"linear", "nearest", "previous"}
            Piecewise-linear, nearest-sample, or zero-order hold (previous sample).

        Returns
        -------
        FlightLog

        Notes
        -----
        With ``method="linear"``, channels of kind "wrapped" (``phi``, ``psi``) are
        unwrapped before and wrapped to (-pi, pi] after interpolation, ``stroke_phase``
        likewise with period 1 into [0, 1), and the attitude
        quaternion ``q0..q3`` (when all four share their samples) is interpolated
        component-wise after making consecutive samples sign-consistent, then
        renormalised with q0 >= 0 (normalised linear interpolation, "nlerp"; it differs
        from slerp by O(dtheta^3) for a rotation dtheta between samples).
        """
        if method not in ("linear", "nearest", "previous"):
            raise LogError(f"resample: unknown method {method!r} (linear, nearest, previous)")
        if (t_new is None) == (rate is None):
            raise LogError("resample: give exactly one of t_new or rate=")
        if rate is not None:
            rate = float(rate)
            if not (rate > 0 and math.isfinite(rate)):
                raise LogError(f"resample: rate must be positive and finite, got {rate}")
            n = math.floor(self.duration * rate * (1 + 1e-12)) + 1
            t_arr = self._t[0] + np.arange(n) / rate
        else:
            t_arr = _as_1d_float(t_new, "t_new", None)
            if t_arr.size == 0:
                raise LogError("resample: t_new is empty")
            check_time(t_arr, "resample: ")
        out: dict[str, np.ndarray] = {}
        quat_done = False
        if method == "linear" and all(k in self._channels for k in _QUAT):
            masks = [np.isfinite(self._channels[k]) for k in _QUAT]
            if all(np.array_equal(masks[0], m) for m in masks[1:]):
                out.update(_resample_quaternion(self._t, self._channels, masks[0], t_arr))
                quat_done = True
        for name, values in self._channels.items():
            if quat_done and name in _QUAT:
                continue
            info = CHANNELS.get(name)
            kind = info.kind if (method == "linear" and info is not None) else ""
            period = {"wrapped": 2.0 * np.pi, "phase": 1.0}.get(kind)
            out[name] = _interp_channel(self._t, values, t_arr, method, period)
        ordered = {k: out[k] for k in self._channels}
        return self._new(t_arr, ordered)

    # ---- export -------------------------------------------------------------------
    def to_pandas(self) -> Any:
        """A pandas DataFrame indexed by ``t`` (index name "t"), one column per channel.

        ``df.attrs`` holds ``units``, ``frames`` and ``meta`` so that
        :meth:`from_pandas` restores the log exactly.
        """
        import pandas as pd

        df = pd.DataFrame(
            {k: np.array(v) for k, v in self._channels.items()},
            index=pd.Index(np.array(self._t), name="t"),
        )
        df.attrs["units"] = dict(self._units)
        df.attrs["frames"] = dict(self._frames)
        df.attrs["meta"] = _thaw_json(self._meta)
        return df

    def to_dict(self) -> dict[str, np.ndarray]:
        """Copies of ``t`` and every channel as a plain dict of writable arrays."""
        return {"t": np.array(self._t), **{k: np.array(v) for k, v in self._channels.items()}}


def _rebuild(
    t: np.ndarray,
    channels: dict[str, np.ndarray],
    units: dict[str, str],
    frames: dict[str, str],
    meta: dict[str, Any],
) -> FlightLog:
    """Unpickling helper: rebuild a log through the validating constructor."""
    return FlightLog(t, channels, units=units, frames=frames, meta=meta)


def _interp_channel(
    t: np.ndarray, values: np.ndarray, t_new: np.ndarray, method: str, period: float | None
) -> np.ndarray:
    ok = np.isfinite(values)
    ts, vs = t[ok], values[ok]
    out = np.full(t_new.shape, np.nan)
    if ts.size == 0:
        return out
    inside = (t_new >= ts[0]) & (t_new <= ts[-1])
    tn = t_new[inside]
    if method == "linear":
        if ts.size == 1:
            out[inside] = vs[0]
            return out
        if period is not None:
            res = np.interp(tn, ts, np.unwrap(vs, period=period))
            if period == 1.0:
                res = np.mod(res, 1.0)  # phase in [0, 1)
            else:
                res = np.pi - np.mod(np.pi - res, 2.0 * np.pi)  # angle in (-pi, pi]
            # keep samples that were exactly hit identical to the input
            hit = np.searchsorted(ts, tn)
            hit = np.clip(hit, 0, ts.size - 1)
            exact = ts[hit] == tn
            res[exact] = vs[hit[exact]]
            out[inside] = res
        else:
            out[inside] = np.interp(tn, ts, vs)
    elif method == "previous":
        idx = np.searchsorted(ts, tn, side="right") - 1
        out[inside] = vs[idx]
    else:  # nearest
        idx = np.clip(np.searchsorted(ts, tn), 1, max(ts.size - 1, 1))
        if ts.size == 1:
            out[inside] = vs[0]
            return out
        left = ts[idx - 1]
        right = ts[idx]
        pick = np.where(tn - left <= right - tn, idx - 1, idx)
        out[inside] = vs[pick]
    return out


def _resample_quaternion(
    t: np.ndarray, channels: Mapping[str, np.ndarray], ok: np.ndarray, t_new: np.ndarray
) -> dict[str, np.ndarray]:
    ts = t[ok]
    qs = np.stack([channels[k][ok] for k in _QUAT], axis=1)
    out = np.full((t_new.size, 4), np.nan)
    if ts.size:
        inside = (t_new >= ts[0]) & (t_new <= ts[-1])
        if ts.size == 1:
            out[inside] = qs[0]
        else:
            # sign continuity: q and -q are the same attitude
            dots = np.einsum("ij,ij->i", qs[1:], qs[:-1])
            flips = np.concatenate([[1.0], np.cumprod(np.where(dots < 0, -1.0, 1.0))])
            qc = qs * flips[:, None]
            tn = t_new[inside]
            qi = np.stack([np.interp(tn, ts, qc[:, k]) for k in range(4)], axis=1)
            qi /= np.linalg.norm(qi, axis=1, keepdims=True)
            qi *= np.where(qi[:, :1] < 0, -1.0, 1.0)
            # samples hit exactly keep their original values
            hit = np.clip(np.searchsorted(ts, tn), 0, ts.size - 1)
            exact = ts[hit] == tn
            qi[exact] = qs[hit[exact]]
            out[inside] = qi
    return {k: out[:, i] for i, k in enumerate(_QUAT)}
