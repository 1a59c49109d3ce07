"""Figures of ``ornithopter process``: phase-averaged waveforms, spectra, attitude vs truth.

Functions take the processing results (:class:`~ornithopter.data.ensemble.StrokeProducts`,
:class:`~ornithopter.data.spectra.AmplitudeSpectrum`, attitude arrays) and return a
matplotlib Figure (object-oriented API, no pyplot state); ``path=`` writes it atomically.
matplotlib is imported here only.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ornithopter.errors import ModelError
from ornithopter.report.vehicle_plot import check_figure_path, save_figure

__all__ = ["plot_attitude_vs_truth", "plot_phase_averages", "plot_spectra"]


def _figure(w: float, h: float) -> Any:
    from matplotlib.figure import Figure

    return Figure(figsize=(w, h), layout="constrained")


def _finish(fig: Any, path: str | Path | None) -> Any:
    if path is not None:
        save_figure(fig, path)
    return fig


def plot_phase_averages(products: Any, channels: Sequence[str], *,
                        labels: Mapping[str, str] | None = None,
                        path: str | Path | None = None) -> Any:
    """Phase-averaged waveforms with their ±σ bands over one stroke.

    Parameters
    ----------
    products : StrokeProducts
        From :func:`ornithopter.data.ensemble.stroke_products`.
    channels : sequence of str
        Channels of ``products.waveforms`` to draw, one panel each.
    labels : mapping, optional
        Axis label per channel (default the channel name).
    path : str or Path, optional
        Write the figure there (.png, .pdf, .svg).

    Returns
    -------
    matplotlib.figure.Figure
    """
    if path is not None:
        check_figure_path(path)
    missing = [c for c in channels if c not in products.waveforms]
    if missing or not channels:
        raise ModelError(f"plot_phase_averages: no waveform for {missing or 'any channel'}")
    labels = dict(labels or {})
    fig = _figure(7.0, 2.3 * len(channels))
    axes = fig.subplots(len(channels), 1, sharex=True, squeeze=False)[:, 0]
    for ax, name in zip(axes, channels, strict=True):
        wf = products.waveforms[name]
        ax.fill_between(wf.phase, wf.lower, wf.upper, alpha=0.3, label="±σ (stroke scatter)")
        ax.plot(wf.phase, wf.mean, lw=1.5, label=f"mean of {wf.n_strokes} strokes")
        ax.set_ylabel(labels.get(name, name))
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[0].set_title("Phase-averaged waveforms (phase 0 = top of stroke)")
    axes[-1].set_xlabel("stroke phase [-]")
    return _finish(fig, path)


def plot_spectra(spectra: Mapping[str, Any], *, flap_frequency: float,
                 n_harmonics: int = 5, f_max: float | None = None,
                 path: str | Path | None = None) -> Any:
    """Amplitude spectra with the flapping fundamental and its harmonics marked.

    Parameters
    ----------
    spectra : mapping of str to AmplitudeSpectrum
        One panel per channel.
    flap_frequency : float
        Flapping fundamental [Hz]; lines at k · f, k = 1..n_harmonics.
    n_harmonics : int
    f_max : float, optional
        Upper frequency limit [Hz] (default (n_harmonics + 1) · f).
    path : str or Path, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    if path is not None:
        check_figure_path(path)
    if not spectra:
        raise ModelError("plot_spectra: no spectra")
    if not (np.isfinite(flap_frequency) and flap_frequency > 0):
        raise ModelError(f"flap_frequency must be positive, got {flap_frequency!r}")
    fmax = (n_harmonics + 1) * flap_frequency if f_max is None else f_max
    fig = _figure(7.0, 2.3 * len(spectra))
    axes = fig.subplots(len(spectra), 1, sharex=True, squeeze=False)[:, 0]
    for ax, (name, sp) in zip(axes, spectra.items(), strict=True):
        m = sp.frequency <= fmax
        ax.semilogy(sp.frequency[m], np.maximum(sp.amplitude[m], 1e-12), lw=1.0)
        for k in range(1, n_harmonics + 1):
            ax.axvline(k * flap_frequency, color="C3", ls="--", lw=0.8, alpha=0.7)
        ax.set_ylabel(f"{name} [{sp.unit}]" if sp.unit else name)
        ax.grid(alpha=0.3, which="both")
    axes[0].set_title(f"Amplitude spectra; dashed: flapping harmonics of "
                      f"{flap_frequency:.3f} Hz")
    axes[-1].set_xlabel("frequency [Hz]")
    return _finish(fig, path)


def plot_attitude_vs_truth(t: np.ndarray, euler_est: np.ndarray, euler_true: np.ndarray, *,
                           label: str = "estimate", path: str | Path | None = None) -> Any:
    """Estimated and true 3-2-1 Euler angles (roll, pitch, heading) and their errors.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Times [s].
    euler_est, euler_true : ndarray, shape (N, 3)
        (φ, θ, ψ) [rad].
    label : str
        Legend of the estimate (e.g. ``"MEKF (cycle-mean reference)"``).
    path : str or Path, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    if path is not None:
        check_figure_path(path)
    t = np.asarray(t, dtype=float)
    e = np.asarray(euler_est, dtype=float)
    tr = np.asarray(euler_true, dtype=float)
    if e.shape != (t.size, 3) or tr.shape != e.shape:
        raise ModelError("euler_est and euler_true must be (N, 3) on the times t")
    err = np.rad2deg(np.angle(np.exp(1j * (e - tr))))
    fig = _figure(8.0, 7.0)
    axes = fig.subplots(4, 1, sharex=True)
    for i, name in enumerate(("roll φ", "pitch θ", "heading ψ")):
        axes[i].plot(t, np.rad2deg(tr[:, i]), lw=1.0, label="truth")
        axes[i].plot(t, np.rad2deg(e[:, i]), lw=0.8, ls="--", label=label)
        axes[i].set_ylabel(f"{name} [deg]")
        axes[i].grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    for i, name in enumerate("φθψ"):
        axes[3].plot(t, err[:, i], lw=0.8, label=name)
    axes[3].set_ylabel("error [deg]")
    axes[3].set_xlabel("time [s]")
    axes[3].legend(loc="best", fontsize=8, ncol=3)
    axes[3].grid(alpha=0.3)
    return _finish(fig, path)
