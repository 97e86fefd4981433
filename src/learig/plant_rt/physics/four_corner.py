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
from typing import TYPE_CHECKING

from learig.plant_rt.params import ParamSet
from learig.plant_rt.physics.corner import CornerPlant
from learig.plant_rt.physics.road import RoadProfile

if TYPE_CHECKING:
    import numpy as np

CORNERS = ("FL", "FR", "RL", "RR")

#: Layout of a model's :meth:`~FourCornerModel.snapshot` (a flat list, the loop's
#: fast path): blocks of four (FL, FR, RL, RR) starting at these indices ...
SNAP_X1, SNAP_X2, SNAP_X3, SNAP_X4, SNAP_X2_DOT, SNAP_BODY_ACCEL, SNAP_WHEEL_ACCEL = (
    0, 4, 8, 12, 16, 20, 24)
#: ... then the body motion, one value each (the :class:`BodyMotion` fields).
(SNAP_LAT_ACCEL, SNAP_LONG_ACCEL, SNAP_ROLL, SNAP_ROLL_RATE, SNAP_YAW_RATE, SNAP_PITCH,
 SNAP_HEAVE, SNAP_SPEED) = range(28, 36)
#: Length of a snapshot.
N_SNAP = 36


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
        self._snap: list[float] | None = None  # the snapshot since the last change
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

    @property
    def speed(self) -> float:
        """Forward speed, m/s."""
        return self._speed

    @speed.setter
    def speed(self, value: float) -> None:
        self._speed = value
        self._snap = None

    def set_road(self, road: RoadProfile) -> None:
        """Drive onto ``road`` (its distance 0 is the front axle's position now)."""
        self.road = road
        self._z = (road.left.tolist(), road.right.tolist())
        self._dx = road.dx
        self.distance = 0.0
        self._elev = [self._elevation(i, 0.0) for i in range(4)]
        self._snap = None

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
        self._snap = None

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
        self._snap = None

    def _roll(self) -> float:
        zb, (tf, tr) = self._z_body, self._track
        # + = right side down (the DBC's and the full vehicle's sign); mean of the axles
        return 0.5 * ((zb[0] - zb[1]) / tf + (zb[2] - zb[3]) / tr)

    def snapshot(self) -> list[float]:
        """Every corner signal and the body motion now, flat (layout: ``SNAP_*``).

        The loop's fast path: one fresh list per call, the values of
        :meth:`signals` and :meth:`body` without the objects around them. It is
        built once per state (the model's methods are what change the state).
        """
        if self._snap is None:
            self._snap = self._build_snapshot()
        return self._snap[:]

    def _build_snapshot(self) -> list[float]:
        a, b, c, d = self.corners
        xa, xb, xc, xd = a.x, b.x, c.x, d.x
        (ba, wa), (bb, wb), (bc, wc), (bd, wd) = a.accels(), b.accels(), c.accels(), d.accels()
        zb = self._z_body
        front, rear = 0.5 * (zb[0] + zb[1]), 0.5 * (zb[2] + zb[3])
        return [
            xa[0], xb[0], xc[0], xd[0], xa[1], xb[1], xc[1], xd[1],
            xa[2], xb[2], xc[2], xd[2], xa[3], xb[3], xc[3], xd[3],
            xa[3] - xa[2], xb[3] - xb[2], xc[3] - xc[2], xd[3] - xd[2],
            ba, bb, bc, bd, wa, wb, wc, wd,
            0.0, 0.0, self._roll(), self._roll_rate, 0.0,
            math.atan2(rear - front, self._wheelbase), 0.25 * sum(zb), self.speed,
        ]

    def snapshot_into(self, out: np.ndarray) -> None:
        """Write :meth:`snapshot` into ``out[:N_SNAP]``."""
        if self._snap is None:
            self._snap = self._build_snapshot()
        out[:N_SNAP] = self._snap

    def signals(self) -> CornerSignals:
        """The four corners' signals now."""
        s = self.snapshot()
        return CornerSignals(
            x1=s[SNAP_X1:SNAP_X1 + 4], x2=s[SNAP_X2:SNAP_X2 + 4], x3=s[SNAP_X3:SNAP_X3 + 4],
            x4=s[SNAP_X4:SNAP_X4 + 4], x2_dot=s[SNAP_X2_DOT:SNAP_X2_DOT + 4],
            body_accel=s[SNAP_BODY_ACCEL:SNAP_BODY_ACCEL + 4],
            wheel_accel=s[SNAP_WHEEL_ACCEL:SNAP_WHEEL_ACCEL + 4],
            force=[0.0 if self.passive else c.x[4] for c in self.corners],
        )

    def body(self) -> BodyMotion:
        """Body motion estimated from the corners."""
        return body_motion(self.snapshot())


def body_motion(snap: Sequence[float]) -> BodyMotion:
    """The :class:`BodyMotion` part of a model snapshot (layout ``SNAP_*``)."""
    return BodyMotion(
        lat_accel=snap[SNAP_LAT_ACCEL], long_accel=snap[SNAP_LONG_ACCEL], roll=snap[SNAP_ROLL],
        roll_rate=snap[SNAP_ROLL_RATE], yaw_rate=snap[SNAP_YAW_RATE], pitch=snap[SNAP_PITCH],
        heave=snap[SNAP_HEAVE], speed=snap[SNAP_SPEED],
    )
