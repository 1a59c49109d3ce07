"""lesq: exact recovery, covariance formulas, errors, and Monte Carlo error bounds."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.linalg import toeplitz
from scipy.signal import lfilter
from scipy.stats import linregress

from ornithopter.errors import IdentificationError, IllConditionedWarning
from ornithopter.sysid import format_table, lesq


def _short_period_regression(sp_record):
    t, u, x, theta = sp_record
    X = np.column_stack([x[:, 0], x[:, 1], u, np.ones_like(t)])
    th = np.array([theta[1], theta[2], theta[3], 0.1])  # M_a, M_q, M_d, bias
    return X, th


def test_noise_free_recovery(sp_record):
    X, th = _short_period_regression(sp_record)
    fit = lesq(X, X @ th)
    np.testing.assert_allclose(fit.theta, th, rtol=1e-8, atol=1e-10)
    assert fit.r2 == pytest.approx(1.0, abs=1e-12)


def test_matches_closed_form_and_peer():
    rng = np.random.default_rng(3)
    X = rng.standard_normal((200, 3))
    z = X @ [1.0, -2.0, 0.5] + 0.1 * rng.standard_normal(200)
    fit = lesq(X, z, names=["a", "b", "c"])
    ref, *_ = np.linalg.lstsq(X, z, rcond=None)
    np.testing.assert_allclose(fit.theta, ref, rtol=1e-12)
    res = z - X @ ref
    s2 = res @ res / (200 - 3)
    np.testing.assert_allclose(fit.cov, s2 * np.linalg.inv(X.T @ X), rtol=1e-10)
    assert fit.fit_error == pytest.approx(s2, rel=1e-12)
    assert fit.r2 == pytest.approx(1 - res @ res / np.sum((z - z.mean()) ** 2), rel=1e-12)
    c = np.linalg.inv(X.T @ X)
    np.testing.assert_allclose(
        fit.correlation, c / np.sqrt(np.outer(np.diag(c), np.diag(c))), rtol=1e-10
    )


def test_r2_matches_scipy_linregress():
    rng = np.random.default_rng(4)
    x = rng.uniform(0, 1, 100)
    z = 1 + 2 * x + 0.3 * rng.standard_normal(100)
    fit = lesq(np.column_stack([np.ones_like(x), x]), z)
    ref = linregress(x, z)
    assert fit.r2 == pytest.approx(ref.rvalue**2, rel=1e-10)
    assert fit.std_err[1] == pytest.approx(ref.stderr, rel=1e-10)
    assert fit.std_err[0] == pytest.approx(ref.intercept_stderr, rel=1e-10)


def test_coloured_correction_equals_direct_double_sum():
    rng = np.random.default_rng(5)
    n = 300
    X = np.column_stack([np.ones(n), np.sin(np.arange(n) / 7.0), rng.standard_normal(n)])
    z = X @ [0.2, 1.0, -1.0] + lfilter([1.0], [1.0, -0.7], rng.standard_normal(n))
    inv = np.linalg.inv(X.T @ X)
    P = np.eye(n) - X @ inv @ X.T
    for max_lag in (None, 12):
        fit = lesq(X, z, max_lag=max_lag)
        v = fit.residuals
        r = np.array([v[: n - k] @ v[k:] / n for k in range(n)])
        if max_lag is not None:
            # undo the projection bias: E[r_hat(k)] = sum_m tr(S_k P B_m P)/n r(m), dense
            L = max_lag + 1
            A = np.zeros((L, L))
            for m in range(L):
                e = np.zeros(n)
                e[m] = 1.0
                Pm = P @ toeplitz(e) @ P
                A[:, m] = [np.trace(Pm, offset=k) / n for k in range(L)]
            r = np.concatenate([np.linalg.solve(A, r[:L]), np.zeros(n - L)])
        direct = inv @ X.T @ toeplitz(r) @ X @ inv  # Morelli & Klein 1997 eq. (13)
        np.testing.assert_allclose(fit.cov_corrected, direct, rtol=1e-9)


def test_batched_responses_match_loop():
    rng = np.random.default_rng(6)
    X = rng.standard_normal((80, 2))
    Z = rng.standard_normal((80, 3))
    fit = lesq(X, Z)
    for k in range(3):
        one = lesq(X, Z[:, k])
        np.testing.assert_allclose(fit.theta[:, k], one.theta, rtol=1e-12)
        np.testing.assert_allclose(fit.std_err[:, k], one.std_err, rtol=1e-12)
        np.testing.assert_allclose(fit.std_err_corrected[:, k], one.std_err_corrected, rtol=1e-9)
        assert fit.r2[k] == pytest.approx(one.r2, rel=1e-12)


def test_inputs_not_mutated():
    rng = np.random.default_rng(7)
    X = rng.standard_normal((50, 2))
    z = rng.standard_normal(50)
    X0, z0 = X.copy(), z.copy()
    lesq(X, z)
    np.testing.assert_array_equal(X, X0)
    np.testing.assert_array_equal(z, z0)


def test_errors():
    X = np.ones((3, 3))
    with pytest.raises(IdentificationError, match="more samples"):
        lesq(X, np.ones(3))
    t = np.linspace(0, 1, 20)
    with pytest.raises(IdentificationError, match="rank deficient"):
        lesq(np.column_stack([t, 2 * t]), t)
    with pytest.raises(IdentificationError, match="identically zero"):
        lesq(np.column_stack([t, 0 * t]), t)
    with pytest.raises(IdentificationError, match="finite"):
        lesq(np.column_stack([t, np.full(20, np.nan)]), t)
    with pytest.raises(IdentificationError, match="names"):
        lesq(t[:, None], t, names=["a", "b"])
    with pytest.raises(IdentificationError):
        lesq(t[:, None], t, max_lag="bogus")
    with pytest.raises(TypeError):
        lesq(t[:, None], t, weights=1.0)


def test_collinear_regressors_warn_with_figures():
    rng = np.random.default_rng(8)
    a = rng.standard_normal(100)
    b = a + 1e-5 * rng.standard_normal(100)
    pattern = r"condition number 2\.\d+e\+05 .*\(a, b\): -1\.0"
    with pytest.warns(IllConditionedWarning, match=pattern):
        lesq(np.column_stack([a, b]), a + b, names=["a", "b"])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        lesq(np.column_stack([a, rng.standard_normal(100)]), a)


def test_table_lists_every_parameter():
    rng = np.random.default_rng(9)
    X = np.column_stack([np.ones(60), rng.standard_normal(60)])
    fit = lesq(X, X @ [1.0, 2.0] + 0.1 * rng.standard_normal(60), names=["bias", "CL_a"])
    text = format_table(fit, title="lift", included=[True, True])
    assert text.splitlines()[0] == "lift"
    row = next(line for line in text.splitlines() if line.startswith("CL_a"))
    est, se, pct = (float(s) for s in row.split()[1:4])
    assert est == pytest.approx(fit.theta[1], rel=1e-4)
    assert se == pytest.approx(fit.std_err_corrected[1], rel=1e-3)
    assert pct == pytest.approx(100 * se / abs(est), abs=0.01)
    assert fit.table() == format_table(fit)


def _binomial_band(p, n, z=3.29):
    s = np.sqrt(p * (1 - p) / n)
    return p - z * s, p + z * s


@pytest.mark.parametrize("phi", [0.0, 0.8])
def test_monte_carlo_bounds(sp_record, phi):
    """1000 seeded replicates, white (phi = 0) and AR(1)-coloured (phi = 0.8) noise."""
    X, th = _short_period_regression(sp_record)
    n, k = X.shape[0], 1000
    rng = np.random.default_rng(2024)
    noise = lfilter([1.0], [1.0, -phi], 0.5 * rng.standard_normal((n, k)), axis=0)
    fit = lesq(X, (X @ th)[:, None] + noise)
    spread = fit.theta.std(axis=1, ddof=1)
    bound = fit.std_err if phi == 0.0 else fit.std_err_corrected
    ratio = spread / bound.mean(axis=1)
    assert np.all(np.abs(ratio - 1.0) < 0.10), ratio
    inside = np.abs(fit.theta - th[:, None]) <= 1.959964 * bound
    lo, hi = _binomial_band(0.95, k)
    cover = inside.mean(axis=1)
    assert np.all((cover > lo) & (cover < hi)), cover
    if phi > 0:
        # the white-residual bound is far too optimistic for coloured residuals
        assert np.all(spread / fit.std_err.mean(axis=1) > 1.5)


@pytest.mark.parametrize(("n", "lags"), [(40, 31), (200, 25)])
def test_projection_bias_matrix_equals_dense_traces(n, lags):
    from ornithopter.sysid._colour import projection_bias_matrix

    rng = np.random.default_rng(n)
    X = np.column_stack([np.ones(n), np.sin(np.arange(n) / 3.0), rng.standard_normal(n)])
    P = np.eye(n) - X @ np.linalg.pinv(X)
    dense = np.zeros((lags, lags))
    for m in range(lags):
        e = np.zeros(n)
        e[m] = 1.0
        Pm = P @ toeplitz(e) @ P
        dense[:, m] = [np.trace(Pm, offset=k) / n for k in range(lags)]
    np.testing.assert_allclose(projection_bias_matrix(X, lags), dense, atol=1e-14)


def test_fit_statistics_closed_forms():
    from ornithopter.sysid import fit_statistics

    z = np.array([1.0, 2.0, 3.0, 4.0])
    y = np.array([1.0, 2.0, 3.0, 5.0])
    st = fit_statistics(z, y)
    assert st.r2[0] == pytest.approx(1 - 1 / 5)  # SSE 1, SST 5
    assert st.rms[0] == pytest.approx(0.5)
    assert st.theil[0] == pytest.approx(0.5 / (np.sqrt(30 / 4) + np.sqrt(39 / 4)))
    perfect = fit_statistics(np.c_[z, -z], np.c_[z, -z])
    np.testing.assert_array_equal(perfect.theil, [0.0, 0.0])
    assert fit_statistics(z, -z).theil[0] == pytest.approx(1.0)  # opposite sign: U = 1


def test_residual_diagnostics_white_and_ar1():
    from ornithopter.sysid import residual_diagnostics

    rng = np.random.default_rng(21)
    white = rng.standard_normal(4000)
    d = residual_diagnostics(white, max_lag=100)
    assert d.band == pytest.approx(1.959964 / np.sqrt(4000))
    assert d.fraction_outside < 0.12
    ar = lfilter([1.0], [1.0, -0.6], rng.standard_normal(4000))
    d2 = residual_diagnostics(ar, max_lag=10)
    assert d2.rho[1] == pytest.approx(0.6, abs=0.05)  # AR(1): rho(k) = phi^k
    assert d2.rho[2] == pytest.approx(0.36, abs=0.06)
    assert d2.fraction_outside > 0.5
