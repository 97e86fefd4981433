"""The vehicle as four independent quarter cars, for the closed loop.

Each corner is the paper's quarter car with its own road track (left wheels
on the left track, right on the right; the rear wheels a wheelbase behind the
front ones) and its strut force given by the drive. Body heave, roll and
pitch are estimated from the four corners' body heights; there is no lateral
dynamics (that is the full-vehicle model's job). It is the model the ride
sequences run when the full-vehicle model is not asked for.

Corner order everywhere: FL, FR, RL, RR.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from learig.plant_rt.params import ParamSet
from learig.plant_rt.physics.corner import CornerPlant
from learig.plant_rt.physics.road import RoadProfile

CORNERS = ("FL", "FR", "RL", "RR")


@dataclass
class CornerSignals:
    """Per-corner signals now, each a list of four (FL, FR, RL, RR), SI units."""

    x1: list[float]
    x2: list[float]
    x3: list[float]
    x4: list[float]
    x2_dot: list[float]
    body_accel: list[float]
    wheel_accel: list[float]
    force: list[float]


@dataclass
class BodyMotion:
    """Body motion now: lateral and longitudinal acceleration (m/s^2), roll (rad),
    roll rate and yaw rate (rad/s), pitch (rad), heave (m), speed (m/s)."""

    lat_accel: float
    long_accel: float
    roll: float
    roll_rate: float
    yaw_rate: float
    pitch: float
    heave: float
    speed: float


class FourCornerModel:
    """Four quarter cars on a road at a forward speed, stepped every ``dt``.

    Parameters
    ----------
    params : ParamSet
        Vehicle, strut and actuator.
    road : RoadProfile
        The road; it is flat (zero) before its start and after its end.
    speed : float
        Forward speed, m/s.
    dt : float
        Step, s.
    """

    name = "four_corner"

    def __init__(self, params: ParamSet, road: RoadProfile, speed: float = 22.0,
                 dt: float = 1e-3) -> None:
        self.params = params
        self.dt = dt
        self.speed = speed
        self.distance = 0.0
        v = params.vehicle
        axle = ("front", "front", "rear", "rear")
        self._active = [CornerPlant.force_input(params.quarter_car(a, active=True), dt)
                        for a in axle]
        self._passive = [CornerPlant.force_input(params.quarter_car(a), dt) for a in axle]
        self.passive = False
        self.corners = self._active
        self._offset = (0.0, 0.0, -v.wheelbase, -v.wheelbase)
        self._track = (v.track_front, v.track_rear)
        self._wheelbase = v.wheelbase
        self.set_road(road)
        self._z_body = [0.0] * 4
        self._roll_prev = 0.0
        self._roll_rate = 0.0

    def set_road(self, road: RoadProfile) -> None:
        """Drive onto ``road`` (its distance 0 is the front axle's position now)."""
        self.road = road
        self._z = (road.left.tolist(), road.right.tolist())
        self._dx = road.dx
        self.distance = 0.0
        self._elev = [self._elevation(i, 0.0) for i in range(4)]

    def _elevation(self, corner: int, s: float) -> float:
        z = self._z[corner % 2]
        p = (s + self._offset[corner]) / self._dx
        if p <= 0.0:
            return z[0]
        i = int(p)
        if i >= len(z) - 1:
            return z[-1]
        return z[i] + (z[i + 1] - z[i]) * (p - i)

    def set_passive(self, passive: bool) -> None:
        """Switch every corner to the production passive strut (True) or the LEA strut."""
        if passive == self.passive:
            return
        new = self._passive if passive else self._active
        for old, nxt in zip(self.corners, new, strict=True):
            nxt.x = list(old.x)
        self.corners = new
        self.passive = passive

    def step(self, forces: Sequence[float]) -> None:
        """Advance one ``dt`` with the strut forces (N, + extends) held over the step.

        In passive mode the forces are ignored: the passive damper acts.
        """
        s_next = self.distance + self.speed * self.dt
        passive = self.passive
        for i, c in enumerate(self.corners):
            z_next = self._elevation(i, s_next)
            v_road = (z_next - self._elev[i]) / self.dt
            self._elev[i] = z_next
            c.step(0.0 if passive else forces[i], v_road)
            # body height = road + tyre deflection + suspension deflection
            self._z_body[i] = z_next + c.x[0] + c.x[1]
        self.distance = s_next
        roll = self._roll()
        self._roll_rate = (roll - self._roll_prev) / self.dt
        self._roll_prev = roll

    def _roll(self) -> float:
        zb, (tf, tr) = self._z_body, self._track
        # + = right side down (the DBC's and the full vehicle's sign); mean of the axles
        return 0.5 * ((zb[0] - zb[1]) / tf + (zb[2] - zb[3]) / tr)

    def signals(self) -> CornerSignals:
        """The four corners' signals now."""
        cs = self.corners
        return CornerSignals(
            x1=[c.x[0] for c in cs],
            x2=[c.x[1] for c in cs],
            x3=[c.x[2] for c in cs],
            x4=[c.x[3] for c in cs],
            x2_dot=[c.x[3] - c.x[2] for c in cs],
            body_accel=[c.body_accel for c in cs],
            wheel_accel=[c.wheel_accel for c in cs],
            force=[0.0 if self.passive else c.x[4] for c in cs],
        )

    def body(self) -> BodyMotion:
        """Body motion estimated from the corners."""
        zb = self._z_body
        front, rear = 0.5 * (zb[0] + zb[1]), 0.5 * (zb[2] + zb[3])
        return BodyMotion(
            lat_accel=0.0,
            long_accel=0.0,
            roll=self._roll(),
            roll_rate=self._roll_rate,
            yaw_rate=0.0,
            pitch=math.atan2(rear - front, self._wheelbase),
            heave=0.25 * sum(zb),
            speed=self.speed,
        )
