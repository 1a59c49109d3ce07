"""Stroke detection on synthetic flapping signals with known stroke times."""

import warnings

import numpy as np
import pytest

from ornithopter.data.strokes import (
    detect_strokes,
    flapping_frequency,
    strokes_from_signals,
    strokes_from_wing_angle,
)
from ornithopter.errors import LogError, LogWarning

FS = 200.0


def _wing(phase):
    # waveform with a second harmonic; its top is not at phase 0 of the cosine
    return 0.1 + 0.6 * np.cos(phase) + 0.1 * np.cos(2 * phase + 0.3)


def _true_tops(t_fine, phase_fine):
    w = _wing(phase_fine)
    k = np.nonzero((w[1:-1] > w[:-2]) & (w[1:-1] >= w[2:]))[0] + 1
    return t_fine[k]


def _match(edges, truth):
    return np.min(np.abs(edges[:, None] - truth[None, :]), axis=1)


def test_wing_angle_tops_subsample_accuracy_with_noise():
    rng = np.random.default_rng(0)
    f = 4.3
    t = np.arange(0, 20, 1 / FS)
    w = _wing(2 * np.pi * f * t) + 0.02 * rng.standard_normal(t.size)
    st = strokes_from_wing_angle(t, w)
    tf = np.arange(0, 20, 1e-5)
    truth = _true_tops(tf, 2 * np.pi * f * tf)
    err = _match(st.t_start, truth)
    assert st.n_strokes >= int(20 * f) - 2 and st.method == "wing_angle"
    assert np.max(err) < 0.7 / FS and np.sqrt(np.mean(err**2)) < 0.3 / FS  # sub-sample
    clean = strokes_from_wing_angle(t, _wing(2 * np.pi * f * t))
    assert np.max(_match(clean.t_start, truth)) < 0.1 / FS
    np.testing.assert_allclose(st.frequency, f, rtol=0.02)  # from two jittered edges
    assert np.mean(st.frequency) == pytest.approx(f, rel=1e-3)
    assert np.all(st.valid)
    # phase 0 = top: the wing angle interpolated at the edges is the maximum
    assert np.all(np.interp(st.t_start, t, w) > 0.6)


def test_noise_does_not_create_extra_strokes():
    rng = np.random.default_rng(1)
    t = np.arange(0, 10, 1 / FS)
    w = np.cos(2 * np.pi * 3.0 * t) + 0.15 * rng.standard_normal(t.size)
    st = strokes_from_wing_angle(t, w)
    assert st.n_strokes in (28, 29)  # tops at 1/3 .. 29/3 s (t = 0 is not a full excursion)
    assert abs(np.mean(np.diff(st.t_start)) - 1 / 3) < 1e-3
    assert np.all(np.abs(np.diff(st.t_start) - 1 / 3) < 0.06)


def test_fundamental_found_when_a_harmonic_is_stronger():
    rng = np.random.default_rng(2)
    t = np.arange(0, 20, 1 / FS)
    ph = 2 * np.pi * 4.3 * t
    acc = np.sin(ph + 0.5) + 4 * np.sin(2 * ph) + 2 * np.sin(3 * ph) + 0.3 * rng.standard_normal(
        t.size)
    ff = flapping_frequency(t, acc)
    assert ff.frequency == pytest.approx(4.3, rel=0.005)
    assert ff.harmonic_power[1] > ff.harmonic_power[0]  # the 2nd harmonic is stronger
    # and no sub-harmonic is invented for a pure line
    assert flapping_frequency(t, np.sin(ph)).frequency == pytest.approx(4.3, rel=0.005)


def test_spectral_strokes_follow_a_drifting_frequency():
    rng = np.random.default_rng(3)
    t = np.arange(0, 20, 1 / FS)
    f = 3.5 + 0.05 * t
    ph = 2 * np.pi * np.cumsum(f) / FS
    g = np.cos(ph) + 1.5 * np.cos(2 * ph + 1) + 0.2 * rng.standard_normal(t.size)
    st = strokes_from_signals(t, g, names=["gyro_y"])
    crests = np.interp(2 * np.pi * np.arange(1, int(ph[-1] / (2 * np.pi))), ph, t)
    assert np.max(_match(st.t_start, crests)) < 0.01  # 10 ms, 4 % of a stroke
    assert st.frequency[0] == pytest.approx(3.55, abs=0.06)
    assert st.frequency[-1] == pytest.approx(4.45, abs=0.06)
    assert st.method == "spectral" and st.channel == "gyro_y"


def test_detect_strokes_on_mapping_log_and_fallback_warning():
    t = np.arange(0, 10, 1 / FS)
    ph = 2 * np.pi * 4.0 * t
    log = {"t": t, "wing_angle": 0.5 * np.cos(ph), "gyro_y": -5.0 * np.sin(ph)}
    st = detect_strokes(log)
    assert st.channel == "wing_angle"
    no_wing = {"t": t, "gyro_y": -5.0 * np.sin(ph), "acc_z": 40 * np.cos(2 * ph)}
    with pytest.warns(LogWarning, match="no wing-angle channel"):
        st2 = detect_strokes(no_wing)
    # -5 sin(ph) = 5 cos(ph + pi/2): the wing top comes a quarter cycle after its crest
    with pytest.warns(LogWarning):
        st3 = detect_strokes(no_wing, phase_offset=0.25)
    assert np.max(_match(st3.t_start, st.t_start)) < 2e-3
    assert np.median(st2.period) == pytest.approx(0.25, rel=1e-3)


def test_bad_inputs_raise_or_warn():
    t = np.arange(0, 10, 1 / FS)
    with pytest.raises(LogError, match="constant"):
        strokes_from_wing_angle(t, np.full(t.size, 0.3))
    with pytest.raises(LogError, match="no flapping"):
        strokes_from_wing_angle(t, np.random.default_rng(0).standard_normal(t.size))
    short = t[: int(0.6 * FS)]
    with pytest.raises(LogError, match="strokes"):
        strokes_from_wing_angle(short, np.cos(2 * np.pi * 4 * short))
    with pytest.raises(LogError, match="no wing-angle channel and none"):
        detect_strokes({"t": t, "airspeed": np.ones(t.size)})
    # clipped sensor: tops at the middle of the clipped run
    w = np.clip(np.cos(2 * np.pi * 4 * t), -2, 0.9)
    with pytest.warns(LogWarning, match="clipped"):
        st = strokes_from_wing_angle(t, w)
    assert np.max(_match(st.t_start, np.arange(0, 10.01, 0.25))) < 1e-3


def test_gaps_and_segment_without_flapping_are_flagged():
    t = np.arange(0, 20, 1 / FS)
    w = 0.5 * np.cos(2 * np.pi * 4 * t)
    w[(t > 8) & (t < 11)] = 0.0  # on the ground: no flapping
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        st = strokes_from_wing_angle(t, w)
    assert any("invalid" in str(c.message) for c in caught)
    bad = ~st.valid
    assert np.any(bad)
    mid = st.t_start[:-1] + 0.5 * st.period
    assert np.all((mid[bad] > 7.5) & (mid[bad] < 11.5))
    # multi-rate NaNs: a 100 Hz wing sensor in a 200 Hz log still works
    w2 = 0.5 * np.cos(2 * np.pi * 4 * t)
    w2[1::2] = np.nan
    st2 = strokes_from_wing_angle(t, w2)
    assert np.max(_match(st2.t_start, np.arange(0, 20.01, 0.25))) < 1e-3
