"""Helpers shared by the examples: where to write figures (the first argument, or ./out)."""

from __future__ import annotations

import sys
from pathlib import Path


def out_dir() -> Path:
    """The output folder: ``sys.argv[1]`` if given, else ``./out`` (created)."""
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("out")
    out.mkdir(parents=True, exist_ok=True)
    return out


def save(fig, path: Path) -> None:
    """Write a matplotlib figure atomically (``ornithopter.report.save_figure``)."""
    from ornithopter.report import save_figure

    save_figure(fig, path)
    print(f"wrote {path}")
