"""Shared fixtures: a linear short-period (longitudinal) model and its regressors."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

# alpha_dot = Z_a alpha + q + Z_d de ;  q_dot = M_a alpha + M_q q + M_d de   [1/s, 1/s^2]
SP_TRUE = {"Z_a": -1.5, "Z_d": -0.2, "M_a": -12.0, "M_q": -2.5, "M_d": -15.0}


def short_period_matrices(theta):
    z_a, m_a, m_q, m_d = theta
    A = np.array([[z_a, 1.0], [m_a, m_q]])
    B = np.array([[SP_TRUE["Z_d"]], [m_d]])
    return A, B, np.eye(2), np.zeros((2, 1))


def elevator_input(t):
    """A 3-2-1-1-like pulse train plus a slow sine (persistently exciting) [rad]."""
    u = np.zeros_like(t)
    edges = [0.5, 0.8, 1.0, 1.1, 1.2]
    signs = [1.0, -1.0, 1.0, -1.0]
    for a, b, s in zip(edges[:-1], edges[1:], signs):
        u[(t >= a) & (t < b)] = 0.1 * s
    return u + 0.03 * np.sin(2 * np.pi * 0.7 * t)


def simulate_sp(theta, t, u, x0=(0.0, 0.0)):
    """Exact ZOH simulation of the short-period model (independent of the package)."""
    A, B, _, _ = short_period_matrices(theta)
    dt = t[1] - t[0]
    M = expm(np.block([[A, B], [np.zeros((1, 3))]]) * dt)
    Phi, G = M[:2, :2], M[:2, 2]
    x = np.zeros((t.size, 2))
    x[0] = x0
    for k in range(t.size - 1):
        x[k + 1] = Phi @ x[k] + G * u[k]
    return x


@pytest.fixture(scope="session")
def sp_record():
    t = np.arange(1000) * 0.01
    u = elevator_input(t)
    theta = np.array([SP_TRUE["Z_a"], SP_TRUE["M_a"], SP_TRUE["M_q"], SP_TRUE["M_d"]])
    x = simulate_sp(theta, t, u)
    return t, u, x, theta
