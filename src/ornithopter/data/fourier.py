"""Finite Fourier transforms at arbitrary frequencies and chirp-z zoom spectra.

The finite Fourier integral X(f) = ∫_0^T x(t) e^{−j2πft} dt of a sampled record, as used by
frequency-domain system identification (Klein & Morelli, *Aircraft System
Identification*, AIAA 2006, §7.2: the simple Euler approximation, eq. 7.9, and the
high-accuracy version that interpolates the data with cubic polynomials and applies end
corrections, after Press, Teukolsky, Vetterling & Flannery, *Numerical Recipes*, 3rd ed.,
§13.9, "Computing Fourier integrals using the FFT"); and the chirp-z transform
(Rabiner, Schafer & Rader 1969) for a dense spectrum on a narrow band.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.signal import czt

from ornithopter.errors import ModelError

__all__ = ["FourierTransform", "ZoomSpectrum", "czt_spectrum", "fourier_transform"]

_SMALL_THETA = 0.1  # below this |ωΔt| the weights use their series (max error 2e-11)
_CHUNK = 4_000_000  # complex entries of the e^{-jωt} block evaluated at once


@dataclass(frozen=True)
class FourierTransform:
    """Finite Fourier transform of a record at chosen frequencies.

    Attributes
    ----------
    frequency : ndarray (M,)
        Frequencies [Hz].
    values : ndarray (M,) or (M, m), complex
        X(f) = ∫_0^T x(t) e^{−j2πft} dt with t measured from the first sample
        [unit of x · s].
    duration : float
        T = (N − 1)Δt [s].
    method : str
        ``"cubic"`` or ``"simple"``.
    """

    frequency: np.ndarray
    values: np.ndarray
    duration: float
    method: str


def _weights(theta: np.ndarray) -> tuple[np.ndarray, ...]:
    """W(θ) and the cubic end-correction weights α_0..α_3(θ) (Numerical Recipes §13.9).

    For the kernel e^{+iθj}; use θ = −ωΔ for e^{−iωt}.
    """
    th = np.asarray(theta, dtype=float)
    small = np.abs(th) < _SMALL_THETA
    tb = np.where(small, 1.0, th)  # avoid division by zero in the closed forms
    t2, t4 = tb**2, tb**4
    c, s = np.cos(tb), np.sin(tb)
    c2, s2 = np.cos(2 * tb), np.sin(2 * tb)
    w = (6 + t2) / (3 * t4) * (3 - 4 * c + c2)
    a0 = ((-42 + 5 * t2) + (6 + t2) * (8 * c - c2)) / (6 * t4) + 1j * (
        (-12 * tb + 6 * tb**3) + (6 + t2) * s2
    ) / (6 * t4)
    a1 = (14 * (3 - t2) - 7 * (6 + t2) * c) / (6 * t4) + 1j * (30 * tb - 5 * (6 + t2) * s) / (
        6 * t4
    )
    a2 = (-4 * (3 - t2) + 2 * (6 + t2) * c) / (3 * t4) + 1j * (-12 * tb + 2 * (6 + t2) * s) / (
        3 * t4
    )
    a3 = (2 * (3 - t2) - (6 + t2) * c) / (6 * t4) + 1j * (6 * tb - (6 + t2) * s) / (6 * t4)
    if np.any(small):
        x = th
        x2, x4, x6 = x**2, x**4, x**6
        ws = 1 - 11 / 720 * x4 + 23 / 15120 * x6
        a0s = (-2 / 3 + x2 / 45 + 103 / 15120 * x4 - 169 / 226800 * x6) + 1j * x * (
            2 / 45 + 2 * x2 / 105 - 8 * x4 / 2835 + 86 * x6 / 467775
        )
        a1s = (7 / 24 - 7 * x2 / 180 + 5 * x4 / 3456 - 7 * x6 / 259200) + 1j * x * (
            7 / 72 - x2 / 168 + 11 * x4 / 72576 - 13 * x6 / 5987520
        )
        a2s = (-1 / 6 + x2 / 45 - 5 * x4 / 6048 + x6 / 64800) + 1j * x * (
            -7 / 90 + x2 / 210 - 11 * x4 / 90720 + 13 * x6 / 7484400
        )
        a3s = (1 / 24 - x2 / 180 + 5 * x4 / 24192 - x6 / 259200) + 1j * x * (
            7 / 360 - x2 / 840 + 11 * x4 / 362880 - 13 * x6 / 29937600
        )
        w = np.where(small, ws, w)
        a0 = np.where(small, a0s, a0)
        a1 = np.where(small, a1s, a1)
        a2 = np.where(small, a2s, a2)
        a3 = np.where(small, a3s, a3)
    return w, a0, a1, a2, a3


def _dft_sum(x: np.ndarray, omega: np.ndarray, dt: float) -> np.ndarray:
    """Σ_j x_j e^{−jω jΔt} for every ω, vectorised in frequency chunks."""
    n = x.shape[0]
    t = np.arange(n) * dt
    out = np.empty((omega.size, *x.shape[1:]), dtype=complex)
    step = max(1, _CHUNK // n)
    for i in range(0, omega.size, step):
        e = np.exp(-1j * np.outer(omega[i : i + step], t))
        out[i : i + step] = e @ x
    return out


def fourier_transform(
    x: ArrayLike,
    dt: float,
    frequencies: ArrayLike,
    *,
    method: str = "cubic",
) -> FourierTransform:
    """Finite Fourier integral of a uniformly sampled record at arbitrary frequencies.

    X(f) = ∫_0^T x(t) e^{−jωt} dt, ω = 2πf, T = (N−1)Δt, t from the first sample.

    ``method="simple"`` is Klein & Morelli's Euler approximation
    X ≈ Δt Σ_{i=0}^{N−1} x_i e^{−jωt_i} (eq. 7.9; its error is O(Δt) at the ends).
    ``method="cubic"`` interpolates the samples with cubic polynomials and adds end
    corrections (Numerical Recipes §13.9, eqs. 13.9.10-14; Klein & Morelli §7.2.2):
    X ≈ Δt {W(θ) Σ_j x_j e^{ijθ} + Σ_k α_k(θ) x_k + e^{iθ(N−1)} Σ_k α_k*(θ) x_{N−1−k}},
    θ = −ωΔt, exact for cubic polynomials and fourth-order accurate otherwise.

    Parameters
    ----------
    x : array_like, shape (N,) or (N, m)
        The record (m channels in columns), N >= 8 for ``"cubic"``.
    dt : float
        Sample interval Δt [s].
    frequencies : array_like, shape (M,)
        Frequencies [Hz], any values (need not be multiples of 1/T), below the Nyquist
        frequency 1/(2Δt).
    method : {"cubic", "simple"}
        Quadrature (see above).

    Returns
    -------
    FourierTransform
    """
    x = np.asarray(x, dtype=float)
    f = np.atleast_1d(np.asarray(frequencies, dtype=float))
    if x.ndim not in (1, 2) or x.shape[0] < 2:
        raise ModelError(f"x must be (N,) or (N, m) with N >= 2; got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ModelError("x must be finite (no NaN or inf)")
    if not (np.isfinite(dt) and dt > 0):
        raise ModelError(f"dt must be positive; got {dt!r}")
    if f.ndim != 1 or not np.all(np.isfinite(f)):
        raise ModelError("frequencies must be a finite 1-D array")
    if np.any(np.abs(f) > 0.5 / dt * (1 + 1e-12)):
        raise ModelError(f"frequencies above the Nyquist frequency {0.5 / dt:g} Hz")
    if method not in ("cubic", "simple"):
        raise ModelError(f"method must be 'cubic' or 'simple'; got {method!r}")
    n = x.shape[0]
    omega = 2 * np.pi * f
    s = _dft_sum(x, omega, dt)
    if method == "simple":
        values = dt * s
    else:
        if n < 8:
            raise ModelError(f"the cubic method needs N >= 8 samples; got {n}")
        w, a0, a1, a2, a3 = _weights(-omega * dt)
        shape = (-1,) + (1,) * (x.ndim - 1)
        w, a0, a1, a2, a3 = (v.reshape(shape) for v in (w, a0, a1, a2, a3))
        head = a0 * x[0] + a1 * x[1] + a2 * x[2] + a3 * x[3]
        tail = np.conj(a0) * x[-1] + np.conj(a1) * x[-2] + np.conj(a2) * x[-3] + np.conj(
            a3
        ) * x[-4]
        endphase = np.exp(-1j * omega * dt * (n - 1)).reshape(shape)
        values = dt * (w * s + head + endphase * tail)
    return FourierTransform(frequency=f, values=values, duration=(n - 1) * dt, method=method)


@dataclass(frozen=True)
class ZoomSpectrum:
    """Chirp-z (zoom) spectrum on a frequency band.

    Attributes
    ----------
    frequency : ndarray (M,)
        Uniform grid f_start..f_stop [Hz].
    values : ndarray (M,) or (M, m), complex
        Δt Σ_i x_i e^{−j2πf t_i} (the rectangle-rule Fourier integral) [unit · s].
    amplitude : ndarray, like ``values``, real
        Single-sided amplitude 2|Σ_i x_i e^{−j2πf t_i}| / N [unit of x]; a sinusoid of
        amplitude A at a frequency of the grid that is a multiple of 1/(NΔt) reads A.
    """

    frequency: np.ndarray
    values: np.ndarray
    amplitude: np.ndarray


def czt_spectrum(
    x: ArrayLike,
    dt: float,
    *,
    f_start: float,
    f_stop: float,
    n_points: int,
) -> ZoomSpectrum:
    """Spectrum on a dense uniform grid between two frequencies by the chirp-z transform.

    Evaluates X_k = Σ_i x_i A^{−i} W^{ik} with A = e^{j2πf_start Δt} and
    W = e^{−j2π(f_stop − f_start)Δt/(M−1)} (scipy.signal.czt), i.e. the DFT sum at
    f_k = f_start + k (f_stop − f_start)/(M − 1), at O((N + M) log(N + M)) cost.

    Parameters
    ----------
    x : array_like, shape (N,) or (N, m)
        The record (channels in columns).
    dt : float
        Sample interval [s].
    f_start, f_stop : float
        Band edges [Hz], 0 <= f_start < f_stop <= Nyquist.
    n_points : int
        Grid points M >= 2.

    Returns
    -------
    ZoomSpectrum
    """
    x = np.asarray(x, dtype=float)
    if x.ndim not in (1, 2) or x.shape[0] < 2 or not np.all(np.isfinite(x)):
        raise ModelError(f"x must be finite, (N,) or (N, m) with N >= 2; got {x.shape}")
    if not (np.isfinite(dt) and dt > 0):
        raise ModelError(f"dt must be positive; got {dt!r}")
    nyq = 0.5 / dt
    if not (0 <= f_start < f_stop <= nyq * (1 + 1e-12)):
        raise ModelError(f"need 0 <= f_start < f_stop <= {nyq:g} Hz; got {f_start}, {f_stop}")
    if int(n_points) != n_points or n_points < 2:
        raise ModelError(f"n_points must be an integer >= 2; got {n_points!r}")
    m = int(n_points)
    w = np.exp(-2j * np.pi * (f_stop - f_start) * dt / (m - 1))
    a = np.exp(2j * np.pi * f_start * dt)
    s = czt(x, m=m, w=w, a=a, axis=0)
    freq = f_start + np.arange(m) * (f_stop - f_start) / (m - 1)
    return ZoomSpectrum(frequency=freq, values=dt * s, amplitude=2.0 * np.abs(s) / x.shape[0])
