"""Figures of batch runs: the stability map of a sweep and the Monte Carlo summary.

Each takes a :class:`ornithopter.batch.BatchResult` (or its consolidated table, e.g. from
:func:`ornithopter.batch.read_results`) and returns a ``matplotlib.figure.Figure`` built
with the object-oriented API (no pyplot state). The gridding is done without matplotlib
(:func:`stability_grid`), so it can be tested on its own.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ornithopter.errors import ModelError

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["StabilityGrid", "montecarlo_summary", "stability_grid", "stability_map"]


def _table(result: Any):
    import pandas as pd

    table = getattr(result, "table", result)
    if not isinstance(table, pd.DataFrame):
        raise ModelError(f"give a BatchResult or its table, got {type(result).__name__}")
    return table


@dataclass(frozen=True)
class StabilityGrid:
    """Spectral radius of a sweep on its (x, y) grid, one panel per value of ``panel``.

    Attributes
    ----------
    x, y : ndarray
        Sorted grid values of the x and y parameters.
    panels : ndarray
        Sorted values of the panel parameter (one NaN entry when there is none).
    radius : ndarray, shape (n_panels, n_y, n_x)
        Floquet spectral radius (NaN where the item failed or is missing).
    failed : ndarray of bool, shape (n_panels, n_y, n_x)
        Cells whose item failed (e.g. no trim found).
    x_name, y_name, panel_name : str
        The parameter names (``y_name`` may be a result such as ``frequency`` for a
        level-flight sweep, whose frequency is an output).
    """

    x: np.ndarray
    y: np.ndarray
    panels: np.ndarray
    radius: np.ndarray
    failed: np.ndarray
    x_name: str
    y_name: str
    panel_name: str | None


def _column(table, name: str) -> str:
    for c in (f"param_{name}", name):
        if c in table.columns and table[c].notna().any():
            return c
    raise ModelError(f"the table has no values of {name!r}")


def stability_grid(result: Any, *, x: str = "airspeed", y: str = "frequency",
                   panel: str | None = "com_shift") -> StabilityGrid:
    """Arrange the sweep's spectral radii on the (x, y) grid of each panel.

    Parameters
    ----------
    result : BatchResult or DataFrame
        A sweep (:func:`ornithopter.batch.sweep`).
    x, y : str
        Parameter names for the axes (``param_<name>`` columns, or result columns).
    panel : str, optional
        Parameter with one panel per value (ignored when it has a single value).

    Returns
    -------
    StabilityGrid
    """
    table = _table(result)
    status = table["status"] if "status" in table.columns else None
    ok = table[status == "ok"] if status is not None else table
    if "spectral_radius" not in ok.columns or ok.empty:
        raise ModelError("the table has no successful sweep items (no spectral_radius)")
    cx, cy = _column(ok, x), _column(ok, y)
    cp = None
    if panel is not None and (f"param_{panel}" in ok.columns or panel in ok.columns):
        cp = _column(ok, panel)
    # failed items are placed too when their cell is known from the parameters
    rows = table[table[cx].notna() & table[cy].notna()] if cy in table.columns else ok
    xs = np.unique(rows[cx].to_numpy(float))
    ys = np.unique(np.round(rows[cy].to_numpy(float), 12))
    ps = np.unique(rows[cp].to_numpy(float)) if cp else np.array([np.nan])
    R = np.full((ps.size, ys.size, xs.size), np.nan)
    F = np.zeros(R.shape, dtype=bool)
    for _, row in rows.iterrows():
        i = int(np.searchsorted(xs, float(row[cx])))
        j = int(np.argmin(np.abs(ys - float(row[cy]))))
        k = int(np.searchsorted(ps, float(row[cp]))) if cp else 0
        if status is not None and row["status"] != "ok":
            F[k, j, i] = True
        else:
            R[k, j, i] = float(row["spectral_radius"])
    return StabilityGrid(x=xs, y=ys, panels=ps, radius=R, failed=F, x_name=x, y_name=y,
                         panel_name=panel if cp else None)


def stability_map(result: Any, *, x: str = "airspeed", y: str = "frequency",
                  panel: str | None = "com_shift") -> Figure:
    """Stability map: the Floquet spectral radius max|μ| over the sweep (SPEC §7).

    The colour is the spectral radius of the non-neutral multipliers on a diverging scale
    centred on 1 (green stable, red unstable); the black contour is |μ| = 1, the stability
    boundary; crosses mark items that failed (no trim). With a single y value (e.g. a
    level-flight sweep over airspeed only) the panel is a line plot.

    Parameters
    ----------
    result : BatchResult or DataFrame
        A sweep.
    x, y, panel : str
        As for :func:`stability_grid`.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.colors import TwoSlopeNorm
    from matplotlib.figure import Figure

    g = stability_grid(result, x=x, y=y, panel=panel)
    n = g.panels.size
    fig = Figure(figsize=(4.2 * n + 1.0, 3.6), layout="constrained")
    axes = fig.subplots(1, n, squeeze=False)[0]
    vmax = max(1.05, float(np.nanmax(g.radius)))
    vmin = min(0.95, float(np.nanmin(g.radius)))
    norm = TwoSlopeNorm(vcenter=1.0, vmin=vmin, vmax=vmax)
    units = {"airspeed": "m/s", "frequency": "Hz", "com_shift": "m"}

    def label(name: str) -> str:
        return f"{name} [{units[name]}]" if name in units else name

    mappable = None
    for k, ax in enumerate(axes):
        R = g.radius[k]
        title = "" if g.panel_name is None else f"{label(g.panel_name)} = {g.panels[k]:g}"
        if g.y.size == 1 or g.x.size == 1:
            xs, vals = (g.x, R[0]) if g.y.size == 1 else (g.y, R[:, 0])
            ax.plot(xs, vals, "o-")
            ax.axhline(1.0, color="k", lw=0.8, ls="--")
            ax.set_xlabel(label(g.x_name if g.y.size == 1 else g.y_name))
            ax.set_ylabel("spectral radius max|μ|")
        else:
            mappable = ax.pcolormesh(g.x, g.y, R, shading="nearest", cmap="RdYlGn_r",
                                     norm=norm)
            if np.nanmin(R) < 1.0 < np.nanmax(R) and min(R.shape) > 1:
                ax.contour(g.x, g.y, R, levels=[1.0], colors="k", linewidths=1.2)
            jj, ii = np.nonzero(g.failed[k])
            if ii.size:
                ax.plot(g.x[ii], g.y[jj], "kx", ms=8, label="failed")
                ax.legend(loc="upper right", fontsize=8)
            ax.set_xlabel(label(g.x_name))
            ax.set_ylabel(label(g.y_name))
        ax.set_title(title)
    if mappable is not None:
        fig.colorbar(mappable, ax=list(axes), label="Floquet spectral radius max|μ|")
    fig.suptitle("Stability map (periodic trim, Floquet multipliers)")
    return fig


def montecarlo_summary(result: Any, *, outputs: Sequence[str] | None = None,
                       bins: int = 20) -> Figure:
    """Monte Carlo summary: histograms of the outputs and scatter against each dispersion.

    Row 0 holds a histogram of each output (with its mean ± 1σ); the following rows scatter
    each output against each dispersed parameter, with the sample correlation coefficient
    in the title.

    Parameters
    ----------
    result : BatchResult or DataFrame
        A Monte Carlo run (:func:`ornithopter.batch.montecarlo`).
    outputs : sequence of str, optional
        Result columns to show (default: airspeed_final, altitude_change, pitch_final,
        q_amplitude where present).
    bins : int
        Histogram bins.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    table = _table(result)
    ok = table[table["status"] == "ok"] if "status" in table.columns else table
    if outputs is None:
        outputs = [c for c in ("airspeed_final", "altitude_change", "pitch_final",
                               "q_amplitude") if c in ok.columns]
    outputs = list(outputs)
    missing = [c for c in outputs if c not in ok.columns]
    if missing or not outputs:
        raise ModelError(f"the table has no output columns {missing or outputs}")
    if ok.empty:
        raise ModelError("the table has no successful Monte Carlo items")
    params = [c for c in ok.columns if c.startswith("param_")
              and np.issubdtype(ok[c].dtype, np.number) and ok[c].nunique() > 1]
    nrow, ncol = 1 + len(params), len(outputs)
    fig = Figure(figsize=(3.2 * ncol, 2.6 * nrow), layout="constrained")
    axes = fig.subplots(nrow, ncol, squeeze=False)
    for j, name in enumerate(outputs):
        v = ok[name].to_numpy(float)
        ax = axes[0, j]
        ax.hist(v[np.isfinite(v)], bins=bins, color="C0", alpha=0.8)
        mu, sd = float(np.nanmean(v)), float(np.nanstd(v))
        for val, ls in ((mu, "-"), (mu - sd, "--"), (mu + sd, "--")):
            ax.axvline(val, color="k", ls=ls, lw=0.8)
        ax.set_title(f"{name}: {mu:.3g} ± {sd:.2g}")
        for i, p in enumerate(params, start=1):
            x = ok[p].to_numpy(float)
            ax = axes[i, j]
            ax.plot(x, v, ".", ms=4)
            good = np.isfinite(x) & np.isfinite(v)
            r = float(np.corrcoef(x[good], v[good])[0, 1]) if good.sum() > 2 else np.nan
            ax.set_title(f"r = {r:.2f}", fontsize=9)
            ax.set_xlabel(p[len("param_"):], fontsize=8)
            ax.set_ylabel(name, fontsize=8)
    n_fail = int((table["status"] == "error").sum()) if "status" in table.columns else 0
    fig.suptitle(f"Monte Carlo: {len(ok)} flights" + (f", {n_fail} failed" if n_fail else ""))
    return fig
