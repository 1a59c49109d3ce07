"""The frozen data classes: the stroke waveform and read-only storage."""

from __future__ import annotations

import numpy as np
import pytest

from ornithopter.vehicle import Stroke


def test_stroke_derivatives_by_finite_differences():
    s = Stroke(frequency=4.0, amplitude=0.5, mean=0.2, harmonics=((0.05, -0.02), (0.0, 0.01)))
    phase = np.linspace(0.0, 1.0, 41)
    ang, rate, acc = s.derivatives(phase)
    np.testing.assert_allclose(ang, s.angle(phase), atol=1e-15)
    h = 1e-5  # in time [s]; phase = f t
    f = s.frequency
    ap, am = s.angle(phase + f * h), s.angle(phase - f * h)
    np.testing.assert_allclose(rate, (ap - am) / (2 * h), rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(acc, (ap - 2 * ang + am) / h**2, rtol=1e-4, atol=1e-3)


def test_pure_stroke_top_at_phase_zero():
    s = Stroke(frequency=5.0, amplitude=0.4, mean=0.1)
    phase = np.linspace(0, 1, 1001)
    ang = s.angle(phase)
    assert np.argmax(ang) in (0, 1000) and ang.max() == pytest.approx(0.5)
    assert ang.min() == pytest.approx(-0.3)
    assert ang.mean() == pytest.approx(0.1, abs=1e-3)
    # downstroke after the top: the wing angle rate is negative for phase in (0, 0.5)
    _, rate, _ = s.derivatives(np.array([0.1, 0.25, 0.4]))
    assert np.all(rate < 0)
    assert rate[1] == pytest.approx(-0.4 * 2 * np.pi * 5.0)
