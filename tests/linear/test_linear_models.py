"""LTPModel sampling, interpolation, averaging; LinearModel and its modes."""

import numpy as np
import pytest
from _linear_cases import random_ltp

import control
from ornithopter.errors import ModelError
from ornithopter.linear import LinearModel, LTPModel


def _ltp(n_t=32, **kw):
    case = random_ltp()
    return case, LTPModel.from_functions(case["A"], case["B"], case["T"], n_t, **kw)


def test_fourier_interpolation_exact_for_band_limited():
    case, ltp = _ltp(16)  # 2 harmonics, 16 samples: the trigonometric interpolant is exact
    t = np.linspace(0, 2 * case["T"], 37)
    np.testing.assert_allclose(ltp.A_at(t), np.stack([case["A"](x) for x in t]), atol=1e-12)
    np.testing.assert_allclose(ltp.B_at(0.123), case["B"](0.123), atol=1e-12)
    # the grid is hit exactly and periodicity holds
    np.testing.assert_allclose(ltp.A_at(ltp.times), ltp.A, atol=1e-12)


def test_even_and_odd_grids_and_nyquist():
    T = 1.0
    for n_t in (8, 9):
        A = lambda t: np.array([[np.cos(2 * np.pi * 3 * t)]])  # noqa: E731
        ltp = LTPModel.from_functions(A, lambda t: np.zeros((1, 1)), T, n_t)
        t = np.linspace(0, 1, 11)
        np.testing.assert_allclose(ltp.A_at(t)[:, 0, 0], np.cos(2 * np.pi * 3 * t), atol=1e-12)


def test_cubic_interpolation_converges_fourth_order():
    case = random_ltp()
    t = np.linspace(0.01, case["T"] - 0.01, 53)
    exact = np.stack([case["A"](x) for x in t])
    errs = []
    for n_t in (40, 80):
        ltp = LTPModel.from_functions(case["A"], case["B"], case["T"], n_t, interpolation="cubic")
        errs.append(np.max(np.abs(ltp.A_at(t) - exact)))
    assert 3.5 < np.log2(errs[0] / errs[1]) < 4.5


def test_fourier_coefficients_are_the_analytic_ones():
    case, ltp = _ltp(32)
    X = ltp.fourier_coefficients("A", 3)  # index 3 + k holds X_k
    np.testing.assert_allclose(X[3], case["A0"], atol=1e-12)
    # A1 cos + S1 sin = Re: X_{+1} = (A1 - i S1) / 2
    np.testing.assert_allclose(X[4], (case["Ac"][0] - 1j * case["As"][0]) / 2, atol=1e-12)
    np.testing.assert_allclose(X[2], np.conj(X[4]), atol=1e-12)
    np.testing.assert_allclose(X[6], 0.0, atol=1e-12)


def test_averaged_is_the_period_mean():
    case, ltp = _ltp(32, state_names=("u", "w", "q", "theta"), input_names=("thr", "elev"))
    lti = ltp.averaged()
    np.testing.assert_allclose(lti.A, case["A0"], atol=1e-12)
    np.testing.assert_allclose(lti.B, case["B0"], atol=1e-12)
    assert lti.state_names == ("u", "w", "q", "theta")
    sys = lti.to_statespace()
    assert isinstance(sys, control.StateSpace)
    assert list(sys.state_labels) == ["u", "w", "q", "theta"]
    assert list(sys.input_labels) == ["thr", "elev"]
    np.testing.assert_allclose(np.sort_complex(sys.poles()), np.sort_complex(lti.eigenvalues))
    # the cubic interpolant has the same period mean (the sample mean)
    ltp_c = LTPModel.from_functions(case["A"], case["B"], case["T"], 32, interpolation="cubic")
    ts = np.linspace(0, case["T"], 4001)
    num = np.trapezoid(ltp_c.A_at(ts), ts, axis=0) / case["T"]
    np.testing.assert_allclose(ltp_c.averaged().A, num, atol=1e-6)


def test_immutable_and_validated():
    _, ltp = _ltp(16)
    with pytest.raises(ValueError):
        ltp.A[0, 0, 0] = 1.0
    with pytest.raises(AttributeError):
        ltp.period = 2.0
    with pytest.raises(ModelError):
        LTPModel(np.zeros((4, 2, 3)), np.zeros((4, 2, 1)), 1.0)
    with pytest.raises(ModelError):
        LTPModel(np.zeros((4, 2, 2)), np.zeros((4, 2, 1)), -1.0)
    with pytest.raises(ModelError):
        LTPModel(np.zeros((4, 2, 2)), np.zeros((4, 2, 1)), 1.0, state_names=("a",))
    with pytest.raises(ModelError):
        LTPModel(np.zeros((4, 2, 2)), np.zeros((4, 2, 1)), 1.0, interpolation="linear")
    with pytest.raises(TypeError):
        LTPModel(np.zeros((4, 2, 2)), np.zeros((4, 2, 1)), 1.0, bogus=1)
    with pytest.raises(ModelError):
        LinearModel(np.full((2, 2), np.nan), np.zeros((2, 1)))


def _with_modes(blocks, names):
    """A = V diag-block(J) V^-1 with modes placed on chosen states (V near identity)."""
    n = len(names)
    J = np.zeros((n, n))
    for idx, lam in blocks:
        if isinstance(lam, complex):
            i, j = idx
            J[i, i] = J[j, j] = lam.real
            J[i, j], J[j, i] = lam.imag, -lam.imag
        else:
            J[idx, idx] = lam
    rng = np.random.default_rng(3)
    V = np.eye(n) + 0.05 * rng.normal(size=(n, n))
    return LinearModel(V @ J @ np.linalg.inv(V), np.zeros((n, 1)), state_names=names)


def test_modes_named_with_frequency_and_damping():
    names = ("u", "theta", "w", "q", "v", "r", "p", "phi", "x", "psi")
    sp = complex(-3.0, 6.0)
    ph = complex(-0.02, 0.3)
    dr = complex(-0.4, 2.5)
    lti = _with_modes(
        [((2, 3), sp), ((0, 1), ph), ((4, 5), dr), (6, -8.0), (7, -0.05), (8, 0.0), (9, 0.0)],
        names,
    )
    modes = {m.name: m for m in lti.modes()}
    assert {"short-period-like", "phugoid-like", "Dutch-roll-like", "roll", "spiral"} <= set(modes)
    m = modes["short-period-like"]
    assert m.frequency == pytest.approx(abs(sp), rel=1e-9)
    assert m.damping == pytest.approx(-sp.real / abs(sp), rel=1e-9)
    assert m.period == pytest.approx(2 * np.pi / sp.imag, rel=1e-9)
    assert set(m.dominant_states[:2]) == {"w", "q"}
    assert modes["phugoid-like"].damping == pytest.approx(0.02 / abs(ph), rel=1e-9)
    assert modes["roll"].time_constant == pytest.approx(1 / 8.0, rel=1e-9)
    assert modes["spiral"].time_to_half == pytest.approx(np.log(2) / 0.05, rel=1e-9)
    assert modes["Dutch-roll-like"].dominant_states[0] in ("v", "r")
    assert sum(m.name == "neutral" for m in lti.modes()) == 2


def test_unstable_mode_time_to_double_and_unnamed_states():
    lti = LinearModel(np.array([[0.5, 0.0], [0.0, -1.0]]), np.zeros((2, 1)))
    ms = lti.modes()
    assert {m.name for m in ms} == {"mode"}
    up = next(m for m in ms if m.eigenvalue.real > 0)
    assert up.time_to_double == pytest.approx(np.log(2) / 0.5) and up.time_to_half is None
    assert up.damping == pytest.approx(-1.0)


def test_phase_and_time_forms_have_the_same_monodromy():
    from ornithopter.linear import floquet

    case, ltp = _ltp(16)
    ph = ltp.in_phase()
    assert ph.independent_variable == "phase" and ph.period == 1.0
    np.testing.assert_allclose(ph.A, ltp.A * case["T"])
    M_t = floquet(ltp, n_steps=100).monodromy
    M_p = floquet(ph, n_steps=100).monodromy
    np.testing.assert_allclose(M_p, M_t, rtol=1e-12, atol=1e-12)
    back = ph.in_time(case["T"])
    np.testing.assert_allclose(back.A, ltp.A, rtol=1e-14)
    with pytest.raises(ModelError):
        ltp.in_time(2 * case["T"])
