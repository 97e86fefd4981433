"""Offline time simulation of a strut corner: the same plant step the loop runs.

Used by ``learig paper`` and the design tools. I/O-free.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from learig.lea import electrical_power
from learig.plant_rt.physics.corner import CornerPlant

Array = NDArray[np.float64]

#: ``controller(state_x1_to_x4, actual_force) -> force demand (N)``.
Controller = Callable[[list[float], float], float]


@dataclass(frozen=True)
class CornerRun:
    """Recorded signals of one corner run, one row per step, SI units.

    Attributes
    ----------
    dt : float
        Step, s.
    state : ndarray, (n, 5)
        ``x1..x4`` and actual strut force at the end of each step.
    demand : ndarray, (n,)
        Force demand issued at each step, N.
    body_accel : ndarray, (n,)
        Body vertical acceleration at the end of each step, m/s^2.
    power : ndarray, (n,)
        Electrical power of the actuator, W (regeneration negative); for a
        passive run the damper's power.
    """

    dt: float
    state: Array
    demand: Array
    body_accel: Array
    power: Array

    def window(self, skip_s: float) -> CornerRun:
        """The run without its first ``skip_s`` seconds (start-up transient)."""
        i = round(skip_s / self.dt)
        return CornerRun(self.dt, self.state[i:], self.demand[i:], self.body_accel[i:],
                         self.power[i:])

    @property
    def force(self) -> Array:
        """Actual strut force, N (the passive damper's force for a passive run)."""
        return self.state[:, 4]


def simulate_corner(
    plant: CornerPlant,
    road_velocity: Array,
    controller: Controller | None = None,
) -> CornerRun:
    """Step ``plant`` through ``road_velocity`` (one value per step, m/s).

    With ``controller=None`` the strut force is zero (the plant's passive
    spring and damper act alone) and ``power`` is the damper's power.
    """
    n = road_velocity.size
    state = np.empty((n, 5))
    demand = np.zeros(n)
    accel = np.empty(n)
    step = plant.step
    rv = road_velocity.tolist()
    if controller is None:
        for k in range(n):
            step(0.0, rv[k])
            state[k] = plant.x
            accel[k] = plant.body_accel
    else:
        for k in range(n):
            x = plant.x
            u = controller(x, x[4])
            demand[k] = u
            step(u, rv[k])
            state[k] = plant.x
            accel[k] = plant.body_accel
    stroke_rate = state[:, 3] - state[:, 2]
    if controller is None:
        p = plant.params
        power = -p.damping * stroke_rate**2
    else:
        power = electrical_power(state[:, 4], stroke_rate, plant.actuator)
    return CornerRun(plant.dt, state, demand, accel, power)
