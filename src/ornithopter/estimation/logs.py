"""Attitude estimation straight from a FlightLog (thin wrapper over the array filters)."""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ornithopter.errors import EstimationError, LogError, OrnithopterWarning
from ornithopter.estimation.complementary import complementary_filter
from ornithopter.estimation.mekf import mekf
from ornithopter.estimation.results import AttitudeEstimate

__all__ = ["estimate_attitude"]


def _vec(log: Any, prefix: str) -> np.ndarray | None:
    names = [f"{prefix}_{c}" for c in "xyz"]
    if not all(n in log for n in names):
        return None
    return np.column_stack([np.asarray(log[n], dtype=float) for n in names])


def estimate_attitude(
    log: Any,
    *,
    method: str = "mekf",
    reference: str = "cycle_mean",
    strokes: Any = None,
    vehicle: Any = None,
    mag_ref: ArrayLike | None = None,
    use_mag: bool = True,
    **options: Any,
) -> AttitudeEstimate:
    """Estimate q_nb from a log's IMU (``gyro_*``, ``acc_*``) and magnetometer (``mag_*``).

    The estimate is on the IMU's own sample times (rows where the three gyro channels are
    finite, so multi-rate logs work); magnetometer samples count where they fall on those
    rows.

    Parameters
    ----------
    log : FlightLog or mapping
        The flight log.
    method : {"mekf", "complementary"}
        Filter (:func:`~.mekf.mekf` or :func:`~.complementary.complementary_filter`).
    reference : {"cycle_mean", "lowpass", "raw"}
        Accelerometer reference source (see :mod:`ornithopter.estimation.references`).
    strokes : StrokeTable, optional
        Stroke windows for ``cycle_mean``; default ``detect_strokes(log)`` (wing angle if
        present), falling back to the gyro's flapping frequency.
    vehicle : Vehicle, optional
        Source of the Earth field (its magnetometer's ``field_ned``) when ``mag_ref`` is
        not given.
    mag_ref : array_like, shape (3,), optional
        Earth field in NED [T].
    use_mag : bool
        Use the magnetometer when present and a reference field is known.
    **options
        Passed to the filter (noise figures, gains, ``smooth=True`` for the MEKF, ...);
        unknown names raise TypeError there.

    Returns
    -------
    AttitudeEstimate
    """
    if method not in ("mekf", "complementary"):
        raise EstimationError(f"method must be 'mekf' or 'complementary', got {method!r}")
    t = np.asarray(log.t if hasattr(log, "t") else log["t"], dtype=float)
    gyro, acc = _vec(log, "gyro"), _vec(log, "acc")
    if gyro is None or acc is None:
        raise LogError("estimate_attitude needs gyro_x/y/z and acc_x/y/z channels")
    rows = np.all(np.isfinite(gyro), axis=1)
    if np.count_nonzero(rows) < 10:
        raise LogError("fewer than 10 gyro samples in the log")
    mag = _vec(log, "mag") if use_mag else None
    if mag is not None and mag_ref is None:
        if vehicle is not None:
            from ornithopter.sensors import MagnetometerSpec, validate_sensors

            specs = [s for s in validate_sensors(vehicle) if isinstance(s, MagnetometerSpec)]
            mag_ref = specs[0].field_ned if specs else None
        if mag_ref is None:
            warnings.warn("estimate_attitude: magnetometer present but no reference field "
                          "(mag_ref= or vehicle=); heading is propagated from the gyro only",
                          OrnithopterWarning, stacklevel=2)
            mag = None
    if mag is not None:
        off = np.all(np.isfinite(mag), axis=1) & ~rows
        if np.any(off):
            warnings.warn(f"estimate_attitude: {int(off.sum())} magnetometer samples fall "
                          "between IMU samples and were skipped", OrnithopterWarning,
                          stacklevel=2)
        mag = mag[rows]
    if reference == "cycle_mean" and strokes is None and "flap_frequency" not in options:
        from ornithopter.data.strokes import detect_strokes

        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                strokes = detect_strokes(log)
        except LogError:
            strokes = None  # the filter finds the flapping frequency in the gyro
    kw = dict(mag_ref=mag_ref, reference=reference, strokes=strokes, **options)
    fn = mekf if method == "mekf" else complementary_filter
    return fn(t[rows], gyro[rows], acc[rows], mag, **kw)
