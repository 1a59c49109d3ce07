"""Exception and warning classes of ornithopter.

Every error the library raises on bad input or failed numerics is one of these, so that
callers (and the command line) can tell a user's mistake from a bug.
"""

from __future__ import annotations

__all__ = [
    "ConvergenceError",
    "ConvergenceWarning",
    "EstimationError",
    "IdentificationError",
    "IllConditionedWarning",
    "LogError",
    "LogWarning",
    "ModelError",
    "OrnithopterError",
    "OrnithopterWarning",
    "TrimError",
    "VehicleError",
]


class OrnithopterError(Exception):
    """Base class of every error raised by ornithopter."""


class OrnithopterWarning(UserWarning):
    """Base class of every warning issued by ornithopter."""


class VehicleError(OrnithopterError, ValueError):
    """A vehicle description is invalid.

    Parameters
    ----------
    message : str
        What is wrong.
    file : str, optional
        The vehicle file, when the vehicle came from one.
    field : str, optional
        The dotted path of the offending field, e.g. ``bodies[2].inertia``.
    """

    def __init__(self, message: str, *, file: str | None = None, field: str | None = None):
        self.file = file
        self.field = field
        where = ", ".join(part for part in (file, f"field {field}" if field else None) if part)
        super().__init__(f"{where}: {message}" if where else message)


class ModelError(OrnithopterError, ValueError):
    """A model was called with arguments of the wrong shape, type or value."""


class LogError(OrnithopterError, ValueError):
    """A flight log is missing, corrupt or inconsistent (names the file and channel)."""


class LogWarning(OrnithopterWarning):
    """A flight log was repaired on read (e.g. a truncated last line was dropped)."""


class ConvergenceError(OrnithopterError, RuntimeError):
    """An iterative method did not converge.

    Parameters
    ----------
    message : str
        What failed, with the figures (residual, iterations).
    residual : float, optional
        The final residual norm.
    iterations : int, optional
        Iterations performed.
    last : object, optional
        The last iterate, for inspection.
    """

    def __init__(
        self,
        message: str,
        *,
        residual: float | None = None,
        iterations: int | None = None,
        last: object = None,
    ):
        self.residual = residual
        self.iterations = iterations
        self.last = last
        super().__init__(message)


class ConvergenceWarning(OrnithopterWarning):
    """An iterative method stopped at a tolerance looser than asked for."""


class TrimError(ConvergenceError):
    """No periodic trim was found (carries the residual and the last iterate)."""


class EstimationError(ConvergenceError):
    """A state estimator diverged or was given unusable measurements."""


class IdentificationError(OrnithopterError, ValueError):
    """A system-identification problem is ill-posed (too few data, rank deficient)."""


class IllConditionedWarning(OrnithopterWarning):
    """A regression or linear solve is ill-conditioned (reports the condition number)."""
