"""Forward sensitivity equations of the flight model, integrated with its RK4 scheme.

For the flight model x_dot = f(t, x, u, theta) (:func:`ornithopter.sim.flight.flight_rhs_k`)
the sensitivities S_j = dx/dp_j of the state to a parameter theta_j, or to an initial
state x0_i, obey the variational equations

    S_j_dot = f_x S_j + f_theta e_j,    S_j(t0) = 0 (parameters) or dx(t0)/dx0_i,

(Hairer, Norsett & Wanner, *Solving Ordinary Differential Equations I*, 2nd ed., 1993,
sec. I.14; Klein & Morelli, *Aircraft System Identification*, 2006, sec. 6.3.2). The
analytic Jacobians of the multibody + aerodynamics RHS are not available, so each
Jacobian-vector product is a *directional difference* of the compiled RHS itself:

    f_x D + f_theta e_j ~ [f(t, x + h D, u, theta + h e_j) - f(t, x, u, theta)] / h

(one-sided: one extra RHS evaluation per direction and stage, error O(h)), or the central
difference [f(x + h D, theta + h e_j) - f(x - h D, theta - h e_j)] / (2 h) (two
evaluations, error O(h^2)). The state and its sensitivities are advanced together by the
classical RK4 step of :func:`ornithopter.sim.flight.rk4_k`, each stage's directional
difference taken at that stage's state along that stage's sensitivity increment, so S is
the derivative of the *discrete* RK4 map (differentiating each stage k_s = f(x + c_s h
k_{s-1}) gives the same stage applied to the variational equations, so RK4 on the pair
(x, S) and the derivative of RK4 on x coincide; Bock's "internal numerical
differentiation"), i.e. exactly what central differences of the whole simulator
approximate. The RK4 step
renormalises the quaternion, q <- q_raw / |q_raw|; its derivative is applied to S too:
S_q <- (I - q q^T) S_q_raw / |q_raw|.

Parameters are entries of the packed :class:`~ornithopter.sim.flight.FlightParams` arrays,
named by an index map (``TABLES``: which array, which entry). The kernel perturbs them in
place and restores them after each evaluation. So that the compiled RHS keeps its single
signature (read-only arrays), :func:`forward_sensitivity` makes private writable copies
of the four parameter arrays, hands the RHS read-only *views* of those copies inside a
FlightParams, and hands the kernel the writable copies: the model's own arrays are never
touched and nothing is recompiled. (numba makes no no-alias assumption about array
arguments, so a write through the copy is seen by the next read through the view; a stale
read would zero f_theta, which the tests against simulator differences would catch.)

Cost of one pass with n_d directions and n_s RK4 steps: 4 n_s (1 + n_d) RHS evaluations
one-sided, 4 n_s (1 + 2 n_d) central, n_s (4 + 2 n_d) coarse (Heun's step for S, see
``coarse``), a plain simulation 4 n_s; split over ``threads`` groups, each extra group adds
4 n_s (its own nominal evaluations) and the groups run concurrently.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import NamedTuple

import numpy as np
from numba import njit

from ornithopter.errors import ModelError
from ornithopter.sim._borrow import borrow, keep_alive
from ornithopter.sim.flight import (
    N_BASE,
    FlightParams,
    _borrowed,
    _evaluate,
    _evaluate_i,
    _workspace,
)

__all__ = [
    "TABLES",
    "SensitivityPass",
    "aux_sensitivity_k",
    "forward_sensitivity",
    "output_sensitivity",
    "sensitivity_rk4_k",
    "warm",
]

#: Parameter arrays a direction can perturb, by index: FlightParams.aero.r_coef (3 indices),
#: .aero.p_tab (2), .drive (1), .servo (2). Table -1: an initial-state direction.
TABLES = ("r_coef", "p_tab", "drive", "servo")

#: Default relative step of the one-sided directional differences. sqrt(eps) ~ 1.5e-8
#: would balance truncation against rounding if the RHS were accurate to eps |f|; its
#: rounding is larger (sums of large cancelling multibody terms, a Cholesky solve), and on
#: the default vehicle the error of the sensitivities against central differences of the
#: whole simulator is smallest near 1e-7 (2.7e-7 relative, against 2e-6 at sqrt(eps)).
STEP_ONE_SIDED = 1e-7
#: Default relative step of the central directional differences (~ eps^(1/3)).
STEP_CENTRAL = 2.0**-17

_OPTS = {"cache": True, "error_model": "numpy", "fastmath": {"contract", "arcp", "nsz"}}
#: The pass kernel releases the GIL, so that groups of directions run on several threads.
_OPTS_NOGIL = {**_OPTS, "nogil": True}


@njit(**_OPTS)
def _put(tab, i0, i1, i2, value, r_coef, p_tab, drive, servo):
    """Write ``value`` into entry (i0, i1, i2) of parameter table ``tab`` (``TABLES``)."""
    if tab == 0:
        r_coef[i0, i1, i2] = value
    elif tab == 1:
        p_tab[i0, i1] = value
    elif tab == 2:
        drive[i0] = value
    elif tab == 3:
        servo[i0, i1] = value


@njit(**_OPTS_NOGIL)
def sensitivity_rk4_k(x0, S0, t0, dt, n_steps, stride, U, P, tables, tab, idx, value, h,
                      central, coarse):
    """RK4 of the state and its forward sensitivities in one compiled pass.

    Parameters
    ----------
    x0 : (n_x,)
        Initial state (unit quaternion).
    S0 : (n_d, n_x)
        Initial sensitivities, one row per direction.
    t0, dt : float
        Start time and step [s].
    n_steps : int
        Number of RK4 steps.
    stride : int
        Store every ``stride``-th step (``n_steps`` must be a multiple).
    U : (2 n_steps + 1, n_u)
        Inputs on the half-step grid (as :func:`~ornithopter.sim.flight.rk4_k`).
    P : FlightParams
        Packed parameters whose four ``TABLES`` arrays are read-only views of ``tables``.
    tables : tuple of 4 arrays
        Writable arrays aliasing P's r_coef, p_tab, drive, servo (perturbed in place).
    tab : (n_d,) int64
        Table of each direction's parameter (``TABLES`` index; -1 for an initial state).
    idx : (n_d, 3) int64
        Entry of the parameter in its table.
    value : (n_d,)
        The parameter's value (restored after each evaluation).
    h : (n_d,)
        Difference step of each direction [parameter units].
    central : bool
        Central instead of one-sided directional differences.
    coarse : bool
        Advance the sensitivities by Heun's second-order step on RK4's first and last
        stage states, S <- S + dt/2 (d1 + d4), d4 taken along S + dt d1 (directional
        differences at two stages of four: about half the work; the state is RK4's as
        always, so the outputs are exact and only the sensitivities are approximate,
        O(dt^2)).

    Returns
    -------
    X : (n_steps // stride + 1, n_x)
    S : (n_steps // stride + 1, n_d, n_x)
    ok : bool
        False if the state or a sensitivity became non-finite (the rest is NaN).
    n_rhs : int
        RHS evaluations used.

    Notes
    -----
    As :func:`~ornithopter.sim.flight.rk4_k`, the loop runs on borrowed (not
    reference-counted) views of the parameters, workspace and scratch arrays, whose owners
    are kept alive to the end, and all evaluations share one inlined call site.
    """
    r_coef0, p_tab0, drive0, servo0 = tables
    nx = x0.shape[0]
    nd = S0.shape[0]
    n_out = n_steps // stride + 1
    X = np.empty((n_out, nx))
    S = np.empty((n_out, nd, nx))
    X[0] = x0
    S[0] = S0
    own_v = np.empty((9, nx))  # x, xt, xp, fp, k1..k4, spare
    own_m = np.empty((6, nd, nx))  # s, Dt, d1..d4
    W0 = _workspace(P.tree.mass.shape[0])
    noaux0 = np.empty(0)
    Pb, W = _borrowed(P, W0)
    V = borrow(own_v)
    Mx = borrow(own_m)
    Ub = borrow(U)
    noaux = borrow(noaux0)
    r_coef, p_tab, drive, servo = borrow(r_coef0), borrow(p_tab0), borrow(drive0), borrow(servo0)
    tab, idx, value, h = borrow(tab), borrow(idx), borrow(value), borrow(h)
    x, xt, xp, fp = V[0], V[1], V[2], V[3]
    K = V[4:8]
    s, Dt = Mx[0], Mx[1]
    D = Mx[2:6]
    for i in range(nx):
        x[i] = x0[i]
        for j in range(nd):
            s[j, i] = S0[j, i]
    h2 = 0.5 * dt
    h6 = dt / 6.0
    per = 2 if central else 1
    n_ev = 1 + per * nd
    n_rhs = 0
    ok = True
    for k in range(n_steps):
        t = t0 + k * dt
        for st in range(4):
            # stage state xt and direction Dt: x + c dt k_prev, s + c dt d_prev
            if st == 0:
                c = 0.0
                ts = t
                row = 2 * k
            elif st == 3:
                c = dt
                ts = t + dt
                row = 2 * k + 2
            else:
                c = h2
                ts = t + h2
                row = 2 * k + 1
            # (coarse: no directions at the two middle stages; the last along S + dt d1)
            skip = coarse and (st == 1 or st == 2)
            if st == 0:
                for i in range(nx):
                    xt[i] = x[i]
                    for j in range(nd):
                        Dt[j, i] = s[j, i]
            else:
                kp = K[st - 1]
                dp = D[0] if coarse else D[st - 1]
                for i in range(nx):
                    xt[i] = x[i] + c * kp[i]
                    if not skip:
                        for j in range(nd):
                            Dt[j, i] = s[j, i] + c * dp[j, i]
            kst = K[st]
            dst = D[st]
            # evaluation e = 0: f(xt); then per direction j: f(xt + h Dt_j, theta + h e_j)
            # (and f(xt - h Dt_j, theta - h e_j) when central), all at one call site
            ne = 1 if skip else n_ev
            for e in range(ne):
                if e == 0:
                    for i in range(nx):
                        xp[i] = xt[i]
                    j = -1
                    sg = 0.0
                else:
                    j = (e - 1) // per
                    sg = 1.0 if (e - 1) % per == 0 else -1.0
                    hj = sg * h[j]
                    for i in range(nx):
                        xp[i] = xt[i] + hj * Dt[j, i]
                    if tab[j] >= 0:
                        _put(tab[j], idx[j, 0], idx[j, 1], idx[j, 2], value[j] + hj,
                             r_coef, p_tab, drive, servo)
                _evaluate_i(ts, xp, Ub[row], Pb, W, kst if e == 0 else fp, noaux)
                if e > 0:
                    if tab[j] >= 0:
                        _put(tab[j], idx[j, 0], idx[j, 1], idx[j, 2], value[j],
                             r_coef, p_tab, drive, servo)
                    if not central:
                        inv = 1.0 / h[j]
                        for i in range(nx):
                            dst[j, i] = (fp[i] - kst[i]) * inv
                    elif sg > 0.0:
                        for i in range(nx):
                            dst[j, i] = fp[i]
                    else:
                        inv = 0.5 / h[j]
                        for i in range(nx):
                            dst[j, i] = (dst[j, i] - fp[i]) * inv
            n_rhs += ne
        d1, d2, d3, d4 = D[0], D[1], D[2], D[3]
        k1, k2, k3, k4 = K[0], K[1], K[2], K[3]
        finite = True
        for i in range(nx):
            x[i] += h6 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
            if not math.isfinite(x[i]):
                finite = False
            for j in range(nd):
                if coarse:
                    s[j, i] += h2 * (d1[j, i] + d4[j, i])
                else:
                    s[j, i] += h6 * (d1[j, i] + 2.0 * d2[j, i] + 2.0 * d3[j, i] + d4[j, i])
                if not math.isfinite(s[j, i]):
                    finite = False
        # renormalised quaternion q = q_raw / n and its derivative (I - q q^T) dq_raw / n
        n = math.sqrt(x[3] * x[3] + x[4] * x[4] + x[5] * x[5] + x[6] * x[6])
        for i in range(3, 7):
            x[i] /= n
        for j in range(nd):
            dot = x[3] * s[j, 3] + x[4] * s[j, 4] + x[5] * s[j, 5] + x[6] * s[j, 6]
            for i in range(3, 7):
                s[j, i] = (s[j, i] - x[i] * dot) / n
        if not finite:
            r = (k + stride) // stride
            X[r:] = np.nan
            S[r:] = np.nan
            ok = False
            break
        if (k + 1) % stride == 0:
            r = (k + 1) // stride
            for i in range(nx):
                X[r, i] = x[i]
                for j in range(nd):
                    S[r, j, i] = s[j, i]
    keep_alive(W0)
    keep_alive(own_v)
    keep_alive(own_m)
    keep_alive(noaux0)
    return X, S, ok, n_rhs


@njit(**_OPTS)
def aux_sensitivity_k(T, X, S, U, P, tables, tab, idx, value, h, central):
    """Auxiliary outputs (:func:`~ornithopter.sim.flight.flight_outputs_k`) at every row
    and their directional derivatives along (S_j, e_j).

    Returns aux (N, n_aux), daux (N, n_d, n_aux) and the number of evaluations.
    """
    r_coef, p_tab, drive, servo = tables
    n, nx = X.shape
    nd = S.shape[1]
    m = 15 + P.tree.mass.shape[0] - 1
    out = np.empty((n, m))
    dout = np.empty((n, nd, m))
    W = _workspace(P.tree.mass.shape[0])
    xdot = np.empty(nx)
    xp = np.empty(nx)
    ap = np.empty(m)
    am = np.empty(m)
    n_eval = 0
    for k in range(n):
        _evaluate(T[k], X[k], U[k], P, W, xdot, out[k])
        n_eval += 1
        for j in range(nd):
            hj = h[j]
            for i in range(nx):
                xp[i] = X[k, i] + hj * S[k, j, i]
            if tab[j] >= 0:
                _put(tab[j], idx[j, 0], idx[j, 1], idx[j, 2], value[j] + hj,
                     r_coef, p_tab, drive, servo)
            _evaluate(T[k], xp, U[k], P, W, xdot, ap)
            n_eval += 1
            if central:
                for i in range(nx):
                    xp[i] = X[k, i] - hj * S[k, j, i]
                if tab[j] >= 0:
                    _put(tab[j], idx[j, 0], idx[j, 1], idx[j, 2], value[j] - hj,
                         r_coef, p_tab, drive, servo)
                _evaluate(T[k], xp, U[k], P, W, xdot, am)
                n_eval += 1
                for c in range(m):
                    dout[k, j, c] = (ap[c] - am[c]) / (2.0 * hj)
            else:
                for c in range(m):
                    dout[k, j, c] = (ap[c] - out[k, c]) / hj
            if tab[j] >= 0:
                _put(tab[j], idx[j, 0], idx[j, 1], idx[j, 2], value[j], r_coef, p_tab, drive, servo)
    return out, dout, n_eval


def _aliased(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A private writable copy of ``a`` and a view of it typed like ``a`` (read-only if a is)."""
    rw = np.array(a, dtype=float, order="C")
    view = rw.view()
    view.setflags(write=bool(a.flags.writeable))
    return rw, view


class SensitivityPass(NamedTuple):
    """Result of :func:`forward_sensitivity` (hand it to :func:`output_sensitivity`).

    Attributes
    ----------
    X : (n_rows, n_x)
        States at the stored steps.
    S : (n_rows, n_d, n_x)
        Sensitivities, S[k, j] = dx_k / dp_j (parameters first, then initial states).
    ok : bool
        False if the flight or a sensitivity became non-finite.
    n_rhs : int
        RHS evaluations of the pass.
    params, tables, tab, idx, value, h, central
        The aliased parameters and the direction map the pass used.
    """

    X: np.ndarray
    S: np.ndarray
    ok: bool
    n_rhs: int
    params: FlightParams
    tables: tuple
    tab: np.ndarray
    idx: np.ndarray
    value: np.ndarray
    h: np.ndarray
    central: bool


def _direction_map(slots: Sequence[tuple[str, tuple[int, ...]]],
                   tables: tuple[np.ndarray, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n = len(slots)
    tab = np.empty(n, dtype=np.int64)
    idx = np.zeros((n, 3), dtype=np.int64)
    value = np.empty(n)
    for j, (name, index) in enumerate(slots):
        if name not in TABLES:
            raise ModelError(f"unknown parameter table {name!r} (known: {TABLES})")
        t = TABLES.index(name)
        arr = tables[t]
        if len(index) != arr.ndim:
            raise ModelError(f"table {name!r} needs {arr.ndim} indices, got {index}")
        for d, (i, size) in enumerate(zip(index, arr.shape)):
            if not 0 <= int(i) < size:
                raise ModelError(f"index {index} is outside table {name!r} of shape {arr.shape}")
            idx[j, d] = int(i)
        tab[j] = t
        value[j] = arr[tuple(int(i) for i in index)]
    return tab, idx, value


def forward_sensitivity(
    params: FlightParams,
    x0: np.ndarray,
    t0: float,
    dt: float,
    n_steps: int,
    U: np.ndarray,
    slots: Sequence[tuple[str, tuple[int, ...]]],
    *,
    initial_state: bool = False,
    central: bool = False,
    rel_step: float | None = None,
    typical: np.ndarray | None = None,
    stride: int = 1,
    threads: int = 1,
    coarse: bool = False,
) -> SensitivityPass:
    """Integrate the flight model and its forward sensitivities (one compiled pass).

    Parameters
    ----------
    params : FlightParams
        Packed parameters (never modified; the parameter arrays are copied).
    x0 : (n_x,)
        Initial state; its quaternion is normalised (and that normalisation differentiated
        for the initial-state directions).
    t0, dt : float
        Start time and RK4 step [s].
    n_steps : int
        Number of steps.
    U : (2 n_steps + 1, n_u)
        Inputs on the half-step grid.
    slots : sequence of (table, index)
        The parameters: ``table`` one of ``TABLES``, ``index`` the entry.
    initial_state : bool, default False
        Also the sensitivities to each entry of ``x0`` (n_x more directions, after the
        parameters).
    central : bool, default False
        Central directional differences (twice the RHS evaluations, error O(h^2)).
    rel_step : float, optional
        Relative step h_j = rel_step * max(|theta_j|, typical_j) (default
        ``STEP_ONE_SIDED`` one-sided, ``STEP_CENTRAL`` central); initial-state directions
        use max(|x0_i|, 1).
    typical : (n_p,), optional
        Typical magnitudes of the parameters (default 1), the step's floor.
    stride : int, default 1
        Keep every ``stride``-th step (``n_steps`` must be a multiple).
    threads : int, default 1
        Split the directions into this many contiguous groups, each integrated with the
        state by its own call of the compiled pass (which releases the GIL) on its own
        thread and its own copies of the parameter arrays. Each group repeats the
        nominal evaluation (1 RHS per stage per extra group); the results are identical
        to one thread's, bit for bit (same operations on the same numbers).
    coarse : bool, default False
        Heun's step for the sensitivities (directional differences at two RK4 stages of
        four, about half the work; sensitivities accurate to O(dt^2) instead of the
        derivative of the RK4 map; the states are unchanged). For the early iterations
        of an estimator, far from the minimum.

    Returns
    -------
    SensitivityPass
        ``X`` (n_steps // stride + 1, n_x), ``S`` (same rows, n_d, n_x) with
        S[k, j] = dx_k / dp_j, ``ok``, ``n_rhs`` (RHS evaluations).

    Raises
    ------
    ModelError
        Bad shapes, unknown tables or indices.
    """
    x = np.array(x0, dtype=float).ravel()
    nx = x.size
    if nx < N_BASE or not np.all(np.isfinite(x)):
        raise ModelError(f"x0 must be a finite flight state, got shape {x.shape}")
    nq = float(np.linalg.norm(x[3:7]))
    if nq < 1e-9:
        raise ModelError("the attitude quaternion of x0 is zero")
    n_steps = int(n_steps)
    stride = int(stride)
    if n_steps < 0 or stride < 1 or n_steps % stride:
        raise ModelError(f"n_steps ({n_steps}) must be a non-negative multiple of stride")
    U = np.ascontiguousarray(U, dtype=float)
    if U.ndim != 2 or U.shape[0] != 2 * n_steps + 1:
        raise ModelError(f"U must have 2 n_steps + 1 = {2 * n_steps + 1} rows, got {U.shape}")
    A = params.aero
    (rc, rc_v), (pt, pt_v), (dr, dr_v), (sv, sv_v) = (
        _aliased(A.r_coef), _aliased(A.p_tab), _aliased(params.drive), _aliased(params.servo))
    P = params._replace(aero=A._replace(r_coef=rc_v, p_tab=pt_v), drive=dr_v, servo=sv_v)
    tables = (rc, pt, dr, sv)
    tab, idx, value = _direction_map(slots, tables)
    n_p = tab.size
    if rel_step is None:
        rel_step = STEP_CENTRAL if central else STEP_ONE_SIDED
    if not (0.0 < rel_step < 1.0):
        raise ModelError(f"rel_step must lie in (0, 1), got {rel_step}")
    typ = np.ones(n_p) if typical is None else np.broadcast_to(
        np.asarray(typical, dtype=float), (n_p,))
    h = rel_step * np.maximum(np.abs(value), typ)
    S0 = np.zeros((n_p, nx))
    if initial_state:
        q = x[3:7] / nq
        Jq = (np.eye(4) - np.outer(q, q)) / nq  # d(q / |q|)/dq
        Sx = np.eye(nx)
        Sx[3:7, 3:7] = Jq
        S0 = np.vstack([S0, Sx.T])  # row i: d x(t0) / d x0_i
        tab = np.concatenate([tab, np.full(nx, -1, dtype=np.int64)])
        idx = np.vstack([idx, np.zeros((nx, 3), dtype=np.int64)])
        value = np.concatenate([value, np.zeros(nx)])
        h = np.concatenate([h, rel_step * np.maximum(np.abs(x), 1.0)])
    x[3:7] /= nq
    S0 = np.ascontiguousarray(S0)
    threads = int(threads)
    if threads < 1:
        raise ModelError(f"threads must be a positive integer, got {threads}")
    groups = np.array_split(np.arange(tab.size), max(1, min(threads, tab.size)))
    jobs = []
    for g in groups:  # the first group uses P itself; the others their own copies
        if not g.size or g[0] == 0:
            Pg, tg = P, tables
        else:
            tg_v = [_aliased(a) for a in (A.r_coef, A.p_tab, params.drive, params.servo)]
            tg = tuple(rw for rw, _v in tg_v)
            vg = [v for _rw, v in tg_v]
            Pg = P._replace(aero=P.aero._replace(r_coef=vg[0], p_tab=vg[1]), drive=vg[2],
                            servo=vg[3])
        jobs.append((x, np.ascontiguousarray(S0[g]), float(t0), float(dt), n_steps, stride,
                     U, Pg, tg, tab[g], np.ascontiguousarray(idx[g]), value[g], h[g],
                     bool(central), bool(coarse)))
    if len(jobs) == 1:
        outs = [sensitivity_rk4_k(*jobs[0])]
    else:
        with ThreadPoolExecutor(max_workers=len(jobs)) as pool:
            outs = list(pool.map(lambda a: sensitivity_rk4_k(*a), jobs))
    X = outs[0][0]
    S = outs[0][1] if len(outs) == 1 else np.concatenate([o[1] for o in outs], axis=1)
    ok = all(bool(o[2]) for o in outs)
    n_rhs = sum(int(o[3]) for o in outs)
    return SensitivityPass(X, S, ok, n_rhs, P, tables, tab, idx, value, h, bool(central))


def output_sensitivity(sp: SensitivityPass, T: np.ndarray,
                       U: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Auxiliary outputs at the stored rows of a pass and their sensitivities.

    Parameters
    ----------
    sp : SensitivityPass
        From :func:`forward_sensitivity`.
    T : (N,)
        Times of the stored rows [s].
    U : (N, n_u)
        Inputs at those rows.

    Returns
    -------
    aux : (N, n_aux)
        :func:`~ornithopter.sim.flight.outputs_k` (``AUX_NAMES`` then joint torques).
    daux : (N, n_d, n_aux)
        Their derivatives along each direction of the pass.
    n_eval : int
        Evaluations of the model function used.
    """
    return aux_sensitivity_k(np.ascontiguousarray(T, dtype=float), sp.X, sp.S,
                             np.ascontiguousarray(U, dtype=float), sp.params, sp.tables,
                             sp.tab, sp.idx, sp.value, sp.h, sp.central)


def warm() -> None:
    """Compile the sensitivity kernels (one-sided and central, with the auxiliary outputs)."""
    from ornithopter.sim.flight import FlightModel

    model = FlightModel()
    x = model.initial_state()
    u = np.array([model.throttle_for_frequency(model.vehicle.stroke.frequency), 0.0, 0.0])
    U = np.tile(u, (3, 1))
    for central in (False, True):
        sp = forward_sensitivity(model.params, x, 0.0, 1e-3, 1, U, [("drive", (2,))],
                                 central=central)
        output_sensitivity(sp, np.zeros(2), U[:2])
