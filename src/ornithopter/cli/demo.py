"""``ornithopter demo``: the end-to-end job on the embedded default vehicle.

Until the full pipeline lands it runs the vehicle summary (issue: end-to-end job).
"""

from __future__ import annotations

from pathlib import Path

import typer


def register(app: typer.Typer) -> None:
    @app.command()
    def demo(
        out: Path = typer.Option(Path("results"), "--out", help="Output folder."),
        quick: bool = typer.Option(False, "--quick", help="A short version (for tests)."),
    ) -> None:
        """Run the end-to-end job on the embedded default vehicle.

        Example: ornithopter demo --out results
        """
        from ornithopter.cli.vehicle import print_summary
        from ornithopter.vehicle import load_vehicle

        out.mkdir(parents=True, exist_ok=True)
        print_summary(load_vehicle())
