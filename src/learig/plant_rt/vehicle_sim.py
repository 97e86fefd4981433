"""Offline time simulation of the full vehicle with its four LEA struts.

The same step the plant loop runs: each millisecond the manoeuvre sets the
steering and wheel speeds, the controller (the drive's side: it sees the corner
states, the measured strut forces and the lateral-acceleration estimate) sets
the four force demands, the actuators (:class:`learig.lea.LeaActuator`: clamp,
10 ms delay, 100 Hz lag) turn them into strut forces, and the vehicle steps.
I/O-free.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from learig.lea import LeaActuator
from learig.plant_rt.params import ActuatorParams
from learig.plant_rt.physics import vehicle as vh

Array = NDArray[np.float64]


class Manoeuvre(Protocol):
    """What :func:`simulate` needs of a manoeuvre (see :mod:`.physics.manoeuvres`)."""

    @property
    def initial_speed(self) -> float:
        """Speed at the start, m/s."""
        ...

    @property
    def duration(self) -> float:
        """Length, s."""
        ...

    def controls(self, t: float, car: vh.FullVehicle, wheel_speed: Array) -> float:
        """Steering (rad); fills the wheel speeds (m/s)."""
        ...


class StrutController(Protocol):
    """The drive side (e.g. :class:`learig.control.roll.ChassisController`)."""

    def update(self, corner_states: Sequence[Sequence[float]], actual_forces: Sequence[float],
               lateral_accel: float) -> list[float]:
        """Four force demands, N."""
        ...


@dataclass(frozen=True)
class VehicleRun:
    """Recorded signals, one row per step, SI units.

    Attributes
    ----------
    dt : float
        Step, s.
    state : ndarray, (n, N_STATE)
        Vehicle state after each step (:data:`~.physics.vehicle.STATE_NAMES`).
    aux : ndarray, (n, N_OUT)
        Forces and signals after each step (the ``OUT_*`` offsets).
    demand : ndarray, (n, 4)
        Force demands, N.
    force : ndarray, (n, 4)
        Actual actuator forces, N.
    steer : ndarray, (n,)
        Road-wheel angle, rad.
    """

    dt: float
    state: Array
    aux: Array
    demand: Array
    force: Array
    steer: Array

    @property
    def time(self) -> Array:
        """Time at the end of each step, s."""
        return (np.arange(self.state.shape[0]) + 1) * self.dt

    @property
    def roll(self) -> Array:
        """Body roll, rad."""
        return self.state[:, vh.IPHI]

    @property
    def lateral_accel(self) -> Array:
        """``sum F_y / M``, m/s^2."""
        return self.aux[:, vh.OUT_AY]

    @property
    def body_accel(self) -> Array:
        """Vertical acceleration at the four strut tops, (n, 4), m/s^2."""
        return self.aux[:, vh.OUT_BODY_ACC:vh.OUT_BODY_ACC + 4]

    @property
    def suspension_deflection(self) -> Array:
        """``x2`` of each corner, (n, 4), m."""
        return self.aux[:, vh.OUT_X2:vh.OUT_X2 + 4]

    @property
    def tyre_load(self) -> Array:
        """Tyre vertical loads, (n, 4), N."""
        return self.aux[:, vh.OUT_FZ:vh.OUT_FZ + 4]

    def window(self, skip_s: float) -> VehicleRun:
        """The run without its first ``skip_s`` seconds."""
        i = round(skip_s / self.dt)
        return VehicleRun(self.dt, self.state[i:], self.aux[i:], self.demand[i:],
                          self.force[i:], self.steer[i:])


class VehicleLoop:
    """One millisecond of the full vehicle with its drive: manoeuvre, controller, LEAs.

    Parameters
    ----------
    car : FullVehicle
        The vehicle; reset to the manoeuvre's start here.
    manoeuvre : Manoeuvre
        Steering and wheel speeds.
    controller : StrutController, optional
        The drive; ``None``: no actuator force (a passive car).
    actuator : ActuatorParams, optional
        The LEA; required with a controller.
    """

    def __init__(self, car: vh.FullVehicle, manoeuvre: Manoeuvre, *,
                 controller: StrutController | None = None,
                 actuator: ActuatorParams | None = None) -> None:
        if controller is not None and actuator is None:
            raise ValueError("an actuator model is needed with a controller")
        self.car = car
        self.manoeuvre = manoeuvre
        self.controller = controller
        self.acts = ([LeaActuator(actuator, car.dt) for _ in range(4)]
                     if controller is not None and actuator is not None else [])
        car.reset(manoeuvre.initial_speed)
        self.k = 0
        self.ws = np.full(4, float(manoeuvre.initial_speed))
        self.fact = np.zeros(4)
        self.demand = [0.0, 0.0, 0.0, 0.0]
        self.force = [0.0, 0.0, 0.0, 0.0]
        self.steer = 0.0

    def step(self) -> None:
        """Advance one step: controls, drive, actuators, vehicle."""
        car, ws, fact = self.car, self.ws, self.fact
        d = self.manoeuvre.controls(self.k * car.dt, car, ws)
        if self.controller is not None:
            a = car.aux.tolist()
            x1, x2, x3, x4 = vh.OUT_X1, vh.OUT_X2, vh.OUT_X3, vh.OUT_X4
            states = [(a[x1 + i], a[x2 + i], a[x3 + i], a[x4 + i]) for i in range(4)]
            before = self.force
            u = self.controller.update(states, before, a[vh.OUT_AY])
            after = [act.step(ui) for act, ui in zip(self.acts, u, strict=True)]
            for i in range(4):
                # The lag's force moves over the step: apply its mean.
                fact[i] = 0.5 * (before[i] + after[i])
            self.demand, self.force = u, after
        car.step(d, ws, fact)
        self.steer = d
        self.k += 1


def simulate(
    car: vh.FullVehicle,
    manoeuvre: Manoeuvre,
    *,
    controller: StrutController | None = None,
    actuator: ActuatorParams | None = None,
    duration: float | None = None,
) -> VehicleRun:
    """Run ``manoeuvre`` on ``car`` (reset to its start) and record every step.

    Parameters
    ----------
    car : FullVehicle
        The vehicle (passive or active struts, its road).
    manoeuvre : Manoeuvre
        Steering and wheel speeds.
    controller : StrutController, optional
        The drive; ``None``: no actuator force (a passive car).
    actuator : ActuatorParams, optional
        The LEA; required with a controller.
    duration : float, optional
        s; default the manoeuvre's.

    Returns
    -------
    VehicleRun
    """
    loop = VehicleLoop(car, manoeuvre, controller=controller, actuator=actuator)
    n = round((manoeuvre.duration if duration is None else duration) / car.dt)
    state = np.empty((n, vh.N_STATE))
    aux = np.empty((n, vh.N_OUT))
    demand = np.zeros((n, 4))
    force = np.zeros((n, 4))
    steer = np.empty(n)
    active = controller is not None
    step = loop.step
    for k in range(n):
        step()
        state[k] = car.x
        aux[k] = car.aux
        steer[k] = loop.steer
        if active:
            demand[k] = loop.demand
            force[k] = loop.force
    return VehicleRun(car.dt, state, aux, demand, force, steer)
