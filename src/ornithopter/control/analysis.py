"""Comparison helpers: loop margins of a state-feedback design on an LTI (averaged) model,
LQ costs of arbitrary gains, and a side-by-side comparison of designs on a periodic plant.

Margins: the loop is broken at one input channel i with the other channels closed,
L_i(s) = k_i (sI − A + B_{¬i}K_{¬i})⁻¹ b_i, and python-control's ``stability_margins``
gives its gain and phase margins (Skogestad & Postlethwaite, *Multivariable Feedback
Control*, 2nd ed., 2005, §9.2 — loop-at-a-time margins). For LQR the return difference
guarantees a phase margin ≥ 60° and an infinite upward gain margin per channel (Anderson
& Moore 1990, §5.4; Safonov & Athans, IEEE TAC 22, 1977).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

from ornithopter.control._weights import weight
from ornithopter.control.periodic import closed_loop_multipliers, periodic_lq_cost
from ornithopter.errors import ModelError
from ornithopter.linear.lifting import PeriodicDiscreteSystem
from ornithopter.linear.ltp import LinearModel

__all__ = [
    "DesignComparison",
    "LoopMargins",
    "Robustness",
    "compare_designs",
    "loop_margins",
    "lq_cost",
    "robustness",
]


@dataclass(frozen=True)
class LoopMargins:
    """Loop-at-a-time margins at one input.

    Attributes
    ----------
    input : str
        Input channel broken.
    gain_margin : float
        [-] (ratio, inf when the phase never crosses −180°).
    phase_margin : float
        [deg].
    gain_crossover : float
        [rad/s] (nan when |L| never crosses 1).
    phase_crossover : float
        [rad/s] (nan when none).
    stability_margin : float
        Minimum distance of L(iω) to −1 [-].
    """

    input: str
    gain_margin: float
    phase_margin: float
    gain_crossover: float
    phase_crossover: float
    stability_margin: float


def _gain(K: ArrayLike, m: int, n: int) -> NDArray[np.float64]:
    G = np.asarray(getattr(K, "K", K), dtype=float)
    if G.shape != (m, n):
        raise ModelError(f"gain must have shape ({m}, {n}), got {G.shape}")
    return G


def loop_margins(lti: LinearModel, K: ArrayLike) -> tuple[LoopMargins, ...]:
    """Gain and phase margins of u = −K x on a continuous LTI model, one input at a time.

    Parameters
    ----------
    lti : LinearModel
        Continuous model (e.g. the averaged model).
    K : array_like or LQRResult
        Gain (m, n).

    Returns
    -------
    tuple of LoopMargins
        One per input.
    """
    import control

    if not isinstance(lti, LinearModel) or lti.dt is not None:
        raise ModelError("loop_margins needs a continuous LinearModel")
    n, m = lti.n_states, lti.n_inputs
    G = _gain(K, m, n)
    out = []
    for i in range(m):
        others = [j for j in range(m) if j != i]
        Ai = lti.A - lti.B[:, others] @ G[others]
        L = control.ss(Ai, lti.B[:, [i]], G[[i]], np.zeros((1, 1)))
        gm, pm, sm, wpc, wgc, _ = control.stability_margins(L)
        out.append(
            LoopMargins(
                input=lti.input_names[i],
                gain_margin=float(gm),
                phase_margin=float(pm),
                gain_crossover=float(wgc),
                phase_crossover=float(wpc),
                stability_margin=float(sm),
            )
        )
    return tuple(out)


def lq_cost(lti: LinearModel, K: ArrayLike, Q: ArrayLike, R: ArrayLike) -> NDArray[np.float64]:
    """Cost matrix P of u = −K x: ∫ (xᵀQx + uᵀRu) dt (or the discrete sum) = x₀ᵀ P x₀.

    From the Lyapunov equation A_clᵀP + PA_cl + Q + KᵀRK = 0 (continuous) or
    A_clᵀPA_cl − P + Q + KᵀRK = 0 (discrete), A_cl = A − BK (Anderson & Moore 1990, §3.3).

    Parameters
    ----------
    lti : LinearModel
        Continuous or discrete plant.
    K : array_like or LQRResult
        Gain (m, n).
    Q, R : array_like
        Weights (PSD).

    Returns
    -------
    ndarray, shape (n, n)
        All +inf when the closed loop is unstable.
    """
    if not isinstance(lti, LinearModel):
        raise ModelError(f"expected a LinearModel, got {type(lti).__name__}")
    n, m = lti.n_states, lti.n_inputs
    G = _gain(K, m, n)
    W = weight(Q, n, "Q", definite=False) + G.T @ weight(R, m, "R", definite=False) @ G
    Acl = lti.A - lti.B @ G
    ev = np.linalg.eigvals(Acl)
    if lti.dt is None:
        if np.max(ev.real) >= 0:
            return np.full((n, n), np.inf)
        P = sla.solve_continuous_lyapunov(Acl.T, -W)
    else:
        if np.max(np.abs(ev)) >= 1:
            return np.full((n, n), np.inf)
        P = sla.solve_discrete_lyapunov(Acl.T, W)
    return 0.5 * (P + P.T)


@dataclass(frozen=True, eq=False)
class DesignComparison:
    """One design evaluated on a periodic sampled plant.

    Attributes
    ----------
    name : str
    multipliers : ndarray of complex
        Closed-loop characteristic multipliers.
    spectral_radius : float
    stable : bool
    cost : float
        trace(P_0): the expected LQ cost from x₀ ~ N(0, I) at phase 0 (inf if unstable).
    """

    name: str
    multipliers: NDArray[np.complex128]
    spectral_radius: float
    stable: bool
    cost: float


def compare_designs(
    plant: PeriodicDiscreteSystem,
    designs: Mapping[str, ArrayLike],
    Q: ArrayLike,
    R: ArrayLike,
) -> tuple[DesignComparison, ...]:
    """Evaluate several gain sets (e.g. the averaged-model LQR gain held constant, and the
    periodic LQR gains) on the same sampled periodic plant: multipliers and LQ cost.

    Parameters
    ----------
    plant : PeriodicDiscreteSystem
    designs : mapping name -> gains
        Each (m, n) constant or (K, m, n) periodic (an object with ``.K`` or ``.gains`` is
        accepted).
    Q, R : array_like
        Per-sample weights of the cost.

    Returns
    -------
    tuple of DesignComparison
    """
    out = []
    for name, g in designs.items():
        G = getattr(g, "gains", getattr(g, "K", g))
        mu = closed_loop_multipliers(plant, G)
        rho = float(np.max(np.abs(mu)))
        P = periodic_lq_cost(plant, G, Q, R)
        out.append(DesignComparison(str(name), mu, rho, rho < 1.0, float(np.trace(P[0]))))
    return tuple(out)


@dataclass(frozen=True, eq=False)
class Robustness:
    """A fixed controller evaluated on a family of plants (e.g. models whose identified
    parameters are dispersed by their Cramér–Rao bounds).

    Attributes
    ----------
    spectral_radii : ndarray, shape (N,)
        Closed-loop spectral radius (max |multiplier|) for each plant.
    stable : ndarray of bool, shape (N,)
    fraction_stable : float
    worst : int
        Index of the plant with the largest spectral radius.
    """

    spectral_radii: NDArray[np.float64]
    stable: NDArray[np.bool_]
    fraction_stable: float
    worst: int


def robustness(plants: Sequence[PeriodicDiscreteSystem], gains: ArrayLike) -> Robustness:
    """Closed-loop stability of one gain set across a family of sampled periodic plants.

    Parameters
    ----------
    plants : sequence of PeriodicDiscreteSystem
        The dispersed plants (same K, n, m), e.g. discretised LTP models linearised at
        parameter samples θ ~ N(θ̂, Cov_CR).
    gains : array_like
        (K, m, n) or (m, n), u_k = −K_k x_k.

    Returns
    -------
    Robustness
    """
    if len(plants) == 0:
        raise ModelError("plants must not be empty")
    rho = np.array([float(np.max(np.abs(closed_loop_multipliers(p, gains)))) for p in plants])
    st = rho < 1.0
    rho.setflags(write=False)
    st.setflags(write=False)
    return Robustness(rho, st, float(st.mean()), int(np.argmax(rho)))
