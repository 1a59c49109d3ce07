"""Column maps: read foreign logs (other column names, units and axis conventions).

A column map says, for each of our channels, which source column holds it, in which
unit, with which sign or scale, and for vectors and attitudes in which axes. It is a
TOML file (or the equivalent dict)::

    [map]
    name = "my-logger"          # optional
    missing = "error"           # or "skip": entries whose columns are absent
    keep_unmapped = false       # keep other columns whose names are valid channel names

    [time]
    column = "timestamp"
    unit = "ms"                 # converted to s
    zero = false                # subtract the first time stamp

    [channels.throttle]         # a scalar channel
    column = "motor.m1"
    unit = "-"
    scale = 1.5259e-5           # si = convert(sign * scale * raw + offset, unit)
    offset = 0.0
    sign = 1

    [vectors.gyro]              # a triplet of channels
    channels = ["gyro_x", "gyro_y", "gyro_z"]
    columns = ["gyro.x", "gyro.y", "gyro.z"]
    unit = "deg/s"
    frame = "FLU"               # the source axes: x forward, y left, z up

    [attitude]
    world = "NWU"               # source world axes
    body = "FLU"                # source body axes
    outputs = ["quaternion", "euler"]   # which of q0..q3 and phi, theta, psi to produce
    quaternion = { columns = ["qw", "qx", "qy", "qz"], order = "wxyz",
                   rotates = "body_to_world" }
    # or
    euler = { columns = ["yaw", "pitch", "roll"], sequence = "ZYX", unit = "deg",
              signs = [1, 1, 1] }

**Frames** are three letters, the directions of the source x, y and z axes: for body
frames F(orward), B(ack), R(ight), L(eft), U(p), D(own) (ours is "FRD"; ROS and the
Crazyflie use "FLU"); for world frames N, S, E, W, U, D (ours is "NED"; ENU is common,
the Crazyflie's and ROS's local frames are "NWU", a y-up motion-capture room with the
flight direction along +z is "WUN"). A vector's target frame is its channel's: body and
imu channels take body letters, ned channels world letters. With ``A`` the matrix whose
columns are the source axes in our axes, ``v_ours = A v_src``, and for attitudes
``C_nb = A_world R_src A_body^T`` (a change of basis, e.g. Diebel 2006, "Representing
attitude", sec. 2). Left-handed frames (Unity's) are refused.

**Euler angles** in the source convention: ``sequence`` as in
:meth:`scipy.spatial.transform.Rotation.from_euler`, upper case = intrinsic (rotating
axes; "ZYX" is the aerospace yaw-pitch-roll of Stevens, Lewis & Johnson 2016, sec. 1.3),
lower case = extrinsic; ``columns`` in the order of the sequence. **Quaternions**:
``order`` "wxyz" (scalar first) or "xyzw" (scalar last); ``rotates`` "body_to_world"
(Hamilton, rotates body vectors into the world, as ours, PX4's, the Crazyflie's and
motion-capture systems') or "world_to_body" (its conjugate, e.g. JPL-style data).
Unit conversions use :data:`ornithopter.log.UNITS`.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from ornithopter.data.io._raw import RawTable
from ornithopter.errors import LogError
from ornithopter.log import CHANNELS, FRAMES, FlightLog, _check_name, parse_unit

__all__ = [
    "ColumnMap",
    "axes_matrix",
    "column_map_path",
    "load_column_map",
    "shipped_column_maps",
]

_BODY_LETTERS = {"F": (0, 1), "B": (0, -1), "R": (1, 1), "L": (1, -1), "D": (2, 1), "U": (2, -1)}
_WORLD_LETTERS = {"N": (0, 1), "S": (0, -1), "E": (1, 1), "W": (1, -1), "D": (2, 1), "U": (2, -1)}


def axes_matrix(frame: str, *, kind: str, where: str = "") -> np.ndarray:
    """The matrix ``A`` with ``v_ours = A v_src`` for a three-letter source frame.

    Parameters
    ----------
    frame : str
        Directions of the source x, y, z axes, e.g. "FLU" (body) or "ENU" (world).
    kind : {"body", "world"}
        Body letters F B R L U D (target FRD) or world letters N S E W U D (target NED).
    where : str
        Context for errors.

    Returns
    -------
    numpy.ndarray, shape (3, 3)
        A proper rotation (det +1); its columns are the source axes in our axes.

    Raises
    ------
    LogError
        Unknown letters, a repeated axis, or a left-handed frame.
    """
    letters = _BODY_LETTERS if kind == "body" else _WORLD_LETTERS
    target = "FRD" if kind == "body" else "NED"
    ok = isinstance(frame, str) and len(frame) == 3
    if not ok or any(c not in letters for c in frame.upper()):
        raise LogError(
            f"{where}frame {frame!r} must be three of the letters {''.join(letters)} "
            f"(directions of the source x, y, z axes; ours is {target!r})"
        )
    A = np.zeros((3, 3))
    for j, c in enumerate(frame.upper()):
        row, sign = letters[c]
        A[row, j] = sign
    if not np.allclose(np.abs(A).sum(axis=1), 1.0):
        raise LogError(f"{where}frame {frame!r} names an axis twice")
    if np.linalg.det(A) < 0:
        raise LogError(
            f"{where}frame {frame!r} is left-handed; only right-handed frames are supported "
            "(mirror one axis with sign/scale on the columns first)"
        )
    return A


# --------------------------------------------------------------------------------------
# map entries
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TimeSpec:
    """The time column of a column map."""

    column: str
    unit: str = "s"
    zero: bool = False


@dataclass(frozen=True)
class ScalarSpec:
    """One scalar channel: ``si = convert(sign * scale * raw + offset, unit)``."""

    channel: str
    column: str
    unit: str | None
    scale: float = 1.0
    offset: float = 0.0
    frame: str | None = None


@dataclass(frozen=True)
class VectorSpec:
    """A triplet of channels from three columns in a source frame."""

    key: str
    channels: tuple[str, str, str]
    columns: tuple[str, str, str]
    unit: str | None
    frame: str
    signs: tuple[float, float, float] = (1.0, 1.0, 1.0)
    scale: float = 1.0
    target_frame: str = ""


@dataclass(frozen=True)
class AttitudeSpec:
    """The attitude, from a quaternion or Euler angles in source axes."""

    world: str
    body: str
    outputs: tuple[str, ...]
    source: str  # "quaternion" or "euler"
    columns: tuple[str, ...]
    order: str = "wxyz"
    rotates: str = "body_to_world"
    sequence: str = "ZYX"
    unit: str = "rad"
    signs: tuple[float, float, float] = (1.0, 1.0, 1.0)


def _close_keys(key: str, allowed: Any) -> str:
    close = difflib.get_close_matches(key, list(allowed), n=3, cutoff=0.5)
    return f" (did you mean {', '.join(close)}?)" if close else ""


class _Reader:
    """Typed access to one table of a column-map dict, with errors naming map and key."""

    def __init__(self, mapname: str, path: str, table: Any, allowed: set[str]):
        self.mapname = mapname
        self.path = path
        if not isinstance(table, Mapping):
            raise LogError(f"{mapname}: {path} must be a table")
        for k in table:
            if k not in allowed:
                raise LogError(
                    f"{mapname}: unknown key '{path}.{k}'{_close_keys(k, allowed)}; "
                    f"allowed: {', '.join(sorted(allowed))}"
                )
        self.table = table

    def err(self, key: str, msg: str) -> LogError:
        return LogError(f"{self.mapname}: key '{self.path}.{key}': {msg}")

    def str(self, key: str, default: Any = ..., choices: tuple[str, ...] | None = None) -> Any:
        if key not in self.table:
            if default is ...:
                raise self.err(key, "required")
            return default
        v = self.table[key]
        if not isinstance(v, str) or not v:
            raise self.err(key, f"must be a non-empty string, got {v!r}")
        if choices is not None and v not in choices:
            raise self.err(key, f"must be one of {', '.join(choices)}, got {v!r}")
        return v

    def num(self, key: str, default: float) -> float:
        v = self.table.get(key, default)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise self.err(key, f"must be a finite number, got {v!r}")
        return float(v)

    def flag(self, key: str, default: bool) -> bool:
        v = self.table.get(key, default)
        if not isinstance(v, bool):
            raise self.err(key, f"must be true or false, got {v!r}")
        return v

    def strs(self, key: str, n: int | None, default: Any = ...) -> tuple[str, ...]:
        if key not in self.table:
            if default is ...:
                raise self.err(key, "required")
            return default
        v = self.table[key]
        if (not isinstance(v, list | tuple) or not all(isinstance(x, str) and x for x in v)
                or (n is not None and len(v) != n)):
            size = f"{n} " if n is not None else ""
            raise self.err(key, f"must be a list of {size}non-empty strings, got {v!r}")
        return tuple(v)

    def nums(self, key: str, n: int, default: tuple[float, ...]) -> tuple[float, ...]:
        v = self.table.get(key, default)
        if (not isinstance(v, list | tuple) or len(v) != n
                or not all(isinstance(x, int | float) and not isinstance(x, bool)
                           and math.isfinite(x) for x in v)):
            raise self.err(key, f"must be a list of {n} finite numbers, got {v!r}")
        return tuple(float(x) for x in v)

    def unit(self, key: str, default: Any = None) -> str | None:
        u = self.str(key, default)
        if u is not None:
            try:
                parse_unit(u)
            except LogError as exc:
                raise self.err(key, str(exc)) from None
        return u


def _target_channel(r: _Reader, key: str, name: str) -> str:
    try:
        return _check_name(name)
    except LogError as exc:
        raise r.err(key, str(exc)) from None


@dataclass(frozen=True)
class ColumnMap:
    """A validated column map (see the module docstring for the format).

    Build one with :func:`load_column_map` (file, shipped name or dict) and apply it
    with :meth:`apply` or ``read_log(path, columns=...)``.
    """

    name: str
    time: TimeSpec
    scalars: tuple[ScalarSpec, ...] = ()
    vectors: tuple[VectorSpec, ...] = ()
    attitude: AttitudeSpec | None = None
    missing: str = "error"
    keep_unmapped: bool = False
    description: str = ""

    # ---- construction -------------------------------------------------------------
    @classmethod
    def from_dict(cls, spec: Mapping[str, Any], *, name: str = "column map") -> ColumnMap:
        """Validate a column-map dict; :class:`LogError` names the map and the key."""
        top = _Reader(name, "", spec, {"map", "time", "channels", "vectors", "attitude"})
        m = _Reader(name, "map", spec.get("map", {}),
                    {"name", "description", "missing", "keep_unmapped"})
        mapname = m.str("name", name)
        missing = m.str("missing", "error", ("error", "skip"))
        keep = m.flag("keep_unmapped", False)
        description = m.str("description", "")
        if "time" not in spec:
            raise LogError(f"{name}: table [time] is required (the time column and its unit)")
        tr = _Reader(name, "time", spec["time"], {"column", "unit", "zero"})
        tu = tr.unit("unit", "s")
        if parse_unit(tu).si != "s":
            raise tr.err("unit", f"{tu!r} is not a time unit")
        time = TimeSpec(tr.str("column"), tu, tr.flag("zero", False))
        targets: dict[str, str] = {}

        def claim(channel: str, where: str) -> None:
            if channel in targets:
                raise LogError(f"{name}: channel {channel!r} is mapped twice "
                               f"({targets[channel]} and {where})")
            targets[channel] = where

        scalars = []
        chans = top.table.get("channels", {})
        if not isinstance(chans, Mapping):
            raise LogError(f"{name}: [channels] must be a table")
        for ch, entry in chans.items():
            r = _Reader(name, f"channels.{ch}", entry,
                        {"column", "unit", "scale", "offset", "sign", "frame"})
            _target_channel(r, "column", ch)
            unit = r.unit("unit")
            if ch in CHANNELS and unit is not None and parse_unit(unit).si != CHANNELS[ch].unit:
                raise r.err("unit", f"{unit!r} does not convert to {CHANNELS[ch].unit!r}")
            sign = r.num("sign", 1.0)
            if sign not in (1.0, -1.0):
                raise r.err("sign", f"must be 1 or -1, got {sign}")
            frame = r.table.get("frame")
            if frame is not None and frame not in FRAMES:
                raise r.err("frame", f"must be one of {FRAMES}, got {frame!r}")
            claim(ch, f"channels.{ch}")
            scalars.append(ScalarSpec(ch, r.str("column"), unit, sign * r.num("scale", 1.0),
                                      r.num("offset", 0.0), frame))
        vectors = []
        vecs = top.table.get("vectors", {})
        if not isinstance(vecs, Mapping):
            raise LogError(f"{name}: [vectors] must be a table")
        for key, entry in vecs.items():
            r = _Reader(name, f"vectors.{key}", entry,
                        {"channels", "columns", "unit", "frame", "signs", "scale",
                         "target_frame"})
            chs = r.strs("channels", 3)
            for c in chs:
                _target_channel(r, "channels", c)
                claim(c, f"vectors.{key}")
            frames = {CHANNELS[c].frame for c in chs if c in CHANNELS}
            tf = r.str("target_frame", None, ("body", "imu", "ned"))
            if tf is None:
                if len(frames) != 1 or not frames <= {"body", "imu", "ned"}:
                    raise r.err("target_frame", "required for channels that are not standard "
                                "vector channels (body, imu or ned)")
                tf = frames.pop()
            elif frames and frames != {tf}:
                raise r.err("target_frame", f"{tf!r} differs from the channels' own {frames}")
            fr = r.str("frame")
            axes_matrix(fr, kind="world" if tf == "ned" else "body",
                        where=f"{name}: key 'vectors.{key}.frame': ")
            unit = r.unit("unit")
            if unit is not None:
                for c in chs:
                    if c in CHANNELS and parse_unit(unit).si != CHANNELS[c].unit:
                        raise r.err("unit", f"{unit!r} does not convert to {CHANNELS[c].unit!r}")
            vectors.append(VectorSpec(key, chs, r.strs("columns", 3), unit, fr,
                                      r.nums("signs", 3, (1.0, 1.0, 1.0)),
                                      r.num("scale", 1.0), tf))
        attitude = None
        if "attitude" in spec:
            r = _Reader(name, "attitude", spec["attitude"],
                        {"world", "body", "outputs", "quaternion", "euler"})
            world, body = r.str("world", "NED"), r.str("body", "FRD")
            axes_matrix(world, kind="world", where=f"{name}: key 'attitude.world': ")
            axes_matrix(body, kind="body", where=f"{name}: key 'attitude.body': ")
            outputs = r.strs("outputs", None, ("quaternion", "euler"))
            for o in outputs:
                if o not in ("quaternion", "euler"):
                    raise r.err("outputs", f"entries must be 'quaternion' or 'euler', got {o!r}")
            has_q, has_e = "quaternion" in r.table, "euler" in r.table
            if has_q == has_e:
                raise LogError(f"{name}: [attitude] needs exactly one of 'quaternion' or 'euler'")
            if has_q:
                qr = _Reader(name, "attitude.quaternion", r.table["quaternion"],
                             {"columns", "order", "rotates"})
                attitude = AttitudeSpec(
                    world, body, tuple(outputs), "quaternion", qr.strs("columns", 4),
                    order=qr.str("order", "wxyz", ("wxyz", "xyzw")),
                    rotates=qr.str("rotates", "body_to_world",
                                   ("body_to_world", "world_to_body")))
            else:
                er = _Reader(name, "attitude.euler", r.table["euler"],
                             {"columns", "sequence", "unit", "signs"})
                seq = er.str("sequence", "ZYX")
                if not (len(seq) == 3 and (seq.isupper() or seq.islower())
                        and set(seq.lower()) <= set("xyz")
                        and seq[0].lower() != seq[1].lower() != seq[2].lower()):
                    raise er.err("sequence", f"{seq!r} is not an Euler sequence such as "
                                 "'ZYX' (intrinsic) or 'xyz' (extrinsic)")
                unit = er.unit("unit", "rad")
                if parse_unit(unit).si != "rad":
                    raise er.err("unit", f"{unit!r} is not an angle unit")
                attitude = AttitudeSpec(
                    world, body, tuple(outputs), "euler", er.strs("columns", 3),
                    sequence=seq, unit=unit, signs=er.nums("signs", 3, (1.0, 1.0, 1.0)))
            for o in outputs:
                for c in (("q0", "q1", "q2", "q3") if o == "quaternion"
                          else ("phi", "theta", "psi")):
                    claim(c, "attitude")
        return cls(mapname, time, tuple(scalars), tuple(vectors), attitude, missing, keep,
                   description)

    def source_columns(self) -> tuple[str, ...]:
        """Every source column the map reads (time first)."""
        cols = [self.time.column, *(s.column for s in self.scalars)]
        for v in self.vectors:
            cols.extend(v.columns)
        if self.attitude is not None:
            cols.extend(self.attitude.columns)
        return tuple(dict.fromkeys(cols))

    # ---- application --------------------------------------------------------------
    def apply(self, raw: RawTable) -> FlightLog:
        """Map a raw table to a :class:`FlightLog` (units to SI, frames to FRD/NED).

        Raises
        ------
        LogError
            A mapped column is absent (with ``missing = "error"``), or a unit is unknown.
        """
        src = raw.source
        cols = raw.columns
        skipped: list[str] = []

        def have(names: tuple[str, ...], what: str) -> bool:
            absent = [c for c in names if c not in cols]
            if not absent:
                return True
            if self.missing == "skip":
                skipped.append(what)
                return False
            hints = "".join(
                f"; for {c!r} close columns: {', '.join(close)}"
                for c in absent
                if (close := difflib.get_close_matches(c, list(cols), n=3, cutoff=0.6))
            )
            raise LogError(
                f"{src}: column map {self.name!r}, {what}: column(s) "
                f"{', '.join(repr(c) for c in absent)} not in the file{hints}"
            )

        def unit_of(column: str, unit: str | None, what: str) -> str:
            u = unit if unit is not None else raw.units.get(column)
            if u is None:
                raise LogError(f"{src}: column map {self.name!r}, {what}: no unit for column "
                               f"{column!r} (give 'unit' in the map)")
            return u

        if not have((self.time.column,), "time"):
            raise LogError(f"{src}: column map {self.name!r}: time column "
                           f"{self.time.column!r} not in the file")
        tu = parse_unit(unit_of(self.time.column, self.time.unit, "time"),
                        where=f"{src}: time: ")
        t = tu.to_si(cols[self.time.column])
        if self.time.zero and t.size:
            t = t - t[0]
        channels: dict[str, np.ndarray] = {}
        units: dict[str, str] = {}
        frames: dict[str, str] = {}
        for s in self.scalars:
            what = f"channels.{s.channel}"
            if not have((s.column,), what):
                continue
            u = parse_unit(unit_of(s.column, s.unit, what), where=f"{src}: {what}: ")
            channels[s.channel] = u.to_si(cols[s.column] * s.scale + s.offset)
            units[s.channel] = u.si
            if s.frame is not None:
                frames[s.channel] = s.frame
        for v in self.vectors:
            what = f"vectors.{v.key}"
            if not have(v.columns, what):
                continue
            us = [parse_unit(unit_of(c, v.unit, what), where=f"{src}: {what}: ")
                  for c in v.columns]
            stack = np.stack(
                [u.to_si(cols[c] * (v.scale * sg)) for u, c, sg in zip(us, v.columns, v.signs)],
                axis=1,
            )
            A = axes_matrix(v.frame, kind="world" if v.target_frame == "ned" else "body")
            out = stack @ A.T
            for j, ch in enumerate(v.channels):
                channels[ch] = np.ascontiguousarray(out[:, j])
                units[ch] = us[j].si
                frames[ch] = v.target_frame
        if self.attitude is not None and have(self.attitude.columns, "attitude"):
            channels.update(self._attitude(raw))
        if self.keep_unmapped:
            used = {self.time.column, *(s.column for s in self.scalars)}
            for v in self.vectors:
                used.update(v.columns)
            if self.attitude is not None:
                used.update(self.attitude.columns)
            for c, values in cols.items():
                if c in used or c in channels or c == "t":
                    continue
                try:
                    _check_name(c)
                except LogError:
                    continue
                u = raw.units.get(c) or (CHANNELS[c].unit if c in CHANNELS else None)
                if u is None:
                    continue
                uu = parse_unit(u, where=f"{src}: column {c!r}: ")
                channels[c] = uu.to_si(values)
                units[c] = uu.si
        meta = {**dict(raw.meta), "column_map": self.name}
        if skipped:
            meta["column_map_skipped"] = skipped
        try:
            return FlightLog(t, channels, units=units, frames=frames, meta=meta)
        except LogError as exc:
            raise LogError(f"{src}: {exc}") from None

    def _attitude(self, raw: RawTable) -> dict[str, np.ndarray]:
        from scipy.spatial.transform import Rotation

        from ornithopter.rotations import dcm_to_euler, dcm_to_quat

        a = self.attitude
        assert a is not None
        data = np.stack([raw.columns[c] for c in a.columns], axis=1)
        n = data.shape[0]
        ok = np.isfinite(data).all(axis=1)
        Aw = axes_matrix(a.world, kind="world")
        Ab = axes_matrix(a.body, kind="body")
        R = np.empty((int(ok.sum()), 3, 3))
        if a.source == "quaternion":
            q = data[ok]
            if a.order == "xyzw":
                q = q[:, [3, 0, 1, 2]]
            norm = np.linalg.norm(q, axis=1)
            if (norm == 0).any():
                i = int(np.flatnonzero(ok)[np.argmax(norm == 0)])
                raise LogError(f"{raw.source}: column map {self.name!r}, attitude: zero "
                               f"quaternion at row {i}")
            q = q / norm[:, None]
            if a.rotates == "world_to_body":
                q = q * np.array([1.0, -1.0, -1.0, -1.0])
            if q.shape[0]:
                R = Rotation.from_quat(q, scalar_first=True).as_matrix()
        else:
            u = parse_unit(a.unit)
            ang = u.to_si(data[ok] * np.array(a.signs))
            if ang.shape[0]:
                R = Rotation.from_euler(a.sequence, ang).as_matrix()
        C = Aw @ R @ Ab.T  # C_nb = A_world R_src A_body^T
        out: dict[str, np.ndarray] = {}
        if "quaternion" in a.outputs:
            q_nb = np.full((n, 4), np.nan)
            if C.shape[0]:
                q_nb[ok] = dcm_to_quat(C)
            out.update({f"q{k}": np.ascontiguousarray(q_nb[:, k]) for k in range(4)})
        if "euler" in a.outputs:
            e = np.full((n, 3), np.nan)
            if C.shape[0]:
                e[ok] = dcm_to_euler(C)
            out.update({k: np.ascontiguousarray(e[:, j])
                        for j, k in enumerate(("phi", "theta", "psi"))})
        return out


# --------------------------------------------------------------------------------------
# loading
# --------------------------------------------------------------------------------------
def shipped_column_maps() -> tuple[str, ...]:
    """Names of the column maps shipped in ``ornithopter/data/columns``."""
    root = resources.files("ornithopter.data").joinpath("columns")
    return tuple(sorted(p.name for p in root.iterdir() if p.name.endswith(".toml")))


def column_map_path(name: str) -> Path:
    """Path of a shipped column map, by name ("crazyflie" or "crazyflie.toml")."""
    fname = name if name.endswith(".toml") else f"{name}.toml"
    root = resources.files("ornithopter.data").joinpath("columns")
    p = Path(str(root.joinpath(fname)))
    if not p.is_file():
        raise LogError(f"no shipped column map {name!r}; shipped: "
                       f"{', '.join(shipped_column_maps())}")
    return p


def load_column_map(spec: ColumnMap | Mapping[str, Any] | str | Path) -> ColumnMap:
    """Load and validate a column map.

    Parameters
    ----------
    spec : ColumnMap, dict, or path-like
        A map, its dict form, a TOML file, or the name of a shipped map
        (e.g. ``"crazyflie.toml"``; a file of that name in the working directory wins).

    Returns
    -------
    ColumnMap

    Raises
    ------
    LogError
        On a missing or malformed file (names the map and the key).
    """
    if isinstance(spec, ColumnMap):
        return spec
    if isinstance(spec, Mapping):
        return ColumnMap.from_dict(spec, name="column map (dict)")
    if not isinstance(spec, str | Path):
        raise LogError(f"columns must be a path, a shipped map name or a dict, got "
                       f"{type(spec).__name__}")
    p = Path(spec)
    if not p.is_file():
        p = column_map_path(str(spec))
    try:
        text = p.read_text(encoding="utf-8")
        data = tomllib.loads(text)
    except OSError as exc:
        raise LogError(f"{p}: cannot read column map ({exc})") from exc
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise LogError(f"{p}: column map is not valid TOML ({exc})") from exc
    return ColumnMap.from_dict(MappingProxyType(data), name=str(p))
