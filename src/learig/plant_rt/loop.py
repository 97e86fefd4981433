"""The plant's fixed-rate loop: one code path for the virtual and the real-time clock.

Each cycle ``k`` (time ``t = k * dt``):

1. send the plant's frames that are due (``StrutState``, ``StrutTruth``,
   ``BodyMotion``, ``RigControl``, at the DBC's cycle times) from the state
   ``x(t)``, once the supervisor has found it finite (a NaN or an infinity
   in it is the safe state at once; the frames then carry zeros for it, the
   strut sensors marked invalid);
2. give the in-process DUT its turn, if there is one (the emulated drive in
   lockstep: it reads those frames and answers at once);
3. take every frame that arrived; the latest ``ForceDemand`` that passes its
   E2E check is the force for this step (in ``lockstep`` mode over a real bus
   the loop waits for the frame answering cycle ``k``);
4. let the safety supervisor judge; in the safe state no actuator force is
   applied;
5. step the vehicle model to ``x(t + dt)`` and push a record of the cycle to
   the sample ring (read by the recorder process, off the loop).

Nothing in the cycle writes files or talks to monitors.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from operator import itemgetter
from typing import Protocol

import can
import numpy as np

from learig.drivers.bus import data_frame
from learig.drivers.database import RigDatabase, load_database
from learig.drivers.e2e import E2EStatus
from learig.drivers.rigside import CORNERS, RigSide
from learig.plant_rt.clock import RealtimeClock, VirtualClock
from learig.plant_rt.physics import four_corner as fc
from learig.plant_rt.physics.four_corner import BodyMotion, CornerSignals
from learig.plant_rt.ring import SampleRing
from learig.plant_rt.supervisor import SafetySupervisor

#: Fields of one cycle record, in order (SI units; times in s, latencies in us). The
#: record is written during its cycle, so ``compute_us`` is the previous cycle's compute
#: time. ``wakeup_us`` is this one's start after its deadline: the wake-up latency, or for
#: a cycle run behind (catching up) how late it started. A cycle overran when its
#: ``wakeup_us`` plus its compute time (the next record's ``compute_us``) exceed the period.
RECORD_FIELDS: tuple[str, ...] = (
    "t", "safe", "wakeup_us", "compute_us", "e2e_failures", "demand_timeouts",
    *(f"{n}_{c}" for c in CORNERS
      for n in ("x1", "x2", "x3", "x4", "force", "demand", "body_accel", "wheel_accel")),
    "roll", "roll_rate", "pitch", "heave", "lat_accel", "speed",
)

#: RigMode values of the contract (see the DBC's value table). In force test (3) the
#: drive follows ``ForceSetpoint_*`` open loop and the plant applies no strut force:
#: the strut is taken as blocked on the bench, its force measured, not simulated.
MODE_OFF, MODE_PASSIVE, MODE_ACTIVE, MODE_FORCE_TEST = 0, 1, 2, 3


# Indices past a model snapshot that _frames fills in and _SOURCES reads: the tick, the
# sensor-valid bits, a zero, the displacement the sensor reports per corner, then the
# RigControl values (mode, enable, E-stop, heartbeat, roll cancellation, the four
# force-test setpoints).
_EXT_TICK, _EXT_VALID, _ZERO, _EXT_DISP = range(fc.N_SNAP, fc.N_SNAP + 4)
_EXT_MODE, _EXT_ENABLE, _EXT_ESTOP, _EXT_HEARTBEAT, _EXT_ROLL_CANCEL, _EXT_SETPOINT = range(
    _EXT_DISP + 4, _EXT_DISP + 10)
_N_EXT = _EXT_SETPOINT + 4

#: Where each signal of the plant's cyclic frames comes from: an index into the
#: extended snapshot. Signals not named (the E2E CRC and counter) take _ZERO; the
#: E2E sender writes them.
_SOURCES: dict[str, dict[str, int]] = {
    "StrutState": {
        "StrutState_PlantTick": _EXT_TICK, "StrutSensorValid": _EXT_VALID,
        **{f"StrutDisp_{c}": _EXT_DISP + i for i, c in enumerate(CORNERS)},
        **{f"StrutVel_{c}": fc.SNAP_X2_DOT + i for i, c in enumerate(CORNERS)},
        **{f"BodyAccel_{c}": fc.SNAP_BODY_ACCEL + i for i, c in enumerate(CORNERS)},
        **{f"WheelAccel_{c}": fc.SNAP_WHEEL_ACCEL + i for i, c in enumerate(CORNERS)},
    },
    "StrutTruth": {
        "StrutTruth_PlantTick": _EXT_TICK,
        **{f"TyreDefl_{c}": fc.SNAP_X1 + i for i, c in enumerate(CORNERS)},
        **{f"WheelVel_{c}": fc.SNAP_X3 + i for i, c in enumerate(CORNERS)},
        **{f"BodyVel_{c}": fc.SNAP_X4 + i for i, c in enumerate(CORNERS)},
    },
    "BodyMotion": {
        "LatAccel": fc.SNAP_LAT_ACCEL, "LongAccel": fc.SNAP_LONG_ACCEL,
        "RollAngle": fc.SNAP_ROLL, "RollRate": fc.SNAP_ROLL_RATE,
        "YawRate": fc.SNAP_YAW_RATE, "VehicleSpeed": fc.SNAP_SPEED,
    },
    "RigControl": {
        "RigMode": _EXT_MODE, "RigEnable": _EXT_ENABLE, "RigEStop": _EXT_ESTOP,
        "RigHeartbeat": _EXT_HEARTBEAT, "RollCancellation": _EXT_ROLL_CANCEL,
        **{f"ForceSetpoint_{c}": _EXT_SETPOINT + i for i, c in enumerate(CORNERS)},
    },
}

# The record's signal columns (after its first six) from a snapshot followed by the
# four forces applied (at N_SNAP) and the four demands (at N_SNAP + 4).
_record = itemgetter(
    *(j for i in range(4)
      for j in (fc.SNAP_X1 + i, fc.SNAP_X2 + i, fc.SNAP_X3 + i, fc.SNAP_X4 + i,
                fc.N_SNAP + i, fc.N_SNAP + 4 + i, fc.SNAP_BODY_ACCEL + i,
                fc.SNAP_WHEEL_ACCEL + i)),
    fc.SNAP_ROLL, fc.SNAP_ROLL_RATE, fc.SNAP_PITCH, fc.SNAP_HEAVE, fc.SNAP_LAT_ACCEL,
    fc.SNAP_SPEED)


class VehicleModel(Protocol):
    """What the loop needs of a vehicle model (four-corner or full vehicle)."""

    dt: float
    passive: bool

    def step(self, forces: Sequence[float]) -> None:
        """Advance one ``dt`` with the strut forces (N) held."""

    def signals(self) -> CornerSignals:
        """Per-corner signals now."""

    def body(self) -> BodyMotion:
        """Body motion now."""

    def snapshot(self) -> list[float]:
        """Signals and body motion now as one fresh flat list (layout ``SNAP_*`` of
        :mod:`learig.plant_rt.physics.four_corner`): what the loop reads each cycle."""

    def snapshot_into(self, out: np.ndarray) -> None:
        """Write the snapshot into ``out[:N_SNAP]`` (what the frames are packed from)."""

    def set_passive(self, passive: bool) -> None:
        """Switch to the production passive struts (True) or the LEA struts."""


class InProcessDut(Protocol):
    """A DUT stepped by the loop in lockstep (the emulated drive's bus node)."""

    def step(self, now: float) -> None:
        """Read the bus, compute, answer, at simulated time ``now`` (s)."""


#: ``on_frame((t, direction, frame_id, data))``, one tuple per frame (so that a list's
#: ``append`` can take them directly); direction "tx" (plant sent) or "rx".
FrameHook = Callable[[tuple[float, str, int, bytes]], None]


class PlantLoop:
    """The closed loop between a vehicle model and the DUT over a CAN bus.

    Parameters
    ----------
    model : VehicleModel
        The physics.
    bus : can.BusABC
        The plant's bus.
    clock : VirtualClock or RealtimeClock
        Pacing.
    database : RigDatabase, optional
        The DBC (default: the shipped one): its cycle times set the send plan.
    rig : RigSide, optional
        The plant's side of the contract on that DBC.
    supervisor : SafetySupervisor, optional
        Safety limits and state.
    dut : InProcessDut, optional
        Stepped in each cycle after the plant's frames are sent (lockstep).
    ring : SampleRing, optional
        Where cycle records go.
    lockstep_timeout : float or None
        Wait up to this long (wall-clock s) each cycle for the force frame
        answering it: lockstep with a software DUT in another process.
    on_frame : FrameHook, optional
        Called for every frame sent and received (evidence of raw CAN).
    """

    def __init__(
        self,
        model: VehicleModel,
        bus: can.BusABC,
        clock: VirtualClock | RealtimeClock,
        *,
        database: RigDatabase | None = None,
        rig: RigSide | None = None,
        supervisor: SafetySupervisor | None = None,
        dut: InProcessDut | None = None,
        ring: SampleRing | None = None,
        lockstep_timeout: float | None = None,
        on_frame: FrameHook | None = None,
    ) -> None:
        self.model = model
        self.bus = bus
        self.clock = clock
        self.rig = rig or RigSide(database)
        self.supervisor = supervisor or SafetySupervisor()
        self.dut = dut
        self.ring = ring
        self.lockstep_timeout = lockstep_timeout
        self.on_frame = on_frame
        self.mode = MODE_ACTIVE
        self.enable = True
        self.roll_cancellation = 0.0
        #: Force-test setpoints FL..RR, N (sent in ``RigControl`` in force-test mode).
        self.force_setpoints = [0.0] * 4
        #: Displacement-sensor error hook FL..RR (calibration tests): the ``StrutDisp``
        #: sent is ``gain * x2 + offset`` (m); the model and the records keep the true x2.
        self.sensor_offset = [0.0] * 4
        self.sensor_gain = [1.0] * 4
        #: Sensor-fault hook (fault injection): ``sensor_fault(now, readings)`` returns the
        #: ``StrutDisp`` FL..RR to send, from the readings above; ``None``: no faults.
        self.sensor_fault: Callable[[float, Sequence[float]], Sequence[float]] | None = None
        self.heartbeat = 0
        self.records: list[tuple[float, ...]] | None = None
        self.lockstep_misses = 0
        rdb = database or load_database()
        period = clock.period
        self._plan = []
        for name in ("StrutState", "StrutTruth", "BodyMotion", "RigControl"):
            every = rdb[name].every(period)
            ep = self.rig.tx[name]
            index = np.array([_SOURCES[name].get(n, _ZERO) for n in ep.codec.signal_names],
                             np.int64)
            self._plan.append((every, ep.is_fd, ep, index, name == "RigControl"))
        rx = self.rig.rx_force
        self._rx_force_id = rx.frame_id
        self._get_actual = itemgetter(*(rx.index(f"ForceActual_{c}") for c in CORNERS))
        self._get_demand = itemgetter(*(rx.index(f"ForceDemand_{c}") for c in CORNERS))
        self._i_tick = rx.index("ForceDemand_StateTick")
        self._last_demand = [0.0] * 4
        self._forces = [0.0] * 4
        self._last_tick = -1
        self._ext = np.zeros(_N_EXT)  # the extended snapshot the frames are packed from
        self._state = self._ext[:fc.N_SNAP]  # its model part, a view (judged each cycle)

    # -- operator actions (between cycles) ---------------------------------
    def set_mode(self, mode: str) -> None:
        """``"active"``, ``"passive"`` (production struts simulated), ``"off"`` or
        ``"force_test"`` (open-loop :attr:`force_setpoints`, no force applied)."""
        modes = {"off": MODE_OFF, "passive": MODE_PASSIVE, "active": MODE_ACTIVE,
                 "force_test": MODE_FORCE_TEST}
        if mode not in modes:
            raise ValueError(f"mode must be one of {sorted(modes)}, not {mode!r}")
        self.mode = modes[mode]
        self.model.set_passive(mode == "passive")

    def estop(self) -> None:
        """E-stop: safe state now, and the DUT told so."""
        self.supervisor.estop(self.clock.now)

    def rearm(self) -> bool:
        """Leave the safe state when the demand stream is healthy; True when re-armed."""
        return self.supervisor.rearm(self.clock.now)

    # -- the cycle -----------------------------------------------------------
    def _send(self, now: float, fid: int, data: bytes, fd: bool) -> None:
        self.bus.send(data_frame(fid, data, fd))
        if self.on_frame is not None:
            self.on_frame((now, "tx", fid, data))

    def _frames(self, k: int, now: float, x2: list[float], valid: int = 0xF) -> None:
        """Send the frames due in cycle ``k``, from the extended snapshot ``_ext`` (the
        model's part filled in); ``x2``: the suspension deflections, m; ``valid``: the
        strut sensors' valid bits."""
        safe = self.supervisor.safe
        # The values the frames take beyond the snapshot, at the _EXT_* indices.
        g, o = self.sensor_gain, self.sensor_offset
        disp: Sequence[float] = (g[0] * x2[0] + o[0], g[1] * x2[1] + o[1],
                                 g[2] * x2[2] + o[2], g[3] * x2[3] + o[3])
        if self.sensor_fault is not None:
            disp = self.sensor_fault(now, disp)
        ext = self._ext
        ext[fc.N_SNAP:_EXT_MODE] = (k & 0xFFFFFFFF, valid, 0, *disp)
        for every, fd, ep, index, control in self._plan:
            if k % every:
                continue
            if control:  # RigControl, at 100 Hz: the operator's state now
                self.heartbeat = (self.heartbeat + 1) & 0xFFFF
                ext[_EXT_MODE:_EXT_SETPOINT] = (
                    self.mode, self.enable and not safe, safe, self.heartbeat,
                    self.roll_cancellation)
                ext[_EXT_SETPOINT:] = (self.force_setpoints if self.mode == MODE_FORCE_TEST
                                       else 0.0)
            self._send(now, ep.frame_id, ep.frame_from(ext, index), fd)

    def _take(self, msg: can.Message, now: float) -> None:
        if msg.is_error_frame:
            return
        fid = msg.arbitration_id
        data = bytes(msg.data)
        if self.on_frame is not None:
            self.on_frame((now, "rx", fid, data))
        status = self.rig.receive(fid, data, now)
        if status is None or fid != self._rx_force_id:
            return
        if status is E2EStatus.OK or status is E2EStatus.OK_SOME_LOST:  # usable
            self.supervisor.demand_received(now)
            f = self.rig.rx_force.last
            if f is not None:
                self._forces = list(self._get_actual(f))
                self._last_demand = list(self._get_demand(f))
                self._last_tick = int(f[self._i_tick])
        elif status is E2EStatus.INITIAL and self.lockstep_timeout is not None:
            # A valid frame that only synchronises the counter (not applied) still
            # answers its cycle: the plant waits for no other.
            rx = self.rig.rx_force
            self._last_tick = max(self._last_tick,
                                  int(rx.codec.decode_values(data)[self._i_tick]))
        elif status.failure:
            self.supervisor.demand_rejected(now, status.name)

    def _receive(self, k: int, now: float) -> None:
        recv = self.bus.recv
        while (msg := recv(0.0)) is not None:
            self._take(msg, now)
        if self.lockstep_timeout is not None and self._last_tick < k:
            deadline = time.monotonic() + self.lockstep_timeout
            while self._last_tick < k:
                left = deadline - time.monotonic()
                msg = recv(left) if left > 0 else None
                if msg is None:
                    self.lockstep_misses += 1
                    break
                self._take(msg, now)

    def run_cycle(self) -> None:
        """Run one cycle (see the module docstring)."""
        clock, model, sup = self.clock, self.model, self.supervisor
        k, now = clock.cycle, clock.now
        ext = self._ext
        model.snapshot_into(ext)
        valid = 0xF
        if not sup.check_state(now, self._state):
            # A NaN or an infinity in the model (a gap in an imported road...): the safe
            # state now; the frames carry zeros for it (a NaN cannot be encoded), the strut
            # sensors marked invalid. The records keep the model's own values.
            np.copyto(self._state, 0.0, where=~np.isfinite(self._state))
            valid = 0
        x2 = ext[fc.SNAP_X2:fc.SNAP_X2 + 4].tolist()
        self._frames(k, now, x2, valid)
        if self.dut is not None:
            self.dut.step(now)
        self._receive(k, now)
        active = self.mode == MODE_ACTIVE and not model.passive
        # The LEA strut's travel limits apply to the LEA strut: in passive mode the
        # production strut is simulated (the reference car), so they are not checked.
        ok = sup.check(now, () if model.passive else x2, self._forces if active else [0.0] * 4)
        forces = self._forces if (ok and active) else [0.0] * 4
        model.step(forces)
        if self.ring is not None or self.records is not None:
            after = model.snapshot()
            after += forces
            after += self._last_demand
            row = (now, float(sup.safe), clock.last_wakeup_us, clock.last_compute_us,
                   float(sup.e2e_failures), float(sup.demand_timeouts), *_record(after))
            if self.ring is not None and not self.ring.push(row):
                clock.timing.counters.dropped_samples += 1
            if self.records is not None:
                self.records.append(row)

    def run(self, cycles: int) -> None:
        """Run ``cycles`` cycles on the loop's clock."""
        clock = self.clock
        done = 0
        while done < cycles:
            due = clock.wait()
            for _ in range(min(due, cycles - done)):
                self.run_cycle()
                clock.end_cycle()
                done += 1

