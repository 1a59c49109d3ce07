"""Residual autocorrelation and the coloured-residual covariance correction.

Morelli, E. A. and Klein, V., "Accurate estimation of the parameter covariance matrix
from flight data with coloured residuals", J. Guidance, Control, and Dynamics 20(6),
1997; Klein & Morelli, *Aircraft System Identification*, AIAA 2006, §5.2.3 and §6.4.
Everything here is private to :mod:`ornithopter.sysid`.
"""

from __future__ import annotations

import numpy as np


def _next_fast(n: int) -> int:
    """Smallest power of two >= n."""
    return 1 << max(int(n) - 1, 0).bit_length()


def auto_lag(r: np.ndarray) -> np.ndarray:
    """Automatic truncation lag of a residual autocorrelation.

    Twice the first lag at which the normalised autocorrelation R(k)/R(0) falls inside
    the 95 % band of white noise, 2/sqrt(N) (Box & Jenkins' large-lag standard error),
    at most 4 sqrt(N) (beyond that the record holds too few independent stretches for
    the correction to mean much, and its cost grows with the lag).
    Summing every lag of a sample autocorrelation (Morelli & Klein 1997) biases the
    corrected bound low when the regressors are slowly varying, because the residuals are
    orthogonal to the regressors; truncating where the correlation has died out removes
    most of that bias (the same idea as the Newey-West lag truncation).

    Parameters
    ----------
    r : ndarray, shape (N,) or (N, K)
        Autocorrelation at lags 0..N-1.

    Returns
    -------
    ndarray of int, shape () or (K,)
    """
    n = r.shape[0]
    with np.errstate(divide="ignore", invalid="ignore"):
        rho = r / r[0]
    inside = rho < 2.0 / np.sqrt(n)
    inside[-1] = True
    cap = max(1, int(4 * np.sqrt(n)))
    return np.minimum(2 * np.argmax(inside, axis=0), min(cap, n - 1))


def autocorrelation(v: np.ndarray, *, max_lag: int | str | None = None) -> np.ndarray:
    """Biased sample autocorrelation of the residuals along axis 0.

    R(k) = (1/N) Σ_{i=0}^{N-1-k} v_i v_{i+k}, k = 0 .. N-1 (Klein & Morelli eq. 5.57).

    Parameters
    ----------
    v : ndarray, shape (N,) or (N, K)
        Residual sequence(s) (K independent sequences in columns).
    max_lag : int or "auto", optional
        Lags beyond this are set to zero (``None``: all lags, as Morelli & Klein 1997;
        ``"auto"``: :func:`auto_lag`).

    Returns
    -------
    ndarray, shape like ``v``
        R(k) for k = 0 .. N-1.
    """
    n = v.shape[0]
    nfft = _next_fast(2 * n)
    f = np.fft.rfft(v, n=nfft, axis=0)
    r = np.fft.irfft(f * np.conj(f), n=nfft, axis=0)[:n] / n
    if isinstance(max_lag, str):
        lag = auto_lag(r)
        k = np.arange(n).reshape((n,) + (1,) * (r.ndim - 1))
        r = np.where(k > lag, 0.0, r)
    elif max_lag is not None and max_lag + 1 < n:
        r[max_lag + 1 :] = 0.0
    return r


def toeplitz_apply(r: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Apply the symmetric Toeplitz matrix T_ij = r(|i-j|) to the columns of x.

    Parameters
    ----------
    r : ndarray, shape (N,) or (N, K)
        Autocorrelation at lags 0..N-1 (K sequences).
    x : ndarray, shape (N, p)
        Columns to multiply.

    Returns
    -------
    ndarray, shape (N, p) or (N, p, K)
        ``T @ x`` for each sequence.
    """
    n = x.shape[0]
    full = np.concatenate([r[:0:-1], r], axis=0)  # lags -(N-1) .. N-1
    nfft = _next_fast(3 * n - 2)
    fr = np.fft.rfft(full, n=nfft, axis=0)
    fx = np.fft.rfft(x, n=nfft, axis=0)
    if r.ndim == 1:
        y = np.fft.irfft(fr[:, None] * fx, n=nfft, axis=0)
    else:
        y = np.fft.irfft(fr[:, None, :] * fx[:, :, None], n=nfft, axis=0)
    return y[n - 1 : 2 * n - 1]


#: Longest truncation lag summed directly by :func:`coloured_middle` (FFTs beyond).
_LAG_SUM_MAX = 32


def coloured_middle(
    s: np.ndarray,
    v: np.ndarray,
    *,
    max_lag: int | str | None = "auto",
    debias: np.ndarray | None = None,
    orthonormal: bool = False,
) -> np.ndarray:
    """The middle matrix Σ_i Σ_j s_i R_vv(i-j) s_jᵀ of the sandwich covariance.

    Parameters
    ----------
    s : ndarray, shape (N, p)
        Regressors (equation error) or weighted sensitivities (output error).
    v : ndarray, shape (N,) or (N, K)
        Residuals.
    max_lag : int, "auto" or None
        Truncation of the autocorrelation (``None``: all lags).
    debias : ndarray, shape (N, p'), optional
        Regressors the residuals are orthogonal to; when given (and the lags are
        truncated), the projection bias is removed (:func:`debiased_autocorrelation`).
    orthonormal : bool, default False
        ``debias`` already has orthonormal columns.

    Returns
    -------
    ndarray, shape (p, p) or (p, p, K)

    Notes
    -----
    With the lags truncated at L <= ``_LAG_SUM_MAX`` the Toeplitz sandwich is summed lag by
    lag, Σ_l r(l) (H_l + H_lᵀ), H_l = Σ_i s_i s_{i+l}ᵀ (O(L N p²)); otherwise (all lags, or
    long ones) it is applied by FFT convolution (:func:`toeplitz_apply`).
    """
    n = v.shape[0]
    r = autocorrelation(v)
    if max_lag is None:
        pass
    else:
        lag = auto_lag(r) if isinstance(max_lag, str) else np.full(r.shape[1:], int(max_lag))
        lag = np.minimum(lag, n - 1)
        if debias is not None:
            r = debiased_autocorrelation(r, debias, lag, orthonormal=orthonormal)
        else:
            k = np.arange(n).reshape((n,) + (1,) * (r.ndim - 1))
            r = np.where(k > lag, 0.0, r)
        top = int(np.max(lag))
        if top <= _LAG_SUM_MAX:
            # r vanishes beyond lag L: Σ_l r(l) (H_l + H_lᵀ [l > 0]), H_l = Σ_i s_i s_{i+l}ᵀ,
            # O(L N p²) instead of the FFTs' O(p N log N)
            H = np.stack([s[: n - ll].T @ s[ll:] for ll in range(top + 1)])
            H[1:] += np.swapaxes(H[1:], 1, 2)
            m = np.tensordot(r[: top + 1], H, axes=([0], [0]))  # (K..., p, p)
            if v.ndim > 1:
                m = np.moveaxis(m, 0, -1)
            return 0.5 * (m + np.swapaxes(m, 0, 1))
    y = toeplitz_apply(r, s)
    if v.ndim == 1:
        m = s.T @ y
    else:
        m = np.einsum("ia,ibk->abk", s, y)
    return 0.5 * (m + np.swapaxes(m, 0, 1))


def projection_bias_matrix(
    x: np.ndarray, n_lags: int, *, orthonormal: bool = False
) -> np.ndarray:
    """Expected sample autocovariance of least-squares residuals, as a linear map.

    For residuals v = P e with P = I − QQᵀ (Q the thin QR factor of the regressors) and a
    noise autocovariance r(m) that vanishes beyond lag L = n_lags − 1,
    E[R̂(k)] = Σ_m A_km r(m), A_km = (1/N) tr(S_k P B_m P), where (S_k v)_i = v_{i+k} and
    B_0 = I, B_m = S_m + S_mᵀ. Solving A r = R̂ removes the bias the projection puts into
    the sample autocovariance (and the (N−k)/N taper of the biased estimator).

    Expanding P, every term is a lagged product of the columns of Q:
    with H_l = Σ_i Q_iᵀ Q_{i+l} (p×p) and P(l) = tr H_l,
    N A_k0 = N δ_k0 − P(k) and, for m > 0,
    N A_km = (N − m) δ_km − 2 P(k+m) − [P(l) − head] − [P(l) − tail] + tr((H_m + H_mᵀ) H_k),
    l = |k − m|, where head sums Q_{j+l}·Q_j over the first min(k, m) rows and tail the
    last (k ≥ m: m, else k) terms of P(l) (the rows the shifts push out). Cost: one FFT
    cross-correlation of Q plus O(L² p²).

    Parameters
    ----------
    x : ndarray, shape (N, p)
        Regressors.
    n_lags : int
        Number of lags L + 1.
    orthonormal : bool, default False
        ``x`` already has orthonormal columns spanning the regressors (e.g. the U of
        their SVD): skip the QR factorisation.

    Returns
    -------
    ndarray, shape (n_lags, n_lags)
    """
    n = x.shape[0]
    q = x if orthonormal else np.linalg.qr(x)[0]
    L = int(n_lags) - 1
    nl2 = min(2 * L, n - 1) + 1
    nfft = _next_fast(2 * n)
    # H[l, a, b] = Σ_i q[i, a] q[i + l, b]: direct products for few lags, else by FFT
    if nl2 < 5 * np.log2(nfft) * nfft / n:
        H = np.stack([q[: n - ll].T @ q[ll:] for ll in range(nl2)])
    else:
        fq = np.fft.rfft(q, n=nfft, axis=0)
        H = np.fft.irfft(np.conj(fq)[:, :, None] * fq[:, None, :], n=nfft, axis=0)[:nl2]
    P = np.zeros(2 * L + 1)
    P[:nl2] = np.trace(H, axis1=1, axis2=2)
    lags = np.arange(L + 1)
    k = lags[:, None]
    m = lags[None, :]
    lag = np.abs(k - m)
    # head[a, l] = Σ_{j<a} q[j + l]·q[j]
    rows = min(L, n)
    prod_h = np.zeros((L + 1, L + 1))
    for ll in range(L + 1):
        cnt = max(0, min(rows, n - ll))
        prod_h[1 : cnt + 1, ll] = np.cumsum(np.sum(q[ll : ll + cnt] * q[:cnt], axis=1))
    head = prod_h[np.minimum(k, m), lag]
    # tail[l, c] = Σ_{r<c} q[N-1-l-r]·q[N-1-r]
    prod_t = np.zeros((L + 1, L + 1))
    for ll in range(L + 1):
        cnt = max(0, min(rows, n - ll))
        idx = np.arange(cnt)
        prod_t[ll, 1 : cnt + 1] = np.cumsum(np.sum(q[n - 1 - ll - idx] * q[n - 1 - idx],
                                                   axis=1))
    tail = prod_t[lag, np.where(k >= m, m, k)]
    Hk = H[: L + 1]
    t4 = np.einsum("mab,kba->km", Hk, Hk) + np.einsum("mba,kba->km", Hk, Hk)
    a = -2 * P[k + m] - (P[lag] - head) - (P[lag] - tail) + t4
    a = a + np.where((k == m) & (m > 0), n - m, 0.0)
    a[:, 0] = -P[lags]
    a[0, 0] += n
    return a / n


def debiased_autocorrelation(
    r: np.ndarray, x: np.ndarray, lags: np.ndarray, *, orthonormal: bool = False
) -> np.ndarray:
    """Autocovariance of the noise from that of least-squares residuals (see above).

    Parameters
    ----------
    r : ndarray, shape (N,) or (N, K)
        Biased sample autocovariance of the residuals.
    x : ndarray, shape (N, p)
        The regressors the residuals are orthogonal to.
    lags : ndarray of int, shape () or (K,)
        Truncation lag of each sequence.

    Returns
    -------
    ndarray, shape like ``r``
        Estimated noise autocovariance, zero beyond each truncation lag.
    """
    lags = np.atleast_1d(np.asarray(lags, dtype=int))
    rr = r if r.ndim == 2 else r[:, None]
    out = np.zeros_like(rr)
    a = projection_bias_matrix(x, int(lags.max()) + 1, orthonormal=orthonormal)
    for lag in np.unique(lags):
        cols = np.flatnonzero(lags == lag)
        out[: lag + 1, cols] = np.linalg.solve(a[: lag + 1, : lag + 1], rr[: lag + 1, cols])
    return out if r.ndim == 2 else out[:, 0]
