"""Validation of flight logs: clear :class:`~ornithopter.errors.LogError` messages.

:class:`~ornithopter.log.FlightLog` itself guarantees a finite, strictly increasing time
vector, equal lengths, no infinite values and known units. :func:`validate_log` adds the
checks that need judgement: required channels, channels that are entirely NaN, angles
and rates that look like degrees stored as radians, quaternions that are not unit, and
sample-rate jitter.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from ornithopter.errors import LogError
from ornithopter.log import CHANNELS, FlightLog, _close

__all__ = ["JitterReport", "sample_jitter", "validate_log"]

#: Largest plausible angular rate [rad/s]: 4000 deg/s, the widest common MEMS gyro range.
#: A flapping-wing vehicle's rates reach ~6 rad/s (Grauer & Hubbard: pitch rate up to
#: 5.62 rad/s), which is 322 if stored in deg/s.
MAX_RATE = 4000.0 * math.pi / 180.0


@dataclass(frozen=True)
class JitterReport:
    """Sample-time jitter of one channel.

    Attributes
    ----------
    channel : str
        The channel (its own, non-NaN sample instants).
    median_dt : float
        Median sample interval [s].
    max_jitter : float
        max |dt - median_dt| / median_dt [-].
    index : int
        Sample index (in the log) where the largest deviation ends.
    """

    channel: str
    median_dt: float
    max_jitter: float
    index: int


def sample_jitter(log: FlightLog, name: str = "t") -> JitterReport:
    """Relative sample-interval jitter of a channel's own sample instants.

    Parameters
    ----------
    log : FlightLog
        The log.
    name : str
        Channel; ``"t"`` means every row.

    Returns
    -------
    JitterReport
    """
    values = log[name]
    idx = np.arange(len(log)) if name == "t" else np.flatnonzero(np.isfinite(values))
    ts = log.t[idx]
    if ts.size < 3:
        return JitterReport(name, math.nan, 0.0, int(idx[-1]) if idx.size else 0)
    dt = np.diff(ts)
    med = float(np.median(dt))
    dev = np.abs(dt - med) / med
    k = int(np.argmax(dev))
    return JitterReport(name, med, float(dev[k]), int(idx[k + 1]))


def validate_log(
    log: FlightLog,
    *,
    source: str = "",
    required: Iterable[str] = (),
    check_degrees: bool = True,
    max_rate: float = MAX_RATE,
    max_jitter: float | None = None,
    quaternion_tol: float = 1e-3,
) -> FlightLog:
    """Check a log and raise :class:`LogError` (naming file and channel) on problems.

    Parameters
    ----------
    log : FlightLog
        The log to check.
    source : str
        File name for the messages.
    required : iterable of str
        Channels that must be present.
    check_degrees : bool
        Flag angles with |value| > 2 pi [rad] (attitude, angle of attack, wing and tail
        angles) and rates with |value| > ``max_rate`` (p, q, r, gyro) as degrees stored
        in radian units.
    max_rate : float
        Largest plausible angular rate [rad/s]; default 4000 deg/s.
    max_jitter : float, optional
        Largest allowed relative sample-interval jitter max|dt - median(dt)|/median(dt)
        [-], checked on every channel's own sample instants (so multi-rate logs are
        judged per channel). None (default) skips the check.
    quaternion_tol : float
        Allowed deviation of |q| from 1 for ``q0..q3``.

    Returns
    -------
    FlightLog
        The same log (for chaining).

    Raises
    ------
    LogError
        Missing required channels, channels entirely NaN, degrees where radians are
        expected, non-unit quaternions, jitter beyond ``max_jitter``.
    """
    if not isinstance(log, FlightLog):
        raise LogError(f"validate_log expects a FlightLog, got {type(log).__name__}")
    where = f"{source}: " if source else ""
    if isinstance(required, str):
        required = [required]
    missing = [n for n in required if n not in log]
    if missing:
        hints = "".join(_close(n, log.channels) for n in missing)
        raise LogError(
            f"{where}missing required channel(s) {', '.join(missing)}{hints} "
            f"(the log has: {', '.join(log.channels) or 'no channels'})"
        )
    for name, values in log.channels.items():
        if values.size and np.isnan(values).all():
            raise LogError(f"{where}channel {name!r} is entirely NaN (never sampled)")
    if check_degrees:
        for name, values in log.channels.items():
            info = CHANNELS.get(name)
            if info is None or not values.size:
                continue
            peak = float(np.nanmax(np.abs(values)))
            if info.kind in ("attitude", "angle", "wrapped") and peak > 2.0 * math.pi + 1e-9:
                raise LogError(
                    f"{where}channel {name!r}: |value| reaches {peak:.4g} rad > 2 pi; this "
                    "looks like degrees stored as radians (give the unit as "
                    f"'{name} [deg]' in the header or unit = \"deg\" in the column map)"
                )
            if info.kind == "rate" and peak > max_rate:
                raise LogError(
                    f"{where}channel {name!r}: |value| reaches {peak:.4g} rad/s, beyond any "
                    f"physical rate (> {max_rate:.4g} rad/s); this looks like deg/s stored "
                    f"as rad/s (give the unit as '{name} [deg/s]')"
                )
    if all(k in log for k in ("q0", "q1", "q2", "q3")):
        q = np.column_stack([log[k] for k in ("q0", "q1", "q2", "q3")])
        ok = np.isfinite(q).all(axis=1)
        if ok.any():
            err = np.abs(np.linalg.norm(q[ok], axis=1) - 1.0)
            k = int(np.argmax(err))
            if err[k] > quaternion_tol:
                i = int(np.flatnonzero(ok)[k])
                raise LogError(
                    f"{where}channels q0..q3: not a unit quaternion at sample {i} "
                    f"(t = {log.t[i]:.6g} s, | |q| - 1 | = {err[k]:.3g} > {quaternion_tol:g})"
                )
    if max_jitter is not None:
        max_jitter = float(max_jitter)
        if not max_jitter >= 0:
            raise LogError(f"max_jitter must be >= 0, got {max_jitter}")
        for name in list(log.channels) or ["t"]:
            rep = sample_jitter(log, name)
            if rep.max_jitter > max_jitter:
                raise LogError(
                    f"{where}channel {name!r}: sample-interval jitter {rep.max_jitter:.3g} "
                    f"(relative to the median interval {rep.median_dt:.6g} s, at sample "
                    f"{rep.index}, t = {log.t[rep.index]:.6g} s) exceeds max_jitter = "
                    f"{max_jitter:g}"
                )
    return log
