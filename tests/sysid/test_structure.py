"""Stepwise regression, PSE, candidate generation and multivariate orthogonal functions."""

from __future__ import annotations

from math import comb

import numpy as np
import pytest

from ornithopter.errors import IdentificationError
from ornithopter.sysid import (
    Candidates,
    harmonic_candidates,
    orthogonal_functions,
    polynomial_candidates,
    stepwise,
)

TRUE_TERMS = {"alpha": 2.0, "q": -3.0, "alpha^2": 1.5, "alpha*q": 0.8}


def _synthetic(seed=11, n=600, noise=0.05):
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 12, n)
    variables = {
        "alpha": 0.3 * np.sin(1.3 * t) + 0.1 * rng.standard_normal(n),
        "q": 0.5 * np.cos(0.7 * t + 0.4) + 0.1 * rng.standard_normal(n),
        "de": 0.2 * np.sign(np.sin(0.9 * t)) + 0.05 * rng.standard_normal(n),
    }
    cand = polynomial_candidates(variables, 3)
    z = 0.1 + sum(c * cand.matrix[:, cand.names.index(k)] for k, c in TRUE_TERMS.items())
    return cand, z + noise * rng.standard_normal(n), variables


def test_polynomial_candidates_count_names_values():
    cand, _, v = _synthetic()
    assert len(cand.names) == comb(3 + 3, 3) - 1  # all monomials of degree 1..3 in 3 vars
    np.testing.assert_array_equal(cand.matrix[:, cand.names.index("alpha*q")], v["alpha"] * v["q"])
    np.testing.assert_array_equal(cand.matrix[:, cand.names.index("q^2*de")],
                                  v["q"] ** 2 * v["de"])
    only = polynomial_candidates(v, 2, cross=False)
    assert only.names == ("alpha", "q", "de", "alpha^2", "q^2", "de^2")


def test_harmonic_candidates_are_orthogonal_over_whole_strokes():
    s = (np.arange(400) / 100.0) % 1.0  # four strokes, 100 samples each
    h = harmonic_candidates(s, 3)
    assert h.names[:2] == ("sin(1*2pi*s)", "cos(1*2pi*s)")
    gram = h.matrix.T @ h.matrix
    np.testing.assert_allclose(gram, 200.0 * np.eye(6), atol=1e-9)


def test_stepwise_picks_true_structure_and_pse_definition():
    cand, z, _ = _synthetic()
    res = stepwise(cand, z)
    assert set(res.selected) == set(TRUE_TERMS)
    n = z.size
    s2max = np.sum((z - z.mean()) ** 2) / n
    mse = np.sum(res.fit.residuals**2) / n
    assert res.sigma2_max == pytest.approx(s2max, rel=1e-12)
    assert res.pse == pytest.approx(mse + s2max * (len(TRUE_TERMS) + 1) / n, rel=1e-10)
    for name, value in TRUE_TERMS.items():
        i = res.fit.names.index(name)
        assert abs(res.fit.theta[i] - value) < 4 * res.fit.std_err_corrected[i]
    assert res.fit.names[0] == "bias"
    assert [h.action for h in res.history][:2] == ["start", "enter"]
    table = res.table()
    assert "alpha*q" in table
    assert len(res.excluded) == len(cand.names) - len(TRUE_TERMS)
    assert all(f < 4.0 for f in res.f_to_enter)  # nothing left out would pass F-to-enter
    row = next(line for line in table.splitlines() if line.startswith("de^3 "))
    assert row.split()[-1] == "no"


def test_orthogonal_functions_agree_with_stepwise():
    cand, z, _ = _synthetic()
    mof = orthogonal_functions(cand, z)
    sw = stepwise(cand, z)
    assert set(mof.selected) == set(sw.selected)
    # back-transformed orthogonal-function parameters equal ordinary least squares
    np.testing.assert_allclose(mof.theta, mof.fit.theta, rtol=1e-9, atol=1e-12)
    for name in sw.selected:
        np.testing.assert_allclose(
            mof.theta[mof.fit.names.index(name)], sw.fit.theta[sw.fit.names.index(name)],
            rtol=1e-9,
        )
    assert np.argmin(mof.pse) == len(mof.selected)


def test_orthogonal_back_transformation_noise_free():
    cand, _, _ = _synthetic()
    z = 0.1 + sum(c * cand.matrix[:, cand.names.index(k)] for k, c in TRUE_TERMS.items())
    mof = orthogonal_functions(cand, z, max_terms=4)
    assert set(mof.selected) == set(TRUE_TERMS)
    for name, value in TRUE_TERMS.items():
        assert mof.theta[mof.fit.names.index(name)] == pytest.approx(value, rel=1e-8)


def test_stepwise_on_stroke_harmonics():
    rng = np.random.default_rng(12)
    n = 800
    s = (np.arange(n) / 80.0) % 1.0
    cand = harmonic_candidates(s, 4)
    z = 0.5 * np.sin(2 * np.pi * s) + 0.2 * np.cos(4 * np.pi * s) + 0.05 * rng.standard_normal(n)
    res = stepwise(cand, z)
    assert set(res.selected) == {"sin(1*2pi*s)", "cos(2*2pi*s)"}


def test_stepwise_plain_array_and_errors():
    cand, z, _ = _synthetic()
    res = stepwise(cand.matrix, z, names=cand.names)
    assert set(res.selected) == set(TRUE_TERMS)
    with pytest.raises(IdentificationError):
        stepwise(cand, z, f_in=2.0, f_out=5.0)
    with pytest.raises(IdentificationError):
        stepwise(cand, z[:-1])
    with pytest.raises(IdentificationError):
        Candidates(np.ones((5, 2)), ("a",))
    with pytest.raises(IdentificationError):
        polynomial_candidates({"a": np.ones(3)}, 0)
    with pytest.raises(TypeError):
        stepwise(cand, z, f_enter=4.0)
