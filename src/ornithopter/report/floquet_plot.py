"""Floquet multipliers on the unit circle (``ornithopter linearize --plot``).

Takes a :class:`~ornithopter.linear.floquet_analysis.FloquetResult` (and optionally the
averaged model's eigenvalues mapped to multipliers exp(λ T), for comparison with the
exponents on the principal branch, SPEC §7). matplotlib is imported here only.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ornithopter.report.vehicle_plot import check_figure_path, save_figure

__all__ = ["plot_multipliers"]


def plot_multipliers(result: Any, *, averaged_eigenvalues: np.ndarray | None = None,
                     path: str | Path | None = None, title: str | None = None) -> Any:
    """Draw the Floquet multipliers in the complex plane with the unit circle.

    Parameters
    ----------
    result : FloquetResult
        Multipliers (``.multipliers``), period (``.period`` [s]) and neutral ones
        (``.neutral``, drawn as squares and labelled).
    averaged_eigenvalues : ndarray, optional
        Eigenvalues λ [1/s] of the averaged LTI model, drawn as exp(λ T) crosses.
    path : str or Path, optional
        Write the figure there (.png, .pdf, .svg), atomically.
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    if path is not None:
        path = check_figure_path(path)
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    mu = np.asarray(result.multipliers)
    neutral = {m.index: m.name for m in getattr(result, "neutral", ())}
    fig = Figure(figsize=(5.5, 5.5))
    ax = fig.add_subplot(1, 1, 1)
    th = np.linspace(0.0, 2.0 * np.pi, 361)
    ax.plot(np.cos(th), np.sin(th), color="0.6", lw=1.0, label="|μ| = 1")
    other = [i for i in range(mu.size) if i not in neutral]
    ax.plot(mu.real[other], mu.imag[other], "o", ms=6, label="multipliers")
    if neutral:
        idx = sorted(neutral)
        ax.plot(mu.real[idx], mu.imag[idx], "s", mfc="none", ms=10, label="neutral")
        for i in idx:
            ax.annotate(neutral[i], (mu.real[i], mu.imag[i]), textcoords="offset points",
                        xytext=(6, 6 + 9 * idx.index(i)), fontsize=8)
    if averaged_eigenvalues is not None:
        lam = np.asarray(averaged_eigenvalues, dtype=complex)
        z = np.exp(lam * float(result.period))
        ax.plot(z.real, z.imag, "x", ms=7, label="exp(λ̄ T), averaged model")
    r = max(1.1, float(np.max(np.abs(mu))) * 1.05)
    ax.set_xlim(-r, r)
    ax.set_ylim(-r, r)
    ax.set_aspect("equal")
    ax.axhline(0.0, color="0.85", lw=0.8)
    ax.axvline(0.0, color="0.85", lw=0.8)
    ax.set_xlabel("Re μ [-]")
    ax.set_ylabel("Im μ [-]")
    ax.set_title(title or f"Floquet multipliers (T = {result.period:.4f} s)")
    ax.legend(loc="lower left", fontsize=8)
    if path is not None:
        save_figure(fig, path)
    return fig
