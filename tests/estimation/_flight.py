"""A synthetic flapping flight for the attitude-filter tests, built in closed form.

Pitch oscillates at the flapping frequency with the book's rate amplitude (≈ 5.6 rad/s at
4 Hz), the vehicle heaves with a 46 m/s² periodic vertical acceleration, and roll and
heading wander slowly. Body rates follow analytically from the 3-2-1 Euler-angle rates,
so the truth is exact and independent of the filters' propagation. Sensors: white gyro
noise plus a constant bias and a slow random walk, accelerometer and magnetometer white
noise (MEMS-class figures).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

G = 9.80665
MAG_NED = np.array([2.0e-5, 0.1e-5, 4.5e-5])  # [T], dip about 66 deg


@dataclass(frozen=True)
class Flight:
    t: np.ndarray
    q: np.ndarray  # true q_nb (N, 4), scalar first
    omega: np.ndarray  # true body rates (N, 3)
    gyro: np.ndarray
    acc: np.ndarray
    mag: np.ndarray
    bias: np.ndarray  # true gyro bias (N, 3)
    f_flap: float
    gyro_noise: float  # [rad/s/sqrt(Hz)]
    bias_walk: float
    acc_noise: float  # per sample [m/s^2]
    mag_noise: float  # per sample [T]


def flapping_flight(*, duration=60.0, fs=200.0, f_flap=4.0, seed=0, pitch_amp=0.22,
                    heave_amp=46.0, bias=(0.02, -0.015, 0.01)) -> Flight:
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration, 1.0 / fs)
    w = 2 * np.pi * f_flap
    phi = 0.2 * np.sin(2 * np.pi * 0.05 * t) + 0.05 * np.sin(w * t + 0.5)
    phid = 0.2 * 2 * np.pi * 0.05 * np.cos(2 * np.pi * 0.05 * t) + 0.05 * w * np.cos(w * t + 0.5)
    th = 0.1 + 0.05 * np.sin(2 * np.pi * 0.03 * t) + pitch_amp * np.sin(w * t)
    thd = 0.05 * 2 * np.pi * 0.03 * np.cos(2 * np.pi * 0.03 * t) + pitch_amp * w * np.cos(w * t)
    psi = 0.8 * np.sin(2 * np.pi * 0.02 * t)
    psid = 0.8 * 2 * np.pi * 0.02 * np.cos(2 * np.pi * 0.02 * t)
    p = phid - psid * np.sin(th)
    q = thd * np.cos(phi) + psid * np.cos(th) * np.sin(phi)
    r = -thd * np.sin(phi) + psid * np.cos(th) * np.cos(phi)
    omega = np.column_stack([p, q, r])
    rot = Rotation.from_euler("ZYX", np.column_stack([psi, th, phi]))  # C_nb = Rz Ry Rx
    quat = rot.as_quat()[:, [3, 0, 1, 2]]
    quat *= np.where(quat[:, :1] < 0, -1.0, 1.0)
    a_ned = np.zeros((t.size, 3))
    a_ned[:, 2] = heave_amp * np.sin(w * t + 1.0)
    a_ned[:, 0] = 3.0 * np.sin(2 * w * t)  # surge at the second harmonic
    f_ned = a_ned - np.array([0.0, 0.0, G])
    acc_true = rot.inv().apply(f_ned)
    mag_true = rot.inv().apply(MAG_NED)
    gyro_noise, bias_walk = 3e-4, 1e-5
    b = np.asarray(bias) + np.cumsum(bias_walk * np.sqrt(1 / fs) * rng.standard_normal((t.size, 3)),
                                     axis=0)
    gyro = omega + b + gyro_noise * np.sqrt(fs) * rng.standard_normal((t.size, 3))
    acc_noise, mag_noise = 0.05, 2.5e-7
    acc = acc_true + acc_noise * rng.standard_normal((t.size, 3))
    mag = mag_true + mag_noise * rng.standard_normal((t.size, 3))
    return Flight(t, quat, omega, gyro, acc, mag, b, f_flap, gyro_noise, bias_walk, acc_noise,
                  mag_noise)


def angle_error(q_est: np.ndarray, q_true: np.ndarray) -> np.ndarray:
    """Rotation angle [rad] between attitudes, independent of the library (q == -q)."""
    s = np.sum(q_est * q_true, axis=1)
    v = (q_est[:, :1] * q_true[:, 1:] - q_true[:, :1] * q_est[:, 1:]
         - np.cross(q_est[:, 1:], q_true[:, 1:]))
    return 2 * np.arctan2(np.linalg.norm(v, axis=1), np.abs(s))
