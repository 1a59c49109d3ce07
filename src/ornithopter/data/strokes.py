"""Wing-stroke detection: from the wing-angle channel, or from the flapping line in the spectra.

Stroke phase (DESIGN.md): 0 at the top of the stroke (largest wing angle, start of the
downstroke), increasing to 1 over one stroke. A :class:`StrokeTable` holds the K + 1 edge
times of K consecutive strokes.

Two methods:

- ``"wing_angle"``: tops of the wing-angle signal. The signal minus its one-period moving
  mean (which follows drifts of the mean dihedral) is passed through a Schmitt trigger
  (hysteresis ± 0.3 × the robust half-amplitude, so noise cannot create extra strokes);
  within each high excursion the top is the maximum of a least-squares cubic fitted to
  the samples within ± 0.15 stroke of the largest sample (sub-sample timing that also
  follows asymmetric tops). Clipped tops (a flat run at the
  sensor limit) are timed at the middle of the run.
- ``"spectral"`` (no wing channel): the flapping *fundamental* is found from Welch spectra
  of the gyro / accelerometer / attitude channels by a harmonic sum over the significant
  spectral peaks (Hermes, D. J., "Measurement of pitch by subharmonic summation",
  J. Acoust. Soc. Am. 83(1), 1988): a candidate's score is the summed power at its first
  harmonics, and only peaks standing clear of the noise floor are candidates, so neither a
  stronger second harmonic nor an empty sub-harmonic wins. The frequency is then tracked
  through the flight with short-time spectra, and the phase of the fundamental follows
  from complex demodulation about the tracked phase (the signal times e^{-iφ_ref(t)},
  low-passed below the fundamental, so harmonics are rejected however far the frequency
  drifts; Bloomfield, P., *Fourier Analysis of Time Series*, 2nd ed., Wiley 2000, ch. 7).
  Phase 0 is then the crest of that channel's fundamental (not the wing top), shifted by
  ``phase_offset`` when the offset is known.
"""

from __future__ import annotations

import itertools
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy import signal as _sps
from scipy.ndimage import uniform_filter1d

from ornithopter.data.signal import resample_uniform, zero_phase_filter
from ornithopter.errors import LogError, LogWarning

__all__ = [
    "FlappingFrequency",
    "StrokeTable",
    "detect_strokes",
    "flapping_frequency",
    "strokes_from_signals",
    "strokes_from_wing_angle",
]

_WING_CHANNELS = ("wing_angle_meas", "wing_angle")
_SPECTRAL_CHANNELS = ("gyro_y", "q", "acc_z", "theta", "gyro_x", "acc_x")


@dataclass(frozen=True)
class StrokeTable:
    """Consecutive wing strokes.

    Attributes
    ----------
    t_start : numpy.ndarray, shape (K + 1,)
        Stroke edges [s]: stroke k runs from t_start[k] (phase 0, top of stroke) to
        t_start[k + 1].
    period : numpy.ndarray, shape (K,)
        Stroke durations [s].
    frequency : numpy.ndarray, shape (K,)
        Per-stroke flapping frequency 1 / period [Hz].
    valid : numpy.ndarray of bool, shape (K,)
        False for strokes whose period is off the local median by more than 40 %, or
        where the flapping amplitude collapsed (gaps, segments without flapping).
    method : str
        ``"wing_angle"`` or ``"spectral"``.
    channel : str
        Channel the edges were timed on.
    """

    t_start: np.ndarray
    period: np.ndarray
    frequency: np.ndarray
    valid: np.ndarray
    method: str
    channel: str

    @property
    def n_strokes(self) -> int:
        """Number of strokes K."""
        return int(self.period.size)

    def phase(self, t: ArrayLike) -> np.ndarray:
        """Stroke phase in [0, 1) at times ``t`` [s] (linear in time within each stroke;
        NaN outside the table)."""
        tt = np.asarray(t, dtype=float)
        k = np.searchsorted(self.t_start, tt, side="right") - 1
        inside = (k >= 0) & (k < self.n_strokes)
        kk = np.clip(k, 0, self.n_strokes - 1)
        ph = (tt - self.t_start[kk]) / self.period[kk]
        return np.where(inside, ph, np.nan)


@dataclass(frozen=True)
class FlappingFrequency:
    """Result of :func:`flapping_frequency`.

    Attributes
    ----------
    frequency : float
        Flapping fundamental [Hz].
    snr : float
        Power at the fundamental over the noise floor of the spectrum [-].
    harmonic_power : numpy.ndarray, shape (H,)
        Power spectral density at the first H harmonics, summed over channels and
        normalised by each channel's noise floor [-].
    """

    frequency: float
    snr: float
    harmonic_power: np.ndarray


def _uniform(t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    dt = np.diff(t)
    if np.all(np.isfinite(x)) and np.ptp(dt) <= 1e-6 * np.median(dt):
        return t, x, float(np.median(dt))
    ok = np.nonzero(np.any(np.isfinite(x), axis=1))[0]
    if ok.size < 2:
        raise LogError("stroke detection: fewer than 2 finite samples")
    span = t[ok[-1]] - t[ok[0]]
    rate = (ok[-1] - ok[0]) / span if span > 0 else None  # the log's own rate
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LogWarning)
        res = resample_uniform(t, x, rate=rate, t_start=t[ok[0]], t_end=t[ok[-1]])
    xx = res.x
    bad = ~np.isfinite(xx)
    if np.any(bad):
        # long gaps: fill with the channel mean so the spectra work; strokes there are
        # flagged invalid later (the amplitude collapses)
        mean = np.nanmean(xx, axis=0)
        xx = np.where(bad, mean, xx)
        warnings.warn(
            f"stroke detection: {int(bad.sum())} samples in gaps were filled with the "
            "channel mean; strokes spanning them are marked invalid",
            LogWarning,
            stacklevel=3,
        )
    return res.t, xx, res.dt


def _psd(x: np.ndarray, fs: float, f_res: float) -> tuple[np.ndarray, np.ndarray]:
    n = x.shape[0]
    nper = min(n, max(64, round(fs / f_res)))
    f, p = _sps.welch(x, fs=fs, window="hann", nperseg=nper, noverlap=nper // 2, axis=0,
                      detrend="linear")
    return f, p


def flapping_frequency(
    t: ArrayLike,
    x: ArrayLike,
    *,
    f_range: tuple[float, float] = (1.0, 20.0),
    n_harmonics: int = 5,
    resolution: float = 0.1,
    min_snr: float = 10.0,
) -> FlappingFrequency:
    """The flapping fundamental in one or more channels (harmonic sum over spectral peaks).

    Parameters
    ----------
    t : array_like, shape (N,)
        Times [s].
    x : array_like, shape (N,) or (N, m)
        Channels (e.g. gyro, accelerometer, pitch angle); NaN = not sampled.
    f_range : (float, float)
        Search band for the fundamental [Hz].
    n_harmonics : int
        Harmonics summed per candidate.
    resolution : float
        Welch frequency resolution [Hz] (segment = 1 / resolution seconds).
    min_snr : float
        A spectral peak is a candidate only if its PSD exceeds the noise floor (median
        PSD in the band) by this factor.

    Returns
    -------
    FlappingFrequency

    Raises
    ------
    LogError
        Constant signals, or no spectral line standing ``min_snr`` above the noise floor
        in ``f_range`` (no flapping).
    """
    tt = np.asarray(t, dtype=float)
    xx = np.asarray(x, dtype=float)
    xx = xx[:, None] if xx.ndim == 1 else xx
    if xx.shape[0] != tt.size or tt.size < 16:
        raise LogError("flapping_frequency: t and x must have the same length (>= 16)")
    _tu, xu, dt = _uniform(tt, xx)
    fs = 1.0 / dt
    lo, hi = float(f_range[0]), min(float(f_range[1]), 0.45 * fs)
    if not 0 < lo < hi:
        raise LogError(f"f_range {f_range!r} is empty below Nyquist ({0.5 * fs:g} Hz)")
    spread = np.ptp(xu, axis=0)
    if np.all(spread <= 1e-12 * np.maximum(1.0, np.abs(xu).max(axis=0))):
        raise LogError("flapping_frequency: the signal is constant; no flapping to detect")
    f, p = _psd(xu, fs, min(resolution, lo / 2))
    band = (f >= lo) & (f <= hi)
    floor = np.median(p[band], axis=0)
    floor = np.where(floor > 0, floor, np.max(p, axis=0) * 1e-12 + 1e-300)
    pn = np.sum(p / floor, axis=1) / xx.shape[1]  # normalised, averaged over channels
    df = f[1] - f[0]
    peaks, _ = _sps.find_peaks(pn)
    cand = peaks[band[peaks] & (pn[peaks] > min_snr)]
    if cand.size == 0:
        raise LogError(
            f"no flapping found: no spectral line in {lo:g}-{hi:g} Hz stands {min_snr:g}x "
            f"above the noise floor (largest {pn[band].max():.3g}x)"
        )

    def _at(freq: float) -> float:
        if freq > f[-1]:
            return 0.0
        half = max(1.0, 0.01 * freq / df)
        sel = np.abs(f - freq) <= half * df + 1e-12
        return float(pn[sel].max()) if np.any(sel) else 0.0

    def _refine(k: int) -> float:
        if 0 < k < pn.size - 1:
            a, b, c = np.log(pn[k - 1 : k + 2] + 1e-300)
            den = a - 2 * b + c
            if den < 0:
                return float(f[k] + 0.5 * (a - c) / den * df)
        return float(f[k])

    scores = []
    for k in cand:
        f0 = _refine(int(k))
        scores.append(sum(_at(h * f0) for h in range(1, n_harmonics + 1)))
    best = int(cand[int(np.argmax(scores))])
    f0 = _refine(best)
    hp = np.array([_at(h * f0) for h in range(1, n_harmonics + 1)])
    return FlappingFrequency(frequency=f0, snr=float(pn[best]), harmonic_power=hp)


def _table(edges: np.ndarray, amp_ok: np.ndarray, method: str, channel: str) -> StrokeTable:
    period = np.diff(edges)
    k = period.size
    med = np.empty(k)
    for i in range(k):
        lo, hi = max(0, i - 5), min(k, i + 6)
        med[i] = np.median(period[lo:hi])
    valid = (np.abs(period / med - 1.0) <= 0.4) & amp_ok
    n_bad = int(np.count_nonzero(~valid))
    if n_bad:
        warnings.warn(
            f"{n_bad} of {k} strokes marked invalid (period off the local median by > 40 % "
            "or no flapping amplitude: gaps, dropouts or segments without flapping)",
            LogWarning,
            stacklevel=3,
        )
    return StrokeTable(t_start=edges, period=period, frequency=1.0 / period, valid=valid,
                       method=method, channel=channel)


def _check_count(edges: np.ndarray, min_strokes: int, what: str) -> None:
    if edges.size - 1 < min_strokes:
        raise LogError(
            f"{what}: found {max(edges.size - 1, 0)} complete strokes, need at least "
            f"{min_strokes} (record too short, or no flapping)"
        )


def strokes_from_wing_angle(
    t: ArrayLike,
    wing_angle: ArrayLike,
    *,
    f_range: tuple[float, float] = (1.0, 20.0),
    hysteresis: float = 0.3,
    min_strokes: int = 3,
    channel: str = "wing_angle",
) -> StrokeTable:
    """Stroke edges at the tops of the wing angle (phase 0 = largest wing angle).

    Parameters
    ----------
    t : array_like, shape (N,)
        Times [s].
    wing_angle : array_like, shape (N,)
        Wing angle [rad], positive tip up; NaN = not sampled.
    f_range : (float, float)
        Band of plausible flapping frequencies [Hz].
    hysteresis : float
        Schmitt-trigger half-width as a fraction of the robust half-amplitude.
    min_strokes : int
        Fewer complete strokes raise LogError.
    channel : str
        Name recorded in the table.

    Returns
    -------
    StrokeTable
    """
    tt = np.asarray(t, dtype=float)
    w = np.asarray(wing_angle, dtype=float)
    if w.ndim != 1 or w.size != tt.size:
        raise LogError("wing_angle must be 1-D with the length of t")
    if not 0.0 < hysteresis < 1.0:
        raise LogError(f"hysteresis must lie in (0, 1), got {hysteresis!r}")
    f0 = flapping_frequency(tt, w, f_range=f_range).frequency
    tu, wu, dt = _uniform(tt, w[:, None])
    wu = wu[:, 0]
    n_per = max(3, round(1.0 / (f0 * dt)))
    centred = wu - uniform_filter1d(wu, n_per, mode="nearest")
    amp = 0.5 * (np.percentile(centred, 95) - np.percentile(centred, 5))
    if amp <= 0:
        raise LogError("wing angle has no oscillation (constant signal)")
    hi_level, lo_level = hysteresis * amp, -hysteresis * amp
    # clipping: runs of >= 3 consecutive samples at the extreme value, in several strokes
    top = wu.max()
    at_top = np.isclose(wu, top, rtol=0, atol=1e-9 * max(np.ptp(wu), 1e-300))
    run3 = at_top[:-2] & at_top[1:-1] & at_top[2:]
    starts = np.count_nonzero(run3[1:] & ~run3[:-1]) + int(run3[0]) if run3.size else 0
    clipped = starts >= 2
    if clipped:
        warnings.warn(
            f"wing angle is clipped at {top:.4g} rad on {int(at_top.sum())} samples; the "
            "tops are timed at the middle of each clipped run",
            LogWarning,
            stacklevel=2,
        )
    state = np.zeros(wu.size, dtype=np.int8)
    s = 0
    for i, v in enumerate(centred):  # Schmitt trigger
        if s <= 0 and v > hi_level:
            s = 1
        elif s >= 0 and v < lo_level:
            s = -1
        state[i] = s
    rise = np.nonzero((state[1:] == 1) & (state[:-1] != 1))[0] + 1
    fall = np.nonzero((state[1:] != 1) & (state[:-1] == 1))[0] + 1
    if state[0] == 1:
        fall = fall[fall > 0]
    m = max(2, round(0.15 / (f0 * dt)))
    tops = []
    for r in rise:
        after = fall[fall > r]
        if after.size == 0:
            break
        e = after[0]
        seg = wu[r:e]
        if clipped and np.any(at_top[r:e]):
            run = np.nonzero(at_top[r:e])[0] + r
            tops.append(0.5 * (tu[run[0]] + tu[run[-1]]))
            continue
        k = r + int(np.argmax(seg))
        lo_i, hi_i = max(0, k - m), min(wu.size, k + m + 1)
        if hi_i - lo_i >= 5:
            # local cubic least squares: its stationary point handles asymmetric tops
            x = (tu[lo_i:hi_i] - tu[k]) / dt
            c3, c2, c1, _ = np.polyfit(x, wu[lo_i:hi_i], 3)
            roots = np.roots([3 * c3, 2 * c2, c1]) if abs(c3) > 1e-14 * abs(c2) else \
                np.array([-c1 / (2 * c2)]) if c2 != 0 else np.array([])
            roots = roots[np.isreal(roots)].real
            roots = roots[(np.abs(roots) <= m + 0.5) & (6 * c3 * roots + 2 * c2 < 0)]
            if roots.size:
                tops.append(tu[k] + dt * roots[np.argmin(np.abs(roots))])
                continue
        tops.append(tu[k])
    edges = np.asarray(tops)
    _check_count(edges, min_strokes, "strokes_from_wing_angle")
    # amplitude per stroke: collapsed excursions = no flapping
    amp_k = np.array([np.ptp(centred[(tu >= a) & (tu <= b)]) if np.any((tu >= a) & (tu <= b))
                      else 0.0 for a, b in itertools.pairwise(edges)])
    return _table(edges, amp_k > 0.5 * np.median(amp_k), "wing_angle", channel)


def strokes_from_signals(
    t: ArrayLike,
    x: ArrayLike,
    *,
    names: Sequence[str] | None = None,
    f_range: tuple[float, float] = (1.0, 20.0),
    phase_offset: float = 0.0,
    track_window: float | None = None,
    min_strokes: int = 3,
) -> StrokeTable:
    """Stroke edges from the flapping fundamental of inertial channels (no wing channel).

    Parameters
    ----------
    t : array_like, shape (N,)
        Times [s].
    x : array_like, shape (N,) or (N, m)
        Channels (gyro, accelerometer, attitude); NaN = not sampled.
    names : sequence of str, optional
        Channel names (for the table and messages).
    f_range : (float, float)
        Search band of the fundamental [Hz].
    phase_offset : float
        Phase [cycles] of the wing top relative to the crest of the timing channel's
        fundamental, when known; edges are moved by −phase_offset strokes.
    track_window : float, optional
        Short-time spectrum window [s] for following drift; default 8 periods.
    min_strokes : int
        Fewer complete strokes raise LogError.

    Returns
    -------
    StrokeTable
        ``channel`` names the channel whose fundamental timed the edges.
    """
    tt = np.asarray(t, dtype=float)
    xx = np.asarray(x, dtype=float)
    xx = xx[:, None] if xx.ndim == 1 else xx
    names = list(names) if names is not None else [f"x{i}" for i in range(xx.shape[1])]
    if len(names) != xx.shape[1]:
        raise LogError("names must name every column of x")
    ff = flapping_frequency(tt, xx, f_range=f_range)
    f0 = ff.frequency
    tu, xu, dt = _uniform(tt, xx)
    fs = 1.0 / dt
    # timing channel: the largest fundamental relative to its own noise floor
    f, p = _psd(xu, fs, min(0.1, f0 / 4))
    k0 = int(np.argmin(np.abs(f - f0)))
    floor = np.median(p, axis=0)
    best = int(np.argmax(p[max(0, k0 - 1) : k0 + 2].max(axis=0) / np.maximum(floor, 1e-300)))
    y = xu[:, best] - np.mean(xu[:, best])
    # short-time tracking of the fundamental
    win = track_window if track_window is not None else 8.0 / f0
    nwin = min(y.size, max(16, round(win * fs)))
    hop = max(1, nwin // 4)
    centers, freqs = [], []
    f_prev = f0
    nfft = 8 * int(2 ** np.ceil(np.log2(nwin)))
    hann = np.hanning(nwin)
    fgrid = np.fft.rfftfreq(nfft, dt)
    for start in range(0, y.size - nwin + 1, hop):
        seg = y[start : start + nwin]
        spec = np.abs(np.fft.rfft((seg - seg.mean()) * hann, nfft)) ** 2
        sel = (fgrid > 0.8 * f_prev) & (fgrid < 1.2 * f_prev)
        if not np.any(sel):
            continue
        kk = np.nonzero(sel)[0][int(np.argmax(spec[sel]))]
        if 0 < kk < spec.size - 1:
            a, b, c = np.log(spec[kk - 1 : kk + 2] + 1e-300)
            den = a - 2 * b + c
            fk = fgrid[kk] + (0.5 * (a - c) / den * (fgrid[1] - fgrid[0]) if den < 0 else 0.0)
        else:
            fk = fgrid[kk]
        centers.append(tu[start] + 0.5 * nwin * dt)
        freqs.append(fk)
        f_prev = fk
    if centers:
        f_track = np.interp(tu, centers, freqs)
    else:
        f_track = np.full(tu.size, f0)
    # complex demodulation about the tracked phase
    phi_ref = 2 * np.pi * np.concatenate([[0.0], np.cumsum(0.5 * (f_track[1:] + f_track[:-1])
                                                            * dt)])
    z_raw = y * np.exp(-1j * phi_ref)
    cut = 0.3 * float(np.min(f_track))
    z = zero_phase_filter(z_raw.real, fs, cut) + 1j * zero_phase_filter(z_raw.imag, fs, cut)
    phase = phi_ref + np.unwrap(np.angle(z)) - 2 * np.pi * phase_offset
    if np.any(np.diff(phase) <= 0):
        warnings.warn("demodulated phase is not monotonic in places (weak or erratic "
                      "flapping); edges there are unreliable", LogWarning, stacklevel=2)
        phase = np.maximum.accumulate(phase)
    # edges where the phase passes multiples of 2 pi, away from the filter's end effects
    guard = 1.0 / f0
    inner = (tu >= tu[0] + guard) & (tu <= tu[-1] - guard)
    k_lo = int(np.ceil(phase[inner][0] / (2 * np.pi)))
    k_hi = int(np.floor(phase[inner][-1] / (2 * np.pi)))
    targets = 2 * np.pi * np.arange(k_lo, k_hi + 1)
    uniq, idx = np.unique(phase, return_index=True)
    edges = np.interp(targets, uniq, tu[idx])
    _check_count(edges, min_strokes, "strokes_from_signals")
    amp = np.abs(z)
    amp_k = np.interp(0.5 * (edges[:-1] + edges[1:]), tu, amp)
    return _table(edges, amp_k > 0.25 * np.median(amp_k), "spectral", names[best])


def detect_strokes(
    log: Any,
    *,
    method: str = "auto",
    channels: Sequence[str] | None = None,
    f_range: tuple[float, float] = (1.0, 20.0),
    hysteresis: float = 0.3,
    phase_offset: float = 0.0,
    min_strokes: int = 3,
) -> StrokeTable:
    """Detect wing strokes in a flight log (``orn.data.detect_strokes``).

    Parameters
    ----------
    log : FlightLog or mapping
        A :class:`~ornithopter.log.FlightLog` (or any mapping with ``"t"`` and channel
        arrays).
    method : {"auto", "wing_angle", "spectral"}
        ``"auto"`` uses ``wing_angle_meas`` or ``wing_angle`` when present (and not
        all-NaN), else the spectral method on ``channels``.
    channels : sequence of str, optional
        Channels for the spectral method; default those present among gyro_y, q, acc_z,
        theta, gyro_x, acc_x.
    f_range, hysteresis, phase_offset, min_strokes :
        As in :func:`strokes_from_wing_angle` / :func:`strokes_from_signals`.

    Returns
    -------
    StrokeTable

    Raises
    ------
    LogError
        No usable channel, constant signals, no flapping, or fewer than ``min_strokes``.

    Warns
    -----
    LogWarning
        When falling back to the spectral method (no wing channel), on clipping, gaps and
        invalid strokes — each saying what was done.
    """
    if method not in ("auto", "wing_angle", "spectral"):
        raise LogError(f"method must be 'auto', 'wing_angle' or 'spectral', got {method!r}")
    t = np.asarray(log.t if hasattr(log, "t") else log["t"], dtype=float)

    def _has(name: str) -> bool:
        return name in log and np.any(np.isfinite(np.asarray(log[name], dtype=float)))

    if method in ("auto", "wing_angle"):
        for name in _WING_CHANNELS:
            if _has(name):
                return strokes_from_wing_angle(t, np.asarray(log[name], dtype=float),
                                               f_range=f_range, hysteresis=hysteresis,
                                               min_strokes=min_strokes, channel=name)
        if method == "wing_angle":
            raise LogError("no wing-angle channel (wing_angle_meas / wing_angle) in the log")
    names = list(channels) if channels is not None else [c for c in _SPECTRAL_CHANNELS
                                                          if _has(c)]
    missing = [c for c in names if not _has(c)]
    if missing:
        raise LogError(f"channels {missing} are not in the log (or all NaN)")
    if not names:
        raise LogError("no wing-angle channel and none of "
                       f"{list(_SPECTRAL_CHANNELS)} to find the flapping frequency from")
    if method == "auto":
        warnings.warn(
            f"no wing-angle channel: strokes from the flapping fundamental of {names}; "
            "phase 0 is the crest of the timing channel's fundamental, not the wing top "
            "(use phase_offset= if the offset is known)",
            LogWarning,
            stacklevel=2,
        )
    x = np.column_stack([np.asarray(log[c], dtype=float) for c in names])
    return strokes_from_signals(t, x, names=names, f_range=f_range, phase_offset=phase_offset,
                                min_strokes=min_strokes)

