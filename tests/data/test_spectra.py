"""Spectra against closed forms: sinusoid amplitudes, white-noise PSD level, Parseval."""

import numpy as np
import pytest

from ornithopter.data.spectra import amplitude_spectrum, psd
from ornithopter.errors import LogError

FS = 100.0


@pytest.mark.parametrize("window", ["boxcar", "hann", "flattop"])
def test_amplitude_of_bin_centred_sinusoids(window):
    t = np.arange(2000) / FS  # 0.05 Hz bins
    x = 3.0 * np.cos(2 * np.pi * 5.0 * t + 0.4) + 1.2 * np.sin(2 * np.pi * 12.5 * t)
    s = amplitude_spectrum(x, FS, window=window, unit="m")
    k5, k12 = np.argmin(abs(s.frequency - 5.0)), np.argmin(abs(s.frequency - 12.5))
    assert s.amplitude[k5] == pytest.approx(3.0, rel=1e-9)
    assert s.amplitude[k12] == pytest.approx(1.2, rel=1e-9)
    if window == "boxcar":
        assert s.phase[k5] == pytest.approx(0.4, abs=1e-9)
        assert s.phase[k12] == pytest.approx(-np.pi / 2, abs=1e-9)
    assert s.unit == "m"


def test_flattop_amplitude_off_bin():
    t = np.arange(2000) / FS
    x = 2.0 * np.cos(2 * np.pi * 5.0237 * t)
    s = amplitude_spectrum(x, FS, window="flattop")
    assert s.amplitude.max() == pytest.approx(2.0, rel=2e-3)  # flat top scalloping < 0.02 dB


def test_white_noise_psd_level_and_parseval():
    rng = np.random.default_rng(4)
    sigma = 0.7
    x = sigma * rng.standard_normal((200_000, 2))
    p = psd(x, FS, segment=20.0, unit="rad/s")
    band = (p.frequency > 1) & (p.frequency < 49)
    level = 2 * sigma**2 / FS
    assert np.mean(p.density[band], axis=0) == pytest.approx([level, level], rel=0.02)
    df = p.frequency[1] - p.frequency[0]
    assert np.sum(p.density, axis=0) * df == pytest.approx(np.var(x, axis=0), rel=0.02)
    assert p.unit == "(rad/s)^2/Hz" and p.n_segments == 199
    assert p.enbw == pytest.approx(1.5 * df, rel=1e-3)  # Hann ENBW = 1.5 bins


def test_psd_of_sinusoid_integrates_to_its_power():
    t = np.arange(10_000) / FS
    x = 2.0 * np.sin(2 * np.pi * 7.0 * t)
    p = psd(x, FS)
    df = p.frequency[1] - p.frequency[0]
    assert np.sum(p.density) * df == pytest.approx(2.0, rel=1e-3)  # A^2/2


def test_spectra_validate():
    with pytest.raises(LogError):
        amplitude_spectrum(np.ones(100), FS, window="nope")
    with pytest.raises(LogError):
        psd(np.ones(100), FS, segment=10.0)
    with pytest.raises(TypeError):
        psd(np.ones(100), FS, nperseg=10)
