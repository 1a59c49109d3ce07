"""Frequency-domain equation error and output error."""

from __future__ import annotations

import numpy as np
import pytest

import control
from ornithopter.data.fourier import fourier_transform
from ornithopter.errors import IdentificationError
from ornithopter.sim.inputs import design_multisines
from ornithopter.sysid import LinearStateSpaceModel, Manoeuvre, output_error
from ornithopter.sysid import frequency as fq

from .conftest import short_period_matrices, simulate_sp

TRUE = np.array([-1.5, -12.0, -2.5, -15.0])


def test_frequency_response_matches_python_control():
    A, B, C, D = short_period_matrices(TRUE)
    f = np.array([0.05, 0.3, 1.0, 2.7])
    G = fq.frequency_response(A, B, C, D, f)
    sys = control.ss(A, B, C, D)
    for k, fk in enumerate(f):
        ref = control.evalfr(sys, 2j * np.pi * fk)
        np.testing.assert_allclose(G[k], np.asarray(ref).reshape(2, 1), rtol=1e-12)


def test_complex_least_squares_equals_stacked_real_regression():
    rng = np.random.default_rng(1)
    X = rng.standard_normal((40, 3)) + 1j * rng.standard_normal((40, 3))
    theta = np.array([1.0, -0.5, 2.0])
    z = X @ theta + 0.1 * (rng.standard_normal(40) + 1j * rng.standard_normal(40))
    fit = fq.equation_error(X, z)
    Xr = np.vstack([X.real, X.imag])
    zr = np.concatenate([z.real, z.imag])
    ref, *_ = np.linalg.lstsq(Xr, zr, rcond=None)
    np.testing.assert_allclose(fit.theta, ref, rtol=1e-12)
    s2 = np.sum((zr - Xr @ ref) ** 2) / (80 - 3)
    np.testing.assert_allclose(fit.cov, s2 * np.linalg.inv(Xr.T @ Xr), rtol=1e-10)
    exact = fq.equation_error(X, X @ theta)
    np.testing.assert_allclose(exact.theta, theta, rtol=1e-12)
    with pytest.raises(IdentificationError):
        fq.equation_error(X[:1], z[:1])


def test_equation_error_bounds_monte_carlo():
    """1000 seeded replicates: spread of estimates vs the mean reported bound."""
    rng = np.random.default_rng(2)
    n, dt = 1000, 0.01
    t = np.arange(n) * dt
    X = np.column_stack([np.sin(2 * np.pi * 0.7 * t), np.cos(2 * np.pi * 1.3 * t) + 0.3 * t,
                         np.sin(2 * np.pi * 2.1 * t + 0.5)])
    theta = np.array([1.0, -2.0, 0.5])
    T = n * dt
    f = np.arange(1, 41) / T  # harmonics of 1/T: white-noise transforms independent
    Xf = fourier_transform(X, dt, f, method="simple").values
    k = 1000
    noise = 0.2 * rng.standard_normal((n, k))
    zf = fourier_transform((X @ theta)[:, None] + noise, dt, f, method="simple").values
    est, se = [], []
    for j in range(k):
        fit = fq.equation_error(Xf, zf[:, j])
        est.append(fit.theta)
        se.append(fit.std_err)
    est, se = np.array(est), np.array(se)
    ratio = est.std(axis=0, ddof=1) / se.mean(axis=0)
    assert np.all(np.abs(ratio - 1) < 0.10), ratio
    cover = (np.abs(est - theta) <= 1.959964 * se).mean(axis=0)
    assert np.all((cover > 0.927) & (cover < 0.973)), cover


def test_derivative_and_held_input_transforms():
    dt = 0.001
    t = np.arange(3001) * dt
    f = np.array([0.2, 1.1, 4.0])
    w0 = 2 * np.pi * 0.9
    dx = fq.derivative_transform(np.sin(w0 * t), dt, f)
    ref = fourier_transform(w0 * np.cos(w0 * t), dt, f).values
    np.testing.assert_allclose(dx, ref, rtol=1e-9, atol=1e-12)
    u = np.ones(t.size)
    T = t[-1]
    exact = (1 - np.exp(-2j * np.pi * f * T)) / (2j * np.pi * f)
    np.testing.assert_allclose(fq.held_input_transform(u, dt, f), exact, rtol=1e-12,
                               atol=1e-14)
    assert fq.held_input_transform(u, dt, [0.0])[0] == pytest.approx(T)


@pytest.fixture(scope="module")
def clean_record():
    T, dt = 10.0, 0.002
    t = np.arange(round(T / dt) + 1) * dt
    design = design_multisines(1, T, f_min=0.1, f_max=3.0, amplitude=0.05)
    u = design(t)[:, 0]
    x = simulate_sp(TRUE, t, u)
    return t, u, x, design.inputs[0].frequencies


def test_equation_and_output_error_agree_on_clean_data(clean_record):
    t, u, x, f = clean_record
    ee = fq.state_equation_error(t, x, u, f, input_hold="zoh",
                                 a_mask=np.array([[True, False], [True, True]]),
                                 a_known=np.array([[0.0, 1.0], [0.0, 0.0]]),
                                 b_mask=np.array([[False], [True]]),
                                 b_known=np.array([[-0.2], [0.0]]))
    est_ee = np.array([ee.A[0, 0], ee.A[1, 0], ee.A[1, 1], ee.B[1, 0]])
    model = LinearStateSpaceModel(short_period_matrices, 4, 2)
    oe = output_error(model, Manoeuvre(t, u, x), TRUE * 1.2)
    np.testing.assert_allclose(oe.theta, TRUE, rtol=1e-8)
    np.testing.assert_allclose(est_ee, oe.theta, rtol=1e-4)
    foe = fq.output_error(short_period_matrices, t, u, x, f, TRUE * 1.2,
                          x_ends=(x[0], x[-1]), input_hold="zoh")
    np.testing.assert_allclose(foe.theta, oe.theta, rtol=1e-5)
    assert foe.engine.converged
    assert foe.residuals.shape == (f.size, 2)
