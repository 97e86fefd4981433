"""The plant's fixed-rate loop: one code path for the virtual and the real-time clock.

Each cycle ``k`` (time ``t = k * dt``):

1. send the plant's frames that are due (``StrutState``, ``StrutTruth``,
   ``BodyMotion``, ``RigControl``, at the DBC's cycle times) from the state
   ``x(t)``;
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
from typing import Protocol

import can

from learig.drivers.database import RigDatabase, load_database
from learig.drivers.e2e import E2EStatus
from learig.drivers.rigside import (
    CORNERS,
    RigSide,
    rig_control_values,
    strut_state_values,
    strut_truth_values,
)
from learig.plant_rt.clock import RealtimeClock, VirtualClock
from learig.plant_rt.physics.four_corner import BodyMotion, CornerSignals
from learig.plant_rt.ring import SampleRing
from learig.plant_rt.supervisor import SafetySupervisor

#: Fields of one cycle record, in order (SI units; times in s, latencies in us).
RECORD_FIELDS: tuple[str, ...] = (
    "t", "safe", "wakeup_us", "compute_us", "e2e_failures", "demand_timeouts",
    *(f"{n}_{c}" for c in CORNERS
      for n in ("x1", "x2", "x3", "x4", "force", "demand", "body_accel", "wheel_accel")),
    "roll", "roll_rate", "pitch", "heave", "lat_accel", "speed",
)

#: RigMode values of the contract (see the DBC's value table).
MODE_OFF, MODE_PASSIVE, MODE_ACTIVE = 0, 1, 2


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

    def set_passive(self, passive: bool) -> None:
        """Switch to the production passive struts (True) or the LEA struts."""


class InProcessDut(Protocol):
    """A DUT stepped by the loop in lockstep (the emulated drive's bus node)."""

    def step(self, now: float) -> None:
        """Read the bus, compute, answer, at simulated time ``now`` (s)."""


#: ``on_frame(t, direction, frame_id, data)``; direction "tx" (plant sent) or "rx".
FrameHook = Callable[[float, str, int, bytes], None]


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
        self.heartbeat = 0
        self.records: list[tuple[float, ...]] | None = None
        self.lockstep_misses = 0
        rdb = database or load_database()
        period = clock.period
        self._plan = []
        for name in ("StrutState", "StrutTruth", "BodyMotion", "RigControl"):
            every = max(1, round((rdb[name].cycle_time or period) / period))
            self._plan.append((name, every, self.rig.tx[name].is_fd))
        self._last_demand = [0.0] * 4
        self._forces = [0.0] * 4
        self._last_tick = -1

    # -- operator actions (between cycles) ---------------------------------
    def set_mode(self, mode: str) -> None:
        """``"active"``, ``"passive"`` (production struts simulated) or ``"off"``."""
        modes = {"off": MODE_OFF, "passive": MODE_PASSIVE, "active": MODE_ACTIVE}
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
    def _send(self, now: float, name: str, values: dict[str, float], fd: bool) -> None:
        fid, data = self.rig.frame(name, values)
        self.bus.send(can.Message(arbitration_id=fid, data=data, is_extended_id=False,
                                  is_fd=fd, bitrate_switch=fd))
        if self.on_frame is not None:
            self.on_frame(now, "tx", fid, data)

    def _frames(self, k: int, now: float, sig: CornerSignals, body: BodyMotion) -> None:
        safe = self.supervisor.safe
        for name, every, fd in self._plan:
            if k % every:
                continue
            if name == "StrutState":
                values = strut_state_values(
                    k, dict(zip(CORNERS, sig.x2, strict=True)),
                    dict(zip(CORNERS, sig.x2_dot, strict=True)),
                    dict(zip(CORNERS, sig.body_accel, strict=True)),
                    dict(zip(CORNERS, sig.wheel_accel, strict=True)))
            elif name == "StrutTruth":
                values = strut_truth_values(
                    k, dict(zip(CORNERS, sig.x1, strict=True)),
                    dict(zip(CORNERS, sig.x3, strict=True)),
                    dict(zip(CORNERS, sig.x4, strict=True)))
            elif name == "BodyMotion":
                values = {"LatAccel": body.lat_accel, "LongAccel": body.long_accel,
                          "RollAngle": body.roll, "RollRate": body.roll_rate,
                          "YawRate": body.yaw_rate, "VehicleSpeed": body.speed}
            else:
                self.heartbeat = (self.heartbeat + 1) & 0xFFFF
                values = rig_control_values(self.mode, self.enable and not safe, estop=safe,
                                            heartbeat=self.heartbeat,
                                            roll_cancellation=self.roll_cancellation)
            self._send(now, name, values, fd)

    def _take(self, msg: can.Message, now: float) -> None:
        if msg.is_error_frame:
            return
        data = bytes(msg.data)
        if self.on_frame is not None:
            self.on_frame(now, "rx", msg.arbitration_id, data)
        status = self.rig.receive(msg.arbitration_id, data, now)
        if status is None or msg.arbitration_id != self.rig.rx_force.frame_id:
            return
        if status.usable and status != E2EStatus.REPEATED:
            self.supervisor.demand_received(now)
            f = self.rig.force
            if f is not None:
                self._forces = [f[f"ForceActual_{c}"] for c in CORNERS]
                self._last_demand = [f[f"ForceDemand_{c}"] for c in CORNERS]
                self._last_tick = int(f.get("ForceDemand_StateTick", -1))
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
        sig, body = model.signals(), model.body()
        self._frames(k, now, sig, body)
        if self.dut is not None:
            self.dut.step(now)
        self._receive(k, now)
        active = self.mode == MODE_ACTIVE and not model.passive
        ok = sup.check(now, sig.x2, self._forces if active else [0.0] * 4)
        forces = self._forces if (ok and active) else [0.0] * 4
        model.step(forces)
        if self.ring is not None or self.records is not None:
            t = clock.timing
            row = [now, float(sup.safe), clock.last_wakeup_us, clock.last_compute_us,
                   float(sup.e2e_failures), float(sup.demand_timeouts)]
            after = model.signals()
            for i in range(4):
                row += [after.x1[i], after.x2[i], after.x3[i], after.x4[i], forces[i],
                        self._last_demand[i], after.body_accel[i], after.wheel_accel[i]]
            b = model.body()
            row += [b.roll, b.roll_rate, b.pitch, b.heave, b.lat_accel, b.speed]
            if self.ring is not None and not self.ring.push(row):
                t.counters.dropped_samples += 1
            if self.records is not None:
                self.records.append(tuple(row))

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

