"""A 3-D drawing of a vehicle at a stroke phase (``ornithopter vehicle --plot``).

The geometry (``vehicle_drawing``) is computed without matplotlib, from the multibody
body poses, so it can be tested numerically; ``plot_vehicle`` draws it. Surfaces are
drawn from their parameters when they carry geometry (strip wings: ``root`` and ``tip``
leading-edge points [m] in the body frame and ``chord_root``/``chord_tip`` [m], chords
running aft along -x; flat plates: ``leading_edge`` [m], ``chord`` and ``span`` [m]);
otherwise each body is drawn as a stick from its joint to its CoM.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ornithopter.errors import ModelError, VehicleError
from ornithopter.vehicle import Vehicle
from ornithopter.vehicle.analysis import stroke_positions

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = ["VehicleDrawing", "check_figure_path", "plot_vehicle", "save_figure",
           "vehicle_drawing"]

_FORMATS = (".png", ".pdf", ".svg")


@dataclass(frozen=True)
class VehicleDrawing:
    """What ``plot_vehicle`` draws, in fuselage axes [m].

    Attributes
    ----------
    phase : float
        Stroke phase [-].
    theta : numpy.ndarray, shape (n_j,)
        Joint angles [rad].
    origins : numpy.ndarray, shape (n_b, 3)
        Body frame origins (joints; the fuselage's is the reference point).
    coms : numpy.ndarray, shape (n_b, 3)
        Body centres of mass.
    masses : numpy.ndarray, shape (n_b,)
        Body masses [kg].
    names : tuple of str
        Body names.
    links : tuple of numpy.ndarray, each (2, 3)
        Parent origin (the fuselage: its CoM) to child joint.
    outlines : tuple of (str, numpy.ndarray (k, 3))
        Closed surface outlines by surface name (body sticks when a body has none).
    composite_com : numpy.ndarray, shape (3,)
        Composite CoM at this phase.
    """

    phase: float
    theta: np.ndarray
    origins: np.ndarray
    coms: np.ndarray
    masses: np.ndarray
    names: tuple[str, ...]
    links: tuple[np.ndarray, ...]
    outlines: tuple[tuple[str, np.ndarray], ...]
    composite_com: np.ndarray


def _surface_outline(kind: str, params: Any) -> np.ndarray | None:
    """Closed outline (k, 3) of a surface in its body's frame, or None without geometry."""
    try:
        if kind == "strip_wing" and all(k in params for k in ("root", "tip", "chord_root",
                                                               "chord_tip")):
            root = np.asarray(params["root"], float)
            tip = np.asarray(params["tip"], float)
            aft = np.array([1.0, 0.0, 0.0])
            return np.array([root, tip, tip - params["chord_tip"] * aft,
                             root - params["chord_root"] * aft, root])
        if kind == "flat_plate" and all(k in params for k in ("leading_edge", "chord", "span")):
            le = np.asarray(params["leading_edge"], float)
            c, h = float(params["chord"]), 0.5 * float(params["span"])
            return le + np.array([[0, -h, 0], [0, h, 0], [-c, h, 0], [-c, -h, 0], [0, -h, 0]])
    except (TypeError, ValueError):
        return None  # the aero layer validates surface parameters; here we just skip
    return None


def vehicle_drawing(veh: Vehicle, *, phase: float = 0.0) -> VehicleDrawing:
    """Geometry of ``veh`` at stroke ``phase`` (wings on the default stroke, tail neutral).

    Parameters
    ----------
    veh : Vehicle
    phase : float
        Stroke phase in [0, 1] [-] (0 = top of the stroke).

    Returns
    -------
    VehicleDrawing
        Points from ``MultibodySystem(veh).body_poses`` (frames: DESIGN.md "Joints").
    """
    from ornithopter.multibody import MultibodySystem

    if not isinstance(veh, Vehicle):
        raise ModelError(f"veh must be a Vehicle, got {type(veh).__name__}")
    if isinstance(phase, bool) or not isinstance(phase, (int, float)) or not 0 <= phase <= 1:
        raise ModelError(f"phase must be a number in [0, 1], got {phase!r}")
    try:
        p = stroke_positions(veh, float(phase))
    except VehicleError:  # no wing joints: draw every joint at zero
        p = np.zeros(7 + veh.n_joints)
        p[3] = 1.0
    system = MultibodySystem(veh)
    poses = system.body_poses(p)
    R, o = np.asarray(poses.rotation), np.asarray(poses.origin)
    coms = o + np.einsum("bij,bj->bi", R, np.array([b.com for b in veh.bodies]))
    links = []
    for i, b in enumerate(veh.bodies[1:], start=1):
        start = coms[0] if b.parent == 0 else o[b.parent]
        links.append(np.array([start, o[i]]))
    outlines = []
    drawn = set()
    for s in veh.surfaces:
        shape = _surface_outline(s.kind, s.params)
        if shape is not None:
            outlines.append((s.name, o[s.body] + shape @ R[s.body].T))
            drawn.add(s.body)
    for i, b in enumerate(veh.bodies[1:], start=1):
        if i not in drawn and b.mass > 0:  # stick: joint -> CoM -> as far again
            outlines.append((b.name, np.array([o[i], coms[i], 2 * coms[i] - o[i]])))
    mp = system.mass_properties(p)
    return VehicleDrawing(
        phase=float(phase), theta=p[7:].copy(), origins=o, coms=coms,
        masses=np.array([b.mass for b in veh.bodies]), names=tuple(b.name for b in veh.bodies),
        links=tuple(links), outlines=tuple(outlines), composite_com=np.asarray(mp.com))


def plot_vehicle(veh: Vehicle, *, phase: float = 0.0) -> Figure:
    """3-D drawing of the vehicle at a stroke phase, in FRD fuselage axes.

    Parameters
    ----------
    veh : Vehicle
    phase : float
        Stroke phase in [0, 1] [-].

    Returns
    -------
    matplotlib.figure.Figure
        Body CoMs (marker area ~ mass), joints, links, surface outlines and the composite
        CoM. Drawn in (x, -y, -z), a rotation of FRD by 180 deg about x, so that the
        vehicle appears right side up (axes labelled accordingly).
    """
    from matplotlib.figure import Figure
    from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the 3-D projection)

    d = vehicle_drawing(veh, phase=phase)
    flip = np.array([1.0, -1.0, -1.0])  # FRD -> (x, -y, -z): a rotation, so z is drawn up

    def xyz(points: np.ndarray) -> tuple[np.ndarray, ...]:
        return tuple((np.atleast_2d(points) * flip).T)

    fig = Figure(figsize=(8.0, 6.0), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    for seg in d.links:
        ax.plot(*xyz(seg), color="0.4", lw=1.5)
    for name, pts in d.outlines:
        ax.plot(*xyz(pts), lw=1.2, label=name)
    size = 20 + 400 * d.masses / max(float(d.masses.max()), 1e-12)
    ax.scatter(*xyz(d.coms), s=size, color="tab:blue", alpha=0.6, label="body CoM")
    ax.scatter(*xyz(d.origins[1:]), marker="x", color="k", label="joints")
    ax.scatter(*xyz(d.composite_com), marker="*", s=120, color="tab:red",
               label="composite CoM")
    pts = np.vstack([d.coms, d.origins, *[p for _, p in d.outlines]]) * flip
    centre = 0.5 * (pts.max(axis=0) + pts.min(axis=0))
    half = 0.5 * float((pts.max(axis=0) - pts.min(axis=0)).max()) + 1e-3
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x, forward [m]")
    ax.set_ylabel("-y, left [m]")
    ax.set_zlabel("-z, up [m]")
    ax.set_proj_type("ortho")
    # from behind and above: neither wing is seen edge-on for wing angles below ~59 deg
    ax.view_init(elev=30, azim=-160)
    try:
        wing = f", wing angle {np.degrees(d.theta[veh.joint_index('wing_right')]):.1f} deg"
    except KeyError:
        wing = ""
    ax.set_title(f"{veh.name}: stroke phase {d.phase:.2f}{wing}")
    ax.legend(loc="upper left", fontsize="small")
    return fig


def check_figure_path(path: str | Path) -> Path:
    """Validate an output figure path (known suffix, existing folder, not a folder).

    Raises
    ------
    ModelError
        Naming the path and what is wrong.
    """
    out = Path(path)
    if out.suffix.lower() not in _FORMATS:
        raise ModelError(f"{out}: unsupported figure format {out.suffix or '(none)'!r} "
                         f"(use {', '.join(_FORMATS)})")
    if out.is_dir():
        raise ModelError(f"{out}: is a folder")
    if not out.parent.is_dir():
        raise ModelError(f"{out}: folder {out.parent} does not exist")
    return out


def save_figure(fig: Figure, path: str | Path, *, dpi: int = 120) -> Path:
    """Write ``fig`` atomically (temporary file in the same folder, then os.replace).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    path : str or pathlib.Path
        Output file; the format follows the suffix (.png, .pdf or .svg).
    dpi : int
        Resolution of raster output [dots per inch].

    Returns
    -------
    pathlib.Path
        The written path.
    """
    from ornithopter.data.io._raw import atomic_write

    out = check_figure_path(path)
    fmt = out.suffix.lower()[1:]
    return atomic_write(out, lambda tmp: fig.savefig(tmp, format=fmt, dpi=dpi))
