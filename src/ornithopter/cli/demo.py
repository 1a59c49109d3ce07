"""``ornithopter demo``: the end-to-end job (:mod:`ornithopter.pipeline`) and its report."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import typer

_HELP = """Run the end-to-end job on the embedded default vehicle: mass properties over the
stroke, a simulated flight test (multisines, gusts, sensor noise), data processing,
identification, periodic trim, LTP/Floquet analysis, LQR and periodic LQR, closed-loop
nonlinear simulation; writes OUT/report.html (self-contained) and OUT/flight_test.parquet.

With --log, only processing and identification run, on your log.

Examples:

  ornithopter demo --out results

  ornithopter demo --quick --out /tmp/demo

  ornithopter demo --log my_flight.csv --out results_mine
"""


def register(app: typer.Typer) -> None:
    @app.command(help=_HELP)
    def demo(
        out: Path = typer.Option(Path("results"), "--out", "-o",
                                 help="Output folder (created if missing)."),
        quick: bool = typer.Option(False, "--quick",
                                   help="The short version (about 30 s; used in tests)."),
        log: Path | None = typer.Option(None, "--log",
                                        help="Process and identify this flight log instead."),
        vehicle: Path | None = typer.Option(None, "--vehicle", help="Vehicle TOML file."),
        seed: int = typer.Option(0, "--seed", help="Seed of turbulence and sensor noise."),
    ) -> None:
        from rich.console import Console
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        from ornithopter.errors import ModelError
        from ornithopter.pipeline import STAGES, run_pipeline
        from ornithopter.report.html import write_report

        if out.exists() and not out.is_dir():
            raise ModelError(f"--out {str(out)!r} exists and is not a folder")
        if log is not None and not log.is_file():
            raise ModelError(f"--log {str(log)!r} is not a file")
        if seed < 0:
            raise ModelError("--seed must be >= 0")
        err = Console(stderr=True)
        keys = [k for k, _ in STAGES]
        with Progress(TextColumn("{task.description:<58}"), BarColumn(),
                      TextColumn("{task.percentage:>3.0f}%"), TimeElapsedColumn(),
                      console=err, transient=False) as bar:
            overall = bar.add_task("end-to-end job", total=len(keys))
            tasks: dict[str, int] = {}

            def progress(key: str, title: str, frac: float) -> None:
                if key not in tasks:
                    tasks[key] = bar.add_task(f"  {title}", total=1.0)
                bar.update(tasks[key], completed=frac)
                bar.update(overall, completed=keys.index(key) + frac)

            try:
                result = run_pipeline(vehicle, log=log, quick=quick, seed=seed,
                                      progress=progress)
            except KeyboardInterrupt:
                # nothing has been written yet: the outputs are created only at the end
                typer.echo("error: interrupted (no outputs written)", err=True)
                raise typer.Exit(code=130) from None
        # everything is written to a temporary folder next to OUT, then moved into place,
        # so an interrupted run (Ctrl-C) leaves no partial outputs
        out.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(dir=out, prefix=".demo-"))
        interrupted = False
        try:
            flight = result.value("flight")
            written = []
            if flight is not None:
                from ornithopter.data import write_log

                write_log(flight.log, tmp / "flight_test.parquet")
                written.append("flight_test.parquet")
            write_report(result, tmp / "report.html")
            written.append("report.html")
            for name in written:
                os.chmod(tmp / name, 0o644)
                os.replace(tmp / name, out / name)
        except KeyboardInterrupt:
            interrupted = True
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        if interrupted:
            typer.echo("error: interrupted while writing; no partial outputs left", err=True)
            raise typer.Exit(code=130)
        for s in result.stages:
            if s.status != "ok":
                typer.echo(f"{s.status}: {s.title}: {s.message}", err=True)
        typer.echo(f"wrote {out / 'report.html'} ({len(result.stages)} stages, "
                   f"{sum(s.ok for s in result.stages)} ok, {result.seconds:.1f} s)")
