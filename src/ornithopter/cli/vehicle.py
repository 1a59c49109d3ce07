"""``ornithopter vehicle [FILE]``: summary of a vehicle description, and a 3-D drawing."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import typer

from ornithopter.errors import VehicleError
from ornithopter.vehicle import Vehicle, load_vehicle

_HELP = """Summarise a vehicle description: its bodies (parent, joint, mass, CoM, inertia),
the total mass, and the CoM excursion and inertia change over one stroke of the default
wing motion (SPEC.md section 2). With --plot, also draw the vehicle in 3-D at a stroke phase.

Examples:

  ornithopter vehicle                      # the embedded Slow Hawk II-class default

  ornithopter vehicle my_vehicle.toml --plot vehicle.png --phase 0.5
"""


def _vec(v: np.ndarray, fmt: str = "+.3f") -> str:
    return " ".join(f"{x:{fmt}}" for x in v)


def print_summary(veh: Vehicle, *, n_phase: int = 240) -> None:
    """Print tables of the bodies of ``veh`` and its stroke-dependent mass properties.

    Parameters
    ----------
    veh : Vehicle
    n_phase : int
        Stroke samples for the excursion / inertia-change figures.
    """
    from rich.console import Console
    from rich.table import Table

    from ornithopter.multibody import MultibodySystem
    from ornithopter.vehicle.analysis import stroke_mass_variation, stroke_positions

    console = Console(width=120)
    table = Table(title=f"vehicle {veh.name} ({veh.source})")
    for col, justify in (("body", "left"), ("parent", "left"), ("joint", "left"),
                         ("mass [kg]", "right"), ("CoM [m] (own frame)", "right"),
                         ("Ixx Iyy Izz [kg m²]", "right"), ("max |Iij| [kg m²]", "right")):
        table.add_column(col, justify=justify)
    for b in veh.bodies:
        parent = veh.bodies[b.parent].name if b.parent >= 0 else "-"
        if b.joint is None:
            joint = "-"
        else:
            joint = f"{b.joint.role or 'hinge'} axis ({_vec(b.joint.axis, '+.2f')})"
        off = np.abs(b.inertia - np.diag(np.diag(b.inertia))).max()
        table.add_row(b.name, parent, joint, f"{b.mass:.4f}", _vec(b.com),
                      _vec(np.diag(b.inertia), ".3e"), f"{off:.2e}")
    console.print(table)

    system = MultibodySystem(veh)
    lines = [f"total mass              {veh.total_mass:.4f} kg"]
    s = veh.stroke
    lines.append(f"stroke                  {s.frequency:g} Hz, amplitude "
                 f"{np.degrees(s.amplitude):.1f} deg, mean {np.degrees(s.mean):.1f} deg")
    try:
        p_mean = stroke_positions(veh, None)
    except VehicleError:
        lines.append("(no wing joints: no stroke-dependent mass properties)")
    else:
        mp = system.mass_properties(p_mean)
        lines.append(f"CoM at mean stroke      ({_vec(np.asarray(mp.com), '+.4f')}) m"
                     " fuselage axes")
        lines.append(f"inertia at mean stroke  Ixx Iyy Izz {_vec(np.diag(mp.inertia), '.4e')}"
                     " kg m²")
        var = stroke_mass_variation(veh, system.mass_properties, n_phase=n_phase)
        lines.append(f"CoM excursion / stroke  {var.com_excursion:.4f} m")
        change = ", ".join(f"{a} {100 * c:.1f} %" for a, c in zip("xyz", var.inertia_change))
        lines.append(f"inertia change / stroke {100 * var.max_inertia_change:.1f} % "
                     f"(max of {change})")
    for label, items in (("surfaces", veh.surfaces), ("actuators", veh.actuators),
                         ("sensors", veh.sensors)):
        names = ", ".join(f"{x.name} ({x.kind})" for x in items) or "-"
        lines.append(f"{label:<24}{names}")
    for line in lines:
        console.print(line, highlight=False, soft_wrap=True)


def register(app: typer.Typer) -> None:
    @app.command(help=_HELP)
    def vehicle(
        file: Path | None = typer.Argument(None, help="Vehicle TOML file (default: embedded)."),
        plot: Path | None = typer.Option(None, "--plot",
                                         help="Write a 3-D drawing (.png, .pdf or .svg)."),
        phase: float = typer.Option(0.0, "--phase", min=0.0, max=1.0,
                                    help="Stroke phase of the drawing, 0 = top of the stroke."),
    ) -> None:
        veh = load_vehicle(file)
        if plot is not None:  # check the output before the work
            from ornithopter.report.vehicle_plot import check_figure_path

            check_figure_path(plot)
        print_summary(veh)
        if plot is not None:
            from ornithopter.report.vehicle_plot import plot_vehicle, save_figure

            out = save_figure(plot_vehicle(veh, phase=phase), plot)
            typer.echo(f"wrote {out}")
