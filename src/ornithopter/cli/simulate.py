"""``ornithopter simulate``: fly the vehicle with designed inputs, gusts and sensor noise."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import typer

#: Hand-tuned cruise of the embedded default vehicle (constant throttle and tail); the
#: periodic trim (``ornithopter trim``) gives the exact one.
DEFAULT_CRUISE = {"throttle": 0.8, "elevator": -0.35, "rudder": 0.0, "airspeed": 8.0,
                  "pitch": 0.1}

_INPUT_KINDS = ("none", "doublet", "3211", "multisine")
_GUST_KINDS = ("none", "discrete", "dryden", "dryden-rotary")


def _parse_vector(text: str, name: str) -> np.ndarray:
    from ornithopter.errors import ModelError

    try:
        vals = [float(x) for x in text.split(",")]
    except ValueError:
        raise ModelError(f"{name} must be three comma-separated numbers, got {text!r}") from None
    if len(vals) != 3:
        raise ModelError(f"{name} must be three comma-separated numbers, got {text!r}")
    return np.array(vals)


def build_inputs(kind: str, *, model, duration: float, channel: str, amplitude: float,
                 start: float):
    """The ``inputs=`` mapping of :func:`ornithopter.simulate` for a named input kind."""
    from ornithopter.errors import ModelError
    from ornithopter.sim.inputs import Doublet, Input3211, design_multisines

    if kind == "none":
        return None
    if kind == "doublet":
        if channel not in model.input_names:
            raise ModelError(f"--channel must be one of {', '.join(model.input_names)}")
        return {channel: Doublet(amplitude=amplitude, width=0.5, start=start)}
    if kind == "3211":
        if channel not in model.input_names:
            raise ModelError(f"--channel must be one of {', '.join(model.input_names)}")
        return {channel: Input3211(amplitude=amplitude, unit=0.3, start=start)}
    if kind == "multisine":
        servos = model.input_names[1:]
        design = design_multisines(len(servos), duration, f_min=0.2, f_max=3.0,
                                   amplitude=amplitude,
                                   flap_frequency=model.vehicle.stroke.frequency)
        return {name: (lambda t, i=i: design(t)[..., i]) for i, name in enumerate(servos)}
    raise ModelError(f"unknown input kind {kind!r}")


def register(app: typer.Typer) -> None:
    @app.command()
    def simulate(
        out: Path = typer.Option(..., "--out", "-o",
                                 help="Output log (.csv, .parquet, .h5, .mat)."),
        duration: float = typer.Option(10.0, "--duration", help="Flight time [s]."),
        input: str = typer.Option(
            "none", "--input",
            help="doublet, 3211, multisine, none, or a log FILE with throttle/elevator/rudder."),
        channel: str = typer.Option("elevator", "--channel",
                                    help="Input excited by a doublet or 3211."),
        amplitude: float = typer.Option(0.1, "--amplitude", help="Input amplitude [rad or -]."),
        start: float = typer.Option(1.0, "--start", help="Start of a doublet or 3211 [s]."),
        gust: str = typer.Option(
            "none", "--gust",
            help="none, discrete (1-cos), dryden, or dryden-rotary (with the rotary gusts)."),
        gust_amplitude: float = typer.Option(1.0, "--gust-amplitude",
                                             help="1-cos peak or 20 ft wind [m/s]."),
        wind: str = typer.Option("0,0,0", "--wind", help="Constant wind N,E,D [m/s]."),
        seed: int = typer.Option(0, "--seed", help="Seed of turbulence and sensor noise."),
        dt: float = typer.Option(1e-3, "--dt", help="Integration step [s]."),
        vehicle: Path | None = typer.Option(None, "--vehicle", help="Vehicle TOML file."),
        throttle: float = typer.Option(DEFAULT_CRUISE["throttle"], "--throttle"),
        elevator: float = typer.Option(DEFAULT_CRUISE["elevator"], "--elevator",
                                       help="Baseline tail pitch command [rad]."),
        rudder: float = typer.Option(DEFAULT_CRUISE["rudder"], "--rudder",
                                     help="Baseline tail roll command [rad]."),
        airspeed: float = typer.Option(DEFAULT_CRUISE["airspeed"], "--airspeed",
                                       help="Initial airspeed [m/s]."),
        pitch: float = typer.Option(DEFAULT_CRUISE["pitch"], "--pitch",
                                    help="Initial pitch angle [rad]."),
        no_sensors: bool = typer.Option(False, "--no-sensors", help="Omit sensor channels."),
    ) -> None:
        """Simulate a flight and write its log (true states, sensors, loads, torques).

        Examples:

          ornithopter simulate --duration 10 --input multisine --gust dryden --out flight.parquet

          ornithopter simulate --input doublet --channel elevator --amplitude 0.1 --out d.csv
        """
        from rich.progress import Progress

        from ornithopter.aero.wind import (
            constant_wind,
            discrete_gust,
            dryden_rotary_turbulence,
            dryden_turbulence,
        )
        from ornithopter.data import write_log
        from ornithopter.errors import ModelError
        from ornithopter.sim import FlightModel, simulate
        from ornithopter.vehicle import load_vehicle

        if out.suffix.lower() not in (".csv", ".parquet", ".h5", ".hdf5", ".mat"):
            raise ModelError(f"--out must end in .csv, .parquet, .h5 or .mat, got {out.name!r}")
        if not out.parent.exists():
            raise ModelError(f"output folder {str(out.parent)!r} does not exist")
        if gust not in _GUST_KINDS:
            raise ModelError(f"--gust must be one of {', '.join(_GUST_KINDS)}, got {gust!r}")
        model = FlightModel(load_vehicle(vehicle))
        if input in _INPUT_KINDS:
            inputs = build_inputs(input, model=model, duration=duration, channel=channel,
                                  amplitude=amplitude, start=start)
        else:
            path = Path(input)
            if not path.exists():
                raise ModelError(f"--input: {input!r} is neither {', '.join(_INPUT_KINDS)} "
                                 "nor an existing log file")
            inputs = path
        w = constant_wind(_parse_vector(wind, "--wind"))
        if gust == "discrete":
            w = discrete_gust(amplitude=gust_amplitude, gradient_distance=5.0,
                              airspeed=airspeed, start=start, duration=duration, dt=dt) + w
        elif gust == "dryden":
            w = dryden_turbulence(airspeed=airspeed, duration=duration, dt=dt, seed=seed,
                                  altitude=10.0, wind_20ft=gust_amplitude) + w
        elif gust == "dryden-rotary":
            span = model.vehicle.reference.get("span")
            if span is None:
                raise ModelError("--gust dryden-rotary needs the vehicle's reference span")
            w = dryden_rotary_turbulence(airspeed=airspeed, span=float(span),
                                         duration=duration, dt=dt, seed=seed, altitude=10.0,
                                         wind_20ft=gust_amplitude).field + w
        controls = {"throttle": throttle, "elevator": elevator, "rudder": rudder}
        controls = {k: v for k, v in controls.items() if k in model.input_names}
        x0 = model.initial_state(airspeed=airspeed, pitch=pitch, throttle=throttle,
                                 servo_u=[controls.get(s.input, 0.0)
                                          for s in model.actuators.servos])
        with Progress(transient=True) as bar:
            task = bar.add_task("simulating", total=1.0)
            log = simulate(model, duration, inputs, controls=controls, x0=x0, dt=dt,
                           wind=w, seed=seed, sensors=not no_sensors,
                           progress=lambda f: bar.update(task, completed=f))
        write_log(log, out)
        typer.echo(f"wrote {out} ({len(log)} samples, {len(log.channels)} channels)")
