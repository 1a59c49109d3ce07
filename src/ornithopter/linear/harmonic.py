"""Harmonic balance: the truncated harmonic state space (HSS) of an LTP model.

For ẋ = A(t) x + B(t) u, y = C(t) x + D(t) u with A(t) = Σ_k A_k e^{i k ω t}, the
exponentially modulated periodic (EMP) signals x(t) = Σ_n x_n e^{(s + i n ω) t} satisfy

    s X = (𝒜 − 𝒩) X + ℬ U,    Y = 𝒞 X + 𝒟 U,

with X = (…, x₋₁, x₀, x₁, …), 𝒜 the block-Toeplitz matrix of the Fourier coefficients
(block (j, l) = A_{j−l}), 𝒩 = blkdiag(i n ω I) and ℬ, 𝒞, 𝒟 likewise (Wereley, PhD thesis,
MIT 1991, ch. 3; Wereley & Hall, ACC 1990, "Frequency response of linear time periodic
systems"). The harmonic transfer function is G(s) = 𝒞 (sI − 𝒜 + 𝒩)⁻¹ ℬ + 𝒟.

Truncating to harmonics −N … N, the eigenvalues of 𝒜 − 𝒩 approximate the Floquet exponents
λ + i k ω (each exponent appears once per harmonic shift k); the copies whose eigenvector
lies mostly on the central block (n = 0) are the most accurate (Zhou & Hagiwara,
*Automatica* 38, 2002, on truncated HSS convergence).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ornithopter.errors import ModelError
from ornithopter.linear.ltp import LTPModel

__all__ = ["HarmonicModel", "harmonic_state_space"]


def _toeplitz(coef: NDArray[np.complex128], N: int) -> NDArray[np.complex128]:
    """Block Toeplitz matrix with block (j, l) = X_{j−l}, j, l = −N … N, from coefficients
    X_k, k = −2N … 2N (index 2N + k)."""
    K, r, c = coef.shape
    size = 2 * N + 1
    out = np.zeros((size * r, size * c), dtype=complex)
    mid = (K - 1) // 2
    for j in range(size):
        for l in range(size):
            k = j - l
            if abs(k) <= mid:
                out[j * r : (j + 1) * r, l * c : (l + 1) * c] = coef[mid + k]
    return out


@dataclass(frozen=True, eq=False)
class HarmonicModel:
    """Truncated harmonic state space sX = 𝒜̃ X + ℬ U, Y = 𝒞 X + 𝒟 U with 𝒜̃ = 𝒜 − 𝒩.

    Attributes
    ----------
    A, B, C, D : ndarray of complex
        Shapes ((2N+1) n, (2N+1) n), ((2N+1) n, (2N+1) m), ((2N+1) p, (2N+1) n),
        ((2N+1) p, (2N+1) m); block rows/columns ordered by harmonic −N … N.
    n_harmonics : int
        N.
    omega : float
        ω = 2π / T [rad/s].
    n_states, n_inputs, n_outputs : int
        n, m, p of the underlying LTP model.
    """

    A: NDArray[np.complex128]
    B: NDArray[np.complex128]
    C: NDArray[np.complex128]
    D: NDArray[np.complex128]
    n_harmonics: int
    omega: float
    n_states: int
    n_inputs: int
    n_outputs: int

    @property
    def eigenvalues(self) -> NDArray[np.complex128]:
        """All (2N + 1) n eigenvalues of 𝒜 − 𝒩 [1/s]."""
        return np.linalg.eigvals(self.A)

    def floquet_exponents(self) -> NDArray[np.complex128]:
        """Estimates of the n Floquet exponents on the principal branch [1/s].

        Of the (2N + 1) n eigenvalues, the n whose eigenvectors carry the largest share of
        their norm on the central harmonic block are kept and shifted by −i k ω onto the
        strip Im λ ∈ (−ω/2, ω/2].
        """
        lam, V = np.linalg.eig(self.A)
        n, N = self.n_states, self.n_harmonics
        centre = V[N * n : (N + 1) * n, :]
        share = np.linalg.norm(centre, axis=0) / np.linalg.norm(V, axis=0)
        pick = np.argsort(-share, kind="stable")[:n]
        out = lam[pick]
        w = self.omega
        k = np.ceil(out.imag / w - 0.5)  # nearest shift with Im in (-w/2, w/2]
        out = out - 1j * k * w
        return out[np.lexsort((out.imag, out.real))]

    def transfer(self, s: complex) -> NDArray[np.complex128]:
        """The truncated harmonic transfer function G(s) = 𝒞 (sI − 𝒜̃)⁻¹ ℬ + 𝒟.

        Block (j, l) maps the input harmonic l to the output harmonic j: for an input
        u(t) = û e^{(s + i l ω) t}, the steady output contains ŷ_j e^{(s + i j ω) t} with
        ŷ_j = G_{jl}(s) û.
        """
        size = self.A.shape[0]
        X = np.linalg.solve(complex(s) * np.eye(size) - self.A, self.B)
        return self.C @ X + self.D

    def block(self, G: NDArray[np.complex128], j: int, l: int) -> NDArray[np.complex128]:
        """Block (j, l) (harmonics −N … N) of a matrix returned by :meth:`transfer`."""
        N = self.n_harmonics
        if abs(j) > N or abs(l) > N:
            raise ModelError(f"harmonics must lie in [-{N}, {N}], got ({j}, {l})")
        p, m = self.n_outputs, self.n_inputs
        return G[(j + N) * p : (j + N + 1) * p, (l + N) * m : (l + N + 1) * m]


def harmonic_state_space(ltp: LTPModel, n_harmonics: int) -> HarmonicModel:
    """Truncated harmonic state space of an LTP model (Wereley 1991).

    Parameters
    ----------
    ltp : LTPModel
        The periodic model; its Fourier coefficients are the DFT of its samples
        (:meth:`LTPModel.fourier_coefficients`).
    n_harmonics : int
        N ≥ 0: harmonics −N … N are kept (the matrices have size (2N + 1) n).

    Returns
    -------
    HarmonicModel
    """
    if not isinstance(ltp, LTPModel):
        raise ModelError(f"ltp must be an LTPModel, got {type(ltp).__name__}")
    if isinstance(n_harmonics, bool) or int(n_harmonics) != n_harmonics or n_harmonics < 0:
        raise ModelError(f"n_harmonics must be a non-negative integer, got {n_harmonics!r}")
    N = int(n_harmonics)
    w = ltp.omega
    n = ltp.n_states
    mats = {k: _toeplitz(ltp.fourier_coefficients(k, 2 * N), N) for k in "ABCD"}
    shift = np.kron(np.diag(1j * w * np.arange(-N, N + 1)), np.eye(n))
    A = mats["A"] - shift
    for arr in (A, mats["B"], mats["C"], mats["D"]):
        arr.setflags(write=False)
    return HarmonicModel(
        A=A,
        B=mats["B"],
        C=mats["C"],
        D=mats["D"],
        n_harmonics=N,
        omega=w,
        n_states=n,
        n_inputs=ltp.n_inputs,
        n_outputs=ltp.n_outputs,
    )
