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

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

from learig import numerics as nm
from learig.plant_rt.params import ParamSet
from learig.plant_rt.physics.corner import CornerPlant
from learig.plant_rt.physics.road import RoadProfile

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


# Columns of the compiled model's arrays (see FourCornerModel).
_ST_DIST, _ST_SPEED, _ST_ROLL_PREV, _ST_ROLL_RATE, _ST_PASSIVE, _ST_ELEV, _ST_ZB = (
    0, 1, 2, 3, 4, 5, 9)
_GEO_DT, _GEO_DX, _GEO_TF, _GEO_TR, _GEO_WB, _GEO_G, _GEO_OFF, _GEO_PEAK = (
    0, 1, 2, 3, 4, 5, 6, 10)


@njit(cache=True)
def _elevation(z: NDArray[np.float64], dx: float, s: float) -> float:
    """The track ``z`` (samples every ``dx``) at distance ``s``, linear between samples,
    flat before its start and after its end."""
    p = s / dx
    if p <= 0.0:
        return z[0]
    i = int(p)
    if i >= z.shape[0] - 1:
        return z[z.shape[0] - 1]
    return z[i] + (z[i + 1] - z[i]) * (p - i)


@njit(cache=True)
def _snapshot(x: NDArray[np.float64], st: NDArray[np.float64], geo: NDArray[np.float64],
              acc: NDArray[np.float64], snap: NDArray[np.float64]) -> None:
    """The snapshot (layout ``SNAP_*``) of state ``x`` into ``snap``."""
    c = acc[1] if st[_ST_PASSIVE] != 0.0 else acc[0]
    g = geo[_GEO_G]
    for i in range(4):
        xi = x[i]
        snap[SNAP_X1 + i] = xi[0]
        snap[SNAP_X2 + i] = xi[1]
        snap[SNAP_X3 + i] = xi[2]
        snap[SNAP_X4 + i] = xi[3]
        snap[SNAP_X2_DOT + i] = xi[3] - xi[2]
        for k, at in ((0, SNAP_BODY_ACCEL), (1, SNAP_WHEEL_ACCEL)):
            ck = c[i, k]
            a = ck[0] * xi[0]
            for j in range(1, 5):
                a = a + ck[j] * xi[j]
            snap[at + i] = a - g
    zb = st[_ST_ZB:_ST_ZB + 4]
    snap[SNAP_LAT_ACCEL] = 0.0
    snap[SNAP_LONG_ACCEL] = 0.0
    # + = right side down (the DBC's and the full vehicle's sign); mean of the axles
    snap[SNAP_ROLL] = 0.5 * ((zb[0] - zb[1]) / geo[_GEO_TF] + (zb[2] - zb[3]) / geo[_GEO_TR])
    snap[SNAP_ROLL_RATE] = st[_ST_ROLL_RATE]
    snap[SNAP_YAW_RATE] = 0.0
    front, rear = 0.5 * (zb[0] + zb[1]), 0.5 * (zb[2] + zb[3])
    snap[SNAP_PITCH] = nm.atan2(rear - front, geo[_GEO_WB])
    snap[SNAP_HEAVE] = 0.25 * ((((0.0 + zb[0]) + zb[1]) + zb[2]) + zb[3])
    snap[SNAP_SPEED] = st[_ST_SPEED]


@njit(cache=True)
def _step(x: NDArray[np.float64], st: NDArray[np.float64], geo: NDArray[np.float64],
          mats: NDArray[np.float64], acc: NDArray[np.float64], left: NDArray[np.float64],
          right: NDArray[np.float64], forces: NDArray[np.float64],
          snap: NDArray[np.float64]) -> None:
    """One step of the four corners (:meth:`CornerPlant.step` for each, the same
    operations in the same order), then the body estimates and the snapshot."""
    dt = geo[_GEO_DT]
    s_next = st[_ST_DIST] + st[_ST_SPEED] * dt
    passive = st[_ST_PASSIVE] != 0.0
    m = mats[1] if passive else mats[0]
    new = np.empty(5)
    for i in range(4):
        z_next = _elevation(left if i % 2 == 0 else right, geo[_GEO_DX],
                            s_next + geo[_GEO_OFF + i])
        rv = (z_next - st[_ST_ELEV + i]) / dt
        st[_ST_ELEV + i] = z_next
        f = geo[_GEO_PEAK + i]
        u = 0.0 if passive else forces[i]
        u = f if u > f else (-f if u < -f else u)
        xi, mi = x[i], m[i]
        for r in range(5):  # x[k+1] = Ad x + Bu u + Br v_road + c, as CornerPlant's rows
            row = mi[r]
            v = row[0] * xi[0]
            for j in range(1, 5):
                v = v + row[j] * xi[j]
            new[r] = v + row[5] * u + row[6] * rv + row[7]
        xi[:] = new
        # body height = road + tyre deflection + suspension deflection
        st[_ST_ZB + i] = z_next + xi[0] + xi[1]
    st[_ST_DIST] = s_next
    zb = st[_ST_ZB:_ST_ZB + 4]
    roll = 0.5 * ((zb[0] - zb[1]) / geo[_GEO_TF] + (zb[2] - zb[3]) / geo[_GEO_TR])
    st[_ST_ROLL_RATE] = (roll - st[_ST_ROLL_PREV]) / dt
    st[_ST_ROLL_PREV] = roll
    _snapshot(x, st, geo, acc, snap)


class FourCornerModel:
    """Four quarter cars on a road at a forward speed, stepped every ``dt``.

    Each corner is a :class:`~learig.plant_rt.physics.corner.CornerPlant` with its
    strut force given directly (:meth:`~CornerPlant.force_input`); the four are
    stepped by one compiled call on their matrices, with the same operations in
    the same order as the corner's own step (the same results to the bit), and
    the snapshot is made in the same call.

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
        v = params.vehicle
        axle = ("front", "front", "rear", "rear")
        active = [CornerPlant.force_input(params.quarter_car(a, active=True), dt) for a in axle]
        passive = [CornerPlant.force_input(params.quarter_car(a), dt) for a in axle]
        if any(c.delay.n for c in active + passive):
            raise ValueError("force-input corners have no transport delay")
        # Per set (LEA, passive) and corner: the step's rows [Ad row, Bu, Br, c] and the
        # two accelerations' coefficients, as CornerPlant holds them.
        self._mats = np.array([[[(*c._a[r], c._bu[r], c._br[r], c._c[r]) for r in range(5)]
                                for c in cs] for cs in (active, passive)])
        self._acc = np.array([[(c._ca, c._cw) for c in cs] for cs in (active, passive)])
        if len({c._g for c in active + passive}) != 1:
            raise ValueError("the corners must share one gravity setting")
        self._geo = np.array([dt, 0.0, v.track_front, v.track_rear, v.wheelbase, active[0]._g,
                              0.0, 0.0, -v.wheelbase, -v.wheelbase,
                              *(c.peak_force for c in active)])
        self._x = np.zeros((4, 5))  # [x1, x2, x3, x4, F] per corner
        self._st = np.zeros(_ST_ZB + 4)
        self._f = np.zeros(4)
        self._snap = np.zeros(N_SNAP)
        self.passive = False
        self._st[_ST_SPEED] = speed
        self.set_road(road)
        # The first compiled call loads the code: here (on copies), not in a cycle.
        _step(self._x.copy(), self._st.copy(), self._geo, self._mats, self._acc, self._left,
              self._right, self._f, self._snap.copy())

    @property
    def speed(self) -> float:
        """Forward speed, m/s."""
        return float(self._st[_ST_SPEED])

    @speed.setter
    def speed(self, value: float) -> None:
        self._st[_ST_SPEED] = value
        self._refresh()

    @property
    def distance(self) -> float:
        """Distance the front axle has driven on the road, m."""
        return float(self._st[_ST_DIST])

    def _refresh(self) -> None:
        _snapshot(self._x, self._st, self._geo, self._acc, self._snap)

    def set_road(self, road: RoadProfile) -> None:
        """Drive onto ``road`` (its distance 0 is the front axle's position now)."""
        self.road = road
        self._left = np.ascontiguousarray(road.left, dtype=np.float64)
        self._right = np.ascontiguousarray(road.right, dtype=np.float64)
        self._geo[_GEO_DX] = road.dx
        self._st[_ST_DIST] = 0.0
        for i in range(4):
            self._st[_ST_ELEV + i] = _elevation(self._left if i % 2 == 0 else self._right,
                                                road.dx, 0.0 + self._geo[_GEO_OFF + i])
        self._refresh()

    def set_passive(self, passive: bool) -> None:
        """Switch every corner to the production passive strut (True) or the LEA strut."""
        if passive == self.passive:
            return
        self.passive = passive
        self._st[_ST_PASSIVE] = 1.0 if passive else 0.0
        self._refresh()  # the passive struts' damping changes the accelerations

    def step(self, forces: Sequence[float]) -> None:
        """Advance one ``dt`` with the strut forces (N, + extends) held over the step.

        In passive mode the forces are ignored: the passive damper acts.
        """
        f = self._f
        f[0], f[1], f[2], f[3] = forces[0], forces[1], forces[2], forces[3]
        _step(self._x, self._st, self._geo, self._mats, self._acc, self._left, self._right,
              f, self._snap)

    def snapshot(self) -> list[float]:
        """Every corner signal and the body motion now, flat (layout: ``SNAP_*``).

        The loop's fast path: one fresh list per call, the values of
        :meth:`signals` and :meth:`body` without the objects around them (made by
        each step and each change of speed, road or struts).
        """
        return self._snap.tolist()

    def snapshot_into(self, out: np.ndarray) -> None:
        """Write :meth:`snapshot` into ``out[:N_SNAP]``."""
        out[:N_SNAP] = self._snap

    def signals(self) -> CornerSignals:
        """The four corners' signals now."""
        s = self.snapshot()
        return CornerSignals(
            x1=s[SNAP_X1:SNAP_X1 + 4], x2=s[SNAP_X2:SNAP_X2 + 4], x3=s[SNAP_X3:SNAP_X3 + 4],
            x4=s[SNAP_X4:SNAP_X4 + 4], x2_dot=s[SNAP_X2_DOT:SNAP_X2_DOT + 4],
            body_accel=s[SNAP_BODY_ACCEL:SNAP_BODY_ACCEL + 4],
            wheel_accel=s[SNAP_WHEEL_ACCEL:SNAP_WHEEL_ACCEL + 4],
            force=[0.0] * 4 if self.passive else self._x[:, 4].tolist(),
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
