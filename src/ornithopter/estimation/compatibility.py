"""Data compatibility: flight-path reconstruction, sensor errors, lever arms and time skew.

Klein & Morelli, *Aircraft System Identification* (AIAA 2006), ch. 10 ("Data
compatibility"): the measured inertial data (gyros, accelerometers) are integrated through
the rigid-body kinematic equations and the result is compared with the measured outputs
(position, attitude, air data); the instrument errors (biases, scale factors, a time skew)
and the initial states are estimated by output error (maximum likelihood with the
measurement-noise covariance estimated from the residuals, Klein & Morelli §6.2, §10.2).

Kinematic model (all quantities of the fuselage reference point, DESIGN.md frames)::

    omega = (gyro - b_g) / (1 + s_g)                    gyro error model y = (1+s) x + b
    f_imu = (acc - b_a) / (1 + s_a)                     (the sensor model of sensors.py)
    f_ref = f_imu - omega_dot x r - omega x (omega x r)  lever-arm correction (rigid body,
                                                         Titterton & Weston eq. 12.10)
    q_dot = 1/2 q (x) (0, omega)                        attitude (Hamilton, q_nb)
    v_dot = C_nb f_ref + (0, 0, g)                      NED velocity (f = a - g)
    r_dot = v                                           NED position

The attitude is propagated with the two-sample coning-corrected rotation vector (Bortz
1971; Savage, *Strapdown Analytics*, §7.1.1.1), velocity with the trapezoidal rule and
position with the exact integral of a linearly varying acceleration. A common IMU time
skew tau (the IMU sample at t holds the truth at t - tau) is estimated by evaluating the
reconstructed path at t + tau.

Parameter standard errors are the Cramér–Rao bounds corrected for coloured residuals
(Morelli & Klein, J. Guidance Control Dyn. 20(6), 1997; Klein & Morelli §6.4): the
reconstruction residuals are coloured by the integrated sensor noise, so the white-noise
bound alone is optimistic. Both are reported.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from ornithopter.errors import (
    ConvergenceError,
    EstimationError,
    IllConditionedWarning,
    LogError,
)

__all__ = [
    "FlightPathReconstruction",
    "StrapdownPath",
    "TimeSkew",
    "data_compatibility",
    "lever_arm_correction",
    "reconstruct_flight_path",
    "strapdown",
    "time_skew",
    "warm",
]

G0 = 9.80665
GROUPS = ("gyro_bias", "acc_bias", "gyro_scale", "acc_scale", "delay")
_STATE_NAMES = ("dtheta0_x", "dtheta0_y", "dtheta0_z", "v0_n", "v0_e", "v0_d",
                "r0_n", "r0_e", "r0_d")
_GROUP_NAMES = {
    "gyro_bias": ("gyro_bias_x", "gyro_bias_y", "gyro_bias_z"),
    "acc_bias": ("acc_bias_x", "acc_bias_y", "acc_bias_z"),
    "gyro_scale": ("gyro_scale_x", "gyro_scale_y", "gyro_scale_z"),
    "acc_scale": ("acc_scale_x", "acc_scale_y", "acc_scale_z"),
    "delay": ("imu_delay",),
}


# --------------------------------------------------------------------------------------
# lever arm
# --------------------------------------------------------------------------------------
def lever_arm_correction(acc: ArrayLike, omega: ArrayLike, omega_dot: ArrayLike,
                         lever_arm: ArrayLike) -> np.ndarray:
    """Move accelerometer specific force from the sensor location to the reference point.

    f_ref = f_s − ω̇ × r − ω × (ω × r), the rigid-body relation between the accelerations of
    two points of one body (Titterton & Weston, *Strapdown Inertial Navigation
    Technology*, 2nd ed., eq. 12.10; Grauer & Hubbard 2013, ch. 3; Klein & Morelli §10.1).

    Parameters
    ----------
    acc : array_like, shape (N, 3)
        Specific force measured at the sensor, body axes [m/s²].
    omega : array_like, shape (N, 3)
        Body angular velocity [rad/s].
    omega_dot : array_like, shape (N, 3)
        Its time derivative [rad/s²].
    lever_arm : array_like, shape (3,)
        Sensor position relative to the reference point, body axes [m].

    Returns
    -------
    numpy.ndarray, shape (N, 3)
        Specific force at the reference point [m/s²].
    """
    a = np.atleast_2d(np.asarray(acc, dtype=float))
    w = np.atleast_2d(np.asarray(omega, dtype=float))
    wd = np.atleast_2d(np.asarray(omega_dot, dtype=float))
    r = np.asarray(lever_arm, dtype=float)
    if r.shape != (3,) or a.ndim != 2 or a.shape[1] != 3 or w.shape != a.shape \
            or wd.shape != a.shape:
        raise EstimationError("acc, omega and omega_dot must be (N, 3) and lever_arm (3,)")
    return a - np.cross(wd, r) - np.cross(w, np.cross(w, r))


# --------------------------------------------------------------------------------------
# time skew
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TimeSkew:
    """Result of :func:`time_skew`.

    Attributes
    ----------
    delay : float
        Delay [s] of ``y`` relative to ``x``: y(t) ≈ x(t − delay).
    correlation : float
        Normalised cross-correlation at the delay [-] (1 = identical shapes).
    integer_lag : int
        Lag [samples] of the cross-correlation peak before refinement.
    dt : float
        Sample period [s] of the common grid.
    """

    delay: float
    correlation: float
    integer_lag: int
    dt: float


def _finite_pair(t, x, y):
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.ndim != 1 or x.shape != t.shape or y.shape != t.shape:
        raise EstimationError("t, x and y must be 1-D arrays of the same length")
    return t, x, y


def time_skew(t: ArrayLike, x: ArrayLike, y: ArrayLike, *, max_delay: float = 0.1,
              t_y: ArrayLike | None = None) -> TimeSkew:
    """Time skew between two channels by cross-correlation with sub-sample refinement.

    The integer lag maximising the cross-correlation of the mean-removed signals is found
    by FFT; it is refined by maximising the normalised correlation of ``y`` with a cubic
    spline of ``x`` shifted by a continuous delay (Brent's method within ±1 sample of the
    peak). The correlation method for time-skew estimation between channels is that of
    Klein & Morelli §10.3 (data with time skews); the spline refinement avoids the bias of
    a parabola fitted to three correlation samples.

    Parameters
    ----------
    t : array_like, shape (N,)
        Times of ``x`` [s] (uniform where ``x`` is finite).
    x, y : array_like, shape (N,)
        Reference channel and delayed channel (NaN = not sampled).
    max_delay : float
        Largest |delay| searched [s].
    t_y : array_like, optional
        Times of ``y`` when they differ from ``t``.

    Returns
    -------
    TimeSkew

    Raises
    ------
    EstimationError
        Too few samples, constant signals, or a non-uniform grid.
    """
    from scipy.interpolate import CubicSpline
    from scipy.optimize import minimize_scalar

    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    ty = t if t_y is None else np.asarray(t_y, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.ndim != 1 or x.shape != t.shape or y.shape != ty.shape:
        raise EstimationError("t, x (and t_y, y) must be 1-D arrays of matching lengths")
    if not (np.isfinite(max_delay) and max_delay > 0):
        raise EstimationError(f"max_delay must be positive, got {max_delay!r}")
    fx = np.isfinite(x)
    fy = np.isfinite(y)
    tx, xv = t[fx], x[fx]
    tyv, yv = ty[fy], y[fy]
    if tx.size < 16 or tyv.size < 16:
        raise EstimationError("time_skew needs at least 16 finite samples of each channel")
    d = np.diff(tx)
    dt = float(np.median(d))
    if np.max(np.abs(d - dt)) > 1e-6 * dt + 1e-12:
        raise EstimationError("time_skew: the reference channel x must be sampled uniformly")
    if np.std(xv) == 0 or np.std(yv) == 0:
        raise EstimationError("time_skew: a channel is constant (no correlation to find)")
    spline = CubicSpline(tx, xv)
    # y on the x grid for the coarse search
    yg = np.interp(tx, tyv, yv, left=np.nan, right=np.nan)
    ok = np.isfinite(yg)
    xa = xv - xv.mean()
    ya = np.where(ok, yg - np.nanmean(yg), 0.0)
    n = tx.size
    nfft = 1 << (2 * n - 1).bit_length()
    cc = np.fft.irfft(np.fft.rfft(ya, nfft) * np.conj(np.fft.rfft(xa, nfft)), nfft)
    kmax = max(1, min(math.ceil(max_delay / dt), n - 2))
    lags = np.arange(-kmax, kmax + 1)
    c = cc[lags % nfft]
    k0 = int(lags[int(np.argmax(c))])

    def ncorr(delay: float) -> float:
        ts = tyv - delay
        m = (ts >= tx[0]) & (ts <= tx[-1])
        if np.count_nonzero(m) < 16:
            return 0.0
        xs = spline(ts[m])
        a = xs - xs.mean()
        b = yv[m] - yv[m].mean()
        den = math.sqrt(float(a @ a) * float(b @ b))
        return float(a @ b) / den if den > 0 else 0.0

    lo, hi = (k0 - 1) * dt, (k0 + 1) * dt
    res = minimize_scalar(lambda s: -ncorr(s), bounds=(lo, hi), method="bounded",
                          options={"xatol": 1e-4 * dt})
    return TimeSkew(delay=float(res.x), correlation=float(-res.fun), integer_lag=k0, dt=dt)


# --------------------------------------------------------------------------------------
# strapdown kernel
# --------------------------------------------------------------------------------------
@njit(cache=True)
def _strapdown_k(t, omega, f, q0, v0, r0, g):  # pragma: no cover - compiled
    n = t.size
    Q = np.empty((n, 4))
    V = np.empty((n, 3))
    R = np.empty((n, 3))
    A = np.empty((n, 3))
    q = q0.copy()
    Q[0] = q
    V[0] = v0
    R[0] = r0
    for k in range(n):
        if k > 0:
            h = t[k] - t[k - 1]
            a0 = h * omega[k - 1]
            a1 = h * omega[k]
            # Bortz two-sample coning: dth = (a0 + a1)/2 + (a0 x a1)/12
            dx = 0.5 * (a0[0] + a1[0]) + (a0[1] * a1[2] - a0[2] * a1[1]) / 12.0
            dy = 0.5 * (a0[1] + a1[1]) + (a0[2] * a1[0] - a0[0] * a1[2]) / 12.0
            dz = 0.5 * (a0[2] + a1[2]) + (a0[0] * a1[1] - a0[1] * a1[0]) / 12.0
            th = math.sqrt(dx * dx + dy * dy + dz * dz)
            if th > 1e-12:
                s = math.sin(0.5 * th) / th
            else:
                s = 0.5 - th * th / 48.0
            e0, e1, e2, e3 = math.cos(0.5 * th), s * dx, s * dy, s * dz
            p0, p1, p2, p3 = q[0], q[1], q[2], q[3]
            q[0] = p0 * e0 - p1 * e1 - p2 * e2 - p3 * e3
            q[1] = p0 * e1 + p1 * e0 + p2 * e3 - p3 * e2
            q[2] = p0 * e2 - p1 * e3 + p2 * e0 + p3 * e1
            q[3] = p0 * e3 + p1 * e2 - p2 * e1 + p3 * e0
            nq = math.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2)
            for i in range(4):
                q[i] /= nq
            Q[k] = q
        q0_, q1, q2, q3 = q[0], q[1], q[2], q[3]
        fx, fy, fz = f[k, 0], f[k, 1], f[k, 2]
        A[k, 0] = ((1 - 2 * (q2 * q2 + q3 * q3)) * fx + 2 * (q1 * q2 - q0_ * q3) * fy
                   + 2 * (q1 * q3 + q0_ * q2) * fz)
        A[k, 1] = (2 * (q1 * q2 + q0_ * q3) * fx + (1 - 2 * (q1 * q1 + q3 * q3)) * fy
                   + 2 * (q2 * q3 - q0_ * q1) * fz)
        A[k, 2] = (2 * (q1 * q3 - q0_ * q2) * fx + 2 * (q2 * q3 + q0_ * q1) * fy
                   + (1 - 2 * (q1 * q1 + q2 * q2)) * fz + g)
        if k > 0:
            h = t[k] - t[k - 1]
            for i in range(3):
                V[k, i] = V[k - 1, i] + 0.5 * h * (A[k - 1, i] + A[k, i])
                R[k, i] = R[k - 1, i] + h * V[k - 1, i] + h * h * (2.0 * A[k - 1, i]
                                                                   + A[k, i]) / 6.0
    return Q, V, R, A


def warm() -> None:
    """Compile the strapdown kernel (``make warm``)."""
    t = np.arange(3) * 0.01
    z = np.zeros((3, 3))
    _strapdown_k(t, z, z, np.array([1.0, 0, 0, 0]), np.zeros(3), np.zeros(3), G0)


@dataclass(frozen=True)
class StrapdownPath:
    """Result of :func:`strapdown`: q_nb (N, 4), NED velocity and position of the
    reference point [m/s], [m], and its NED acceleration [m/s²] at the times ``t``."""

    t: np.ndarray
    q: np.ndarray
    velocity_ned: np.ndarray
    position: np.ndarray
    acceleration_ned: np.ndarray


def strapdown(t: ArrayLike, omega: ArrayLike, specific_force: ArrayLike, *, q0: ArrayLike,
              v0: ArrayLike = (0.0, 0.0, 0.0), r0: ArrayLike = (0.0, 0.0, 0.0),
              gravity: float = G0) -> StrapdownPath:
    """Integrate the kinematic equations from body rates and reference-point specific force.

    Parameters
    ----------
    t : array_like, shape (N,)
        Strictly increasing times [s].
    omega : array_like, shape (N, 3)
        Body angular velocity [rad/s].
    specific_force : array_like, shape (N, 3)
        Specific force at the reference point, body axes [m/s²].
    q0 : array_like, shape (4,)
        Initial q_nb.
    v0, r0 : array_like, shape (3,)
        Initial NED velocity [m/s] and position [m].
    gravity : float
        [m/s²].

    Returns
    -------
    StrapdownPath
        (module docstring for the integration scheme).
    """
    tt = np.ascontiguousarray(t, dtype=float)
    w = np.ascontiguousarray(omega, dtype=float)
    f = np.ascontiguousarray(specific_force, dtype=float)
    qq = np.asarray(q0, dtype=float)
    if tt.ndim != 1 or tt.size < 2 or np.any(np.diff(tt) <= 0) or not np.all(np.isfinite(tt)):
        raise EstimationError("t must be finite and strictly increasing (at least 2 samples)")
    if w.shape != (tt.size, 3) or f.shape != (tt.size, 3):
        raise EstimationError("omega and specific_force must be (N, 3)")
    if not (np.all(np.isfinite(w)) and np.all(np.isfinite(f))):
        raise EstimationError("omega and specific_force must be finite")
    if qq.shape != (4,) or not np.isfinite(np.linalg.norm(qq)) or np.linalg.norm(qq) == 0:
        raise EstimationError("q0 must be a non-zero quaternion (4,)")
    Q, V, R, A = _strapdown_k(tt, w, f, qq / np.linalg.norm(qq),
                              np.asarray(v0, dtype=float).reshape(3).copy(),
                              np.asarray(r0, dtype=float).reshape(3).copy(), float(gravity))
    Q = Q * np.where(Q[:, :1] < 0, -1.0, 1.0)
    return StrapdownPath(tt, Q, V, R, A)


# --------------------------------------------------------------------------------------
# flight-path reconstruction (output error)
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class FlightPathReconstruction:
    """Result of :func:`reconstruct_flight_path`.

    Attributes
    ----------
    t : numpy.ndarray, shape (N,)
        IMU sample times [s].
    q, velocity_ned, position : numpy.ndarray
        Reconstructed q_nb (N, 4), NED velocity [m/s] (N, 3) and position [m] (N, 3) of
        the reference point, at the times ``t - delay``.
    omega : numpy.ndarray, shape (N, 3)
        Corrected body rates [rad/s].
    specific_force : numpy.ndarray, shape (N, 3)
        Corrected specific force at the reference point [m/s²] (lever arm removed).
    names : tuple of str
        Estimated parameters, in order.
    theta : numpy.ndarray
        Estimates (rad, m/s, m, rad/s, m/s², -, s as the names say).
    std_error : numpy.ndarray
        Reported standard errors: the white-measurement-noise Cramér–Rao bound plus the
        covariance of the sensor white noise propagated through the linearised estimator
        (``std_error_coloured`` when ``n_monte_carlo=0``).
    std_error_crb : numpy.ndarray
        White-residual Cramér–Rao bounds.
    std_error_coloured : numpy.ndarray
        Cramér–Rao bounds corrected for coloured residuals (Morelli & Klein 1997), for
        comparison: over a short record they underestimate the effect of the integrated
        sensor noise (by about ten times on the gyro biases of the default flight).
    gyro_noise, acc_noise : numpy.ndarray, shape (3,)
        White-noise 1σ per sample used for ``std_error`` [rad/s], [m/s²] (given, or
        estimated from the fourth differences of the IMU signals).
    cov : numpy.ndarray
        Covariance behind ``std_error``.
    gyro_bias, acc_bias, gyro_scale, acc_scale : numpy.ndarray, shape (3,)
        Sensor errors (zero when not estimated) [rad/s], [m/s²], [-], [-].
    gyro_bias_std, acc_bias_std, gyro_scale_std, acc_scale_std : numpy.ndarray, shape (3,)
        Their corrected standard errors (NaN when not estimated).
    delay, delay_std : float
        IMU time skew relative to the references [s] and its standard error.
    noise_std : Mapping[str, numpy.ndarray]
        Residual RMS per output and component (the estimated noise levels).
    iterations : int
    cost : float
        Final negative log-likelihood cost ½ Σ vᵀ R⁻¹ v.
    condition_number : float
        Of the scaled information matrix.
    """

    t: np.ndarray
    q: np.ndarray
    velocity_ned: np.ndarray
    position: np.ndarray
    omega: np.ndarray
    specific_force: np.ndarray
    names: tuple[str, ...]
    theta: np.ndarray
    std_error: np.ndarray
    std_error_crb: np.ndarray
    std_error_coloured: np.ndarray
    cov: np.ndarray
    gyro_noise: np.ndarray
    acc_noise: np.ndarray
    gyro_bias: np.ndarray
    acc_bias: np.ndarray
    gyro_scale: np.ndarray
    acc_scale: np.ndarray
    gyro_bias_std: np.ndarray
    acc_bias_std: np.ndarray
    gyro_scale_std: np.ndarray
    acc_scale_std: np.ndarray
    delay: float
    delay_std: float
    noise_std: Mapping[str, np.ndarray]
    iterations: int
    cost: float
    condition_number: float

    def parameter(self, name: str) -> tuple[float, float]:
        """(estimate, corrected standard error) of the parameter ``name``."""
        i = self.names.index(name)
        return float(self.theta[i]), float(self.std_error[i])


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a0, a1, a2, a3 = np.moveaxis(a, -1, 0)
    b0, b1, b2, b3 = np.moveaxis(b, -1, 0)
    return np.stack([a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
                     a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
                     a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
                     a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0], axis=-1)


def _qexp(rv: np.ndarray) -> np.ndarray:
    th = float(np.linalg.norm(rv))
    s = math.sin(0.5 * th) / th if th > 1e-12 else 0.5
    return np.array([math.cos(0.5 * th), *(s * np.asarray(rv))])


def _reference(name, ref, n_cols):
    if isinstance(ref, Mapping):
        raise EstimationError(f"{name} must be a (t, values) pair or a (t, values, sigma) "
                              "tuple, not a mapping")
    if len(ref) not in (2, 3):
        raise EstimationError(f"{name} must be (t, values) or (t, values, sigma)")
    tr = np.asarray(ref[0], dtype=float)
    vr = np.asarray(ref[1], dtype=float)
    if vr.ndim == 1:
        vr = vr[:, None]
    if tr.ndim != 1 or vr.shape != (tr.size, n_cols):
        raise EstimationError(f"{name}: values must be ({tr.size}, {n_cols}) for {tr.size} "
                              "times")
    ok = np.all(np.isfinite(vr), axis=1) & np.isfinite(tr)
    if np.count_nonzero(ok) < 10:
        raise EstimationError(f"{name}: fewer than 10 finite samples")
    return tr[ok], vr[ok]


def _autocorr(v: np.ndarray, max_lag: int) -> np.ndarray:
    n = v.size
    nfft = 1 << (2 * n - 1).bit_length()
    f = np.fft.rfft(v, nfft)
    r = np.fft.irfft(f * np.conj(f), nfft)[:n] / n
    r[max_lag + 1:] = 0.0
    return r


def _toeplitz_apply(r: np.ndarray, x: np.ndarray) -> np.ndarray:
    n = x.shape[0]
    full = np.concatenate([r[:0:-1], r])
    nfft = 1 << (3 * n - 2).bit_length()
    y = np.fft.irfft(np.fft.rfft(full, nfft)[:, None] * np.fft.rfft(x, nfft, axis=0), nfft,
                     axis=0)
    return y[n - 1: 2 * n - 1]


def _noise_level(given: Any, x: np.ndarray, name: str) -> np.ndarray:
    if given is None:
        d4 = np.diff(x, n=4, axis=0)
        mad = np.median(np.abs(d4 - np.median(d4, axis=0)), axis=0)
        return 1.4826 * mad / math.sqrt(70.0)
    arr = np.broadcast_to(np.asarray(given, dtype=float), (3,)).copy()
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise EstimationError(f"{name} must be non-negative, got {given!r}")
    return arr


def reconstruct_flight_path(
    t: ArrayLike,
    gyro: ArrayLike,
    acc: ArrayLike,
    *,
    position: Sequence[Any] | None = None,
    attitude: Sequence[Any] | None = None,
    velocity_ned: Sequence[Any] | None = None,
    airspeed: Sequence[Any] | None = None,
    lever_arm: ArrayLike = (0.0, 0.0, 0.0),
    estimate: Sequence[str] = ("gyro_bias", "acc_bias"),
    gravity: float = G0,
    max_iter: int = 30,
    tol: float = 1e-5,
    max_lag: int | None = None,
    gyro_noise: ArrayLike | None = None,
    acc_noise: ArrayLike | None = None,
    max_delay: float = 0.1,
    n_monte_carlo: int = 200,
    seed: int | np.random.Generator = 0,
) -> FlightPathReconstruction:
    """Flight-path reconstruction with instrument-error estimation (output error).

    The kinematic equations (module docstring) are integrated from the gyros and
    accelerometers; the initial attitude, velocity and position and the chosen instrument
    errors are estimated by Gauss–Newton (Levenberg–Marquardt damped) minimisation of
    ½ Σ vᵀ R⁻¹ v over the reference outputs, with R the diagonal noise covariance
    re-estimated from the residuals at each iteration (Klein & Morelli §6.2 and §10.2).
    Sensitivities are central differences.

    Parameters
    ----------
    t : array_like, shape (N,)
        IMU sample times [s].
    gyro : array_like, shape (N, 3)
        Measured body rates [rad/s].
    acc : array_like, shape (N, 3)
        Measured specific force at the IMU [m/s²].
    position : (t, values (M, 3)), optional
        NED position references of the reference point [m] (e.g. motion capture, GNSS).
    attitude : (t, values (M, 4)), optional
        q_nb references (e.g. a vision system or a smoothed attitude estimate).
    velocity_ned : (t, values (M, 3)), optional
        NED velocity references [m/s].
    airspeed : (t, values (M,)), optional
        Airspeed references [m/s] (still air assumed: |v|).
    lever_arm : array_like, shape (3,)
        IMU location relative to the reference point, body axes [m]
        (:func:`lever_arm_correction` is applied inside the model).
    estimate : sequence of str
        Instrument-error groups among ``"gyro_bias"``, ``"acc_bias"``, ``"gyro_scale"``,
        ``"acc_scale"``, ``"delay"`` (a common IMU time skew), or single parameters such
        as ``"gyro_scale_y"`` (a scale factor is observable only on an axis the flight
        excites: in symmetric level flight not gyro x/z or accelerometer y). The initial
        states are always estimated.
    gravity : float
        [m/s²].
    max_iter : int
        Iteration limit.
    tol : float
        Convergence when the relative cost decrease of a step is below ``tol`` and the
        noise variances change by less than 10 ``tol`` (relative), or when every
        parameter step is below 1e-3 (white) standard errors (Klein & Morelli §6.2.2).
    max_lag : int, optional
        Truncation lag [samples] of the residual autocorrelation for the coloured-residual
        correction (default: 4 √M).
    gyro_noise, acc_noise : float or array_like (3,), optional
        White-noise 1σ per sample of the gyro [rad/s] and accelerometer [m/s²] (e.g. the
        sensor data sheet or the vehicle's ``[[sensors]]``); default: estimated from the
        data as std(Δ⁴x)/√70 (the fourth difference of white noise has variance 70σ²;
        robust MAD scale), valid when the signal's own fourth difference is small, i.e.
        its content lies well below a sixth of the sample rate. The standard errors are
        the white-measurement-noise Cramér–Rao bound plus the covariance of the integrated
        sensor noise, propagated through the linearised estimator by ``n_monte_carlo``
        seeded draws.
    max_delay : float
        Largest IMU time skew admitted [s] when ``"delay"`` is estimated; references
        within it of either end of the IMU record are not used.
    n_monte_carlo : int
        Draws for the sensor-noise covariance (0: use the coloured-residual correction).
    seed : int or numpy.random.Generator
        Randomness of those draws.

    Returns
    -------
    FlightPathReconstruction

    Raises
    ------
    EstimationError
        Bad shapes, no references, unknown groups.
    ConvergenceError
        No convergence within ``max_iter`` (reports the last step in σ and the cost).

    Warns
    -----
    IllConditionedWarning
        When the scaled information matrix has a condition number above 1e10 (the
        references do not separate the parameters).
    """
    tt = np.asarray(t, dtype=float)
    wm = np.asarray(gyro, dtype=float)
    am = np.asarray(acc, dtype=float)
    if tt.ndim != 1 or wm.shape != (tt.size, 3) or am.shape != (tt.size, 3):
        raise EstimationError("t must be (N,), gyro and acc (N, 3)")
    ok = np.isfinite(tt) & np.all(np.isfinite(wm), axis=1) & np.all(np.isfinite(am), axis=1)
    tt, wm, am = tt[ok], wm[ok], am[ok]
    if tt.size < 20 or np.any(np.diff(tt) <= 0):
        raise EstimationError("need at least 20 IMU samples at strictly increasing times")
    r_arm = np.asarray(lever_arm, dtype=float)
    if r_arm.shape != (3,):
        raise EstimationError("lever_arm must have shape (3,)")
    single = {n: g for g, ns in _GROUP_NAMES.items() for n in ns}
    bad = [g for g in estimate if g not in GROUPS and g not in single]
    if bad:
        raise EstimationError(f"unknown estimate name(s) {bad} (known: {', '.join(GROUPS)} "
                              f"or single parameters such as 'gyro_scale_y')")
    chosen = {n for g in estimate for n in (_GROUP_NAMES[g] if g in GROUPS else (g,))}
    est = tuple(g for g in GROUPS if any(n in chosen for n in _GROUP_NAMES[g]))
    refs: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for name, ref, k in (("position", position, 3), ("attitude", attitude, 4),
                         ("velocity_ned", velocity_ned, 3), ("airspeed", airspeed, 1)):
        if ref is not None:
            refs[name] = _reference(name, ref, k)
    if not refs:
        raise EstimationError("reconstruct_flight_path needs at least one reference output "
                              "(position, attitude, velocity_ned or airspeed)")
    if not (np.isfinite(max_delay) and max_delay > 0):
        raise EstimationError(f"max_delay must be positive, got {max_delay!r}")
    margin = max_delay if "delay" in est else 0.0
    for name, (tr, vr) in list(refs.items()):
        # references that the (shifted) reconstruction covers for every admissible skew
        m = (tr >= tt[0] + margin) & (tr <= tt[-1] - margin)
        if np.count_nonzero(m) < 10:
            raise EstimationError(f"{name}: fewer than 10 reference samples inside the IMU "
                                  f"record [{tt[0]:.6g}, {tt[-1]:.6g}] s")
        refs[name] = (tr[m], vr[m])
    if "attitude" in refs:
        qa = refs["attitude"][1]
        refs["attitude"] = (refs["attitude"][0], qa / np.linalg.norm(qa, axis=1, keepdims=True))

    # parameter layout
    names = list(_STATE_NAMES)
    for g in GROUPS:
        names += [n for n in _GROUP_NAMES[g] if n in chosen]
    idx = {n: i for i, n in enumerate(names)}
    p = len(names)

    # initial guess: attitude from the first attitude reference (else level, heading 0),
    # velocity and position from the position references
    q_ref0 = np.array([1.0, 0.0, 0.0, 0.0])
    if "attitude" in refs:
        ta, qa = refs["attitude"]
        q_ref0 = np.array([np.interp(tt[0], ta, qa[:, i]) for i in range(4)])
        q_ref0 /= np.linalg.norm(q_ref0)
    theta = np.zeros(p)
    if "position" in refs:
        tp, rp = refs["position"]
        m = tp <= tp[0] + max(1.0, 0.1 * (tp[-1] - tp[0]))
        for i in range(3):
            c = np.polyfit(tp[m] - tt[0], rp[m, i], 1) if np.count_nonzero(m) > 2 else \
                (0.0, rp[0, i])
            theta[3 + i], theta[6 + i] = c[0], c[1]
    elif "velocity_ned" in refs:
        tv, vv = refs["velocity_ned"]
        theta[3:6] = [np.interp(tt[0], tv, vv[:, i]) for i in range(3)]
    elif "airspeed" in refs:
        tv, vv = refs["airspeed"]
        c = _qmul(_qmul(q_ref0, np.array([0.0, 1.0, 0.0, 0.0])), q_ref0 * [1, -1, -1, -1])
        theta[3:6] = float(np.interp(tt[0], tv, vv[:, 0])) * c[1:]

    def vec3(th, group):
        return np.array([th[idx[n]] if n in idx else 0.0 for n in _GROUP_NAMES[group]])

    def simulate(th, dw=None, da=None):
        bg, ba = vec3(th, "gyro_bias"), vec3(th, "acc_bias")
        sg, sa = vec3(th, "gyro_scale"), vec3(th, "acc_scale")
        w = (wm - bg if dw is None else wm + dw - bg) / (1.0 + sg)
        wd = np.gradient(w, tt, axis=0)
        f = lever_arm_correction((am - ba if da is None else am + da - ba) / (1.0 + sa), w,
                                 wd, r_arm)
        q0 = _qmul(q_ref0, _qexp(th[0:3]))
        Q, V, R, _ = _strapdown_k(np.ascontiguousarray(tt), np.ascontiguousarray(w),
                                  np.ascontiguousarray(f), q0, th[3:6].copy(),
                                  th[6:9].copy(), float(gravity))
        return Q, V, R, w, f

    def outputs(th, dw=None, da=None):
        Q, V, R, _w, _f = simulate(th, dw, da)
        tau = float(th[idx["imu_delay"]]) if "imu_delay" in idx else 0.0
        res = {}
        for name, (tr, vr) in refs.items():
            ts = tr + tau  # the IMU sample at t holds the truth at t - tau
            if name == "position":
                yh = np.column_stack([np.interp(ts, tt, R[:, i]) for i in range(3)])
                res[name] = vr - yh
            elif name == "velocity_ned":
                yh = np.column_stack([np.interp(ts, tt, V[:, i]) for i in range(3)])
                res[name] = vr - yh
            elif name == "airspeed":
                vh = np.column_stack([np.interp(ts, tt, V[:, i]) for i in range(3)])
                res[name] = vr - np.linalg.norm(vh, axis=1, keepdims=True)
            else:
                qh = np.column_stack([np.interp(ts, tt, Q[:, i]) for i in range(4)])
                qh /= np.linalg.norm(qh, axis=1, keepdims=True)
                dq = _qmul(qh * np.array([1.0, -1.0, -1.0, -1.0]), vr)
                res[name] = 2.0 * dq[:, 1:] * np.sign(dq[:, :1] + 1e-300)
        return res

    def stack(res):
        return np.concatenate([res[k].T.ravel() for k in refs])

    steps = np.empty(p)
    for n, i in idx.items():
        steps[i] = {"d": 1e-6, "v": 1e-5, "r": 1e-5, "g": 1e-6, "a": 1e-5,
                    "i": 1e-5}[n[0]] if not n.endswith(("scale_x", "scale_y", "scale_z")) \
            else 1e-6

    def weights(res):
        w = {}
        for k, v in res.items():
            s2 = np.mean(v**2, axis=0)
            w[k] = 1.0 / np.maximum(s2, 1e-30)
        return w

    def wvec(w, res):
        return np.concatenate([np.repeat(w[k], res[k].shape[0]) for k in refs])

    def cost(res, w):
        return 0.5 * sum(float(np.sum(res[k] ** 2 * w[k])) for k in refs)

    def jacobian(th):
        cols = []
        for i in range(p):
            e = np.zeros(p)
            e[i] = steps[i]
            cols.append((stack(outputs(th + e)) - stack(outputs(th - e))) / (2 * steps[i]))
        return np.column_stack(cols)  # d(residual)/d(theta)

    res = outputs(theta)
    w = weights(res)
    lam = 1e-3
    converged = False
    it = 0
    last_step = np.inf
    while it < max_iter:
        it += 1
        v = stack(res)
        S = jacobian(theta)  # sensitivities of the residuals
        wv = wvec(w, res)
        M = S.T @ (S * wv[:, None])
        grad = S.T @ (wv * v)
        dsc = np.sqrt(np.maximum(np.diag(M), 1e-300))
        c0 = cost(res, w)
        while True:
            Ms = M / np.outer(dsc, dsc) + lam * np.eye(p)
            step = -np.linalg.solve(Ms, grad / dsc) / dsc
            res_new = outputs(theta + step)
            if cost(res_new, w) <= c0:
                break
            if lam > 1e8:  # no descent along any damped step: at the minimum
                step = np.zeros(p)
                res_new = res
                break
            lam *= 10.0
        lam = max(lam / 10.0, 1e-9)
        theta = theta + step
        decrease = (c0 - cost(res_new, w)) / c0
        res = res_new
        w_new = weights(res)
        dw = max(float(np.max(np.abs(np.log(w_new[k] / w[k])))) for k in refs)
        w = w_new
        last_step = float(np.max(np.abs(step) * dsc))  # step in (white) standard errors
        if last_step < 1e-3 or (abs(decrease) < tol and dw < 10 * tol):
            converged = True
            break
    if "imu_delay" in idx and abs(theta[idx["imu_delay"]]) > max_delay:
        raise EstimationError(f"estimated IMU time skew {theta[idx['imu_delay']]:.4g} s "
                              f"exceeds max_delay = {max_delay} s")
    if not converged:
        raise ConvergenceError(f"flight-path reconstruction did not converge in {max_iter} "
                               f"iterations (last step {last_step:.3g} standard errors, cost "
                               f"{cost(res, w):.6g})", residual=last_step, iterations=it,
                               last=theta)
    # covariance at the solution (Klein & Morelli eq. 6.60; Morelli & Klein 1997)
    S = jacobian(theta)
    wv = wvec(w, res)
    M = S.T @ (S * wv[:, None])
    dsc = np.sqrt(np.diag(M))
    Ms = M / np.outer(dsc, dsc)
    cond = float(np.linalg.cond(Ms))
    if cond > 1e10:
        warnings.warn(f"reconstruct_flight_path: information matrix condition number "
                      f"{cond:.3g}: the references do not separate the parameters",
                      IllConditionedWarning, stacklevel=2)
    Minv = np.linalg.inv(Ms) / np.outer(dsc, dsc)
    middle = np.zeros((p, p))
    row = 0
    for k in refs:
        v = res[k]
        mlen = v.shape[0]
        lag = max_lag if max_lag is not None else int(4 * math.sqrt(mlen))
        lag = min(lag, mlen - 1)
        for j in range(v.shape[1]):
            sj = S[row: row + mlen] * w[k][j]
            r = _autocorr(v[:, j], lag)
            middle += sj.T @ _toeplitz_apply(r, sj)
            row += mlen
    middle = 0.5 * (middle + middle.T)
    cov_coloured = Minv @ middle @ Minv
    # linearised Monte Carlo of the sensor white noise through the estimator:
    # dtheta = -M^-1 S^T W dv(n) (the noise integrates into coloured, non-stationary
    # residuals that the autocorrelation correction underestimates over a short record)
    sg_n = _noise_level(gyro_noise, wm, "gyro_noise")
    sa_n = _noise_level(acc_noise, am, "acc_noise")
    if n_monte_carlo > 0:
        rng = np.random.default_rng(seed)
        base = stack(res)
        gain = Minv @ (S.T * wv)
        draws = np.empty((n_monte_carlo, p))
        for j in range(n_monte_carlo):
            dv = stack(outputs(theta, sg_n * rng.standard_normal(wm.shape),
                               sa_n * rng.standard_normal(am.shape))) - base
            draws[j] = -gain @ dv
        cov = Minv + draws.T @ draws / n_monte_carlo
    else:
        cov = cov_coloured
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    se_coloured = np.sqrt(np.maximum(np.diag(cov_coloured), 0.0))
    se_crb = np.sqrt(np.maximum(np.diag(Minv), 0.0))
    Q, V, R, wc, fc = simulate(theta)
    Q = Q * np.where(Q[:, :1] < 0, -1.0, 1.0)

    def group(g, arr, missing):
        return np.array([arr[idx[n]] if n in idx else missing for n in _GROUP_NAMES[g]])

    has_d = "imu_delay" in idx
    return FlightPathReconstruction(
        t=tt, q=Q, velocity_ned=V, position=R, omega=wc, specific_force=fc,
        names=tuple(names), theta=theta, std_error=se, std_error_crb=se_crb,
        std_error_coloured=se_coloured, cov=cov,
        gyro_noise=sg_n, acc_noise=sa_n,
        gyro_bias=group("gyro_bias", theta, 0.0), acc_bias=group("acc_bias", theta, 0.0),
        gyro_scale=group("gyro_scale", theta, 0.0), acc_scale=group("acc_scale", theta, 0.0),
        gyro_bias_std=group("gyro_bias", se, np.nan),
        acc_bias_std=group("acc_bias", se, np.nan),
        gyro_scale_std=group("gyro_scale", se, np.nan),
        acc_scale_std=group("acc_scale", se, np.nan),
        delay=float(theta[idx["imu_delay"]]) if has_d else 0.0,
        delay_std=float(se[idx["imu_delay"]]) if has_d else math.nan,
        noise_std=MappingProxyType({k: np.sqrt(np.mean(res[k] ** 2, axis=0)) for k in refs}),
        iterations=it, cost=cost(res, w), condition_number=cond)


def data_compatibility(log: Any, *, lever_arm: ArrayLike | None = None, vehicle: Any = None,
                       references: Sequence[str] = ("position", "attitude"),
                       reference_rate: float | None = 100.0,
                       **options: Any) -> FlightPathReconstruction:
    """:func:`reconstruct_flight_path` on a FlightLog.

    The IMU is ``gyro_*`` / ``acc_*`` on the rows where they are finite; references are
    taken from the log's channels: ``"position"`` = ``x y z``, ``"attitude"`` =
    ``q0..q3``, ``"velocity_ned"`` = ``vn ve vd`` (when present), ``"airspeed"``.

    Parameters
    ----------
    log : FlightLog or mapping
    lever_arm : array_like, shape (3,), optional
        IMU location [m]; default the vehicle's imu ``location`` when ``vehicle`` is given,
        else zero.
    vehicle : Vehicle, optional
    references : sequence of str
        Reference outputs to use (those missing from the log raise).
    reference_rate : float or None
        The references are decimated to at most this rate [Hz] (every k-th finite sample;
        a simulated log holds its true states at the integration rate, far denser than
        the information they add). None keeps every sample.
    **options
        Passed to :func:`reconstruct_flight_path` (``estimate=``, ``max_iter=``, ...).

    Returns
    -------
    FlightPathReconstruction
    """
    t = np.asarray(log.t if hasattr(log, "t") else log["t"], dtype=float)

    def cols(names):
        missing = [n for n in names if n not in log]
        if missing:
            raise LogError(f"data_compatibility: the log has no channel(s) {missing}")
        return np.column_stack([np.asarray(log[n], dtype=float) for n in names])

    gyro, acc = cols([f"gyro_{c}" for c in "xyz"]), cols([f"acc_{c}" for c in "xyz"])
    if lever_arm is None:
        lever_arm = np.zeros(3)
        if vehicle is not None:
            from ornithopter.sensors import ImuSpec, validate_sensors

            imus = [s for s in validate_sensors(vehicle) if isinstance(s, ImuSpec)]
            if imus:
                lever_arm = imus[0].location
    chan = {"position": ("x", "y", "z"), "attitude": ("q0", "q1", "q2", "q3"),
            "velocity_ned": ("vn", "ve", "vd"), "airspeed": ("airspeed",)}
    kw: dict[str, Any] = {}
    for r in references:
        if r not in chan:
            raise EstimationError(f"unknown reference {r!r} (known: {', '.join(chan)})")
        vals = cols(chan[r])
        fin = np.flatnonzero(np.all(np.isfinite(vals), axis=1))
        if reference_rate is not None and fin.size > 1:
            if not (np.isfinite(reference_rate) and reference_rate > 0):
                raise EstimationError(f"reference_rate must be positive, got {reference_rate!r}")
            step = max(1, int(np.rint(1.0 / (reference_rate * np.median(np.diff(t[fin]))))))
            fin = fin[::step]
        kw[r] = (t[fin], vals[fin] if vals.shape[1] > 1 else vals[fin, 0])
    return reconstruct_flight_path(t, gyro, acc, lever_arm=lever_arm, **kw, **options)
