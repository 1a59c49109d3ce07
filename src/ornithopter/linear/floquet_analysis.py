"""State-transition and monodromy matrices, Floquet multipliers and exponents, and the
Floquet–Lyapunov factorisation of a linear time-periodic system ẋ = A(t) x.

The state-transition matrix over [t0, t1] is the ordered product of sub-interval
propagators, each the matrix exponential of a Magnus expansion built from A(t) at
Gauss–Legendre nodes:

- ``"magnus4"`` (default, order 4): Ω = h/2 (A₁ + A₂) + (√3/12) h² (A₂A₁ − A₁A₂), nodes
  c = 1/2 ∓ √3/6 (Blanes, Casas & Ros, *Physics Reports* 470, 2009, eq. (253));
- ``"magnus6"`` (order 6): three Gauss nodes, the commutator-free-of-high-order scheme of
  Blanes, Casas & Ros (2009), eq. (257);
- ``"magnus2"`` (order 2): the exponential midpoint rule Ω = h A(t + h/2).

The monodromy M = Φ(t0 + T, t0) gives the Floquet multipliers μ = eig(M); the system is
asymptotically stable iff every |μ| < 1 (Floquet theory: Yakubovich & Starzhinskii,
*Linear Differential Equations with Periodic Coefficients*, 1975, ch. II; Grauer & Hubbard
2013, periodic-orbit stability). The Floquet exponents are λ = ln(μ) / T on the principal
branch, Im λ ∈ (−π/T, π/T]: they are defined only modulo i 2π / T, so compare them with the
averaged model's eigenvalues on the same branch (SPEC §7).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

from ornithopter.errors import ConvergenceWarning, ModelError, OrnithopterWarning

__all__ = [
    "ExponentComparison",
    "FloquetLyapunov",
    "FloquetResult",
    "NeutralMultiplier",
    "compare_with_averaged",
    "expm_batch",
    "floquet",
    "floquet_lyapunov",
    "floquet_multipliers",
    "monodromy",
    "propagators",
    "transition_matrix",
]

Method = Literal["magnus2", "magnus4", "magnus6"]
_METHODS = ("magnus2", "magnus4", "magnus6")
_ORDER = {"magnus2": 2, "magnus4": 4, "magnus6": 6}


def _sampler(
    A_of_t: Any, vectorized: bool = False
) -> Callable[[NDArray[np.float64]], NDArray[np.float64]]:
    """A vectorised evaluator times (k,) -> (k, n, n) for an LTPModel or any callable."""
    if hasattr(A_of_t, "A_at"):
        return lambda t: np.asarray(A_of_t.A_at(t), dtype=float)
    if not callable(A_of_t):
        raise ModelError("A_of_t must be a callable A(t) -> (n, n) or an LTPModel")

    def sample(t: NDArray[np.float64]) -> NDArray[np.float64]:
        if vectorized:
            out = np.asarray(A_of_t(t), dtype=float)
            if out.ndim != 3 or out.shape[0] != len(t):
                raise ModelError(
                    f"a vectorized A_of_t(t) must return shape (len(t), n, n), got {out.shape}"
                )
        else:
            out = np.stack([np.asarray(A_of_t(float(tk)), dtype=float) for tk in t])
        if out.ndim != 3 or out.shape[1] != out.shape[2]:
            raise ModelError(f"A_of_t(t) must return a square matrix, got shape {out.shape[1:]}")
        if not np.all(np.isfinite(out)):
            raise ModelError("A_of_t(t) returned non-finite values")
        return out

    return sample


# Padé-13 coefficients and the 1-norm bound θ₁₃ of Higham, SIAM J. Matrix Anal. Appl. 26
# (2005), "The scaling and squaring method for the matrix exponential revisited", Table 2.1
_PADE13 = (
    64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0,
    129060195264000.0, 10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0,
    40840800.0, 960960.0, 16380.0, 182.0, 1.0,
)
_THETA13 = 5.371920351148152


def expm_batch(X: NDArray[np.float64]) -> NDArray[np.float64]:
    """Matrix exponentials of a stack (k, n, n) by scaling and squaring with the [13/13]
    Padé approximant (Higham 2005, Algorithm 2.3 without the lower-degree shortcuts), each
    matrix scaled by its own power of two. Vectorised with batched matmul: no per-matrix
    Python loop, and no dependence on BLAS threading for small n.

    Parameters
    ----------
    X : ndarray, shape (k, n, n) or (n, n)
        Real matrices.

    Returns
    -------
    ndarray
        e^X, same shape.
    """
    X = np.asarray(X, dtype=float)
    if X.ndim == 2:
        return expm_batch(X[None])[0]
    k, n, _ = X.shape
    norm1 = np.abs(X).sum(axis=1).max(axis=1)  # induced 1-norm of each matrix
    with np.errstate(divide="ignore"):
        s = np.where(norm1 > _THETA13, np.ceil(np.log2(norm1 / _THETA13)), 0.0).astype(int)
    A = X / (2.0 ** s)[:, None, None]
    b = _PADE13
    eye = np.eye(n)
    A2 = A @ A
    A4 = A2 @ A2
    A6 = A4 @ A2
    U = A @ (A6 @ (b[13] * A6 + b[11] * A4 + b[9] * A2)
             + b[7] * A6 + b[5] * A4 + b[3] * A2 + b[1] * eye)
    V = A6 @ (b[12] * A6 + b[10] * A4 + b[8] * A2) + b[6] * A6 + b[4] * A4 + b[2] * A2 \
        + b[0] * eye
    R = np.linalg.solve(V - U, V + U)
    for j in range(int(s.max()) if k else 0):
        sel = s > j
        R[sel] = R[sel] @ R[sel]
    return R


def _check_steps(n_steps: int) -> int:
    if isinstance(n_steps, bool) or int(n_steps) != n_steps or n_steps < 1:
        raise ModelError(f"n_steps must be a positive integer, got {n_steps!r}")
    return int(n_steps)


def propagators(
    A_of_t: Any,
    t0: float,
    t1: float,
    n_steps: int,
    *,
    method: Method = "magnus4",
    vectorized: bool = False,
) -> NDArray[np.float64]:
    """Sub-interval transition matrices Φ(t_{k+1}, t_k) on a uniform grid over [t0, t1].

    Parameters
    ----------
    A_of_t : callable or LTPModel
        ``A_of_t(t) -> (n, n)``.
    t0, t1 : float
        Interval [s].
    n_steps : int
        Number of equal sub-intervals.
    method : {"magnus2", "magnus4", "magnus6"}
        Magnus integrator (module docstring).
    vectorized : bool
        Whether ``A_of_t`` accepts an array of times (k,) and returns (k, n, n); much
        faster than one call per node.

    Returns
    -------
    ndarray, shape (n_steps, n, n)
    """
    if method not in _METHODS:
        raise ModelError(f"method must be one of {_METHODS}, got {method!r}")
    n_steps = _check_steps(n_steps)
    if not (np.isfinite(t0) and np.isfinite(t1)):
        raise ModelError("t0 and t1 must be finite")
    sample = _sampler(A_of_t, vectorized)
    h = (float(t1) - float(t0)) / n_steps
    ts = float(t0) + h * np.arange(n_steps)
    if method == "magnus2":
        omega = h * sample(ts + 0.5 * h)
    elif method == "magnus4":
        d = np.sqrt(3.0) / 6.0
        A1 = sample(ts + (0.5 - d) * h)
        A2 = sample(ts + (0.5 + d) * h)
        omega = 0.5 * h * (A1 + A2) + (np.sqrt(3.0) / 12.0) * h * h * (A2 @ A1 - A1 @ A2)
    else:  # magnus6, Blanes, Casas & Ros (2009) eq. (257)
        d = np.sqrt(15.0) / 10.0
        A1 = sample(ts + (0.5 - d) * h)
        A2 = sample(ts + 0.5 * h)
        A3 = sample(ts + (0.5 + d) * h)
        a1 = h * A2
        a2 = (np.sqrt(15.0) * h / 3.0) * (A3 - A1)
        a3 = (10.0 * h / 3.0) * (A3 - 2.0 * A2 + A1)

        def com(X: NDArray, Y: NDArray) -> NDArray:
            return X @ Y - Y @ X

        C1 = com(a1, a2)
        C2 = -(1.0 / 60.0) * com(a1, 2.0 * a3 + C1)
        omega = a1 + a3 / 12.0 + (1.0 / 240.0) * com(-20.0 * a1 - a3 + C1, a2 + C2)
    return expm_batch(omega)


def _chain(steps: NDArray[np.float64]) -> NDArray[np.float64]:
    """Cumulative products Φ(t_k, t_0), k = 0 … n_steps."""
    n = steps.shape[1]
    out = np.empty((steps.shape[0] + 1, n, n))
    out[0] = np.eye(n)
    for k in range(steps.shape[0]):
        out[k + 1] = steps[k] @ out[k]
    return out


def transition_matrix(
    A_of_t: Any,
    t0: float,
    t1: float,
    n_steps: int,
    *,
    method: Method = "magnus4",
    vectorized: bool = False,
) -> NDArray[np.float64]:
    """The state-transition matrix Φ(t1, t0) of ẋ = A(t) x (product of sub-interval
    propagators, :func:`propagators`).

    Parameters
    ----------
    A_of_t : callable or LTPModel
        ``A_of_t(t) -> (n, n)``.
    t0, t1 : float
        Interval [s].
    n_steps : int
        Equal sub-intervals.
    method : {"magnus2", "magnus4", "magnus6"}
        Magnus integrator.
    vectorized : bool
        Whether ``A_of_t`` accepts an array of times.

    Returns
    -------
    ndarray, shape (n, n)
    """
    steps = propagators(A_of_t, t0, t1, n_steps, method=method, vectorized=vectorized)
    return _chain(steps)[-1]


def _period(A_of_t: Any, period: float | None) -> float:
    if period is None:
        if hasattr(A_of_t, "period"):
            return float(A_of_t.period)
        raise ModelError("period is required for a callable A_of_t")
    T = float(period)
    if not (np.isfinite(T) and T > 0):
        raise ModelError(f"period must be positive, got {period}")
    if hasattr(A_of_t, "A_at") and not np.isclose(T, A_of_t.period, rtol=1e-12):
        raise ModelError(f"period {T} differs from the LTP model's period {A_of_t.period}")
    return T


def monodromy(
    A_of_t: Any,
    period: float,
    n_steps: int,
    *,
    t0: float = 0.0,
    method: Method = "magnus4",
    vectorized: bool = False,
) -> NDArray[np.float64]:
    """The monodromy matrix M = Φ(t0 + T, t0) of a T-periodic ẋ = A(t) x.

    Parameters
    ----------
    A_of_t : callable or LTPModel
        ``A_of_t(t) -> (n, n)``, periodic with ``period``.
    period : float
        T [s].
    n_steps : int
        Sub-intervals per period.
    t0 : float
        Start time (phase) [s]; the multipliers do not depend on it.
    method : {"magnus2", "magnus4", "magnus6"}
        Integrator of each sub-interval.
    vectorized : bool
        Whether ``A_of_t`` accepts an array of times (see :func:`propagators`).

    Returns
    -------
    ndarray, shape (n, n)
    """
    T = _period(A_of_t, period)
    return transition_matrix(A_of_t, t0, t0 + T, n_steps, method=method, vectorized=vectorized)


def _sort_multipliers(mu: NDArray[np.complex128]) -> NDArray[np.intp]:
    return np.lexsort((-mu.imag, -mu.real, -np.round(np.abs(mu), 12)))


def floquet_multipliers(
    A_of_t: Callable[[float], ArrayLike] | Any,
    period: float,
    n_steps: int,
    *,
    t0: float = 0.0,
    method: Method = "magnus4",
    vectorized: bool = False,
) -> NDArray[np.complex128]:
    """Floquet multipliers (eigenvalues of the monodromy) of a T-periodic ẋ = A(t) x.

    Parameters
    ----------
    A_of_t : callable
        ``A_of_t(t) -> (n, n)`` with A(t + T) = A(t) (an LTPModel is accepted too).
    period : float
        T [s].
    n_steps : int
        Sub-intervals per period of the Magnus product (error O(n_steps^-4) for
        ``"magnus4"``).
    t0, method, vectorized
        See :func:`monodromy`.

    Returns
    -------
    ndarray of complex, shape (n,)
        Sorted by decreasing modulus.
    """
    M = monodromy(A_of_t, period, n_steps, t0=t0, method=method, vectorized=vectorized)
    mu = np.linalg.eigvals(M)
    return mu[_sort_multipliers(mu)]


@dataclass(frozen=True)
class NeutralMultiplier:
    """A multiplier identified with an expected neutral direction.

    Attributes
    ----------
    name : str
        The direction's name (e.g. "north", "heading", "phase").
    index : int
        Index into ``FloquetResult.multipliers``.
    multiplier : complex
        The multiplier assigned (the unassigned one closest to 1).
    residual : float
        ‖(M − I) d‖ / ‖d‖ for the direction d.
    chain_length : int
        Smallest k with ‖(M − I)^k d‖ / ‖d‖ ≤ tol: 1 for an eigenvector, > 1 for a
        generalized eigenvector (a Jordan chain, e.g. heading feeding position).
    """

    name: str
    index: int
    multiplier: complex
    residual: float
    chain_length: int


@dataclass(frozen=True, eq=False)
class FloquetResult:
    """Floquet analysis of a T-periodic linear system.

    Attributes
    ----------
    period : float
        T [s].
    t0 : float
        Start time [s] of the monodromy Φ(t0 + T, t0).
    times : ndarray, shape (n_steps + 1,)
        t0 + k T / n_steps [s].
    transitions : ndarray, shape (n_steps + 1, n, n)
        Φ(times[k], t0).
    monodromy : ndarray, shape (n, n)
        M = Φ(t0 + T, t0).
    multipliers : ndarray of complex, shape (n,)
        eig(M), by decreasing modulus.
    eigenvectors : ndarray, shape (n, n)
        Column i is the right eigenvector of ``multipliers[i]``.
    exponents : ndarray of complex, shape (n,)
        ln(μ) / T [1/s], principal branch (Im in (−π/T, π/T]); defined modulo i 2π/T.
    neutral : tuple of NeutralMultiplier
        The multipliers identified with the expected neutral directions given.
    stable : bool
        All |μ| < 1 apart from the neutral ones.
    spectral_radius : float
        max |μ| over the non-neutral multipliers (0 if none).
    state_names : tuple of str
        State names (``x0 …`` for a bare callable).
    method : str
        Integrator used.
    error_estimate : float
        Richardson estimate of the relative error of the monodromy,
        max|M_n − M_{n/2}| / ((2^p − 1) max|M_n|) for a method of order p (nan when not
        computed).
    """

    period: float
    t0: float
    times: NDArray[np.float64]
    transitions: NDArray[np.float64]
    monodromy: NDArray[np.float64]
    multipliers: NDArray[np.complex128]
    eigenvectors: NDArray[np.complex128]
    exponents: NDArray[np.complex128]
    neutral: tuple[NeutralMultiplier, ...]
    stable: bool
    spectral_radius: float
    state_names: tuple[str, ...]
    method: str
    error_estimate: float = float("nan")

    def compare_with_averaged(self, lti: Any) -> ExponentComparison:
        """Pair the exponents with an averaged model's eigenvalues
        (:func:`compare_with_averaged`)."""
        return compare_with_averaged(self, lti)

    def lyapunov(self, *, real: bool = True) -> FloquetLyapunov:
        """The Floquet–Lyapunov factorisation Φ(t) = P(t) e^{R t} (:func:`floquet_lyapunov`)."""
        return floquet_lyapunov(self, real=real)


def floquet(
    ltp: Any,
    *,
    period: float | None = None,
    n_steps: int | None = None,
    t0: float = 0.0,
    method: Method = "magnus4",
    neutral: Mapping[str, ArrayLike | str] | Sequence[str] | None = None,
    neutral_tol: float = 1e-6,
    vectorized: bool = False,
    estimate_error: bool = True,
    error_tol: float = 1e-6,
) -> FloquetResult:
    """Floquet analysis: transition matrices over one period, monodromy, multipliers,
    exponents, neutral multipliers and the stability test.

    Parameters
    ----------
    ltp : LTPModel or callable
        The system (its A(t)); a callable ``A(t) -> (n, n)`` needs ``period``.
    period : float, optional
        T [s]; defaults to the LTP model's period.
    n_steps : int, optional
        Sub-intervals per period; default ``max(ltp.n_t, 100)`` for an LTP model, 200
        for a callable.
    t0 : float
        Start time (phase) [s].
    method : {"magnus2", "magnus4", "magnus6"}
        Integrator of each sub-interval.
    neutral : mapping or sequence, optional
        Expected neutral directions (SPEC §7: north, east, heading, altitude, the phase
        along the orbit): a state name (the unit vector of that state), or a mapping
        name -> state name or direction vector (n,). Each direction d is checked to lie in
        the generalized eigenspace of μ = 1 (‖(M − I)^k d‖ ≤ ``neutral_tol`` ‖d‖ for some
        k ≤ the number of directions) and is assigned the unassigned multiplier closest to
        1; those are excluded from the stability test. A direction that fails the check is
        reported with an ``OrnithopterWarning`` and not excluded.
    neutral_tol : float
        Tolerance of that check.
    vectorized : bool
        Whether a callable accepts an array of times (see :func:`propagators`).
    estimate_error : bool
        Also form the monodromy with half the steps (50 % more work) and report the
        Richardson error estimate (``FloquetResult.error_estimate``).
    error_tol : float
        A ``ConvergenceWarning`` with the estimate is issued when it exceeds this.

    Returns
    -------
    FloquetResult
    """
    T = _period(ltp, period)
    if n_steps is None:
        n_steps = max(int(ltp.n_t), 100) if hasattr(ltp, "n_t") else 200
    steps = propagators(ltp, t0, t0 + T, n_steps, method=method, vectorized=vectorized)
    trans = _chain(steps)
    M = trans[-1]
    err = float("nan")
    if estimate_error and n_steps >= 2:
        half = propagators(ltp, t0, t0 + T, n_steps // 2, method=method, vectorized=vectorized)
        # an odd n_steps halves to a different grid; the estimate still bounds the order
        ratio = (n_steps / (n_steps // 2)) ** _ORDER[method] - 1.0
        err = float(np.max(np.abs(M - _chain(half)[-1])) / ratio / max(np.max(np.abs(M)), 1e-300))
        if err > error_tol:
            warnings.warn(
                f"Floquet monodromy error estimate {err:.3g} exceeds {error_tol:g} with "
                f"{n_steps} {method} steps per period; increase n_steps",
                ConvergenceWarning,
                stacklevel=2,
            )
    n = M.shape[0]
    names = tuple(ltp.state_names) if hasattr(ltp, "state_names") else tuple(
        f"x{i}" for i in range(n)
    )
    mu, V = np.linalg.eig(M)
    order = _sort_multipliers(mu)
    mu, V = mu[order], V[:, order]
    with np.errstate(divide="ignore"):
        expo = np.log(mu.astype(complex)) / T

    found: list[NeutralMultiplier] = []
    if neutral is not None:
        items: list[tuple[str, Any]]
        if isinstance(neutral, Mapping):
            items = list(neutral.items())
        else:
            items = [(str(s), str(s)) for s in neutral]
        assigned: set[int] = set()
        E = M - np.eye(n)
        for name, spec in items:
            if isinstance(spec, str):
                if spec not in names:
                    raise ModelError(f"neutral direction {name!r}: no state named {spec!r}")
                d = np.zeros(n)
                d[names.index(spec)] = 1.0
            else:
                d = np.asarray(spec, dtype=float).reshape(-1)
                if d.shape != (n,) or not np.any(d):
                    raise ModelError(f"neutral direction {name!r} must be a nonzero ({n},)")
            dn = float(np.linalg.norm(d))
            r = d.copy()
            residuals = []
            for _ in range(len(items)):
                r = E @ r
                residuals.append(float(np.linalg.norm(r)) / dn)
            ok = [k + 1 for k, res in enumerate(residuals) if res <= neutral_tol]
            free = [i for i in range(n) if i not in assigned]
            if not ok or not free:
                warnings.warn(
                    f"expected neutral direction {name!r} is not neutral: "
                    f"|(M - I)^k d|/|d| = {[f'{x:.3g}' for x in residuals]} "
                    f"(tolerance {neutral_tol:g})",
                    OrnithopterWarning,
                    stacklevel=2,
                )
                continue
            i = min(free, key=lambda i: abs(mu[i] - 1.0))
            assigned.add(i)
            found.append(NeutralMultiplier(name, i, complex(mu[i]), residuals[0], ok[0]))
    skip = {f.index for f in found}
    rest = [abs(mu[i]) for i in range(n) if i not in skip]
    rho = float(max(rest)) if rest else 0.0
    times = t0 + np.arange(n_steps + 1) * (T / n_steps)
    for arr in (times, trans, mu, V, expo):
        arr.setflags(write=False)
    return FloquetResult(
        period=T,
        t0=float(t0),
        times=times,
        transitions=trans,
        monodromy=trans[-1],
        multipliers=mu,
        eigenvectors=V,
        exponents=expo,
        neutral=tuple(found),
        stable=bool(rho < 1.0),
        spectral_radius=rho,
        state_names=names,
        method=method,
        error_estimate=err,
    )


@dataclass(frozen=True, eq=False)
class FloquetLyapunov:
    """Floquet–Lyapunov factorisation Φ(t, t0) = P(t) e^{R (t − t0)}, P periodic.

    Attributes
    ----------
    R : ndarray, shape (n, n)
        Constant matrix (real when ``real``); e^{R T_P} = M^{T_P / T}.
    factor_period : float
        Period T_P of P: T, or 2T when a real R needs it (a real negative multiplier).
    times : ndarray, shape (k,)
        Grid over [t0, t0 + T_P] [s].
    P : ndarray, shape (k, n, n)
        P(t) on ``times``; P(t0) = P(t0 + T_P) = I.
    real : bool
        Whether R and P are real.

    Notes
    -----
    With z = P(t)⁻¹ x the system becomes ż = R z (Lyapunov reducibility; Yakubovich &
    Starzhinskii 1975, ch. II §2). A nonsingular real M has a real logarithm iff every
    Jordan block of a real negative eigenvalue occurs an even number of times (Culver,
    Proc. AMS 17, 1966); M² has no real negative eigenvalue unless M has purely imaginary
    multipliers, in which case R is returned complex.
    """

    R: NDArray[Any]
    factor_period: float
    times: NDArray[np.float64]
    P: NDArray[Any]
    real: bool


def floquet_lyapunov(result: FloquetResult, *, real: bool = True) -> FloquetLyapunov:
    """Floquet–Lyapunov factorisation Φ(t) = P(t) e^{R t} of a Floquet result.

    Parameters
    ----------
    result : FloquetResult
        From :func:`floquet`.
    real : bool
        Ask for a real R: R = log(M)/T when M has no real negative multiplier, else
        R = log(M²)/(2T) with P of period 2T (SPEC §7). With ``real=False``,
        R = log(M)/T on the principal branch (complex in general), P of period T.

    Returns
    -------
    FloquetLyapunov
    """
    M = np.asarray(result.monodromy)
    T = result.period
    mu = result.multipliers
    if np.min(np.abs(mu)) < 1e-300 or np.linalg.cond(M) > 1e14:
        raise ModelError(
            f"monodromy is singular (condition number {np.linalg.cond(M):.3g}); "
            "no logarithm exists"
        )
    tiny = 1e-10 * max(1.0, float(np.max(np.abs(mu))))
    negative = np.any((np.abs(mu.imag) <= tiny) & (mu.real < 0))
    trans = np.asarray(result.transitions)
    times = np.asarray(result.times)
    if real and negative:
        TP = 2.0 * T
        L = sla.logm(M @ M)
        trans2 = np.concatenate([trans, trans[1:] @ M])
        times2 = np.concatenate([times, times[1:] + T])
    else:
        TP = T
        L = sla.logm(M)
        trans2, times2 = trans, times
    L = np.asarray(L)
    is_real = False
    if real and np.max(np.abs(L.imag)) <= 1e-9 * max(1.0, float(np.max(np.abs(L)))):
        L = L.real
        is_real = True
    R = L / TP
    tau = times2 - times2[0]
    P = trans2 @ sla.expm(-R[None, :, :] * tau[:, None, None])
    P.setflags(write=False)
    R.setflags(write=False)
    times2.setflags(write=False)
    return FloquetLyapunov(R=R, factor_period=TP, times=times2, P=P, real=is_real)


@dataclass(frozen=True, eq=False)
class ExponentComparison:
    """Floquet exponents paired with the averaged model's eigenvalues (principal branch).

    Attributes
    ----------
    exponents : ndarray of complex, shape (n,)
        Floquet exponents ln(μ)/T [1/s], Im in (−π/T, π/T].
    averaged : ndarray of complex, shape (n,)
        The averaged-model eigenvalue paired with each, shifted by a multiple of i 2π/T
        onto the same strip [1/s].
    averaged_raw : ndarray of complex, shape (n,)
        The same eigenvalues before the shift [1/s].
    difference : ndarray of complex, shape (n,)
        exponents − averaged [1/s].
    max_difference : float
        max |difference| [1/s].
    """

    exponents: NDArray[np.complex128]
    averaged: NDArray[np.complex128]
    averaged_raw: NDArray[np.complex128]
    difference: NDArray[np.complex128]
    max_difference: float


def compare_with_averaged(result: FloquetResult, lti: Any) -> ExponentComparison:
    """Pair the Floquet exponents with the eigenvalues of the averaged model.

    Both are put on the principal strip Im ∈ (−π/T, π/T] (exponents are defined modulo
    i 2π/T, SPEC §7) and paired by minimum total distance (Hungarian assignment). By
    first-order averaging (Bogoliubov & Mitropolsky; Sanders, Verhulst & Murdock,
    *Averaging Methods in Nonlinear Dynamical Systems*, 2007, ch. 2) the difference
    vanishes as the period shrinks for a fixed shape of A(t) (at least as O(T)); for the
    slow, strongly forced flapping vehicle it need not be small, which is the point of
    comparing.

    Parameters
    ----------
    result : FloquetResult
    lti : LinearModel
        The averaged model (``ltp.averaged()``), continuous, same state dimension.

    Returns
    -------
    ExponentComparison
    """
    from scipy.optimize import linear_sum_assignment

    A = np.asarray(getattr(lti, "A", None))
    n = result.monodromy.shape[0]
    if A.shape != (n, n) or getattr(lti, "dt", None) is not None:
        raise ModelError(f"lti must be a continuous LinearModel with {n} states")
    T = result.period
    w = 2 * np.pi / T
    raw = np.linalg.eigvals(A).astype(complex)
    wrapped = raw - 1j * w * np.ceil(raw.imag / w - 0.5)
    ex = np.asarray(result.exponents)
    cost = np.abs(ex[:, None] - wrapped[None, :])
    cost = np.where(np.isfinite(cost), cost, 1e300)
    rows, cols = linear_sum_assignment(cost)
    order = cols[np.argsort(rows)]
    diff = ex - wrapped[order]
    return ExponentComparison(
        exponents=ex,
        averaged=wrapped[order],
        averaged_raw=raw[order],
        difference=diff,
        max_difference=float(np.max(np.abs(diff))) if n else 0.0,
    )
