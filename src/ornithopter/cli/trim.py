"""``ornithopter trim``: the periodic trim of steady mean flight (SPEC §7)."""

from __future__ import annotations

import json
from pathlib import Path

import typer

_LOG_SUFFIXES = (".csv", ".parquet", ".h5", ".hdf5", ".mat")


def trim_summary(tr) -> dict:
    """A JSON-able summary of a PeriodicTrim."""
    return {
        "airspeed": tr.airspeed, "climb": tr.climb, "turn_rate": tr.turn_rate,
        "controls": dict(tr.controls), "period": tr.period, "frequency": tr.frequency,
        "residual_norm": tr.residual.norm, "residual": tr.residual.as_dict(),
        "iterations": tr.iterations, "mean_airspeed": tr.mean_airspeed,
        "mean_climb": tr.mean_climb, "state_names": None, "state0": tr.state0.tolist(),
        "symmetric": tr.symmetric, "segments": tr.segments, "n_steps": tr.n_steps,
        "wall_time": tr.wall_time,
    }


def _write_json(path: Path, data: dict) -> None:
    from ornithopter.data.io._raw import atomic_write

    atomic_write(path, lambda tmp: tmp.write_text(json.dumps(data, indent=2) + "\n"))


def register(app: typer.Typer) -> None:
    @app.command()
    def trim(
        airspeed: float | None = typer.Option(None, "--airspeed",
                                              help="Stroke-mean airspeed [m/s] (default 8)."),
        climb: float = typer.Option(0.0, "--climb", help="Mean flight-path angle [rad]."),
        turn_rate: float = typer.Option(0.0, "--turn-rate", help="Turn rate [rad/s]."),
        segments: int = typer.Option(1, "--segments",
                                     help="Shooting segments per stroke (multiple shooting)."),
        n_steps: int = typer.Option(128, "--n-steps", help="RK4 steps per stroke."),
        full: bool = typer.Option(False, "--full",
                                  help="Solve the full (not symmetric) problem."),
        density: float | None = typer.Option(None, "--density",
                                             help="Frozen air density [kg/m^3]."),
        vehicle: Path | None = typer.Option(None, "--vehicle", help="Vehicle TOML file."),
        out: Path | None = typer.Option(
            None, "--out", "-o",
            help="Write the orbit log here (.csv, .parquet, .h5, .mat) and a JSON summary "
                 "beside it (same name, .json)."),
    ) -> None:
        """Find the periodic trim (stroke-synchronous orbit) of steady flight.

        Prints the controls, the stroke period and the residual.

        Examples:

          ornithopter trim

          ornithopter trim --airspeed 9 --climb 0.03 --out trim.parquet

          ornithopter trim --turn-rate 0.3 --segments 4
        """
        from ornithopter.data import write_log
        from ornithopter.errors import ModelError
        from ornithopter.linear.periodic_trim import trim as run_trim
        from ornithopter.sim import FlightModel
        from ornithopter.vehicle import load_vehicle

        if out is not None:
            if out.suffix.lower() not in _LOG_SUFFIXES:
                raise ModelError(f"--out must end in {', '.join(_LOG_SUFFIXES)}, "
                                 f"got {out.name!r}")
            if not out.parent.exists():
                raise ModelError(f"output folder {str(out.parent)!r} does not exist")
        model = FlightModel(load_vehicle(vehicle), density=density)
        tr = run_trim(model, airspeed=airspeed, climb=climb, turn_rate=turn_rate,
                      segments=segments, n_steps=n_steps,
                      symmetric=False if full or turn_rate != 0.0 else None)
        typer.echo(f"periodic trim at {tr.airspeed:g} m/s, climb {tr.climb:g} rad, "
                   f"turn rate {tr.turn_rate:.4g} rad/s ({tr.iterations} iterations, "
                   f"{tr.wall_time:.2f} s)")
        for k, v in tr.controls.items():
            typer.echo(f"  {k:<10s} {v:+.6f}")
        typer.echo(f"  period     {tr.period:.6f} s  (flapping {tr.frequency:.4f} Hz)")
        typer.echo(f"  residual   {tr.residual.norm:.3e}")
        if out is not None:
            write_log(tr.orbit, out)
            summary = trim_summary(tr)
            summary["state_names"] = list(model.state_names)
            _write_json(out.with_suffix(".json"), summary)
            typer.echo(f"wrote {out} and {out.with_suffix('.json')}")
