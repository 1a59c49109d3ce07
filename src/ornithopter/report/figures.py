"""Figures of the end-to-end job: one function per pipeline stage result.

Each function takes a stage result of :mod:`ornithopter.pipeline` (or a Vehicle) and
returns a ``matplotlib.figure.Figure`` built with the object-oriented API (no pyplot, no
global state), so figures can be drawn from several threads and never touch a display.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from ornithopter.errors import ModelError

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = [
    "plot_attitude",
    "plot_closed_loop",
    "plot_control",
    "plot_flight_test",
    "plot_floquet",
    "plot_identified",
    "plot_mass_variation",
    "plot_stroke_strip",
    "plot_trim_orbit",
    "plot_waveforms",
]


def _figure(w: float = 8.0, h: float = 4.5) -> Figure:
    from matplotlib.figure import Figure

    return Figure(figsize=(w, h), layout="constrained")


def _need(obj: Any, attrs: tuple[str, ...], what: str) -> None:
    missing = [a for a in attrs if not hasattr(obj, a)]
    if missing:
        raise ModelError(f"{what}: expected an object with {', '.join(missing)}, "
                         f"got {type(obj).__name__}")


_Draw = Callable[[Any, "Figure"], None]


def _stage_figure(kind: str, attrs: tuple[str, ...],
                  size: tuple[float, float] | Callable[[Any], tuple[float, float]]
                  ) -> Callable[[_Draw], Callable[[Any], Figure]]:
    """Make ``draw(stage, fig)`` a figure function of one pipeline stage result.

    The function made checks that ``stage`` has ``attrs`` (ModelError otherwise), creates
    the figure (``size`` [in], or a function of the stage giving it), draws and returns it;
    its docstring is ``draw``'s with the Parameters (``stage : kind``) and Returns sections.
    """
    def wrap(draw: _Draw) -> Callable[[Any], Figure]:
        def figure(stage: Any) -> Figure:
            _need(stage, attrs, draw.__name__)
            fig = _figure(*(size(stage) if callable(size) else size))
            draw(stage, fig)
            return fig

        figure.__name__ = figure.__qualname__ = draw.__name__
        figure.__module__ = draw.__module__
        figure.__doc__ = (inspect.cleandoc(draw.__doc__ or "") + "\n\nParameters\n----------\n"
                          f"stage : {kind}\n    From :func:`ornithopter.pipeline.run_pipeline`."
                          "\n\nReturns\n-------\nmatplotlib.figure.Figure\n")
        return figure

    return wrap


@_stage_figure("VehicleStage", ("variation",), (9.0, 3.8))
def plot_mass_variation(stage: Any, fig: Figure) -> None:
    """Composite CoM and principal moments over one stroke."""
    v = stage.variation
    a1, a2 = fig.subplots(1, 2)
    for i, lab in enumerate("xyz"):
        a1.plot(v.phase, 1e3 * (v.com[:, i] - v.com[:, i].mean()), label=f"{lab} (minus mean)")
    a1.set_xlabel("stroke phase [-]")
    a1.set_ylabel("composite CoM [mm]")
    a1.set_title(f"CoM excursion {1e3 * v.com_excursion:.1f} mm")
    a1.legend(fontsize="small")
    for i, lab in enumerate(("Ixx", "Iyy", "Izz")):
        a2.plot(v.phase, 1e3 * v.inertia_diagonal[:, i],
                label=f"{lab} (change {100 * v.inertia_change[i]:.1f} %)")
    a2.set_xlabel("stroke phase [-]")
    a2.set_ylabel("moment of inertia [g m²]")
    a2.set_title("Composite inertia about the CoM")
    a2.legend(fontsize="small")


def plot_stroke_strip(vehicle: Any, *, phases: tuple[float, ...] = (0.0, 0.25, 0.5, 0.75)
                      ) -> Figure:
    """A strip of 3-D views of the vehicle at several stroke phases.

    Parameters
    ----------
    vehicle : Vehicle
    phases : tuple of float
        Stroke phases in [0, 1] [-].

    Returns
    -------
    matplotlib.figure.Figure
    """
    from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the 3-D projection)

    from ornithopter.report.vehicle_plot import vehicle_drawing

    if not phases:
        raise ModelError("phases must not be empty")
    fig = _figure(3.0 * len(phases), 3.4)
    flip = np.array([1.0, -1.0, -1.0])  # FRD -> drawn with z up (a rotation about x)
    drawings = [vehicle_drawing(vehicle, phase=float(p)) for p in phases]
    allpts = np.vstack([np.vstack([d.coms, d.origins, *[p for _, p in d.outlines]])
                        for d in drawings]) * flip
    centre = 0.5 * (allpts.max(axis=0) + allpts.min(axis=0))
    half = 0.5 * float((allpts.max(axis=0) - allpts.min(axis=0)).max()) + 1e-3
    for k, d in enumerate(drawings):
        ax = fig.add_subplot(1, len(phases), k + 1, projection="3d")
        for seg in d.links:
            ax.plot(*(seg * flip).T, color="0.4", lw=1.0)
        for _name, pts in d.outlines:
            ax.plot(*(pts * flip).T, lw=1.0)
        ax.scatter(*(d.composite_com * flip), marker="*", s=60, color="tab:red")
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_zlim(centre[2] - half, centre[2] + half)
        ax.set_box_aspect((1, 1, 1))
        ax.set_proj_type("ortho")
        ax.view_init(elev=15, azim=-175)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_zticks([])
        ax.set_title(f"phase {d.phase:.2f}", fontsize="small")
    return fig


@_stage_figure("FlightTestStage", ("log",), (9.0, 6.5))
def plot_flight_test(stage: Any, fig: Figure) -> None:
    """Inputs and main responses of the simulated flight test."""
    log = stage.log
    t = np.asarray(log["t"])
    axs = fig.subplots(4, 1, sharex=True)
    rows = (("throttle", "throttle [-]", 1.0), ("elevator", "tail pitch cmd [deg]", 180 / np.pi),
            ("q", "pitch rate q [rad/s]", 1.0), ("airspeed", "airspeed [m/s]", 1.0))
    for ax, (ch, lab, k) in zip(axs, rows):
        if ch in log:
            ax.plot(t, k * np.asarray(log[ch]), lw=0.7)
        if ch == "q" and "gyro_y" in log:
            g = np.asarray(log["gyro_y"])
            ok = np.isfinite(g)
            ax.plot(t[ok], g[ok], lw=0.4, alpha=0.6, label="gyro y (measured)")
            ax.legend(fontsize="small", loc="upper right")
        ax.set_ylabel(lab, fontsize="small")
    axs[-1].set_xlabel("time [s]")


def _waveform_channels(stage: Any) -> list[str]:
    """The (up to four) channels :func:`plot_waveforms` draws."""
    chans = [c for c in ("wing_angle_meas", "gyro_y", "acc_z", "acc_x") if c in stage.waveforms]
    if not chans:
        chans = list(stage.waveforms)[:4]
    if not chans:
        raise ModelError("no phase-averaged waveforms to plot")
    return chans


def _waveforms_size(stage: Any) -> tuple[float, float]:
    return 9.0, 2.2 * ((len(_waveform_channels(stage)) + 1) // 2) + 0.6


@_stage_figure("ProcessingStage", ("waveforms",), _waveforms_size)
def plot_waveforms(stage: Any, fig: Figure) -> None:
    """Phase-averaged (ensemble) waveforms with ±1σ bands over the stroke."""
    chans = _waveform_channels(stage)
    units = {"wing_angle_meas": "rad", "gyro_y": "rad/s", "acc_z": "m/s²", "acc_x": "m/s²",
             "q": "rad/s", "wing_angle": "rad"}
    axs = np.atleast_1d(fig.subplots((len(chans) + 1) // 2, 2)).ravel()
    for ax, ch in zip(axs, chans):
        wf = stage.waveforms[ch]
        m = np.ravel(wf.mean)
        s = np.ravel(wf.std)
        ax.fill_between(wf.phase, m - s, m + s, alpha=0.3, label="±1σ")
        ax.plot(wf.phase, m, lw=1.2, label=f"mean of {wf.n_strokes} strokes")
        ax.set_xlabel("stroke phase [-]")
        ax.set_ylabel(f"{ch} [{units.get(ch, '-')}]", fontsize="small")
        ax.legend(fontsize="x-small")
    for ax in axs[len(chans):]:
        ax.set_visible(False)


@_stage_figure("ProcessingStage", ("attitude",), (9.0, 4.2))
def plot_attitude(stage: Any, fig: Figure) -> None:
    """Attitude estimate: Euler angles and the error angle to the truth."""
    from ornithopter.rotations import quat_to_euler

    att = stage.attitude
    if att is None:
        raise ModelError("no attitude estimate to plot")
    eul = np.degrees(np.asarray(quat_to_euler(np.asarray(att.q))))
    a1, a2 = fig.subplots(2, 1, sharex=True)
    labels = ("roll φ", "pitch θ", "yaw ψ")
    for i in range(2):
        a1.plot(att.t, eul[:, i], lw=0.8, label=f"{labels[i]} (MEKF)")
    a1.set_ylabel("angle [deg]")
    a1.legend(fontsize="small")
    if stage.attitude_error is not None:
        a2.plot(stage.t_attitude, np.degrees(stage.attitude_error), lw=0.8, color="tab:red")
        a2.set_ylabel("error to truth [deg]")
    a2.set_xlabel("time [s]")


def plot_identified(model: Any) -> Figure:
    """Measured output and identified-model output of one identified model.

    Parameters
    ----------
    model : IdentifiedModel

    Returns
    -------
    matplotlib.figure.Figure
    """
    _need(model, ("t", "measured", "predicted"), "plot_identified")
    fig = _figure(9.0, 2.8)
    ax = fig.subplots()
    ax.plot(model.t, model.measured, lw=0.6, label="measured")
    ax.plot(model.t, model.predicted, lw=0.9, ls="--", label=f"model (R² {model.r2:.3f})")
    ax.set_xlabel(getattr(model, "x_label", "time [s]"))
    ax.set_ylabel(model.output, fontsize="small")
    ax.legend(fontsize="small", loc="upper right")
    return fig


@_stage_figure("TrimStage", ("trim",), (9.0, 3.6))
def plot_trim_orbit(stage: Any, fig: Figure) -> None:
    """The trimmed periodic orbit over one stroke: pitch rate, heave acceleration, speed."""
    o = stage.trim.orbit
    t = np.asarray(o["t"])
    ph = (t - t[0]) / stage.trim.period
    axs = fig.subplots(1, 3)
    for ax, (ch, lab) in zip(axs, (("gyro_y", "gyro q [rad/s]"), ("acc_z", "acc z [m/s²]"),
                                   ("airspeed", "airspeed [m/s]"))):
        ax.plot(ph, np.asarray(o[ch]))
        ax.set_xlabel("stroke phase [-]")
        ax.set_ylabel(lab)


@_stage_figure("LinearStage", ("floquet", "averaged"), (9.0, 4.0))
def plot_floquet(stage: Any, fig: Figure) -> None:
    """Floquet multipliers on the unit circle, and averaged-model eigenvalues."""
    a1, a2 = fig.subplots(1, 2)
    th = np.linspace(0, 2 * np.pi, 361)
    a1.plot(np.cos(th), np.sin(th), color="0.6", lw=0.8)
    mu = np.asarray(stage.floquet.multipliers)
    a1.plot(mu.real, mu.imag, "x", color="tab:red")
    a1.set_aspect("equal")
    a1.set_xlabel("Re μ [-]")
    a1.set_ylabel("Im μ [-]")
    a1.set_title("Floquet multipliers")
    ev = np.asarray(stage.averaged.eigenvalues)
    a2.axvline(0.0, color="0.6", lw=0.8)
    a2.plot(ev.real, ev.imag, "o", mfc="none", label="averaged model")
    ex = np.asarray(stage.floquet.exponents)
    a2.plot(ex.real, ex.imag, "x", label="Floquet exponents")
    a2.set_xlabel("Re [1/s]")
    a2.set_ylabel("Im [rad/s]")
    a2.set_title("Eigenvalues")
    a2.legend(fontsize="small")


@_stage_figure("ControlStage", ("periodic", "lqr"), (5.0, 4.5))
def plot_control(stage: Any, fig: Figure) -> None:
    """Closed-loop multipliers of the periodic LQR and of the averaged-model LQR gain
    (sampled, delayed LTP loop).
    """
    ax = fig.subplots()
    th = np.linspace(0, 2 * np.pi, 361)
    ax.plot(np.cos(th), np.sin(th), color="0.6", lw=0.8)
    m1 = np.asarray(stage.periodic.multipliers)
    m2 = np.asarray(stage.lqr.multipliers)
    ax.plot(m1.real, m1.imag, "x", label="periodic LQR")
    ax.plot(m2.real, m2.imag, "o", mfc="none", label="averaged LQR on the LTP plant")
    ax.set_aspect("equal")
    ax.set_xlim(-1.1, 1.1)
    ax.set_ylim(-1.1, 1.6)
    ax.set_xlabel("Re μ [-]")
    ax.set_ylabel("Im μ [-]")
    ax.legend(fontsize="small", loc="upper center", ncols=2)


@_stage_figure("ClosedLoopStage", ("t", "open_loop", "averaged_lqr", "periodic_lqr"), (9.0, 6.0))
def plot_closed_loop(stage: Any, fig: Figure) -> None:
    """Nonlinear responses from a perturbed trim state, open and closed loop."""
    axs = fig.subplots(3, 1, sharex=True)
    runs = (("open loop", stage.open_loop), ("averaged LQR", stage.averaged_lqr),
            ("periodic LQR", stage.periodic_lqr))
    for ax, (ch, lab) in zip(axs, (("theta", "pitch θ [rad]"), ("airspeed", "airspeed [m/s]"),
                                   ("elevator", "tail pitch cmd [rad]"))):
        for name, run in runs:
            if ch in run:
                ax.plot(stage.t, run[ch], lw=0.8, label=name)
        ax.set_ylabel(lab, fontsize="small")
    axs[0].legend(fontsize="small")
    axs[-1].set_xlabel("time [s]")
