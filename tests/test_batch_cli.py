"""``ornithopter batch``: help with examples, one-line errors (exit 2), a resumable run."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from ornithopter.cli import main
from ornithopter.cli.batch import parse_grid


def _run(capsys, argv):
    code = main(argv)
    cap = capsys.readouterr()
    return code, cap.out, cap.err


@pytest.mark.parametrize("cmd", ["montecarlo", "sweep", "identify"])
def test_help_has_examples(capsys, cmd):
    code, out, _ = _run(capsys, ["batch", cmd, "--help"])
    assert code == 0 and "Examples" in out and f"ornithopter batch {cmd}" in out
    assert "--scheduler" in out and "--workers" in out and "--seed" in out


@pytest.mark.parametrize("argv", [
    ["batch", "sweep", "--airspeed", "abc", "--out", "OUT"],
    ["batch", "sweep", "--airspeed", "7", "--frequency", "4:5:0", "--out", "OUT"],
    ["batch", "identify", "/nonexistent/folder", "--out", "OUT"],
    ["batch", "identify", "LOGS", "--out", "OUT", "--method", "magic"],
    ["batch", "montecarlo", "0", "--out", "OUT"],
    ["batch", "montecarlo", "2", "--out", "OUT", "-d", "bodies.fuselage.mass"],
    ["batch", "montecarlo", "2", "--out", "OUT", "-d", "bodies.nobody.mass=normal:1"],
    ["batch", "montecarlo", "2", "--out", "OUT", "--vehicle", "/nonexistent.toml"],
    ["batch", "montecarlo", "2", "--out", "OUT", "--workers", "0"],
    ["batch", "montecarlo", "two", "--out", "OUT"],
    ["batch", "montecarlo", "2"],
])
def test_bad_input_is_one_line_exit_2(capsys, tmp_path, argv):
    (tmp_path / "logs").mkdir()
    (tmp_path / "logs" / "a.csv").write_text("t,q\n0,0\n")
    argv = [a.replace("OUT", str(tmp_path / "out")).replace("LOGS", str(tmp_path / "logs"))
            for a in argv]
    code, _out, err = _run(capsys, argv)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err


def test_parse_grid():
    assert parse_grid("6,7.5", "x") == [6.0, 7.5]
    assert np.allclose(parse_grid("3:4:3", "x"), [3.0, 3.5, 4.0])


def test_identify_run_and_resume(capsys, tmp_path):
    from ornithopter.data import write_log
    from ornithopter.log import FlightLog

    rng = np.random.default_rng(1)
    (tmp_path / "logs").mkdir()
    t = np.arange(0, 2, 0.01)
    for k in range(2):
        a, q = rng.standard_normal(t.size), rng.standard_normal(t.size)
        write_log(FlightLog(t, {"alpha": a, "q": q, "qdot": 2 - 5 * a - 3 * q},
                            units={"qdot": "rad/s^2"}), tmp_path / "logs" / f"f{k}.csv")
    argv = ["batch", "identify", str(tmp_path / "logs"), "--out", str(tmp_path / "out"),
            "--method", "lesq", "--regressors", "1,alpha,q", "--serial"]
    code, out, _ = _run(capsys, argv)
    assert code == 0 and "2 run" in out
    table = pd.read_parquet(tmp_path / "out" / "results.parquet")
    assert np.allclose(table["theta_alpha"], -5.0) and np.allclose(table["theta_q"], -3.0)
    code, out, _ = _run(capsys, argv)
    assert code == 0 and "0 run, 2 already done" in out
