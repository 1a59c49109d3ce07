"""Modes of a linear model: frequency, damping, time constants, dominant states and names.

The naming follows the classical rigid-airplane modes (Etkin & Reid, *Dynamics of Flight*,
3rd ed., 1996, §6.3 longitudinal and §6.4 lateral modes; Nelson, *Flight Stability and
Automatic Control*, 2nd ed., 1998, ch. 4–5), recognised from the state names of the model.
On a flapping-wing vehicle the averaged model's modes only resemble these, hence the
names "short-period-like", "phugoid-like", "Dutch-roll-like"; roll and spiral keep their
names.

Rules (documented heuristics, applied only when at least half of an eigenvector's weight
lies on recognised state names):

- the eigenvector's weight (sum of |v_i|² over recognised states, each group normalised
  by the total) decides longitudinal (u, w, q, θ, α, x, z, h, airspeed) or lateral
  (v, p, r, φ, ψ, β, y) when one side holds at least 70 %, else the mode is "coupled";
- longitudinal oscillatory: the fastest is short-period-like and the slowest phugoid-like
  when there are two or more; a single one is phugoid-like when |v_u| > |v_w| + |v_α|
  (speed dominates) and short-period-like otherwise;
- lateral oscillatory: the fastest is Dutch-roll-like;
- lateral real: the fastest is roll and the slowest spiral when there are two or more; a
  single one is roll when |λ| > 1 rad/s and spiral otherwise;
- eigenvalues with |λ| below ``tol`` · max(1, ‖A‖) are "neutral".
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ornithopter.errors import ModelError

if TYPE_CHECKING:  # pragma: no cover
    from ornithopter.linear.ltp import LinearModel

__all__ = ["Mode", "modes"]

_LONG = {"u", "w", "q", "theta", "alpha", "x", "z", "h", "north", "down", "airspeed", "vt"}
_LAT = {"v", "p", "r", "phi", "psi", "beta", "y", "east"}


@dataclass(frozen=True, eq=False)
class Mode:
    """One mode of a linear model (a real eigenvalue or a complex-conjugate pair).

    Attributes
    ----------
    name : str
        "short-period-like", "phugoid-like", "roll", "spiral", "Dutch-roll-like",
        "longitudinal", "lateral", "coupled", "neutral" or "mode" (unrecognised states).
    eigenvalue : complex
        λ [1/s] (the one with Im λ ≥ 0 of a pair; for a discrete model the equivalent
        continuous eigenvalue ln(z) / dt).
    frequency : float
        Natural frequency ω_n = |λ| [rad/s].
    damped_frequency : float
        |Im λ| [rad/s].
    damping : float
        Damping ratio ζ = −Re λ / |λ| [-] (1 for a stable real mode, −1 for an unstable one,
        0 for a neutral one).
    time_constant : float
        −1 / Re λ [s] (negative when unstable, inf when neutral).
    period : float
        2π / |Im λ| [s] (inf for a real mode).
    time_to_half : float | None
        ln 2 / (−Re λ) [s] for a stable mode.
    time_to_double : float | None
        ln 2 / Re λ [s] for an unstable mode.
    oscillatory : bool
        Whether the mode is a complex pair.
    dominant_states : tuple of str
        States with |v_i| ≥ 0.3 max |v| in decreasing order (raw state units).
    shape : ndarray
        The eigenvector normalised to max |v_i| = 1 with that entry real positive.
    """

    name: str
    eigenvalue: complex
    frequency: float
    damped_frequency: float
    damping: float
    time_constant: float
    period: float
    time_to_half: float | None
    time_to_double: float | None
    oscillatory: bool
    dominant_states: tuple[str, ...]
    shape: NDArray[np.complex128]


def _key(name: str) -> str:
    return name.strip().lower().replace("_", "").replace(" ", "")


def modes(model: LinearModel, *, tol: float = 1e-9) -> tuple[Mode, ...]:
    """The modes of an LTI model, named when its state names allow (rules in the module
    docstring).

    Parameters
    ----------
    model : LinearModel
        Continuous, or discrete (``dt`` set; eigenvalues z mapped to λ = ln z / dt).
    tol : float
        Relative size below which an eigenvalue counts as zero (neutral).

    Returns
    -------
    tuple of Mode
        Sorted by natural frequency, ascending.
    """
    if not (np.isfinite(tol) and tol >= 0):
        raise ModelError(f"tol must be non-negative, got {tol}")
    A = model.A
    n = A.shape[0]
    z, V = np.linalg.eig(A)
    lam = np.log(z.astype(complex)) / model.dt if model.dt is not None else z.astype(complex)
    scale = max(1.0, float(np.linalg.norm(A, 2)))
    if model.dt is not None:
        scale = max(1.0, float(np.max(np.abs(lam))))
    names = model.state_names
    keys = [_key(s) for s in names]
    long_idx = [i for i, k in enumerate(keys) if k in _LONG]
    lat_idx = [i for i, k in enumerate(keys) if k in _LAT]

    used = np.zeros(n, dtype=bool)
    raw: list[dict] = []
    for i in np.argsort(np.abs(lam)):
        if used[i]:
            continue
        used[i] = True
        li = lam[i]
        osc = abs(li.imag) > tol * scale
        if osc:
            # mark the conjugate as used
            cand = [j for j in range(n) if not used[j]]
            if cand:
                j = min(cand, key=lambda j: abs(lam[j] - np.conj(li)))
                used[j] = True
            if li.imag < 0:
                li = np.conj(li)
                v = np.conj(V[:, i])
            else:
                v = V[:, i]
        else:
            li = complex(li.real, 0.0)
            v = V[:, i]
        mag = np.abs(v)
        imax = int(np.argmax(mag))
        v = v / v[imax] * 1.0  # max entry real positive, = 1
        mag = np.abs(v)
        order = np.argsort(-mag, kind="stable")
        dominant = tuple(names[k] for k in order if mag[k] >= 0.3)
        raw.append({"lam": li, "osc": osc, "v": v, "dominant": dominant})

    # classification
    def weights(v: NDArray) -> tuple[float, float, float]:
        w2 = np.abs(v) ** 2
        total = float(w2.sum())
        wl = float(w2[long_idx].sum()) if long_idx else 0.0
        ws = float(w2[lat_idx].sum()) if lat_idx else 0.0
        return wl / total, ws / total, (wl + ws) / total

    def comp(v: NDArray, key: str) -> float:
        return float(sum(abs(v[i]) for i, k in enumerate(keys) if k == key))

    labels: list[str] = []
    for r in raw:
        if abs(r["lam"]) <= tol * scale:
            labels.append("neutral")
            continue
        wl, ws, wr = weights(r["v"])
        if wr < 0.5:
            labels.append("mode")
        elif wl >= 0.7 * wr:
            labels.append("longitudinal")
        elif ws >= 0.7 * wr:
            labels.append("lateral")
        else:
            labels.append("coupled")

    def pick(group: str, osc: bool) -> list[int]:
        idx = [i for i, r in enumerate(raw) if labels[i] == group and r["osc"] == osc]
        return sorted(idx, key=lambda i: abs(raw[i]["lam"]))

    final = list(labels)
    lo = pick("longitudinal", True)
    if len(lo) >= 2:
        final[lo[-1]] = "short-period-like"
        final[lo[0]] = "phugoid-like"
    elif len(lo) == 1:
        v = raw[lo[0]]["v"]
        speed = comp(v, "u") + comp(v, "airspeed") + comp(v, "vt")
        final[lo[0]] = (
            "phugoid-like" if speed > comp(v, "w") + comp(v, "alpha") else "short-period-like"
        )
    la = pick("lateral", True)
    if la:
        final[la[-1]] = "Dutch-roll-like"
    lr = pick("lateral", False)
    if len(lr) >= 2:
        final[lr[-1]] = "roll"
        final[lr[0]] = "spiral"
    elif len(lr) == 1:
        final[lr[0]] = "roll" if abs(raw[lr[0]]["lam"]) > 1.0 else "spiral"

    out = []
    for r, name in zip(raw, final):
        li = complex(r["lam"])
        wn = abs(li)
        sigma = li.real
        neutral = name == "neutral"
        v = np.array(r["v"])
        v.setflags(write=False)
        out.append(
            Mode(
                name=name,
                eigenvalue=li,
                frequency=float(wn),
                damped_frequency=float(abs(li.imag)),
                damping=0.0 if neutral or wn == 0 else float(-sigma / wn),
                time_constant=float("inf") if neutral or sigma == 0 else float(-1.0 / sigma),
                period=float(2 * np.pi / abs(li.imag)) if r["osc"] else float("inf"),
                time_to_half=float(np.log(2) / -sigma) if sigma < 0 and not neutral else None,
                time_to_double=float(np.log(2) / sigma) if sigma > 0 and not neutral else None,
                oscillatory=bool(r["osc"]),
                dominant_states=r["dominant"],
                shape=v,
            )
        )
    return tuple(sorted(out, key=lambda m: m.frequency))
