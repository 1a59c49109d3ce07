"""``ornithopter process``: strokes, phase averages, spectra and attitude from a flight log.

Writes into ``--out DIR`` (every file atomically: temporary file, then rename):

* ``processed.parquet`` — the input log plus the attitude estimate (``q0_est`` ..
  ``q3_est``, ``phi_est``, ``theta_est``, ``psi_est`` on the IMU rows, NaN elsewhere) and
  the detected stroke phase ``stroke_phase_est``;
* ``strokes.csv`` — the stroke table (start, end, period, frequency, valid);
* ``cycle_means.csv`` — one row per stroke: the cycle mean of each processed channel;
* ``compatibility.json`` (with ``--compatibility``) — IMU biases, time skew and their
  standard errors from flight-path reconstruction against the log's position and
  attitude references (:mod:`ornithopter.estimation.compatibility`);
* ``summary.json`` — stroke count, flapping frequency, waveform amplitudes, attitude
  error against the truth when the log has it;
* figures: ``phase_averages.png`` (q, a_z, wing angle with ±σ bands), ``spectra.png``
  (flapping harmonics marked) and ``attitude.png`` (estimate vs truth, when truth exists).

Bad input (unreadable log, no flapping, fewer than 3 strokes, no IMU for the attitude)
exits with code 2 and one ``error: ...`` line; repairs and fallbacks (no wing channel:
strokes from the spectra of the IMU channels) print ``warning: ...`` lines.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import typer

__all__ = ["register", "run_process"]

_EPILOG = (
    "Example: ornithopter simulate --out flight.parquet --duration 10 && "
    "ornithopter process flight.parquet --out processed/  "
    "(a foreign log: ornithopter process cf.csv --columns crazyflie.toml --out out/)"
)


def _csv(header: list[str], rows: np.ndarray) -> str:
    lines = [",".join(header)]
    for r in rows:
        lines.append(",".join("" if not np.isfinite(v) else repr(float(v)) for v in r))
    return "\n".join(lines) + "\n"


def _first(log: Any, names: tuple[str, ...]) -> str | None:
    for n in names:
        if n in log and np.any(np.isfinite(np.asarray(log[n], dtype=float))):
            return n
    return None


def run_process(log_path: Path, out: Path, *, columns: str | None = None,
                vehicle: Path | None = None, method: str = "mekf", figures: bool = True,
                compatibility: bool = False, echo: Any = None) -> dict[str, Any]:
    """The work behind ``ornithopter process`` (returns the summary dictionary).

    Raises
    ------
    OrnithopterError
        On bad input (the command line turns it into exit code 2).
    """
    import ornithopter as orn
    from ornithopter.data.ensemble import stroke_products
    from ornithopter.data.io._raw import atomic_write_text
    from ornithopter.data.spectra import amplitude_spectrum
    from ornithopter.data.strokes import detect_strokes
    from ornithopter.errors import EstimationError, LogError, ModelError
    from ornithopter.rotations import quat_to_euler

    say = echo or (lambda msg: typer.echo(msg, err=True))
    if method not in ("mekf", "complementary"):
        raise ModelError(f"--method must be mekf or complementary, got {method!r}")
    if out.exists() and not out.is_dir():
        raise ModelError(f"--out {out}: exists and is not a folder")
    log_path = Path(log_path)
    if not log_path.is_file():
        raise LogError(f"{log_path}: no such file")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        log = orn.read_log(log_path, columns=columns)
        veh = orn.load_vehicle(vehicle) if vehicle is not None else orn.load_vehicle()
        strokes = detect_strokes(log)
    for w in caught:
        say(f"warning: {w.message}")
    if strokes.n_strokes < 3 or int(np.count_nonzero(strokes.valid)) < 3:
        raise LogError(f"{log_path}: only {int(np.count_nonzero(strokes.valid))} valid "
                       "strokes (need at least 3)")
    t = log.t
    new: dict[str, np.ndarray] = {"stroke_phase_est": strokes.phase(t)}
    units = {"stroke_phase_est": "1"}
    summary: dict[str, Any] = {
        "log": str(log_path), "n_strokes": strokes.n_strokes,
        "n_valid_strokes": int(np.count_nonzero(strokes.valid)),
        "stroke_method": strokes.method, "stroke_channel": strokes.channel,
        "flap_frequency_hz": float(np.median(strokes.frequency[strokes.valid])),
    }
    # attitude
    est = None
    if all(f"{k}_{c}" in log for k in ("gyro", "acc") for c in "xyz"):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                est = orn.estimation.estimate_attitude(log, method=method, strokes=strokes,
                                                       vehicle=veh)
            except EstimationError as exc:
                if method != "mekf":
                    raise
                say(f"warning: {exc}; used the complementary filter instead")
                method = "complementary"
                est = orn.estimation.estimate_attitude(log, method=method, strokes=strokes,
                                                       vehicle=veh)
        for w in caught:
            say(f"warning: {w.message}")
        rows = np.all(np.isfinite(np.column_stack([log[f"gyro_{c}"] for c in "xyz"])), axis=1)
        eul = quat_to_euler(est.q)
        for i in range(4):
            col = np.full(t.size, np.nan)
            col[rows] = est.q[:, i]
            new[f"q{i}_est"] = col
            units[f"q{i}_est"] = "1"
        for i, name in enumerate(("phi_est", "theta_est", "psi_est")):
            col = np.full(t.size, np.nan)
            col[rows] = eul[:, i]
            new[name] = col
            units[name] = "rad"
        summary["attitude_method"] = method
        summary["attitude_reference"] = est.reference
        if all(f"q{i}" in log for i in range(4)):
            qt = np.column_stack([log[f"q{i}"] for i in range(4)])[rows]
            d = np.abs(np.sum(qt * est.q, axis=1))
            ang = 2 * np.arccos(np.clip(d, 0.0, 1.0))
            summary["attitude_rms_error_deg"] = float(np.rad2deg(np.sqrt(np.mean(ang**2))))
    else:
        say("warning: no gyro_x/y/z and acc_x/y/z channels: attitude not estimated")
    # stroke products
    chans = [c for c in (_first(log, ("gyro_y", "q")), _first(log, ("acc_z",)),
                         _first(log, ("wing_angle_meas", "wing_angle"))) if c is not None]
    if not chans:
        raise LogError(f"{log_path}: none of gyro_y/q, acc_z, wing_angle_meas/wing_angle "
                       "to process")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        products = stroke_products(log, strokes, chans)
    for w in caught:
        say(f"warning: {w.message}")
    summary["amplitudes"] = {c: float(products.waveforms[c].amplitude) for c in chans}
    compat = None
    if compatibility:
        from ornithopter.estimation.compatibility import data_compatibility
        from ornithopter.sensors import ImuSpec, validate_sensors

        need = ["x", "y", "z", "q0", "q1", "q2", "q3"]
        if any(n not in log for n in need):
            raise LogError(f"{log_path}: --compatibility needs position (x y z) and attitude "
                           "(q0..q3) reference channels")
        imus = [s for s in validate_sensors(veh) if isinstance(s, ImuSpec)]
        noise = ({"gyro_noise": imus[0].gyro.noise, "acc_noise": imus[0].accel.noise}
                 if imus else {})
        res = data_compatibility(log, vehicle=veh, estimate=("gyro_bias", "acc_bias", "delay"),
                                 **noise)
        compat = {n: {"estimate": float(v), "std_error": float(e)}
                  for n, v, e in zip(res.names, res.theta, res.std_error, strict=True)}
        compat["residual_rms"] = {k: v.tolist() for k, v in res.noise_std.items()}
        summary["compatibility"] = {"gyro_bias": res.gyro_bias.tolist(),
                                    "acc_bias": res.acc_bias.tolist(), "imu_delay": res.delay}
    # write
    out.mkdir(parents=True, exist_ok=True)
    if compat is not None:
        atomic_write_text(out / "compatibility.json", json.dumps(compat, indent=2) + "\n")
    processed = log.with_channels(new, units=units)
    orn.write_log(processed, out / "processed.parquet")
    rows = np.column_stack([strokes.t_start[:-1], strokes.t_start[1:], strokes.period,
                            strokes.frequency, strokes.valid.astype(float)])
    atomic_write_text(out / "strokes.csv",
                 _csv(["t_start", "t_end", "period", "frequency", "valid"], rows))
    cm = np.column_stack([products.cycle_means[chans[0]].t_mid]
                         + [np.asarray(products.cycle_means[c].value, float) for c in chans])
    atomic_write_text(out / "cycle_means.csv", _csv(["t_mid", *chans], cm))
    if figures:
        from ornithopter.report.process_plots import (
            plot_attitude_vs_truth,
            plot_phase_averages,
            plot_spectra,
        )

        plot_phase_averages(products, chans, labels={
            c: f"{c} [{log.units.get(c, '')}]" for c in chans}, path=out / "phase_averages.png")
        spectra = {}
        for c in chans:
            m = np.isfinite(np.asarray(log[c], dtype=float))
            tc, xc = t[m], np.asarray(log[c], float)[m]
            dt = float(np.median(np.diff(tc)))
            if np.max(np.abs(np.diff(tc) - dt)) > 1e-3 * dt:
                # gaps or jitter: the FFT needs a uniform grid
                grid = tc[0] + dt * np.arange(int(np.floor((tc[-1] - tc[0]) / dt)) + 1)
                xc = np.interp(grid, tc, xc)
                say(f"warning: {c} is not uniformly sampled; its spectrum is of the linear "
                    f"interpolant on a {1.0 / dt:.6g} Hz grid")
            spectra[c] = amplitude_spectrum(xc, 1.0 / dt, unit=log.units.get(c, ""))
        plot_spectra(spectra, flap_frequency=summary["flap_frequency_hz"],
                     path=out / "spectra.png")
        if est is not None and all(f"q{i}" in log for i in range(4)):
            rows_imu = np.isfinite(new["q0_est"])
            qt = np.column_stack([log[f"q{i}"] for i in range(4)])[rows_imu]
            plot_attitude_vs_truth(t[rows_imu], quat_to_euler(est.q), quat_to_euler(qt),
                                   label=f"{method} ({est.reference} reference)",
                                   path=out / "attitude.png")
        summary["figures"] = sorted(p.name for p in out.glob("*.png"))
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    return summary


def register(app: typer.Typer) -> None:
    @app.command(epilog=_EPILOG)
    def process(
        log: Path = typer.Argument(..., help="Flight log (.csv, .parquet, .h5, .mat, .ulg)."),
        out: Path = typer.Option(..., "--out", "-o", help="Output folder (created)."),
        columns: str | None = typer.Option(
            None, "--columns", help="Column map TOML for a foreign log (or a shipped name)."),
        vehicle: Path | None = typer.Option(
            None, "--vehicle", help="Vehicle TOML (magnetic field, IMU); default embedded."),
        method: str = typer.Option("mekf", "--method", help="Attitude: mekf or complementary."),
        figures: bool = typer.Option(True, "--figures/--no-figures", help="Write figures."),
        compatibility: bool = typer.Option(
            False, "--compatibility",
            help="Data compatibility against the log's x y z / q0..q3 references: IMU biases "
                 "and time skew (compatibility.json)."),
    ) -> None:
        """Detect strokes, phase-average, estimate attitude and write figures for LOG."""
        summary = run_process(log, out, columns=columns, vehicle=vehicle, method=method,
                              figures=figures, compatibility=compatibility)
        msg = (f"{summary['n_strokes']} strokes at {summary['flap_frequency_hz']:.3f} Hz "
               f"({summary['stroke_method']}); wrote {out}")
        if "attitude_rms_error_deg" in summary:
            msg += f"; attitude RMS error {summary['attitude_rms_error_deg']:.2f} deg"
        typer.echo(msg)
