"""The vehicle drawing's geometry against closed forms; the figure; lazy imports."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import ornithopter as orn
from ornithopter.errors import ModelError
from ornithopter.report.vehicle_plot import (
    check_figure_path,
    plot_vehicle,
    save_figure,
    vehicle_drawing,
)
from ornithopter.vehicle import vehicle_from_dict

from .helpers import minimal_doc


def _with_surfaces():
    doc = minimal_doc()
    doc["surfaces"] = [
        {"name": "w", "kind": "strip_wing", "body": "wing", "root": [0.05, 0.0, 0.0],
         "tip": [0.02, 0.5, 0.0], "chord_root": 0.2, "chord_tip": 0.1},
        {"name": "t", "kind": "flat_plate", "body": "tail", "leading_edge": [0.0, 0.0, 0.0],
         "chord": 0.1, "span": 0.12},
        {"name": "lumped", "kind": "regression", "body": "fuselage"},  # no geometry
    ]
    return vehicle_from_dict(doc)


@pytest.mark.parametrize("phase", [0.0, 0.25, 0.5])
def test_strip_wing_outline_closed_form(phase):
    veh = _with_surfaces()
    d = vehicle_drawing(veh, phase=phase)
    th = veh.stroke.angle(phase)  # right wing, hinge along -x: tip up = -z
    hinge = np.array([0.0, 0.01, 0.0])
    outline = dict(d.outlines)["w"]
    tip = outline[1]
    np.testing.assert_allclose(tip, hinge + np.array([0.02, 0.5 * np.cos(th), -0.5 * np.sin(th)]),
                               atol=1e-14)
    np.testing.assert_allclose(outline[2], tip - [0.1, 0, 0], atol=1e-14)  # chord aft
    np.testing.assert_allclose(outline[0], outline[-1])  # closed
    np.testing.assert_allclose(d.theta[0], th)


def test_flat_plate_and_stick_fallback():
    veh = _with_surfaces()
    d = vehicle_drawing(veh, phase=0.0)
    plate = dict(d.outlines)["t"]
    # tail at zero angles: link at (-0.3, 0, 0), plate 0.1 x 0.12 aft of it
    np.testing.assert_allclose(plate[:, 0].max(), -0.3)
    np.testing.assert_allclose(plate[:, 0].min(), -0.4)
    np.testing.assert_allclose(np.ptp(plate[:, 1]), 0.12)
    assert "lumped" not in dict(d.outlines)
    # without surfaces each massive body is a stick from its joint through its CoM
    bare = vehicle_from_dict(minimal_doc())
    d = vehicle_drawing(bare, phase=0.0)
    names = [n for n, _ in d.outlines]
    assert names == ["wing", "tail"]
    stick = dict(d.outlines)["wing"]
    np.testing.assert_allclose(stick[1], d.coms[1])
    np.testing.assert_allclose(stick[0], d.origins[1])


def test_composite_com_and_links():
    veh = orn.load_vehicle()
    d = vehicle_drawing(veh, phase=0.0)
    m = d.masses
    np.testing.assert_allclose(d.composite_com, m @ d.coms / m.sum(), atol=1e-15)
    assert len(d.links) == veh.n_joints


def test_figure_and_atomic_save(tmp_path):
    from matplotlib.figure import Figure

    fig = plot_vehicle(_with_surfaces(), phase=0.3)
    assert isinstance(fig, Figure)
    ax = fig.axes[0]
    assert ax.name == "3d"
    out = save_figure(fig, tmp_path / "v.pdf")
    assert out.read_bytes()[:4] == b"%PDF"
    assert [p.name for p in tmp_path.iterdir()] == ["v.pdf"]


def test_bad_arguments(tmp_path):
    veh = orn.load_vehicle()
    with pytest.raises(ModelError):
        vehicle_drawing(veh, phase=1.5)
    with pytest.raises(ModelError):
        vehicle_drawing("veh", phase=0.0)
    with pytest.raises(TypeError):
        plot_vehicle(veh, 0.5)  # keyword-only
    with pytest.raises(ModelError, match="format"):
        check_figure_path(tmp_path / "a.gif")
    with pytest.raises(ModelError, match="folder"):
        (tmp_path / "d.png").mkdir()
        check_figure_path(tmp_path / "d.png")


def test_report_import_is_lazy():
    code = ("import ornithopter.report, ornithopter.vehicle, sys; "
            "print('matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"
