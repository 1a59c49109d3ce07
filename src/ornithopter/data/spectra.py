"""FFT amplitude spectra and power spectral densities (one-sided, windowed, with units).

The finite Fourier transform at arbitrary frequencies and the chirp-z spectrum live in
:mod:`ornithopter.data.fourier`; this module holds the FFT-grid products used to look at
flight data and to find the flapping lines.

Sources
-------
- Amplitude spectrum with window coherent-gain correction, PSD normalisation with the
  window's power (equivalent noise bandwidth) and Welch averaging: Heinzel, G., Rüdiger, A.
  & Schilling, R., "Spectrum and spectral density estimation by the Discrete Fourier
  transform (DFT)", Max-Planck-Institut für Gravitationsphysik, 2002, §§9–11;
  Welch, P. D., IEEE Trans. Audio Electroacoust. 15(2), 1967.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy import signal as _sps

from ornithopter.data.signal import _as_signal, _positive
from ornithopter.errors import LogError

__all__ = ["AmplitudeSpectrum", "PowerSpectralDensity", "amplitude_spectrum", "psd"]


@dataclass(frozen=True)
class AmplitudeSpectrum:
    """One-sided amplitude spectrum (result of :func:`amplitude_spectrum`).

    Attributes
    ----------
    frequency : numpy.ndarray, shape (M,)
        Frequencies [Hz].
    amplitude : numpy.ndarray, shape (M, ...)
        Amplitude of a sinusoid at each bin [unit] (a sinusoid A cos(2π f t + φ) on a bin
        gives A; the DC bin gives the mean).
    phase : numpy.ndarray, shape (M, ...)
        Phase φ of that cosine [rad], relative to the first sample.
    window : str
        Window used.
    unit : str
        Unit of ``amplitude``.
    """

    frequency: np.ndarray
    amplitude: np.ndarray
    phase: np.ndarray
    window: str
    unit: str


@dataclass(frozen=True)
class PowerSpectralDensity:
    """One-sided power spectral density (result of :func:`psd`).

    Attributes
    ----------
    frequency : numpy.ndarray, shape (M,)
        Frequencies [Hz].
    density : numpy.ndarray, shape (M, ...)
        One-sided PSD [unit²/Hz]; ∫ density df = variance of the (detrended) signal.
    enbw : float
        Equivalent noise bandwidth of one bin [Hz].
    n_segments : int
        Number of averaged (Welch) segments.
    unit : str
        Unit of ``density``.
    """

    frequency: np.ndarray
    density: np.ndarray
    enbw: float
    n_segments: int
    unit: str


def _window(name: str, n: int) -> np.ndarray:
    try:
        return _sps.get_window(name, n, fftbins=True)
    except ValueError as exc:
        raise LogError(f"unknown window {name!r}: {exc}") from None


def amplitude_spectrum(
    x: ArrayLike,
    fs: float,
    *,
    window: str = "hann",
    detrend: str = "mean",
    n_fft: int | None = None,
    unit: str = "",
) -> AmplitudeSpectrum:
    """One-sided amplitude spectrum of uniformly sampled data (axis 0).

    X_k = Σ_n w_n x_n e^{-i2πkn/N}; amplitude = 2 |X_k| / Σ w_n (coherent-gain
    correction, Heinzel et al. 2002 §9), halved at DC (and at Nyquist for even N).

    Parameters
    ----------
    x : array_like, shape (N, ...)
        Signal(s) [unit].
    fs : float
        Sample rate [Hz].
    window : str, default "hann"
        Any ``scipy.signal.get_window`` name (``"boxcar"`` for none).
    detrend : {"mean", "linear", "none"}
        Removed before windowing.
    n_fft : int, optional
        Zero-padded FFT length (≥ N) for a finer frequency grid.
    unit : str
        Unit of ``x`` (carried into the result).

    Returns
    -------
    AmplitudeSpectrum
    """
    arr = _prepare(x, detrend)
    fs = _positive(fs, "fs")
    n = arr.shape[0]
    nf = n if n_fft is None else int(n_fft)
    if nf < n:
        raise LogError(f"n_fft ({nf}) must be at least the signal length ({n})")
    w = _window(window, n)
    xw = arr * w.reshape((n,) + (1,) * (arr.ndim - 1))
    spec = np.fft.rfft(xw, n=nf, axis=0)
    amp = 2.0 * np.abs(spec) / w.sum()
    amp[0] *= 0.5
    if nf % 2 == 0:
        amp[-1] *= 0.5
    return AmplitudeSpectrum(
        frequency=np.fft.rfftfreq(nf, 1.0 / fs),
        amplitude=amp,
        phase=np.angle(spec),
        window=window,
        unit=unit,
    )


def psd(
    x: ArrayLike,
    fs: float,
    *,
    window: str = "hann",
    segment: float | None = None,
    overlap: float = 0.5,
    detrend: str = "mean",
    unit: str = "",
) -> PowerSpectralDensity:
    """One-sided power spectral density by Welch's averaged, windowed periodograms.

    S_k = 2 |X_k|² / (f_s Σ w_n²) per segment (doubled except at DC and Nyquist), then
    averaged over segments (Heinzel et al. 2002 §§9–11; Welch 1967). White noise of
    variance σ² gives S = 2σ² / f_s, and Σ S_k Δf equals the variance (Parseval).

    Parameters
    ----------
    x : array_like, shape (N, ...)
        Signal(s) [unit].
    fs : float
        Sample rate [Hz].
    window : str, default "hann"
        Segment window.
    segment : float, optional
        Segment length [s]; default the whole record (a single windowed periodogram).
    overlap : float, default 0.5
        Fractional overlap of segments, in [0, 1).
    detrend : {"mean", "linear", "none"}
        Removed from each segment.
    unit : str
        Unit of ``x``; the density is in unit²/Hz.

    Returns
    -------
    PowerSpectralDensity
    """
    arr = _as_signal(x)
    fs = _positive(fs, "fs")
    if detrend not in ("mean", "linear", "none"):
        raise LogError(f"detrend must be 'mean', 'linear' or 'none', got {detrend!r}")
    if not 0.0 <= overlap < 1.0:
        raise LogError(f"overlap must lie in [0, 1), got {overlap!r}")
    n = arr.shape[0]
    nper = n if segment is None else round(_positive(segment, "segment") * fs)
    if nper < 4 or nper > n:
        raise LogError(f"segment of {nper} samples must lie in [4, {n}]")
    w = _window(window, nper)
    nover = round(overlap * nper)
    step = nper - nover
    n_seg = 1 + (n - nper) // step
    dtr = {"mean": "constant", "linear": "linear", "none": False}[detrend]
    f, s = _sps.welch(
        arr, fs=fs, window=w, nperseg=nper, noverlap=nover, detrend=dtr, axis=0,
        scaling="density", return_onesided=True, average="mean",
    )
    enbw = fs * float(np.sum(w**2)) / float(np.sum(w)) ** 2
    return PowerSpectralDensity(
        frequency=f,
        density=s,
        enbw=enbw,
        n_segments=int(n_seg),
        unit=f"({unit})^2/Hz" if unit else "1/Hz",
    )


def _prepare(x: ArrayLike, detrend: str) -> np.ndarray:
    arr = _as_signal(x)
    if detrend == "mean":
        return arr - arr.mean(axis=0)
    if detrend == "linear":
        return _sps.detrend(arr, axis=0, type="linear")
    if detrend == "none":
        return arr.copy()
    raise LogError(f"detrend must be 'mean', 'linear' or 'none', got {detrend!r}")
