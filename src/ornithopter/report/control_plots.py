"""Figures of closed-loop flights (:mod:`ornithopter.sim.closed_loop`) and of the design
comparison (:mod:`ornithopter.control.design`). Object-oriented matplotlib (no pyplot)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ornithopter.errors import ModelError

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = ["plot_closed_loop_responses", "plot_multipliers_comparison", "save_figure"]

_SUFFIXES = (".png", ".pdf", ".svg")


def save_figure(fig: Figure, path: str | Path) -> Path:
    """Write ``fig`` to ``path`` (.png, .pdf, .svg) atomically (temp file + rename)."""
    from ornithopter.data.io._raw import atomic_write

    p = Path(path)
    fmt = p.suffix.lower()
    if fmt not in _SUFFIXES:
        raise ModelError(f"figure file must end in {', '.join(_SUFFIXES)}, got {p.name!r}")
    return atomic_write(p, lambda tmp: fig.savefig(tmp, format=fmt[1:], dpi=110))


def plot_closed_loop_responses(runs: Sequence[Any], *, labels: Sequence[str] | None = None,
                               scale: Sequence[float] | None = None) -> Figure:
    """Closed-loop responses: pitch, pitch rate, airspeed, throttle and elevator against
    time (pitch, roll, yaw rate, elevator and rudder when a controller commands the rudder),
    and the phase-0 deviation per stroke (log scale).

    Parameters
    ----------
    runs : sequence of ClosedLoopResult
        Flights to overlay.
    labels : sequence of str, optional
        Legend labels (default: each controller's name).
    scale : sequence of float, optional
        Per-state divisors of the phase-0 deviation (e.g. Bryson scales) [state units].

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    if not runs:
        raise ModelError("runs must not be empty")
    for r in runs:
        if not hasattr(r, "log") or not hasattr(r, "stroke_error"):
            raise ModelError(f"expected ClosedLoopResult objects, got {type(r).__name__}")
    labels = [r.controller.name for r in runs] if labels is None else list(labels)
    if len(labels) != len(runs):
        raise ModelError("labels must match runs")
    fig = Figure(figsize=(10.0, 7.0), layout="constrained")
    axs = fig.subplots(3, 2, sharex=False)
    panels = (("theta", "pitch θ [rad]"), ("q", "pitch rate q [rad/s]"),
              ("airspeed", "airspeed [m/s]"), ("throttle", "throttle [-]"),
              ("elevator", "elevator [rad]"))
    if any("rudder" in getattr(r.controller, "inputs", ()) for r in runs):
        panels = (("theta", "pitch θ [rad]"), ("phi", "roll φ [rad]"),
                  ("r", "yaw rate r [rad/s]"), ("elevator", "elevator [rad]"),
                  ("rudder", "rudder [rad]"))
    for r, lab in zip(runs, labels, strict=True):
        for ax, (ch, title) in zip(axs.flat[:5], panels, strict=True):
            if ch in r.log:
                ax.plot(r.log.t, r.log[ch], lw=0.8, label=lab)
            ax.set_title(title, fontsize=9)
            ax.set_xlabel("t [s]", fontsize=8)
        e = r.stroke_error(scale)
        axs.flat[5].semilogy(np.arange(1, e.size + 1), np.maximum(e, 1e-12), "o-", ms=3,
                             label=lab)
    axs.flat[5].set_title("deviation at stroke phase 0 (RMS, scaled)", fontsize=9)
    axs.flat[5].set_xlabel("stroke", fontsize=8)
    axs.flat[0].legend(fontsize=7)
    return fig


def plot_multipliers_comparison(designs: Sequence[Any]) -> Figure:
    """Closed-loop characteristic multipliers of several designs on the unit circle.

    Parameters
    ----------
    designs : sequence of FlightDesign

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    if not designs:
        raise ModelError("designs must not be empty")
    fig = Figure(figsize=(5.0, 5.0), layout="constrained")
    ax = fig.subplots()
    th = np.linspace(0, 2 * np.pi, 361)
    ax.plot(np.cos(th), np.sin(th), "k-", lw=0.6)
    for d in designs:
        mu = np.asarray(d.multipliers)
        ax.plot(mu.real, mu.imag, "x", label=f"{d.kind} (ρ = {d.spectral_radius:.3f})")
    ax.set_aspect("equal")
    ax.set_xlabel("Re μ")
    ax.set_ylabel("Im μ")
    ax.legend(fontsize=8)
    ax.set_title("closed-loop Floquet multipliers (sampled)", fontsize=9)
    return fig
