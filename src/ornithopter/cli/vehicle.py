"""``ornithopter vehicle [FILE]``: summary of a vehicle description. (DRAFT)"""

from __future__ import annotations

from pathlib import Path

import typer

from ornithopter.vehicle import Vehicle, load_vehicle


def print_summary(veh: Vehicle) -> None:
    """Print a table of the bodies of ``veh``."""
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"vehicle {veh.name} ({veh.source})")
    for col in ("body", "parent", "mass [kg]", "CoM [m]"):
        table.add_column(col)
    for b in veh.bodies:
        parent = veh.bodies[b.parent].name if b.parent >= 0 else "-"
        table.add_row(b.name, parent, f"{b.mass:.4f}", " ".join(f"{c:+.3f}" for c in b.com))
    Console().print(table)


def register(app: typer.Typer) -> None:
    @app.command()
    def vehicle(
        file: Path | None = typer.Argument(None, help="Vehicle TOML file (default: embedded)."),
    ) -> None:
        """Summarise a vehicle description.

        Example: ornithopter vehicle my_vehicle.toml
        """
        print_summary(load_vehicle(file))
