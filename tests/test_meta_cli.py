"""Command-line house rules: every command's --help shows an example; bad input is a
one-line ``error: ...`` with exit code 2; Ctrl-C during ``demo`` leaves no partial outputs."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import typer.main

from ornithopter.cli import app, main


def _commands() -> list[str]:
    group = typer.main.get_command(app)
    return sorted(group.commands)


COMMANDS = _commands()


def test_the_main_commands_are_registered() -> None:
    assert {"demo", "vehicle", "simulate"} <= set(COMMANDS)


@pytest.mark.parametrize("name", COMMANDS)
def test_help_has_an_example(name: str, capsys) -> None:
    code = main([name, "--help"])
    out = capsys.readouterr().out
    assert code == 0
    assert "Example" in out, f"`ornithopter {name} --help` shows no example"
    assert f"ornithopter {name}" in out


def test_demo_bad_input_is_one_line(tmp_path: Path, capsys) -> None:
    f = tmp_path / "file.txt"
    f.write_text("x")
    assert main(["demo", "--out", str(f)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ")
    assert main(["demo", "--log", str(tmp_path / "missing.csv"), "--out", str(tmp_path)]) == 2
    assert main(["demo", "--quick", "--sed", "1"]) == 2  # misspelled option


def test_ctrl_c_leaves_no_partial_outputs(tmp_path: Path) -> None:
    out = tmp_path / "results"
    env = dict(os.environ, MPLBACKEND="Agg")
    proc = subprocess.Popen([sys.executable, "-m", "ornithopter.cli", "demo", "--quick",
                             "--out", str(out)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env,
                            # a child of a background job inherits SIGINT ignored: restore it
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    time.sleep(6.0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    if proc.returncode == 0:
        pytest.skip("the quick demo finished before the interrupt")
    assert proc.returncode == 130, err[-2000:]
    assert "Traceback" not in err
    leftovers = list(out.rglob("*")) if out.exists() else []
    assert leftovers == []
