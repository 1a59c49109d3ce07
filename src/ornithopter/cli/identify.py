"""``ornithopter identify``: actuator, tail or wing identification from a log."""

from __future__ import annotations

from pathlib import Path

import typer

_TARGETS = ("actuator", "tail", "wing")
_BALANCE = ("alpha", "beta", "airspeed", "CX", "CY", "CZ", "Cl", "Cm", "Cn")


def _tunnel_from_log(log, vehicle):
    """WindTunnelData from a log with balance channels (alpha, beta, airspeed, CX..Cn)."""
    import numpy as np

    from ornithopter.errors import IdentificationError
    from ornithopter.sysid.workflows.wind_tunnel import WindTunnelData

    missing = [c for c in _BALANCE if c not in log]
    if missing:
        raise IdentificationError(f"a tail log needs the balance channels {missing} "
                                  "(or pass LOG = 'simulate')")
    C = np.column_stack([log[c] for c in _BALANCE[3:]])
    if not np.all(np.isfinite(C)):
        raise IdentificationError("balance channels must be finite")
    ref = vehicle.reference
    return WindTunnelData(
        alpha=np.asarray(log["alpha"]), beta=np.asarray(log["beta"]),
        speed=np.asarray(log["airspeed"]), force=np.full((C.shape[0], 3), np.nan),
        moment=np.full((C.shape[0], 3), np.nan), coefficients=C,
        true_coefficients=np.full_like(C, np.nan),
        reference_area=float(ref.get("tail_area", 1.0)),
        reference_length=float(ref.get("tail_chord", 1.0)), reference_point=np.zeros(3),
        rho=1.225, surface="(log)", force_noise=float("nan"), moment_noise=float("nan"),
        seed=None)


def register(app: typer.Typer) -> None:
    @app.command()
    def identify(
        log_path: str = typer.Argument(
            ..., metavar="LOG",
            help="Flight log (.csv/.parquet/.h5/.mat/.ulg); for --target tail a log of "
                 "balance channels (alpha, beta, airspeed, CX..Cn) or 'simulate' for the "
                 "simulated wind tunnel."),
        target: str = typer.Option(..., "--target", help="actuator, tail or wing."),
        out: Path = typer.Option(..., "--out", "-o", help="Output folder (created)."),
        columns: Path | None = typer.Option(None, "--columns",
                                            help="Column map (TOML) for foreign logs."),
        vehicle: Path | None = typer.Option(None, "--vehicle", help="Vehicle TOML file."),
        tail_surface: str = typer.Option("tail", "--tail-surface",
                                         help="Tail model subtracted for --target wing."),
        harmonics: int = typer.Option(0, "--harmonics",
                                      help="Stroke-phase harmonics as wing candidates."),
        seed: int = typer.Option(0, "--seed", help="Balance-noise seed (tail 'simulate')."),
        plots: bool = typer.Option(True, "--plots/--no-plots", help="Write fit plots."),
    ) -> None:
        """Identify actuator, tail or wing models; print SIDPAC-style tables.

        Writes DIR/<target>.txt (the tables) and fit/residual plots DIR/<target>_*.png.

        Examples:

          ornithopter identify flight.parquet --target actuator --out ident/

          ornithopter identify simulate --target tail --out ident/

          ornithopter identify flight.csv --target wing --harmonics 2 --out ident/

          ornithopter identify px4.ulg --target actuator --columns px4.toml --out ident/
        """
        from ornithopter.errors import IdentificationError, LogError
        from ornithopter.vehicle import load_vehicle

        if target not in _TARGETS:
            raise IdentificationError(f"--target must be one of {', '.join(_TARGETS)}, "
                                      f"got {target!r}")
        if out.exists() and not out.is_dir():
            raise IdentificationError(f"--out {str(out)!r} exists and is not a folder")
        veh = load_vehicle(vehicle)
        log = None
        if not (target == "tail" and log_path == "simulate"):
            from ornithopter.data import read_log

            if not Path(log_path).exists():
                raise LogError(f"no such log file: {log_path!r}")
            log = read_log(log_path, columns=columns) if columns else read_log(log_path)
        out.mkdir(parents=True, exist_ok=True)
        figures = {}
        if target == "actuator":
            text, figures = _actuator(log, veh)
        elif target == "tail":
            from ornithopter.sysid.workflows.tail import identify_tail
            from ornithopter.sysid.workflows.wind_tunnel import wind_tunnel_sweep

            data = (wind_tunnel_sweep(veh, seed=seed) if log is None
                    else _tunnel_from_log(log, veh))
            ident = identify_tail(data)
            text = ident.table()
            if plots:
                from ornithopter.report.sysid_plots import plot_stepwise_fit

                for name, res in zip(ident.outputs, ident.results):
                    figures[f"tail_{name}"] = plot_stepwise_fit(res, data.coefficient(name),
                                                                name=name)
        else:
            from ornithopter.sim import FlightModel
            from ornithopter.sysid.workflows.wing import identify_wing

            ident = identify_wing(log, FlightModel(veh), tail=tail_surface or None,
                                  harmonics=harmonics)
            text = ident.table()
            if plots:
                from ornithopter.report.sysid_plots import plot_stepwise_fit

                for name, res in zip(ident.outputs, ident.results):
                    z = ident.loads.coefficients[:, ("CX", "CY", "CZ", "Cl", "Cm",
                                                     "Cn").index(name)]
                    figures[f"wing_{name}"] = plot_stepwise_fit(res, z, ident.loads.t,
                                                                xlabel="t [s]", name=name)
        from ornithopter.data.io._raw import atomic_write_text

        atomic_write_text(out / f"{target}.txt", text if text.endswith("\n") else text + "\n")
        if plots:
            from ornithopter.report.vehicle_plot import save_figure

            for name, fig in figures.items():
                save_figure(fig, out / f"{name}.png")
        typer.echo(text)
        typer.echo(f"wrote {out / f'{target}.txt'}"
                   + (f" and {len(figures)} plots" if plots and figures else ""))


def _actuator(log, veh):
    from ornithopter.errors import IdentificationError
    from ornithopter.sim import FlightModel
    from ornithopter.sysid.workflows.actuator import identify_drive, identify_servo

    model = FlightModel(veh)
    blocks, figures, errors = [], {}, []
    try:
        d = identify_drive(log)
        blocks.append(d.table())
        from ornithopter.report.sysid_plots import plot_drive_fit

        figures["actuator_drive"] = plot_drive_fit(d)
    except IdentificationError as exc:
        errors.append(f"drive: {exc}")
    for i, s in enumerate(model.actuators.servos):
        angle = model.servo_joint_channel(i)
        if s.input not in log or angle not in log:
            errors.append(f"{s.name}: no {s.input!r} / {angle!r} channels")
            continue
        try:
            r = identify_servo(log, command=s.input, angle=angle)
        except IdentificationError as exc:
            errors.append(f"{s.name}: {exc}")
            continue
        blocks.append(f"== {s.name} ==\n{r.table()}")
        from ornithopter.report.sysid_plots import plot_servo_fit

        figures[f"actuator_{s.name}"] = plot_servo_fit(r, name=s.name)
    if not blocks:
        raise IdentificationError("nothing identifiable in the log: " + "; ".join(errors))
    if errors:
        blocks.append("not identified: " + "; ".join(errors))
    return "\n\n".join(blocks), figures
