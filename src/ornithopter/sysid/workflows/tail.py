"""Tail aerodynamics from wind-tunnel data: stepwise regression of the tail polynomial.

Each coefficient C_X ... C_n of a :class:`~.wind_tunnel.WindTunnelData` sweep is modelled
as a polynomial in (alpha_t, beta_t, V), the structure of the book's identified tail model
(Grauer & Hubbard 2013, ch. 6; Grauer et al., AIAA 2010-7632), and its terms are chosen
by stepwise regression stopped at the minimum predicted square error (Klein & Morelli,
*Aircraft System Identification*, 2006, §5.4, eq. 5.91) over the candidates
alpha^i beta^j V^k, 0 < i + j + k, i + j <= ``angle_order``, k <= ``speed_order``.
The result's coefficient tables use the term syntax of the vehicle file's regression
surfaces (``"1"``, ``"alpha^2*V"``), so they can be flown directly.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ornithopter.aero.regression import OUTPUTS
from ornithopter.errors import IdentificationError
from ornithopter.sysid.structure import Candidates, StepwiseResult, stepwise
from ornithopter.sysid.workflows.wind_tunnel import WindTunnelData

__all__ = ["TailIdentification", "identify_tail", "monomial_candidates"]


def monomial_candidates(variables: Mapping[str, np.ndarray], *, max_order: Mapping[str, int],
                        total_order: int) -> Candidates:
    """Monomials prod x_v^{e_v} with 1 <= sum e_v <= total_order and e_v <= max_order[v].

    Names follow the regression-surface syntax (``"alpha^2*V"``), variables in the order
    given. The constant is not included (stepwise adds the bias).

    Parameters
    ----------
    variables : mapping of str to ndarray (N,)
        Explanatory variables.
    max_order : mapping of str to int
        Largest power of each variable.
    total_order : int
        Largest total degree.
    """
    names = list(variables)
    cols = [np.asarray(variables[k], dtype=float) for k in names]
    caps = [int(max_order.get(k, total_order)) for k in names]
    out, labels = [], []
    ranges = [range(c + 1) for c in caps]
    exps = sorted((e for e in np.ndindex(*[len(r) for r in ranges])
                   if 0 < sum(e) <= total_order), key=lambda e: (sum(e), [-x for x in e]))
    for e in exps:
        col = np.ones_like(cols[0])
        parts = []
        for k, p in enumerate(e):
            if p:
                col = col * cols[k] ** p
                parts.append(names[k] if p == 1 else f"{names[k]}^{p}")
        out.append(col)
        labels.append("*".join(parts))
    return Candidates(np.column_stack(out), tuple(labels))


@dataclass(frozen=True)
class TailIdentification:
    """Result of :func:`identify_tail`.

    Attributes
    ----------
    outputs : tuple of str
        The coefficients modelled (``"CX"`` ... ``"Cn"``).
    results : tuple of StepwiseResult
        One stepwise search per output (same order).
    data : WindTunnelData
        The sweep.
    """

    outputs: tuple[str, ...]
    results: tuple[StepwiseResult, ...]
    data: WindTunnelData

    def result(self, output: str) -> StepwiseResult:
        """The stepwise result of one output."""
        if output not in self.outputs:
            raise IdentificationError(f"{output!r} was not identified (have {self.outputs})")
        return self.results[self.outputs.index(output)]

    def coefficients(self) -> dict[str, dict[str, float]]:
        """Output -> {term: estimate}, terms in the vehicle-file syntax ("1" = bias)."""
        out = {}
        for name, res in zip(self.outputs, self.results):
            out[name] = {("1" if n == "bias" else n): float(v)
                         for n, v in zip(res.fit.names, res.fit.theta)}
        return out

    def predict(self, output: str, alpha: np.ndarray, beta: np.ndarray,
                speed: np.ndarray) -> np.ndarray:
        """The identified polynomial of ``output`` at (alpha [rad], beta [rad], V [m/s])."""
        res = self.result(output)
        env = {"alpha": np.asarray(alpha, float), "beta": np.asarray(beta, float),
               "V": np.asarray(speed, float)}
        y = np.zeros(np.broadcast(*env.values()).shape)
        for n, v in zip(res.fit.names, res.fit.theta):
            term = np.ones_like(y)
            if n != "bias":
                for f in n.split("*"):
                    base, _, p = f.partition("^")
                    term = term * env[base] ** (int(p) if p else 1)
            y = y + v * term
        return y

    def table(self) -> str:
        """SIDPAC-style tables of every output (estimate, std error, % error, included)."""
        blocks = []
        for name, res in zip(self.outputs, self.results):
            blocks.append(f"== tail {name} ==\n{res.table()}")
        return "\n\n".join(blocks)


def identify_tail(
    data: WindTunnelData,
    *,
    outputs: Sequence[str] = OUTPUTS,
    angle_order: int = 3,
    speed_order: int = 1,
    f_in: float = 4.0,
    f_out: float = 4.0,
) -> TailIdentification:
    """Stepwise identification of the tail polynomial from a wind-tunnel sweep.

    Parameters
    ----------
    data : WindTunnelData
        Balance readings (:func:`~.wind_tunnel.wind_tunnel_sweep`).
    outputs : sequence of str
        Coefficients to model (default all six).
    angle_order : int, default 3
        Largest total degree of the candidates in (alpha, beta).
    speed_order : int, default 1
        Largest power of V in a candidate.
    f_in, f_out : float, default 4
        Partial F to enter / leave (Klein & Morelli's defaults).

    Returns
    -------
    TailIdentification
    """
    if not isinstance(data, WindTunnelData):
        raise IdentificationError(f"data must be WindTunnelData, got {type(data).__name__}")
    outs = tuple(outputs)
    bad = [o for o in outs if o not in OUTPUTS]
    if bad or not outs:
        raise IdentificationError(f"unknown outputs {bad} (known: {OUTPUTS})")
    if int(angle_order) != angle_order or angle_order < 1:
        raise IdentificationError(f"angle_order must be a positive integer, got {angle_order!r}")
    if int(speed_order) != speed_order or speed_order < 0:
        raise IdentificationError(f"speed_order must be >= 0, got {speed_order!r}")
    variables = {"alpha": data.alpha, "beta": data.beta, "V": data.speed}
    cand = monomial_candidates(variables, max_order={"V": int(speed_order)},
                               total_order=int(angle_order) + int(speed_order))
    keep = [i for i, n in enumerate(cand.names)
            if sum(_power(f) for f in n.split("*") if not f.startswith("V")) <= angle_order]
    cand = Candidates(cand.matrix[:, keep], tuple(cand.names[i] for i in keep))
    results = tuple(stepwise(cand, data.coefficient(o), f_in=f_in, f_out=f_out) for o in outs)
    return TailIdentification(outs, results, data)


def _power(factor: str) -> int:
    _, _, p = factor.partition("^")
    return int(p) if p else 1
