"""Tail workflow: simulated wind tunnel and stepwise identification of the tail polynomial."""

from __future__ import annotations

import numpy as np
import pytest

from ornithopter.errors import IdentificationError
from ornithopter.sysid import lesq
from ornithopter.sysid.workflows.tail import identify_tail
from ornithopter.sysid.workflows.wind_tunnel import wind_tunnel_sweep
from ornithopter.vehicle import load_vehicle

# the tail_poly surface of the default vehicle file, written out independently
POLY = {
    "CX": {"bias": -0.02, "alpha^2": -1.0},
    "CY": {"beta": -1.2},
    "CZ": {"alpha": -1.6},
    "Cm": {"alpha": -3.32},
    "Cn": {"beta": 0.3},
}


@pytest.fixture(scope="module")
def poly_sweep():
    return wind_tunnel_sweep(surface="tail_poly", seed=3)


def test_plate_truth_matches_closed_form_flat_plate():
    """beta = 0: C_N = C_Na sin a cos a + C_D90 sin a |sin a| along the plate normal (up),
    friction C_D0 along the stream, so C_Z = -C_N - C_D0 sin a and C_X = -C_D0 cos a."""
    a = np.linspace(-1.2, 1.2, 25)
    d = wind_tunnel_sweep(surface="tail", alpha=a, beta=[0.0], speed=[6.0], force_noise=0.0,
                          moment_noise=0.0)
    cna, cd90, cd0 = 1.5708, 1.17, 0.02  # the default vehicle file
    cn = cna * np.sin(a) * np.cos(a) + cd90 * np.sin(a) * np.abs(np.sin(a))
    np.testing.assert_allclose(d.coefficient("CZ"), -cn - cd0 * np.sin(a), atol=1e-12)
    np.testing.assert_allclose(d.coefficient("CX"), -cd0 * np.cos(a), atol=1e-12)
    np.testing.assert_allclose(d.coefficient("CY"), 0.0, atol=1e-12)


def test_poly_truth_and_balance_noise(poly_sweep):
    d = poly_sweep
    a, b = d.alpha, d.beta
    np.testing.assert_allclose(d.true_coefficients[:, 0], -0.02 - a**2, atol=1e-12)
    np.testing.assert_allclose(d.true_coefficients[:, 1], -1.2 * b, atol=1e-12)
    np.testing.assert_allclose(d.true_coefficients[:, 4], -3.32 * a, atol=1e-12)
    qs = 0.5 * d.rho * d.speed**2 * d.reference_area
    f_err = (d.coefficients[:, :3] - d.true_coefficients[:, :3]) * qs[:, None]
    m_err = (d.coefficients[:, 3:] - d.true_coefficients[:, 3:]) * (qs * d.reference_length)[
        :, None]
    # sample std of 3 N readings vs the set sigma (chi-square spread ~ 1/sqrt(2 * 1092))
    assert abs(f_err.std() / d.force_noise - 1) < 0.08
    assert abs(m_err.std() / d.moment_noise - 1) < 0.08


def test_poly_truth_recovered_within_three_sigma(poly_sweep):
    ident = identify_tail(poly_sweep)
    for out, truth in POLY.items():
        res = ident.result(out)
        names = res.fit.names
        for term in truth:
            assert term == "bias" or term in res.selected, (out, term, res.selected)
        for i, n in enumerate(names):
            err = res.fit.theta[i] - truth.get(n, 0.0)
            assert abs(err) < 3 * res.fit.std_err_corrected[i], (out, n, err)
    # Cl is zero in the truth: whatever terms enter, the model stays at the noise level
    cl = ident.predict("Cl", poly_sweep.alpha, poly_sweep.beta, poly_sweep.speed)
    assert np.max(np.abs(cl)) < 0.02
    coefs = ident.coefficients()
    assert coefs["Cm"]["alpha"] == pytest.approx(-3.32, rel=1e-3)
    assert "1" in coefs["CX"]
    assert "F to enter" in ident.table()


def test_plate_truth_estimates_match_projection_of_clean_loads():
    d = wind_tunnel_sweep(surface="tail", seed=5, alpha=np.linspace(-0.5, 0.5, 11),
                          beta=np.linspace(-0.25, 0.25, 5), speed=[4.0, 6.0, 8.0], repeats=2)
    ident = identify_tail(d, outputs=("CX", "CZ", "Cm"))
    for out in ("CX", "CZ", "Cm"):
        res = ident.result(out)
        X = np.column_stack([np.ones(d.n_points)] + [
            _term(n, d) for n in res.fit.names[1:]])
        proj = lesq(X, d.coefficient(out, true=True)).theta
        err = res.fit.theta - proj
        assert np.all(np.abs(err) < 3 * res.fit.std_err_corrected), (out, err)
    # the normal-force slope near alpha = 0 comes out close to -(C_Na + C_D0)
    cz = ident.result("CZ")
    assert cz.fit.theta[list(cz.fit.names).index("alpha")] == pytest.approx(
        -(np.pi / 2 + 0.02), rel=0.15)


def _term(name, d):
    env = {"alpha": d.alpha, "beta": d.beta, "V": d.speed}
    col = np.ones(d.n_points)
    for f in name.split("*"):
        base, _, p = f.partition("^")
        col = col * env[base] ** (int(p) if p else 1)
    return col


def test_bad_input():
    with pytest.raises(IdentificationError):
        wind_tunnel_sweep(surface="nope")
    with pytest.raises(IdentificationError):
        wind_tunnel_sweep(force_noise=-1.0)
    with pytest.raises(IdentificationError):
        wind_tunnel_sweep(alpha=[0.0], beta=[0.0, 0.1], speed=[5.0], grid=False)
    with pytest.raises(TypeError):
        wind_tunnel_sweep(load_vehicle(), sideslip=[0.0])
    with pytest.raises(IdentificationError):
        identify_tail(object())
    with pytest.raises(IdentificationError):
        identify_tail(wind_tunnel_sweep(alpha=[0.0, 0.1], beta=[0.0], speed=[5.0]),
                      outputs=("CD",))
