"""Linear time-invariant (``LinearModel``) and linear time-periodic (``LTPModel``) models.

An LTP model ẋ = A(t) x + B(t) u, y = C(t) x + D(t) u with A(t + T) = A(t) is stored as
samples on the uniform grid t_k = k T / n_t, k = 0 … n_t − 1 (the point t = T is the point
t = 0 and is not repeated), and interpolated between samples either by trigonometric
(Fourier) interpolation or by a periodic cubic spline. Its average over a period
Ā = (1/T) ∫₀ᵀ A(t) dt is the ``LinearModel`` returned by :meth:`LTPModel.averaged`.

References
----------
N. M. Wereley, *Analysis and control of linear periodically time varying systems*, PhD
thesis, MIT, 1991 (LTP models, averaging, harmonic transfer functions).
J. A. Grauer and J. E. Hubbard Jr., *Flight Dynamics and System Identification for Modern
Feedback Control: Avian-Inspired Robots*, Woodhead, 2013 (the LTP flight model of an
ornithopter along its periodic trim orbit).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ornithopter.errors import ModelError

if TYPE_CHECKING:  # pragma: no cover
    from ornithopter.linear.modal import Mode

__all__ = ["LTPModel", "LinearModel"]

_INDEPENDENT = ("time", "phase")
_INTERPOLATIONS = ("fourier", "cubic")


def _frozen(a: ArrayLike, name: str, *, ndim: int) -> NDArray[np.float64]:
    arr = np.array(a, dtype=float, copy=True)
    if arr.ndim != ndim:
        raise ModelError(f"{name} must have {ndim} dimensions, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ModelError(f"{name} contains non-finite values")
    arr.setflags(write=False)
    return arr


def _names(names: Sequence[str] | None, n: int, prefix: str, what: str) -> tuple[str, ...]:
    if names is None:
        return tuple(f"{prefix}{i}" for i in range(n))
    out = tuple(str(s) for s in names)
    if len(out) != n:
        raise ModelError(f"{what} has {len(out)} names for {n} entries")
    if len(set(out)) != n:
        raise ModelError(f"{what} contains duplicate names: {out}")
    return out


@dataclass(frozen=True, eq=False)
class LinearModel:
    """A linear time-invariant model ẋ = A x + B u, y = C x + D u.

    Parameters
    ----------
    A, B, C, D : ndarray
        System matrices, shapes (n, n), (n, m), (p, n), (p, m). ``C`` defaults to the
        identity (outputs = states) and ``D`` to zeros.
    state_names, input_names, output_names : sequence of str, optional
        Names (default ``x0, x1, …``, ``u0, …``, ``y0, …``; outputs default to the state
        names when C is the default identity).
    dt : float, optional
        Sample time [s] of a discrete-time model x[k+1] = A x[k] + B u[k]; ``None`` (the
        default) for continuous time.

    Examples
    --------
    >>> import numpy as np
    >>> lti = LinearModel(np.array([[0.0, 1.0], [-4.0, -0.4]]), np.array([[0.0], [1.0]]),
    ...                   state_names=("theta", "q"))
    >>> [round(m.frequency, 3) for m in lti.modes()]
    [2.0]
    """

    A: NDArray[np.float64]
    B: NDArray[np.float64]
    C: NDArray[np.float64] | None = None
    D: NDArray[np.float64] | None = None
    state_names: tuple[str, ...] | None = None
    input_names: tuple[str, ...] | None = None
    output_names: tuple[str, ...] | None = None
    dt: float | None = None

    def __post_init__(self) -> None:
        A = _frozen(self.A, "A", ndim=2)
        n = A.shape[0]
        if A.shape != (n, n):
            raise ModelError(f"A must be square, got shape {A.shape}")
        B = _frozen(np.reshape(self.B, (n, -1)) if np.ndim(self.B) == 1 else self.B, "B", ndim=2)
        if B.shape[0] != n:
            raise ModelError(f"B must have {n} rows, got shape {B.shape}")
        m = B.shape[1]
        default_c = self.C is None
        C = _frozen(np.eye(n) if default_c else self.C, "C", ndim=2)
        if C.shape[1] != n:
            raise ModelError(f"C must have {n} columns, got shape {C.shape}")
        p = C.shape[0]
        D = _frozen(np.zeros((p, m)) if self.D is None else self.D, "D", ndim=2)
        if D.shape != (p, m):
            raise ModelError(f"D must have shape {(p, m)}, got {D.shape}")
        if self.dt is not None and not (np.isfinite(self.dt) and self.dt > 0):
            raise ModelError(f"dt must be positive or None, got {self.dt}")
        states = _names(self.state_names, n, "x", "state_names")
        outputs = self.output_names
        if outputs is None and default_c:
            outputs = states
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "B", B)
        object.__setattr__(self, "C", C)
        object.__setattr__(self, "D", D)
        object.__setattr__(self, "state_names", states)
        object.__setattr__(self, "input_names", _names(self.input_names, m, "u", "input_names"))
        object.__setattr__(self, "output_names", _names(outputs, p, "y", "output_names"))

    @property
    def n_states(self) -> int:
        """Number of states n."""
        return self.A.shape[0]

    @property
    def n_inputs(self) -> int:
        """Number of inputs m."""
        return self.B.shape[1]

    @property
    def n_outputs(self) -> int:
        """Number of outputs p."""
        return self.C.shape[0]

    @property
    def eigenvalues(self) -> NDArray[np.complex128]:
        """Eigenvalues of A [1/s] (continuous) or [-] (discrete), sorted by real part."""
        ev = np.linalg.eigvals(self.A)
        return ev[np.lexsort((ev.imag, ev.real))]

    def to_statespace(self) -> Any:
        """The python-control ``StateSpace`` with the same matrices and signal names."""
        import control

        kwargs: dict[str, Any] = {
            "states": list(self.state_names),
            "inputs": list(self.input_names),
            "outputs": list(self.output_names),
        }
        if self.dt is not None:
            return control.ss(self.A, self.B, self.C, self.D, self.dt, **kwargs)
        return control.ss(self.A, self.B, self.C, self.D, **kwargs)

    def modes(self, *, tol: float = 1e-9) -> tuple[Mode, ...]:
        """The modes (one per real eigenvalue or complex pair), named when the state names
        allow; see :func:`ornithopter.linear.modal.modes`."""
        from ornithopter.linear.modal import modes

        return modes(self, tol=tol)


@dataclass(frozen=True, eq=False)
class LTPModel:
    """A linear time-periodic model ẋ = A(t) x + B(t) u, y = C(t) x + D(t) u.

    Parameters
    ----------
    A : ndarray, shape (n_t, n, n)
        A(t_k) at t_k = k T / n_t, k = 0 … n_t − 1.
    B : ndarray, shape (n_t, n, m)
        B(t_k).
    period : float
        The period T [s] (``independent_variable="time"``) or 1 (``"phase"``, when the
        derivatives are with respect to the stroke phase φ ∈ [0, 1)).
    C : ndarray, shape (n_t, p, n), optional
        C(t_k); default the identity (outputs = states).
    D : ndarray, shape (n_t, p, m), optional
        D(t_k); default zeros.
    state_names, input_names, output_names : sequence of str, optional
        Signal names.
    independent_variable : {"time", "phase"}
        What t is: time [s] at a frozen period (the default), or the stroke phase [-].
    interpolation : {"fourier", "cubic"}
        Between grid points: trigonometric interpolation of the samples (exact for
        band-limited A(t) with fewer than n_t / 2 harmonics) or a periodic cubic spline.

    Notes
    -----
    The samples are copied and made read-only; the model is immutable.
    """

    A: NDArray[np.float64]
    B: NDArray[np.float64]
    period: float
    C: NDArray[np.float64] | None = None
    D: NDArray[np.float64] | None = None
    state_names: tuple[str, ...] | None = None
    input_names: tuple[str, ...] | None = None
    output_names: tuple[str, ...] | None = None
    independent_variable: Literal["time", "phase"] = "time"
    interpolation: Literal["fourier", "cubic"] = "fourier"
    _coef: dict[str, NDArray[np.complex128]] = field(
        init=False, repr=False, compare=False, default_factory=dict
    )
    _splines: dict[str, Any] = field(init=False, repr=False, compare=False, default_factory=dict)

    def __post_init__(self) -> None:
        A = _frozen(self.A, "A", ndim=3)
        n_t, n, n2 = A.shape
        if n != n2:
            raise ModelError(f"A must have shape (n_t, n, n), got {A.shape}")
        if n_t < 3:
            raise ModelError(f"need at least 3 samples per period, got {n_t}")
        B = _frozen(self.B, "B", ndim=3)
        if B.shape[:2] != (n_t, n):
            raise ModelError(f"B must have shape ({n_t}, {n}, m), got {B.shape}")
        m = B.shape[2]
        default_c = self.C is None
        C = _frozen(np.broadcast_to(np.eye(n), (n_t, n, n)) if default_c else self.C, "C", ndim=3)
        if C.shape[0] != n_t or C.shape[2] != n:
            raise ModelError(f"C must have shape ({n_t}, p, {n}), got {C.shape}")
        p = C.shape[1]
        D = _frozen(np.zeros((n_t, p, m)) if self.D is None else self.D, "D", ndim=3)
        if D.shape != (n_t, p, m):
            raise ModelError(f"D must have shape {(n_t, p, m)}, got {D.shape}")
        T = float(self.period)
        if not (np.isfinite(T) and T > 0):
            raise ModelError(f"period must be positive, got {self.period}")
        if self.independent_variable not in _INDEPENDENT:
            raise ModelError(
                f"independent_variable must be one of {_INDEPENDENT}, "
                f"got {self.independent_variable!r}"
            )
        if self.interpolation not in _INTERPOLATIONS:
            raise ModelError(
                f"interpolation must be one of {_INTERPOLATIONS}, got {self.interpolation!r}"
            )
        states = _names(self.state_names, n, "x", "state_names")
        outputs = self.output_names
        if outputs is None and default_c:
            outputs = states
        for key, val in (("A", A), ("B", B), ("C", C), ("D", D)):
            object.__setattr__(self, key, val)
        object.__setattr__(self, "period", T)
        object.__setattr__(self, "state_names", states)
        object.__setattr__(self, "input_names", _names(self.input_names, m, "u", "input_names"))
        object.__setattr__(self, "output_names", _names(outputs, p, "y", "output_names"))
        # one-sided DFT coefficients c_k, k = 0 … n_t // 2, of each matrix (read-only cache)
        for key, val in (("A", A), ("B", B), ("C", C), ("D", D)):
            c = np.fft.rfft(val, axis=0) / n_t
            c.setflags(write=False)
            self._coef[key] = c

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_functions(
        cls,
        A_of_t: Callable[[float], ArrayLike],
        B_of_t: Callable[[float], ArrayLike],
        period: float,
        n_t: int,
        *,
        C_of_t: Callable[[float], ArrayLike] | None = None,
        D_of_t: Callable[[float], ArrayLike] | None = None,
        **kwargs: Any,
    ) -> LTPModel:
        """Sample callables A(t), B(t) (and C(t), D(t)) on the grid t_k = k T / n_t.

        Parameters
        ----------
        A_of_t, B_of_t : callable
            ``A_of_t(t) -> (n, n)``, ``B_of_t(t) -> (n, m)``, periodic with ``period``.
        period : float
            T [s].
        n_t : int
            Samples per period.
        C_of_t, D_of_t : callable, optional
            Output matrices.
        **kwargs
            Passed to the constructor (names, ``independent_variable``, ``interpolation``).
        """
        n_t = int(n_t)
        if n_t < 3:
            raise ModelError(f"n_t must be at least 3, got {n_t}")
        t = np.arange(n_t) * (float(period) / n_t)
        A = np.stack([np.asarray(A_of_t(tk), dtype=float) for tk in t])
        B = np.stack([np.atleast_2d(np.asarray(B_of_t(tk), dtype=float)) for tk in t])
        if B.shape[1] != A.shape[1]:
            B = np.swapaxes(B, 1, 2)
        C = None if C_of_t is None else np.stack([np.asarray(C_of_t(tk), float) for tk in t])
        D = None if D_of_t is None else np.stack([np.asarray(D_of_t(tk), float) for tk in t])
        return cls(A, B, period, C, D, **kwargs)

    # ------------------------------------------------------------------ properties
    @property
    def n_t(self) -> int:
        """Samples per period."""
        return self.A.shape[0]

    @property
    def n_states(self) -> int:
        """Number of states n."""
        return self.A.shape[1]

    @property
    def n_inputs(self) -> int:
        """Number of inputs m."""
        return self.B.shape[2]

    @property
    def n_outputs(self) -> int:
        """Number of outputs p."""
        return self.C.shape[1]

    @property
    def times(self) -> NDArray[np.float64]:
        """The sample grid t_k = k T / n_t [s or -], shape (n_t,)."""
        return np.arange(self.n_t) * (self.period / self.n_t)

    @property
    def omega(self) -> float:
        """The fundamental angular frequency ω = 2π / T [rad/s]."""
        return 2.0 * np.pi / self.period

    # ------------------------------------------------------------------ evaluation
    def _eval(self, key: str, t: ArrayLike) -> NDArray[np.float64]:
        t_arr = np.asarray(t, dtype=float)
        scalar = t_arr.ndim == 0
        tt = np.atleast_1d(t_arr)
        if self.interpolation == "fourier":
            c = self._coef[key]
            n_t = self.n_t
            k = np.arange(c.shape[0])
            w = np.full(c.shape[0], 2.0)
            w[0] = 1.0
            if n_t % 2 == 0:
                w[-1] = 1.0  # the Nyquist term appears once: c_{N/2} cos(N/2 ω t)
            arg = self.omega * np.outer(tt, k)  # (len(t), n_k)
            # Re(Σ w_k c_k e^{iθ_k}) as two real matrix products (for even n_t the Nyquist
            # coefficient is real, so its term is c cos θ)
            flat = c.reshape(c.shape[0], -1)
            out = (np.cos(arg) * w) @ flat.real - (np.sin(arg) * w) @ flat.imag
            out = out.reshape(len(tt), *c.shape[1:])
        else:
            spl = self._splines.get(key)
            if spl is None:
                from scipy.interpolate import CubicSpline

                y = getattr(self, key)
                t_ext = np.append(self.times, self.period)
                spl = CubicSpline(t_ext, np.concatenate([y, y[:1]]), axis=0, bc_type="periodic")
                self._splines[key] = spl
            out = spl(np.mod(tt, self.period))
        return out[0] if scalar else out

    def A_at(self, t: ArrayLike) -> NDArray[np.float64]:
        """A(t) interpolated: shape (n, n) for scalar t, (len(t), n, n) for an array."""
        return self._eval("A", t)

    def B_at(self, t: ArrayLike) -> NDArray[np.float64]:
        """B(t) interpolated: shape (n, m) or (len(t), n, m)."""
        return self._eval("B", t)

    def C_at(self, t: ArrayLike) -> NDArray[np.float64]:
        """C(t) interpolated: shape (p, n) or (len(t), p, n)."""
        return self._eval("C", t)

    def D_at(self, t: ArrayLike) -> NDArray[np.float64]:
        """D(t) interpolated: shape (p, m) or (len(t), p, m)."""
        return self._eval("D", t)

    def fourier_coefficients(self, which: str, n_harmonics: int) -> NDArray[np.complex128]:
        """Complex Fourier coefficients X_k, k = −N … N, of a sampled matrix.

        X(t) ≈ Σ_k X_k e^{i k ω t}, ω = 2π / T, computed by the DFT of the samples (the
        coefficients of the trigonometric interpolant; harmonics at or beyond the Nyquist
        index n_t / 2 are split evenly between ±n_t / 2 or set to zero).

        Parameters
        ----------
        which : {"A", "B", "C", "D"}
            Which matrix.
        n_harmonics : int
            N, the highest harmonic.

        Returns
        -------
        ndarray, shape (2N + 1, rows, cols)
            Index N + k holds X_k.
        """
        if which not in ("A", "B", "C", "D"):
            raise ModelError(f"which must be one of 'A', 'B', 'C', 'D', got {which!r}")
        N = int(n_harmonics)
        if N < 0:
            raise ModelError(f"n_harmonics must be >= 0, got {n_harmonics}")
        c = np.array(self._coef[which])
        n_t = self.n_t
        if n_t % 2 == 0:
            c[-1] = c[-1] / 2.0  # split the Nyquist term between +N/2 and −N/2
        out = np.zeros((2 * N + 1, *c.shape[1:]), dtype=complex)
        kmax = min(N, c.shape[0] - 1)
        out[N : N + kmax + 1] = c[: kmax + 1]
        out[N - kmax : N][::-1] = np.conj(c[1 : kmax + 1])
        return out

    # ------------------------------------------------------------------ averaging
    def averaged(self) -> LinearModel:
        """The time-averaged LTI model Ā = (1/T) ∫₀ᵀ A(t) dt (and B̄, C̄, D̄).

        The average of both interpolants over a period equals the mean of the samples
        (trapezoidal rule on a periodic grid; for the periodic cubic spline the sum of its
        second derivatives vanishes). Wereley (1991), §3 (the zeroth harmonic).

        Returns
        -------
        LinearModel
            With the same signal names; a "phase" model's Ā is per unit phase.
        """
        return LinearModel(
            self.A.mean(axis=0),
            self.B.mean(axis=0),
            self.C.mean(axis=0),
            self.D.mean(axis=0),
            state_names=self.state_names,
            input_names=self.input_names,
            output_names=self.output_names,
        )

    def in_phase(self) -> LTPModel:
        """The same model with the stroke phase φ = t / T ∈ [0, 1) as independent variable.

        dx/dφ = T A x + T B u (chain rule); period 1. The monodromy, hence the
        multipliers, are unchanged; exponents scale by T.
        """
        if self.independent_variable == "phase":
            return self
        return self._rescaled(self.period, 1.0, "phase")

    def in_time(self, period: float) -> LTPModel:
        """A phase model in time at a frozen period T [s]: A_t = A_φ / T, B_t = B_φ / T."""
        if self.independent_variable == "time":
            if not np.isclose(period, self.period, rtol=1e-12):
                raise ModelError(f"model is already in time with period {self.period}")
            return self
        T = float(period)
        if not (np.isfinite(T) and T > 0):
            raise ModelError(f"period must be positive, got {period}")
        return self._rescaled(1.0 / T, T, "time")

    def _rescaled(self, factor: float, period: float, variable: str) -> LTPModel:
        return LTPModel(
            self.A * factor,
            self.B * factor,
            period,
            self.C,
            self.D,
            state_names=self.state_names,
            input_names=self.input_names,
            output_names=self.output_names,
            independent_variable=variable,  # type: ignore[arg-type]
            interpolation=self.interpolation,
        )

    def frozen(self, t: float) -> LinearModel:
        """The LTI model with A(t), B(t), C(t), D(t) frozen at one time t (interpolated)."""
        return LinearModel(
            self.A_at(t),
            self.B_at(t),
            self.C_at(t),
            self.D_at(t),
            state_names=self.state_names,
            input_names=self.input_names,
            output_names=self.output_names,
        )
