"""Designed input signals: doublet, 3-2-1-1 and orthogonal phase-optimised multisines.

Morelli, E. A., "Multiple input design for real-time parameter estimation in the frequency
domain", 13th IFAC Symposium on System Identification, 2003 (and Klein & Morelli,
*Aircraft System Identification*, AIAA 2006, §9.3): each input is a sum of harmonics of
the record length T, different inputs use interleaved (disjoint) harmonics so they are
mutually orthogonal over [0, T], the phases start from Schroeder's (Schroeder, IEEE Trans.
Information Theory 16, 1970) and are then optimised to minimise the relative peak factor
RPF = (max u − min u) / (2√2 rms(u)) (= 1 for a single sinusoid). For a flapping vehicle
the harmonics within a guard band of the flapping frequency and its multiples are left
out, so the designed excitation is not confused with the periodic flapping response.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import brentq, minimize

from ornithopter.errors import ModelError

__all__ = [
    "Doublet",
    "Input3211",
    "Multisine",
    "MultisineDesign",
    "design_multisines",
    "doublet",
    "input_3211",
    "relative_peak_factor",
    "schroeder_phases",
]


def _pulses(t: np.ndarray, start: float, widths, signs, amplitude: float) -> np.ndarray:
    u = np.zeros_like(t, dtype=float)
    edge = start
    for w, s in zip(widths, signs):
        u[(t >= edge) & (t < edge + w)] = s * amplitude
        edge += w
    return u


@dataclass(frozen=True)
class Doublet:
    """A doublet: +amplitude for ``width`` seconds, then −amplitude for ``width``.

    Attributes
    ----------
    amplitude : float
        Pulse height [input unit].
    width : float
        Duration of each half [s].
    start : float
        Time of the leading edge [s].
    """

    amplitude: float
    width: float
    start: float = 0.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.width) and self.width > 0):
            raise ModelError(f"doublet width must be positive; got {self.width!r}")

    def __call__(self, t: ArrayLike) -> np.ndarray:
        """Values at times t [s] (0 outside the doublet)."""
        t = np.asarray(t, dtype=float)
        return _pulses(t, self.start, (self.width,) * 2, (1, -1), self.amplitude)


@dataclass(frozen=True)
class Input3211:
    """A 3-2-1-1 input: pulses of 3Δ, 2Δ, Δ, Δ with alternating sign (Klein & Morelli §9.2).

    Attributes
    ----------
    amplitude : float
        Pulse height [input unit].
    unit : float
        Δ, the shortest pulse [s].
    start : float
        Time of the leading edge [s].
    """

    amplitude: float
    unit: float
    start: float = 0.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.unit) and self.unit > 0):
            raise ModelError(f"3-2-1-1 pulse unit must be positive; got {self.unit!r}")

    def __call__(self, t: ArrayLike) -> np.ndarray:
        """Values at times t [s] (0 outside the manoeuvre)."""
        t = np.asarray(t, dtype=float)
        d = self.unit
        return _pulses(t, self.start, (3 * d, 2 * d, d, d), (1, -1, 1, -1), self.amplitude)


def doublet(t: ArrayLike, *, amplitude: float, width: float, start: float = 0.0) -> np.ndarray:
    """Doublet sampled on a time grid (see :class:`Doublet`).

    Parameters
    ----------
    t : array_like
        Times [s].
    amplitude : float
        Pulse height [input unit].
    width : float
        Duration of each half [s].
    start : float, default 0
        Leading edge [s].

    Returns
    -------
    ndarray, like ``t`` [input unit]
    """
    return Doublet(amplitude, width, start)(t)


def input_3211(t: ArrayLike, *, amplitude: float, unit: float, start: float = 0.0) -> np.ndarray:
    """3-2-1-1 input sampled on a time grid (see :class:`Input3211`).

    Parameters
    ----------
    t : array_like
        Times [s].
    amplitude : float
        Pulse height [input unit].
    unit : float
        Shortest pulse Δ [s] (the pulses last 3Δ, 2Δ, Δ, Δ).
    start : float, default 0
        Leading edge [s].

    Returns
    -------
    ndarray, like ``t`` [input unit]
    """
    return Input3211(amplitude, unit, start)(t)


def relative_peak_factor(u: ArrayLike) -> float:
    """Relative peak factor (max u − min u) / (2√2 rms(u)) of a sampled signal.

    Morelli (2003); equals 1 for a single sinusoid and 1/√2 for a square wave (the
    least peaky signal of a given rms); lower means more energy for a given amplitude.

    Parameters
    ----------
    u : array_like (N,)
        Samples (rms taken about zero).

    Returns
    -------
    float
    """
    u = np.asarray(u, dtype=float)
    rms = np.sqrt(np.mean(u**2))
    if rms == 0:
        raise ModelError("relative peak factor of a zero signal is undefined")
    return float((u.max() - u.min()) / (2 * np.sqrt(2) * rms))


def schroeder_phases(power: ArrayLike) -> np.ndarray:
    """Schroeder's low-peak-factor phases φ_k = −2π Σ_{i<k} (k − i) p_i, φ_1 = 0.

    Schroeder (1970), eq. (11), as written by Morelli (2003) eq. (5), with p_i the
    fraction of the power in harmonic i (p sums to 1).

    Parameters
    ----------
    power : array_like (M,)
        Relative powers of the harmonics (normalised here).

    Returns
    -------
    ndarray (M,)
        Phases [rad], wrapped to (−π, π].
    """
    p = np.asarray(power, dtype=float)
    if p.ndim != 1 or p.size == 0 or np.any(p < 0) or p.sum() <= 0:
        raise ModelError("power must be a non-empty 1-D array of non-negative numbers")
    p = p / p.sum()
    k = np.arange(1, p.size + 1)
    phi = np.array([-2 * np.pi * np.sum((kk - k[: kk - 1]) * p[: kk - 1]) for kk in k])
    return np.angle(np.exp(1j * phi))


@dataclass(frozen=True)
class Multisine:
    """One multisine input u(t) = Σ_k A_k cos(2π f_k t + φ_k), periodic with period T.

    Attributes
    ----------
    frequencies : ndarray (M,)
        f_k = k_j / T [Hz].
    amplitudes : ndarray (M,)
        A_k [input unit].
    phases : ndarray (M,)
        φ_k [rad].
    harmonics : ndarray of int (M,)
        The harmonic numbers k_j of 1/T.
    period : float
        T [s].
    """

    frequencies: np.ndarray
    amplitudes: np.ndarray
    phases: np.ndarray
    harmonics: np.ndarray
    period: float

    def __call__(self, t: ArrayLike) -> np.ndarray:
        """Values at times t [s]."""
        t = np.asarray(t, dtype=float)
        arg = 2 * np.pi * np.multiply.outer(t, self.frequencies) + self.phases
        return np.cos(arg) @ self.amplitudes

    @property
    def rms(self) -> float:
        """Root mean square over a period, sqrt(Σ A_k²/2) [input unit]."""
        return float(np.sqrt(np.sum(self.amplitudes**2) / 2))


@dataclass(frozen=True)
class MultisineDesign:
    """A set of mutually orthogonal phase-optimised multisines.

    Attributes
    ----------
    inputs : tuple of Multisine
        One per input channel.
    duration : float
        Record length T [s].
    excluded : tuple of (float, float)
        Frequency bands left out (flapping harmonics ± guard) [Hz].
    rpf : tuple of float
        Relative peak factor of each designed input (on a fine grid over one period).
    schroeder_rpf : tuple of float
        Relative peak factor with Schroeder's phases, the starting point.
    """

    inputs: tuple[Multisine, ...]
    duration: float
    excluded: tuple[tuple[float, float], ...]
    rpf: tuple[float, ...]
    schroeder_rpf: tuple[float, ...]

    def __call__(self, t: ArrayLike) -> np.ndarray:
        """All inputs at times t [s], shape (len(t), n_inputs)."""
        return np.stack([u(t) for u in self.inputs], axis=-1)

    def evaluate(self, t: ArrayLike) -> np.ndarray:
        """Same as calling the design: (len(t), n_inputs) [input units]."""
        return self(t)


def _synth(h: np.ndarray, amp: np.ndarray, phi: np.ndarray, n_grid: int) -> np.ndarray:
    """Σ A cos(2π h j / n + φ) on j = 0..n-1 by an inverse real FFT."""
    spec = np.zeros(n_grid // 2 + 1, dtype=complex)
    spec[h] = 0.5 * amp * np.exp(1j * phi) * n_grid
    return np.fft.irfft(spec, n=n_grid)


def _rpf_grid(h, amp, phi, n_grid) -> float:
    return relative_peak_factor(_synth(h, amp, phi, n_grid))


def _optimise_phases(h, amp, phi0, n_grid, *, n_clip: int, p_norms) -> np.ndarray:
    """Minimise the peak of Σ A cos(..+φ): clipping iterations, then L_p minimisation.

    The clipping step (Van der Ouderaa, Schoukens & Renneboog, IEEE Trans. Instrum. Meas.
    37, 1988) clips the signal and takes the phases of the clipped signal's harmonics;
    the L_p step minimises ||u||_p (p rising towards the max norm) over the phases with
    its analytic gradient by BFGS (Morelli 2003 minimises the RPF over the phases by
    a gradient method starting from Schroeder's). The best phases seen are returned.
    """
    best_phi, best = phi0.copy(), _rpf_grid(h, amp, phi0, n_grid)
    phi = phi0.copy()
    for _ in range(n_clip):
        u = _synth(h, amp, phi, n_grid)
        c = 0.85 * np.max(np.abs(u))
        spec = np.fft.rfft(np.clip(u, -c, c))
        phi = np.angle(spec[h])
        r = _rpf_grid(h, amp, phi, n_grid)
        if r < best:
            best, best_phi = r, phi.copy()
    phi = best_phi.copy()

    for p in p_norms:
        def cost(x, p=p):
            u = _synth(h, amp, x, n_grid)
            m = np.max(np.abs(u))
            v = u / m
            s = np.sum(np.abs(v) ** p)
            val = m * s ** (1 / p)
            g_t = s ** (1 / p - 1) * np.abs(v) ** (p - 1) * np.sign(v)  # d||u||_p / du
            G = np.fft.rfft(g_t)[h]
            # du/dφ_k = −A_k sin(ω_k t + φ_k): Σ g sin(..) = Im(e^{iφ} conj(G))
            grad = -amp * np.imag(np.exp(1j * x) * np.conj(G))
            return val, grad

        res = minimize(cost, phi, jac=True, method="BFGS",
                       options={"maxiter": 500, "gtol": 1e-10})
        phi = res.x
        r = _rpf_grid(h, amp, phi, n_grid)
        if r < best:
            best, best_phi = r, phi.copy()
    return np.angle(np.exp(1j * best_phi))


def design_multisines(
    n_inputs: int,
    duration: float,
    *,
    f_min: float,
    f_max: float,
    amplitude: float | ArrayLike = 1.0,
    flap_frequency: float | None = None,
    guard: float = 0.25,
    power: ArrayLike | None = None,
    n_grid: int | None = None,
    start_at_zero: bool = True,
) -> MultisineDesign:
    """Design mutually orthogonal phase-optimised multisine inputs (Morelli 2003).

    The admissible frequencies are the harmonics k/T of the record length T in
    [f_min, f_max], minus those within ``guard`` of a multiple of ``flap_frequency``;
    they are dealt out to the inputs in turn (interleaved), so every input covers the
    band and the inputs are orthogonal over [0, T]. For each input the phases start at
    Schroeder's (and two deterministic variants of them) and are optimised for a low
    relative peak factor, keeping the best; then, if
    ``start_at_zero``, the time origin is shifted (φ_k += 2π f_k τ) so the input starts at
    zero, which keeps the RPF and the orthogonality. The amplitudes are finally scaled so
    that the peak |u| over a period equals ``amplitude``.

    Parameters
    ----------
    n_inputs : int
        Number of input channels.
    duration : float
        Record length T [s] (the inputs are periodic with this period).
    f_min, f_max : float
        Band of the excitation [Hz], 0 < f_min < f_max.
    amplitude : float or array_like (n_inputs,), default 1.0
        Peak |u| of each input [input unit].
    flap_frequency : float, optional
        Flapping frequency [Hz]; its multiples ± ``guard`` are excluded.
    guard : float, default 0.25
        Half-width of the excluded bands [Hz].
    power : array_like (M_i,), optional
        Relative power of each harmonic of an input (default flat).
    n_grid : int, optional
        Samples per period for the peak-factor optimisation (default: a power of two
        at least 32 times the highest harmonic number).
    start_at_zero : bool, default True
        Shift each input's time origin to a zero crossing.

    Returns
    -------
    MultisineDesign

    Raises
    ------
    ModelError
        Bad arguments, or fewer than two admissible harmonics per input.
    """
    if int(n_inputs) != n_inputs or n_inputs < 1:
        raise ModelError(f"n_inputs must be a positive integer; got {n_inputs!r}")
    n_inputs = int(n_inputs)
    if not (np.isfinite(duration) and duration > 0):
        raise ModelError(f"duration must be positive; got {duration!r}")
    if not (0 < f_min < f_max):
        raise ModelError(f"need 0 < f_min < f_max; got {f_min}, {f_max}")
    if guard < 0:
        raise ModelError(f"guard must be >= 0; got {guard}")
    amps = np.broadcast_to(np.asarray(amplitude, dtype=float), (n_inputs,)).copy()
    if np.any(amps <= 0):
        raise ModelError("amplitude must be positive")
    T = float(duration)
    k = np.arange(int(np.ceil(f_min * T - 1e-9)), int(np.floor(f_max * T + 1e-9)) + 1)
    k = k[k >= 1]
    f = k / T
    excluded: list[tuple[float, float]] = []
    if flap_frequency is not None:
        if not (np.isfinite(flap_frequency) and flap_frequency > 0):
            raise ModelError(f"flap_frequency must be positive; got {flap_frequency!r}")
        j = np.arange(1, int(np.floor((f_max + guard) / flap_frequency)) + 1)
        excluded = [(float(m * flap_frequency - guard), float(m * flap_frequency + guard))
                    for m in j]
        near = np.zeros(f.size, dtype=bool)
        for lo, hi in excluded:
            near |= (f >= lo) & (f <= hi)
        k, f = k[~near], f[~near]
    if k.size < 2 * n_inputs:
        raise ModelError(
            f"only {k.size} admissible harmonics of 1/T = {1 / T:g} Hz in "
            f"[{f_min}, {f_max}] Hz for {n_inputs} inputs (need >= 2 each): lengthen the "
            "record or widen the band"
        )
    grid = n_grid or max(512, 1 << int(np.ceil(np.log2(32 * k.max()))))
    if grid <= 2 * k.max():
        raise ModelError(f"n_grid = {grid} too small for harmonic {k.max()}")
    inputs, rpfs, schroeder = [], [], []
    for i in range(n_inputs):
        hi_ = k[i::n_inputs]
        pw = np.ones(hi_.size) if power is None else np.asarray(power, dtype=float)
        if pw.shape != hi_.shape or np.any(pw <= 0):
            raise ModelError(f"power must have {hi_.size} positive entries for input {i}")
        a = np.sqrt(pw / pw.sum())
        phi0 = schroeder_phases(pw)
        schroeder.append(_rpf_grid(hi_, a, phi0, grid))
        # deterministic multi-start: Schroeder's phases, their mirror image, and Schroeder's
        # with every other harmonic inverted; the lowest peak factor wins
        best_r = np.inf
        for start in (phi0, -phi0, phi0 + np.pi * (np.arange(hi_.size) % 2)):
            cand = _optimise_phases(hi_, a, start, grid, n_clip=60,
                                    p_norms=(8, 16, 32, 64, 128))
            r = _rpf_grid(hi_, a, cand, grid)
            if r < best_r:
                best_r, phi = r, cand
        if start_at_zero:
            u = _synth(hi_, a, phi, grid)
            jz = np.flatnonzero((u[:-1] <= 0) & (u[1:] > 0))
            if jz.size:
                j0 = int(jz[0])
                def fun(tau, hi_=hi_, a=a, phi=phi):
                    return float(np.sum(a * np.cos(2 * np.pi * hi_ * tau + phi)))
                tau = brentq(fun, j0 / grid, (j0 + 1) / grid, xtol=1e-15)
                phi = np.angle(np.exp(1j * (phi + 2 * np.pi * hi_ * tau)))
        u = _synth(hi_, a, phi, grid)
        scale = amps[i] / np.max(np.abs(u))
        rpfs.append(relative_peak_factor(u))
        inputs.append(Multisine(frequencies=hi_ / T, amplitudes=a * scale, phases=phi,
                                harmonics=hi_.copy(), period=T))
    return MultisineDesign(inputs=tuple(inputs), duration=T, excluded=tuple(excluded),
                           rpf=tuple(rpfs), schroeder_rpf=tuple(schroeder))
