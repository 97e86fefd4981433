"""Driving manoeuvres: steering and wheel speeds for the full vehicle, each step.

A manoeuvre is asked once per step for the road-wheel steering angle (rad, + =
left) and fills the circumferential speed of the four wheels (m/s, FL, FR, RL,
RR), the vehicle model's inputs, like the paper's logged hand-wheel angle and
wheel speeds. Where a speed is *held* a PI speed controller sets the slip of the
driven (rear) wheels, or of all four when braking; the other wheels roll freely.

* :class:`StepSteer`: ISO 7401 style, a steering ramp at constant speed.
* :class:`ConstantRadius`: a yaw-rate (path-curvature) follower on a circle.
* :class:`SineSteer`: a sinusoidal steering input at constant speed.
* :class:`RecordedDrive`: steering and wheel speeds replayed from arrays (a CSV
  log is read by :mod:`learig.plant_rt.manoeuvre_io`, outside the physics).
* :class:`PathDrive` with :func:`synthetic_b_road_drive`: a seeded winding road,
  curvature and a speed profile, followed by a simple driver.

:data:`MANOEUVRES` maps a name to its class, for sequence files.
I/O-free.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from numpy.typing import NDArray

from learig import numerics as nm
from learig.errors import ParameterError
from learig.plant_rt.physics.vehicle import IR, IS, IU, OUT_VX_WHEEL, FullVehicle

Array = NDArray[np.float64]


@dataclass
class SpeedHold:
    """PI speed controller acting on wheel slip.

    With ``all_wheel`` (the default) the same slip goes to all four wheels, as when
    a model driven by measured wheel speeds holds them at the test speed; otherwise
    the rear wheels drive (the XJ is rear-wheel drive) and all four brake.

    Parameters
    ----------
    kp : float
        Slip per unit speed error, s/m.
    ki : float
        Slip per unit integrated speed error, 1/m.
    max_slip : float
        Limit on the commanded slip, -.
    all_wheel : bool
        Slip on all four wheels (True) or rear drive and four-wheel braking.
    """

    kp: float = 0.02
    ki: float = 0.02
    max_slip: float = 0.15
    all_wheel: bool = True
    _integral: float = 0.0

    def reset(self) -> None:
        """Zero the integrator."""
        self._integral = 0.0

    def wheel_speeds(self, target: float, car: FullVehicle, dt: float, out: Array) -> None:
        """Fill ``out`` (4,) with the wheel speeds that drive towards ``target`` (m/s)."""
        err = target - car.x.item(IU)
        self._integral += err * dt
        slip = self.kp * err + self.ki * self._integral
        if slip > self.max_slip:
            slip = self.max_slip
            self._integral -= err * dt  # anti-windup
        elif slip < -self.max_slip:
            slip = -self.max_slip
            self._integral -= err * dt
        # rear drive: the front wheels roll freely (times 1.0, exact)
        front = 1.0 if (slip >= 0.0 and not self.all_wheel) else 1.0 + slip
        _slipped_speeds(car.aux, front, 1.0 + slip, out)


@njit(cache=True)
def _slipped_speeds(aux: Array, front: float, rear: float, out: Array) -> None:
    """``out``: the wheel centres' forward speeds (from the vehicle's outputs ``aux``)
    times ``front`` (FL, FR) and ``rear`` (RL, RR): one call, as this runs every step."""
    for i in range(4):
        out[i] = aux[OUT_VX_WHEEL + i] * (front if i < 2 else rear)


@dataclass
class StepSteer:
    """Step steer (ISO 7401 style): steering ramp to ``steer`` and hold, speed held.

    Parameters
    ----------
    speed : float
        Speed, m/s.
    steer : float
        Road-wheel angle reached, rad.
    start : float
        Time the ramp starts, s.
    ramp_time : float
        Duration of the ramp, s (ISO 7401: 0.1 s to 0.2 s rise).
    duration : float
        Length of the manoeuvre, s.
    """

    speed: float
    steer: float
    start: float = 0.5
    ramp_time: float = 0.15
    duration: float = 5.0
    hold: SpeedHold = field(default_factory=SpeedHold)

    @property
    def initial_speed(self) -> float:
        """Speed at the start, m/s."""
        return self.speed

    def steering(self, t: float) -> float:
        """Road-wheel angle at time ``t``, rad."""
        if t <= self.start:
            return 0.0
        if t >= self.start + self.ramp_time:
            return self.steer
        return self.steer * (t - self.start) / self.ramp_time

    def controls(self, t: float, car: FullVehicle, wheel_speed: Array) -> float:
        """Steering (rad) for this step; fills ``wheel_speed`` (m/s)."""
        self.hold.wheel_speeds(self.speed, car, car.dt, wheel_speed)
        return self.steering(t)


@dataclass
class SineSteer:
    """Sinusoidal steering at constant speed.

    Parameters
    ----------
    speed : float
        Speed, m/s.
    amplitude : float
        Road-wheel angle amplitude, rad.
    frequency : float
        Hz.
    start : float
        Time the sine starts, s.
    cycles : float
        Number of periods.
    """

    speed: float
    amplitude: float
    frequency: float
    start: float = 0.5
    cycles: float = 3.0
    hold: SpeedHold = field(default_factory=SpeedHold)

    @property
    def initial_speed(self) -> float:
        """Speed at the start, m/s."""
        return self.speed

    @property
    def duration(self) -> float:
        """Length of the manoeuvre, s (one second after the last period)."""
        return self.start + self.cycles / self.frequency + 1.0

    def controls(self, t: float, car: FullVehicle, wheel_speed: Array) -> float:
        """Steering (rad) for this step; fills ``wheel_speed`` (m/s)."""
        self.hold.wheel_speeds(self.speed, car, car.dt, wheel_speed)
        tau = t - self.start
        if tau <= 0.0 or tau >= self.cycles / self.frequency:
            return 0.0
        return self.amplitude * nm.sin(2.0 * math.pi * self.frequency * tau)


@dataclass
class ConstantRadius:
    """Drive round a circle of ``radius`` at ``speed`` (plus an optional slow ramp).

    The driver steers with the kinematic angle ``l / R`` plus a PI correction on the
    yaw-rate error ``u / R - r``.

    Parameters
    ----------
    radius : float
        m (+ = left turn).
    speed : float
        Speed at the start, m/s.
    acceleration : float
        Slow speed ramp, m/s^2 (0: constant speed).
    duration : float
        s.
    wheelbase : float
        m, for the kinematic steering angle.
    kp, ki : float
        Yaw-rate PI gains, rad/(rad/s) and rad/rad.
    """

    radius: float
    speed: float
    acceleration: float = 0.0
    duration: float = 10.0
    wheelbase: float = 3.03
    kp: float = 0.3
    ki: float = 1.5
    hold: SpeedHold = field(default_factory=SpeedHold)
    _integral: float = 0.0

    @property
    def initial_speed(self) -> float:
        """Speed at the start, m/s."""
        return self.speed

    def controls(self, t: float, car: FullVehicle, wheel_speed: Array) -> float:
        """Steering (rad) for this step; fills ``wheel_speed`` (m/s)."""
        self.hold.wheel_speeds(self.speed + self.acceleration * t, car, car.dt, wheel_speed)
        u, r = float(car.x[IU]), float(car.x[IR])
        err = u / self.radius - r
        self._integral += err * car.dt
        return self.wheelbase / self.radius + self.kp * err + self.ki * self._integral


@dataclass
class RecordedDrive:
    """Steering and wheel speeds replayed from a log (the paper's test-vehicle inputs).

    Parameters
    ----------
    time : ndarray
        Strictly increasing, s.
    steer : ndarray
        Road-wheel angle, rad (hand-wheel angle divided by the steering ratio).
    wheel_speeds : ndarray, (n, 4)
        Circumferential wheel speeds FL, FR, RL, RR, m/s.
    source : str
        Where the log came from, for messages.
    """

    time: Array
    steer: Array
    wheel_speeds: Array
    source: str = "<arrays>"

    def __post_init__(self) -> None:
        t = np.asarray(self.time, dtype=float)
        d = np.asarray(self.steer, dtype=float)
        w = np.asarray(self.wheel_speeds, dtype=float)
        if t.ndim != 1 or t.size < 2:
            raise ParameterError(self.source, "time_s", "need at least 2 samples")
        if d.shape != t.shape or w.shape != (t.size, 4):
            raise ParameterError(self.source, "columns", "steering and 4 wheel speeds per row")
        if np.any(np.diff(t) <= 0):
            row = int(np.flatnonzero(np.diff(t) <= 0)[0]) + 2
            raise ParameterError(self.source, "time_s", f"not strictly increasing at row {row}")
        for name, arr in (("time_s", t), ("steer_rad", d), ("wheel_speed", w)):
            if not np.all(np.isfinite(arr)):
                raise ParameterError(self.source, name, "not finite")
        self.time, self.steer, self.wheel_speeds = t - t[0], d, w

    @property
    def initial_speed(self) -> float:
        """Mean of the first wheel speeds, m/s."""
        return float(np.mean(self.wheel_speeds[0]))

    @property
    def duration(self) -> float:
        """Length of the log, s."""
        return float(self.time[-1])

    def controls(self, t: float, car: FullVehicle, wheel_speed: Array) -> float:
        """Steering (rad) for this step; fills ``wheel_speed`` (m/s)."""
        k = int(np.searchsorted(self.time, t, side="right")) - 1
        k = min(max(k, 0), self.time.size - 2)
        f = (t - self.time[k]) / (self.time[k + 1] - self.time[k])
        f = min(max(f, 0.0), 1.0)
        wheel_speed[:] = self.wheel_speeds[k] + f * (self.wheel_speeds[k + 1]
                                                       - self.wheel_speeds[k])
        return float(self.steer[k] + f * (self.steer[k + 1] - self.steer[k]))


@dataclass
class PathDrive:
    """A road given as curvature and target speed over distance, with a simple driver.

    The driver steers ``l kappa + K u^2 kappa`` (kinematic plus an understeer
    allowance) with a PI correction on the yaw-rate error ``u kappa - r``, and holds
    the target speed with :class:`SpeedHold`.

    Parameters
    ----------
    distance : ndarray
        Uniform grid, m.
    curvature : ndarray
        Path curvature, 1/m (+ = left).
    speed : ndarray
        Target speed, m/s.
    wheelbase : float
        m.
    understeer : float
        Understeer allowance ``K`` of the feed-forward, rad/(m/s^2).
    """

    distance: Array
    curvature: Array
    speed: Array
    wheelbase: float = 3.03
    understeer: float = 0.002
    kp: float = 0.3
    ki: float = 1.0
    description: str = ""
    hold: SpeedHold = field(default_factory=SpeedHold)
    _integral: float = 0.0

    @property
    def initial_speed(self) -> float:
        """Target speed at the start, m/s."""
        return float(self.speed[0])

    @property
    def duration(self) -> float:
        """Time to drive the whole path at the target speed, s."""
        ds = np.diff(self.distance)
        v = 0.5 * (self.speed[1:] + self.speed[:-1])
        return float(np.sum(ds / v))

    @property
    def mean_speed(self) -> float:
        """Time-mean target speed, m/s."""
        return float((self.distance[-1] - self.distance[0]) / self.duration)

    def controls(self, t: float, car: FullVehicle, wheel_speed: Array) -> float:
        """Steering (rad) for this step; fills ``wheel_speed`` (m/s)."""
        s = float(car.x[IS])
        kappa = float(np.interp(s, self.distance, self.curvature))
        target = float(np.interp(s, self.distance, self.speed))
        self.hold.wheel_speeds(target, car, car.dt, wheel_speed)
        u, r = float(car.x[IU]), float(car.x[IR])
        err = u * kappa - r
        self._integral += err * car.dt
        return (self.wheelbase + self.understeer * u * u) * kappa + self.kp * err \
            + self.ki * self._integral


def _time_of(distance: Array, speed: Array) -> float:
    ds = np.diff(distance)
    return float(np.sum(ds / (0.5 * (speed[1:] + speed[:-1]))))


def synthetic_b_road_drive(
    duration: float = 120.0,
    mean_speed: float = 22.0,
    seed: int = 1,
    *,
    ds: float = 1.0,
    lateral_accel: float = 4.0,
    longitudinal_accel: float = 2.0,
    wheelbase: float = 3.03,
) -> PathDrive:
    """A seeded winding B road, driven at a time-mean speed of ``mean_speed``.

    Straights of 40 to 250 m alternate with left and right corners of 50 to 250 m
    radius turning 20 to 110 degrees, joined by 30 m curvature transitions. The
    speed is the lesser of a cruise speed and ``sqrt(a_y / kappa)`` in the corners,
    limited to ``±longitudinal_accel``; the cruise speed is chosen so that the
    time-mean speed is ``mean_speed`` (the paper's drive: 22 m/s, "a good mix of
    tight and open corners").

    Parameters
    ----------
    duration : float
        Approximate length of the drive, s.
    mean_speed : float
        Time-mean speed, m/s.
    seed : int
        Seed of the layout.
    ds : float
        Grid spacing, m.
    lateral_accel : float
        Lateral acceleration the driver accepts in corners, m/s^2.
    longitudinal_accel : float
        Acceleration and braking limit, m/s^2.
    wheelbase : float
        m, for the driver's feed-forward.
    """
    if duration <= 0 or mean_speed <= 0:
        raise ParameterError("drive", "duration", "duration and mean speed must be positive")
    rng = np.random.default_rng(seed)
    length = 1.3 * mean_speed * duration + 300.0
    pieces: list[Array] = [np.zeros(int(60 / ds))]  # start straight, settle
    total = pieces[0].size * ds
    side = 1.0 if rng.uniform() < 0.5 else -1.0
    while total < length:
        straight = rng.uniform(40.0, 250.0)
        radius = rng.uniform(50.0, 250.0)
        angle = math.radians(rng.uniform(20.0, 110.0))
        side = -side if rng.uniform() < 0.7 else side
        pieces.append(np.zeros(int(straight / ds)))
        pieces.append(np.full(max(int(radius * angle / ds), 1), side / radius))
        total += straight + radius * angle
    kappa = np.concatenate(pieces)
    # Clothoid-like transitions: a 30 m moving average of the curvature.
    n_avg = max(int(30.0 / ds), 1)
    kappa = np.convolve(kappa, np.ones(n_avg) / n_avg, mode="same")
    s = np.arange(kappa.size) * ds
    limit = np.sqrt(lateral_accel / np.maximum(np.abs(kappa), 1e-9))

    def profile(cruise: float) -> Array:
        v = np.minimum(limit, cruise)
        v[0] = min(v[0], cruise)
        for i in range(1, v.size):  # acceleration limit, forward
            v[i] = min(v[i], math.sqrt(v[i - 1] * v[i - 1] + 2 * longitudinal_accel * ds))
        for i in range(v.size - 2, -1, -1):  # braking limit, backward
            v[i] = min(v[i], math.sqrt(v[i + 1] * v[i + 1] + 2 * longitudinal_accel * ds))
        return v

    lo, hi = mean_speed, 3.0 * mean_speed
    for _ in range(40):  # bisection on the cruise speed
        mid = 0.5 * (lo + hi)
        v = profile(mid)
        if s[-1] / _time_of(s, v) < mean_speed:
            lo = mid
        else:
            hi = mid
    v = profile(hi)
    # Keep the part that takes about `duration` at the target speed.
    t_cum = np.concatenate([[0.0], np.cumsum(np.diff(s) / (0.5 * (v[1:] + v[:-1])))])
    keep = int(np.searchsorted(t_cum, duration)) + 1
    return PathDrive(
        distance=s[:keep], curvature=kappa[:keep], speed=v[:keep], wheelbase=wheelbase,
        description=f"synthetic B-road drive, seed {seed}, mean {mean_speed:g} m/s, "
                    f"{duration:g} s",
    )


#: Manoeuvre name -> class, for sequence files.
MANOEUVRES: dict[str, type] = {
    "step_steer": StepSteer,
    "sine_steer": SineSteer,
    "constant_radius": ConstantRadius,
    "recorded_drive": RecordedDrive,
    "path_drive": PathDrive,
}


def make_manoeuvre(name: str, **kwargs: object) -> object:
    """Build a registered manoeuvre by name.

    Raises
    ------
    ParameterError
        For an unknown name; the message lists the known ones.
    """
    try:
        cls = MANOEUVRES[name]
    except KeyError:
        raise ParameterError("manoeuvre", "name",
                             f"unknown manoeuvre {name!r}; known: {sorted(MANOEUVRES)}") from None
    return cls(**kwargs)
