"""Stroke-synchronous discretisation of an LTP model and its lifting over one period.

With K samples per period (sample time h = T / K, t_k = k h), inputs held by a zero-order
hold and applied a computation delay τ ∈ [0, h] after each sample, the continuous LTP
model ẋ = A(t) x + B(t) u becomes the exact K-periodic discrete system

    x_{k+1} = Φ_k x_k + Γ¹_k u_{k−1} + Γ²_k u_k,
    Φ_k = Φ(t_{k+1}, t_k),  Γ¹_k = ∫_{t_k}^{t_k+τ} Φ(t_{k+1}, s) B(s) ds,
    Γ²_k = ∫_{t_k+τ}^{t_{k+1}} Φ(t_{k+1}, s) B(s) ds,

(Bittanti & Colaneri, *Periodic Systems: Filtering and Control*, Springer 2009, ch. 2 and
6 — sampled periodic systems; Franklin, Powell & Workman, *Digital Control of Dynamic
Systems*, 3rd ed., 1998, §4.3.4 — ZOH with a fractional delay). Each pair (Φ_k, Γ_k) is
the transition matrix of the augmented system d/dt [x; u] = [[A, B], [0, 0]] [x; u]
(Van Loan, IEEE TAC 23, 1978), computed with the Magnus products of
:mod:`ornithopter.linear.floquet_analysis`. With τ > 0 the previous input is a state:
z_k = [x_k; u_{k−1}], z_{k+1} = [[Φ_k, Γ¹_k], [0, 0]] z_k + [Γ²_k; I] u_k.

Lifting (Bittanti & Colaneri 2009, §6.2; Meyer & Burrus, IEEE TCS 22, 1975) stacks the K
inputs of one period: x_{p+1} = Φ_L x_p + Γ_L U_p, Φ_L = Φ_{K−1} ⋯ Φ_0 (the monodromy of
the sampled system).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ornithopter.errors import ModelError
from ornithopter.linear.floquet_analysis import _chain, propagators
from ornithopter.linear.ltp import LinearModel, LTPModel

__all__ = ["LiftedSystem", "PeriodicDiscreteSystem", "discretize"]


def _ro(a: ArrayLike) -> NDArray[np.float64]:
    arr = np.array(a, dtype=float, copy=True)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class LiftedSystem:
    """One-period lifting of a K-periodic discrete system from sample ``start``.

    Over one period, with the K inputs stacked U = (u_s, …, u_{s+K−1}):
    x_{s+K} = Phi x_s + Gamma U and the in-period states X = (x_s, …, x_{s+K−1}) are
    X = Psi x_s + G U.

    Attributes
    ----------
    Phi : ndarray, shape (n, n)
    Gamma : ndarray, shape (n, K m)
    Psi : ndarray, shape (K n, n)
    G : ndarray, shape (K n, K m)
        Strictly block lower triangular.
    start : int
        The starting sample s.
    """

    Phi: NDArray[np.float64]
    Gamma: NDArray[np.float64]
    Psi: NDArray[np.float64]
    G: NDArray[np.float64]
    start: int


@dataclass(frozen=True, eq=False)
class PeriodicDiscreteSystem:
    """A K-periodic discrete system x_{k+1} = A_k x_k + B_k u_k, y_k = C_k x_k + D_k u_k.

    Attributes
    ----------
    A, B, C, D : ndarray
        Shapes (K, n, n), (K, n, m), (K, p, n), (K, p, m); index k = sample mod K.
    dt : float
        Sample time h [s].
    period : float
        K h [s].
    state_names, input_names, output_names : tuple of str
    delay : float
        Computation delay τ [s] of the ZOH discretisation (0 when built directly); with
        τ > 0 the last m states are the previous inputs ``u_prev:<name>``.
    n_plant_states : int
        States of the continuous plant (n minus the delayed inputs).
    """

    A: NDArray[np.float64]
    B: NDArray[np.float64]
    C: NDArray[np.float64]
    D: NDArray[np.float64]
    dt: float
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    delay: float = 0.0
    n_plant_states: int = -1

    def __post_init__(self) -> None:
        A = _ro(self.A)
        if A.ndim != 3 or A.shape[1] != A.shape[2]:
            raise ModelError(f"A must have shape (K, n, n), got {A.shape}")
        K, n, _ = A.shape
        B = _ro(self.B)
        if B.ndim != 3 or B.shape[:2] != (K, n):
            raise ModelError(f"B must have shape ({K}, {n}, m), got {B.shape}")
        C = _ro(self.C)
        D = _ro(self.D)
        if C.ndim != 3 or C.shape[0] != K or C.shape[2] != n:
            raise ModelError(f"C must have shape ({K}, p, {n}), got {C.shape}")
        if D.shape != (K, C.shape[1], B.shape[2]):
            raise ModelError(f"D must have shape {(K, C.shape[1], B.shape[2])}, got {D.shape}")
        for arr, nm in ((A, "A"), (B, "B"), (C, "C"), (D, "D")):
            if not np.all(np.isfinite(arr)):
                raise ModelError(f"{nm} contains non-finite values")
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ModelError(f"dt must be positive, got {self.dt}")
        for names, size, what in (
            (self.state_names, n, "state_names"),
            (self.input_names, B.shape[2], "input_names"),
            (self.output_names, C.shape[1], "output_names"),
        ):
            if len(names) != size:
                raise ModelError(f"{what} has {len(names)} names for {size} entries")
        for key, val in (("A", A), ("B", B), ("C", C), ("D", D)):
            object.__setattr__(self, key, val)
        object.__setattr__(self, "state_names", tuple(self.state_names))
        object.__setattr__(self, "input_names", tuple(self.input_names))
        object.__setattr__(self, "output_names", tuple(self.output_names))
        object.__setattr__(self, "dt", float(self.dt))
        if self.n_plant_states < 0:
            object.__setattr__(self, "n_plant_states", n)

    @classmethod
    def from_lti(cls, lti: LinearModel, n_samples: int) -> PeriodicDiscreteSystem:
        """A discrete LTI model (``dt`` set) repeated as an n_samples-periodic system."""
        if lti.dt is None:
            raise ModelError("from_lti needs a discrete LinearModel (dt set)")
        K = int(n_samples)
        if K < 1:
            raise ModelError(f"n_samples must be >= 1, got {n_samples}")

        def rep(X: NDArray) -> NDArray:
            return np.broadcast_to(X, (K, *X.shape))

        return cls(rep(lti.A), rep(lti.B), rep(lti.C), rep(lti.D), lti.dt,
                   lti.state_names, lti.input_names, lti.output_names)

    @property
    def n_samples(self) -> int:
        """K, samples per period."""
        return self.A.shape[0]

    @property
    def period(self) -> float:
        """K dt [s]."""
        return self.n_samples * self.dt

    @property
    def n_states(self) -> int:
        return self.A.shape[1]

    @property
    def n_inputs(self) -> int:
        return self.B.shape[2]

    @property
    def n_outputs(self) -> int:
        return self.C.shape[1]

    def monodromy(self, start: int = 0) -> NDArray[np.float64]:
        """A_{s+K−1} ⋯ A_s, the state map over one period from sample s."""
        K = self.n_samples
        M = np.eye(self.n_states)
        for j in range(K):
            M = self.A[(start + j) % K] @ M
        return M

    @property
    def multipliers(self) -> NDArray[np.complex128]:
        """Characteristic multipliers eig(A_{K−1} ⋯ A_0), by decreasing modulus."""
        mu = np.linalg.eigvals(self.monodromy())
        return mu[np.argsort(-np.abs(mu), kind="stable")]

    def lifted(self, start: int = 0) -> LiftedSystem:
        """The one-period lifting from sample ``start`` (module docstring)."""
        K, n, m = self.n_samples, self.n_states, self.n_inputs
        if int(start) != start:
            raise ModelError(f"start must be an integer, got {start!r}")
        s = int(start) % K
        Psi = np.zeros((K * n, n))
        G = np.zeros((K * n, K * m))
        X = np.eye(n)
        Gx = np.zeros((n, K * m))
        for j in range(K):
            Psi[j * n : (j + 1) * n] = X
            G[j * n : (j + 1) * n] = Gx
            k = (s + j) % K
            X = self.A[k] @ X
            Gx = self.A[k] @ Gx
            Gx[:, j * m : (j + 1) * m] += self.B[k]
        for arr in (X, Gx, Psi, G):
            arr.setflags(write=False)
        return LiftedSystem(Phi=X, Gamma=Gx, Psi=Psi, G=G, start=s)

    def with_feedback(self, gains: ArrayLike) -> PeriodicDiscreteSystem:
        """The closed loop u_k = −K_k x_k + v_k (v the new input), gains (K, m, n) or (m, n)."""
        Kg = _gains(gains, self)
        return PeriodicDiscreteSystem(
            self.A - self.B @ Kg, self.B, self.C - self.D @ Kg, self.D, self.dt,
            self.state_names, self.input_names, self.output_names, self.delay,
            self.n_plant_states,
        )


def _gains(gains: ArrayLike, sys: PeriodicDiscreteSystem) -> NDArray[np.float64]:
    Kg = np.asarray(gains, dtype=float)
    K, n, m = sys.n_samples, sys.n_states, sys.n_inputs
    if Kg.shape == (m, n):
        Kg = np.broadcast_to(Kg, (K, m, n))
    if Kg.shape != (K, m, n):
        raise ModelError(f"gains must have shape ({K}, {m}, {n}) or ({m}, {n}), got {Kg.shape}")
    if not np.all(np.isfinite(Kg)):
        raise ModelError("gains contain non-finite values")
    return Kg


def _augmented_sampler(ltp: LTPModel):
    n, m = ltp.n_states, ltp.n_inputs

    def sample(t: NDArray[np.float64]) -> NDArray[np.float64]:
        out = np.zeros((len(t), n + m, n + m))
        out[:, :n, :n] = ltp.A_at(t)
        out[:, :n, n:] = ltp.B_at(t)
        return out

    return sample


def discretize(
    ltp: LTPModel,
    *,
    n_samples: int | None = None,
    rate: float | None = None,
    delay: float = 0.0,
    steps_per_sample: int | None = None,
    method: str = "magnus4",
) -> PeriodicDiscreteSystem:
    """Exact ZOH discretisation of an LTP model, synchronous with its period.

    Parameters
    ----------
    ltp : LTPModel
        The continuous periodic model (its period T [s]).
    n_samples : int, optional
        K, samples per period (sub-intervals of a stroke-synchronous controller).
    rate : float, optional
        Alternatively the sample rate [Hz] (an avionics rate); T · rate must be an integer
        (within 1e-6), else ``ModelError`` names the nearest commensurate rates.
    delay : float
        Computation delay τ [s], 0 ≤ τ ≤ T / K: the input computed from sample k is applied
        at t_k + τ and held to t_{k+1} + τ. With τ > 0 the previous input becomes a state
        (named ``u_prev:<input>``).
    steps_per_sample : int, optional
        Magnus steps per sample interval (each of the two pieces when τ > 0); default
        max(4, ⌈8 n_t / K⌉) (Magnus-4 steps of at most T / (8 n_t)).
    method : {"magnus2", "magnus4", "magnus6"}
        Magnus integrator.

    Returns
    -------
    PeriodicDiscreteSystem
        Outputs y_k = C(t_k) x_k + D(t_k) u(t_k), where the input in effect at t_k is
        u_{k−1} when τ > 0.
    """
    if not isinstance(ltp, LTPModel):
        raise ModelError(f"ltp must be an LTPModel, got {type(ltp).__name__}")
    T = ltp.period
    if (n_samples is None) == (rate is None):
        raise ModelError("give exactly one of n_samples and rate")
    if rate is not None:
        if not (np.isfinite(rate) and rate > 0):
            raise ModelError(f"rate must be positive, got {rate}")
        K_float = T * float(rate)
        K = round(K_float)
        if K < 1 or abs(K_float - K) > 1e-6 * max(1.0, K_float):
            lo, hi = max(1, int(np.floor(K_float))), int(np.ceil(K_float))
            raise ModelError(
                f"rate {rate} Hz gives {K_float:.6g} samples per period {T:.6g} s; a "
                f"stroke-synchronous controller needs an integer: use {lo / T:.6g} Hz or "
                f"{hi / T:.6g} Hz"
            )
    else:
        if isinstance(n_samples, bool) or int(n_samples) != n_samples or n_samples < 1:
            raise ModelError(f"n_samples must be a positive integer, got {n_samples!r}")
        K = int(n_samples)
    h = T / K
    tau = float(delay)
    if not (np.isfinite(tau) and 0.0 <= tau <= h * (1 + 1e-12)):
        raise ModelError(f"delay must lie in [0, {h:.6g}] s (one sample), got {delay}")
    tau = min(tau, h)
    if steps_per_sample is None:
        steps_per_sample = max(4, int(np.ceil(8 * ltp.n_t / K)))
    if int(steps_per_sample) != steps_per_sample or steps_per_sample < 1:
        raise ModelError(f"steps_per_sample must be a positive integer, got {steps_per_sample}")
    steps_per_sample = int(steps_per_sample)
    n, m = ltp.n_states, ltp.n_inputs
    sampler = _augmented_sampler(ltp)

    def piece(ta: float, tb: float) -> NDArray[np.float64]:
        if tb - ta <= 0:
            return np.eye(n + m)
        st = propagators(sampler, ta, tb, steps_per_sample, method=method, vectorized=True)
        return _chain(st)[-1]

    Phi = np.empty((K, n, n))
    G1 = np.zeros((K, n, m))
    G2 = np.empty((K, n, m))
    for k in range(K):
        tk = k * h
        E1 = piece(tk, tk + tau)  # [[Φ(tk+τ, tk), Γ over [tk, tk+τ]], [0, I]]
        E2 = piece(tk + tau, tk + h)
        Phi[k] = E2[:n, :n] @ E1[:n, :n]
        G1[k] = E2[:n, :n] @ E1[:n, n:]
        G2[k] = E2[:n, n:]
    tgrid = np.arange(K) * h
    Ck = ltp.C_at(tgrid)
    Dk = ltp.D_at(tgrid)
    p = ltp.n_outputs
    if tau == 0.0:
        return PeriodicDiscreteSystem(
            Phi, G2, Ck, Dk, h, ltp.state_names, ltp.input_names, ltp.output_names,
            0.0, n,
        )
    Aa = np.zeros((K, n + m, n + m))
    Aa[:, :n, :n] = Phi
    Aa[:, :n, n:] = G1
    Ba = np.zeros((K, n + m, m))
    Ba[:, :n] = G2
    Ba[:, n:] = np.eye(m)
    Ca = np.concatenate([Ck, Dk], axis=2)
    Da = np.zeros((K, p, m))
    names = ltp.state_names + tuple(f"u_prev:{s}" for s in ltp.input_names)
    return PeriodicDiscreteSystem(
        Aa, Ba, Ca, Da, h, names, ltp.input_names, ltp.output_names, tau, n
    )
