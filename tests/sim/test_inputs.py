"""Designed inputs: doublet, 3-2-1-1, orthogonal phase-optimised multisines."""

from __future__ import annotations

import numpy as np
import pytest

from ornithopter.errors import ModelError
from ornithopter.sim.inputs import (
    Doublet,
    Input3211,
    design_multisines,
    doublet,
    input_3211,
    relative_peak_factor,
    schroeder_phases,
)


def test_doublet_and_3211_shapes():
    t = np.arange(0, 5, 0.001)
    u = doublet(t, amplitude=0.2, width=0.5, start=1.0)
    assert np.all(u[(t >= 1.0) & (t < 1.5)] == 0.2)
    assert np.all(u[(t >= 1.5) & (t < 2.0)] == -0.2)
    assert np.all(u[(t < 1.0) | (t >= 2.0)] == 0.0)
    np.testing.assert_array_equal(Doublet(0.2, 0.5, 1.0)(t), u)
    v = input_3211(t, amplitude=1.0, unit=0.3, start=0.5)
    # pulse lengths 3, 2, 1, 1 units with signs + - + -
    edges = np.flatnonzero(np.diff(v) != 0)
    lengths = np.diff(t[edges + 1])
    np.testing.assert_allclose(lengths, [0.9, 0.6, 0.3, 0.3], atol=2e-3)
    assert list(np.sign(v[edges[:-1] + 1])) == [1, -1, 1, -1]
    np.testing.assert_array_equal(Input3211(1.0, 0.3, 0.5)([0.6, 1.5, 2.1, 2.4, 2.7]),
                                  [1.0, -1.0, 1.0, -1.0, 0.0])
    assert abs(np.sum(v) * 0.001 - 0.3) < 3e-3  # +3 -2 +1 -1 = +1 unit of area
    with pytest.raises(ModelError):
        Doublet(1.0, -1.0)


def test_relative_peak_factor_closed_forms():
    t = np.arange(4000) / 4000
    assert relative_peak_factor(np.sin(2 * np.pi * 3 * t)) == pytest.approx(1.0, abs=1e-6)
    assert relative_peak_factor(np.sign(np.sin(2 * np.pi * t + 0.1))) == pytest.approx(
        1 / np.sqrt(2), rel=1e-9
    )


def test_schroeder_phases_formula():
    # uniform power: phi_k = -pi k (k - 1) / M (Schroeder 1970)
    m = 7
    phi = schroeder_phases(np.ones(m))
    k = np.arange(1, m + 1)
    np.testing.assert_allclose(np.exp(1j * phi), np.exp(-1j * np.pi * k * (k - 1) / m),
                               atol=1e-12)


@pytest.fixture(scope="module")
def design():
    return design_multisines(3, 10.0, f_min=0.1, f_max=2.5, amplitude=[0.1, 0.2, 0.05],
                             flap_frequency=1.2, guard=0.15)


def test_multisines_orthogonal_interleaved_and_in_band(design):
    T = design.duration
    t = np.arange(2000) * (T / 2000)  # a uniform grid spanning exactly one period
    u = design(t)
    gram = u.T @ u
    off = gram - np.diag(np.diag(gram))
    assert np.max(np.abs(off)) < 1e-10 * np.max(np.diag(gram))
    sets = [set(s.harmonics.tolist()) for s in design.inputs]
    assert all(not (a & b) for i, a in enumerate(sets) for b in sets[i + 1 :])
    allh = sorted(set().union(*sets))
    for i, s in enumerate(design.inputs):
        assert s.harmonics.tolist() == allh[i::3]  # interleaved
        assert np.all((s.frequencies >= 0.1) & (s.frequencies <= 2.5))
        np.testing.assert_allclose(s.frequencies * T, s.harmonics, atol=1e-12)


def test_flapping_harmonics_excluded(design):
    T = design.duration
    n = 4000
    t = np.arange(n) * (T / n)
    u = design(t)
    spec = np.abs(np.fft.rfft(u, axis=0)) / n
    f = np.fft.rfftfreq(n, T / n)
    for m in (1, 2):
        band = np.abs(f - m * 1.2) <= 0.15
        assert np.all(spec[band] < 1e-12)
    assert design.excluded[:2] == ((1.2 - 0.15, 1.2 + 0.15), (2.4 - 0.15, 2.4 + 0.15))
    # and every harmonic that is not excluded carries power in exactly one input
    power = spec[(f >= 0.1) & (f <= 2.5) & ~(np.abs(f - 1.2) <= 0.15)
                 & ~(np.abs(f - 2.4) <= 0.15)]
    assert np.all(np.sum(power > 1e-6, axis=1) == 1)


def test_peak_factor_below_schroeder_and_amplitude(design):
    T = design.duration
    t = np.linspace(0, T, 20001)[:-1]
    for i, s in enumerate(design.inputs):
        u = s(t)
        rpf = relative_peak_factor(u)
        assert rpf == pytest.approx(design.rpf[i], abs=0.01)
        assert rpf < design.schroeder_rpf[i] - 0.05
        assert rpf < 1.25
        assert np.max(np.abs(u)) == pytest.approx([0.1, 0.2, 0.05][i], rel=2e-3)
        assert abs(s(0.0)) < 1e-9 * np.max(np.abs(u))  # starts at zero
        assert s(0.3) == pytest.approx(s(0.3 + T), abs=1e-12)  # periodic in T


def test_multisine_errors():
    with pytest.raises(ModelError, match="admissible"):
        design_multisines(4, 2.0, f_min=0.5, f_max=2.0)
    with pytest.raises(ModelError):
        design_multisines(1, 10.0, f_min=2.0, f_max=1.0)
    with pytest.raises(TypeError):
        design_multisines(1, 10.0, f_min=0.1, f_max=1.0, seed=0)
