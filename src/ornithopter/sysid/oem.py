"""Output-error maximum-likelihood estimation with Cramér–Rao bounds.

Klein, V. and Morelli, E. A., *Aircraft System Identification*, AIAA 2006, chapter 6
(output-error method: cost eq. 6.8, noise covariance eq. 6.12, modified Newton–Raphson
eqs. 6.20-6.25, Cramér–Rao bounds §6.4, coloured-residual correction eq. 6.51 after
Morelli & Klein 1997); Maine, R. E. and Iliff, K. W., "Application of parameter
estimation to aircraft stability and control: the output-error approach", NASA RP-1168,
1986 (Levenberg–Marquardt safeguard, bounds).

A *model* is any object with

- ``simulate(theta, manoeuvre, x0) -> y`` of shape (N, n_y), ``x0`` the initial state
  (``None``: the manoeuvre's own ``x0`` or zeros), or a plain callable with that
  signature;
- optionally ``simulate_sensitivity(theta, manoeuvre, x0) -> (y, dy_dtheta, dy_dx0)``
  with shapes (N, n_y), (N, n_y, n_p), (N, n_y, n_x): forward sensitivities, used instead
  of finite differences (unless the model's ``provides_sensitivity`` is False); ``x0`` is
  passed (not None) exactly when initial states are estimated, and only then is dy_dx0
  used;
- optionally ``refined_sensitivity(theta, manoeuvre, x0)``: the same, more accurate and
  more costly (or None when there is nothing better), used for the last Gauss–Newton
  steps (``refine``);
- optionally ``coarse_sensitivity(theta, manoeuvre, x0)``: the same with exact outputs
  but cheaper, less accurate sensitivities (or None), used far from the minimum
  (``coarse_tol``);
- ``n_states`` (int) when initial states are estimated.

:class:`LinearStateSpaceModel` adapts continuous-time A(θ), B(θ), C(θ), D(θ) matrices,
discretised exactly for sample-and-hold inputs, with exact forward sensitivities.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit

from ornithopter.errors import (
    ConvergenceError,
    ConvergenceWarning,
    IdentificationError,
    IllConditionedWarning,
    ModelError,
)
from ornithopter.sysid._colour import _LAG_SUM_MAX, auto_lag, autocorrelation
from ornithopter.sysid.regression import FitStatistics, fit_statistics

__all__ = [
    "LinearStateSpaceModel",
    "Manoeuvre",
    "NonlinearStateSpaceModel",
    "OutputErrorResult",
    "output_error",
    "warm",
]


@dataclass(frozen=True)
class Manoeuvre:
    """One record for output-error estimation.

    Attributes
    ----------
    t : ndarray (N,)
        Sample times [s], increasing.
    u : ndarray (N, n_u)
        Inputs [their units].
    y : ndarray (N, n_y)
        Measured outputs [their units].
    x0 : ndarray (n_x,), optional
        Initial state (the start of the estimate when initial states are estimated).
    name : str
        Label for reports.
    """

    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    x0: np.ndarray | None = None
    name: str = ""

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float)
        u = np.asarray(self.u, dtype=float)
        y = np.asarray(self.y, dtype=float)
        if u.ndim == 1:
            u = u[:, None]
        if y.ndim == 1:
            y = y[:, None]
        if t.ndim != 1 or t.size < 3 or np.any(np.diff(t) <= 0):
            raise IdentificationError(f"manoeuvre {self.name!r}: t must be increasing, N >= 3")
        if u.shape[0] != t.size or y.shape[0] != t.size:
            raise IdentificationError(
                f"manoeuvre {self.name!r}: u {u.shape} and y {y.shape} need {t.size} rows"
            )
        if not (np.all(np.isfinite(u)) and np.all(np.isfinite(y))):
            raise IdentificationError(f"manoeuvre {self.name!r}: u and y must be finite")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "u", u)
        object.__setattr__(self, "y", y)
        if self.x0 is not None:
            object.__setattr__(self, "x0", np.asarray(self.x0, dtype=float).ravel())

    @classmethod
    def from_log(
        cls,
        log: object,
        inputs: Sequence[str],
        outputs: Sequence[str],
        *,
        x0: np.ndarray | None = None,
        t0: float | None = None,
        t1: float | None = None,
        name: str = "",
    ) -> Manoeuvre:
        """Take inputs and outputs from a :class:`~ornithopter.log.FlightLog` (by channel).

        Parameters
        ----------
        log : FlightLog
            Any object with ``log["t"]`` and ``log[channel]`` arrays (SI units).
        inputs, outputs : sequence of str
            Channel names, e.g. ``["elevator"]`` and ``["alpha", "q"]``.
        x0 : ndarray, optional
            Initial state.
        t0, t1 : float, optional
            Keep t0 <= t <= t1 [s].
        name : str
            Label.

        Returns
        -------
        Manoeuvre

        Raises
        ------
        IdentificationError
            A channel is missing or has NaN (unsampled) values in the window: resample
            multi-rate logs first.
        """
        t = np.asarray(log["t"], dtype=float)
        keep = np.ones(t.size, dtype=bool)
        if t0 is not None:
            keep &= t >= t0
        if t1 is not None:
            keep &= t <= t1

        def cols(names):
            out = []
            for ch in names:
                try:
                    v = np.asarray(log[ch], dtype=float)[keep]
                except KeyError as exc:
                    raise IdentificationError(f"log has no channel {ch!r}") from exc
                if np.any(np.isnan(v)):
                    raise IdentificationError(
                        f"channel {ch!r} has unsampled (NaN) values: resample the log first"
                    )
                out.append(v)
            return np.column_stack(out)

        if not inputs or not outputs:
            raise IdentificationError("name at least one input and one output channel")
        return cls(t[keep], cols(inputs), cols(outputs), x0=x0, name=name)


# ---------------------------------------------------------------------------------------
# linear state-space adapter


@njit(cache=True)
def _dlsim(F, H, u, x0):  # pragma: no cover - compiled
    n = u.shape[0]
    nx = F.shape[0]
    x = np.empty((n, nx))
    x[0] = x0
    for k in range(n - 1):
        for i in range(nx):
            acc = 0.0
            for j in range(nx):
                acc += F[i, j] * x[k, j]
            for j in range(u.shape[1]):
                acc += H[i, j] * u[k, j]
            x[k + 1, i] = acc
    return x


@njit(cache=True)
def _dlsim_sens(Phi, Gam, dPhi, dGam, u, x0):  # pragma: no cover - compiled
    """x_{k+1} = Φ x_k + Γ u_k and its parameter sensitivities
    s_{j,k+1} = Φ s_{j,k} + ∂Φ/∂θ_j x_k + ∂Γ/∂θ_j u_k, s_{j,0} = 0, in O(N n² (1 + 2p)).

    Returns X (N, n) and S (N, p, n).
    """
    n_t = u.shape[0]
    n = Phi.shape[0]
    m = u.shape[1]
    p = dPhi.shape[0]
    X = _dlsim(Phi, Gam, u, x0)
    S = np.zeros((n_t, p, n))
    for k in range(n_t - 1):
        for j in range(p):
            for i in range(n):
                acc = 0.0
                for c in range(n):
                    acc += Phi[i, c] * S[k, j, c] + dPhi[j, i, c] * X[k, c]
                for c in range(m):
                    acc += dGam[j, i, c] * u[k, c]
                S[k + 1, j, i] = acc
    return X, S


@njit(cache=True)
def _matmul(a, b):  # pragma: no cover - compiled; loops, not BLAS (tiny matrices)
    n, k = a.shape
    m = b.shape[1]
    c = np.zeros((n, m))
    for i in range(n):
        for l in range(k):
            ail = a[i, l]
            if ail != 0.0:
                for j in range(m):
                    c[i, j] += ail * b[l, j]
    return c


@njit(cache=True)
def _expm(a):  # pragma: no cover - compiled
    """exp(a) by scaling and squaring with a degree-24 Taylor polynomial.

    The matrix is scaled by 2^-s so that its 1-norm is <= 1/2, where the truncation error
    is below 0.5^25/25! ~ 2e-33 (Moler & Van Loan, SIAM Review 45, 2003, method 3), then
    squared s times. Written out in loops so that tiny matrices do not pay for BLAS
    threading.
    """
    n = a.shape[0]
    norm = 0.0
    for j in range(n):
        col = 0.0
        for i in range(n):
            col += abs(a[i, j])
        norm = max(norm, col)
    s = 0
    while norm > 0.5:
        norm *= 0.5
        s += 1
    x = a / (2.0**s)
    e = np.eye(n)
    term = np.eye(n)
    for k in range(1, 25):
        term = _matmul(term, x) / k
        e += term
    for _ in range(s):
        e = _matmul(e, e)
    return e


def warm() -> None:
    """Compile the numba kernels of the linear simulator."""
    _dlsim(np.eye(2), np.ones((2, 1)), np.zeros((3, 1)), np.zeros(2))
    _dlsim_sens(np.eye(2), np.ones((2, 1)), np.zeros((1, 2, 2)), np.zeros((1, 2, 1)),
                np.zeros((3, 1)), np.zeros(2))
    _expm(np.eye(3))


@dataclass(frozen=True)
class LinearStateSpaceModel:
    """Continuous-time linear model ẋ = A(θ)x + B(θ)u, y = C(θ)x + D(θ)u for output error.

    Discretised exactly for inputs held constant over each sample interval (zero-order
    hold): [Φ Γ; 0 I] = exp([A B; 0 0] Δt) (Van Loan 1978; Franklin, Powell & Workman,
    *Digital Control of Dynamic Systems*, §6.3). Forward sensitivities are exact: the
    derivatives of Φ and Γ are the Fréchet derivative of the matrix exponential in the
    direction [∂A/∂θ_j ∂B/∂θ_j; 0 0]Δt (the upper-right block of the exponential of
    [X E; 0 X], Higham 2008 eq. 3.16), and
    s_{k+1} = Φ s_k + ∂Φ x_k + ∂Γ u_k. The matrix derivatives ∂A/∂θ_j... are central
    differences of ``matrices`` (exact when the matrices are affine in θ).

    Attributes
    ----------
    matrices : callable
        θ (n_p,) -> (A (n_x, n_x), B (n_x, n_u), C (n_y, n_x), D (n_y, n_u)).
    n_params : int
        n_p.
    n_states : int
        n_x.
    names : tuple of str, optional
        Parameter names.
    matrix_step : float
        Relative step of the central differences of ``matrices``.
    """

    matrices: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]
    n_params: int
    n_states: int
    names: tuple[str, ...] | None = None
    matrix_step: float = 1e-6

    def _mats(self, theta):
        A, B, C, D = (np.atleast_2d(np.asarray(m, dtype=float)) for m in self.matrices(theta))
        n = self.n_states
        if A.shape != (n, n) or B.shape[0] != n or C.shape[1] != n or D.shape != (
            C.shape[0], B.shape[1]
        ):
            raise ModelError(
                f"matrices() returned inconsistent shapes A{A.shape} B{B.shape} "
                f"C{C.shape} D{D.shape} for n_states = {n}"
            )
        return A, B, C, D

    @staticmethod
    def _dt(man: Manoeuvre) -> float:
        d = np.diff(man.t)
        dt = float(np.mean(d))
        if np.max(np.abs(d - dt)) > 1e-9 * max(dt, 1.0):
            raise IdentificationError(f"manoeuvre {man.name!r}: the linear model needs uniform t")
        return dt

    def _x0(self, man: Manoeuvre, x0):
        if x0 is None:
            x0 = man.x0 if man.x0 is not None else np.zeros(self.n_states)
        x0 = np.asarray(x0, dtype=float).ravel()
        if x0.size != self.n_states:
            raise ModelError(f"x0 must have {self.n_states} entries; got {x0.size}")
        return x0

    def discretize(self, theta: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(Φ, Γ) of the zero-order-hold discretisation at step dt [s]."""
        A, B, _, _ = self._mats(np.asarray(theta, dtype=float))
        n, m = B.shape
        big = np.zeros((n + m, n + m))
        big[:n, :n], big[:n, n:] = A, B
        e = _expm(big * dt)
        return e[:n, :n], e[:n, n:]

    def simulate(self, theta: np.ndarray, manoeuvre: Manoeuvre,
                 x0: np.ndarray | None = None) -> np.ndarray:
        """Outputs (N, n_y) for parameters θ on a manoeuvre."""
        theta = np.asarray(theta, dtype=float)
        _, _, C, D = self._mats(theta)
        Phi, Gam = self.discretize(theta, self._dt(manoeuvre))
        u = manoeuvre.u
        if u.shape[1] != Gam.shape[1]:
            raise ModelError(f"manoeuvre has {u.shape[1]} inputs, model {Gam.shape[1]}")
        x = _dlsim(Phi, Gam, u, self._x0(manoeuvre, x0))
        return x @ C.T + u @ D.T

    def simulate_sensitivity(self, theta: np.ndarray, manoeuvre: Manoeuvre,
                             x0: np.ndarray | None = None):
        """Outputs and exact forward sensitivities.

        Parameters
        ----------
        theta : ndarray (n_p,)
        manoeuvre : Manoeuvre
        x0 : ndarray (n_x,), optional
            Initial state (default the manoeuvre's or zeros); when given, the
            sensitivities to it are computed too (the estimator passes it exactly when it
            estimates initial states).

        Returns
        -------
        y : ndarray (N, n_y)
        dy_dtheta : ndarray (N, n_y, n_p)
        dy_dx0 : ndarray (N, n_y, n_x)
            Zeros unless ``x0`` was given.
        """
        theta = np.asarray(theta, dtype=float)
        A, B, C, D = self._mats(theta)
        n, m = B.shape
        p = theta.size
        dt = self._dt(manoeuvre)
        u = manoeuvre.u
        if u.shape[1] != m:
            raise ModelError(f"manoeuvre has {u.shape[1]} inputs, model {m}")
        big = np.zeros((n + m, n + m))
        big[:n, :n], big[:n, n:] = A, B
        dA, dB, dC, dD = [], [], [], []
        for j in range(p):
            h = self.matrix_step * max(abs(theta[j]), 1.0)
            tp, tm = theta.copy(), theta.copy()
            tp[j] += h
            tm[j] -= h
            mp_, mm_ = self._mats(tp), self._mats(tm)
            dA.append((mp_[0] - mm_[0]) / (2 * h))
            dB.append((mp_[1] - mm_[1]) / (2 * h))
            dC.append((mp_[2] - mm_[2]) / (2 * h))
            dD.append((mp_[3] - mm_[3]) / (2 * h))
        e = _expm(big * dt)
        Phi, Gam = e[:n, :n], e[:n, n:]
        nb = n + m
        dPhi = np.empty((p, n, n))
        dGam = np.empty((p, n, m))
        for j in range(p):
            # Fréchet derivative L(X, E) = upper-right block of exp([X E; 0 X])
            # (Higham, Functions of Matrices, SIAM 2008, eq. 3.16)
            blk = np.zeros((2 * nb, 2 * nb))
            blk[:nb, :nb] = blk[nb:, nb:] = big * dt
            blk[:n, nb : nb + n], blk[:n, nb + n :] = dA[j] * dt, dB[j] * dt
            de = _expm(blk)[:nb, nb:]
            dPhi[j], dGam[j] = de[:n, :n], de[:n, n:]
        x, S = _dlsim_sens(np.ascontiguousarray(Phi), np.ascontiguousarray(Gam), dPhi, dGam,
                           np.ascontiguousarray(u, dtype=float), self._x0(manoeuvre, x0))
        y = x @ C.T + u @ D.T
        dy = np.empty((u.shape[0], C.shape[0], p))
        for j in range(p):
            dy[:, :, j] = S[:, j] @ C.T + x @ dC[j].T + u @ dD[j].T
        if x0 is None:  # no initial-state sensitivities asked for (as the flight adapter)
            return y, dy, np.zeros((u.shape[0], C.shape[0], n))
        # state transition Φ^k for the initial-state sensitivities
        phik = _dlsim(np.kron(np.eye(n), Phi), np.zeros((n * n, 1)), np.zeros((u.shape[0], 1)),
                      np.eye(n).ravel(order="F"))
        phik = phik.reshape(u.shape[0], n, n, order="F")  # [k, :, i] = Φ^k e_i
        dx0 = np.einsum("yx,kxi->kyi", C, phik)
        return y, dy, dx0


@dataclass(frozen=True)
class NonlinearStateSpaceModel:
    """Nonlinear model ẋ = f(t, x, u, θ), y = h(t, x, u, θ) for output error.

    Integrated by the classical fourth-order Runge–Kutta method with ``substeps`` steps
    per sample interval, the input held at its sample value over each interval (as the
    linear adapter). Output sensitivities come from the estimator's central differences.

    Attributes
    ----------
    dynamics : callable
        f(t, x, u, params) -> ẋ (n_x,), the argument order of DESIGN.md.
    output : callable
        h(t, x, u, params) -> y (n_y,).
    n_states : int
        n_x.
    n_params : int
        n_p.
    names : tuple of str, optional
        Parameter names.
    substeps : int
        RK4 steps per sample interval.
    """

    dynamics: Callable[[float, np.ndarray, np.ndarray, np.ndarray], np.ndarray]
    output: Callable[[float, np.ndarray, np.ndarray, np.ndarray], np.ndarray]
    n_states: int
    n_params: int
    names: tuple[str, ...] | None = None
    substeps: int = 1

    def __post_init__(self) -> None:
        if int(self.substeps) != self.substeps or self.substeps < 1:
            raise ModelError(f"substeps must be a positive integer; got {self.substeps!r}")

    def simulate(self, theta: np.ndarray, manoeuvre: Manoeuvre,
                 x0: np.ndarray | None = None) -> np.ndarray:
        """Outputs (N, n_y) for parameters θ on a manoeuvre."""
        theta = np.asarray(theta, dtype=float)
        if x0 is None:
            x0 = manoeuvre.x0 if manoeuvre.x0 is not None else np.zeros(self.n_states)
        x = np.asarray(x0, dtype=float).ravel().copy()
        if x.size != self.n_states:
            raise ModelError(f"x0 must have {self.n_states} entries; got {x.size}")
        t, u = manoeuvre.t, manoeuvre.u
        f = self.dynamics
        ys = []
        for k in range(t.size):
            ys.append(np.asarray(self.output(t[k], x, u[k], theta), dtype=float).ravel())
            if k == t.size - 1:
                break
            h = (t[k + 1] - t[k]) / self.substeps
            tk = t[k]
            for _ in range(self.substeps):
                k1 = np.asarray(f(tk, x, u[k], theta), dtype=float)
                k2 = np.asarray(f(tk + h / 2, x + h / 2 * k1, u[k], theta), dtype=float)
                k3 = np.asarray(f(tk + h / 2, x + h / 2 * k2, u[k], theta), dtype=float)
                k4 = np.asarray(f(tk + h, x + h * k3, u[k], theta), dtype=float)
                x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
                tk += h
            if not np.all(np.isfinite(x)):
                return np.full((t.size, ys[0].size), np.nan)
        return np.array(ys)


# ---------------------------------------------------------------------------------------
# the estimator


@dataclass(frozen=True)
class OutputErrorResult:
    """Result of :func:`output_error`.

    Attributes
    ----------
    theta : ndarray (n_p,)
        Model parameter estimates.
    std_err : ndarray (n_p,)
        Cramér–Rao bounds sqrt(diag M⁻¹) (white residuals).
    std_err_corrected : ndarray (n_p,)
        Bounds corrected for coloured residuals (Klein & Morelli eq. 6.51).
    cov, cov_corrected : ndarray (n_q, n_q)
        Covariances of every unknown (parameters, then per manoeuvre initial states and
        biases).
    x0 : tuple of ndarray
        Initial state of each manoeuvre (estimated or as given).
    bias : tuple of ndarray
        Output bias of each manoeuvre (zeros unless estimated).
    noise_cov : ndarray (n_y, n_y)
        Estimated measurement-noise covariance R = (1/N) Σ ν νᵀ.
    residuals : tuple of ndarray
        ν = z − y per manoeuvre (N_i, n_y).
    outputs : tuple of ndarray
        Model outputs at the estimate per manoeuvre.
    cost_history : ndarray
        Maximum-likelihood cost with R concentrated out, ½ N ln det R (Klein & Morelli
        eq. 6.13 less constants), at the start, each accepted iterate and the end.
    iterations : int
        Gauss–Newton iterations taken.
    n_simulations : int
        Model runs used (sensitivity runs counted as one, finite differences as 2 n_q).
    converged : bool
        Whether the tolerances were met.
    step_norm : float
        Largest relative parameter change of the last step.
    levenberg_steps : int
        Iterations where the Levenberg fallback was needed.
    names : tuple of str
        Parameter names.
    correlation : ndarray (n_q, n_q)
        Correlation of the estimates.
    fit : FitStatistics
        R², RMS error and Theil's inequality coefficient per output, all manoeuvres
        pooled.
    """

    theta: np.ndarray
    std_err: np.ndarray
    std_err_corrected: np.ndarray
    cov: np.ndarray
    cov_corrected: np.ndarray
    x0: tuple[np.ndarray, ...]
    bias: tuple[np.ndarray, ...]
    noise_cov: np.ndarray
    residuals: tuple[np.ndarray, ...]
    outputs: tuple[np.ndarray, ...]
    cost_history: np.ndarray
    iterations: int
    n_simulations: int
    converged: bool
    step_norm: float
    levenberg_steps: int
    names: tuple[str, ...]
    correlation: np.ndarray
    fit: FitStatistics

    def report(self) -> str:
        """A convergence report and the parameter table."""
        lines = [
            f"output error: {'converged' if self.converged else 'NOT converged'} in "
            f"{self.iterations} iterations, {self.n_simulations} simulations, "
            f"{self.levenberg_steps} Levenberg steps, last relative step {self.step_norm:.2e}",
            "cost: " + " ".join(f"{c:.6g}" for c in self.cost_history),
            f"{'Parameter':<12} {'Estimate':>13} {'CR bound':>11} {'corrected':>11} {'% err':>7}",
        ]
        for i, n in enumerate(self.names):
            pct = 100 * self.std_err_corrected[i] / abs(self.theta[i]) if self.theta[i] else np.inf
            lines.append(f"{n:<12} {self.theta[i]:>13.5e} {self.std_err[i]:>11.4e} "
                         f"{self.std_err_corrected[i]:>11.4e} {pct:>7.2f}")
        lines.append("outputs: R^2 [%] " + " ".join(f"{100 * r:.2f}" for r in self.fit.r2)
                     + "   Theil U " + " ".join(f"{u:.4f}" for u in self.fit.theil))
        return "\n".join(lines)


class _Problem:
    """Unknown vector q = [θ, (x0_i, b_i) for each manoeuvre] and its simulations."""

    def __init__(self, model, mans, theta0, est_x0, est_bias, fd_step):
        self.model = model
        self.mans = mans
        self.p = theta0.size
        self.n_y = mans[0].y.shape[1]
        self.est_x0 = est_x0
        self.est_bias = est_bias
        self.n_x = int(getattr(model, "n_states", 0)) if est_x0 else 0
        if est_x0 and self.n_x <= 0:
            raise IdentificationError("estimating initial states needs model.n_states")
        self.per = self.n_x + (self.n_y if est_bias else 0)
        self.n_q = self.p + self.per * len(mans)
        self.fd_step = fd_step
        self.sims = 0
        self.has_sens = hasattr(model, "simulate_sensitivity") and bool(
            getattr(model, "provides_sensitivity", True))
        self.sim = model.simulate if hasattr(model, "simulate") else model

    def split(self, q, i):
        theta = q[: self.p]
        off = self.p + self.per * i
        x0 = q[off : off + self.n_x] if self.est_x0 else None
        b = q[off + self.n_x : off + self.per] if self.est_bias else np.zeros(self.n_y)
        return theta, x0, b

    def outputs(self, q):
        out = []
        for i, man in enumerate(self.mans):
            theta, x0, b = self.split(q, i)
            y = np.asarray(self.sim(theta, man, x0), dtype=float)
            self.sims += 1
            if y.shape != man.y.shape:
                raise ModelError(f"model returned outputs {y.shape}; measured {man.y.shape}")
            if not np.all(np.isfinite(y)):
                return None
            out.append(y + b)
        return out

    def sensitivities(self, q, use_model: bool, kind: str = "normal"):
        """Outputs and dy/dq (N_i, n_y, n_q) per manoeuvre; ``kind`` "coarse" or
        "refined" asks for the model's cheaper or more accurate ones (None when it has
        none)."""
        ys, ss = [], []
        for i, man in enumerate(self.mans):
            theta, x0, b = self.split(q, i)
            s = np.zeros((man.y.shape[0], self.n_y, self.n_q))
            off = self.p + self.per * i
            if use_model:
                if kind != "normal":
                    get = getattr(self.model, f"{kind}_sensitivity", None)
                    out = None if get is None else get(theta, man, x0)
                    if out is None:
                        return None
                    y, dth, dx0 = out
                else:
                    y, dth, dx0 = self.model.simulate_sensitivity(theta, man, x0)
                self.sims += 1
                s[:, :, : self.p] = dth
                if self.est_x0:
                    s[:, :, off : off + self.n_x] = dx0
            else:
                y = np.asarray(self.sim(theta, man, x0), dtype=float)
                self.sims += 1
                cols = list(range(self.p))
                if self.est_x0:
                    cols += list(range(off, off + self.n_x))
                for j in cols:
                    h = self.fd_step * max(abs(q[j]), 1e-3)
                    qp, qm = q.copy(), q.copy()
                    qp[j] += h
                    qm[j] -= h
                    tp, xp, _ = self.split(qp, i)
                    tm, xm, _ = self.split(qm, i)
                    yp = np.asarray(self.sim(tp, man, xp), dtype=float)
                    ym = np.asarray(self.sim(tm, man, xm), dtype=float)
                    self.sims += 2
                    s[:, :, j] = (yp - ym) / (2 * h)
            if self.est_bias:
                s[:, :, off + self.n_x : off + self.per] = np.eye(self.n_y)
            ys.append(np.asarray(y, dtype=float) + b)
            ss.append(s)
        return ys, ss


def _finite(ys) -> bool:
    return all(np.all(np.isfinite(y)) for y in ys)


def _bounded_step(M, g, d, q, lo, hi, lam):
    """Gauss-Newton step (M + lam diag M) step = g, Jacobi-scaled by d = sqrt(diag M),
    keeping q + step inside [lo, hi]: a bound that is hit fixes that unknown there (active
    set, at most n_q passes)."""
    n_q = q.size
    free = np.ones(n_q, dtype=bool)
    target = q.copy()
    step = np.zeros(n_q)
    for _ in range(n_q + 1):
        step = np.zeros(n_q)
        step[~free] = target[~free] - q[~free]
        rhs = g[free] - M[np.ix_(free, ~free)] @ step[~free]
        Ms = M[np.ix_(free, free)] / np.outer(d[free], d[free])
        Ms = Ms + lam * np.eye(Ms.shape[0])
        try:
            step[free] = np.linalg.solve(Ms, rhs / d[free]) / d[free]
        except np.linalg.LinAlgError as exc:
            raise IdentificationError("singular information matrix") from exc
        trial = q + step
        hit = free & ((trial < lo) | (trial > hi))
        if not hit.any():
            break
        target[hit] = np.clip(trial[hit], lo[hit], hi[hit])
        free &= ~hit
    return step


def _noise_cov(res, kind):
    v = np.vstack(res)
    r = v.T @ v / v.shape[0]
    if kind == "diagonal":
        r = np.diag(np.diag(r))
    floor = 1e-300 + 1e-14 * max(np.max(np.diag(r)), 1e-300)
    return r + floor * np.eye(r.shape[0])


def _information(ss, res, rinv):
    """M = Σ Sᵀ R⁻¹ S and g = Σ Sᵀ R⁻¹ ν through a Cholesky factor (BLAS products)."""
    L = np.linalg.cholesky(rinv)  # R⁻¹ = L Lᵀ
    M = 0.0
    g = 0.0
    for s, v in zip(ss, res):
        sw = np.tensordot(s, L, axes=([1], [0]))  # (N, n_q, n_y): Lᵀ S_i
        sw = np.swapaxes(sw, 1, 2).reshape(-1, s.shape[2])
        vw = (v @ L).reshape(-1)
        M = M + sw.T @ sw
        g = g + sw.T @ vw
    return 0.5 * (M + M.T), g


def _cost(res, rinv):
    return 0.5 * sum(float(np.einsum("iy,yz,iz->", v, rinv, v)) for v in res)


def _coloured_middle_oe(s, v, rinv, max_lag, method: str = "auto"):
    """Σ_i Σ_j G_iᵀ C(j−i) G_j with G = R⁻¹S and C(k) = (1/N) Σ_i ν_i ν_{i+k}ᵀ, |k| <= L.

    With C(−k) = C(k)ᵀ the sum is T_0 + Σ_{k=1..L} (T_k + T_kᵀ), T_k = Σ_i G_iᵀ C(k) G_{i+k}:
    ``"lags"`` sums that directly, O(L N n_y n_q (n_y + n_q)); ``"fft"`` evaluates the
    cross-correlations and convolutions with FFTs, O(n_y² n_q N log N) whatever L;
    ``"auto"`` takes the lag sum for L <= ``_LAG_SUM_MAX`` (32; the usual case: the
    automatic lag of nearly white residuals is a few samples) and the FFTs beyond.
    """
    n, ny, nq = s.shape
    g = np.einsum("yz,izq->iyq", rinv, s)
    if max_lag is None:
        lag = n - 1
    elif isinstance(max_lag, str):
        lag = int(np.max(auto_lag(autocorrelation(v))))
    else:
        lag = min(int(max_lag), n - 1)
    if method == "lags" or (method == "auto" and lag <= _LAG_SUM_MAX):
        mid = np.zeros((nq, nq))
        for k in range(lag + 1):
            ck = v[: n - k].T @ v[k:] / n  # C(k)
            gk = np.einsum("yz,izq->iyq", ck, g[k:]).reshape(-1, nq)
            tk = g[: n - k].reshape(-1, nq).T @ gk
            mid += tk if k == 0 else tk + tk.T
        return 0.5 * (mid + mid.T)
    nfft = 1 << (3 * n - 2).bit_length()
    fv = np.fft.rfft(v, n=nfft, axis=0)
    m = np.arange(-(n - 1), n)
    keep = np.abs(m) <= lag
    fg = np.fft.rfft(g, n=nfft, axis=0)  # (F, ny, nq)
    mid = np.zeros((nq, nq))
    for a in range(ny):
        for b in range(ny):
            # c_ab(m) = (1/N) Σ_i v_a[i] v_b[i+m], m = -(N-1)..N-1
            cc = np.fft.irfft(np.conj(fv[:, a]) * fv[:, b], n=nfft)
            c = np.concatenate([cc[nfft - (n - 1) :], cc[:n]]) / n
            c = np.where(keep, c, 0.0)
            # H[i] = Σ_j c(j − i) G_b[j] = (r * G_b)[i] with r(l) = c(−l)
            fr = np.fft.rfft(c[::-1], n=nfft)
            h = np.fft.irfft(fr[:, None] * fg[:, b, :], n=nfft, axis=0)[n - 1 : 2 * n - 1]
            mid += g[:, a, :].T @ h
    return 0.5 * (mid + mid.T)


def output_error(
    model: object,
    logs: Manoeuvre | Sequence[Manoeuvre],
    params0: np.ndarray,
    *,
    names: Sequence[str] | None = None,
    estimate_x0: bool = False,
    estimate_bias: bool = False,
    bounds: tuple[np.ndarray, np.ndarray] | None = None,
    noise_cov: str = "diagonal",
    sensitivity: str = "auto",
    fd_step: float = 1e-5,
    max_iter: int = 50,
    ftol: float = 1e-10,
    xtol: float = 1e-8,
    rtol_noise: float = 1e-6,
    max_lag: int | str | None = "auto",
    raise_on_failure: bool = False,
    refine: bool = True,
    refine_tol: float = 1e-5,
    coarse_tol: float | None = 1e-3,
) -> OutputErrorResult:
    """Maximum-likelihood output-error estimate of model parameters from several manoeuvres.

    Minimises J(θ) = ½ Σ_i νᵢᵀ R⁻¹ νᵢ, ν = z − y(θ), with the noise covariance
    R = (1/N) Σ ν νᵀ re-estimated from the residuals before each iteration (the relaxation
    of Klein & Morelli §6.2, eqs. 6.8-6.12). Each iteration takes the modified
    Newton–Raphson (Gauss–Newton) step Δ = M⁻¹g with the information matrix
    M = Σ Sᵀ R⁻¹ S and gradient g = Σ Sᵀ R⁻¹ ν (eqs. 6.22-6.25), S = ∂y/∂θ the output
    sensitivities (the model's forward sensitivities or central differences). If the
    step does not lower J (same R), Levenberg damping (M + λ diag M) with λ rising ×10 is
    tried (Maine & Iliff 1986). Parameters are kept inside ``bounds`` (a bound that is
    hit fixes that parameter for the step). Converged when the relative cost change is
    below ``ftol`` or the largest relative step below ``xtol`` and the re-estimated R
    has settled (``rtol_noise``). At the estimate,
    Cov = M⁻¹ gives the Cramér–Rao bounds (white residuals); the corrected covariance
    M⁻¹ [Σ_i Σ_j GᵢᵀC(j−i)G_j] M⁻¹, G = R⁻¹S, C the residual autocorrelation, accounts
    for coloured residuals (Morelli & Klein 1997; Klein & Morelli eq. 6.51).

    Parameters
    ----------
    model : object
        See the module docstring (``simulate`` / callable, optional
        ``simulate_sensitivity``, ``n_states``).
    logs : Manoeuvre or sequence of Manoeuvre
        The records, analysed together (same outputs).
    params0 : ndarray (n_p,)
        Starting parameters.
    names : sequence of str, optional
        Parameter names (default ``model.names`` or ``p0, p1, ...``).
    estimate_x0 : bool, default False
        Estimate each manoeuvre's initial state (started from ``Manoeuvre.x0`` or 0).
    estimate_bias : bool, default False
        Estimate a constant output bias per manoeuvre.
    bounds : (lower, upper), optional
        Bounds on the model parameters (arrays of n_p; ±inf for none).
    noise_cov : {"diagonal", "full"}, default "diagonal"
        Structure of the estimated R.
    sensitivity : {"auto", "model", "central"}, default "auto"
        Output sensitivities: the model's own when it has them (``"auto"``), or central
        differences with steps ``fd_step``·max(|q_j|, 1e-3).
    fd_step : float, default 1e-5
        Relative finite-difference step, near eps^(1/3), which balances the O(h²)
        truncation of central differences against the rounding of whole simulations (on
        the 20 s flight record of ``benchmarks/bench_identify.py`` the sensitivities are
        accurate to 7e-8 of their peak at 1e-5, 7e-7 at 1e-6).
    max_iter : int, default 50
        Iteration limit.
    ftol, xtol : float
        Convergence tolerances (relative cost change with R fixed, relative parameter
        step): either must be met ...
    rtol_noise : float, default 1e-6
        ... and then the relative change of the diagonal of R since the previous
        iteration must be below this (the estimate and its weights are consistent).
    max_lag : int, "auto" or None, default "auto"
        Truncation lag of the residual autocorrelation in the corrected bounds
        (``None``: all lags; "auto": as :func:`ornithopter.sysid.lesq`).
    raise_on_failure : bool, default False
        Raise :class:`~ornithopter.errors.ConvergenceError` instead of warning when the
        iteration limit is reached.
    refine : bool, default True
        When the model's sensitivities are used and it offers ``refined_sensitivity``:
        once the Gauss–Newton prediction of the relative cost decrease falls below
        ``refine_tol`` (with quadratic convergence the next step is then the last), the
        trial run is a refined pass and the steps from there on use refined
        sensitivities. Cheap sensitivities move the fixed point of the iteration,
        g = Sᵀ R⁻¹ ν = 0, by their error; the refined step removes that. If the iteration
        converges before any refined step, one more Gauss–Newton step is taken from a
        refined pass (plus one plain run).
    refine_tol : float, default 1e-5
        See ``refine``.
    coarse_tol : float or None, default 1e-3
        When the model offers ``coarse_sensitivity`` (cheaper, less accurate): use it at
        the start and while the predicted relative cost decrease of a step is at least
        this (far from the minimum, where the Gauss–Newton step is limited by the
        model's nonlinearity, not by the accuracy of the sensitivities); ``None``: never.

    Notes
    -----
    Runs per iteration, with the model's sensitivities: the trial run of an accepted step
    *is* the next iteration's sensitivity pass (one pass per iteration), except the step
    that the Gauss–Newton prediction says is the last (predicted relative cost decrease
    below ``ftol`` or relative step below ``xtol``) and damped (Levenberg) steps, whose
    trials are plain runs. When such a last step converges, the final statistics use the
    sensitivities of the previous iterate, a step of a tiny fraction of a standard error
    away; when it does not (R still moving), the next iteration runs the pass it needs.

    Returns
    -------
    OutputErrorResult

    Raises
    ------
    IdentificationError
        Bad data, too few samples, or a singular information matrix (unidentifiable).
    ConvergenceError
        The model cannot be simulated at the start, or (with ``raise_on_failure``) no
        convergence.
    """
    mans = (logs,) if isinstance(logs, Manoeuvre) else tuple(logs)
    if not mans or not all(isinstance(m, Manoeuvre) for m in mans):
        raise IdentificationError("logs must be a Manoeuvre or a non-empty sequence of them")
    n_y = mans[0].y.shape[1]
    if any(m.y.shape[1] != n_y for m in mans):
        raise IdentificationError("every manoeuvre must have the same outputs")
    theta0 = np.asarray(params0, dtype=float).ravel()
    if theta0.size == 0 or not np.all(np.isfinite(theta0)):
        raise IdentificationError("params0 must be a non-empty finite vector")
    if noise_cov not in ("diagonal", "full"):
        raise IdentificationError(f"noise_cov must be 'diagonal' or 'full'; got {noise_cov!r}")
    if sensitivity not in ("auto", "model", "central"):
        raise IdentificationError(f"sensitivity must be auto, model or central: {sensitivity!r}")
    if isinstance(max_lag, str) and max_lag != "auto":
        raise IdentificationError(f"max_lag must be an int, 'auto' or None; got {max_lag!r}")
    prob = _Problem(model, mans, theta0, estimate_x0, estimate_bias, fd_step)
    if sensitivity == "model" and not prob.has_sens:
        raise IdentificationError("the model has no simulate_sensitivity method")
    use_model = prob.has_sens and sensitivity != "central"
    p, n_q = prob.p, prob.n_q
    n_tot = sum(m.y.shape[0] for m in mans)
    if n_tot * n_y <= n_q:
        raise IdentificationError(f"{n_tot * n_y} measurements for {n_q} unknowns")
    label = tuple(names) if names is not None else tuple(
        getattr(model, "names", None) or (f"p{i}" for i in range(p))
    )
    if len(label) != p:
        raise IdentificationError(f"{len(label)} names for {p} parameters")
    lo = np.full(n_q, -np.inf)
    hi = np.full(n_q, np.inf)
    if bounds is not None:
        lo[:p] = np.broadcast_to(np.asarray(bounds[0], dtype=float), (p,))
        hi[:p] = np.broadcast_to(np.asarray(bounds[1], dtype=float), (p,))
        if np.any(lo > hi) or np.any(theta0 < lo[:p]) or np.any(theta0 > hi[:p]):
            raise IdentificationError("params0 must lie inside bounds with lower <= upper")
    q = np.zeros(n_q)
    q[:p] = theta0
    for i, m in enumerate(mans):
        off = p + prob.per * i
        if estimate_x0:
            x0 = np.zeros(prob.n_x) if m.x0 is None else m.x0
            if x0.size != prob.n_x:
                raise IdentificationError(f"manoeuvre {i}: x0 must have {prob.n_x} entries")
            q[off : off + prob.n_x] = x0
    can_refine = refine and use_model and hasattr(model, "refined_sensitivity")
    can_coarse = coarse_tol is not None and use_model and hasattr(model, "coarse_sensitivity")
    # the sensitivities climb a ladder as the minimum nears: coarse (while the predicted
    # relative cost decrease is above coarse_tol), the model's own, refined (below
    # refine_tol); `level` never goes down
    ladder = ("coarse", "normal", "refined")

    def sensitivities_at(qq, lvl):
        """(ys, ss, level used) at qq, falling back down the ladder when the model lacks a
        kind."""
        nonlocal can_refine, can_coarse
        while True:
            got = prob.sensitivities(qq, use_model, ladder[lvl])
            if got is not None:
                return got[0], got[1], lvl
            if lvl == 2:
                can_refine = False
            else:
                can_coarse = False
            lvl = 1

    level = 0 if can_coarse else 1
    ys, ss, level = sensitivities_at(q, level)
    if not _finite(ys):
        raise ConvergenceError("the model cannot be simulated at params0 (non-finite outputs)")
    if estimate_bias:
        for i, m in enumerate(mans):
            off = p + prob.per * i + prob.n_x
            b = np.mean(m.y - ys[i], axis=0)
            q[off : off + n_y] = b
            ys[i] = ys[i] + b

    def residuals(qq):
        ys = prob.outputs(qq)
        return None if ys is None else [m.y - y for m, y in zip(mans, ys)]

    # ss are the sensitivities at q (ss_at_q) or, after a final plain trial run, at the
    # previous iterate, of ladder level ss_level; step_level: that of the last accepted step
    ss_at_q = True
    ss_level = level
    step_level = -1
    costs = []
    converged = False
    lev_steps = 0
    rel_step = np.inf
    it = 0
    small_step = False
    r_prev = None
    for it in range(1, max_iter + 1):
        res = [m.y - y for m, y in zip(mans, ys)]
        R = _noise_cov(res, noise_cov)
        if r_prev is not None:
            d_noise = float(np.max(np.abs(np.diag(R) - np.diag(r_prev)) / np.diag(R)))
            if small_step and d_noise < rtol_noise:
                converged = True
                it -= 1
                break
        r_prev = R
        if not ss_at_q:  # the last trial run was predicted final but R has not settled
            ys, ss, ss_level = sensitivities_at(q, max(ss_level, 1))
            ss_at_q = True
        rinv = np.linalg.inv(R)
        J = _cost(res, rinv)
        costs.append(0.5 * n_tot * np.linalg.slogdet(R)[1])
        M, g = _information(ss, res, rinv)
        d = np.sqrt(np.diag(M))
        if np.any(d == 0):
            bad = [label[j] if j < p else f"q{j}" for j in np.flatnonzero(d == 0)]
            raise IdentificationError(f"outputs are insensitive to {bad}: not identifiable")
        accepted = False
        lam = 0.0
        for _attempt in range(12):
            step = _bounded_step(M, g, d, q, lo, hi, lam)
            trial = np.clip(q + step, lo, hi)
            scale = np.maximum(np.abs(q), 1e-3 * np.maximum(np.abs(trial), 1.0))
            # the trial run doubles as the next iteration's sensitivity pass (saving a plain
            # run per iteration) unless damping is on or the Gauss-Newton prediction says
            # this step is the last one (with sensitivities no coarser than the model's own)
            pred = float(g @ step - 0.5 * step @ M @ step) / max(J, 1e-300)
            last = ss_level >= 1 and (pred < ftol or float(np.max(np.abs(step) / scale)) < xtol)
            got = None
            if use_model and lam == 0.0 and not last:
                want = 2 if can_refine and pred < refine_tol else (
                    0 if can_coarse and pred >= coarse_tol else 1)
                lvl = max(level, want)
                yt, st, lvl = sensitivities_at(trial, lvl)
                got = (st, lvl) if _finite(yt) else None
                ys_trial = yt if got is not None else None
            else:
                ys_trial = prob.outputs(trial)
            r_trial = None if ys_trial is None else [m.y - y for m, y in zip(mans, ys_trial)]
            if r_trial is not None:
                j_trial = _cost(r_trial, rinv)
                if j_trial <= J:
                    accepted = True
                    break
            lam = 1e-3 if lam == 0 else lam * 10
        if not accepted:
            # no descent possible from here: at the minimum to working precision
            converged = bool(np.max(np.abs(g / d)) < 1e-6 * np.sqrt(max(2 * J, 1e-300)) or
                             rel_step < np.sqrt(xtol))
            if not converged:
                warnings.warn(f"output error: no descent step found at iteration {it}, "
                              f"cost {J:.6g}", ConvergenceWarning, stacklevel=2)
            break
        if lam > 0:
            lev_steps += 1
        step_level = ss_level
        rel_step = float(np.max(np.abs(trial - q) / scale))
        rel_cost = (J - j_trial) / max(J, 1e-300)
        q = trial
        ys = ys_trial
        if got is None:
            ss_at_q = False
        else:
            ss, ss_level = got
            level = max(level, ss_level)
        # a small step from coarse sensitivities proves nothing: climb and go on
        tiny = rel_cost < ftol or rel_step < xtol
        small_step = tiny and step_level >= 1
        if tiny and step_level == 0:
            level = max(level, 1)
    else:
        msg = (f"output error did not converge in {max_iter} iterations "
               f"(cost {costs[-1]:.6g}, last relative step {rel_step:.3g})")
        if raise_on_failure:
            raise ConvergenceError(msg, residual=costs[-1], iterations=max_iter, last=q.copy())
        warnings.warn(msg, ConvergenceWarning, stacklevel=2)
    refined = None
    if converged and can_refine and step_level < 2:
        refined = prob.sensitivities(q, use_model, "refined")
    if refined is not None:
        ys, ss = refined
        res = [m.y - y for m, y in zip(mans, ys)]
        R = _noise_cov(res, noise_cov)
        rinv = np.linalg.inv(R)
        J = _cost(res, rinv)
        M, g = _information(ss, res, rinv)
        d = np.sqrt(np.diag(M))
        try:
            step = np.linalg.solve(M / np.outer(d, d), g / d) / d
        except np.linalg.LinAlgError as exc:
            raise IdentificationError("singular information matrix") from exc
        trial = np.clip(q + step, lo, hi)
        r_trial = residuals(trial)
        # the step is tiny: accept it unless the cost rises beyond its rounding
        if r_trial is not None and _cost(r_trial, rinv) <= J + 1e-12 * max(J, 1.0):
            scale = np.maximum(np.abs(q), 1e-3 * np.maximum(np.abs(trial), 1.0))
            rel_step = float(np.max(np.abs(trial - q) / scale))
            q = trial
            ys = [m.y - r for m, r in zip(mans, r_trial)]
    # final statistics at the estimate
    res = [m.y - y for m, y in zip(mans, ys)]
    R = _noise_cov(res, noise_cov)
    rinv = np.linalg.inv(R)
    costs.append(0.5 * n_tot * np.linalg.slogdet(R)[1])
    M, _ = _information(ss, res, rinv)
    d = np.sqrt(np.diag(M))
    Ms = M / np.outer(d, d)
    cond = np.linalg.cond(Ms)
    if not np.isfinite(cond) or cond > 1e12:
        raise IdentificationError(f"information matrix is singular (condition {cond:.3g})")
    if cond > 1e8:
        warnings.warn(f"information matrix ill-conditioned (condition {cond:.3g})",
                      IllConditionedWarning, stacklevel=2)
    cov = np.linalg.inv(Ms) / np.outer(d, d)
    cov = 0.5 * (cov + cov.T)
    mid = sum(_coloured_middle_oe(s, v, rinv, max_lag) for s, v in zip(ss, res))
    cov_c = cov @ mid @ cov
    cov_c = 0.5 * (cov_c + cov_c.T)
    sd = np.sqrt(np.diag(cov))
    x0s, biases = [], []
    for i, m in enumerate(mans):
        _, x0, b = prob.split(q, i)
        x0s.append(np.array(x0) if x0 is not None else (None if m.x0 is None else m.x0.copy()))
        biases.append(np.array(b))
    return OutputErrorResult(
        theta=q[:p].copy(),
        std_err=sd[:p],
        std_err_corrected=np.sqrt(np.maximum(np.diag(cov_c), 0.0))[:p],
        cov=cov,
        cov_corrected=cov_c,
        x0=tuple(x0s),
        bias=tuple(biases),
        noise_cov=R,
        residuals=tuple(res),
        outputs=tuple(ys),
        cost_history=np.array(costs),
        iterations=it,
        n_simulations=prob.sims,
        converged=converged,
        step_norm=rel_step,
        levenberg_steps=lev_steps,
        names=label,
        correlation=cov / np.outer(sd, sd),
        fit=fit_statistics(np.vstack([m.y for m in mans]), np.vstack(ys)),
    )
