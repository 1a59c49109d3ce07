"""Shared fixtures of the linear-model tests: Mathieu's equation and random LTP systems."""

import numpy as np


def mathieu(a: float, q: float):
    """x'' + (a - 2 q cos 2t) x = 0 as x' = A(t) x, period pi (scipy's convention)."""

    def A(t):
        return np.array([[0.0, 1.0], [-(a - 2.0 * q * np.cos(2.0 * t)), 0.0]])

    return A


def mathieu_vec(a: float, q: float):
    """Vectorised Mathieu A(t): times (k,) -> (k, 2, 2)."""

    def A(t):
        t = np.asarray(t, dtype=float)
        out = np.zeros((t.size, 2, 2))
        out[:, 0, 1] = 1.0
        out[:, 1, 0] = -(a - 2.0 * q * np.cos(2.0 * t))
        return out

    return A


def random_ltp_parts(n: int, m: int, seed: int, *, harmonics: int = 2, scale: float = 0.5):
    """A(t) = A0 + sum_k (Ak cos k w t + Bk sin k w t), B(t) likewise (band-limited)."""
    rng = np.random.default_rng(seed)
    A0 = rng.normal(size=(n, n)) / np.sqrt(n) - 0.3 * np.eye(n)
    Ac = [scale * rng.normal(size=(n, n)) / np.sqrt(n) for _ in range(harmonics)]
    As = [scale * rng.normal(size=(n, n)) / np.sqrt(n) for _ in range(harmonics)]
    B0 = rng.normal(size=(n, m))
    Bc = [scale * rng.normal(size=(n, m)) for _ in range(harmonics)]
    return A0, Ac, As, B0, Bc


def random_ltp():
    """A callable pair and the analytic pieces of a random 4-state, 2-input LTP system."""
    T = 0.25
    w = 2 * np.pi / T
    A0, Ac, As, B0, Bc = random_ltp_parts(4, 2, seed=7)

    def A(t):
        return A0 + sum(
            Ac[k] * np.cos((k + 1) * w * t) + As[k] * np.sin((k + 1) * w * t)
            for k in range(len(Ac))
        )

    def B(t):
        return B0 + sum(Bc[k] * np.cos((k + 1) * w * t) for k in range(len(Bc)))

    return {"A": A, "B": B, "T": T, "A0": A0, "Ac": Ac, "As": As, "B0": B0, "Bc": Bc}
