"""``ornithopter linearize``: LTP model along the trim, Floquet multipliers (SPEC §7)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import typer


def register(app: typer.Typer) -> None:
    @app.command()
    def linearize(
        airspeed: float | None = typer.Option(None, "--airspeed",
                                              help="Trim airspeed [m/s] (default 8)."),
        climb: float = typer.Option(0.0, "--climb", help="Mean flight-path angle [rad]."),
        turn_rate: float = typer.Option(0.0, "--turn-rate", help="Turn rate [rad/s]."),
        density: float | None = typer.Option(
            None, "--density",
            help="Frozen air density [kg/m^3] (makes altitude a neutral direction)."),
        n_t: int = typer.Option(128, "--n-t", help="LTP samples per stroke."),
        vehicle: Path | None = typer.Option(None, "--vehicle", help="Vehicle TOML file."),
        plot: Path | None = typer.Option(None, "--plot",
                                         help="Draw the multipliers on the unit circle "
                                              "(.png, .pdf, .svg)."),
    ) -> None:
        """Linearize along the periodic trim; print Floquet multipliers and averaged eigenvalues.

        Examples:

          ornithopter linearize

          ornithopter linearize --density 1.2 --plot multipliers.png
        """
        from rich.console import Console
        from rich.table import Table

        from ornithopter.linear import floquet
        from ornithopter.linear.linearization import linearize as run_linearize
        from ornithopter.linear.linearization import neutral_directions
        from ornithopter.linear.periodic_trim import trim as run_trim
        from ornithopter.sim import FlightModel
        from ornithopter.vehicle import load_vehicle

        if plot is not None:
            from ornithopter.report.vehicle_plot import check_figure_path

            check_figure_path(plot)
        model = FlightModel(load_vehicle(vehicle), density=density)
        tr = run_trim(model, airspeed=airspeed, climb=climb, turn_rate=turn_rate,
                      n_steps=n_t)
        ltp = run_linearize(model, tr, n_t=n_t)
        nd = neutral_directions(model, tr, ltp)
        fl = floquet(ltp, neutral=nd, neutral_tol=1e-4, n_steps=max(2 * n_t, 256))
        names = {m.index: m.name for m in fl.neutral}
        console = Console(width=110)
        console.print(f"trim: {tr.airspeed:g} m/s, period {tr.period:.5f} s, controls "
                      + ", ".join(f"{k} {v:+.4f}" for k, v in tr.controls.items()))
        table = Table(title="Floquet multipliers (time at frozen period)")
        for col in ("#", "multiplier", "|μ|", "exponent [1/s]", "neutral"):
            table.add_column(col, justify="right")
        for i, (mu, ex) in enumerate(zip(fl.multipliers, fl.exponents, strict=True)):
            table.add_row(str(i), f"{mu.real:+.5f}{mu.imag:+.5f}j", f"{abs(mu):.5f}",
                          f"{ex.real:+.4f}{ex.imag:+.4f}j", names.get(i, ""))
        console.print(table)
        console.print(f"stable (non-neutral |μ| < 1): {fl.stable}; spectral radius "
                      f"{fl.spectral_radius:.5f}")
        lam = np.linalg.eigvals(ltp.averaged().A)
        lam = lam[np.argsort(-lam.real)]
        t2 = Table(title="averaged (time-mean) model eigenvalues")
        t2.add_column("λ [1/s]", justify="right")
        for val in lam:
            t2.add_row(f"{val.real:+.4f}{val.imag:+.4f}j")
        console.print(t2)
        if plot is not None:
            from ornithopter.report.floquet_plot import plot_multipliers

            plot_multipliers(fl, averaged_eigenvalues=lam, path=plot)
            typer.echo(f"wrote {plot}")
