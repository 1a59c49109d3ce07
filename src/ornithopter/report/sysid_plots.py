"""Figures of the identification workflows: model fit and residuals.

Each function takes a workflow result (:mod:`ornithopter.sysid.workflows`) and returns a
``matplotlib.figure.Figure`` with two panels: measured and modelled values, and the
residual with its ±2 sigma band (Klein & Morelli 2006, §5.5 residual plots).
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

__all__ = ["plot_drive_fit", "plot_fit_residuals", "plot_servo_fit", "plot_stepwise_fit"]


def plot_fit_residuals(x: np.ndarray, measured: np.ndarray, modelled: np.ndarray, *,
                       xlabel: str = "t [s]", ylabel: str = "", title: str = "") -> Figure:
    """Measured vs modelled (top) and residual with ±2σ (bottom) against ``x``."""
    x, z, y = (np.asarray(a, dtype=float) for a in (x, measured, modelled))
    fig = Figure(figsize=(8, 5.5))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ax1.plot(x, z, ".", ms=2.5, color="0.4", label="measured")
    ax1.plot(x, y, "-", lw=1.2, color="C0", label="model")
    ax1.set_ylabel(ylabel)
    ax1.legend(loc="best", fontsize=8)
    ax1.set_title(title)
    r = z - y
    s = float(np.std(r))
    ax2.plot(x, r, ".", ms=2.5, color="C3")
    for k in (-2, 2):
        ax2.axhline(k * s, ls="--", lw=0.8, color="0.5")
    ax2.axhline(0.0, lw=0.6, color="k")
    ax2.set_ylabel("residual")
    ax2.set_xlabel(xlabel)
    fig.tight_layout()
    return fig


def plot_drive_fit(result) -> Figure:
    """Stroke-mean flapping frequency: measured and the identified drive model."""
    tm = 0.5 * (result.stroke_edges[:-1] + result.stroke_edges[1:])
    return plot_fit_residuals(tm, result.stroke_frequency, result.model_frequency,
                              ylabel="flapping frequency [Hz]",
                              title=f"drive: gain {result.gain:.3g} Hz, offset "
                                    f"{result.offset:.3g} Hz, tau {result.time_constant:.3g} s")


def plot_servo_fit(result, *, name: str = "servo") -> Figure:
    """Servo angle: measured and the identified second-order model."""
    return plot_fit_residuals(result.t, result.angle, result.model_angle, ylabel="angle [rad]",
                              title=f"{name}: wn {result.natural_frequency:.3g} rad/s, "
                                    f"zeta {result.damping_ratio:.3g}")


def plot_stepwise_fit(result, z: np.ndarray, x: np.ndarray | None = None, *,
                      xlabel: str = "sample", name: str = "") -> Figure:
    """A stepwise model (``StepwiseResult``) against its response ``z`` (N,)."""
    z = np.asarray(z, dtype=float)
    y = z - result.fit.residuals
    xx = np.arange(z.size) if x is None else np.asarray(x, dtype=float)
    return plot_fit_residuals(xx, z, y, xlabel=xlabel, ylabel=name,
                              title=f"{name}: {', '.join(result.selected) or 'bias only'} "
                                    f"(R^2 {100 * result.fit.r2:.1f} %)")
