"""``ornithopter trim`` and ``ornithopter linearize`` (issue 6 item 8)."""

from __future__ import annotations

import json

import numpy as np
import pytest

import ornithopter as orn
from ornithopter.cli import main


def test_trim_cli_prints_and_writes(tmp_path, capsys):
    out = tmp_path / "orbit.csv"
    code = main(["trim", "--n-steps", "64", "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 0, text
    assert "throttle" in text and "period" in text and "residual" in text
    summary = json.loads(out.with_suffix(".json").read_text())
    log = orn.read_log(out)
    assert log.t[-1] == pytest.approx(summary["period"], rel=1e-9)
    assert summary["residual_norm"] < 1e-8
    assert np.mean(log["airspeed"][:-1]) == pytest.approx(summary["mean_airspeed"], rel=1e-6)
    assert set(summary["controls"]) == {"throttle", "elevator", "rudder"}
    assert not list(tmp_path.glob("*.tmp*"))  # atomic writes leave no temporaries


def test_trim_cli_bad_input(tmp_path, capsys):
    assert main(["trim", "--airspeed", "-3"]) == 2
    assert main(["trim", "--out", str(tmp_path / "x.txt")]) == 2
    err = capsys.readouterr().err
    assert err.count("error:") == 2 and "Traceback" not in err


def test_linearize_cli_table_and_plot(tmp_path, capsys):
    fig = tmp_path / "mu.png"
    code = main(["linearize", "--density", "1.2", "--n-t", "256", "--plot", str(fig)])
    text = capsys.readouterr().out
    assert code == 0, text
    for name in ("north", "east", "altitude", "heading", "phase"):
        assert name in text
    assert "averaged" in text
    assert fig.exists() and fig.stat().st_size > 1000
