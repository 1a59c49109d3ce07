"""Feedback of stroke-filtered states: the closed loop of a sampled periodic plant when
the controller feeds back the moving average of the sampled state over a window of W
samples (one stroke by default), which removes the stroke-periodic oscillation from the
feedback (SPEC §7; Grauer & Hubbard 2013 feed back cycle-averaged motion).

With x̄_k = (1/W) Σ_{j=0}^{W−1} x_{k−j} (plant states only; delayed-input states of a
delay-augmented plant are used unfiltered) and u_k = −K_k [x̄_k; u_{k−1}], the closed loop
is linear and K-periodic in ζ_k = (x_k, x_{k−1}, …, x_{k−W+1}); its characteristic
multipliers decide stability (a moving average is an FIR filter: Oppenheim & Schafer,
*Discrete-Time Signal Processing*, 3rd ed., 2010, §5.7).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ornithopter.errors import ModelError
from ornithopter.linear.lifting import PeriodicDiscreteSystem, _gains

__all__ = ["FilteredLoop", "stroke_filtered_loop"]


@dataclass(frozen=True, eq=False)
class FilteredLoop:
    """Closed loop with moving-average (stroke-filtered) state feedback.

    Attributes
    ----------
    A : ndarray, shape (K, N, N)
        Closed-loop matrices in ζ (N = n_z + n_p (W − 1)).
    multipliers : ndarray of complex
        Characteristic multipliers over one period, by decreasing modulus.
    spectral_radius : float
    stable : bool
    window : int
        W [samples].
    """

    A: NDArray[np.float64]
    multipliers: NDArray[np.complex128]
    spectral_radius: float
    stable: bool
    window: int


def stroke_filtered_loop(
    plant: PeriodicDiscreteSystem, gains: ArrayLike, *, window: int | None = None
) -> FilteredLoop:
    """Closed-loop multipliers of feedback of the moving-average-filtered sampled state.

    Parameters
    ----------
    plant : PeriodicDiscreteSystem
        Sampled plant (from :func:`ornithopter.linear.discretize`), K samples per period.
    gains : array_like
        (K, m, n_z) or (m, n_z): u_k = −K_k [x̄_k; rest of z_k].
    window : int, optional
        W ≥ 1 samples of the moving average; default K (one stroke).

    Returns
    -------
    FilteredLoop
    """
    if not isinstance(plant, PeriodicDiscreteSystem):
        raise ModelError(f"expected a PeriodicDiscreteSystem, got {type(plant).__name__}")
    G = _gains(gains, plant)
    K, nz = plant.n_samples, plant.n_states
    npl = plant.n_plant_states
    W = K if window is None else window
    if isinstance(W, bool) or int(W) != W or W < 1:
        raise ModelError(f"window must be a positive integer, got {window!r}")
    W = int(W)
    N = nz + npl * (W - 1)
    Acl = np.zeros((K, N, N))
    for k in range(K):
        A, B, Gk = plant.A[k], plant.B[k], G[k]
        Gx, Gr = Gk[:, :npl], Gk[:, npl:]
        # u_k = −Gx/W (x_k + x_{k−1} + … + x_{k−W+1}) − Gr z_k[npl:]
        row = np.zeros((B.shape[1], N))
        row[:, :npl] -= Gx / W
        row[:, npl:nz] -= Gr
        for j in range(1, W):
            s = nz + npl * (j - 1)
            row[:, s : s + npl] -= Gx / W
        Acl[k, :nz, :nz] = A
        Acl[k, :nz] += B @ row
        if W > 1:
            Acl[k, nz : nz + npl, :npl] = np.eye(npl)  # shift register of past states
            for j in range(2, W):
                dst = nz + npl * (j - 1)
                src = nz + npl * (j - 2)
                Acl[k, dst : dst + npl, src : src + npl] = np.eye(npl)
    M = np.eye(N)
    for k in range(K):
        M = Acl[k] @ M
    mu = np.linalg.eigvals(M)
    mu = mu[np.argsort(-np.abs(mu), kind="stable")]
    rho = float(np.abs(mu[0]))
    Acl.setflags(write=False)
    return FilteredLoop(A=Acl, multipliers=mu, spectral_radius=rho, stable=rho < 1.0, window=W)
