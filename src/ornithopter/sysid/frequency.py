"""Frequency-domain system identification: equation error and output error.

Klein, V. and Morelli, E. A., *Aircraft System Identification*, AIAA 2006, chapter 7
(§7.2 Fourier transforms of the data; §7.3 equation error in the frequency domain,
complex least squares with real parameters; §7.4 output error in the frequency domain);
Morelli, E. A., "Real-time parameter estimation in the frequency domain", J. Guidance,
Control, and Dynamics 23(5), 2000.

The data are transformed at chosen frequencies with the finite Fourier integral of
:func:`ornithopter.data.fourier.fourier_transform`. The transform of a derivative follows
from integration by parts, F[ẋ](ω) = jω X̃(ω) + x(T)e^{−jωT} − x(0): the end terms are
kept (``end_terms=True``), so that records need not start and end at rest.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ornithopter.data.fourier import fourier_transform
from ornithopter.errors import IdentificationError, IllConditionedWarning
from ornithopter.sysid.oem import Manoeuvre, OutputErrorResult
from ornithopter.sysid.oem import output_error as _time_output_error

__all__ = [
    "FrequencyFit",
    "FrequencyOutputErrorResult",
    "StateSpaceFrequencyFit",
    "derivative_transform",
    "equation_error",
    "frequency_response",
    "held_input_transform",
    "output_error",
    "state_equation_error",
]


@dataclass(frozen=True)
class FrequencyFit:
    """Result of :func:`equation_error` (complex least squares, real parameters).

    Attributes
    ----------
    theta : ndarray (n_p,)
        θ̂ = [Re(X̃ᴴX̃)]⁻¹ Re(X̃ᴴz̃) (Klein & Morelli eq. 7.31).
    cov : ndarray (n_p, n_p)
        s² [Re(X̃ᴴX̃)]⁻¹ with s² = Σ|ε|²/(2M − n_p), the variance of the real and of the
        imaginary part of each residual (both are estimated: 2M real equations).
    std_err : ndarray (n_p,)
        Square roots of the diagonal of ``cov``.
    residuals : ndarray (M,), complex
        ε = z̃ − X̃θ̂.
    fit_error : float
        s² [unit of z̃ squared].
    r2 : float
        1 − Σ|ε|² / Σ|z̃|² (the transformed data have no mean to remove) [fraction].
    condition_number : float
        Condition number of Re(X̃ᴴX̃) with unit diagonal.
    names : tuple of str
        Parameter names.
    """

    theta: np.ndarray
    cov: np.ndarray
    std_err: np.ndarray
    residuals: np.ndarray
    fit_error: float
    r2: float
    condition_number: float
    names: tuple[str, ...]


def equation_error(
    Xf: np.ndarray,
    zf: np.ndarray,
    *,
    names: Sequence[str] | None = None,
    cond_limit: float = 1e8,
) -> FrequencyFit:
    """Complex least squares with real parameters on Fourier-transformed data.

    Minimises ½ Σ_ω |z̃(ω) − X̃(ω)θ|² over real θ (Klein & Morelli 2006, §7.3,
    eqs. 7.29-7.33): the normal equations are Re(X̃ᴴX̃)θ = Re(X̃ᴴz̃).

    Parameters
    ----------
    Xf : ndarray (M, n_p), complex
        Transformed regressors at M frequencies.
    zf : ndarray (M,), complex
        Transformed response.
    names : sequence of str, optional
        Parameter names.
    cond_limit : float, default 1e8
        Warn (IllConditionedWarning) above this condition number of the scaled normal
        matrix.

    Returns
    -------
    FrequencyFit
    """
    import warnings

    Xf = np.asarray(Xf, dtype=complex)
    zf = np.asarray(zf, dtype=complex)
    if Xf.ndim != 2 or zf.ndim != 1 or zf.shape[0] != Xf.shape[0]:
        raise IdentificationError(f"need Xf (M, n_p) and zf (M,); got {Xf.shape}, {zf.shape}")
    m, p = Xf.shape
    if 2 * m <= p:
        raise IdentificationError(f"{2 * m} real equations for {p} parameters")
    if not (np.all(np.isfinite(Xf)) and np.all(np.isfinite(zf))):
        raise IdentificationError("transformed data must be finite")
    labels = tuple(names) if names is not None else tuple(f"x{i}" for i in range(p))
    if len(labels) != p:
        raise IdentificationError(f"{len(labels)} names for {p} parameters")
    A = np.real(Xf.conj().T @ Xf)
    b = np.real(Xf.conj().T @ zf)
    d = np.sqrt(np.diag(A))
    if np.any(d == 0):
        raise IdentificationError("rank deficient: a transformed regressor is zero")
    As = A / np.outer(d, d)
    ev = np.linalg.eigvalsh(As)
    cond = float(ev[-1] / ev[0]) if ev[0] > 0 else np.inf
    if ev[0] <= 2 * m * np.finfo(float).eps * ev[-1]:
        raise IdentificationError(f"rank deficient regressors (condition {cond:.3g})")
    if cond > cond_limit:
        warnings.warn(f"ill-conditioned frequency-domain regression: condition {cond:.3g}",
                      IllConditionedWarning, stacklevel=2)
    inv = np.linalg.inv(As) / np.outer(d, d)
    inv = 0.5 * (inv + inv.T)
    theta = inv @ b
    eps = zf - Xf @ theta
    sse = float(np.sum(np.abs(eps) ** 2))
    s2 = sse / (2 * m - p)
    cov = s2 * inv
    return FrequencyFit(
        theta=theta,
        cov=cov,
        std_err=np.sqrt(np.diag(cov)),
        residuals=eps,
        fit_error=s2,
        r2=1.0 - sse / float(np.sum(np.abs(zf) ** 2)),
        condition_number=cond,
        names=labels,
    )


def derivative_transform(
    x: np.ndarray, dt: float, frequencies: np.ndarray, *, method: str = "cubic",
    end_terms: bool = True,
) -> np.ndarray:
    """Fourier transform of ẋ from samples of x: jω X̃ + x(T)e^{−jωT} − x(0).

    Integration by parts of ∫_0^T ẋ e^{−jωt} dt (Klein & Morelli §7.2; the end terms
    vanish only for records that start and end at the same state, usually rest).

    Parameters
    ----------
    x : ndarray (N,) or (N, n)
        Samples of x.
    dt : float
        Sample interval [s].
    frequencies : ndarray (M,)
        [Hz].
    method : {"cubic", "simple"}
        Quadrature of the transform.
    end_terms : bool, default True
        Include x(T)e^{−jωT} − x(0).

    Returns
    -------
    ndarray (M,) or (M, n), complex
    """
    x = np.asarray(x, dtype=float)
    f = np.atleast_1d(np.asarray(frequencies, dtype=float))
    w = 2 * np.pi * f
    xf = fourier_transform(x, dt, f, method=method).values
    shape = (-1,) + (1,) * (x.ndim - 1)
    out = 1j * w.reshape(shape) * xf
    if end_terms:
        T = (x.shape[0] - 1) * dt
        out = out + np.exp(-1j * w * T).reshape(shape) * x[-1] - x[0]
    return out


def held_input_transform(u: np.ndarray, dt: float, frequencies: np.ndarray) -> np.ndarray:
    """Exact Fourier integral of a zero-order-held input over [0, T].

    Ũ(ω) = Σ_{k=0}^{N−2} u_k e^{−jωt_k} (1 − e^{−jωΔt})/(jω) (→ Δt Σ u_k at ω = 0): the
    transform of the piecewise-constant signal a digital controller or a sample-and-hold
    simulation actually applies (Franklin, Powell & Workman §6.3 on the ZOH).

    Parameters
    ----------
    u : ndarray (N,) or (N, m)
        Held input samples.
    dt : float
        Sample interval [s].
    frequencies : ndarray (M,)
        [Hz].

    Returns
    -------
    ndarray (M,) or (M, m), complex
    """
    u = np.asarray(u, dtype=float)
    f = np.atleast_1d(np.asarray(frequencies, dtype=float))
    w = 2 * np.pi * f
    s = fourier_transform(u[:-1], dt, f, method="simple").values / dt
    with np.errstate(invalid="ignore", divide="ignore"):
        k = np.where(w == 0, dt, (1 - np.exp(-1j * w * dt)) / (1j * np.where(w == 0, 1, w)))
    return s * k.reshape((-1,) + (1,) * (u.ndim - 1))


def _input_transform(u, dt, f, method, input_hold):
    if input_hold == "zoh":
        return held_input_transform(u, dt, f)
    if input_hold is None or input_hold == "none":
        return fourier_transform(u, dt, f, method=method).values
    raise IdentificationError(f"input_hold must be 'none' or 'zoh'; got {input_hold!r}")


@dataclass(frozen=True)
class StateSpaceFrequencyFit:
    """Result of :func:`state_equation_error`.

    Attributes
    ----------
    A, B : ndarray
        Estimated matrices (entries not estimated are as in ``a_known`` / ``b_known``).
    A_std, B_std : ndarray
        Standard errors (0 where not estimated).
    fits : tuple of FrequencyFit
        The regression of each state equation.
    frequency : ndarray
        Frequencies used [Hz].
    """

    A: np.ndarray
    B: np.ndarray
    A_std: np.ndarray
    B_std: np.ndarray
    fits: tuple[FrequencyFit, ...]
    frequency: np.ndarray


def state_equation_error(
    t: np.ndarray,
    x: np.ndarray,
    u: np.ndarray,
    frequencies: np.ndarray,
    *,
    a_mask: np.ndarray | None = None,
    b_mask: np.ndarray | None = None,
    a_known: np.ndarray | None = None,
    b_known: np.ndarray | None = None,
    method: str = "cubic",
    end_terms: bool = True,
    input_hold: str = "none",
) -> StateSpaceFrequencyFit:
    """Frequency-domain equation error for ẋ = Ax + Bu, one regression per state equation.

    Row i: F[ẋ_i] − Σ_known a_ij X̃_j − Σ_known b_ik Ũ_k = Σ_free a_ij X̃_j + Σ_free b_ik Ũ_k
    (Klein & Morelli 2006, §7.3, eq. 7.35), solved by :func:`equation_error`.

    Parameters
    ----------
    t : ndarray (N,)
        Uniform sample times [s].
    x : ndarray (N, n)
        Measured states.
    u : ndarray (N, m)
        Measured inputs.
    frequencies : ndarray (M,)
        Analysis frequencies [Hz] (typically the band of the input's power).
    a_mask, b_mask : bool ndarray (n, n), (n, m), optional
        Entries to estimate (default all).
    a_known, b_known : ndarray, optional
        Values of the entries not estimated (default 0).
    method : {"cubic", "simple"}
        Fourier quadrature.
    end_terms : bool, default True
        Keep the end terms of the derivative transform.
    input_hold : {"none", "zoh"}, default "none"
        ``"zoh"``: the inputs were held between samples (transform them exactly with
        :func:`held_input_transform`); ``"none"``: samples of a smooth signal.

    Returns
    -------
    StateSpaceFrequencyFit
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    if u.ndim == 1:
        u = u[:, None]
    if t.ndim != 1 or x.shape[0] != t.size or u.shape[0] != t.size:
        raise IdentificationError("t (N,), x (N, n) and u (N, m) must share N")
    dt = float(np.mean(np.diff(t)))
    if np.max(np.abs(np.diff(t) - dt)) > 1e-9 * max(dt, 1.0):
        raise IdentificationError("t must be uniform")
    n, m = x.shape[1], u.shape[1]
    am = np.ones((n, n), bool) if a_mask is None else np.asarray(a_mask, bool)
    bm = np.ones((n, m), bool) if b_mask is None else np.asarray(b_mask, bool)
    ak = np.zeros((n, n)) if a_known is None else np.asarray(a_known, float)
    bk = np.zeros((n, m)) if b_known is None else np.asarray(b_known, float)
    if am.shape != (n, n) or bm.shape != (n, m) or ak.shape != (n, n) or bk.shape != (n, m):
        raise IdentificationError("mask / known matrices have the wrong shapes")
    f = np.atleast_1d(np.asarray(frequencies, dtype=float))
    xf = fourier_transform(x, dt, f, method=method).values
    uf = _input_transform(u, dt, f, method, input_hold)
    dxf = derivative_transform(x, dt, f, method=method, end_terms=end_terms)
    A, B = ak.copy(), bk.copy()
    As, Bs = np.zeros((n, n)), np.zeros((n, m))
    fits = []
    for i in range(n):
        z = dxf[:, i] - xf[:, ~am[i]] @ ak[i, ~am[i]] - uf[:, ~bm[i]] @ bk[i, ~bm[i]]
        X = np.hstack([xf[:, am[i]], uf[:, bm[i]]])
        names = [f"a{i}{j}" for j in np.flatnonzero(am[i])] + [
            f"b{i}{k}" for k in np.flatnonzero(bm[i])
        ]
        fit = equation_error(X, z, names=names)
        na = int(am[i].sum())
        A[i, am[i]] = fit.theta[:na]
        B[i, bm[i]] = fit.theta[na:]
        As[i, am[i]] = fit.std_err[:na]
        Bs[i, bm[i]] = fit.std_err[na:]
        fits.append(fit)
    return StateSpaceFrequencyFit(A=A, B=B, A_std=As, B_std=Bs, fits=tuple(fits), frequency=f)


def frequency_response(
    A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, frequencies: np.ndarray
) -> np.ndarray:
    """Frequency response G(jω) = C(jωI − A)⁻¹B + D of a continuous-time model.

    Parameters
    ----------
    A, B, C, D : ndarray
        State-space matrices (n_x, n_x), (n_x, n_u), (n_y, n_x), (n_y, n_u).
    frequencies : ndarray (M,)
        [Hz].

    Returns
    -------
    ndarray (M, n_y, n_u), complex
    """
    A, B, C, D = (np.atleast_2d(np.asarray(v, dtype=float)) for v in (A, B, C, D))
    w = 2 * np.pi * np.atleast_1d(np.asarray(frequencies, dtype=float))
    n = A.shape[0]
    sI_A = 1j * w[:, None, None] * np.eye(n) - A
    return C @ np.linalg.solve(sI_A, np.broadcast_to(B, (w.size, *B.shape))) + D


@dataclass(frozen=True)
class FrequencyOutputErrorResult:
    """Result of :func:`output_error` in the frequency domain.

    Attributes
    ----------
    theta, std_err : ndarray (n_p,)
        Estimates and Cramér–Rao bounds (real and imaginary parts of the residuals
        treated as independent measurements with the estimated variances).
    frequency : ndarray (M,)
        [Hz].
    residuals : ndarray (M, n_y), complex
        Transformed output residuals at the estimate.
    engine : OutputErrorResult
        The underlying Gauss–Newton result (iterations, cost history, simulations...).
    """

    theta: np.ndarray
    std_err: np.ndarray
    frequency: np.ndarray
    residuals: np.ndarray
    engine: OutputErrorResult


class _FrequencyModel:
    """Stacked [Re ỹ; Im ỹ] outputs of a transfer function, with exact sensitivities."""

    def __init__(self, matrices, uf, f, ends, step):
        self.matrices = matrices
        self.uf = uf
        self.f = f
        self.ends = ends  # (M, n) complex: x(T)e^{-jωT} − x(0), or None
        self.step = step

    def _y(self, mats):
        A, B, C, D = (np.atleast_2d(np.asarray(v, dtype=float)) for v in mats)
        w = 2 * np.pi * self.f
        sI_A = 1j * w[:, None, None] * np.eye(A.shape[0]) - A
        xf = np.linalg.solve(sI_A, (self.uf @ B.T)[:, :, None])[:, :, 0]
        if self.ends is not None:
            xf = xf - np.linalg.solve(sI_A, self.ends[:, :, None])[:, :, 0]
        return xf @ C.T + self.uf @ D.T

    @staticmethod
    def _stack(yc):
        return np.vstack([yc.real, yc.imag])

    def simulate(self, theta, manoeuvre, x0=None):
        return self._stack(self._y(self.matrices(np.asarray(theta, float))))

    def simulate_sensitivity(self, theta, manoeuvre, x0=None):
        theta = np.asarray(theta, float)
        A, B, C, D = (np.atleast_2d(np.asarray(v, float)) for v in self.matrices(theta))
        w = 2 * np.pi * self.f
        sI_A = 1j * w[:, None, None] * np.eye(A.shape[0]) - A
        rhs = self.uf @ B.T
        if self.ends is not None:
            rhs = rhs - self.ends
        xf = np.linalg.solve(sI_A, rhs[:, :, None])[:, :, 0]
        y = self._stack(xf @ C.T + self.uf @ D.T)
        dy = np.empty((*y.shape, theta.size))
        for j in range(theta.size):
            h = self.step * max(abs(theta[j]), 1.0)
            tp, tm = theta.copy(), theta.copy()
            tp[j] += h
            tm[j] -= h
            # G is rational in the matrix entries: difference the matrices, not the outputs
            mp_ = [np.atleast_2d(np.asarray(v, float)) for v in self.matrices(tp)]
            mm_ = [np.atleast_2d(np.asarray(v, float)) for v in self.matrices(tm)]
            dA, dB, dC, dD = ((a - b) / (2 * h) for a, b in zip(mp_, mm_))
            # d xf = (jωI − A)⁻¹ (dA xf + dB ũ)
            dxf = np.linalg.solve(sI_A, (xf @ dA.T + self.uf @ dB.T)[:, :, None])[:, :, 0]
            dy[:, :, j] = self._stack(dxf @ C.T + xf @ dC.T + self.uf @ dD.T)
        return y, dy, np.zeros((*y.shape, 0))


def output_error(
    matrices: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
    t: np.ndarray,
    u: np.ndarray,
    y: np.ndarray,
    frequencies: np.ndarray,
    params0: np.ndarray,
    *,
    names: Sequence[str] | None = None,
    x_ends: tuple[np.ndarray, np.ndarray] | None = None,
    method: str = "cubic",
    input_hold: str = "none",
    matrix_step: float = 1e-6,
    max_iter: int = 50,
) -> FrequencyOutputErrorResult:
    """Frequency-domain output error for a linear model ẋ = A(θ)x + B(θ)u, y = C x + D u.

    Model outputs ỹ(ω) = C(θ)(jωI − A(θ))⁻¹[B(θ)ũ(ω) − (x(T)e^{−jωT} − x(0))] + D(θ)ũ(ω)
    are fitted to the transformed measurements by maximum likelihood with the output
    noise covariance estimated from the residuals (Klein & Morelli 2006 §7.4,
    eqs. 7.48-7.55), using the Gauss–Newton engine of
    :func:`ornithopter.sysid.output_error` on the real and imaginary parts, with exact
    sensitivities ∂ỹ/∂θ = C(jωI−A)⁻¹(∂A x̃ + ∂B ũ) + ∂C x̃ + ∂D ũ.

    Parameters
    ----------
    matrices : callable
        θ -> (A, B, C, D).
    t : ndarray (N,)
        Uniform sample times [s].
    u : ndarray (N, m)
        Inputs.
    y : ndarray (N, n_y)
        Measured outputs.
    frequencies : ndarray (M,)
        Analysis frequencies [Hz].
    params0 : ndarray (n_p,)
        Start.
    names : sequence of str, optional
        Parameter names.
    x_ends : (x(0), x(T)), optional
        Measured initial and final states; their term is dropped when omitted (records
        that start and end at rest).
    method : {"cubic", "simple"}
        Fourier quadrature.
    input_hold : {"none", "zoh"}, default "none"
        How the inputs behave between samples (see :func:`state_equation_error`).
    matrix_step : float
        Relative step of the central differences of ``matrices``.
    max_iter : int
        Iteration limit.

    Returns
    -------
    FrequencyOutputErrorResult
    """
    t = np.asarray(t, float)
    u = np.asarray(u, float)
    y = np.asarray(y, float)
    if u.ndim == 1:
        u = u[:, None]
    if y.ndim == 1:
        y = y[:, None]
    if t.ndim != 1 or u.shape[0] != t.size or y.shape[0] != t.size:
        raise IdentificationError("t (N,), u (N, m) and y (N, n_y) must share N")
    dt = float(np.mean(np.diff(t)))
    if np.max(np.abs(np.diff(t) - dt)) > 1e-9 * max(dt, 1.0):
        raise IdentificationError("t must be uniform")
    f = np.atleast_1d(np.asarray(frequencies, float))
    uf = _input_transform(u, dt, f, method, input_hold)
    yf = fourier_transform(y, dt, f, method=method).values
    ends = None
    if x_ends is not None:
        x0, xT = (np.asarray(v, float).ravel() for v in x_ends)
        T = (t.size - 1) * dt
        ends = np.exp(-2j * np.pi * f * T)[:, None] * xT[None, :] - x0[None, :]
    model = _FrequencyModel(matrices, uf, f, ends, matrix_step)
    stacked = np.vstack([yf.real, yf.imag])
    man = Manoeuvre(np.arange(stacked.shape[0], dtype=float), np.zeros((stacked.shape[0], 1)),
                    stacked, name="frequency domain")
    res = _time_output_error(model, man, params0, names=names, max_lag=0, max_iter=max_iter)
    mfreq = f.size
    r = res.residuals[0]
    return FrequencyOutputErrorResult(
        theta=res.theta,
        std_err=res.std_err,
        frequency=f,
        residuals=r[:mfreq] + 1j * r[mfreq:],
        engine=res,
    )
