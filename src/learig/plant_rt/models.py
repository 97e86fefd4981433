"""The vehicle models the plant loop can run, behind one interface.

``four_corner``
    Four independent quarter cars (:mod:`learig.plant_rt.physics.four_corner`):
    ride on a straight road, cheap.
``full_vehicle``
    The full vehicle of the paper's section 3.2
    (:mod:`learig.plant_rt.physics.vehicle`) with the fitted tyres, driven by
    a manoeuvre (straight at a held speed by default; step steer, constant
    radius, sine steer, a recorded or synthetic drive).

Both provide what :class:`learig.plant_rt.loop.VehicleModel` asks:
``step(forces)``, ``signals()``, ``body()``, ``set_passive()``, ``set_road()``
and a ``speed``. Not I/O-free (the full vehicle loads the tyre fit), so it
sits beside the physics rather than in it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from learig.calibration.tyre_fit import TyreFit, load_fit
from learig.errors import ConfigError
from learig.plant_rt.params import ParamSet
from learig.plant_rt.physics import vehicle as vh
from learig.plant_rt.physics.four_corner import (
    N_SNAP,
    SNAP_BODY_ACCEL,
    SNAP_HEAVE,
    SNAP_LAT_ACCEL,
    SNAP_LONG_ACCEL,
    SNAP_PITCH,
    SNAP_ROLL,
    SNAP_ROLL_RATE,
    SNAP_SPEED,
    SNAP_WHEEL_ACCEL,
    SNAP_X1,
    SNAP_X2,
    SNAP_X2_DOT,
    SNAP_X3,
    SNAP_X4,
    SNAP_YAW_RATE,
    BodyMotion,
    CornerSignals,
    FourCornerModel,
    body_motion,
)
from learig.plant_rt.physics.manoeuvres import SpeedHold, make_manoeuvre
from learig.plant_rt.physics.road import RoadProfile


@dataclass
class Straight:
    """Drive straight ahead at a held speed (the default manoeuvre)."""

    speed: float
    hold: SpeedHold = field(default_factory=SpeedHold)

    @property
    def initial_speed(self) -> float:
        """Speed at the start, m/s."""
        return self.speed

    def controls(self, t: float, car: vh.FullVehicle, wheel_speed: np.ndarray) -> float:
        """No steering; fills ``wheel_speed`` (m/s) to hold :attr:`speed`."""
        self.hold.wheel_speeds(self.speed, car, car.dt, wheel_speed)
        return 0.0


@njit(cache=True)
def _snapshot_into(x: np.ndarray, aux: np.ndarray, vw_prev: np.ndarray, dt: float,
                   out: np.ndarray) -> None:
    """The full vehicle's snapshot (``SNAP_*`` layout) into ``out``, from its state and
    outputs after a step; the wheel accelerations by finite difference from ``vw_prev``
    (m/s, the wheel velocities of the step before, updated here)."""
    # aux holds x1, x2, x3, x4 of the corners back to back, then the body accelerations
    for i in range(16):
        out[SNAP_X1 + i] = aux[vh.OUT_X1 + i]
    for i in range(4):
        out[SNAP_X2_DOT + i] = aux[vh.OUT_X4 + i] - aux[vh.OUT_X3 + i]
        out[SNAP_BODY_ACCEL + i] = aux[vh.OUT_BODY_ACC + i]
        vw = x[vh.IVW + i]
        out[SNAP_WHEEL_ACCEL + i] = (vw - vw_prev[i]) / dt
        vw_prev[i] = vw
    out[SNAP_LAT_ACCEL], out[SNAP_LONG_ACCEL] = aux[vh.OUT_AY], aux[vh.OUT_AX]
    out[SNAP_ROLL], out[SNAP_ROLL_RATE], out[SNAP_YAW_RATE] = x[vh.IPHI], x[vh.IP], x[vh.IR]
    out[SNAP_PITCH], out[SNAP_HEAVE], out[SNAP_SPEED] = x[vh.ITHETA], x[vh.IZ], x[vh.IU]


@njit(cache=True)
def _step_into(x: np.ndarray, p: np.ndarray, tc: np.ndarray, dt: float, steer: float,
               ws: np.ndarray, f: np.ndarray, road_left: np.ndarray, road_right: np.ndarray,
               road_dx: float, aux: np.ndarray, vw_prev: np.ndarray, out: np.ndarray) -> None:
    """:func:`~learig.plant_rt.physics.vehicle.vehicle_step`, then :func:`_snapshot_into`
    into ``out``: one compiled call a cycle, not two (each call costs ~0.5 us to enter)."""
    vh.vehicle_step(x, p, tc, dt, steer, ws, f, road_left, road_right, road_dx, aux)
    _snapshot_into(x, aux, vw_prev, dt, out)


class FullVehicleModel:
    """The full vehicle for the loop: two cars (LEA and production struts), one state.

    Parameters
    ----------
    params : ParamSet
        Vehicle, strut and actuator.
    road : RoadProfile
        The road under the wheels.
    speed : float
        Starting (and held) speed, m/s.
    dt : float
        Step, s.
    fit : TyreFit, optional
        The fitted tyres (default: the shipped fit).
    """

    name = "full_vehicle"

    def __init__(self, params: ParamSet, road: RoadProfile, speed: float = 22.0,
                 dt: float = 1e-3, fit: TyreFit | None = None) -> None:
        front, rear = (fit or load_fit()).tyres()
        self.dt = dt
        self._cars = {
            passive: vh.FullVehicle(params, front, dt, active=not passive, road_left=road.left,
                                    road_right=road.right, road_dx=road.dx, tyre_rear=rear)
            for passive in (False, True)
        }
        self.passive = False
        self.car = self._cars[False]
        self.car.reset(speed)
        self.manoeuvre: object = Straight(speed)
        self._t0 = 0.0
        self.t = 0.0
        self._ws = np.full(4, float(speed))
        self._f = np.zeros(4)
        # The first compiled call of a process loads the code (milliseconds): here, on
        # scratch copies, not in a loop's first cycle.
        car = self.car
        SpeedHold().wheel_speeds(speed, car, dt, self._ws.copy())  # reads the car only
        _step_into(car.x.copy(), car.p, car.tc, dt, 0.0, self._ws.copy(), self._f.copy(),
                   car.road_left, car.road_right, car.road_dx, car.aux.copy(),
                   np.zeros(4), np.zeros(N_SNAP))
        self._vw_prev = self.car.x[vh.IVW:vh.IVW + 4].copy()
        # The snapshot after the last step (wheel accelerations 0 before the first).
        self._snap = np.zeros(N_SNAP)
        _snapshot_into(self.car.x, self.car.aux, self._vw_prev, dt, self._snap)

    @property
    def speed(self) -> float:
        """Forward speed now, m/s."""
        return float(self.car.x[vh.IU])

    @speed.setter
    def speed(self, value: float) -> None:
        self.manoeuvre = Straight(float(value))

    def set_manoeuvre(self, name: str | object, **kwargs: object) -> None:
        """Start a manoeuvre now (its time 0 is now): a registered name, or a built one.

        A path drive (which steers by distance along its path) starts the
        road over with it.
        """
        self.manoeuvre = make_manoeuvre(name, **kwargs) if isinstance(name, str) else name
        self._t0 = self.t
        if hasattr(self.manoeuvre, "curvature"):
            self.car.x[vh.IS] = 0.0

    def set_road(self, road: RoadProfile) -> None:
        """Drive onto ``road``: its distance 0 is the front axle's position now."""
        for car in self._cars.values():
            car.road_left = np.ascontiguousarray(road.left, float)
            car.road_right = np.ascontiguousarray(road.right, float)
            car.road_dx = float(road.dx)
        self.car.x[vh.IS] = 0.0

    def set_passive(self, passive: bool) -> None:
        """Switch to the production passive struts (True) or the LEA struts."""
        if passive == self.passive:
            return
        new = self._cars[passive]
        new.x[:] = self.car.x
        new.aux[:] = self.car.aux
        self.car = new
        self.passive = passive

    def step(self, forces: Sequence[float]) -> None:
        """Advance one ``dt`` with the strut forces (N, + extends) held over the step."""
        car = self.car
        steer = self.manoeuvre.controls(self.t - self._t0, car, self._ws)  # type: ignore[attr-defined]
        f = self._f
        if self.passive:
            f[:] = 0.0
        else:
            f[0], f[1], f[2], f[3] = forces[0], forces[1], forces[2], forces[3]
        # FullVehicle.step() less its dtype conversions: _ws and _f are float64 already.
        _step_into(car.x, car.p, car.tc, car.dt, float(steer), self._ws, f, car.road_left,
                   car.road_right, car.road_dx, car.aux, self._vw_prev, self._snap)
        self.t += self.dt

    def snapshot(self) -> list[float]:
        """Every corner signal and the body motion now, flat (layout: ``SNAP_*`` of
        :mod:`learig.plant_rt.physics.four_corner`); the loop's fast path."""
        return self._snap.tolist()

    def snapshot_into(self, out: np.ndarray) -> None:
        """Write :meth:`snapshot` into ``out[:N_SNAP]`` (no Python floats made)."""
        out[:N_SNAP] = self._snap

    def signals(self) -> CornerSignals:
        """The four corners' signals now."""
        s = self.snapshot()
        return CornerSignals(
            x1=s[SNAP_X1:SNAP_X1 + 4], x2=s[SNAP_X2:SNAP_X2 + 4], x3=s[SNAP_X3:SNAP_X3 + 4],
            x4=s[SNAP_X4:SNAP_X4 + 4], x2_dot=s[SNAP_X2_DOT:SNAP_X2_DOT + 4],
            body_accel=s[SNAP_BODY_ACCEL:SNAP_BODY_ACCEL + 4],
            wheel_accel=s[SNAP_WHEEL_ACCEL:SNAP_WHEEL_ACCEL + 4],
            force=[0.0] * 4 if self.passive else self._f.tolist(),
        )

    def body(self) -> BodyMotion:
        """Body motion now."""
        return body_motion(self.snapshot())


#: Model name -> class.
MODELS = {"four_corner": FourCornerModel, "full_vehicle": FullVehicleModel}


def make_model(name: str, params: ParamSet, road: RoadProfile, speed: float,
               dt: float) -> FourCornerModel | FullVehicleModel:
    """Build a loop model by name.

    Raises
    ------
    ConfigError
        For an unknown name; the message lists the known ones.
    """
    try:
        cls = MODELS[name]
    except KeyError:
        raise ConfigError("rig config", "model",
                          f"unknown model {name!r}; known: {sorted(MODELS)}") from None
    return cls(params, road, speed, dt)
