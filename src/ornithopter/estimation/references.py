"""Reference-vector sources for the attitude filters under flapping.

The accelerometer measures specific force f = a − g. In flapping flight the periodic
accelerations (the heave acceleration of the book's vehicle reaches 46 m/s² against
g = 9.81 m/s²) make each sample useless as a gravity direction. Two remedies:

- ``"cycle_mean"``: integrate f over each stroke (trapezoidal rule on the piecewise-linear
  interpolant, split exactly at the stroke edges, so the mean of every flapping harmonic is
  removed to O(Δt²) for any sample rate), and compare it with the integral of the predicted
  body-axis gravity over the same samples (see :mod:`.mekf`). Periodic accelerations
  average out; what remains is the vehicle's mean acceleration (zero in trimmed flight).
- ``"lowpass"``: zero-phase Butterworth low-pass below the flapping frequency
  (cut-off 0.4 f_flap, 4th order forward-backward: the fundamental is attenuated by
  ≈ 1/(1 + 2.5⁸)² ≈ 4e-7). Used every sample as a gravity direction; the in-stroke attitude
  oscillation becomes measurement error, so the filter must trust it less.

``"raw"`` uses the samples as they are (hover-free, non-flapping data only).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from ornithopter.errors import EstimationError, OrnithopterWarning

__all__ = ["GRAVITY", "ReferenceWindows", "reference_windows", "window_weights"]

#: Standard gravity [m/s²] (DESIGN.md).
GRAVITY = 9.80665


@dataclass(frozen=True)
class ReferenceWindows:
    """How the accelerometer enters a filter (result of :func:`reference_windows`).

    Attributes
    ----------
    acc : numpy.ndarray, shape (N, 3)
        Specific force used [m/s²] (low-passed for ``"lowpass"``; NaN where unused).
    window_end : numpy.ndarray of bool, shape (N,)
        True at the first sample after each window edge (where a window is closed).
    w_old, w_new, w_prev : numpy.ndarray, shape (N,)
        Trapezoid weights [samples] of f_k into the window open when sample k arrives,
        of f_k into the window opened at k, and of f_(k-1) into the window opened at k.
    reference : str
        ``"cycle_mean"``, ``"lowpass"`` or ``"raw"``.
    flap_frequency : float or None
        Flapping frequency used [Hz].
    """

    acc: np.ndarray
    window_end: np.ndarray
    w_old: np.ndarray
    w_new: np.ndarray
    w_prev: np.ndarray
    reference: str
    flap_frequency: float | None


def window_weights(t: np.ndarray, edges: np.ndarray, valid: np.ndarray | None = None):
    """Trapezoid weights that integrate a piecewise-linear signal over each window
    [edges[i], edges[i+1]], split exactly at the edges (assumes ≥ 2 samples per window).
    Windows with ``valid[i]`` False get zero weight (they are skipped).

    Returns (window_end, w_old, w_new, w_prev), weights in units of the median sample
    interval (so a window of n samples has total weight ≈ n)."""
    t = np.asarray(t, dtype=float)
    e = np.asarray(edges, dtype=float)
    n = t.size
    dt_med = float(np.median(np.diff(t)))
    idx = np.searchsorted(e, t, side="right") - 1  # window of each sample
    k_w = e.size - 1
    valid_w = np.ones(k_w, dtype=bool) if valid is None else np.asarray(valid, dtype=bool)
    if valid_w.shape != (k_w,):
        raise EstimationError(f"valid must have one flag per window ({k_w})")
    valid = (idx >= 0) & (idx < k_w)
    valid[valid] = valid_w[idx[valid]]
    h = np.diff(t)
    split = idx[1:] == idx[:-1] + 1  # segment j = [t_j, t_j+1] contains an edge
    close = np.zeros(n, dtype=bool)
    close[1:] = split
    w_old = np.zeros(n)
    w_new = np.zeros(n)
    w_prev = np.zeros(n)
    j = np.arange(n - 1)
    # edge inside segment j (only meaningful where split)
    e_in = e[np.clip(idx[1:], 0, e.size - 1)]
    s = np.where(split, (e_in - t[:-1]) / h, 0.0)
    sA, sB = s * h, (1.0 - s) * h
    # left end of segment j -> window idx[j]; goes to w_new[j] if a window opened at j
    left = np.where(split, 0.5 * sA * (2.0 - s), 0.5 * h) * valid[:-1]
    own_new = close[:-1]
    w_new[j[own_new]] += left[own_new]  # each j once: plain fancy indexing is exact
    w_old[j[~own_new]] += left[~own_new]
    # right end of segment j, same window idx[j]: before any close at j+1 -> w_old[j+1]
    right_old = np.where(split, 0.5 * sA * s, 0.5 * h) * valid[:-1]
    w_old[1:] += right_old
    # split: the new window idx[j+1] gets f_j and f_(j+1)
    vnew = split & valid[1:]
    w_prev[1:] += np.where(vnew, 0.5 * sB * (1.0 - s), 0.0)
    w_new[1:] += np.where(vnew, 0.5 * sB * (1.0 + s), 0.0)
    return close, w_old / dt_med, w_new / dt_med, w_prev / dt_med


def reference_windows(
    t: np.ndarray,
    gyro: np.ndarray,
    acc: np.ndarray,
    *,
    reference: str,
    strokes: object | None = None,
    flap_frequency: float | None = None,
) -> ReferenceWindows:
    """Prepare the accelerometer reference for a filter.

    Parameters
    ----------
    t : numpy.ndarray, shape (N,)
        Sample times [s].
    gyro : numpy.ndarray, shape (N, 3)
        Gyro [rad/s] (used to detect the flapping frequency if neither ``strokes`` nor
        ``flap_frequency`` is given).
    acc : numpy.ndarray, shape (N, 3)
        Specific force [m/s²], NaN where not sampled.
    reference : {"cycle_mean", "lowpass", "raw"}
        Source (module docstring).
    strokes : StrokeTable, optional
        Windows = strokes (its ``t_start`` edges; strokes flagged invalid are skipped).
    flap_frequency : float, optional
        Windows of one period / the low-pass cut-off reference [Hz].

    Returns
    -------
    ReferenceWindows
    """
    n = t.size
    if reference not in ("cycle_mean", "lowpass", "raw"):
        raise EstimationError(f"reference must be 'cycle_mean', 'lowpass' or 'raw', got "
                              f"{reference!r}")
    if reference == "raw":
        ok = np.all(np.isfinite(acc), axis=1).astype(float)
        return ReferenceWindows(acc, np.ones(n, dtype=bool), ok, np.zeros(n), np.zeros(n),
                                "raw", None)
    edges = None
    valid = None
    if strokes is not None:
        edges = np.asarray(strokes.t_start, dtype=float)
        valid = getattr(strokes, "valid", None)
        f_flap = 1.0 / float(np.median(np.diff(edges)))
    elif flap_frequency is not None:
        f_flap = float(flap_frequency)
        if not np.isfinite(f_flap) or f_flap <= 0:
            raise EstimationError(f"flap_frequency must be positive, got {flap_frequency!r}")
    else:
        from ornithopter.data.strokes import flapping_frequency

        try:
            f_flap = flapping_frequency(t, gyro).frequency
        except Exception as exc:  # no flapping found: fall back to raw samples
            warnings.warn(
                f"no flapping frequency found in the gyro ({exc}); using the raw "
                "accelerometer as the gravity reference",
                OrnithopterWarning,
                stacklevel=3,
            )
            return reference_windows(t, gyro, acc, reference="raw")
    if reference == "lowpass":
        from ornithopter.data.signal import resample_uniform, zero_phase_filter

        fs = 1.0 / float(np.median(np.diff(t)))
        if not np.all(np.isfinite(acc)):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                acc = resample_uniform(t, acc, t_start=t[0], rate=fs, max_gap=np.inf).x[:n]
        acc_lp = zero_phase_filter(acc, fs, 0.4 * f_flap)
        ok = np.ones(n)
        return ReferenceWindows(acc_lp, np.ones(n, dtype=bool), ok, np.zeros(n), np.zeros(n),
                                "lowpass", f_flap)
    if edges is None:
        period = 1.0 / f_flap
        edges = t[0] + period * np.arange(int(np.floor((t[-1] - t[0]) / period)) + 1)
    if edges.size < 2:
        raise EstimationError("cycle_mean needs at least one complete stroke in the record")
    close, w_old, w_new, w_prev = window_weights(t, edges, valid)
    bad = ~np.all(np.isfinite(acc), axis=1)
    if np.any(bad):
        w_old = np.where(bad, 0.0, w_old)
        w_new = np.where(bad, 0.0, w_new)
        w_prev[1:] = np.where(bad[:-1], 0.0, w_prev[1:])
    return ReferenceWindows(np.where(bad[:, None], 0.0, acc), close, w_old, w_new, w_prev,
                            "cycle_mean", f_flap)
