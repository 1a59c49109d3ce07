"""A discrete, stroke-synchronous state-feedback controller at an avionics rate, with a
zero-order hold and a computation delay, designed by periodic LQR on the sampled LTP
model.

The controller samples the state deviation x_k at t_k = k h, computes u_k = −K_{k mod K} z_k
(z_k = x_k, or [x_k; u_{k−1}] when the computation delay τ > 0 makes the previous input a
state of the sampled plant), and applies u_k from t_k + τ to t_{k+1} + τ (Franklin, Powell &
Workman, *Digital Control of Dynamic Systems*, 3rd ed., 1998, §4.3.4 and §9.2; the delay-
augmented periodic design is the periodic LQR of :mod:`ornithopter.control.periodic` on
that augmented plant).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ornithopter.control.periodic import PeriodicLQR, periodic_lq_cost, periodic_lqr
from ornithopter.errors import ModelError
from ornithopter.linear.lifting import PeriodicDiscreteSystem, discretize
from ornithopter.linear.ltp import LTPModel

__all__ = ["DiscreteController", "discrete_controller"]


@dataclass(frozen=True, eq=False)
class DiscreteController:
    """Periodic state feedback u_k = −K_{k mod K} z_k at sample rate 1 / dt.

    Attributes
    ----------
    gains : ndarray, shape (K, m, n_z)
        Gains per sample; n_z = n (no delay) or n + m (columns of the previous input).
    dt : float
        Sample time h [s]; K h is the stroke period.
    delay : float
        Computation delay τ [s] from sampling to applying u_k.
    n_plant_states : int
        n.
    u_min, u_max : ndarray or None
        Saturation of the command deviation (applied in :meth:`command`).
    plant : PeriodicDiscreteSystem
        The sampled plant (delay-augmented when τ > 0) the closed loop is evaluated on.
    design : PeriodicLQR or None
        The periodic LQR behind the gains.
    closed_loop_multipliers : ndarray of complex
        Multipliers of the sampled closed loop (exact for the ZOH-driven linear plant).
    cost : ndarray, shape (K, n_z, n_z)
        LQ cost matrices of these gains on ``plant`` (inf when unstable).
    """

    gains: NDArray[np.float64]
    dt: float
    delay: float
    n_plant_states: int
    u_min: NDArray[np.float64] | None
    u_max: NDArray[np.float64] | None
    plant: PeriodicDiscreteSystem
    design: PeriodicLQR | None
    closed_loop_multipliers: NDArray[np.complex128]
    cost: NDArray[np.float64]

    @property
    def n_samples(self) -> int:
        """K, samples per period."""
        return self.gains.shape[0]

    @property
    def rate(self) -> float:
        """Sample rate [Hz]."""
        return 1.0 / self.dt

    @property
    def stable(self) -> bool:
        """All closed-loop multipliers inside the unit circle."""
        return bool(np.max(np.abs(self.closed_loop_multipliers)) < 1.0)

    def sample_index(self, t: float, *, t0: float = 0.0) -> int:
        """Index k of the last sample at or before t [s] (samples at t0 + k dt)."""
        return int(np.floor((float(t) - t0) / self.dt + 1e-9))

    def gain_at_phase(self, phase: float) -> NDArray[np.float64]:
        """The gain scheduled on the stroke phase ∈ [0, 1): that of sample ⌊phase · K⌋.

        For running the design on a controller whose clock is not synchronous with the
        stroke (the phase comes from the wing-angle sensor): an approximation of the
        synchronous design, whose closed loop is then not exactly periodic.
        """
        ph = float(phase)
        if not np.isfinite(ph):
            raise ModelError(f"phase must be finite, got {phase}")
        k = int(np.floor(np.mod(ph, 1.0) * self.n_samples)) % self.n_samples
        return self.gains[k]

    def command(
        self, k: int, x: ArrayLike, u_prev: ArrayLike | None = None
    ) -> NDArray[np.float64]:
        """The command deviation u_k from the sampled state deviation x_k.

        Parameters
        ----------
        k : int
            Sample index (its phase in the period is k mod K).
        x : array_like, shape (n,)
            State deviation from the periodic orbit at t_k.
        u_prev : array_like, shape (m,), optional
            u_{k−1}, needed when the controller has a delay (defaults to zeros).

        Returns
        -------
        ndarray, shape (m,)
            Clipped to [u_min, u_max] when those are set.
        """
        x = np.asarray(x, dtype=float).reshape(-1)
        n = self.n_plant_states
        if x.shape != (n,):
            raise ModelError(f"x must have {n} entries, got {x.shape}")
        Kk = self.gains[int(k) % self.n_samples]
        m = Kk.shape[0]
        if Kk.shape[1] > n:
            up = np.zeros(m) if u_prev is None else np.asarray(u_prev, dtype=float).reshape(-1)
            if up.shape != (m,):
                raise ModelError(f"u_prev must have {m} entries, got {up.shape}")
            z = np.concatenate([x, up])
        else:
            z = x
        u = -Kk @ z
        if self.u_min is not None or self.u_max is not None:
            u = np.clip(u, self.u_min, self.u_max)
        return u


def discrete_controller(
    ltp: LTPModel,
    Q: ArrayLike,
    R: ArrayLike,
    *,
    rate: float | None = None,
    n_samples: int | None = None,
    delay: float = 0.0,
    account_for_delay: bool = True,
    method: Literal["riccati", "lifted"] = "riccati",
    u_min: ArrayLike | None = None,
    u_max: ArrayLike | None = None,
) -> DiscreteController:
    """Design a stroke-synchronous periodic LQR that runs at an avionics rate.

    Parameters
    ----------
    ltp : LTPModel
        The continuous LTP plant (deviations from the periodic orbit).
    Q : array_like
        Per-sample weight of the plant states, (n, n) / (n,) / scalar; the delayed-input
        states of the augmented plant get zero weight.
    R : array_like
        Per-sample input weight (m, m) / (m,) / scalar.
    rate : float, optional
        Sample rate [Hz] (T · rate must be an integer); or give ``n_samples``.
    n_samples : int, optional
        Samples per period.
    delay : float
        Computation delay τ [s], 0 ≤ τ ≤ 1 / rate.
    account_for_delay : bool
        Design on the delay-augmented plant (default); with False the gains are designed
        for τ = 0 and then evaluated on the delayed plant (to show what the delay costs).
    method : {"riccati", "lifted"}
        Periodic Riccati solver.
    u_min, u_max : array_like, optional
        Saturation limits of the command deviation used by :meth:`DiscreteController.command`.

    Returns
    -------
    DiscreteController
    """
    plant = discretize(ltp, rate=rate, n_samples=n_samples, delay=delay)
    n, m = ltp.n_states, ltp.n_inputs
    from ornithopter.control._weights import weight

    Qx = weight(Q, n, "Q", definite=False)
    Rw = weight(R, m, "R", definite=True)
    nz = plant.n_states
    Qz = np.zeros((nz, nz))
    Qz[:n, :n] = Qx
    if account_for_delay or plant.delay == 0.0:
        design = periodic_lqr(plant, Qz, Rw, method=method)
        gains = np.array(design.gains)
    else:
        free = discretize(ltp, n_samples=plant.n_samples, delay=0.0)
        design = periodic_lqr(free, Qx, Rw, method=method)
        gains = np.zeros((plant.n_samples, m, nz))
        gains[:, :, :n] = design.gains
    lo = None if u_min is None else np.broadcast_to(np.asarray(u_min, float), (m,)).copy()
    hi = None if u_max is None else np.broadcast_to(np.asarray(u_max, float), (m,)).copy()
    if lo is not None and hi is not None and np.any(lo > hi):
        raise ModelError("u_min must not exceed u_max")
    from ornithopter.control.periodic import closed_loop_multipliers

    mu = closed_loop_multipliers(plant, gains)
    cost = periodic_lq_cost(plant, gains, Qz, Rw)
    gains.setflags(write=False)
    return DiscreteController(
        gains=gains,
        dt=plant.dt,
        delay=plant.delay,
        n_plant_states=n,
        u_min=lo,
        u_max=hi,
        plant=plant,
        design=design,
        closed_loop_multipliers=mu,
        cost=cost,
    )
