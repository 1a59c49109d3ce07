"""Explicit complementary filter with gyro-bias estimation (Mahony, Hamel & Pflimlin 2008).

Mahony, R., Hamel, T. & Pflimlin, J.-M., "Nonlinear complementary filters on the special
orthogonal group", IEEE Trans. Automatic Control 53(5), 2008, §V (the explicit
complementary filter with bias correction): with measured body-axis directions v_i and
their predictions v̂_i = Ĉ_bn r_i,

    ω_mes = Σ_i k_i (v_i × v̂_i),   q̂̇ = ½ q̂ ⊗ (0, ω_y − b̂ + k_P ω_mes),   b̂̇ = −k_I ω_mes.

The gyro dominates above the crossover k_P [rad/s]; the vector measurements below it.
Implemented in discrete time: between measurements q̂ is propagated with the midpoint
bias-corrected gyro rate; each measurement that represents a time span Δt applies the
rotation exp(k_P ω_mes Δt) (right-multiplied, body axes) and b̂ ← b̂ − k_I ω_mes Δt.

Reference vectors under flapping: as in :mod:`.mekf`, the accelerometer enters through the
``reference`` option; the default ``"cycle_mean"`` applies one gravity correction per
stroke from the stroke-fixed cycle mean of the specific force (Δt = the stroke), which is
free of the periodic accelerations; ``"lowpass"`` uses the low-passed specific force every
sample. The magnetometer corrects heading only: its ω_mes term is projected on the
estimated down direction, so magnetic disturbances cannot tilt the estimate.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from ornithopter.errors import EstimationError
from ornithopter.estimation._quat import dcm_from_q, qexp, qmul, qnormalize
from ornithopter.estimation.mekf import (
    _accumulate,
    _batch_inputs,
    _frame_force,
    _predict,
    _restart_window,
    _start,
    _Streaming,
    _track_step,
)
from ornithopter.estimation.results import AttitudeEstimate

__all__ = ["ComplementaryFilter", "complementary_filter"]


@njit(cache=True)
def _correct(q, b, y, yhat, gain, ki, span, project, tmp4, dq):
    """Apply one Mahony correction from unit vectors y (measured) and yhat (predicted)."""
    ex = y[1] * yhat[2] - y[2] * yhat[1]
    ey = y[2] * yhat[0] - y[0] * yhat[2]
    ez = y[0] * yhat[1] - y[1] * yhat[0]
    if project is not None:
        d = ex * project[0] + ey * project[1] + ez * project[2]
        ex, ey, ez = d * project[0], d * project[1], d * project[2]
    qexp(gain * ex * span, gain * ey * span, gain * ez * span, dq)
    qmul(q, dq, tmp4)
    for i in range(4):
        q[i] = tmp4[i]
    qnormalize(q)
    b[0] -= ki * ex * span
    b[1] -= ki * ey * span
    b[2] -= ki * ez * span


@njit(cache=True)
def _cf_kernel(t, gyro, acc, mag, win_end, w_old, w_new, w_prev, dt_med, q0, b0, mag_ref,
               kp, ki, k_mag, q_out, b_out):
    n = t.shape[0]
    q = q0.copy()
    b = b0.copy()
    qg = q0.copy()
    P = np.zeros((6, 6))
    Phi, A66 = np.empty((6, 6)), np.empty((6, 6))
    tmp4, dq = np.empty(4), np.empty(4)
    C, Cg = np.empty((3, 3)), np.empty((3, 3))
    sumf, prevf = np.zeros(3), np.zeros(3)
    y, yhat, down = np.empty(3), np.empty(3), np.empty(3)
    wsum = 0.0
    nm = np.sqrt(mag_ref[0] ** 2 + mag_ref[1] ** 2 + mag_ref[2] ** 2)
    n_upd = 0
    for k in range(n):
        if k > 0:
            dt = t[k] - t[k - 1]
            _predict(q, b, P, gyro[k - 1], gyro[k], dt, 0.0, 0.0, Phi, tmp4, dq, A66)
            _track_step(qg, dq, tmp4)
        dcm_from_q(qg, Cg)
        if w_old[k] > 0.0:
            _accumulate(sumf, Cg, acc[k], w_old[k])
            wsum += w_old[k]
        if win_end[k]:
            if wsum > 0.0:
                dcm_from_q(q, C)
                for i in range(3):
                    y[i] = Cg[0, i] * sumf[0] + Cg[1, i] * sumf[1] + Cg[2, i] * sumf[2]
                    yhat[i] = -C[2, i]
                ny = np.sqrt(y[0] ** 2 + y[1] ** 2 + y[2] ** 2)
                if ny > 0.0:
                    for i in range(3):
                        y[i] /= ny
                    _correct(q, b, y, yhat, kp, ki, wsum * dt_med, None, tmp4, dq)
                    n_upd += 1
            wsum = _restart_window(sumf, prevf, Cg, acc[k], w_prev[k], w_new[k], k)
        _frame_force(prevf, Cg, acc[k])
        if nm > 0.0 and np.isfinite(mag[k, 0]) and np.isfinite(mag[k, 1]) \
                and np.isfinite(mag[k, 2]):
            dcm_from_q(q, C)
            nmk = np.sqrt(mag[k, 0] ** 2 + mag[k, 1] ** 2 + mag[k, 2] ** 2)
            for i in range(3):
                y[i] = mag[k, i] / nmk
                yhat[i] = (C[0, i] * mag_ref[0] + C[1, i] * mag_ref[1]
                           + C[2, i] * mag_ref[2]) / nm
                down[i] = C[2, i]
            span = t[k] - t[k - 1] if k > 0 else dt_med
            _correct(q, b, y, yhat, k_mag, ki, span, down, tmp4, dq)
            n_upd += 1
        q_out[k] = q
        b_out[k] = b
    return n_upd


def complementary_filter(
    t: ArrayLike,
    gyro: ArrayLike,
    acc: ArrayLike,
    mag: ArrayLike | None = None,
    *,
    mag_ref: ArrayLike | None = None,
    reference: str = "cycle_mean",
    strokes: object | None = None,
    flap_frequency: float | None = None,
    kp: float = 1.0,
    ki: float = 0.05,
    k_mag: float = 1.0,
    q0: ArrayLike | None = None,
    bias0: ArrayLike | None = None,
) -> AttitudeEstimate:
    """Batch explicit complementary filter (Mahony et al. 2008) over a record.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times [s], increasing.
    gyro : array_like, shape (N, 3)
        Gyro [rad/s], finite.
    acc : array_like, shape (N, 3)
        Specific force [m/s²]; NaN rows not sampled.
    mag : array_like, shape (N, 3), optional
        Magnetometer (NaN rows not sampled); needs ``mag_ref``.
    mag_ref : array_like, shape (3,), optional
        Earth field in NED.
    reference : {"cycle_mean", "lowpass", "raw"}
        Accelerometer reference source (module docstring).
    strokes, flap_frequency :
        Stroke windows or flapping frequency [Hz], as in :func:`~.mekf.mekf`.
    kp : float
        Crossover gain k_P for the gravity direction [rad/s].
    ki : float
        Bias integral gain k_I [rad/s²].
    k_mag : float
        Heading gain of the magnetometer [rad/s].
    q0, bias0 : array_like, optional
        Initial q_nb and gyro bias [rad/s] (default: TRIAD on the first stroke, zero bias).

    Returns
    -------
    AttitudeEstimate
        With ``attitude_std`` and ``bias_std`` None (the filter carries no covariance).
    """
    for name, val in (("kp", kp), ("ki", ki), ("k_mag", k_mag)):
        if not np.isfinite(val) or val < 0:
            raise EstimationError(f"{name} must be finite and non-negative, got {val!r}")
    tt, w, a, m, mref, win = _batch_inputs(t, gyro, acc, mag, mag_ref, reference=reference,
                                           strokes=strokes, flap_frequency=flap_frequency)
    n = tt.size
    qi, bi = _start(tt, w, a, m, mref, mag is not None, win, q0, bias0)
    q_out, b_out = np.empty((n, 4)), np.empty((n, 3))
    n_upd = _cf_kernel(tt, w, np.ascontiguousarray(win.acc), np.ascontiguousarray(m),
                       win.window_end, win.w_old, win.w_new, win.w_prev,
                       float(np.median(np.diff(tt))), qi, bi, mref, kp, ki, k_mag, q_out, b_out)
    if not np.all(np.isfinite(q_out)):
        raise EstimationError("complementary filter produced non-finite attitudes "
                              "(check the gains: kp * stroke period must stay well below 1)")
    return AttitudeEstimate(t=tt, q=q_out, gyro_bias=b_out, attitude_std=None, bias_std=None,
                            reference=win.reference, n_updates=int(n_upd), n_rejected=0)


class ComplementaryFilter(_Streaming):
    """Streaming explicit complementary filter; one :meth:`update` per IMU sample.

    Parameters
    ----------
    q0 : array_like, shape (4,)
        Initial q_nb.
    window : int, default 1
        Accelerometer averaging window [samples] (one stroke for flapping flight; the
        mean is taken in the stroke-fixed frame, as in :func:`complementary_filter`).
    kp, ki, k_mag : float
        Gains as in :func:`complementary_filter`.
    mag_ref : array_like, shape (3,), optional
        Earth field in NED.
    bias0 : array_like, shape (3,), optional
        Initial gyro bias [rad/s].
    """

    def __init__(self, q0: ArrayLike, *, window: int = 1, kp: float = 1.0, ki: float = 0.05,
                 k_mag: float = 1.0, mag_ref: ArrayLike | None = None,
                 bias0: ArrayLike | None = None):
        super().__init__(q0, window, mag_ref, bias0)
        self._kp, self._ki, self._km = float(kp), float(ki), float(k_mag)
        self._span = 0.0

    def update(self, dt: float, gyro: ArrayLike, acc: ArrayLike | None = None,
               mag: ArrayLike | None = None) -> np.ndarray:
        """Advance by one sample (``dt`` [s] since the previous one); returns q_nb."""
        tmp4, dq = np.empty(4), np.empty(4)
        self._span += float(dt) if self._seen else 0.0
        Cg = self._advance(dt, gyro, acc, np.zeros((6, 6)), 0.0, 0.0, tmp4, dq)
        C = np.empty((3, 3))
        if self._seen % self._window == 0 and self._cnt:
            dcm_from_q(self._q, C)
            y = Cg.T @ self._sumf
            y /= np.linalg.norm(y)
            span = self._span if self._window > 1 else float(dt)
            _correct(self._q, self._b, y, -C[2, :].copy(), self._kp, self._ki, span, None,
                     tmp4, dq)
            self._sumf[:] = 0.0
            self._cnt = 0
            self._span = 0.0
        if mag is not None:
            if self._mref is None:
                raise EstimationError("mag given but the filter has no mag_ref")
            dcm_from_q(self._q, C)
            mk = np.asarray(mag, dtype=float).reshape(3)
            _correct(self._q, self._b, mk / np.linalg.norm(mk),
                     C.T @ self._mref / np.linalg.norm(self._mref), self._km, self._ki,
                     float(dt), C[2, :].copy(), tmp4, dq)
        return self._q.copy()


def warm() -> None:
    """Compile the complementary-filter kernels."""
    t = np.arange(50) * 0.01
    acc = np.tile([0.0, 0.0, -9.80665], (50, 1))
    complementary_filter(t, np.zeros((50, 3)), acc, np.tile([1.0, 0, 1.0], (50, 1)),
                         mag_ref=[1.0, 0, 1.0], reference="raw")
    f = ComplementaryFilter([1.0, 0, 0, 0], mag_ref=[1.0, 0, 1.0])
    f.update(0.01, [0, 0, 0], [0, 0, -9.80665], [1.0, 0, 1.0])
