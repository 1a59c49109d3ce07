"""``ornithopter batch montecarlo|sweep|identify``: batch runs on Dask (resumable, Parquet)."""

from __future__ import annotations

from pathlib import Path

import typer

batch_app = typer.Typer(
    name="batch",
    help="Batch runs on Dask: Monte Carlo, stability sweeps, identification of a folder.\n\n"
         "Results go to OUT/parts/*.parquet as items finish and to OUT/results.parquet; a "
         "rerun with the same options skips finished items. A local cluster (loopback, one "
         "thread per worker) is started unless --scheduler names an existing one.\n\n"
         "Examples:\n\n"
         "  ornithopter batch sweep --airspeed 6:10:5 -o sweep\n\n"
         "  ornithopter batch montecarlo --help",
    no_args_is_help=True,
    add_completion=False,
    rich_markup_mode=None,
)

_OUT = typer.Option(..., "--out", "-o", help="Output folder (created; reruns resume it).")
_SCHED = typer.Option(None, "--scheduler", help="Address of an existing Dask scheduler, "
                      "e.g. tcp://10.0.0.5:8786 (default: a local cluster).")
_WORKERS = typer.Option(None, "--workers", help="Workers of the local cluster "
                        "(default: the CPU count).")
_SEED = typer.Option(0, "--seed", help="Master seed (items spawn theirs from it).")
_SERIAL = typer.Option(False, "--serial", help="Run in this process without Dask.")
_NO_RESUME = typer.Option(False, "--no-resume", help="Run every item again.")


def parse_grid(text: str, name: str) -> list[float]:
    """``"6,7,8"`` or ``"START:STOP:COUNT"`` (inclusive, evenly spaced) -> floats."""
    import numpy as np

    from ornithopter.errors import ModelError

    try:
        if ":" in text:
            a, b, n = text.split(":")
            count = int(n)
            if count < 1:
                raise ValueError
            return [float(v) for v in np.linspace(float(a), float(b), count)]
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise ModelError(f"{name} must be comma-separated numbers or START:STOP:COUNT, "
                         f"got {text!r}") from None


def _run(plan, *, out: Path, scheduler, workers, serial: bool, resume: bool) -> None:
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    from ornithopter.batch import run_batch

    with Progress("[progress.description]{task.description}", BarColumn(),
                  MofNCompleteColumn(), TimeElapsedColumn(), transient=True) as bar:
        task = bar.add_task(f"{plan.kind} (starting workers)", total=len(plan.items))

        def progress(done: int, total: int) -> None:
            bar.update(task, completed=len(plan.items) - total + done,
                       description=plan.kind)

        try:
            res = run_batch(plan, out=out, scheduler=scheduler, workers=workers,
                            serial=serial, resume=resume, progress=progress)
        except KeyboardInterrupt as exc:
            typer.echo(f"interrupted: {exc}; rerun the same command to resume", err=True)
            raise typer.Exit(code=130) from None
    typer.echo(f"{plan.kind}: {res.n_items} items, {res.n_run} run, {res.n_skipped} already "
               f"done, {res.n_failed} failed, {res.wall_time:.1f} s -> {out / 'results.parquet'}")
    if res.n_failed:
        for _, row in res.failed.head(5).iterrows():
            typer.echo(f"  item {row['index']}: {row['error_type']}: {row['error_message']}",
                       err=True)


@batch_app.command("montecarlo")
def montecarlo_cmd(
    n: int = typer.Argument(..., help="Number of dispersed flights."),
    out: Path = _OUT,
    disperse: list[str] = typer.Option(
        [], "--disperse", "-d",
        help="PATH=normal:SCALE or PATH=uniform:SCALE (SCALE% relative), repeatable; PATH "
             "in the vehicle file, e.g. bodies.fuselage.mass, bodies.fuselage.com[0], "
             "surfaces.tail.cn_alpha, actuators.flap_drive.time_constant."),
    duration: float = typer.Option(2.0, "--duration", help="Flight time [s]."),
    dt: float = typer.Option(1e-3, "--dt", help="Integration step [s]."),
    airspeed: float = typer.Option(8.0, "--airspeed", help="Initial airspeed [m/s]."),
    turbulence: float = typer.Option(0.0, "--turbulence",
                                     help="Dryden turbulence: wind at 20 ft [m/s] (0: none)."),
    gust: float = typer.Option(0.0, "--gust", help="Vertical 1-cos gust amplitude [m/s]."),
    vehicle: Path | None = typer.Option(None, "--vehicle", help="Vehicle TOML file."),
    no_sensors: bool = typer.Option(False, "--no-sensors", help="Do not simulate sensors."),
    trimmed: bool = typer.Option(False, "--trimmed", help="Start on the nominal vehicle's "
                                 "periodic trim at --airspeed (state and controls)."),
    scheduler: str | None = _SCHED, workers: int | None = _WORKERS, seed: int = _SEED,
    serial: bool = _SERIAL, no_resume: bool = _NO_RESUME,
) -> None:
    """Monte Carlo: open-loop flights of a dispersed vehicle with gusts and sensor noise.

    Examples:

      ornithopter batch montecarlo 200 --out mc -d bodies.fuselage.mass=normal:5% --trimmed

      ornithopter batch montecarlo 50 --out mc2 -d bodies.fuselage.com[0]=uniform:0.01 --gust 1

      ornithopter batch montecarlo 1000 --out mc --scheduler tcp://cluster:8786 --seed 7
    """
    from ornithopter.batch import Dispersion, montecarlo_plan

    plan = montecarlo_plan(n, vehicle=vehicle, dispersions=[Dispersion.parse(d)
                                                            for d in disperse],
                           duration=duration, dt=dt, airspeed=airspeed,
                           turbulence=turbulence, gust=gust, sensors=not no_sensors,
                           trimmed=trimmed, seed=seed)
    _run(plan, out=out, scheduler=scheduler, workers=workers, serial=serial,
         resume=not no_resume)


@batch_app.command("sweep")
def sweep_cmd(
    out: Path = _OUT,
    airspeed: str = typer.Option(..., "--airspeed",
                                 help="Airspeeds [m/s]: 6,7,8 or START:STOP:COUNT."),
    frequency: str | None = typer.Option(
        None, "--frequency", help="Flapping frequencies [Hz] (the climb angle is solved for "
        "each); default: level flight."),
    com: str = typer.Option("0", "--com", help="Forward composite-CoM shifts [m]."),
    n_steps: int = typer.Option(200, "--n-steps", help="RK4 steps per stroke of the trim."),
    vehicle: Path | None = typer.Option(None, "--vehicle", help="Vehicle TOML file."),
    scheduler: str | None = _SCHED, workers: int | None = _WORKERS, seed: int = _SEED,
    serial: bool = _SERIAL, no_resume: bool = _NO_RESUME,
) -> None:
    """Stability sweep: periodic trim and Floquet spectral radius over a grid.

    Examples:

      ornithopter batch sweep --airspeed 6:10:5 --frequency 3.5:4.5:3 --com -0.01,0,0.01 -o sw

      ornithopter batch sweep --airspeed 7,8 --out sweep --workers 2
    """
    from ornithopter.batch import sweep_plan

    plan = sweep_plan(airspeeds=parse_grid(airspeed, "--airspeed"),
                      frequencies=None if frequency is None else parse_grid(frequency,
                                                                            "--frequency"),
                      com_shifts=parse_grid(com, "--com"), vehicle=vehicle, n_steps=n_steps,
                      seed=seed)
    _run(plan, out=out, scheduler=scheduler, workers=workers, serial=serial,
         resume=not no_resume)


@batch_app.command("identify")
def identify_cmd(
    folder: Path = typer.Argument(..., help="Folder of logs (.csv .parquet .h5 .mat .ulg)."),
    out: Path = _OUT,
    output: str = typer.Option("qdot", "--output", help="Response channel (Xdot: smoothed "
                               "derivative of X when absent)."),
    regressors: str = typer.Option("alpha,q,elevator", "--regressors",
                                   help="Comma-separated regressor channels (a*b products)."),
    method: str = typer.Option("stepwise", "--method", help="stepwise or lesq."),
    pattern: str = typer.Option("*", "--pattern", help="Glob of the file names."),
    columns: str | None = typer.Option(None, "--columns", help="Column map for foreign logs."),
    scheduler: str | None = _SCHED, workers: int | None = _WORKERS, seed: int = _SEED,
    serial: bool = _SERIAL, no_resume: bool = _NO_RESUME,
) -> None:
    """Identify every log in a folder (equation error: stepwise/PSE or least squares).

    Examples:

      ornithopter batch identify flights/ --out ident --output qdot --regressors alpha,q,elevator

      ornithopter batch identify flights/ --out ident --method lesq --regressors 1,alpha,q
    """
    from ornithopter.batch import identify_plan

    plan = identify_plan(folder, output=output,
                         regressors=[r.strip() for r in regressors.split(",") if r.strip()],
                         method=method, pattern=pattern, columns=columns, seed=seed)
    _run(plan, out=out, scheduler=scheduler, workers=workers, serial=serial,
         resume=not no_resume)


def register(app: typer.Typer) -> None:
    app.add_typer(batch_app, name="batch")
