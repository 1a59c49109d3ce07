"""Stroke-filtered state feedback: closed-loop multipliers against a direct simulation
with a moving-average buffer, and the W = 1 limit."""

from collections import deque

import numpy as np
import pytest
from _control_cases import mathieu_plant, random_plant

from ornithopter.control import closed_loop_multipliers, periodic_lqr, stroke_filtered_loop
from ornithopter.errors import ModelError
from ornithopter.linear import LinearModel, discretize
from ornithopter.linear.lifting import PeriodicDiscreteSystem


def test_window_one_is_plain_feedback():
    plant = discretize(random_plant(), n_samples=6)
    res = periodic_lqr(plant, np.eye(4), 0.1)
    fl = stroke_filtered_loop(plant, res.gains, window=1)
    np.testing.assert_allclose(np.sort(np.abs(fl.multipliers)),
                               np.sort(np.abs(closed_loop_multipliers(plant, res.gains))),
                               rtol=1e-10)


@pytest.mark.parametrize("delay_frac", [0.0, 0.5])
def test_filtered_loop_matches_simulation(delay_frac):
    ltp = mathieu_plant(a=0.3, q=0.4)  # stable-ish plant; filtered feedback adds lag
    K = 8
    plant = discretize(ltp, n_samples=K, delay=delay_frac * np.pi / K)
    G = np.tile(np.array([[0.4, 0.6] + [0.1] * (plant.n_states - 2)]), (K, 1, 1))
    fl = stroke_filtered_loop(plant, G, window=5)
    # direct simulation: keep the last 5 plant states, feed back their mean
    rng = np.random.default_rng(0)
    z = rng.normal(size=plant.n_states)
    buf = deque([np.zeros(2)] * 4, maxlen=5)
    zeta = np.concatenate([z, np.zeros(2 * 4)])
    for k in range(3 * K):
        buf.appendleft(z[:2].copy())
        xbar = sum(buf) / 5
        u = -G[k % K] @ np.concatenate([xbar, z[2:]])
        z = plant.A[k % K] @ z + plant.B[k % K] @ u
        zeta = fl.A[k % K] @ zeta
        np.testing.assert_allclose(zeta[: plant.n_states], z, rtol=1e-12, atol=1e-12)


def test_scalar_lti_characteristic_polynomial():
    """x+ = a x - (b g / W) sum_{j<W} x_{k-j} has the characteristic polynomial
    z^W - a z^(W-1) + (b g / W)(z^(W-1) + ... + 1); over K samples the multipliers are
    its roots to the power K."""
    a, b, g, W, K = 1.05, 0.5, 0.8, 4, 3
    plant = PeriodicDiscreteSystem.from_lti(
        LinearModel(np.array([[a]]), np.array([[b]]), dt=0.1), K
    )
    fl = stroke_filtered_loop(plant, np.array([[g]]), window=W)
    coeffs = np.concatenate([[1.0, -a + b * g / W], np.full(W - 1, b * g / W)])
    expected = np.roots(coeffs) ** K
    got = fl.multipliers
    assert max(np.min(np.abs(got - e)) for e in expected) < 1e-10
    assert fl.stable == bool(np.max(np.abs(expected)) < 1)
    with pytest.raises(ModelError):
        stroke_filtered_loop(plant, np.array([[g]]), window=0)
