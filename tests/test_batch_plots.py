"""Batch figures: the stability grid puts each item's radius in its cell; figures build."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from ornithopter.errors import ModelError
from ornithopter.report.batch_plots import montecarlo_summary, stability_grid, stability_map


def _sweep_table():
    rows = []
    rng = np.random.default_rng(0)
    for i, (v, f, c) in enumerate((v, f, c) for v in (6.0, 7.0, 8.0) for f in (3.5, 4.0)
                                  for c in (-0.01, 0.01)):
        rows.append({"index": i, "status": "ok", "param_airspeed": v, "param_frequency": f,
                     "param_com_shift": c, "spectral_radius": 0.8 + 0.05 * v - 0.1 * f
                     + 3 * c + 0.001 * rng.random()})
    rows.append({"index": 12, "status": "error", "param_airspeed": 9.0,
                 "param_frequency": 4.0, "param_com_shift": 0.01})
    return pd.DataFrame(rows)


def test_stability_grid_cells():
    t = _sweep_table()
    g = stability_grid(t)
    assert g.radius.shape == (2, 2, 4)  # the failed 9 m/s item is placed, as failed
    assert g.failed.sum() == 1 and g.failed[1, 1, 3] and np.isnan(g.radius[1, 1, 3])
    assert np.isnan(g.radius[0, :, 3]).all() and not g.failed[0].any()
    for _, row in t[t["status"] == "ok"].iterrows():
        k = list(g.panels).index(row["param_com_shift"])
        j = list(g.y).index(row["param_frequency"])
        i = list(g.x).index(row["param_airspeed"])
        assert g.radius[k, j, i] == row["spectral_radius"]
    fig = stability_map(t)
    assert len(fig.axes) == 3  # two panels and the colour bar
    # a level-flight sweep: frequency is an output, a line per panel
    lvl = t[(t["param_frequency"] == 4.0) & (t["status"] == "ok")].drop(
        columns="param_frequency").assign(frequency=4.0)
    g1 = stability_grid(lvl)
    assert g1.radius.shape == (2, 1, 3)
    assert len(stability_map(lvl).axes) == 2
    with pytest.raises(ModelError):
        stability_grid(t.drop(columns="spectral_radius"))


def test_montecarlo_summary():
    rng = np.random.default_rng(1)
    m = rng.normal(0.38, 0.02, 40)
    t = pd.DataFrame({"status": "ok", "param_bodies.fuselage.mass": m,
                      "airspeed_final": 8 - 10 * (m - 0.38) + 0.01 * rng.standard_normal(40),
                      "altitude_change": rng.standard_normal(40)})
    fig = montecarlo_summary(t, outputs=["airspeed_final", "altitude_change"])
    axes = fig.axes
    assert len(axes) == 4
    # scatter title carries the sample correlation (strongly negative for airspeed)
    r = float(axes[2].get_title().split("=")[1])
    assert r == pytest.approx(np.corrcoef(m, t["airspeed_final"])[0, 1], abs=0.005)
    assert r < -0.9
    with pytest.raises(ModelError):
        montecarlo_summary(t, outputs=["nothing"])
