"""The ``ornithopter`` command line (Typer).

This is the edge where files, progress bars and exit codes live. Each command is
implemented in a module of its own in this package and registered below; the library
underneath never imports this package.

Exit codes: 0 success, 2 bad input (one line ``error: ...`` on stderr, no traceback),
130 interrupted.
"""

from __future__ import annotations

import importlib
import sys

import typer

from ornithopter.errors import OrnithopterError

app = typer.Typer(
    name="ornithopter",
    help="Flight dynamics, system identification and control of flapping-wing robots.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)

# command modules: each defines ``register(app)``
_COMMANDS = ("vehicle", "simulate", "demo", "batch", "control", "trim", "linearize", "process",
             "identify")


def _register() -> None:
    for name in _COMMANDS:
        try:
            module = importlib.import_module(f"ornithopter.cli.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"ornithopter.cli.{name}":
                continue
            raise
        module.register(app)


_register()


def fail(message: str) -> typer.Exit:
    """Print ``error: message`` on stderr and return the exit (code 2) to raise."""
    typer.echo(f"error: {message}", err=True)
    return typer.Exit(code=2)


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code instead of raising."""
    try:
        # without standalone mode click returns the code of a typer.Exit (e.g. 130)
        code = app(args=argv, standalone_mode=False)
        if isinstance(code, int) and code:
            return code
    except typer.Exit as exc:
        return int(exc.exit_code)
    except OrnithopterError as exc:
        typer.echo(f"error: {exc}", err=True)
        return 2
    except KeyboardInterrupt:
        typer.echo("error: interrupted", err=True)
        return 130
    except Exception as exc:  # click's usage errors
        import click

        if isinstance(exc, click.exceptions.Abort):
            typer.echo("error: aborted", err=True)
            return 130
        if isinstance(exc, click.ClickException):
            typer.echo(f"error: {exc.format_message()}", err=True)
            return 2
        # typer >= 0.2x vendors its own click (typer._click): match its classes by name
        names = {c.__name__ for c in type(exc).__mro__}
        if "Abort" in names:
            typer.echo("error: aborted", err=True)
            return 130
        if "ClickException" in names and hasattr(exc, "format_message"):
            typer.echo(f"error: {exc.format_message()}", err=True)
            return 2
        raise
    return 0


if __name__ == "__main__":
    sys.exit(main())
