"""Multiplicative quaternion EKF with gyro-bias states, and its RTS smoother.

State: the attitude q_nb (kept as a unit quaternion) and the gyro bias β [rad/s]; the filter
works on the 6-element error state δx = (δθ, δβ), with the attitude error a small rotation
in body axes, q_true = q̂ ⊗ δq(δθ) (Lefferts, E. J., Markley, F. L. & Shuster, M. D.,
"Kalman filtering for spacecraft attitude estimation", J. Guidance 5(5), 1982; Markley, F.
L. & Crassidis, J. L., *Fundamentals of Spacecraft Attitude Determination and Control*,
Springer 2014, ch. 6; Crassidis, J. L. & Junkins, J. L., *Optimal Estimation of Dynamic
Systems*, 2nd ed., CRC 2012, §7.2).

Gyro model (Farrenkopf): ω_m = ω + β + η_v, β̇ = η_u, with angle random walk σ_v
[rad/s/√Hz] and rate random walk σ_u [rad/s²/√Hz].

Propagation over Δt with the midpoint rate ω̂ = ½(ω_m,k + ω_m,k+1) − β̂:
  q̂⁻ = q̂ ⊗ exp(½ ω̂ Δt);  Φ = [[ΔRᵀ, −Δt I], [0, I]], ΔR = R(exp(½ ω̂ Δt));
  Q = [[(σ_v² Δt + σ_u² Δt³/3) I, −σ_u² Δt²/2 I], [−σ_u² Δt²/2 I, σ_u² Δt I]]
(Crassidis & Junkins 2012, §7.2.1, the discrete process noise of the Farrenkopf model).

Vector measurement y = C_bn r + v of a NED reference r: ŷ = Ĉ_bn r and
H = [[ŷ×], 0] for the body-frame error (C_true = Ĉ (I + [δθ×])). Covariance update in
the symmetric form P − K S Kᵀ (symmetrised), then q̂ ← q̂ ⊗ exp(½ δθ), β̂ ← β̂ + δβ (the
multiplicative reset). Innovations with a normalised squared size νᵀS⁻¹ν above the χ²₃
gate are rejected and counted.

**Reference vector under flapping.** The accelerometer measures specific force
f = a − g; mid-stroke the periodic heave acceleration (tens of m/s²) swamps gravity, so f
is *not* a gravity direction sample. The default ``reference="cycle_mean"`` averages f over
each stroke (or each window of one flapping period) *in a stroke-fixed frame*: every
sample is rotated by the gyro-only relative rotation to the window's last sample t_b,
ȳ = (1/T) ∫ ΔC(t_b ← t) f(t) dt = C_bn(t_b) (1/T) ∫ C_nb f dt = C_bn(t_b) (ā_n − g),
with the trapezoidal weights of :mod:`.references`. In periodic (trimmed) flight the mean
NED acceleration ā_n over a stroke is exactly zero, so ȳ is a clean gravity sample at t_b:
ŷ = −Ĉ_bn(t_b) g, H = [[ŷ×], 0]. Averaging in *body* axes instead would be biased by the
correlation of the in-stroke attitude oscillation with the heave acceleration (the mean of
C_bn(t) a_n(t) — for the book's vehicle about 5 m/s², i.e. tens of degrees). The relative
rotations come from the bias-corrected gyro over one stroke (error ≈ |δβ| T). Manoeuvres
(ā_n ≠ 0) enter as ``ref_noise``. ``reference="lowpass"`` instead zero-phase low-passes f
in body axes below the flapping frequency and uses it every sample as a gravity
direction: simple, but biased by exactly that correlation; offered for comparison and for
weakly oscillating vehicles. ``reference="raw"`` uses f as is (non-flapping data only).
"""

from __future__ import annotations

import warnings

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from ornithopter.errors import EstimationError, OrnithopterWarning
from ornithopter.estimation._quat import as_vectors, dcm_from_q, qexp, qmul, qnormalize
from ornithopter.estimation.references import GRAVITY, reference_windows
from ornithopter.estimation.results import AttitudeEstimate

__all__ = ["MEKF", "mekf"]

# chi-square(3) quantile for P = 1 - 1e-4: innovations beyond are rejected
_GATE = 21.107561


# --------------------------------------------------------------------------------------
# compiled pieces
# --------------------------------------------------------------------------------------


@njit(cache=True)
def _predict(q, b, P, w0, w1, dt, sv2, su2, Phi, tmp4, dq, A66):
    """Propagate (q, b, P) over dt with gyro samples w0, w1; writes Φ and leaves the
    attitude increment exp(½ ω̂ dt) in dq (A66 is scratch)."""
    wx = 0.5 * (w0[0] + w1[0]) - b[0]
    wy = 0.5 * (w0[1] + w1[1]) - b[1]
    wz = 0.5 * (w0[2] + w1[2]) - b[2]
    qexp(wx * dt, wy * dt, wz * dt, dq)
    qmul(q, dq, tmp4)
    for i in range(4):
        q[i] = tmp4[i]
    qnormalize(q)
    # Phi = [[A, -dt I], [0, I]] with A = dR^T (written only if Phi is 6x6: the smoother)
    C = A66  # scratch: C in A66[:3, :3]
    dcm_from_q(dq, C)
    if Phi.shape[0] == 6:
        for i in range(6):
            for j in range(6):
                Phi[i, j] = 0.0
        for i in range(3):
            for j in range(3):
                Phi[i, j] = C[j, i]
            Phi[i, 3 + i] = -dt
            Phi[3 + i, 3 + i] = 1.0
    # block form of Phi P Phi^T + Q:
    #   P11' = A P11 A^T - dt (A P12 + P21 A^T) + dt^2 P22,  P12' = A P12 - dt P22
    AP11 = A66[3:, :3]
    AP12 = A66[3:, 3:]
    for i in range(3):
        for j in range(3):
            s1 = 0.0
            s2 = 0.0
            for k in range(3):
                s1 += C[k, i] * P[k, j]
                s2 += C[k, i] * P[k, 3 + j]
            AP11[i, j] = s1
            AP12[i, j] = s2
    q11 = sv2 * dt + su2 * dt**3 / 3.0
    q12 = -su2 * dt**2 / 2.0
    q22 = su2 * dt
    for i in range(3):
        for j in range(i, 3):
            s1 = 0.0
            for k in range(3):
                s1 += AP11[i, k] * C[k, j]
            v = s1 - dt * (AP12[i, j] + AP12[j, i]) + dt * dt * P[3 + i, 3 + j]
            if i == j:
                v += q11
            P[i, j] = v
            P[j, i] = v
    for i in range(3):
        for j in range(3):
            v = AP12[i, j] - dt * P[3 + i, 3 + j]
            if i == j:
                v += q12
            P[i, 3 + j] = v
            P[3 + j, i] = v
        P[3 + i, 3 + i] += q22


@njit(cache=True)
def _update(q, b, P, nu, h, rvar, gate, tmp4, dq, work):
    """Vector update with innovation nu (3,), attitude sensitivity h (3, 3) and isotropic
    variance rvar; covariance in the symmetric form P − K S Kᵀ. Returns the normalised
    innovation squared (negative if rejected by the gate). ``work`` is (4, 6, 3) scratch."""
    PHt = work[0]
    S = work[1, :3]
    Si = work[1, 3:]
    K = work[2]
    dx = work[3, :, 0]
    for i in range(6):
        for j in range(3):
            PHt[i, j] = P[i, 0] * h[j, 0] + P[i, 1] * h[j, 1] + P[i, 2] * h[j, 2]
    for i in range(3):
        for j in range(3):
            S[i, j] = h[i, 0] * PHt[0, j] + h[i, 1] * PHt[1, j] + h[i, 2] * PHt[2, j]
        S[i, i] += rvar
    # symmetric 3x3 inverse by the adjugate
    a00 = S[1, 1] * S[2, 2] - S[1, 2] * S[2, 1]
    a01 = S[0, 2] * S[2, 1] - S[0, 1] * S[2, 2]
    a02 = S[0, 1] * S[1, 2] - S[0, 2] * S[1, 1]
    det = S[0, 0] * a00 + S[1, 0] * a01 + S[2, 0] * a02
    if not (det > 0.0):
        return -np.inf
    Si[0, 0] = a00 / det
    Si[0, 1] = a01 / det
    Si[0, 2] = a02 / det
    Si[1, 1] = (S[0, 0] * S[2, 2] - S[0, 2] * S[2, 0]) / det
    Si[1, 2] = (S[0, 2] * S[1, 0] - S[0, 0] * S[1, 2]) / det
    Si[2, 2] = (S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]) / det
    Si[1, 0] = Si[0, 1]
    Si[2, 0] = Si[0, 2]
    Si[2, 1] = Si[1, 2]
    nis = 0.0
    for i in range(3):
        for j in range(3):
            nis += nu[i] * Si[i, j] * nu[j]
    if not (nis <= gate):
        return -max(nis, 0.0) if np.isfinite(nis) else -np.inf
    for i in range(6):
        for j in range(3):
            K[i, j] = PHt[i, 0] * Si[0, j] + PHt[i, 1] * Si[1, j] + PHt[i, 2] * Si[2, j]
    for i in range(6):
        dx[i] = K[i, 0] * nu[0] + K[i, 1] * nu[1] + K[i, 2] * nu[2]
    # P -= K S K^T = K PHt^T
    for i in range(6):
        for j in range(i, 6):
            v = P[i, j] - (K[i, 0] * PHt[j, 0] + K[i, 1] * PHt[j, 1] + K[i, 2] * PHt[j, 2])
            P[i, j] = v
            P[j, i] = v
    qexp(dx[0], dx[1], dx[2], dq)
    qmul(q, dq, tmp4)
    for i in range(4):
        q[i] = tmp4[i]
    qnormalize(q)
    for i in range(3):
        b[i] += dx[3 + i]
    return nis


@njit(cache=True, inline="always")
def _cross_matrix(v, out, sign):
    out[0, 0] = 0.0
    out[0, 1] = -v[2] * sign
    out[0, 2] = v[1] * sign
    out[1, 0] = v[2] * sign
    out[1, 1] = 0.0
    out[1, 2] = -v[0] * sign
    out[2, 0] = -v[1] * sign
    out[2, 1] = v[0] * sign
    out[2, 2] = 0.0


@njit(cache=True, inline="always")
def _accumulate(sumf, C, f, w):
    """sumf += w C f (body specific force into the gyro-track frame)."""
    for i in range(3):
        sumf[i] += w * (C[i, 0] * f[0] + C[i, 1] * f[1] + C[i, 2] * f[2])


@njit(cache=True, inline="always")
def _track_step(qg, dq, tmp4):
    """q_g <- q_g ⊗ dq, renormalised: the gyro-only track takes the filter's increment."""
    qmul(qg, dq, tmp4)
    for i in range(4):
        qg[i] = tmp4[i]
    qnormalize(qg)


@njit(cache=True, inline="always")
def _restart_window(sumf, prevf, Cg, f, w_prev, w_new, k):
    """At a window end, start the next window's sum: the previous sample's share w_prev
    (its track-frame force ``prevf``) and this sample's share w_new; returns the weight."""
    sumf[:] = 0.0
    wsum = 0.0
    if k > 0 and w_prev > 0.0:
        for i in range(3):
            sumf[i] += w_prev * prevf[i]
        wsum += w_prev
    if w_new > 0.0:
        _accumulate(sumf, Cg, f, w_new)
        wsum += w_new
    return wsum


@njit(cache=True, inline="always")
def _frame_force(out, Cg, f):
    """out = C_g f (this sample's specific force in the track frame)."""
    for i in range(3):
        out[i] = Cg[i, 0] * f[0] + Cg[i, 1] * f[1] + Cg[i, 2] * f[2]


@njit(cache=True)
def _mekf_kernel(
    t, gyro, acc, mag, win_end, w_old, w_new, w_prev, q0, b0, P0, g, mag_ref, sv2, su2,
    r_acc, r_model, r_mag, gate, lost_after, store,
    q_out, b_out, std_out, q_pred, b_pred, P_pred, P_post, Phi_all,
):
    n = t.shape[0]
    q = q0.copy()
    b = b0.copy()
    P = P0.copy()
    Phi = np.zeros((0, 0))
    A66 = np.zeros((6, 6))
    tmp4 = np.empty(4)
    dq = np.empty(4)
    C = np.empty((3, 3))
    sumf = np.zeros(3)
    wsum = 0.0
    prevf = np.zeros(3)
    qg = q0.copy()
    Cg = np.empty((3, 3))
    work = np.empty((4, 6, 3))
    h = np.empty((3, 3))
    nu = np.empty(3)
    v = np.empty(3)
    n_upd = 0
    n_rej = 0
    status = 0
    bad_k = -1
    worst_nis = 0.0
    run_rej = 0
    t_acc_ok = t[0]
    for k in range(n):
        if k > 0:
            dt = t[k] - t[k - 1]
            _predict(q, b, P, gyro[k - 1], gyro[k], dt, sv2, su2,
                     Phi_all[k - 1] if store else Phi, tmp4, dq, A66)
            _track_step(qg, dq, tmp4)
        if store:
            q_pred[k] = q
            b_pred[k] = b
            P_pred[k] = P
        dcm_from_q(qg, Cg)  # gyro-only attitude track (only its relative motion is used)
        if w_old[k] > 0.0:
            _accumulate(sumf, Cg, acc[k], w_old[k])
            wsum += w_old[k]
        if win_end[k]:
            if wsum > 0.0:
                # y = C_g,bn(t_b) * mean_j[C_g,nb(t_j) f_j]  (specific force averaged in a
                # stroke-fixed frame, expressed in body axes at t_b);  yhat = -C_bn(t_b) g e_z
                dcm_from_q(q, C)
                for i in range(3):
                    y_i = (Cg[0, i] * sumf[0] + Cg[1, i] * sumf[1] + Cg[2, i] * sumf[2]) / wsum
                    v[i] = -C[2, i] * g
                    nu[i] = y_i - v[i]
                _cross_matrix(v, h, 1.0)
                nis = _update(q, b, P, nu, h, r_acc / wsum + r_model, gate, tmp4, dq, work)
                if nis >= 0.0:
                    n_upd += 1
                    run_rej = 0
                    t_acc_ok = t[k]
                else:
                    n_rej += 1
                    run_rej += 1
                    worst_nis = max(worst_nis, -nis)
                    if t[k] - t_acc_ok > lost_after:
                        status = 2
                        bad_k = k
                        break
            wsum = _restart_window(sumf, prevf, Cg, acc[k], w_prev[k], w_new[k], k)
        _frame_force(prevf, Cg, acc[k])
        dcm_from_q(q, C)
        if np.isfinite(mag[k, 0]) and np.isfinite(mag[k, 1]) and np.isfinite(mag[k, 2]):
            for i in range(3):
                v[i] = C[0, i] * mag_ref[0] + C[1, i] * mag_ref[1] + C[2, i] * mag_ref[2]
                nu[i] = mag[k, i] - v[i]
            _cross_matrix(v, h, 1.0)
            nis = _update(q, b, P, nu, h, r_mag, gate, tmp4, dq, work)
            if nis >= 0.0:
                n_upd += 1
                run_rej = 0
            else:
                n_rej += 1
                run_rej += 1
                worst_nis = max(worst_nis, -nis)
        q_out[k] = q
        b_out[k] = b
        for i in range(6):
            std_out[k, i] = np.sqrt(max(P[i, i], 0.0))
        if store:
            P_post[k] = P
        ok = True
        for i in range(4):
            ok = ok and np.isfinite(q[i])
        for i in range(6):
            ok = ok and np.isfinite(P[i, i]) and P[i, i] >= 0.0
        if not ok:
            status = 1
            bad_k = k
            break
        if run_rej >= 200:
            status = 3
            bad_k = k
            break
    return status, bad_k, n_upd, n_rej, worst_nis


@njit(cache=True)
def _rts_kernel(q_post, b_post, P_post, q_pred, b_pred, P_pred, Phi_all, q_s, b_s, std_s):
    """Fixed-interval RTS smoother on the error state (Rauch, Tung & Striebel, AIAA J.
    3(8), 1965), with multiplicative attitude differences."""
    n = q_post.shape[0]
    q_s[n - 1] = q_post[n - 1]
    b_s[n - 1] = b_post[n - 1]
    Ps = P_post[n - 1].copy()
    for i in range(6):
        std_s[n - 1, i] = np.sqrt(Ps[i, i])
    conj = np.empty(4)
    dq = np.empty(4)
    tmp = np.empty(4)
    dx1 = np.empty(6)
    for k in range(n - 2, -1, -1):
        # smoother gain G = P_k^+ Phi_k^T (P_{k+1}^-)^{-1}
        PhiT = Phi_all[k].T.copy()
        G = np.linalg.solve(P_pred[k + 1].T, (P_post[k] @ PhiT).T).T
        # dx_{k+1} = (q_pred^{-1} ⊗ q_s, b_s - b_pred)
        conj[0] = q_pred[k + 1, 0]
        for i in range(1, 4):
            conj[i] = -q_pred[k + 1, i]
        qmul(conj, q_s[k + 1], dq)
        sgn = 1.0 if dq[0] >= 0.0 else -1.0
        for i in range(3):
            dx1[i] = 2.0 * sgn * dq[1 + i]
            dx1[3 + i] = b_s[k + 1, i] - b_pred[k + 1, i]
        dx = G @ dx1
        qexp(dx[0], dx[1], dx[2], dq)
        qmul(q_post[k], dq, tmp)
        qnormalize(tmp)
        q_s[k] = tmp
        for i in range(3):
            b_s[k, i] = b_post[k, i] + dx[3 + i]
        Ps = P_post[k] + G @ (Ps - P_pred[k + 1]) @ G.T
        for i in range(6):
            std_s[k, i] = np.sqrt(max(Ps[i, i], 0.0))


# --------------------------------------------------------------------------------------
# public API
# --------------------------------------------------------------------------------------


@njit(cache=True)
def _gyro_track(t, gyro, k_end, out):
    """Gyro-only attitude track q(t_k) relative to q(t_0) = identity, k = 0..k_end."""
    q = np.array([1.0, 0.0, 0.0, 0.0])
    b = np.zeros(3)
    P = np.zeros((6, 6))
    Phi, A66 = np.empty((6, 6)), np.empty((6, 6))
    tmp4, dq = np.empty(4), np.empty(4)
    out[0] = q
    for k in range(1, k_end + 1):
        _predict(q, b, P, gyro[k - 1], gyro[k], t[k] - t[k - 1], 0.0, 0.0, Phi, tmp4, dq, A66)
        out[k] = q


def _initial_attitude(t, gyro, acc, mag, mag_ref, windows) -> np.ndarray:
    """q_nb at t_0 from the first reference vector and, if present, the magnetometer (TRIAD,
    gravity first). For ``cycle_mean`` the first whole window is averaged in the gyro's
    stroke-fixed frame (as the filter does) and the result carried back to t_0."""
    from ornithopter.estimation.triad import triad

    down = np.array([0.0, 0.0, 1.0])
    ok_a = np.all(np.isfinite(acc), axis=1)
    ok_m = np.all(np.isfinite(mag), axis=1) if mag is not None else None
    ends = np.nonzero(windows.window_end)[0]
    if windows.reference == "cycle_mean" and ends.size >= 2:
        k0, k1 = int(ends[0]), int(ends[1])
    else:
        first = np.nonzero(ok_a)[0]
        if first.size == 0:
            raise EstimationError("no finite accelerometer sample to initialise the attitude")
        k0 = k1 = int(first[0])
    track = np.empty((k1 + 1, 4))
    _gyro_track(t, gyro, k1, track)
    Cg = np.stack([_dcm(q) for q in track[k0:k1 + 1]])
    sel = ok_a[k0:k1 + 1]
    f_frame = np.mean(np.einsum("nij,nj->ni", Cg[sel], acc[k0:k1 + 1][sel]), axis=0)
    y_b = Cg[-1].T @ f_frame  # body axes at t_k1
    if mag is not None and mag_ref is not None and np.any(ok_m):
        km = int(np.argmin(np.where(ok_m, np.abs(np.arange(t.size) - k1), t.size + 1)))
        m_b = Cg[-1].T @ (_dcm(_track_at(t, gyro, track, km)) @ mag[km])
        q1 = triad(-y_b, m_b, down, mag_ref)
    else:
        d = -y_b / np.linalg.norm(y_b)
        x_b = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < 0.99 else np.array([0.0, 1.0, 0.0])
        q1 = triad(d, x_b - (x_b @ d) * d, down, np.array([1.0, 0.0, 0.0]))
    qt = track[k1] * np.array([1.0, -1.0, -1.0, -1.0])  # conj: q0 = q1 ⊗ track(k1)*
    out = np.empty(4)
    qmul(q1, qt, out)
    return out / np.linalg.norm(out) * (1.0 if out[0] >= 0 else -1.0)


def _track_at(t, gyro, track, k):
    if k < track.shape[0]:
        return track[k]
    longer = np.empty((k + 1, 4))
    _gyro_track(t, gyro, k, longer)
    return longer[k]


def _dcm(q: np.ndarray) -> np.ndarray:
    C = np.empty((3, 3))
    dcm_from_q(q, C)
    return C


def _batch_inputs(t: ArrayLike, gyro: ArrayLike, acc: ArrayLike, mag: ArrayLike | None,
                  mag_ref: ArrayLike | None, **reference: object
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, object]:
    """The checked record of a batch attitude filter (:func:`mekf`,
    :func:`~.complementary.complementary_filter`) and its reference windows.

    Returns ``(t, gyro, acc, mag, mag_ref, windows)``: without a magnetometer ``mag`` is all
    NaN (not sampled) and ``mag_ref`` zero; ``reference`` holds the ``reference``,
    ``strokes`` and ``flap_frequency`` arguments of :func:`reference_windows`.
    """
    tt = np.asarray(t, dtype=float)
    if tt.ndim != 1 or tt.size < 2 or not np.all(np.isfinite(tt)) or np.any(np.diff(tt) <= 0):
        raise EstimationError("t must be a finite, strictly increasing 1-D array (N >= 2)")
    n = tt.size
    w = as_vectors(gyro, "gyro", n=n)
    a = np.asarray(acc, dtype=float)
    if a.shape != (n, 3):
        raise EstimationError(f"acc must have shape ({n}, 3), got {a.shape}")
    if mag is not None:
        m = np.asarray(mag, dtype=float)
        if m.shape != (n, 3):
            raise EstimationError(f"mag must have shape ({n}, 3), got {m.shape}")
        if mag_ref is None:
            raise EstimationError("mag given without mag_ref (the field in NED)")
        mref = np.asarray(mag_ref, dtype=float).reshape(3)
    else:
        m = np.full((n, 3), np.nan)
        mref = np.zeros(3)
    return tt, w, a, m, mref, reference_windows(tt, w, a, **reference)


def _start(tt: np.ndarray, w: np.ndarray, a: np.ndarray, m: np.ndarray, mref: np.ndarray,
           has_mag: bool, windows: object, q0: ArrayLike | None, bias0: ArrayLike | None
           ) -> tuple[np.ndarray, np.ndarray]:
    """Initial (q_nb, gyro bias [rad/s]): the given ones, else TRIAD
    (:func:`_initial_attitude`) and zero bias."""
    if q0 is None:
        qi = _initial_attitude(tt, w, a, m if has_mag else None, mref if has_mag else None,
                               windows)
    else:
        qi = np.asarray(q0, dtype=float).reshape(4)
        qi = qi / np.linalg.norm(qi)
    bi = np.zeros(3) if bias0 is None else np.asarray(bias0, dtype=float).reshape(3)
    return qi, bi


def mekf(
    t: ArrayLike,
    gyro: ArrayLike,
    acc: ArrayLike,
    mag: ArrayLike | None = None,
    *,
    mag_ref: ArrayLike | None = None,
    reference: str = "cycle_mean",
    strokes: object | None = None,
    flap_frequency: float | None = None,
    gyro_noise: float = 3e-4,
    bias_walk: float = 1e-5,
    acc_noise: float = 0.05,
    ref_noise: float | None = None,
    mag_noise: float | None = None,
    q0: ArrayLike | None = None,
    bias0: ArrayLike | None = None,
    attitude_std0: float = 0.2,
    bias_std0: float = 0.05,
    smooth: bool = False,
    lost_after: float = 5.0,
) -> AttitudeEstimate:
    """Batch multiplicative EKF (and optionally the RTS smoother) over a whole record.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times [s], increasing (uniform or not).
    gyro : array_like, shape (N, 3)
        Body rates from the gyro [rad/s]; must be finite (resample first).
    acc : array_like, shape (N, 3)
        Specific force at the IMU [m/s²] (at rest, level: (0, 0, −9.81)); NaN rows are
        "not sampled".
    mag : array_like, shape (N, 3), optional
        Magnetometer [T or any unit consistent with ``mag_ref``]; NaN rows not sampled.
    mag_ref : array_like, shape (3,), optional
        Earth field in NED [same unit as ``mag``]. Required with ``mag``.
    reference : {"cycle_mean", "lowpass", "raw"}
        Accelerometer reference-vector source (module docstring): cycle means over each
        stroke (default), zero-phase low-passed specific force, or the raw samples.
    strokes : StrokeTable, optional
        Stroke edges for ``cycle_mean`` (``.t_start``); else windows of one period of
        ``flap_frequency``; else the flapping frequency is detected from the gyro.
    flap_frequency : float, optional
        Flapping frequency [Hz] for ``cycle_mean`` windows or the ``lowpass`` cut-off.
    gyro_noise : float
        Angle random walk σ_v [rad/s/√Hz].
    bias_walk : float
        Bias rate random walk σ_u [rad/s²/√Hz].
    acc_noise : float
        Accelerometer white noise per sample [m/s²].
    ref_noise : float, optional
        Model error of the reference vector [m/s²] (unmodelled mean acceleration; for
        ``lowpass``/``raw`` also the in-stroke attitude oscillation). Default 0.3 for
        ``cycle_mean``, 3.0 for ``lowpass`` and ``raw``.
    mag_noise : float, optional
        Magnetometer noise per sample [unit of mag]; default 2 % of |mag_ref|.
    q0, bias0 : array_like, optional
        Initial attitude q_nb and bias [rad/s]; default attitude from the first
        reference vector (and magnetometer) by TRIAD, bias 0.
    attitude_std0, bias_std0 : float
        Initial 1σ of attitude [rad] and bias [rad/s].
    smooth : bool
        Also run the RTS smoother and return smoothed estimates.
    lost_after : float
        Declare the filter lost (EstimationError) when every accelerometer reference has
        been rejected by the innovation gate for longer than this [s].

    Returns
    -------
    AttitudeEstimate

    Raises
    ------
    EstimationError
        Bad inputs; the filter diverged (non-finite state or covariance), every
        accelerometer reference was rejected for ``lost_after`` seconds, or 200
        measurements in a row were rejected (figures in the message and in
        ``.residual``, the largest normalised innovation, and ``.iterations``, the sample).
    """
    tt, w, a, m, mref, windows = _batch_inputs(
        t, gyro, acc, mag, mag_ref, reference=reference, strokes=strokes,
        flap_frequency=flap_frequency)
    n = tt.size
    a_used, win_end = np.ascontiguousarray(windows.acc), windows.window_end
    rn = (0.3 if windows.reference == "cycle_mean" else 3.0) if ref_noise is None else ref_noise
    mn = 0.02 * float(np.linalg.norm(mref)) if mag_noise is None else mag_noise
    for name, val in (("gyro_noise", gyro_noise), ("bias_walk", bias_walk),
                      ("acc_noise", acc_noise), ("ref_noise", rn),
                      ("attitude_std0", attitude_std0), ("bias_std0", bias_std0)):
        if not np.isfinite(val) or val < 0:
            raise EstimationError(f"{name} must be finite and non-negative, got {val!r}")
    if mag is not None and not mn > 0:
        raise EstimationError("mag_noise must be positive")
    qi, bi = _start(tt, w, a, m, mref, mag is not None, windows, q0, bias0)
    P0 = np.diag([attitude_std0**2] * 3 + [bias_std0**2] * 3)
    q_out = np.empty((n, 4))
    b_out = np.empty((n, 3))
    std = np.empty((n, 6))
    if smooth:
        q_pred, b_pred = np.empty((n, 4)), np.empty((n, 3))
        P_pred, P_post, Phi_all = np.empty((n, 6, 6)), np.empty((n, 6, 6)), np.empty((n, 6, 6))
    else:
        q_pred, b_pred = np.empty((1, 4)), np.empty((1, 3))
        P_pred = P_post = Phi_all = np.empty((1, 6, 6))
    status, bad_k, n_upd, n_rej, worst = _mekf_kernel(
        tt, w, a_used, np.ascontiguousarray(m), win_end, windows.w_old, windows.w_new,
        windows.w_prev, qi, bi, P0,
        GRAVITY, mref, gyro_noise**2, bias_walk**2, acc_noise**2, rn**2, mn**2, _GATE,
        float(lost_after), smooth, q_out, b_out, std, q_pred, b_pred, P_pred, P_post, Phi_all,
    )
    if status == 1:
        raise EstimationError(
            f"mekf diverged at sample {bad_k} (t = {tt[bad_k]:.3f} s): non-finite state or "
            "covariance", iterations=int(bad_k),
        )
    if status >= 2:
        what = (f"every accelerometer reference rejected for more than {lost_after:g} s"
                if status == 2 else "200 consecutive measurements rejected")
        raise EstimationError(
            f"mekf lost track at sample {bad_k} (t = {tt[bad_k]:.3f} s): {what}, largest "
            f"normalised innovation {worst:.3g} (gate {_GATE:.1f})",
            residual=float(worst), iterations=int(bad_k),
        )
    if n_rej:
        warnings.warn(
            f"mekf rejected {n_rej} of {n_upd + n_rej} vector measurements by the innovation "
            f"gate (largest normalised innovation {worst:.3g}; e.g. magnetometer "
            "disturbances or manoeuvring accelerations)",
            OrnithopterWarning,
            stacklevel=2,
        )
    if smooth:
        q_s, b_s, std_s = np.empty((n, 4)), np.empty((n, 3)), np.empty((n, 6))
        _rts_kernel(q_out, b_out, P_post, q_pred, b_pred, P_pred, Phi_all, q_s, b_s, std_s)
        q_out, b_out, std = q_s, b_s, std_s
    return AttitudeEstimate(
        t=tt, q=q_out, gyro_bias=b_out, attitude_std=std[:, :3], bias_std=std[:, 3:],
        reference=windows.reference, n_updates=int(n_upd), n_rejected=int(n_rej),
        smoothed=bool(smooth),
    )


class _Streaming:
    """What the streaming filters (:class:`MEKF`, :class:`~.complementary.ComplementaryFilter`)
    share: the attitude and bias, the gyro-only track q_g of the stroke-fixed frame and the
    accelerometer sum in that frame over the current window."""

    def __init__(self, q0: ArrayLike, window: int, mag_ref: ArrayLike | None,
                 bias0: ArrayLike | None):
        q = np.asarray(q0, dtype=float).reshape(4)
        self._q = q / np.linalg.norm(q)
        self._qg = self._q.copy()
        self._b = np.zeros(3) if bias0 is None else np.asarray(bias0, dtype=float).reshape(3)
        if not isinstance(window, int | np.integer) or window < 1:
            raise EstimationError(f"window must be a positive integer, got {window!r}")
        self._window = int(window)
        self._mref = None if mag_ref is None else np.asarray(mag_ref, dtype=float).reshape(3)
        self._last: np.ndarray | None = None
        self._sumf = np.zeros(3)
        self._cnt = 0
        self._seen = 0

    @property
    def q(self) -> np.ndarray:
        """Current q_nb estimate (copy)."""
        return self._q.copy()

    @property
    def gyro_bias(self) -> np.ndarray:
        """Current gyro-bias estimate [rad/s] (copy)."""
        return self._b.copy()

    def _advance(self, dt: float, gyro: ArrayLike, acc: ArrayLike | None, P: np.ndarray,
                 sv2: float, su2: float, tmp4: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Propagate q, b (and P with the noise densities sv2, su2) over ``dt`` [s] and the
        gyro track; add the specific force in the track frame. Returns C(q_g)."""
        wk = np.asarray(gyro, dtype=float).reshape(3)
        if self._last is not None:
            _predict(self._q, self._b, P, self._last, wk, float(dt), sv2, su2,
                     np.empty((6, 6)), tmp4, dq, np.empty((6, 6)))
            qg = np.empty(4)
            qmul(self._qg, dq, qg)
            qnormalize(qg)
            self._qg = qg
        self._last = wk
        Cg = np.empty((3, 3))
        dcm_from_q(self._qg, Cg)
        if acc is not None:
            self._sumf += Cg @ np.asarray(acc, dtype=float).reshape(3)
            self._cnt += 1
        self._seen += 1
        return Cg


class MEKF(_Streaming):
    """Streaming multiplicative EKF: one :meth:`update` per IMU sample.

    The same filter as :func:`mekf`. For flapping flight pass ``window`` = the number of
    samples per stroke: the accelerometer is then used as the cycle mean, in the
    stroke-fixed frame, over each window of that many samples (module docstring; the
    windows here are whole samples, so a non-integer number of samples per stroke leaves
    an O(1/window) fraction of the flapping harmonics — the batch :func:`mekf` splits
    exactly at the stroke edges); ``window=1`` uses each sample directly.

    Parameters
    ----------
    q0 : array_like, shape (4,)
        Initial q_nb.
    window : int, default 1
        Accelerometer averaging window [samples].
    mag_ref : array_like, shape (3,), optional
        Earth field in NED.
    gyro_noise, bias_walk, acc_noise, ref_noise, mag_noise, attitude_std0, bias_std0,
    bias0 :
        As in :func:`mekf` (``ref_noise`` default 0.3 m/s², ``mag_noise`` 2 % of
        |mag_ref|).
    """

    def __init__(
        self,
        q0: ArrayLike,
        *,
        window: int = 1,
        mag_ref: ArrayLike | None = None,
        gyro_noise: float = 3e-4,
        bias_walk: float = 1e-5,
        acc_noise: float = 0.05,
        ref_noise: float = 0.3,
        mag_noise: float | None = None,
        bias0: ArrayLike | None = None,
        attitude_std0: float = 0.2,
        bias_std0: float = 0.05,
    ):
        super().__init__(q0, window, mag_ref, bias0)
        self._P = np.diag([attitude_std0**2] * 3 + [bias_std0**2] * 3)
        self._mn2 = (0.02 * np.linalg.norm(self._mref) if mag_noise is None else mag_noise) ** 2 \
            if self._mref is not None else 0.0
        self._sv2, self._su2 = gyro_noise**2, bias_walk**2
        self._ra, self._rm = acc_noise**2, ref_noise**2
        self.n_updates = 0
        self.n_rejected = 0

    @property
    def covariance(self) -> np.ndarray:
        """Current 6×6 error-state covariance [rad², rad²/s, rad²/s²] (copy)."""
        return self._P.copy()

    def update(
        self, dt: float, gyro: ArrayLike, acc: ArrayLike | None = None,
        mag: ArrayLike | None = None,
    ) -> np.ndarray:
        """Advance by one sample.

        Parameters
        ----------
        dt : float
            Time since the previous sample [s] (ignored for the first sample).
        gyro : array_like, shape (3,)
            Gyro sample [rad/s].
        acc : array_like, shape (3,), optional
            Specific-force sample [m/s²] (None: not sampled).
        mag : array_like, shape (3,), optional
            Magnetometer sample (None: not sampled).

        Returns
        -------
        numpy.ndarray, shape (4,)
            q_nb after the sample.
        """
        tmp4, dq = np.empty(4), np.empty(4)
        Cg = self._advance(dt, gyro, acc, self._P, self._sv2, self._su2, tmp4, dq)
        C = np.empty((3, 3))
        dcm_from_q(self._q, C)
        if self._seen % self._window == 0 and self._cnt:
            y = Cg.T @ (self._sumf / self._cnt)
            yhat = -C[2, :] * GRAVITY
            self._apply(y - yhat, _skew(yhat), self._ra / self._cnt + self._rm, tmp4, dq)
            self._sumf[:] = 0.0
            self._cnt = 0
            dcm_from_q(self._q, C)
        if mag is not None:
            if self._mref is None:
                raise EstimationError("mag given but the filter has no mag_ref")
            yhat = C.T @ self._mref
            self._apply(np.asarray(mag, dtype=float).reshape(3) - yhat, _skew(yhat), self._mn2,
                        tmp4, dq)
        if not (np.all(np.isfinite(self._q)) and np.all(np.isfinite(self._P))):
            raise EstimationError("MEKF diverged: non-finite state or covariance")
        return self._q.copy()

    def _apply(self, nu, h, rvar, tmp4, dq):
        nis = _update(self._q, self._b, self._P, np.ascontiguousarray(nu),
                      np.ascontiguousarray(h), float(rvar), _GATE, tmp4, dq,
                      np.empty((4, 6, 3)))
        if nis >= 0:
            self.n_updates += 1
        else:
            self.n_rejected += 1


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def warm() -> None:
    """Compile the filter and smoother kernels."""
    t = np.arange(50) * 0.01
    acc = np.tile([0.0, 0.0, -GRAVITY], (50, 1))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mekf(t, np.zeros((50, 3)), acc, reference="raw", smooth=True)
        f = MEKF([1.0, 0, 0, 0], window=2, mag_ref=[1.0, 0, 0])
        f.update(0.01, [0, 0, 0], [0, 0, -GRAVITY], [1.0, 0, 0])
        f.update(0.01, [0, 0, 0], [0, 0, -GRAVITY], [1.0, 0, 0])
