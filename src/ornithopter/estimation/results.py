"""Result objects shared by the attitude filters."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["AttitudeEstimate"]


@dataclass(frozen=True)
class AttitudeEstimate:
    """Attitude history from a filter or smoother.

    Attributes
    ----------
    t : numpy.ndarray, shape (N,)
        Sample times [s].
    q : numpy.ndarray, shape (N, 4)
        q_nb estimates (Hamilton, scalar first, q0 ≥ 0; DESIGN.md).
    gyro_bias : numpy.ndarray, shape (N, 3)
        Gyro bias estimates [rad/s] (the filter subtracts them from the gyro).
    attitude_std : numpy.ndarray or None, shape (N, 3)
        1σ of the body-axis attitude error δθ [rad] (None for the complementary filter).
    bias_std : numpy.ndarray or None, shape (N, 3)
        1σ of the bias estimate [rad/s] (None for the complementary filter).
    reference : str
        Which reference vector source was used for the accelerometer ("cycle_mean",
        "lowpass", "raw") — see the filter's documentation.
    n_updates : int
        Vector-measurement updates applied.
    n_rejected : int
        Measurements rejected by the innovation gate (e.g. magnetometer disturbances).
    smoothed : bool
        True when the q and bias are fixed-interval (RTS) smoothed estimates.
    """

    t: np.ndarray
    q: np.ndarray
    gyro_bias: np.ndarray
    attitude_std: np.ndarray | None
    bias_std: np.ndarray | None
    reference: str
    n_updates: int
    n_rejected: int
    smoothed: bool = False
