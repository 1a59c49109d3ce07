"""Actuator identification: the flapping drive and the tail servos (Grauer & Hubbard 2013, ch. 5).

Flapping drive
    The drive is a first-order lag from throttle to flapping frequency,
    tau df/dt = offset + gain * throttle - f (:mod:`ornithopter.actuators`). Frequency is
    not measured directly: the wing strokes are timed (stroke edges t_k at the tops of the
    wing angle, :func:`ornithopter.data.detect_strokes`), and the crank advances exactly
    one cycle per stroke, so the measured quantity is the stroke-mean frequency
    1 / (t_{k+1} - t_k) = (phi(t_{k+1}) - phi(t_k)) / (t_{k+1} - t_k), phi = ∫ f dt.
    The model integrates the lag exactly for the throttle held between log samples
    (f_{i+1} = f_c + (f_i - f_c) e^{-h/tau}, ∫ f = f_c h + (f_i - f_c) tau (1 - e^{-h/tau}),
    Ogata, "Modern Control Engineering", 5th ed., sec. 5-2) and the parameters
    (gain, offset, tau) and the initial frequency are fitted by output error
    (:func:`ornithopter.sysid.output_error`, Klein & Morelli 2006 ch. 6), started from
    an equation-error fit of df/dt = (offset + gain th - f) / tau on the stroke means.

Servo
    x'' + 2 zeta wn x' + wn^2 x = wn^2 u (Ogata sec. 5-3) from the command u and the
    measured joint angle x: equation error on Savitzky–Golay smoothed derivatives
    (x'' = wn^2 (u - x) - 2 zeta wn x', Klein & Morelli eq. 5.8) for the start, then
    output error on the exact zero-order-hold discretisation with exact sensitivities
    (:class:`ornithopter.sysid.LinearStateSpaceModel`). The rate and position limits of
    the servo are not modelled: keep the excitation inside them.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from itertools import pairwise

import numpy as np

from ornithopter.errors import IdentificationError, IllConditionedWarning, LogError
from ornithopter.sysid.oem import (
    LinearStateSpaceModel,
    Manoeuvre,
    OutputErrorResult,
    output_error,
)
from ornithopter.sysid.regression import LesqResult, format_table, lesq

__all__ = [
    "DriveIdentification",
    "ServoIdentification",
    "identify_drive",
    "identify_servo",
    "stroke_edges",
]


def _channel(log, name: str) -> tuple[np.ndarray, np.ndarray]:
    try:
        y = np.asarray(log[name], dtype=float)
    except KeyError:
        raise IdentificationError(f"the log has no channel {name!r}") from None
    t = np.asarray(log["t"], dtype=float)
    ok = np.isfinite(y)
    if ok.sum() < 4:
        raise IdentificationError(f"channel {name!r} has fewer than 4 samples")
    return t[ok], y[ok]


def stroke_edges(log, *, channel: str | None = None) -> np.ndarray:
    """Stroke edges t_k [s] (tops of the wing angle) of a log.

    Uses :func:`ornithopter.data.detect_strokes` (wing_angle_meas / wing_angle, or
    ``channel``); if that module is unavailable, the upward mean crossings of the wing
    angle shifted by a quarter period (own fallback, sub-sample by linear interpolation).
    """
    try:
        from ornithopter.data.strokes import strokes_from_wing_angle
    except ImportError:  # pragma: no cover - the data package is part of the project
        strokes_from_wing_angle = None
    names = [channel] if channel else [c for c in ("wing_angle_meas", "wing_angle")
                                       if c in log and np.any(np.isfinite(log[c]))]
    if not names:
        raise IdentificationError("the log has no wing-angle channel to time the strokes")
    t, w = _channel(log, names[0])
    if strokes_from_wing_angle is not None:
        try:
            st = strokes_from_wing_angle(t, w, channel=names[0])
        except LogError as exc:
            raise IdentificationError(f"stroke detection failed: {exc}") from None
        edges = st.t_start
        if not np.all(st.valid):
            raise IdentificationError(f"{int(np.sum(~st.valid))} invalid strokes in the log "
                                      "(gaps or collapsed flapping): trim the record")
        return np.asarray(edges, dtype=float)
    x = w - np.mean(w)  # pragma: no cover
    i = np.flatnonzero((x[:-1] < 0) & (x[1:] >= 0))  # pragma: no cover
    tc = t[i] - x[i] * (t[i + 1] - t[i]) / (x[i + 1] - x[i])  # pragma: no cover
    return tc[:-1] + 0.25 * np.diff(tc)  # pragma: no cover


class _DriveModel:
    """Output-error model of the drive: stroke-mean frequencies for θ = (gain, offset, tau)."""

    n_states = 1
    names = ("gain", "offset", "tau")

    def __init__(self, t: np.ndarray, throttle: np.ndarray, f_limits: tuple[float, float]):
        self.t = t
        self.th = np.clip(throttle, 0.0, 1.0)
        self.lo, self.hi = f_limits

    def phase(self, theta: np.ndarray, f0: float) -> np.ndarray:
        gain, offset, tau = theta
        if tau <= 0:
            return np.full(self.t.size, np.nan)
        h = np.diff(self.t)
        fc = np.clip(offset + gain * self.th[:-1], self.lo, self.hi)
        e = np.exp(-h / tau)
        n = self.t.size
        f = np.empty(n)
        f[0] = f0
        for i in range(n - 1):  # the lag is linear: a short recursion
            f[i + 1] = fc[i] + (f[i] - fc[i]) * e[i]
        dphi = fc * h + (f[:-1] - fc) * tau * (1.0 - e)
        return np.concatenate([[0.0], np.cumsum(dphi)])

    def simulate(self, theta, manoeuvre, x0=None):
        f0 = float(manoeuvre.x0[0] if x0 is None else np.asarray(x0).ravel()[0])
        phi = self.phase(np.asarray(theta, dtype=float), f0)
        a, b = manoeuvre.u[:, 0], manoeuvre.u[:, 1]
        return ((np.interp(b, self.t, phi) - np.interp(a, self.t, phi)) / (b - a))[:, None]


@dataclass(frozen=True)
class DriveIdentification:
    """Result of :func:`identify_drive`.

    Attributes
    ----------
    gain : float
        Frequency per unit throttle [Hz].
    offset : float
        Frequency at zero throttle [Hz].
    time_constant : float
        tau [s].
    std_err : ndarray (3,)
        Coloured-residual corrected Cramér–Rao bounds of (gain, offset, tau).
    f0 : float
        Estimated frequency at the start of the log [Hz].
    stroke_edges : ndarray (K + 1,)
        Stroke edges used [s].
    stroke_frequency : ndarray (K,)
        Measured stroke-mean frequencies [Hz].
    model_frequency : ndarray (K,)
        Their model values at the estimate [Hz].
    start : LesqResult
        The equation-error fit that started the search (regressors 1, throttle, f).
    oe : OutputErrorResult
        The output-error fit.
    """

    gain: float
    offset: float
    time_constant: float
    std_err: np.ndarray
    f0: float
    stroke_edges: np.ndarray
    stroke_frequency: np.ndarray
    model_frequency: np.ndarray
    start: LesqResult
    oe: OutputErrorResult

    @property
    def theta(self) -> np.ndarray:
        """(gain [Hz], offset [Hz], tau [s])."""
        return np.array([self.gain, self.offset, self.time_constant])

    def table(self) -> str:
        """SIDPAC-style table (estimate, standard error, % error, included)."""
        return _oe_table("flapping drive (output error on stroke timing)", self.oe)


def _bounds(oe: OutputErrorResult) -> np.ndarray:
    """Corrected Cramér–Rao bounds, or the white ones (with a warning) where the corrected
    covariance estimate is not positive (short records)."""
    c = oe.std_err_corrected.copy()
    bad = ~(c > 0)
    if np.any(bad):
        warnings.warn(f"coloured-residual bounds of {[oe.names[i] for i in np.flatnonzero(bad)]} "
                      "are not positive (record too short): white-residual Cramer-Rao bounds "
                      "reported instead", IllConditionedWarning, stacklevel=3)
        c[bad] = oe.std_err[bad]
    return c


def _oe_table(title: str, oe: OutputErrorResult) -> str:
    head = f"{'Parameter':<10}  {'Estimate':>13}  {'Std Error':>11}  {'% Error':>8}  In"
    lines = [title, head, "-" * len(head)]
    for n, v, s in zip(oe.names, oe.theta, _bounds(oe)):
        pct = 100 * s / abs(v) if v else math.inf
        lines.append(f"{n:<10}  {v:>13.5e}  {s:>11.4e}  {pct:>8.2f}  yes")
    lines.append("-" * len(head))
    lines.append(f"R^2 = {100 * float(oe.fit.r2[0]):.2f} %   {oe.iterations} iterations, "
                 f"{'converged' if oe.converged else 'NOT converged'}   "
                 "std err: coloured-residual corrected Cramer-Rao bounds")
    return "\n".join(lines)


def identify_drive(
    log,
    *,
    throttle: str = "throttle",
    wing_channel: str | None = None,
    edge_delay: float = 0.0,
    f_limits: tuple[float, float] = (0.0, math.inf),
    max_iter: int = 50,
) -> DriveIdentification:
    """Identify the flapping drive (gain, offset, time constant) from a flight log.

    Parameters
    ----------
    log : FlightLog
        Needs ``throttle`` [0-1] and a wing-angle channel (``wing_angle_meas`` or
        ``wing_angle``) [rad]; throttle must change (steps) for gain and offset to be
        separable.
    throttle : str, default "throttle"
        Throttle channel.
    wing_channel : str, optional
        Wing-angle channel for the stroke timing.
    edge_delay : float, default 0
        Known delay of the wing-angle measurement at the flapping frequency [s] (sensor
        delay plus the anti-alias filter's phase delay), subtracted from the stroke edges.
        An uncorrected delay d lengthens the apparent time constant by about d.
    f_limits : (float, float)
        Known frequency limits of the drive [Hz] (the command is clipped to them).
    max_iter : int, default 50
        Output-error iteration limit.

    Returns
    -------
    DriveIdentification
    """
    t_th, th = _channel(log, throttle)
    if not math.isfinite(edge_delay):
        raise IdentificationError(f"edge_delay must be finite, got {edge_delay!r}")
    edges = stroke_edges(log, channel=wing_channel) - float(edge_delay)
    edges = edges[(edges >= t_th[0]) & (edges <= t_th[-1])]
    if edges.size < 8:
        raise IdentificationError(f"only {edges.size - 1} strokes inside the throttle record: "
                                  "need at least 7")
    if np.ptp(th) < 1e-6:
        raise IdentificationError("throttle is constant: gain and offset cannot be separated")
    period = np.diff(edges)
    f_meas = 1.0 / period
    tm = 0.5 * (edges[:-1] + edges[1:])
    # equation-error start: df/dt = a0 + a1 th + a2 f at the stroke midpoints
    th_m = np.array([np.mean(th[(t_th >= a) & (t_th < b)]) if np.any((t_th >= a) & (t_th < b))
                     else np.interp(0.5 * (a + b), t_th, th) for a, b in pairwise(edges)])
    fdot = np.gradient(f_meas, tm)
    start = lesq(np.column_stack([np.ones(tm.size), th_m, f_meas]), fdot,
                 names=["a0", "a1", "a2"])
    a0, a1, a2 = start.theta
    if a2 < -1e-3:
        tau0, gain0, off0 = -1.0 / a2, -a1 / a2, -a0 / a2
    else:  # no usable dynamics in the stroke means: steady-state fit and a short lag
        ss = lesq(np.column_stack([np.ones(tm.size), th_m]), f_meas)
        off0, gain0 = ss.theta
        tau0 = 2.0 * float(np.median(period))
    if not (np.isfinite(gain0) and abs(gain0) > 1e-6):
        gain0 = 1.0
    model = _DriveModel(t_th, th, f_limits)
    man = Manoeuvre(tm, np.column_stack([edges[:-1], edges[1:]]), f_meas[:, None],
                    x0=np.array([f_meas[0]]), name="drive")
    lo = np.array([-np.inf, -np.inf, 1e-4])
    # adjacent strokes share an edge: timing errors make the residuals MA(1), so the
    # coloured-residual correction is truncated at lag 1
    oe = output_error(model, man, np.array([gain0, off0, max(tau0, 1e-3)]), estimate_x0=True,
                      bounds=(lo, np.full(3, np.inf)), max_iter=max_iter, max_lag=1)
    return DriveIdentification(
        gain=float(oe.theta[0]), offset=float(oe.theta[1]), time_constant=float(oe.theta[2]),
        std_err=_bounds(oe), f0=float(oe.x0[0][0]), stroke_edges=edges,
        stroke_frequency=f_meas, model_frequency=oe.outputs[0][:, 0].copy(), start=start,
        oe=oe,
    )


def _servo_matrices(theta):
    wn, zeta = theta
    A = np.array([[0.0, 1.0], [-wn * wn, -2.0 * zeta * wn]])
    B = np.array([[0.0], [wn * wn]])
    return A, B, np.array([[1.0, 0.0]]), np.zeros((1, 1))


@dataclass(frozen=True)
class ServoIdentification:
    """Result of :func:`identify_servo`.

    Attributes
    ----------
    natural_frequency : float
        wn [rad/s].
    damping_ratio : float
        zeta [-].
    std_err : ndarray (2,)
        Coloured-residual corrected Cramér–Rao bounds of (wn, zeta).
    equation_error : LesqResult
        The equation-error fit x'' = th1 (u - x) + th2 x' (th1 = wn^2, th2 = -2 zeta wn).
    wn_equation_error, zeta_equation_error : float
        wn [rad/s] and zeta [-] from the equation-error fit.
    oe : OutputErrorResult
        The output-error fit.
    t : ndarray (N,)
        Sample times [s].
    command, angle : ndarray (N,)
        Command and measured angle [rad].
    model_angle : ndarray (N,)
        Model angle at the estimate [rad].
    """

    natural_frequency: float
    damping_ratio: float
    std_err: np.ndarray
    equation_error: LesqResult
    wn_equation_error: float
    zeta_equation_error: float
    oe: OutputErrorResult
    t: np.ndarray
    command: np.ndarray
    angle: np.ndarray
    model_angle: np.ndarray

    def table(self) -> str:
        """SIDPAC-style tables: equation error, then output error."""
        ee = format_table(self.equation_error, title="servo equation error "
                          "(x'' = th1 (u - x) + th2 x')", included=[True, True])
        return ee + "\n\n" + _oe_table("servo output error (wn [rad/s], zeta)", self.oe)


def identify_servo(
    log,
    *,
    command: str = "elevator",
    angle: str = "tail_pitch",
    window: float | None = None,
    max_iter: int = 50,
) -> ServoIdentification:
    """Identify a servo's natural frequency and damping ratio from command and angle.

    Parameters
    ----------
    log : FlightLog
        Uniformly sampled ``command`` and ``angle`` channels [rad] (resample multi-rate
        logs first); the command is taken as held between samples.
    command, angle : str
        Channel names (``elevator`` / ``tail_pitch``, ``rudder`` / ``tail_roll``).
    window : float, optional
        Savitzky–Golay window for the equation-error derivatives [s] (default 15 samples).
    max_iter : int, default 50
        Output-error iteration limit.

    Returns
    -------
    ServoIdentification
    """
    from ornithopter.data.signal import savgol_smooth

    t = np.asarray(log["t"], dtype=float)
    for ch in (command, angle):
        if ch not in log:
            raise IdentificationError(f"the log has no channel {ch!r}")
    u = np.asarray(log[command], dtype=float)
    x = np.asarray(log[angle], dtype=float)
    ok = np.isfinite(u) & np.isfinite(x)
    t, u, x = t[ok], u[ok], x[ok]
    if t.size < 20:
        raise IdentificationError("need at least 20 samples of command and angle")
    dt = float(np.mean(np.diff(t)))
    if np.max(np.abs(np.diff(t) - dt)) > 1e-6 * dt:
        raise IdentificationError("command and angle must be uniformly sampled (resample first)")
    if np.ptp(u) < 1e-9:
        raise IdentificationError(f"command {command!r} is constant: nothing to identify")
    win = 15 * dt if window is None else float(window)
    xd = savgol_smooth(x, dt, window=win, polyorder=3, deriv=1)
    xdd = savgol_smooth(x, dt, window=win, polyorder=3, deriv=2)
    ee = lesq(np.column_stack([u - x, xd]), xdd, names=["wn^2", "-2*zeta*wn"])
    th1, th2 = ee.theta
    wn0 = math.sqrt(th1) if th1 > 0 else 2 * math.pi / (10 * dt)
    z0 = min(max(-th2 / (2 * wn0), 0.05), 3.0)
    model = LinearStateSpaceModel(_servo_matrices, n_params=2, n_states=2,
                                  names=("wn", "zeta"))
    man = Manoeuvre(t, u[:, None], x[:, None], x0=np.array([x[0], xd[0]]), name=angle)
    oe = output_error(model, man, np.array([wn0, z0]), estimate_x0=True,
                      bounds=(np.array([1e-6, 1e-6]), np.array([np.inf, np.inf])),
                      max_iter=max_iter)
    return ServoIdentification(
        natural_frequency=float(oe.theta[0]), damping_ratio=float(oe.theta[1]),
        std_err=_bounds(oe), equation_error=ee, wn_equation_error=wn0,
        zeta_equation_error=-th2 / (2 * wn0), oe=oe, t=t, command=u, angle=x,
        model_angle=oe.outputs[0][:, 0].copy(),
    )
