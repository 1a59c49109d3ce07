"""Sensor models applied to a simulated trajectory (outside the integrated RHS).

Sensors: a strapdown IMU (3-axis gyro and 3-axis accelerometer at an offset location), a
3-axis magnetometer and a wing-angle sensor (Hall effect / encoder), in the manner of the
book's custom avionics package (Grauer & Hubbard 2013, ch. 3; Grauer et al., AIAA
2008-224). Each channel passes the true signal, given on the simulation's uniform time
grid, through the same error chain (Titterton & Weston, "Strapdown Inertial Navigation
Technology", 2nd ed., sec. 4.2 and 8.2 for the IMU error model)::

    y = diag(1 + s) C_mis x + b(t)         scale-factor error s, misalignment C_mis
                                           (small rotation exp([m x])), bias b (fixed +
                                           seeded turn-on part + in-run random walk,
                                           Var[b(t) - b(0)] = bias_walk^2 t; IEEE Std
                                           952-1997 "rate random walk")
    y <- anti-alias low-pass               Butterworth of the given order and cutoff,
                                           discretised at the input rate (bilinear),
                                           started in steady state at the first value
    y_k = y(t_k - delay)                   sampled at t_k = t_0 + k / rate, linear
                                           interpolation, the first value held before t_0
    y_k <- y_k + sigma n_k                 white noise, seeded
    y_k <- clip(y_k, -range, range)        saturation
    y_k <- LSB round(y_k / LSB)            quantisation, LSB = 2 range / 2^bits

True signals:

* gyro: the fuselage angular velocity omega [rad/s] (body axes);
* accelerometer at lever arm r from the reference point (rigid-body kinematics, e.g.
  Titterton & Weston eq. 12.10; Grauer & Hubbard ch. 3 lever-arm correction)::

      f = a_ref + omega_dot x r + omega x (omega x r) - C_bn g_ned,  g_ned = (0, 0, g)

  so that at rest and level f_z = -9.81 m/s^2 (DESIGN.md);
* magnetometer: ``C_bn B_ned`` [T];
* wing angle: the mean (or one) of the two wing joint angles [rad].
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np
from scipy import signal

from ornithopter.aero._params import ParamReader
from ornithopter.errors import ModelError, VehicleError
from ornithopter.vehicle.model import Vehicle

__all__ = [
    "G0",
    "SENSOR_KINDS",
    "ChannelSpec",
    "ImuSpec",
    "MagnetometerSpec",
    "SensorChannel",
    "SensorReadings",
    "WingAngleSpec",
    "apply_channel",
    "measure",
    "specific_force",
    "validate_sensors",
]

G0 = 9.80665
SENSOR_KINDS = ("imu", "magnetometer", "wing_angle")


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _rotvec_dcm(rv: np.ndarray) -> np.ndarray:
    th = float(np.linalg.norm(rv))
    if th < 1e-15:
        return np.eye(3)
    k = _skew(np.asarray(rv) / th)
    return np.eye(3) + np.sin(th) * k + (1.0 - np.cos(th)) * k @ k


def _dcm_nb(q: np.ndarray) -> np.ndarray:
    """C_nb (N, 3, 3) of scalar-first Hamilton quaternions q_nb (DESIGN.md)."""
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    q0, q1, q2, q3 = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([
        np.stack([1 - 2 * (q2**2 + q3**2), 2 * (q1 * q2 - q0 * q3), 2 * (q1 * q3 + q0 * q2)], -1),
        np.stack([2 * (q1 * q2 + q0 * q3), 1 - 2 * (q1**2 + q3**2), 2 * (q2 * q3 - q0 * q1)], -1),
        np.stack([2 * (q1 * q3 - q0 * q2), 2 * (q2 * q3 + q0 * q1), 1 - 2 * (q1**2 + q2**2)], -1),
    ], -2)


def specific_force(accel: np.ndarray, omega: np.ndarray, omega_dot: np.ndarray,
                   quat: np.ndarray, lever_arm: np.ndarray, *,
                   gravity: float = G0) -> np.ndarray:
    """Specific force [m/s^2] at a point fixed on the fuselage, fuselage axes.

    Parameters
    ----------
    accel : (N, 3)
        Inertial acceleration of the reference point in body axes [m/s^2]
        (``v_dot + omega x v`` with v the body-axis velocity).
    omega, omega_dot : (N, 3)
        Angular velocity [rad/s] and its derivative [rad/s^2], body axes.
    quat : (N, 4)
        Attitude q_nb (scalar first, body -> NED).
    lever_arm : (3,)
        Sensor location relative to the reference point, body axes [m].
    gravity : float
        [m/s^2].

    Returns
    -------
    (N, 3)
        ``a + omega_dot x r + omega x (omega x r) - C_bn (0, 0, g)`` (module docstring).
    """
    a = np.atleast_2d(np.asarray(accel, float))
    w = np.atleast_2d(np.asarray(omega, float))
    wd = np.atleast_2d(np.asarray(omega_dot, float))
    q = np.atleast_2d(np.asarray(quat, float))
    r = np.asarray(lever_arm, float)
    if r.shape != (3,) or a.shape[-1] != 3 or w.shape != a.shape or wd.shape != a.shape \
            or q.shape != (a.shape[0], 4):
        raise ModelError("accel, omega, omega_dot must be (N, 3), quat (N, 4), lever_arm (3,)")
    c_nb = _dcm_nb(q)
    g_b = np.einsum("nji,j->ni", c_nb, np.array([0.0, 0.0, gravity]))
    return a + np.cross(wd, r) + np.cross(w, np.cross(w, r)) - g_b


@dataclass(frozen=True)
class ChannelSpec:
    """Error model of one sensor axis group (see the module docstring).

    Attributes
    ----------
    rate : float
        Output sample rate [Hz].
    range : float
        Full scale +-range [unit]; saturation.
    bits : int
        Resolution; 0 means no quantisation.
    noise : float
        White noise 1-sigma per sample [unit].
    bias : float or (k,)
        Fixed bias [unit].
    bias_std : float
        1-sigma of the random turn-on bias drawn per seed [unit].
    scale_factor : float or (k,)
        Scale-factor errors [-].
    misalignment : (3,)
        Mounting misalignment rotation vector [rad] (3-axis sensors).
    bias_walk : float
        In-run bias random walk [unit / sqrt(s)].
    cutoff : float
        Anti-alias cutoff [Hz]; 0 disables the filter.
    order : int
        Butterworth order.
    delay : float
        Transport delay [s].
    """

    rate: float
    range: float
    bits: int = 16
    noise: float = 0.0
    bias: np.ndarray | float = 0.0
    bias_std: float = 0.0
    scale_factor: np.ndarray | float = 0.0
    misalignment: np.ndarray = field(default_factory=lambda: np.zeros(3))
    bias_walk: float = 0.0
    cutoff: float = 0.0
    order: int = 2
    delay: float = 0.0


@dataclass(frozen=True)
class ImuSpec:
    """Gyro + accelerometer at ``location`` [m] (fuselage axes).

    Attributes
    ----------
    name : str
        Sensor name.
    location : numpy.ndarray, shape (3,)
        IMU location in fuselage axes [m].
    gyro, accel : ChannelSpec
        Gyro [rad/s] and accelerometer [m/s^2] error models.
    """

    name: str
    location: np.ndarray
    gyro: ChannelSpec
    accel: ChannelSpec


@dataclass(frozen=True)
class MagnetometerSpec:
    """Magnetometer: earth field ``field_ned`` [T] and its error model.

    Attributes
    ----------
    name : str
        Sensor name.
    field_ned : numpy.ndarray, shape (3,)
        Earth field, NED [T].
    channel : ChannelSpec
        Error model.
    """

    name: str
    field_ned: np.ndarray
    channel: ChannelSpec


@dataclass(frozen=True)
class WingAngleSpec:
    """Wing-angle sensor: ``measure`` is "mean", "right" or "left"; range (lo, hi) [rad].

    Attributes
    ----------
    name : str
        Sensor name.
    measure : {"mean", "right", "left"}
        Which wing angle is measured.
    channel : ChannelSpec
        Error model.
    lower, upper : float
        Measurement range [rad].
    """

    name: str
    measure: str
    channel: ChannelSpec
    lower: float
    upper: float


@dataclass(frozen=True)
class SensorChannel:
    """One sampled sensor output: times ``t`` (M,) [s] and ``values`` (M, k).

    Attributes
    ----------
    t : numpy.ndarray, shape (M,)
        Sample times [s].
    values : numpy.ndarray, shape (M, k)
        Sampled values [unit].
    names : tuple of str
        Channel names of the columns.
    unit : str
        Unit of the values.
    """

    t: np.ndarray
    values: np.ndarray
    names: tuple[str, ...]
    unit: str


@dataclass(frozen=True)
class SensorReadings:
    """All sensor outputs of a trajectory, by sensor name (read-only mapping).

    Attributes
    ----------
    sensors : mapping of str to SensorChannel
        Outputs by sensor name.
    """

    sensors: Mapping[str, SensorChannel]

    def channel(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(t, values) of the log channel ``name``, e.g. ``"acc_z"`` or ``"wing_angle_meas"``."""
        for ch in self.sensors.values():
            if name in ch.names:
                return ch.t, ch.values[:, ch.names.index(name)]
        raise KeyError(name)


def _check_grid(t: np.ndarray) -> float:
    t = np.asarray(t, float)
    if t.ndim != 1 or t.size < 2 or not np.all(np.isfinite(t)):
        raise ModelError("t must be a finite 1-D array of at least 2 times")
    d = np.diff(t)
    if np.any(d <= 0):
        raise ModelError("t must be strictly increasing")
    dt = float(np.mean(d))
    if np.max(np.abs(d - dt)) > 1e-6 * dt + 1e-12:
        raise ModelError("t must be uniform (sensors filter on the simulation grid); "
                         f"spacing varies by {np.max(np.abs(d - dt)):.3g} s")
    return dt


def apply_channel(t: np.ndarray, x: np.ndarray, spec: ChannelSpec, *,
                  rng: np.random.Generator, lower: float | None = None,
                  upper: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Pass a true signal through a channel's error chain.

    Parameters
    ----------
    t : (N,)
        Uniform time grid [s].
    x : (N, k)
        True signal.
    spec : ChannelSpec
    rng : numpy.random.Generator
        Randomness (turn-on bias, noise).
    lower, upper : float, optional
        Asymmetric range (instead of +-spec.range), e.g. a wing-angle sensor.

    Returns
    -------
    t_s : (M,)
        Sample times [s].
    y : (M, k)
        Measurements.
    """
    dt = _check_grid(t)
    x = np.asarray(x, float)
    if x.ndim == 1:
        x = x[:, None]
    n, k = x.shape
    if n != t.size:
        raise ModelError("signal and time grid differ in length")
    y = x
    if k == 3:
        y = y @ _rotvec_dcm(np.asarray(spec.misalignment, float)).T
    sf = np.broadcast_to(np.asarray(spec.scale_factor, float), (k,))
    bias = np.broadcast_to(np.asarray(spec.bias, float), (k,))
    turn_on = spec.bias_std * rng.standard_normal(k) if spec.bias_std > 0 else np.zeros(k)
    y = y * (1.0 + sf) + bias + turn_on
    if spec.bias_walk > 0:
        steps = spec.bias_walk * np.sqrt(dt) * rng.standard_normal((n - 1, k))
        y = y + np.concatenate([np.zeros((1, k)), np.cumsum(steps, axis=0)])
    fs = 1.0 / dt
    if spec.cutoff > 0:
        if spec.cutoff >= 0.5 * fs:
            raise ModelError(f"anti-alias cutoff {spec.cutoff} Hz must be below the input "
                             f"Nyquist frequency {0.5 * fs} Hz")
        sos = signal.butter(spec.order, spec.cutoff, fs=fs, output="sos")
        zi = signal.sosfilt_zi(sos)
        y = np.stack([signal.sosfilt(sos, y[:, i], zi=zi * y[0, i])[0] for i in range(k)], 1)
    if spec.rate <= 0 or spec.rate > fs * (1 + 1e-9):
        raise ModelError(f"sample rate {spec.rate} Hz must be positive and at most the "
                         f"simulation rate {fs:.6g} Hz")
    m = int(np.floor((t[-1] - t[0]) * spec.rate * (1 + 1e-12))) + 1
    ts = t[0] + np.arange(m) / spec.rate
    te = np.clip(ts - spec.delay, t[0], t[-1])
    ys = np.stack([np.interp(te, t, y[:, i]) for i in range(k)], 1)
    if spec.noise > 0:
        ys = ys + spec.noise * rng.standard_normal(ys.shape)
    lo = -spec.range if lower is None else lower
    hi = spec.range if upper is None else upper
    ys = np.clip(ys, lo, hi)
    if spec.bits > 0:
        lsb = (hi - lo) / 2.0**spec.bits
        ys = np.clip(np.round(ys / lsb) * lsb, lo, hi)
    return ts, ys


SensorSpec = ImuSpec | MagnetometerSpec | WingAngleSpec


def measure(sensors: Sequence[SensorSpec], *, t: np.ndarray, quat: np.ndarray,
            omega: np.ndarray, omega_dot: np.ndarray | None = None,
            accel: np.ndarray | None = None, wing_angle_right: np.ndarray | None = None,
            wing_angle_left: np.ndarray | None = None,
            seed: int | np.random.Generator) -> SensorReadings:
    """Apply sensors to a trajectory sampled on a uniform grid.

    Parameters
    ----------
    sensors : sequence of ImuSpec / MagnetometerSpec / WingAngleSpec
        e.g. ``validate_sensors(vehicle)``.
    t : (N,)
        Uniform time grid [s].
    quat : (N, 4)
        Attitude q_nb.
    omega : (N, 3)
        Fuselage angular velocity [rad/s], body axes.
    omega_dot : (N, 3), optional
        Its derivative [rad/s^2] (default: central differences of omega).
    accel : (N, 3), optional
        Inertial acceleration of the reference point in body axes [m/s^2] (needed by an IMU).
    wing_angle_right, wing_angle_left : (N,), optional
        Wing joint angles [rad] (needed by a wing-angle sensor).
    seed : int or numpy.random.Generator
        One stream for all sensors, consumed in the order given.

    Returns
    -------
    SensorReadings
        Channels ``gyro_x/y/z`` [rad/s], ``acc_x/y/z`` [m/s^2], ``mag_x/y/z`` [T],
        ``wing_angle_meas`` [rad] (DESIGN.md FlightLog names).
    """
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    t = np.asarray(t, float)
    dt = _check_grid(t)
    q = np.asarray(quat, float)
    w = np.asarray(omega, float)
    if q.shape != (t.size, 4) or w.shape != (t.size, 3):
        raise ModelError("quat must be (N, 4) and omega (N, 3) on the time grid")
    wd = np.gradient(w, dt, axis=0) if omega_dot is None else np.asarray(omega_dot, float)
    out: dict[str, SensorChannel] = {}
    multi = sum(isinstance(s, ImuSpec) for s in sensors) > 1
    for s in sensors:
        if isinstance(s, ImuSpec):
            if accel is None:
                raise ModelError(f"sensor {s.name!r} needs accel")
            f = specific_force(accel, w, wd, q, s.location)
            tg, g = apply_channel(t, w, s.gyro, rng=rng)
            ta, a = apply_channel(t, f, s.accel, rng=rng)
            sfx = f"_{s.name}" if multi else ""
            out[f"{s.name}.gyro"] = SensorChannel(tg, g, tuple(f"gyro_{c}{sfx}" for c in "xyz"),
                                                  "rad/s")
            out[f"{s.name}.accel"] = SensorChannel(ta, a, tuple(f"acc_{c}{sfx}" for c in "xyz"),
                                                   "m/s^2")
        elif isinstance(s, MagnetometerSpec):
            b = np.einsum("nji,j->ni", _dcm_nb(q), s.field_ned)
            tm, mm = apply_channel(t, b, s.channel, rng=rng)
            out[s.name] = SensorChannel(tm, mm, ("mag_x", "mag_y", "mag_z"), "T")
        elif isinstance(s, WingAngleSpec):
            if wing_angle_right is None or wing_angle_left is None:
                raise ModelError(f"sensor {s.name!r} needs wing_angle_right and wing_angle_left")
            wr = np.asarray(wing_angle_right, float)
            wl = np.asarray(wing_angle_left, float)
            x = {"mean": 0.5 * (wr + wl), "right": wr, "left": wl}[s.measure]
            tw, yw = apply_channel(t, x, s.channel, rng=rng, lower=s.lower, upper=s.upper)
            out[s.name] = SensorChannel(tw, yw, ("wing_angle_meas",), "rad")
        else:
            raise ModelError(f"not a sensor spec: {s!r}")
    return SensorReadings(MappingProxyType(out))


def _channel(rd: ParamReader, prefix: str, *, rate: float, delay: float, cutoff: float,
             misalignment: np.ndarray, k: int, rng_range: float | None = None) -> ChannelSpec:
    p = f"{prefix}_" if prefix else ""
    if rng_range is None:
        rg = rd.float(f"{p}range", lo=0.0, lo_open=True)
    else:
        rg = rng_range
    bias = rd.array(f"{p}bias", (3,), (0.0, 0.0, 0.0)) if k == 3 else \
        np.array([rd.float(f"{p}bias", 0.0)])
    sf = rd.array(f"{p}scale_factor", (3,), (0.0, 0.0, 0.0)) if k == 3 else \
        np.array([rd.float(f"{p}scale_factor", 0.0, lo=-0.5, hi=0.5)])
    return ChannelSpec(
        rate=rate, range=rg, bits=rd.int(f"{p}bits", 16, lo=0),
        noise=rd.float(f"{p}noise", 0.0, lo=0.0), bias=bias,
        bias_std=rd.float(f"{p}bias_std", 0.0, lo=0.0), scale_factor=sf,
        bias_walk=rd.float(f"{p}bias_walk", 0.0, lo=0.0),
        misalignment=misalignment, cutoff=cutoff, order=2, delay=delay)


def validate_sensors(vehicle: Vehicle) -> tuple[SensorSpec, ...]:
    """Validate the vehicle's ``[[sensors]]`` and return their specs (in file order).

    Kinds and parameters (units in brackets; see the default vehicle file):
    ``imu``: ``location`` (3,) [m], ``misalignment`` (3,) [rad], ``rate`` [Hz], ``delay``
    [s], ``cutoff`` [Hz], ``gyro_range`` [rad/s], ``gyro_bits``, ``gyro_noise``,
    ``gyro_bias`` (3,), ``gyro_bias_std``, ``gyro_bias_walk`` [rad/s/sqrt(s)],
    ``gyro_scale_factor`` (3,), and the same
    ``accel_*`` [m/s^2]. ``magnetometer``: ``field_ned`` (3,) [T], ``misalignment``,
    ``rate``, ``delay``, ``cutoff``, ``range``, ``bits``, ``noise``, ``bias`` (3,),
    ``bias_std``, ``scale_factor`` (3,). ``wing_angle``: ``measure`` ("mean", "right",
    "left"), ``rate``, ``delay``, ``cutoff``, ``range`` (lo, hi) [rad], ``bits``, ``noise``,
    ``bias``, ``bias_std``, ``scale_factor``.

    Raises
    ------
    VehicleError
        Naming the file and field, e.g. ``sensors[0].gyro_range``.

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle whose ``sensors`` are checked.
    """
    src = vehicle.source or None
    out = []
    for i, s in enumerate(vehicle.sensors):
        rd = ParamReader({k: v for k, v in s.params.items() if k not in ("name", "kind")},
                         file=src, prefix=f"sensors[{i}]")
        if s.kind not in SENSOR_KINDS:
            raise VehicleError(f"unknown sensor kind {s.kind!r} (known: "
                               f"{', '.join(SENSOR_KINDS)})", file=src,
                               field=f"sensors[{i}].kind")
        rate = rd.float("rate", lo=0.0, lo_open=True)
        delay = rd.float("delay", 0.0, lo=0.0)
        cutoff = rd.float("cutoff", 0.0, lo=0.0)
        if s.kind == "imu":
            loc = rd.array("location", (3,))
            mis = rd.array("misalignment", (3,), (0.0, 0.0, 0.0))
            gyro = _channel(rd, "gyro", rate=rate, delay=delay, cutoff=cutoff,
                            misalignment=mis, k=3)
            acc = _channel(rd, "accel", rate=rate, delay=delay, cutoff=cutoff,
                           misalignment=mis, k=3)
            rd.finish()
            out.append(ImuSpec(s.name, loc, gyro, acc))
        elif s.kind == "magnetometer":
            fld = rd.array("field_ned", (3,))
            if not 1e-6 < np.linalg.norm(fld) < 1e-3:
                raise rd.fail("field_ned", "must be in tesla (earth: about 2.5e-5 to 6.5e-5 T)")
            mis = rd.array("misalignment", (3,), (0.0, 0.0, 0.0))
            ch = _channel(rd, "", rate=rate, delay=delay, cutoff=cutoff, misalignment=mis, k=3)
            rd.finish()
            out.append(MagnetometerSpec(s.name, fld, ch))
        else:
            meas = rd.str("measure", "mean", choices=("mean", "right", "left"))
            rg = rd.array("range", (2,))
            if rg[1] <= rg[0]:
                raise rd.fail("range", "must be (lower, upper) with lower < upper")
            ch = _channel(rd, "", rate=rate, delay=delay, cutoff=cutoff,
                          misalignment=np.zeros(3), k=1, rng_range=float(max(abs(rg))))
            rd.finish()
            out.append(WingAngleSpec(s.name, meas, ch, float(rg[0]), float(rg[1])))
    return tuple(out)
