"""Stroke-synchronous products: the phase-averaged waveform and the per-stroke cycle means.

Two different things, named apart everywhere:

- the **phase-averaged waveform** (:func:`phase_average`): each stroke is resampled onto a
  common stroke-phase grid φ ∈ [0, 1) (phase 0 = top of stroke, DESIGN.md) and the strokes
  are averaged point by point, giving the mean waveform over one stroke with its ±σ band
  (the scatter across strokes) and the number of strokes K; its standard error is σ/√K.
  This is the "ensemble average" of the book's flight data (Grauer & Hubbard, ch. 3 —
  e.g. the pitch-rate and heave-acceleration oscillations in trimmed flight).
- the **cycle mean** (:func:`cycle_means`): one number per stroke, the time average of a
  channel over that stroke, (1/T_k) ∫ x dt — the slowly varying "mean flight" signal used
  for averaged models and for identification of the mean dynamics.

Harmonic content (:func:`harmonics`): x(φ) = A_0 + Σ_h A_h cos(2π h φ + ϕ_h), from the
discrete Fourier series on the uniform phase grid (exact for band-limited waveforms with
fewer than n_phase / 2 harmonics).
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ornithopter.data.strokes import StrokeTable
from ornithopter.errors import LogError, LogWarning

__all__ = [
    "CycleMeans",
    "Harmonics",
    "PhaseAveragedWaveform",
    "PhaseResampled",
    "StrokeProducts",
    "cycle_means",
    "harmonics",
    "phase_average",
    "phase_resample",
    "stroke_products",
]


@dataclass(frozen=True)
class PhaseResampled:
    """Strokes resampled onto a common phase grid (result of :func:`phase_resample`).

    Attributes
    ----------
    phase : numpy.ndarray, shape (n,)
        Phase grid j / n, j = 0..n-1 [cycles].
    values : numpy.ndarray, shape (K, n, ...)
        Each stroke's values at t_k + φ T_k (linear interpolation); NaN rows for strokes
        that are invalid or fall in a gap.
    stroke : numpy.ndarray of int, shape (K,)
        Index of each row in the StrokeTable.
    """

    phase: np.ndarray
    values: np.ndarray
    stroke: np.ndarray


@dataclass(frozen=True)
class Harmonics:
    """Fourier-series content of a stroke waveform, x(φ) = A_0 + Σ A_h cos(2πhφ + ϕ_h).

    Attributes
    ----------
    order : numpy.ndarray of int, shape (H + 1,)
        Harmonic numbers 0..H.
    amplitude : numpy.ndarray, shape (H + 1, ...)
        A_0 (the mean) and the amplitudes A_h ≥ 0 [unit of the channel].
    phase : numpy.ndarray, shape (H + 1, ...)
        ϕ_h [rad] (0 for h = 0), relative to the top of stroke.
    """

    order: np.ndarray
    amplitude: np.ndarray
    phase: np.ndarray


@dataclass(frozen=True)
class PhaseAveragedWaveform:
    """The phase-averaged waveform of a channel over one stroke (:func:`phase_average`).

    Attributes
    ----------
    phase : numpy.ndarray, shape (n,)
        Phase grid [cycles].
    mean : numpy.ndarray, shape (n, ...)
        Mean over strokes at each phase [unit].
    std : numpy.ndarray, shape (n, ...)
        Scatter across strokes (sample standard deviation) [unit]; the band is mean ± std.
    lower, upper : numpy.ndarray, shape (n, ...)
        mean − std and mean + std.
    n_strokes : int
        Strokes averaged (K).
    harmonics : Harmonics
        Harmonic content of ``mean``.
    """

    phase: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    n_strokes: int
    harmonics: Harmonics

    @property
    def standard_error(self) -> np.ndarray:
        """std / √K, the 1σ uncertainty of ``mean`` [unit]."""
        return self.std / np.sqrt(self.n_strokes)

    @property
    def amplitude(self) -> np.ndarray:
        """Half the peak-to-peak of the mean waveform [unit] (SPEC §2 definition)."""
        return 0.5 * (np.max(self.mean, axis=0) - np.min(self.mean, axis=0))


@dataclass(frozen=True)
class CycleMeans:
    """Per-stroke cycle means: one value per stroke (:func:`cycle_means`).

    Attributes
    ----------
    t_mid : numpy.ndarray, shape (K,)
        Mid-stroke times [s].
    value : numpy.ndarray, shape (K, ...)
        (1/T_k) ∫ x dt over each stroke [unit]; NaN for invalid strokes or gaps.
    harmonics : Harmonics
        Per-stroke harmonic content, amplitude and phase of shape (K, H + 1, ...).
    """

    t_mid: np.ndarray
    value: np.ndarray
    harmonics: Harmonics


def _columns(t: np.ndarray, x: ArrayLike) -> tuple[np.ndarray, tuple[int, ...]]:
    xx = np.asarray(x, dtype=float)
    if xx.shape[:1] != t.shape:
        raise LogError(f"x has {xx.shape[:1]} samples along axis 0, t has {t.size}")
    return xx.reshape(t.size, -1), xx.shape[1:]


def phase_resample(
    t: ArrayLike,
    x: ArrayLike,
    strokes: StrokeTable,
    *,
    n_phase: int = 100,
    valid_only: bool = True,
    endpoint: bool = False,
) -> PhaseResampled:
    """Resample every stroke onto the phase grid φ_j = j / n_phase.

    Parameters
    ----------
    t : array_like, shape (N,)
        Times [s].
    x : array_like, shape (N, ...)
        Channel values; NaN = not sampled (each column is interpolated from its finite
        samples; a stroke containing a gap longer than 3 sample intervals is NaN).
    strokes : StrokeTable
        Stroke edges.
    n_phase : int
        Phase points per stroke.
    valid_only : bool
        Return only the strokes flagged valid.
    endpoint : bool
        Append φ = 1 (the next stroke's start) to the grid, for integrals.

    Returns
    -------
    PhaseResampled
    """
    tt = np.asarray(t, dtype=float)
    flat, tail = _columns(tt, x)
    if not isinstance(n_phase, int | np.integer) or n_phase < 4:
        raise LogError(f"n_phase must be an integer >= 4, got {n_phase!r}")
    phase = np.arange(n_phase + (1 if endpoint else 0)) / n_phase
    keep = np.nonzero(strokes.valid if valid_only else np.ones(strokes.n_strokes, bool))[0]
    tq = strokes.t_start[keep, None] + phase[None, :] * strokes.period[keep, None]
    out = np.full((keep.size, phase.size, flat.shape[1]), np.nan)
    for j in range(flat.shape[1]):
        ok = np.isfinite(flat[:, j])
        ts, xs = tt[ok], flat[ok, j]
        if ts.size < 2:
            continue
        vals = np.interp(tq, ts, xs, left=np.nan, right=np.nan)
        # a gap inside a stroke: the distance between bracketing valid samples
        dt_j = np.median(np.diff(ts))
        i = np.clip(np.searchsorted(ts, tq), 1, ts.size - 1)
        gap = (ts[i] - ts[i - 1]) > 3.0 * dt_j
        vals = np.where(gap, np.nan, vals)
        bad_row = np.any(~np.isfinite(vals), axis=1)
        vals[bad_row] = np.nan
        out[:, :, j] = vals
    return PhaseResampled(phase=phase, values=out.reshape((keep.size, phase.size, *tail)),
                          stroke=keep)


def harmonics(waveform: ArrayLike, *, n_harmonics: int = 5, axis: int = 0) -> Harmonics:
    """Harmonic amplitudes and phases of waveforms sampled on a uniform phase grid.

    Parameters
    ----------
    waveform : array_like
        Samples x(φ_j), φ_j = j / n along ``axis`` [unit].
    n_harmonics : int
        Highest harmonic H (< n / 2).
    axis : int
        Phase axis.

    Returns
    -------
    Harmonics
        Arrays with the harmonic index on ``axis``.
    """
    w = np.moveaxis(np.asarray(waveform, dtype=float), axis, 0)
    n = w.shape[0]
    if not 0 <= n_harmonics < n / 2:
        raise LogError(f"n_harmonics must lie in [0, {n / 2:g}) for {n} phase points")
    c = np.fft.rfft(w, axis=0)[: n_harmonics + 1] / n
    amp = np.abs(c)
    amp[1:] *= 2.0
    amp[0] = c[0].real
    ph = np.angle(c)
    ph[0] = 0.0
    return Harmonics(order=np.arange(n_harmonics + 1), amplitude=np.moveaxis(amp, 0, axis),
                     phase=np.moveaxis(ph, 0, axis))


def phase_average(
    t: ArrayLike,
    x: ArrayLike,
    strokes: StrokeTable,
    *,
    n_phase: int = 100,
    n_harmonics: int = 5,
) -> PhaseAveragedWaveform:
    """The phase-averaged waveform (ensemble average over strokes) with its ±σ band.

    Parameters
    ----------
    t : array_like, shape (N,)
        Times [s].
    x : array_like, shape (N, ...)
        Channel(s); NaN = not sampled.
    strokes : StrokeTable
        Stroke edges (invalid strokes are skipped).
    n_phase : int
        Phase points per stroke.
    n_harmonics : int
        Harmonics reported.

    Returns
    -------
    PhaseAveragedWaveform

    Raises
    ------
    LogError
        Fewer than 3 usable strokes.
    """
    res = phase_resample(t, x, strokes, n_phase=n_phase)
    v = res.values
    flat = v.reshape(v.shape[0], -1)
    usable = np.all(np.isfinite(flat), axis=1)
    k = int(np.count_nonzero(usable))
    if k < 3:
        raise LogError(f"phase_average: only {k} usable strokes (need at least 3)")
    if k < v.shape[0]:
        warnings.warn(f"phase_average: {v.shape[0] - k} strokes dropped (gaps/NaN)",
                      LogWarning, stacklevel=2)
    vv = v[usable]
    mean = vv.mean(axis=0)
    std = vv.std(axis=0, ddof=1)
    return PhaseAveragedWaveform(phase=res.phase, mean=mean, std=std, lower=mean - std,
                                 upper=mean + std, n_strokes=k,
                                 harmonics=harmonics(mean, n_harmonics=n_harmonics))


def cycle_means(
    t: ArrayLike,
    x: ArrayLike,
    strokes: StrokeTable,
    *,
    n_phase: int = 200,
    n_harmonics: int = 5,
) -> CycleMeans:
    """Cycle means: the time average of each channel over each stroke (one per stroke).

    The mean of the linear interpolant over [t_k, t_k+1] is computed by the trapezoidal
    rule on a uniform phase grid including both ends (time is linear in phase within a
    stroke, so this is the time average; the error is O(1 / n_phase²) for smooth
    signals). Invalid strokes give NaN.

    Parameters
    ----------
    t : array_like, shape (N,)
        Times [s].
    x : array_like, shape (N, ...)
        Channel(s); NaN = not sampled.
    strokes : StrokeTable
        Stroke edges.
    n_phase : int
        Phase points per stroke for the integral.
    n_harmonics : int
        Harmonics reported per stroke.

    Returns
    -------
    CycleMeans
    """
    res = phase_resample(t, x, strokes, n_phase=n_phase, valid_only=False, endpoint=True)
    v = res.values
    value = (0.5 * (v[:, 0] + v[:, -1]) + v[:, 1:-1].sum(axis=1)) / n_phase
    value[~strokes.valid] = np.nan
    h = harmonics(v[:, :-1], n_harmonics=n_harmonics, axis=1)
    return CycleMeans(t_mid=strokes.t_start[:-1] + 0.5 * strokes.period, value=value,
                      harmonics=h)


@dataclass(frozen=True)
class StrokeProducts:
    """Phase-averaged waveforms and cycle means of several log channels.

    Attributes
    ----------
    strokes : StrokeTable
        The strokes used.
    waveforms : Mapping[str, PhaseAveragedWaveform]
        Phase-averaged waveform per channel.
    cycle_means : Mapping[str, CycleMeans]
        Cycle means per channel.
    """

    strokes: StrokeTable
    waveforms: Mapping[str, PhaseAveragedWaveform]
    cycle_means: Mapping[str, CycleMeans]


def stroke_products(
    log: Any,
    strokes: StrokeTable,
    channels: Sequence[str],
    *,
    n_phase: int = 100,
    n_harmonics: int = 5,
) -> StrokeProducts:
    """Phase-averaged waveforms and cycle means for channels of a FlightLog (or mapping).

    Parameters
    ----------
    log : FlightLog or mapping
        Source of ``t`` and the channels.
    strokes : StrokeTable
        From :func:`~ornithopter.data.strokes.detect_strokes`.
    channels : sequence of str
        Channels to process.
    n_phase, n_harmonics :
        As in :func:`phase_average`.

    Returns
    -------
    StrokeProducts
    """
    t = np.asarray(log.t if hasattr(log, "t") else log["t"], dtype=float)
    wf, cm = {}, {}
    for name in channels:
        if name not in log:
            raise LogError(f"channel {name!r} is not in the log")
        x = np.asarray(log[name], dtype=float)
        wf[name] = phase_average(t, x, strokes, n_phase=n_phase, n_harmonics=n_harmonics)
        cm[name] = cycle_means(t, x, strokes, n_harmonics=n_harmonics)
    return StrokeProducts(strokes=strokes, waveforms=MappingProxyType(wf),
                          cycle_means=MappingProxyType(cm))
