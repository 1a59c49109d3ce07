"""Signal tools for flight data: zero-phase filtering, smoothing, differentiation, resampling.

All routines work on plain numpy arrays sampled uniformly in time (use
:func:`resample_uniform` first for multi-rate logs with NaNs); time runs along ``axis=0``
and any trailing axes are independent channels. Inputs are never modified.

Sources
-------
- Zero-phase (forward-backward) filtering: Gustafsson, F., "Determining the initial
  states in forward-backward filtering", IEEE Trans. Signal Processing 44(4), 1996;
  Oppenheim & Schafer, *Discrete-Time Signal Processing*, 3rd ed., §5.1.
- Global Fourier smoothing with a Wiener filter: Klein, V. & Morelli, E. A., *Aircraft
  System Identification: Theory and Practice*, AIAA 2006, §11.2 (the approach of
  SIDPAC's global smoother): remove the straight line joining the end points, take the
  Fourier transform, fit the noise floor of the spectrum, apply the optimal (Wiener)
  filter Φ = S / (S + N), transform back and restore the trend.
- Savitzky–Golay: Savitzky, A. & Golay, M. J. E., Anal. Chem. 36(8), 1964.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy import signal as _sps
from scipy.special import erfcinv

from ornithopter.errors import LogError, LogWarning

_CHI2_1_MEDIAN = 0.454936423119572  # median of the chi-square distribution, 1 dof

__all__ = [
    "FourierSmoothing",
    "UniformSignal",
    "fourier_smooth",
    "resample_uniform",
    "savgol_smooth",
    "smooth_derivative",
    "zero_phase_filter",
]


def _as_signal(x: ArrayLike, name: str = "x", *, min_len: int = 4) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.ndim == 0:
        raise LogError(f"{name}: expected an array sampled along axis 0, got a scalar")
    if arr.shape[0] < min_len:
        raise LogError(f"{name}: needs at least {min_len} samples, got {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        n_bad = int(np.size(arr) - np.count_nonzero(np.isfinite(arr)))
        raise LogError(
            f"{name}: {n_bad} non-finite samples; fill or cut the gaps first "
            "(resample_uniform(..., max_gap=...) interpolates short gaps)"
        )
    return arr


def _positive(value: float, name: str) -> float:
    v = float(value)
    if not np.isfinite(v) or v <= 0.0:
        raise LogError(f"{name} must be a positive finite number, got {value!r}")
    return v


# --------------------------------------------------------------------------------------
# zero-phase Butterworth
# --------------------------------------------------------------------------------------


def zero_phase_filter(
    x: ArrayLike,
    fs: float,
    cutoff: float | tuple[float, float],
    *,
    order: int = 4,
    btype: str = "lowpass",
    edge: str = "odd",
) -> np.ndarray:
    """Zero-phase Butterworth filtering (forward-backward), along axis 0.

    Parameters
    ----------
    x : array_like, shape (N, ...)
        Uniformly sampled signal(s) [any unit].
    fs : float
        Sample rate [Hz].
    cutoff : float or (float, float)
        Cut-off frequency [Hz] (-3 dB of the one-way filter; the forward-backward
        magnitude is |H|², i.e. -6 dB there), or the band edges for ``bandpass`` /
        ``bandstop``.
    order : int, default 4
        Order of the one-way Butterworth prototype (the effective order is doubled).
    btype : {"lowpass", "highpass", "bandpass", "bandstop"}
        Filter type.
    edge : {"odd", "even", "constant", "gust"}
        Edge handling. ``"odd"`` (default) pads each end by point reflection about the end
        sample, which continues value and slope (a low-frequency sinusoid then comes
        through with ~0.3 % end error); ``"even"`` mirrors, ``"constant"`` repeats the end
        value. The pad is two periods of the lowest cut-off (at least 3 × the filter
        length, at most N − 1 samples) so the filter's transient dies out inside it.
        ``"gust"`` instead chooses the initial states of both passes so that running
        forward-backward and backward-forward agree (Gustafsson 1996).

    Returns
    -------
    numpy.ndarray
        The filtered signal, same shape as ``x``; zero phase shift at every frequency.

    Raises
    ------
    LogError
        Non-finite samples, too short a signal, or a cut-off at or above Nyquist.
    """
    arr = _as_signal(x, min_len=8)
    fs = _positive(fs, "fs")
    if btype not in ("lowpass", "highpass", "bandpass", "bandstop"):
        raise LogError(f"btype must be lowpass/highpass/bandpass/bandstop, got {btype!r}")
    if edge not in ("gust", "odd", "even", "constant"):
        raise LogError(f"edge must be 'gust', 'odd', 'even' or 'constant', got {edge!r}")
    if not isinstance(order, int | np.integer) or order < 1:
        raise LogError(f"order must be a positive integer, got {order!r}")
    wc = np.atleast_1d(np.asarray(cutoff, dtype=float))
    n_edges = 2 if btype in ("bandpass", "bandstop") else 1
    if wc.shape != (n_edges,):
        raise LogError(f"{btype} needs {n_edges} cut-off frequencies, got {cutoff!r}")
    nyq = 0.5 * fs
    if np.any(wc <= 0.0) or np.any(wc >= nyq) or (n_edges == 2 and wc[0] >= wc[1]):
        raise LogError(f"cut-off {cutoff!r} Hz must lie in (0, {nyq:g}) Hz (Nyquist), increasing")
    wn = wc / nyq
    if edge == "gust":
        b, a = _sps.butter(order, wn if n_edges == 2 else wn[0], btype=btype)
        return _sps.filtfilt(b, a, arr, axis=0, method="gust")
    sos = _sps.butter(order, wn if n_edges == 2 else wn[0], btype=btype, output="sos")
    padlen = min(arr.shape[0] - 1, max(3 * (2 * len(sos) + 1), round(2.0 * fs / wc.min())))
    return _sps.sosfiltfilt(sos, arr, axis=0, padtype=edge, padlen=padlen)


# --------------------------------------------------------------------------------------
# global Fourier smoothing (Wiener filter)
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FourierSmoothing:
    """Result of :func:`fourier_smooth`.

    Attributes
    ----------
    x : numpy.ndarray, shape (N, ...)
        Smoothed signal [unit of the input].
    dxdt : numpy.ndarray, shape (N, ...)
        Its time derivative from the same filtered spectrum [unit/s].
    cutoff : numpy.ndarray, shape (...)
        Highest frequency kept per channel [Hz] (the filter is zero above it).
    noise_std : numpy.ndarray, shape (...)
        Standard deviation of the white noise implied by the fitted noise floor
        [unit of the input].
    frequency : numpy.ndarray, shape (M,)
        Frequencies of the filter gain [Hz].
    gain : numpy.ndarray, shape (M, ...)
        The Wiener filter gain Φ(f) ∈ [0, 1] applied per channel.
    """

    x: np.ndarray
    dxdt: np.ndarray
    cutoff: np.ndarray
    noise_std: np.ndarray
    frequency: np.ndarray
    gain: np.ndarray


def fourier_smooth(
    x: ArrayLike,
    dt: float,
    *,
    noise_band: tuple[float, float] | None = None,
    cutoff: float | None = None,
    false_alarm: float = 0.05,
) -> FourierSmoothing:
    """Global Fourier smoothing with an optimal (Wiener) filter, and its derivative.

    The steps follow Klein & Morelli (2006), §11.2: (1) subtract the straight line
    joining the first and last samples, so the detrended record starts and ends at 0;
    (2) extend it as an odd function (a sine series), so the periodic extension is
    continuous with a continuous slope and the spectrum has no end-point leakage;
    (3) compute the power spectrum P_k = |X_k|²; (4) fit the white-noise floor N as a
    robust level of P over the noise band (median / 0.455, the mean of a χ²₁
    variable from its median); (5) keep frequencies up to the highest one whose
    power exceeds the floor with false-alarm probability ``false_alarm`` over the band
    (the odd extension's spectrum is imaginary, so noise-only P_k / N is χ²₁:
    P_k > 2 N erfc⁻¹(p_fa / M)²), estimate the signal power there by
    S_k = max(P_k − N, 0) and apply the Wiener gain Φ_k = S_k / (S_k + N) (zero above the
    cut-off); (6) transform back and restore the trend. The derivative multiplies the
    filtered spectrum by i 2π f and adds the slope of the trend.

    Parameters
    ----------
    x : array_like, shape (N, ...)
        Uniformly sampled signal(s) along axis 0 [unit].
    dt : float
        Sample interval [s].
    noise_band : (float, float), optional
        Frequency band [Hz] where the spectrum is noise only. Default: the upper half of
        the band, (f_Nyquist / 2, f_Nyquist).
    cutoff : float, optional
        Force the cut-off frequency [Hz] instead of choosing it from the spectrum.
    false_alarm : float, default 0.05
        Probability that a pure-noise record yields any bin above the detection level.

    Returns
    -------
    FourierSmoothing

    Raises
    ------
    LogError
        Non-finite samples or invalid options.
    """
    arr = _as_signal(x, min_len=8)
    dt = _positive(dt, "dt")
    if not 0.0 < false_alarm < 1.0:
        raise LogError(f"false_alarm must lie in (0, 1), got {false_alarm!r}")
    n = arr.shape[0]
    tail = arr.shape[1:]
    flat = arr.reshape(n, -1)
    t_rel = np.arange(n, dtype=float) / (n - 1)
    trend = flat[0] + np.outer(t_rel, flat[-1] - flat[0])
    slope = (flat[-1] - flat[0]) / ((n - 1) * dt)
    d = flat - trend
    # odd extension of length 2(n-1): d0..d_{n-1}, -d_{n-2}..-d_1 (d0 = d_{n-1} = 0)
    ext = np.concatenate([d, -d[-2:0:-1]], axis=0)
    m_ext = ext.shape[0]
    spec = np.fft.rfft(ext, axis=0)
    freq = np.fft.rfftfreq(m_ext, dt)
    power = np.abs(spec) ** 2
    f_nyq = 0.5 / dt
    lo, hi = noise_band if noise_band is not None else (0.5 * f_nyq, f_nyq)
    if not 0.0 <= lo < hi:
        raise LogError(f"noise_band must be (low, high) with low < high, got {noise_band!r}")
    in_band = (freq >= lo) & (freq <= hi) & (freq > 0.0)
    if np.count_nonzero(in_band) < 4:
        raise LogError(f"noise_band {noise_band!r} Hz holds fewer than 4 frequency bins")
    # the odd extension has a purely imaginary spectrum, so for white noise each P_k is
    # a scaled chi-square with ONE degree of freedom: mean = median / 0.4549...
    noise = np.median(power[in_band], axis=0) / _CHI2_1_MEDIAN
    noise = np.maximum(noise, np.finfo(float).tiny)
    n_bins = power.shape[0]
    # P(chi2_1 > c) = erfc(sqrt(c / 2)) = false_alarm / n_bins
    level_factor = 2.0 * float(erfcinv(false_alarm / n_bins)) ** 2
    gain = np.zeros_like(power)
    cut = np.zeros(flat.shape[1])
    for j in range(flat.shape[1]):
        if cutoff is not None:
            k_c = int(np.searchsorted(freq, _positive(cutoff, "cutoff"), side="right")) - 1
        else:
            level = noise[j] * level_factor
            above = np.nonzero(power[:, j] > level)[0]
            k_c = int(above[-1]) if above.size else 0
        s = np.maximum(power[: k_c + 1, j] - noise[j], 0.0)
        gain[: k_c + 1, j] = s / (s + noise[j])
        if cutoff is not None:
            gain[: k_c + 1, j] = np.where(s > 0.0, gain[: k_c + 1, j], 0.0)
        gain[0, j] = 1.0  # the mean of the detrended record is kept exactly
        cut[j] = freq[k_c]
    filt = spec * gain
    xs = np.fft.irfft(filt, n=m_ext, axis=0)[:n] + trend
    dxs = np.fft.irfft(filt * (2j * np.pi * freq)[:, None], n=m_ext, axis=0)[:n] + slope
    # the white-noise variance implied by E|X_k|^2 = M sigma^2 for the real FFT
    noise_std = np.sqrt(noise / m_ext)
    return FourierSmoothing(
        x=xs.reshape(arr.shape),
        dxdt=dxs.reshape(arr.shape),
        cutoff=cut.reshape(tail),
        noise_std=noise_std.reshape(tail),
        frequency=freq,
        gain=gain.reshape((n_bins, *tail)),
    )


# --------------------------------------------------------------------------------------
# Savitzky-Golay
# --------------------------------------------------------------------------------------


def _window_samples(window: float, dt: float, polyorder: int) -> int:
    w = round(_positive(window, "window") / dt)
    w = max(w, polyorder + 2)
    return w + 1 if w % 2 == 0 else w


def savgol_smooth(
    x: ArrayLike, dt: float, *, window: float, polyorder: int = 3, deriv: int = 0
) -> np.ndarray:
    """Savitzky–Golay smoothing (local least-squares polynomial), or its derivative.

    Parameters
    ----------
    x : array_like, shape (N, ...)
        Uniformly sampled signal(s) along axis 0 [unit].
    dt : float
        Sample interval [s].
    window : float
        Window length [s]; rounded to an odd number of samples (at least polyorder + 2).
    polyorder : int, default 3
        Degree of the local polynomial; polynomials up to this degree pass exactly.
    deriv : int, default 0
        Order of the derivative to return [unit/s^deriv].

    Returns
    -------
    numpy.ndarray
        Same shape as ``x``. Near the ends the polynomial fitted to the first / last
        window is evaluated (no padding), so polynomial signals stay exact there too.
    """
    arr = _as_signal(x)
    dt = _positive(dt, "dt")
    if not isinstance(polyorder, int | np.integer) or polyorder < 0:
        raise LogError(f"polyorder must be a non-negative integer, got {polyorder!r}")
    if not isinstance(deriv, int | np.integer) or deriv < 0:
        raise LogError(f"deriv must be a non-negative integer, got {deriv!r}")
    w = _window_samples(window, dt, polyorder)
    if w > arr.shape[0]:
        raise LogError(f"window of {w} samples is longer than the signal ({arr.shape[0]})")
    return _sps.savgol_filter(arr, w, polyorder, deriv=deriv, delta=dt, axis=0, mode="interp")


def smooth_derivative(
    x: ArrayLike,
    dt: float,
    *,
    method: str = "fourier",
    window: float | None = None,
    polyorder: int = 3,
) -> np.ndarray:
    """Smoothed numerical time derivative.

    Parameters
    ----------
    x : array_like, shape (N, ...)
        Uniformly sampled signal(s) [unit].
    dt : float
        Sample interval [s].
    method : {"fourier", "savgol"}
        ``"fourier"``: derivative of the Wiener-filtered global Fourier series
        (:func:`fourier_smooth`); ``"savgol"``: derivative of the local Savitzky–Golay
        polynomial (needs ``window``).
    window : float, optional
        Savitzky–Golay window [s].
    polyorder : int, default 3
        Savitzky–Golay polynomial degree.

    Returns
    -------
    numpy.ndarray
        dx/dt [unit/s], same shape as ``x``.
    """
    if method == "fourier":
        if window is not None:
            raise LogError("window applies to method='savgol' only")
        return fourier_smooth(x, dt).dxdt
    if method == "savgol":
        if window is None:
            raise LogError("method='savgol' needs window= [s]")
        return savgol_smooth(x, dt, window=window, polyorder=polyorder, deriv=1)
    raise LogError(f"method must be 'fourier' or 'savgol', got {method!r}")


# --------------------------------------------------------------------------------------
# resampling
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class UniformSignal:
    """A signal on a uniform time grid (result of :func:`resample_uniform`).

    Attributes
    ----------
    t : numpy.ndarray, shape (M,)
        Uniform time grid [s].
    x : numpy.ndarray, shape (M, ...)
        Values [unit of the input]; NaN inside gaps longer than ``max_gap`` and outside
        each channel's sampled span.
    dt : float
        Grid interval [s].
    n_gap_samples : numpy.ndarray, shape (...)
        Grid points per channel left NaN.
    """

    t: np.ndarray
    x: np.ndarray
    dt: float
    n_gap_samples: np.ndarray


def resample_uniform(
    t: ArrayLike,
    x: ArrayLike,
    *,
    rate: float | None = None,
    t_start: float | None = None,
    t_end: float | None = None,
    method: str = "linear",
    max_gap: float | None = None,
) -> UniformSignal:
    """Resample irregular or multi-rate samples (NaN where not sampled) onto a uniform grid.

    Each channel is interpolated from its own finite samples only, so a 50 Hz channel in
    a 500 Hz log (NaN in between) comes back on the grid without the NaNs. Grid points
    inside a gap longer than ``max_gap`` between two valid samples, or outside a
    channel's first/last valid sample, are NaN (never extrapolated); a
    :class:`~ornithopter.errors.LogWarning` says how many.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times [s], strictly increasing.
    x : array_like, shape (N, ...)
        Values; NaN marks "not sampled".
    rate : float, optional
        Grid rate [Hz]. Default: 1 / median interval of ``t``.
    t_start, t_end : float, optional
        Grid span [s]; default the span of ``t``.
    method : {"linear", "cubic"}
        Linear interpolation, or a C² cubic spline (``scipy.interpolate.CubicSpline``,
        not-a-knot) through each channel's valid samples.
    max_gap : float, optional
        Longest interpolated gap [s]. Default: 3 × the channel's median valid-sample
        interval.

    Returns
    -------
    UniformSignal
    """
    from scipy.interpolate import CubicSpline

    tt = np.asarray(t, dtype=float)
    xx = np.asarray(x, dtype=float)
    if tt.ndim != 1 or tt.size < 2:
        raise LogError("t must be a 1-D array of at least 2 sample times")
    if xx.shape[:1] != tt.shape:
        raise LogError(f"x has {xx.shape[:1]} samples along axis 0, t has {tt.size}")
    if not np.all(np.isfinite(tt)) or np.any(np.diff(tt) <= 0.0):
        raise LogError("t must be finite and strictly increasing")
    if method not in ("linear", "cubic"):
        raise LogError(f"method must be 'linear' or 'cubic', got {method!r}")
    dt = 1.0 / _positive(rate, "rate") if rate is not None else float(np.median(np.diff(tt)))
    t0 = float(tt[0]) if t_start is None else float(t_start)
    t1 = float(tt[-1]) if t_end is None else float(t_end)
    if t1 <= t0:
        raise LogError(f"t_end ({t1}) must exceed t_start ({t0})")
    m = int(np.floor((t1 - t0) / dt + 1e-9)) + 1
    grid = t0 + dt * np.arange(m)
    tail = xx.shape[1:]
    flat = xx.reshape(tt.size, -1)
    out = np.full((m, flat.shape[1]), np.nan)
    gaps = np.zeros(flat.shape[1], dtype=int)
    for j in range(flat.shape[1]):
        ok = np.isfinite(flat[:, j])
        ts, xs = tt[ok], flat[ok, j]
        if ts.size < 2:
            gaps[j] = m
            continue
        if method == "cubic" and ts.size >= 4:
            vals = CubicSpline(ts, xs)(grid)
        else:
            vals = np.interp(grid, ts, xs)
        limit = 3.0 * float(np.median(np.diff(ts))) if max_gap is None else float(max_gap)
        idx = np.searchsorted(ts, grid, side="right")
        inside = (idx > 0) & (idx < ts.size) | np.isclose(grid, ts[-1])
        lo_i = np.clip(idx - 1, 0, ts.size - 1)
        hi_i = np.clip(idx, 0, ts.size - 1)
        span = ts[hi_i] - ts[lo_i]
        exact = np.isclose(grid, ts[lo_i], rtol=0.0, atol=1e-9 * dt)
        valid = inside & ((span <= limit + 1e-12) | exact)
        vals = np.where(valid, vals, np.nan)
        out[:, j] = vals
        gaps[j] = int(np.count_nonzero(~valid))
    if np.any(gaps):
        warnings.warn(
            f"resample_uniform: left {int(gaps.sum())} grid points NaN (gaps longer than "
            "max_gap or outside a channel's sampled span)",
            LogWarning,
            stacklevel=2,
        )
    return UniformSignal(t=grid, x=out.reshape((m, *tail)), dt=dt, n_gap_samples=gaps.reshape(tail))
