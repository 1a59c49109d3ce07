"""``ornithopter control``: design feedback about the periodic trim, fly it in closed loop on
the nonlinear model, print the LTI-vs-LTP comparison table and write the response plots."""

from __future__ import annotations

import json
from pathlib import Path

import typer

_DESIGNS = ("lqr", "periodic", "filtered", "periodic_lqg")


def register(app: typer.Typer) -> None:
    @app.command()
    def control(
        design: str = typer.Option("periodic", "--design",
                                   help="Design to fly and plot: lqr | periodic | filtered | "
                                        "periodic_lqg (output feedback on the avionics; "
                                        "the table always compares all four)."),
        axes: str = typer.Option("auto", "--axes",
                                 help="Controlled axes: auto (longitudinal for the symmetric "
                                      "trim) | longitudinal | full (adds roll, sideslip, yaw, "
                                      "heading and the rudder; starts with a lateral "
                                      "perturbation too)."),
        out: Path = typer.Option(..., "--out", "-o", help="Output folder (created)."),
        airspeed: float | None = typer.Option(None, "--airspeed",
                                              help="Trim airspeed [m/s] (default 8)."),
        samples: int = typer.Option(20, "--samples",
                                    help="Controller samples per stroke (divides 100)."),
        delay_steps: int = typer.Option(1, "--delay-steps",
                                        help="Computation delay in steps of T/100."),
        strokes: int = typer.Option(12, "--strokes", help="Closed-loop flight [strokes]."),
        gust: float = typer.Option(0.0, "--gust",
                                   help="Peak of a 1-cosine updraft gust [m/s] (0: none)."),
        dispersions: int = typer.Option(0, "--dispersions",
                                        help="Fly N models with the tail plate's coefficients "
                                             "dispersed by their wind-tunnel Cramer-Rao "
                                             "bounds."),
        vehicle: Path | None = typer.Option(None, "--vehicle", help="Vehicle TOML file."),
        seed: int = typer.Option(0, "--seed", help="Random seed."),
    ) -> None:
        """Design LQR (averaged model), periodic LQR (lifted LTP), stroke-filtered LQR and
        periodic LQG (periodic LQR + periodic Kalman filter on the gyro, accelerometer and
        magnetometer), fly them on the nonlinear model from a perturbed trim state, compare
        them.

        Writes DIR/closed_loop.png, DIR/multipliers.png and DIR/control.json.

        Examples:

          ornithopter control --design periodic --out results/

          ornithopter control --design lqr --gust 1.5 --strokes 20 --out gust/

          ornithopter control --design periodic_lqg --axes full --out lateral/
        """
        import numpy as np

        from ornithopter.errors import ModelError

        if design not in _DESIGNS:
            raise ModelError(f"--design must be one of {', '.join(_DESIGNS)}, got {design!r}")
        if axes not in ("auto", "longitudinal", "full"):
            raise ModelError(f"--axes must be auto, longitudinal or full, got {axes!r}")
        if samples < 2 or 100 % samples:
            raise ModelError(f"--samples must divide 100 (the trim grid), got {samples}")
        if delay_steps < 0 or delay_steps >= 100 // samples:
            raise ModelError(f"--delay-steps must be in [0, {100 // samples}), got {delay_steps}")
        if strokes < 2:
            raise ModelError(f"--strokes must be at least 2, got {strokes}")
        if dispersions < 0:
            raise ModelError(f"--dispersions must be non-negative, got {dispersions}")
        if out.exists() and not out.is_dir():
            raise ModelError(f"--out {str(out)!r} exists and is not a folder")
        from ornithopter.aero.wind import discrete_gust
        from ornithopter.control.design import (
            BRYSON,
            compare_flight_designs,
            disperse_robustness,
            tail_cramer_rao,
        )
        from ornithopter.control.design import design as make_design
        from ornithopter.data.io._raw import atomic_write
        from ornithopter.linear.linearization import linearize
        from ornithopter.linear.periodic_trim import trim as run_trim
        from ornithopter.report.control_plots import (
            plot_closed_loop_responses,
            plot_multipliers_comparison,
            save_figure,
        )
        from ornithopter.sim import FlightModel
        from ornithopter.vehicle import load_vehicle

        model = FlightModel(load_vehicle(vehicle))
        typer.echo("trimming ...")
        tr = run_trim(model, airspeed=airspeed, n_steps=100)
        ltp = linearize(model, tr)
        tau = delay_steps * tr.period / 100
        designs = [make_design(model, tr, ltp, k, samples_per_stroke=samples, delay=tau,
                               axes=axes) for k in _DESIGNS]
        wind = None
        if gust != 0.0:
            wind = discrete_gust(amplitude=gust, gradient_distance=2.0,
                                 airspeed=tr.mean_airspeed, start=2 * tr.period,
                                 duration=(strokes + 1) * tr.period, dt=tr.period / 100)
        typer.echo(f"flying {len(designs)} designs for {strokes} strokes ...")
        dx0 = None
        if any("rudder" in d.feedback.inputs for d in designs):
            from ornithopter.sim.closed_loop import reduced_names

            names = reduced_names(model)
            dx0 = np.zeros(len(names))
            for key, val in (("w", 1.0), ("att_y", 0.1), ("v", 1.0), ("att_x", 0.1),
                             ("r", 0.3)):
                dx0[names.index(key)] = val
        rows, runs = compare_flight_designs(model, tr, designs, strokes=strokes, wind=wind,
                                            seed=seed, dx0=dx0)
        open_r = designs[0].open_loop_radius
        typer.echo(f"trim {tr.mean_airspeed:.2f} m/s, T = {tr.period:.4f} s; controller "
                   f"{samples / tr.period:.1f} Hz, delay {tau * 1e3:.2f} ms; open-loop "
                   f"spectral radius {open_r:.4f}")
        head = (f"{'design':<13s}{'stable':>7s}{'rho':>8s}{'cost':>9s}{'GMs[dB]':>8s}"
                f"{'GM[dB]':>8s}{'PM[deg]':>9s}{'decay':>8s}{'final':>10s}{'sat':>6s}")
        typer.echo(head)
        typer.echo("  GMs: sampled periodic loop, one plant input at a time; GM, PM: the "
                   "mean state-feedback gain on the averaged model")
        for r in rows:
            typer.echo(f"{r.kind:<13s}{'yes' if r.stable_linear else 'no':>7s}"
                       f"{r.spectral_radius:8.4f}{r.cost:9.3f}"
                       f"{r.sampled_gain_margin_db:8.1f}{r.gain_margin_db:8.1f}"
                       f"{r.phase_margin_deg:9.1f}{r.decay_per_stroke:8.3f}"
                       f"{r.final_error:10.2e}{r.saturation:6.2f}")
        result = {"trim": {"airspeed": tr.mean_airspeed, "period": tr.period,
                           "controls": dict(tr.controls)},
                  "samples_per_stroke": samples, "delay": tau, "gust": gust, "axes": axes,
                  "open_loop_radius": open_r,
                  "designs": [r.__dict__ for r in rows]}
        if dispersions:
            ident = tail_cramer_rao(model.vehicle, seed=seed)
            std = ident.std(["tail.cn_alpha", "tail.cd90"])  # cd0 is barely identified
            chosen = designs[_DESIGNS.index(design)]
            dr = disperse_robustness(model, tr, chosen, std=std, n=dispersions,
                                     strokes=max(strokes, 6), seed=seed)
            sig = ", ".join(f"{k} {v:.3g}" for k, v in std.items())
            typer.echo(f"dispersed by wind-tunnel Cramer-Rao bounds ({sig}): {design} "
                       f"settles on {dr.fraction_converged:.0%} of {dispersions} models")
            result["dispersion"] = {"parameters": list(dr.parameters),
                                    "std": dr.std.tolist(),
                                    "fraction_converged": dr.fraction_converged,
                                    "settle_ratio": dr.settle_ratio.tolist()}
        out.mkdir(parents=True, exist_ok=True)
        i = _DESIGNS.index(design)
        scale = np.array([BRYSON.get(s, 1.0) for s in designs[i].feedback.states])
        save_figure(plot_closed_loop_responses([runs[i]], scale=scale), out / "closed_loop.png")
        save_figure(plot_multipliers_comparison(designs), out / "multipliers.png")
        text = json.dumps(result, indent=2, default=float) + "\n"
        atomic_write(out / "control.json", lambda tmp: tmp.write_text(text))
        typer.echo(f"wrote {out / 'closed_loop.png'}, {out / 'multipliers.png'}, "
                   f"{out / 'control.json'}")
