"""How well the stroke-averaged LTI model represents an LTP model: averaged eigenvalues
against Floquet exponents, the harmonic-balance hierarchy between them, and a homotopy in
the amplitude of the periodic part.

The averaged model ẋ = Ā x is the zeroth (N = 0) truncation of Wereley's harmonic state
space (:func:`ornithopter.linear.harmonic.harmonic_state_space`), and first-order
averaging: its eigenvalues approximate the Floquet exponents log(μ)/T when the periodic
part A(t) − Ā is small against the forcing frequency, ε = ‖A − Ā‖ T / (2π) ≪ 1 (Sanders,
Verhulst & Murdock, *Averaging Methods in Nonlinear Dynamical Systems*, 2007, ch. 2). With
ε of order one the periodic coefficients can stabilise a mode the average calls unstable
(vibrational stabilisation; the Kapitza pendulum, Landau & Lifshitz, *Mechanics*, §30) —
or the reverse. :func:`averaging_check` quantifies this:

- ``zeroth_block_error``: ‖𝒜(N = 0) − Ā‖ (the averaged model *is* harmonic balance with
  no harmonics: a check of the averaging code against the harmonic code);
- ``harmonic_exponents``: Floquet-exponent estimates of the harmonic state space for
  N = 0, 1, 2, …, converging to the monodromy's log(μ)/T;
- ``homotopy``: the spectral radius of the monodromy of Ā + s (A(t) − Ā) for s ∈ [0, 1]:
  exp(max Re eig(Ā) T) at s = 0, the LTP model at s = 1;
- ``frozen_rows``: the spectral radius when the periodic part of chosen rows (state
  equations) is replaced by its mean — which equations carry the effect.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ornithopter.errors import ModelError
from ornithopter.linear.floquet_analysis import floquet
from ornithopter.linear.harmonic import harmonic_state_space
from ornithopter.linear.ltp import LTPModel

__all__ = ["AveragingCheck", "averaging_check"]


@dataclass(frozen=True, eq=False)
class AveragingCheck:
    """Averaged model against the LTP model (module docstring).

    Attributes
    ----------
    state_names : tuple of str
    period : float
        T [s].
    averaged_eigenvalues : ndarray of complex, shape (n,)
        eig(Ā) [1/s], by decreasing real part.
    floquet_exponents : ndarray of complex, shape (n,)
        log(μ)/T on the principal branch (Im in (−ω/2, ω/2]) [1/s], by decreasing real part.
    multipliers : ndarray of complex, shape (n,)
        μ, by decreasing modulus.
    harmonic_exponents : dict
        N -> Floquet-exponent estimates of the harmonic state space truncated at N
        harmonics (N = 0 gives eig(Ā)), by decreasing real part [1/s].
    zeroth_block_error : float
        max |𝒜(N = 0) − Ā| [1/s].
    homotopy : ndarray, shape (k, 2)
        Rows (s, spectral radius of Ā + s (A − Ā)).
    frozen_rows : dict
        Row-group label -> spectral radius with those rows' periodic part removed.
    oscillation : float
        ε = T mean_t ‖A(t) − Ā‖₂ / (2π), averaging's small parameter [-].
    """

    state_names: tuple[str, ...]
    period: float
    averaged_eigenvalues: NDArray[np.complex128]
    floquet_exponents: NDArray[np.complex128]
    multipliers: NDArray[np.complex128]
    harmonic_exponents: dict[int, NDArray[np.complex128]]
    zeroth_block_error: float
    homotopy: NDArray[np.float64]
    frozen_rows: dict[str, float]
    oscillation: float

    @property
    def averaged_unstable(self) -> bool:
        """The averaged model has an eigenvalue with positive real part (beyond 1e-9)."""
        return bool(np.max(self.averaged_eigenvalues.real) > 1e-9)


def _by_real(z: NDArray[np.complex128]) -> NDArray[np.complex128]:
    return z[np.lexsort((np.round(z.imag, 8), -np.round(z.real, 8)))]


def _radius(ltp: LTPModel, A: NDArray[np.float64], n_steps: int) -> float:
    m = LTPModel(A, ltp.B, ltp.period, state_names=ltp.state_names,
                 input_names=ltp.input_names, interpolation=ltp.interpolation)
    return float(np.max(np.abs(floquet(m, n_steps=n_steps).multipliers)))


def averaging_check(ltp: LTPModel, *, harmonics: Sequence[int] = (0, 1, 2, 4, 8),
                    homotopy: ArrayLike | None = None,
                    row_groups: Mapping[str, Sequence[str]] | None = None,
                    n_steps: int = 400) -> AveragingCheck:
    """Compare the averaged model of ``ltp`` with its Floquet analysis.

    Parameters
    ----------
    ltp : LTPModel
        Time as independent variable (e.g. :func:`ornithopter.control.design.reduced_plant`
        of the flight model's linearization, without neutral directions or with them).
    harmonics : sequence of int
        Truncation orders N of the harmonic state space.
    homotopy : array_like, optional
        Amplitudes s of the periodic part (default 0, 0.1, …, 1).
    row_groups : mapping, optional
        Label -> state names whose equations' periodic part is frozen in turn.
    n_steps : int
        Magnus-4 steps per period of each Floquet analysis.

    Returns
    -------
    AveragingCheck
    """
    if not isinstance(ltp, LTPModel):
        raise ModelError(f"ltp must be an LTPModel, got {type(ltp).__name__}")
    if ltp.independent_variable != "time":
        raise ModelError("averaging_check needs time as the independent variable")
    T = ltp.period
    w = 2.0 * np.pi / T
    avg = ltp.averaged()
    Ab = np.asarray(avg.A)
    lam = _by_real(np.linalg.eigvals(Ab))
    fl = floquet(ltp, n_steps=n_steps)
    mu = np.asarray(fl.multipliers)
    ex = np.log(mu.astype(complex)) / T
    ex = ex - 1j * w * np.ceil(ex.imag / w - 0.5)
    hx: dict[int, NDArray[np.complex128]] = {}
    zeroth = float("nan")
    for N in harmonics:
        if isinstance(N, bool) or int(N) != N or N < 0:
            raise ModelError(f"harmonics must be non-negative integers, got {N!r}")
        hm = harmonic_state_space(ltp, int(N))
        if int(N) == 0:
            zeroth = float(np.max(np.abs(hm.A - Ab)))
        hx[int(N)] = _by_real(hm.floquet_exponents())
    s_grid = np.linspace(0.0, 1.0, 11) if homotopy is None else np.asarray(homotopy, float)
    osc = ltp.A - Ab[None]
    hom = np.array([[s, _radius(ltp, Ab[None] + s * osc, n_steps)] for s in s_grid])
    frozen: dict[str, float] = {}
    for label, rows in (row_groups or {}).items():
        try:
            ir = [ltp.state_names.index(r) for r in rows]
        except ValueError as exc:
            raise ModelError(f"unknown state in row group {label!r}: {exc}") from None
        A = np.array(ltp.A)
        A[:, ir, :] = Ab[ir, :]
        frozen[str(label)] = _radius(ltp, A, n_steps)
    eps = float(T * np.mean(np.linalg.norm(osc, 2, axis=(1, 2))) / (2.0 * np.pi))
    for arr in (lam, ex, mu, hom):
        arr.setflags(write=False)
    return AveragingCheck(state_names=ltp.state_names, period=T, averaged_eigenvalues=lam,
                          floquet_exponents=_by_real(ex), multipliers=mu,
                          harmonic_exponents=hx, zeroth_block_error=zeroth, homotopy=hom,
                          frozen_rows=frozen, oscillation=eps)
