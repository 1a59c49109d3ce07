"""Model structure determination: candidate regressors, stepwise regression, orthogonal functions.

Klein, V. and Morelli, E. A., *Aircraft System Identification*, AIAA 2006, §5.4
(stepwise regression with partial F tests; predicted square error, eq. 5.91) and §5.4.3
(multivariate orthogonal functions: Morelli, E. A., "Global nonlinear aerodynamic modeling
using multivariate orthogonal functions", J. Aircraft 32(2), 1995).

Definitions used throughout (Klein & Morelli):

- MSE = (1/N) Σ residual²;
- σ²_max = (1/N) Σ (z − z̄)², computed once from the data and fixed for the whole search;
- PSE = MSE + σ²_max · n_p / N, with n_p counting the bias term;
- partial F of a regressor = (reduction of the residual sum of squares it gives) divided
  by the residual variance s² = SSE/(N − n_p) of the model that includes it; for a term in
  the model this equals (θ_j / s_j)².
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ornithopter.errors import IdentificationError
from ornithopter.sysid.regression import LesqResult, format_table, lesq

__all__ = [
    "Candidates",
    "OrthogonalFunctionsResult",
    "StepRecord",
    "StepwiseResult",
    "harmonic_candidates",
    "orthogonal_functions",
    "polynomial_candidates",
    "stepwise",
]


@dataclass(frozen=True)
class Candidates:
    """A set of candidate regressors.

    Attributes
    ----------
    matrix : ndarray, shape (N, m)
        One candidate per column.
    names : tuple of str
        Their names (e.g. ``"alpha*q"``, ``"alpha^2"``, ``"sin(2*2pi*s)"``).
    """

    matrix: np.ndarray
    names: tuple[str, ...]

    def __post_init__(self) -> None:
        m = np.asarray(self.matrix, dtype=float)
        if m.ndim != 2 or m.shape[1] != len(self.names):
            raise IdentificationError(
                f"candidate matrix {m.shape} does not match {len(self.names)} names"
            )
        if len(set(self.names)) != len(self.names):
            raise IdentificationError("candidate names must be unique")
        object.__setattr__(self, "matrix", m)

    def __add__(self, other: Candidates) -> Candidates:
        return Candidates(np.hstack([self.matrix, other.matrix]), self.names + other.names)

    def select(self, names: Sequence[str]) -> Candidates:
        """The candidates with the given names, in that order."""
        idx = [self.names.index(n) for n in names]
        return Candidates(self.matrix[:, idx], tuple(names))


def _as_variables(variables: Mapping[str, np.ndarray]) -> tuple[list[str], np.ndarray]:
    if not isinstance(variables, Mapping) or not variables:
        raise IdentificationError("variables must be a non-empty mapping name -> array")
    names = [str(k) for k in variables]
    cols = [np.asarray(v, dtype=float) for v in variables.values()]
    n = cols[0].shape
    if any(c.ndim != 1 or c.shape != n for c in cols):
        raise IdentificationError("every variable must be a 1-D array of the same length")
    return names, np.column_stack(cols)


def polynomial_candidates(
    variables: Mapping[str, np.ndarray], order: int, *, cross: bool = True
) -> Candidates:
    """Polynomial terms and cross products of the variables up to a total order.

    Parameters
    ----------
    variables : mapping of str to ndarray (N,)
        Explanatory variables, e.g. ``{"alpha": a, "q": q}``.
    order : int
        Largest total degree (1: the variables themselves).
    cross : bool, default True
        Include cross products (``alpha*q``); otherwise only powers of single variables.

    Returns
    -------
    Candidates
        Ordered by degree, then lexicographically; the bias is not included (the
        structure-determination routines add it).
    """
    if int(order) != order or order < 1:
        raise IdentificationError(f"order must be a positive integer; got {order!r}")
    names, x = _as_variables(variables)
    cols, labels = [], []
    for deg in range(1, int(order) + 1):
        for combo in itertools.combinations_with_replacement(range(len(names)), deg):
            if not cross and len(set(combo)) > 1:
                continue
            cols.append(np.prod(x[:, list(combo)], axis=1))
            parts = []
            for i in sorted(set(combo)):
                k = combo.count(i)
                parts.append(names[i] if k == 1 else f"{names[i]}^{k}")
            labels.append("*".join(parts))
    return Candidates(np.column_stack(cols), tuple(labels))


def harmonic_candidates(
    phase: np.ndarray, n_harmonics: int, *, name: str = "s"
) -> Candidates:
    """Stroke-phase harmonics sin(2πks), cos(2πks), k = 1..n_harmonics.

    Parameters
    ----------
    phase : ndarray (N,)
        Stroke phase s in [0, 1) (DESIGN.md: 0 at the top of the stroke) [-].
    n_harmonics : int
        Number of harmonics.
    name : str, default "s"
        Symbol of the phase in the names.

    Returns
    -------
    Candidates
    """
    s = np.asarray(phase, dtype=float)
    if s.ndim != 1:
        raise IdentificationError("phase must be 1-D")
    if int(n_harmonics) != n_harmonics or n_harmonics < 1:
        raise IdentificationError(f"n_harmonics must be a positive integer; got {n_harmonics!r}")
    cols, labels = [], []
    for k in range(1, int(n_harmonics) + 1):
        cols += [np.sin(2 * np.pi * k * s), np.cos(2 * np.pi * k * s)]
        labels += [f"sin({k}*2pi*{name})", f"cos({k}*2pi*{name})"]
    return Candidates(np.column_stack(cols), tuple(labels))


@dataclass(frozen=True)
class StepRecord:
    """One step of a stepwise search.

    Attributes
    ----------
    action : str
        ``"start"``, ``"enter"`` or ``"remove"``.
    name : str
        The regressor entered or removed (``""`` for the start).
    f_value : float
        Its partial F.
    pse : float
        PSE of the model after the step.
    r2 : float
        R² after the step [fraction].
    n_params : int
        Parameters after the step, bias included.
    """

    action: str
    name: str
    f_value: float
    pse: float
    r2: float
    n_params: int


@dataclass(frozen=True)
class StepwiseResult:
    """Result of :func:`stepwise`.

    Attributes
    ----------
    selected : tuple of str
        Names of the chosen candidates, in order of entry (bias excluded).
    fit : LesqResult
        The final least-squares fit (bias first when ``bias=True``).
    pse : float
        Its predicted square error.
    sigma2_max : float
        The fixed σ²_max used in PSE.
    history : tuple of StepRecord
        Every step taken.
    candidates : tuple of str
        All candidate names.
    f_to_enter : tuple of float
        For each candidate left out (in ``candidates`` order, skipping the selected), its
        partial F to enter the final model.
    """

    selected: tuple[str, ...]
    fit: LesqResult
    pse: float
    sigma2_max: float
    history: tuple[StepRecord, ...]
    candidates: tuple[str, ...]
    f_to_enter: tuple[float, ...] = ()

    @property
    def excluded(self) -> tuple[str, ...]:
        """Candidates not in the model."""
        return tuple(c for c in self.candidates if c not in self.selected)

    def table(self) -> str:
        """SIDPAC-style table: the model's terms (estimate, std err, % err, included), then
        every excluded candidate with its partial F to enter."""
        text = format_table(self.fit, title=f"stepwise regression, PSE = {self.pse:.5g}",
                            included=[True] * self.fit.n_params)
        if not self.excluded:
            return text
        width = max(9, *(len(n) for n in self.candidates))
        lines = [text, f"{'Excluded':<{width}}  {'F to enter':>13}  In"]
        for name, f in zip(self.excluded, self.f_to_enter):
            lines.append(f"{name:<{width}}  {f:>13.4g}  no")
        return "\n".join(lines)


def _pse(sse: float, n: int, n_p: int, s2max: float) -> float:
    return sse / n + s2max * n_p / n


def _sse(X: np.ndarray, z: np.ndarray) -> float:
    if X.shape[1] == 0:
        return float(z @ z)
    theta, *_ = np.linalg.lstsq(X, z, rcond=None)
    r = z - X @ theta
    return float(r @ r)


def _prepare(candidates: Candidates | np.ndarray, z: np.ndarray, names):
    if isinstance(candidates, Candidates):
        cand = candidates
        if names is not None:
            raise IdentificationError("names are taken from the Candidates object")
    else:
        m = np.asarray(candidates, dtype=float)
        if m.ndim != 2:
            raise IdentificationError(f"candidates must be (N, m); got {m.shape}")
        cand = Candidates(m, tuple(names) if names else tuple(f"x{i}" for i in range(m.shape[1])))
    z = np.asarray(z, dtype=float)
    if z.ndim != 1 or z.shape[0] != cand.matrix.shape[0]:
        raise IdentificationError(
            f"z must be 1-D with {cand.matrix.shape[0]} samples; got {z.shape}"
        )
    if not (np.all(np.isfinite(cand.matrix)) and np.all(np.isfinite(z))):
        raise IdentificationError("candidates and z must be finite")
    return cand, z


def stepwise(
    candidates: Candidates | np.ndarray,
    z: np.ndarray,
    *,
    names: Sequence[str] | None = None,
    f_in: float = 4.0,
    f_out: float = 4.0,
    bias: bool = True,
    max_steps: int | None = None,
) -> StepwiseResult:
    """Stepwise regression with partial F tests, stopped at the minimum PSE.

    Starting from the bias alone, each step enters the candidate with the largest
    partial F (equivalently the largest partial correlation with the residual) if that F
    is at least ``f_in``, then removes, one at a time, included terms whose partial F
    has fallen below ``f_out``. The search stops when no candidate passes ``f_in`` or when
    the PSE would rise (its minimum has been reached): Klein & Morelli (2006) §5.4.1 and
    eq. (5.91). PSE = MSE + σ²_max n_p / N, MSE = (1/N) Σ res², σ²_max = (1/N) Σ (z − z̄)²
    fixed for the whole search, n_p counting the bias.

    Parameters
    ----------
    candidates : Candidates or ndarray (N, m)
        Candidate regressors (no bias column: it is added when ``bias``).
    z : ndarray (N,)
        Response.
    names : sequence of str, optional
        Candidate names when ``candidates`` is a plain array.
    f_in, f_out : float, default 4.0
        Partial F to enter and to leave (Klein & Morelli's defaults).
    bias : bool, default True
        Always include a bias term (first column of the final fit).
    max_steps : int, optional
        Safety cap on steps (default 4·m + 4).

    Returns
    -------
    StepwiseResult
    """
    cand, z = _prepare(candidates, z, names)
    Xc = cand.matrix
    n, m = Xc.shape
    if f_out > f_in:
        raise IdentificationError(f"f_out ({f_out}) must not exceed f_in ({f_in}): it could cycle")
    s2max = float(np.mean((z - z.mean()) ** 2))
    base = np.ones((n, 1)) if bias else np.zeros((n, 0))
    sel: list[int] = []

    def design(idx: list[int]) -> np.ndarray:
        return np.hstack([base, Xc[:, idx]])

    def r2_of(sse: float) -> float:
        return 1.0 - sse / (n * s2max) if s2max > 0 else 1.0

    sse = _sse(design(sel), z)
    pse = _pse(sse, n, base.shape[1], s2max)
    history = [StepRecord("start", "", 0.0, pse, r2_of(sse), base.shape[1])]
    steps = 0
    cap = 4 * m + 4 if max_steps is None else int(max_steps)
    while steps < cap:
        steps += 1
        best, best_f, best_sse = -1, -np.inf, sse
        n_p_new = base.shape[1] + len(sel) + 1
        if n_p_new >= n:
            break
        for j in range(m):
            if j in sel:
                continue
            s_new = _sse(design([*sel, j]), z)
            dof = n - n_p_new
            f = (sse - s_new) / (s_new / dof) if s_new > 0 else np.inf
            if f > best_f:
                best, best_f, best_sse = j, f, s_new
        if best < 0 or best_f < f_in:
            break
        new_pse = _pse(best_sse, n, n_p_new, s2max)
        if new_pse >= pse:
            break  # minimum PSE reached
        sel.append(best)
        sse, pse = best_sse, new_pse
        history.append(StepRecord("enter", cand.names[best], float(best_f), pse, r2_of(sse),
                                  base.shape[1] + len(sel)))
        while len(sel) > 1:
            n_p = base.shape[1] + len(sel)
            s2 = sse / (n - n_p)
            fs = []
            for j in sel:
                rest = [k for k in sel if k != j]
                fs.append((_sse(design(rest), z) - sse) / s2 if s2 > 0 else np.inf)
            k = int(np.argmin(fs))
            if fs[k] >= f_out:
                break
            gone = sel.pop(k)
            sse = _sse(design(sel), z)
            pse = _pse(sse, n, n_p - 1, s2max)
            history.append(StepRecord("remove", cand.names[gone], float(fs[k]), pse,
                                      r2_of(sse), n_p - 1))
    labels = (("bias",) if bias else ()) + tuple(cand.names[j] for j in sel)
    if not labels:
        raise IdentificationError("no regressor entered and bias=False: nothing to fit")
    fit = lesq(design(sel), z, names=labels)
    f_enter = []
    n_p1 = base.shape[1] + len(sel) + 1
    for j in range(m):
        if j in sel:
            continue
        if n_p1 >= n:
            f_enter.append(float("nan"))
            continue
        s_new = _sse(design([*sel, j]), z)
        f_enter.append((sse - s_new) / (s_new / (n - n_p1)) if s_new > 0 else np.inf)
    return StepwiseResult(
        selected=tuple(cand.names[j] for j in sel),
        fit=fit,
        pse=pse,
        sigma2_max=s2max,
        history=tuple(history),
        candidates=cand.names,
        f_to_enter=tuple(float(f) for f in f_enter),
    )


@dataclass(frozen=True)
class OrthogonalFunctionsResult:
    """Result of :func:`orthogonal_functions`.

    Attributes
    ----------
    selected : tuple of str
        Candidates retained at the minimum PSE, in order of their orthogonal function's
        contribution (bias excluded).
    ranking : tuple of str
        Every candidate in the order it was ranked.
    pse : ndarray
        PSE after 0, 1, 2, ... ranked functions (beyond the bias).
    theta : ndarray
        Ordinary parameters (bias first when used) back-transformed from the orthogonal
        function coefficients.
    orthogonal_coefficients : ndarray
        The coefficients a_j of the orthogonal functions.
    fit : LesqResult
        Ordinary least squares on the retained regressors (its theta equals ``theta``), for
        standard errors and fit statistics.
    sigma2_max : float
        The fixed σ²_max used in PSE.
    """

    selected: tuple[str, ...]
    ranking: tuple[str, ...]
    pse: np.ndarray
    theta: np.ndarray
    orthogonal_coefficients: np.ndarray
    fit: LesqResult
    sigma2_max: float


def orthogonal_functions(
    candidates: Candidates | np.ndarray,
    z: np.ndarray,
    *,
    names: Sequence[str] | None = None,
    bias: bool = True,
    max_terms: int | None = None,
) -> OrthogonalFunctionsResult:
    """Multivariate orthogonal function modelling with a PSE stop (Morelli 1995).

    Each step Gram–Schmidt-orthogonalises every remaining candidate ξ_j against the
    orthogonal functions already chosen, p_j = ξ_j − Σ_k (p_kᵀξ_j / p_kᵀp_k) p_k, and
    ranks it by the reduction of the cost it gives, (p_jᵀz)²/(p_jᵀp_j); the best one is
    taken. Because the p_j are mutually orthogonal, the residual sum of squares after n
    functions is zᵀz − Σ (p_jᵀz)²/(p_jᵀp_j) and the PSE (same definition as
    :func:`stepwise`) is computed for every n; the model is the prefix at minimum PSE.
    The orthogonal coefficients a_j = p_jᵀz/p_jᵀp_j are transformed back to the ordinary
    parameters through the unit upper-triangular Gram–Schmidt matrix G (Ξ = P G, so
    θ = G⁻¹ a): Klein & Morelli (2006) §5.4.3.

    Parameters
    ----------
    candidates : Candidates or ndarray (N, m)
        Candidate regressors (no bias column).
    z : ndarray (N,)
        Response.
    names : sequence of str, optional
        Names when ``candidates`` is an array.
    bias : bool, default True
        The first orthogonal function is the constant (always kept).
    max_terms : int, optional
        Rank at most this many candidates (default all, limited by N).

    Returns
    -------
    OrthogonalFunctionsResult
    """
    cand, z = _prepare(candidates, z, names)
    Xc = cand.matrix
    n, m = Xc.shape
    s2max = float(np.mean((z - z.mean()) ** 2))
    funcs: list[np.ndarray] = [np.ones(n)] if bias else []
    order: list[int] = []
    remaining = list(range(m))
    n0 = len(funcs)
    limit = min(m, n - n0 - 1) if max_terms is None else min(int(max_terms), m, n - n0 - 1)
    sse = float(z @ z)
    if bias:
        sse -= float(funcs[0] @ z) ** 2 / n
    sse_path = [sse]
    tiny = 1e-10
    for _ in range(limit):
        best, best_gain, best_p = -1, -1.0, None
        for j in remaining:
            p = Xc[:, j].copy()
            for f in funcs:  # modified Gram-Schmidt, twice for stability
                p -= (f @ p) / (f @ f) * f
            for f in funcs:
                p -= (f @ p) / (f @ f) * f
            pp = p @ p
            if pp <= tiny * max(Xc[:, j] @ Xc[:, j], 1e-300):
                continue  # linearly dependent on those already chosen
            gain = (p @ z) ** 2 / pp
            if gain > best_gain:
                best, best_gain, best_p = j, gain, p
        if best < 0:
            break
        funcs.append(best_p)
        order.append(best)
        remaining.remove(best)
        sse -= best_gain
        sse_path.append(max(sse, 0.0))
    pse = np.array([_pse(s, n, n0 + k, s2max) for k, s in enumerate(sse_path)])
    k_best = int(np.argmin(pse))
    keep = order[:k_best]
    P = np.column_stack(funcs[: n0 + k_best]) if n0 + k_best else np.zeros((n, 0))
    a = (P.T @ z) / np.sum(P**2, axis=0)
    Xi = np.hstack([np.ones((n, 1)) if bias else np.zeros((n, 0)), Xc[:, keep]])
    # Xi = P G with G unit upper triangular: G_kj = p_kᵀ ξ_j / p_kᵀ p_k
    G = (P.T @ Xi) / np.sum(P**2, axis=0)[:, None]
    G = np.triu(G)
    theta = np.linalg.solve(G, a) if G.size else a
    labels = (("bias",) if bias else ()) + tuple(cand.names[j] for j in keep)
    if not labels:
        raise IdentificationError("no term retained and bias=False: nothing to fit")
    fit = lesq(Xi, z, names=labels)
    return OrthogonalFunctionsResult(
        selected=tuple(cand.names[j] for j in keep),
        ranking=tuple(cand.names[j] for j in order),
        pse=pse,
        theta=theta,
        orthogonal_coefficients=a,
        fit=fit,
        sigma2_max=s2max,
    )
