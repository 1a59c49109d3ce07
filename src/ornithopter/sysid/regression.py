"""Equation-error (ordinary least-squares) regression with honest error bounds.

Klein, V. and Morelli, E. A., *Aircraft System Identification: Theory and Practice*,
AIAA Education Series, 2006, chapter 5 ("Regression methods"); the coloured-residual
correction of Morelli, E. A. and Klein, V., J. Guidance, Control, and Dynamics 20(6),
1997, pp. 1162-1166.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ornithopter.errors import IdentificationError, IllConditionedWarning
from ornithopter.sysid._colour import coloured_middle

__all__ = [
    "FitStatistics",
    "LesqResult",
    "ResidualDiagnostics",
    "fit_statistics",
    "format_table",
    "lesq",
    "residual_diagnostics",
]


@dataclass(frozen=True)
class LesqResult:
    """Result of :func:`lesq`.

    For a single response z (N,) the arrays have the shapes given; for K responses
    z (N, K) solved with the same regressors, a trailing axis of length K is added
    (``theta`` (n_p, K), ``cov`` (n_p, n_p, K), ``r2`` (K,), ...).

    Attributes
    ----------
    theta : ndarray, (n_p,)
        Parameter estimates θ̂ = (XᵀX)⁻¹Xᵀz (Klein & Morelli eq. 5.8).
    cov : ndarray, (n_p, n_p)
        Covariance σ̂²(XᵀX)⁻¹ assuming white residuals (eq. 5.11).
    std_err : ndarray, (n_p,)
        Square roots of the diagonal of ``cov``.
    cov_corrected : ndarray, (n_p, n_p)
        (XᵀX)⁻¹[Σ_i Σ_j x_i R_vv(i−j) x_jᵀ](XᵀX)⁻¹ with R_vv the residual
        autocorrelation (Morelli & Klein 1997, eq. 13; Klein & Morelli eq. 5.58).
    std_err_corrected : ndarray, (n_p,)
        Square roots of the diagonal of ``cov_corrected`` (coloured residuals).
    r2 : float
        Coefficient of determination R² = 1 − Σv²/Σ(z − z̄)² (eq. 5.25), as a fraction.
    fit_error : float
        Fit-error variance σ̂² = Σv²/(N − n_p) (eq. 5.14) [units of z squared].
    residuals : ndarray, (N,)
        v = z − Xθ̂.
    condition_number : float
        Condition number of X with its columns scaled to unit length (scale-invariant).
    correlation : ndarray, (n_p, n_p)
        Correlation matrix of the estimates, cov_ij / sqrt(cov_ii cov_jj).
    names : tuple of str
        Regressor names (``x0, x1, ...`` when not given).
    n_samples : int
        N.
    """

    theta: np.ndarray
    cov: np.ndarray
    std_err: np.ndarray
    cov_corrected: np.ndarray
    std_err_corrected: np.ndarray
    r2: float | np.ndarray
    fit_error: float | np.ndarray
    residuals: np.ndarray
    condition_number: float
    correlation: np.ndarray
    names: tuple[str, ...]
    n_samples: int

    @property
    def n_params(self) -> int:
        """Number of estimated parameters n_p."""
        return len(self.names)

    @property
    def percent_error(self) -> np.ndarray:
        """100·(corrected standard error)/|estimate| [%] (SIDPAC's "% error")."""
        with np.errstate(divide="ignore"):
            return 100.0 * self.std_err_corrected / np.abs(self.theta)

    def table(self, *, title: str | None = None) -> str:
        """The SIDPAC-style table of this fit (see :func:`format_table`)."""
        return format_table(self, title=title)


def _validate(X: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    X = np.asarray(X, dtype=float)
    z = np.asarray(z, dtype=float)
    if X.ndim == 1:
        X = X[:, None]
    if X.ndim != 2:
        raise IdentificationError(f"X must be (N, n_p); got shape {X.shape}")
    if z.ndim not in (1, 2) or z.shape[0] != X.shape[0]:
        raise IdentificationError(
            f"z must be (N,) or (N, K) with N = {X.shape[0]} rows of X; got shape {z.shape}"
        )
    if not (np.all(np.isfinite(X)) and np.all(np.isfinite(z))):
        raise IdentificationError("X and z must be finite (no NaN or inf)")
    n, p = X.shape
    if n <= p:
        raise IdentificationError(f"need more samples than parameters: N = {n} <= n_p = {p}")
    return X, z


def _names(names: Sequence[str] | None, p: int) -> tuple[str, ...]:
    if names is None:
        return tuple(f"x{i}" for i in range(p))
    names = tuple(str(s) for s in names)
    if len(names) != p:
        raise IdentificationError(f"{len(names)} names given for {p} regressors")
    return names


def lesq(
    X: np.ndarray,
    z: np.ndarray,
    *,
    names: Sequence[str] | None = None,
    cond_limit: float = 1.0e4,
    max_lag: int | str | None = "auto",
) -> LesqResult:
    """Ordinary least-squares (equation-error) estimate with covariance and fit statistics.

    Solves z = Xθ + v in the least-squares sense (Klein & Morelli 2006, §5.1) through the
    SVD of the column-scaled regressor matrix, and reports the standard errors for white
    residuals and, following Morelli & Klein (1997), corrected for coloured residuals.

    Parameters
    ----------
    X : array_like, shape (N, n_p)
        Every regressor in a column, including any bias (column of ones).
    z : array_like, shape (N,) or (N, K)
        Measured response (K responses sharing the same regressors are solved at once).
    names : sequence of str, optional
        Regressor names, used in tables and warnings.
    cond_limit : float, default 1e4
        Warn with :class:`~ornithopter.errors.IllConditionedWarning` when the condition
        number of X with unit-length columns exceeds this.
    max_lag : int, "auto" or None, default "auto"
        Largest residual-autocorrelation lag used in the coloured-residual correction.
        ``None`` sums every lag of the biased sample autocorrelation, exactly as in
        Morelli & Klein (1997); that sum is biased low for slowly varying regressors
        (the residuals are orthogonal to them). With an int or ``"auto"`` (twice the first
        lag where the residual autocorrelation is inside the white-noise 95 % band
        2/sqrt(N)) the autocorrelation is truncated there and the bias that the
        least-squares projection puts into it is removed by solving E[R̂] = A r for the
        noise autocovariance r (our refinement; see ``sysid._colour``).

    Returns
    -------
    LesqResult

    Raises
    ------
    IdentificationError
        If N <= n_p, the data are not finite, or X is rank deficient (numerically:
        a singular value of the scaled X below max(N, n_p)·eps·s_max).

    Warns
    -----
    IllConditionedWarning
        With the condition number and the most correlated pairs of estimates.

    Examples
    --------
    >>> import numpy as np
    >>> from ornithopter.sysid import lesq
    >>> t = np.linspace(0, 1, 50)
    >>> fit = lesq(np.column_stack([np.ones_like(t), t]), 2 + 3 * t)
    >>> np.round(fit.theta, 12).tolist()
    [2.0, 3.0]
    """
    X, z = _validate(X, z)
    if isinstance(max_lag, str) and max_lag != "auto":
        raise IdentificationError(f"max_lag must be an int, 'auto' or None; got {max_lag!r}")
    n, p = X.shape
    labels = _names(names, p)
    scale = np.linalg.norm(X, axis=0)
    if np.any(scale == 0.0):
        bad = [labels[i] for i in np.flatnonzero(scale == 0.0)]
        raise IdentificationError(f"rank deficient: regressor(s) {bad} are identically zero")
    Xs = X / scale
    U, s, Vt = np.linalg.svd(Xs, full_matrices=False)
    cond = float(s[0] / s[-1]) if s[-1] > 0 else np.inf
    tol = max(n, p) * np.finfo(float).eps * s[0]
    if s[-1] <= tol:
        raise IdentificationError(
            f"rank deficient regressors: rank {int(np.sum(s > tol))} < n_p = {p} "
            f"(condition number {cond:.3g})"
        )
    # theta = V S^-1 U^T z, unscaled
    coef = Vt.T @ ((U.T @ z) / (s if z.ndim == 1 else s[:, None]))
    theta = coef / (scale if z.ndim == 1 else scale[:, None])
    inv_xtx = (Vt.T / s**2) @ Vt / np.outer(scale, scale)
    inv_xtx = 0.5 * (inv_xtx + inv_xtx.T)
    res = z - X @ theta
    dof = n - p
    sse = np.sum(res**2, axis=0)
    s2 = sse / dof
    cov = inv_xtx * s2 if z.ndim == 1 else inv_xtx[:, :, None] * s2
    middle = coloured_middle(
        X, res, max_lag=max_lag, debias=None if max_lag is None else U, orthonormal=True
    )
    if z.ndim == 1:
        cov_c = inv_xtx @ middle @ inv_xtx
    else:
        cov_c = np.einsum("ab,bck,cd->adk", inv_xtx, middle, inv_xtx)
    cov_c = 0.5 * (cov_c + np.swapaxes(cov_c, 0, 1))
    zc = z - z.mean(axis=0)
    sst = np.sum(zc**2, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        r2 = 1.0 - sse / sst
    d = np.sqrt(np.diag(inv_xtx))
    corr = inv_xtx / np.outer(d, d)
    if cond > cond_limit:
        iu = np.triu_indices(p, 1)
        order = np.argsort(-np.abs(corr[iu]))[:3]
        pairs = ", ".join(
            f"({labels[iu[0][k]]}, {labels[iu[1][k]]}): {corr[iu][k]:+.4f}" for k in order
        )
        warnings.warn(
            f"ill-conditioned regressors: condition number {cond:.3g} > {cond_limit:.3g}; "
            f"most correlated estimates {pairs}",
            IllConditionedWarning,
            stacklevel=2,
        )
    diag = np.diagonal(cov, axis1=0, axis2=1)
    diag_c = np.diagonal(cov_c, axis1=0, axis2=1)
    if z.ndim == 1:
        std = np.sqrt(diag)
        std_c = np.sqrt(np.maximum(diag_c, 0.0))
        r2 = float(r2)
        s2 = float(s2)
    else:
        std = np.sqrt(diag).T
        std_c = np.sqrt(np.maximum(diag_c, 0.0)).T
    return LesqResult(
        theta=theta,
        cov=cov,
        std_err=std,
        cov_corrected=cov_c,
        std_err_corrected=std_c,
        r2=r2,
        fit_error=s2,
        residuals=res,
        condition_number=cond,
        correlation=corr,
        names=labels,
        n_samples=n,
    )


def format_table(
    fit: LesqResult,
    *,
    title: str | None = None,
    included: Sequence[bool] | None = None,
    corrected: bool = True,
) -> str:
    """Format a fit as a SIDPAC-style parameter table.

    Columns: parameter name, estimate, standard error, percent error
    (100·std err/|estimate|) and, when ``included`` is given, whether the term is in
    the model (Klein & Morelli 2006, §5.4 tables).

    Parameters
    ----------
    fit : LesqResult
        A single-response fit.
    title : str, optional
        A heading line.
    included : sequence of bool, optional
        One flag per parameter.
    corrected : bool, default True
        Use the coloured-residual standard errors (else the white-residual ones).

    Returns
    -------
    str
    """
    if np.ndim(fit.theta) != 1:
        raise IdentificationError("format_table needs a single-response fit")
    se = fit.std_err_corrected if corrected else fit.std_err
    if included is not None and len(included) != fit.n_params:
        raise IdentificationError("included must have one flag per parameter")
    width = max(9, *(len(n) for n in fit.names))
    head = f"{'Parameter':<{width}}  {'Estimate':>13}  {'Std Error':>11}  {'% Error':>8}"
    if included is not None:
        head += "  In"
    lines = [] if title is None else [title]
    lines += [head, "-" * len(head)]
    for i, name in enumerate(fit.names):
        pct = 100.0 * se[i] / abs(fit.theta[i]) if fit.theta[i] != 0 else np.inf
        row = f"{name:<{width}}  {fit.theta[i]:>13.5e}  {se[i]:>11.4e}  {pct:>8.2f}"
        if included is not None:
            row += "  " + ("yes" if included[i] else "no")
        lines.append(row)
    lines.append("-" * len(head))
    kind = "coloured-residual corrected" if corrected else "white residuals"
    lines.append(
        f"R^2 = {100 * fit.r2:.2f} %   fit error s = {np.sqrt(fit.fit_error):.4e}   "
        f"N = {fit.n_samples}   cond = {fit.condition_number:.3g}   std err: {kind}"
    )
    return "\n".join(lines)


@dataclass(frozen=True)
class FitStatistics:
    """Goodness of fit of a model output to a measurement (per output channel).

    Attributes
    ----------
    r2 : ndarray (n_y,)
        Coefficient of determination 1 − Σ(z − y)²/Σ(z − z̄)² [fraction].
    rms : ndarray (n_y,)
        Root-mean-square error sqrt(mean((z − y)²)) [unit of z].
    theil : ndarray (n_y,)
        Theil's inequality coefficient
        U = rms(z − y) / (rms(z) + rms(y)), 0 (perfect) .. 1 (Theil 1961; used for model
        validation by Klein & Morelli 2006 §5.5 and by Grauer & Hubbard).
    """

    r2: np.ndarray
    rms: np.ndarray
    theil: np.ndarray


def fit_statistics(z: np.ndarray, y: np.ndarray) -> FitStatistics:
    """R², RMS error and Theil's inequality coefficient of a fit.

    Parameters
    ----------
    z : ndarray (N,) or (N, n_y)
        Measurements.
    y : ndarray, same shape as ``z``
        Model outputs.

    Returns
    -------
    FitStatistics
        Arrays of length n_y (1 for 1-D input).
    """
    z = np.asarray(z, dtype=float)
    y = np.asarray(y, dtype=float)
    if z.shape != y.shape or z.ndim not in (1, 2) or z.shape[0] < 2:
        raise IdentificationError(f"z and y must have the same (N,) or (N, n_y) shape: "
                                  f"{z.shape}, {y.shape}")
    if z.ndim == 1:
        z, y = z[:, None], y[:, None]
    e = z - y
    sst = np.sum((z - z.mean(axis=0)) ** 2, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        r2 = 1.0 - np.sum(e**2, axis=0) / sst
        rms = np.sqrt(np.mean(e**2, axis=0))
        theil = rms / (np.sqrt(np.mean(z**2, axis=0)) + np.sqrt(np.mean(y**2, axis=0)))
    return FitStatistics(r2=r2, rms=rms, theil=theil)


@dataclass(frozen=True)
class ResidualDiagnostics:
    """Whiteness check of residuals.

    Attributes
    ----------
    lags : ndarray (L+1,)
        Lags 0..L [samples].
    rho : ndarray (L+1,) or (L+1, n_y)
        Normalised autocorrelation R(k)/R(0).
    band : float
        The 95 % band ±1.96/sqrt(N) of white noise (Box & Jenkins).
    fraction_outside : float or ndarray
        Fraction of lags 1..L with |rho| beyond the band (about 0.05 for white residuals).
    """

    lags: np.ndarray
    rho: np.ndarray
    band: float
    fraction_outside: float | np.ndarray


def residual_diagnostics(residuals: np.ndarray, *, max_lag: int = 50) -> ResidualDiagnostics:
    """Normalised residual autocorrelation with the white-noise band.

    Parameters
    ----------
    residuals : ndarray (N,) or (N, n_y)
        Residual sequences.
    max_lag : int, default 50
        Largest lag L (at most N − 1).

    Returns
    -------
    ResidualDiagnostics
    """
    from ornithopter.sysid._colour import autocorrelation

    v = np.asarray(residuals, dtype=float)
    if v.ndim not in (1, 2) or v.shape[0] < 3 or not np.all(np.isfinite(v)):
        raise IdentificationError("residuals must be finite, (N,) or (N, n_y) with N >= 3")
    if int(max_lag) != max_lag or max_lag < 1:
        raise IdentificationError(f"max_lag must be a positive integer; got {max_lag!r}")
    n = v.shape[0]
    lag = min(int(max_lag), n - 1)
    r = autocorrelation(v - v.mean(axis=0))[: lag + 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        rho = r / r[0]
    band = 1.959964 / np.sqrt(n)
    out = np.mean(np.abs(rho[1:]) > band, axis=0)
    return ResidualDiagnostics(lags=np.arange(lag + 1), rho=rho, band=float(band),
                               fraction_outside=float(out) if v.ndim == 1 else out)
