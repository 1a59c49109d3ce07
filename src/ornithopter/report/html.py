"""The HTML report of the end-to-end job: one self-contained file.

Figures are embedded as base64 PNG (no network, no external files); every figure has a
caption and every table its units. The page is rendered from the jinja2 template
``templates/report.html.j2`` with autoescaping, and written atomically (temporary file in
the same folder, then ``os.replace``).
"""

from __future__ import annotations

import base64
import io
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ornithopter.errors import ModelError

__all__ = ["ReportBlock", "render_report", "write_report"]


@dataclass(frozen=True)
class ReportBlock:
    """One piece of a report section.

    Attributes
    ----------
    kind : {"text", "table", "figure"}
    text : str
        Paragraph text ("text").
    header : tuple of str
        Column headings, with units ("table").
    rows : tuple of tuple of str
        Formatted cells ("table").
    caption : str
        Table or figure caption.
    data : str
        Base64 PNG ("figure").
    number : int
        Figure number.
    """

    kind: str
    text: str = ""
    header: tuple[str, ...] = ()
    rows: tuple[tuple[str, ...], ...] = ()
    caption: str = ""
    data: str = ""
    number: int = 0


def _fmt(x: Any, spec: str = ".4g") -> str:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return str(x)
    if not np.isfinite(v):
        return "–"
    return format(v, spec)


class _Builder:
    def __init__(self, dpi: int) -> None:
        self.dpi = dpi
        self.n_fig = 0
        self.blocks: list[ReportBlock] = []

    def text(self, text: str) -> None:
        self.blocks.append(ReportBlock("text", text=text))

    def table(self, header: tuple[str, ...], rows: list[tuple[Any, ...]], caption: str = ""
              ) -> None:
        cells = tuple(tuple(c if isinstance(c, str) else _fmt(c) for c in r) for r in rows)
        self.blocks.append(ReportBlock("table", header=tuple(header), rows=cells,
                                       caption=caption))

    def figure(self, make: Callable[[], Any], caption: str) -> None:
        try:
            fig = make()
            buf = io.BytesIO()
            fig.savefig(buf, format="png", dpi=self.dpi)
        except Exception as exc:  # a figure that cannot be drawn is reported, not fatal
            self.text(f"(figure not drawn: {type(exc).__name__}: {exc})")
            return
        self.n_fig += 1
        self.blocks.append(ReportBlock("figure", caption=caption, number=self.n_fig,
                                       data=base64.b64encode(buf.getvalue()).decode("ascii")))

    def take(self) -> tuple[ReportBlock, ...]:
        out, self.blocks = tuple(self.blocks), []
        return out


def _vehicle(b: _Builder, v: Any) -> None:
    from ornithopter.report import figures as F
    from ornithopter.report.vehicle_plot import plot_vehicle

    var = v.variation
    b.table(("quantity", "value", "book (SPEC §2)"), [
        ("total mass [kg]", _fmt(v.total_mass), "0.45"),
        ("bodies [-]", str(len(v.vehicle.bodies)), "–"),
        ("CoM excursion over the stroke [m]", _fmt(var.com_excursion), "0.03"),
        ("largest inertia change over the stroke [%]", _fmt(100 * var.max_inertia_change),
         "53.6"),
        *((f"change of I{a}{a} [%]", _fmt(100 * c), "–")
          for a, c in zip("xyz", var.inertia_change)),
    ], "Mass properties of the vehicle over one stroke of the default wing motion")
    b.table(("body", "parent", "mass [kg]", "CoM x [m]", "CoM y [m]", "CoM z [m]"),
            [(bd.name, str(bd.parent), bd.mass, *bd.com) for bd in v.vehicle.bodies],
            "Bodies in tree order (fuselage axes, FRD)")
    b.figure(lambda: plot_vehicle(v.vehicle, phase=0.0),
             "3-D view of the vehicle at the top of the stroke (phase 0), fuselage axes "
             "drawn with z up; marker area proportional to body mass, star = composite CoM.")
    b.figure(lambda: F.plot_stroke_strip(v.vehicle),
             "Strip of stroke phases 0, 0.25, 0.5 and 0.75 (top of the stroke, mid "
             "downstroke, bottom, mid upstroke); star = composite CoM.")
    b.figure(lambda: F.plot_mass_variation(v),
             "Composite CoM (deviation from its stroke mean) and principal moments of "
             "inertia about the composite CoM over one stroke.")


def _flight(b: _Builder, f: Any) -> None:
    from ornithopter.report import figures as F

    log = f.log
    b.table(("setting", "value"), [
        ("duration [s]", _fmt(f.duration)),
        ("samples [-]", str(len(log))),
        ("excited inputs", ", ".join(f.excited)),
        ("multisine peak amplitudes [-, rad]", ", ".join(_fmt(a) for a in f.amplitudes)),
        ("excitation band [Hz]", f"{_fmt(f.band[0])} – {_fmt(f.band[1])}"),
        ("Dryden σ (u, v, w) [m/s]", ", ".join(_fmt(s) for s in f.turbulence)),
        *((f"baseline (trim) {k} [{'-' if k == 'throttle' else 'rad'}]", _fmt(v))
          for k, v in f.controls.items()),
    ], "Flight-test design: from the periodic trim of level flight, orthogonal "
       "phase-optimised multisines away from the flapping harmonics, symmetric turbulence, "
       "the vehicle file's sensors with noise")
    b.figure(lambda: F.plot_flight_test(f),
             "Simulated flight test: multisine inputs on throttle and tail pitch, pitch "
             "rate (true and gyro) and airspeed.")


def _processing(b: _Builder, p: Any) -> None:
    from ornithopter.report import figures as F

    st = p.strokes
    freq = np.asarray(st.frequency)
    b.table(("quantity", "value"), [
        ("strokes detected [-]", str(st.n_strokes)),
        ("method", f"{st.method} ({st.channel})"),
        ("mean flapping frequency [Hz]", _fmt(np.nanmean(freq))),
        ("frequency range [Hz]", f"{_fmt(np.nanmin(freq))} – {_fmt(np.nanmax(freq))}"),
    ], "Stroke detection")
    units = {"wing_angle_meas": "rad", "gyro_y": "rad/s", "acc_z": "m/s²", "acc_x": "m/s²",
             "q": "rad/s", "wing_angle": "rad"}
    b.table(("channel", "amplitude (half peak-to-peak of the mean)", "unit"),
            [(k, v, units.get(k, "-")) for k, v in p.amplitudes.items()],
            "Phase-averaged waveform amplitudes")
    if p.waveforms:
        b.figure(lambda: F.plot_waveforms(p),
                 "Ensemble averages over the stroke (phase 0 = top of the stroke) with "
                 "±1σ bands across strokes.")
    if p.attitude is not None:
        rows = [("estimator", "multiplicative EKF, stroke-mean (cycle_mean) reference"),
                ("vector updates used / rejected [-]",
                 f"{p.attitude.n_updates} / {p.attitude.n_rejected}")]
        if p.attitude_error is not None:
            e = np.degrees(p.attitude_error)
            half = e[e.size // 2:]
            rows += [("RMS attitude error, second half [deg]", _fmt(np.sqrt(np.mean(half**2)))),
                     ("largest attitude error [deg]", _fmt(np.max(e)))]
        b.table(("quantity", "value"), rows, "Attitude estimation")
        b.figure(lambda: F.plot_attitude(p),
                 "Attitude from the MEKF (gyro, accelerometer with the stroke-mean gravity "
                 "reference) and its error angle to the true attitude.")


def _identification(b: _Builder, s: Any) -> None:
    from ornithopter.report import figures as F

    for m in s.models:
        header = ("parameter", "unit", "estimate", "Cramér–Rao 1σ", "true", "error / σ")
        rows = []
        for i, n in enumerate(m.names):
            tv = None if m.truth is None else m.truth[i]
            ratio = "–" if tv is None or m.std_err[i] == 0 else _fmt(
                (m.estimates[i] - tv) / m.std_err[i], ".2f")
            rows.append((n, m.units[i], m.estimates[i], m.std_err[i],
                         "–" if tv is None else tv, ratio))
        b.text(f"{m.title} — {m.method}; R² = {m.r2:.4f}. {m.note}")
        b.table(header, rows, m.title)
        b.figure(lambda m=m: F.plot_identified(m),
                 f"{m.title}: measured and identified-model output ({m.output}).")
    for line in s.skipped:
        b.text(f"Not identified: {line}.")


def _trim(b: _Builder, t: Any) -> None:
    from ornithopter.report import figures as F

    tr = t.trim
    rows = [("period T [s]", tr.period), ("flapping frequency [Hz]", tr.frequency),
            ("mean airspeed [m/s]", tr.mean_airspeed), ("mean flight-path angle [rad]",
                                                         tr.mean_climb),
            *((f"control {k} [{'-' if k == 'throttle' else 'rad'}]", v)
              for k, v in tr.controls.items()),
            ("residual norm [mixed]", tr.residual.norm), ("iterations [-]", tr.iterations),
            ("pitch-rate amplitude [rad/s] (book 5.62)", t.pitch_rate_amplitude),
            ("heave-acceleration amplitude [m/s²] (book 46.1)", t.heave_amplitude)]
    b.table(("quantity", "value"), rows, "Periodic trim of level flight")
    b.figure(lambda: F.plot_trim_orbit(t),
             "The trimmed periodic orbit over one stroke: ideal gyro pitch rate, IMU specific "
             "force z and airspeed.")


def _linear(b: _Builder, s: Any) -> None:
    from ornithopter.report import figures as F

    fl = s.floquet
    rows = [(f"μ{i + 1}", abs(m), np.angle(m), m.real, m.imag)
            for i, m in enumerate(np.asarray(fl.multipliers))]
    b.table(("multiplier", "|μ| [-]", "arg μ [rad]", "Re [-]", "Im [-]"), rows,
            f"Floquet multipliers (period {fl.period:.4g} s; stable: {bool(fl.stable)})")
    b.table(("mode", "eigenvalue [1/s]", "frequency [rad/s]", "damping [-]",
             "time constant [s]"),
            [(m.name, f"{complex(m.eigenvalue):.4g}", m.frequency, m.damping, m.time_constant)
             for m in s.modes], "Modes of the averaged (time-invariant) model")
    b.figure(lambda: F.plot_floquet(s),
             "Floquet multipliers and the unit circle; Floquet exponents (principal branch) "
             "and eigenvalues of the averaged model.")


def _control(b: _Builder, c: Any) -> None:
    from ornithopter.report import figures as F

    rows = [("controlled states", ", ".join(c.states)),
            ("commanded inputs", ", ".join(c.inputs)),
            ("samples per stroke [-]", str(c.samples)),
            ("computation delay [ms]", _fmt(1e3 * c.delay)),
            ("sampled open loop: spectral radius [-]", _fmt(c.open_loop_radius))]
    for label, d in (("periodic LQR", c.periodic), ("averaged LQR", c.lqr)):
        gm = min((m.gain_margin for m in d.margins), default=float("inf"))
        pm = min((m.phase_margin for m in d.margins), default=float("inf"))
        rows += [(f"{label}: closed-loop spectral radius [-]", _fmt(d.spectral_radius)),
                 (f"{label}: LQ cost trace P₀ [-]", _fmt(d.cost)),
                 (f"{label}: smallest loop gain / phase margin [-, deg]",
                  f"{_fmt(gm)} / {_fmt(pm)}")]
    if c.lqr.lqr is not None:
        rows.append(("averaged LQR: largest closed-loop eigenvalue real part [1/s]",
                     _fmt(np.max(np.asarray(c.lqr.lqr.closed_loop_eigenvalues).real))))
    b.table(("quantity", "value"), rows, "Controllers")
    b.figure(lambda: F.plot_control(c),
             "Closed-loop multipliers over one stroke of the sampled, delayed LTP loop: "
             "periodic LQR and the averaged-model LQR gain.")


def _closed_loop(b: _Builder, c: Any) -> None:
    from ornithopter.report import figures as F

    b.text(f"Initial perturbation: {c.perturbation}.")
    b.table(("run", "RMS deviation from the orbit's phase-0 state at the last stroke, each "
             "state divided by its Bryson scale [-]"),
            list(c.final_error.items()), "Closed-loop nonlinear simulations")
    b.figure(lambda: F.plot_closed_loop(c),
             "Nonlinear simulations from the perturbed trim state: open loop, averaged LQR "
             "and periodic LQR.")


_SECTIONS = {"vehicle": _vehicle, "flight": _flight, "processing": _processing,
             "identification": _identification, "trim": _trim, "linear": _linear,
             "control": _control, "closed_loop": _closed_loop}


def render_report(result: Any, *, title: str = "ornithopter: end-to-end report",
                  dpi: int = 80) -> str:
    """Render a :class:`~ornithopter.pipeline.PipelineResult` as one self-contained HTML page.

    Parameters
    ----------
    result : PipelineResult
    title : str
        Page title.
    dpi : int
        Resolution of the embedded PNG figures [dots per inch].

    Returns
    -------
    str
        The HTML text.
    """
    import jinja2

    import ornithopter

    if not hasattr(result, "stages"):
        raise ModelError(f"result must be a PipelineResult, got {type(result).__name__}")
    if isinstance(dpi, bool) or not isinstance(dpi, int) or dpi < 20:
        raise ModelError(f"dpi must be an integer >= 20, got {dpi!r}")
    b = _Builder(dpi)
    stages = []
    for s in result.stages:
        if s.ok and s.key in _SECTIONS:
            try:
                _SECTIONS[s.key](b, s.value)
            except Exception as exc:  # one broken section does not lose the report
                b.text(f"(section not rendered: {type(exc).__name__}: {exc})")
        stages.append({"key": s.key, "title": s.title, "status": s.status,
                       "seconds": s.seconds, "message": s.message, "blocks": b.take()})
    env = jinja2.Environment(
        loader=jinja2.PackageLoader("ornithopter.report", "templates"),
        autoescape=jinja2.select_autoescape(["html", "j2"]),
        undefined=jinja2.StrictUndefined,
    )
    return env.get_template("report.html.j2").render(
        title=title, stages=stages, source=result.source, quick=result.quick,
        seed=result.seed, seconds=result.seconds, version=ornithopter.__version__)


def write_report(result: Any, path: str | Path, **options: Any) -> Path:
    """Write the report of ``result`` to ``path`` atomically.

    Parameters
    ----------
    result : PipelineResult
    path : str or pathlib.Path
        Output ``.html`` file; its folder must exist.
    **options
        ``title`` and ``dpi`` of :func:`render_report`.

    Returns
    -------
    pathlib.Path
    """
    out = Path(path)
    if out.suffix.lower() not in (".html", ".htm"):
        raise ModelError(f"the report must be an .html file, got {out.name!r}")
    if not out.parent.is_dir():
        raise ModelError(f"folder {str(out.parent)!r} does not exist")
    unknown = set(options) - {"title", "dpi"}
    if unknown:
        raise TypeError(f"write_report() got unexpected keyword arguments {sorted(unknown)}")
    from ornithopter.data.io._raw import atomic_write

    text = render_report(result, **options)

    def writer(tmp: Path) -> None:
        tmp.write_text(text, encoding="utf-8")
        os.chmod(tmp, 0o644)

    return atomic_write(out, writer)
