"""Averaged model against Floquet analysis (issue 6 item 7: the averaged lateral pair).

Oracles: Kapitza's inverted pendulum on a vibrating pivot (Landau & Lifshitz, *Mechanics*,
§30) — averaging says unstable, the periodic system is stable when a²ω² > 2 g l, and the
second-order (Kapitza) effective stiffness g/l − a²ω²/(2 l²) predicts the exponents;
Liouville's formula for their sum; a commuting periodic family whose monodromy is exactly
exp(Ā T); on the flight model, the averaged model equals the harmonic balance's zeroth
block, and the harmonic hierarchy converges to the monodromy's exponents.
"""

import numpy as np
import pytest

from ornithopter.control.averaging import averaging_check
from ornithopter.errors import ModelError
from ornithopter.linear import LTPModel


def _kapitza(a: float, omega: float = 20.0, g: float = 1.0, c: float = 0.2) -> LTPModel:
    """θ'' + c θ' − g θ + a ω² cos(ω t) θ = 0 (l = 1): the inverted pendulum."""
    return LTPModel.from_functions(
        lambda t: np.array([[0.0, 1.0], [g - a * omega**2 * np.cos(omega * t), -c]]),
        lambda t: np.array([[0.0], [1.0]]),
        2 * np.pi / omega, 64)


@pytest.mark.parametrize("a, stable", [(0.15, True), (0.03, False)])
def test_kapitza_pendulum(a, stable):
    g, c, omega = 1.0, 0.2, 20.0
    chk = averaging_check(_kapitza(a), harmonics=(0, 6), homotopy=(0.0, 1.0), n_steps=800)
    assert chk.averaged_unstable                       # upright without vibration: unstable
    assert chk.homotopy[0, 1] == pytest.approx(
        np.exp(np.max(chk.averaged_eigenvalues.real) * chk.period), rel=1e-6)
    assert (chk.homotopy[-1, 1] < 1.0) == stable == (a**2 * omega**2 > 2 * g)
    # Liouville: the exponents sum to tr Ā = −c
    assert np.sum(chk.floquet_exponents).real == pytest.approx(-c, abs=1e-6)
    k_eff = g - a**2 * omega**2 / 2                  # Kapitza's effective stiffness
    lam = np.linalg.eigvals(np.array([[0.0, 1.0], [k_eff, -c]]))
    ex = chk.floquet_exponents
    if stable:
        assert np.allclose(ex.real, -c / 2, atol=1e-6)
        assert abs(np.abs(ex.imag).max() - np.abs(lam.imag).max()) < 0.05 * np.abs(lam).max()
    else:
        assert ex.real.max() == pytest.approx(lam.real.max(), rel=0.05)
    # the harmonic balance with 6 harmonics recovers the exponents
    np.testing.assert_allclose(chk.harmonic_exponents[6], ex, atol=1e-3 * np.abs(ex).max())
    assert chk.zeroth_block_error < 1e-12


def test_commuting_periodic_part_averages_exactly():
    rng = np.random.default_rng(2)
    A0 = rng.normal(size=(3, 3))
    omega = 7.0
    ltp = LTPModel.from_functions(lambda t: (1.0 + 0.8 * np.cos(omega * t)) * A0,
                                  lambda t: np.zeros((3, 1)), 2 * np.pi / omega, 32)
    chk = averaging_check(ltp, harmonics=(0,), homotopy=(0.0, 0.5, 1.0))
    np.testing.assert_allclose(chk.floquet_exponents, chk.averaged_eigenvalues, atol=1e-7)
    np.testing.assert_allclose(chk.homotopy[:, 1], chk.homotopy[0, 1], rtol=1e-7)


@pytest.fixture(scope="module")
def lateral():
    import ornithopter as orn
    from ornithopter.control.design import LATERAL_STATES, reduced_plant
    from ornithopter.linear.linearization import linearize
    from ornithopter.linear.periodic_trim import trim

    model = orn.FlightModel()
    tr = trim(model, n_steps=100)
    ltp = linearize(model, tr)
    return reduced_plant(ltp, states=(*LATERAL_STATES, "att_z"), inputs=("rudder",))


def _set_distance(a, b, omega):
    """Largest distance from an exponent of ``a`` to the nearest of ``b``, imaginary parts
    compared modulo ω (exponents are defined modulo iω)."""
    return max(min(abs(complex(z.real - y.real,
                               (z.imag - y.imag + omega / 2) % omega - omega / 2))
                   for y in b) for z in a)


def test_flight_lateral_averaging_against_floquet(lateral):
    chk = averaging_check(lateral, harmonics=(0, 1, 2, 16, 32),
                          row_groups={"moments (p, r)": ("p", "r")})
    # the averaging code and the harmonic code agree on the zeroth block
    w = 2 * np.pi / chk.period
    assert chk.zeroth_block_error < 1e-10
    assert _set_distance(chk.harmonic_exponents[0], chk.averaged_eigenvalues, w) < 1e-8 * (
        np.abs(chk.averaged_eigenvalues).max())
    # the harmonic hierarchy converges to the monodromy's exponents: the exponents are real
    # properties of the LTP model, the averaged ones only its N = 0 truncation
    ex = chk.floquet_exponents
    slow = ex[np.abs(ex) < w / 3]       # the flight modes (not the servo's fast pair)
    err = {N: _set_distance(slow, chk.harmonic_exponents[N], w) for N in (0, 1, 2, 16, 32)}
    tol = 0.01 * max(np.abs(slow).max(), 1.0)   # [1/s]
    assert err[32] < tol
    assert err[32] < err[0] or err[0] < tol
    # homotopy endpoints: exp(max Re eig(Ā) T) and the LTP model's spectral radius
    assert chk.homotopy[0, 1] == pytest.approx(
        np.exp(np.max(chk.averaged_eigenvalues.real) * chk.period), rel=1e-5)
    assert chk.homotopy[-1, 1] == pytest.approx(np.abs(chk.multipliers).max(), rel=1e-6)
    print(f"averaged {np.round(chk.averaged_eigenvalues, 3)}\nfloquet {np.round(ex, 3)}\n"
          f"homotopy {np.round(chk.homotopy, 3)}\nfrozen {chk.frozen_rows}\n"
          f"epsilon {chk.oscillation:.2f}\nharmonic errors {err}")


def test_validation():
    with pytest.raises(ModelError):
        averaging_check("A")
    with pytest.raises(ModelError):
        averaging_check(_kapitza(0.1), harmonics=(-1,))
    with pytest.raises(ModelError):
        averaging_check(_kapitza(0.1), row_groups={"x": ("nope",)})
