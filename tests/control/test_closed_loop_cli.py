"""``ornithopter control`` (issue 6 item 8)."""

import json

from ornithopter.cli import main


def test_control_cli_table_plots_json(tmp_path, capsys):
    out = tmp_path / "ctl"
    code = main(["control", "--design", "lqr", "--strokes", "4", "--dispersions", "1",
                 "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 0, text
    for word in ("lqr", "periodic", "filtered", "periodic_lqg", "rho", "PM[deg]", "GMs[dB]"):
        assert word in text
    for name in ("closed_loop.png", "multipliers.png"):
        assert (out / name).stat().st_size > 5000
    data = json.loads((out / "control.json").read_text())
    kinds = [d["kind"] for d in data["designs"]]
    assert kinds == ["lqr", "periodic", "filtered", "periodic_lqg"]
    assert data["axes"] == "auto"
    lqg = data["designs"][3]
    assert lqg["sampled_gain_margin_db"] > 0 and lqg["stable_linear"]
    assert all(d["stable_linear"] for d in data["designs"])
    assert data["open_loop_radius"] > max(d["spectral_radius"] for d in data["designs"])
    assert data["dispersion"]["parameters"] == ["tail.cn_alpha", "tail.cd90"]
    assert "Cramer-Rao" in text
    assert not list(out.glob("*.tmp*"))


def test_control_cli_bad_input_and_help(tmp_path, capsys):
    assert main(["control", "--design", "pid", "--out", str(tmp_path)]) == 2
    assert main(["control", "--samples", "7", "--out", str(tmp_path)]) == 2
    assert main(["control", "--axes", "roll", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("error:") == 3 and "Traceback" not in err
    assert len(err.strip().splitlines()) == 3
    assert main(["control", "--help"]) == 0
    assert "ornithopter control --design periodic --out" in capsys.readouterr().out
