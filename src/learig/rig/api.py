"""The programmatic rig: start, stimulus, advance, read signals, stop.

Test sequences and the CLI drive the rig through :class:`Rig`; the same calls
run under the virtual clock (lockstep with the in-process emulated drive, as
fast as the CPU allows, reproducible from the seed) and under the real-time
clock (paced at 1 kHz, the DUT in-process, in another process or real
hardware on the bus).

Example
-------
>>> rig = Rig(RigConfig(seed=1))
>>> rig.start()
>>> rig.set_mode("passive"); rig.advance(1.0)
>>> rig.set_mode("active"); rig.advance(1.0)
>>> accel = rig.signal("body_accel_FL")
>>> rig.stop()
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from learig.drivers.bus import open_bus
from learig.drivers.database import RigDatabase, load_database
from learig.drivers.emulated import DriveNode, EmulatedDrive
from learig.drivers.faults import FaultInjector, FaultSpec, make_fault
from learig.errors import ConfigError, TelemetryError
from learig.plant_rt.clock import (
    DEFAULT_SPIN_US,
    RealtimeClock,
    VirtualClock,
    default_loop_cpu,
    make_clock,
    no_gc,
    realtime_setup,
)
from learig.plant_rt.loop import RECORD_FIELDS, PlantLoop
from learig.plant_rt.models import make_model
from learig.plant_rt.params import ParamSet, load_params
from learig.plant_rt.physics import road as road_mod
from learig.plant_rt.rehearsal import SHADOW_LOG, Rehearsal
from learig.plant_rt.ring import SampleRing
from learig.plant_rt.supervisor import SafetyLimits, SafetySupervisor
from learig.rig.recorder import Recorder, RingTee
from learig.rig.store import RecordStore

#: Cycles between drains of the sample ring into the rig's store.
DRAIN_EVERY = 500


@dataclass(frozen=True)
class RigConfig:
    """How a rig run is set up.

    Attributes
    ----------
    clock : {"virtual", "realtime"}
        Lockstep simulated time, or paced by the wall clock.
    bus : str
        ``virtual`` (in-process), ``udp_multicast`` (inside a network
        namespace only) or ``socketcan:CHANNEL`` (``can0`` on the rig).
    dut : {"emulated", "external"}
        The emulated drive stepped by the rig in-process, or a DUT elsewhere on
        the bus (``learig drive`` in another process, or the real drive).
    lockstep : bool
        With an external DUT under the virtual clock, wait each cycle for the
        force frame answering it.
    seed : int
        Road seed: the same seed reproduces the run bit for bit.
    road_class, road_length, speed : str, float, float
        The road (ISO 8608 class, m) and forward speed (m/s).
    dt : float
        Plant step, s.
    params, dbc : str or None
        Parameter file and DBC (``None``: the shipped ones).
    rig_id : str
        Name of the rig (telemetry key space, evidence).
    lockstep_timeout : float
        Wall-clock wait for an external lockstep DUT's answer, s.
    model : {"four_corner", "full_vehicle"}
        The vehicle model (see :mod:`learig.plant_rt.models`).
    telemetry : bool or None
        Publish Zenoh telemetry from a recorder process (:mod:`learig.rig.recorder`);
        ``None``: on with the real-time clock, off with the virtual one.
    telemetry_port : int
        The Zenoh hub's port on 127.0.0.1.
    cpu : int or None
        Real-time clock: pin the loop to this CPU (an isolated core on a rig); the
        recorder process then runs on the others. ``None``: the last CPU the process
        may run on (:func:`~learig.plant_rt.clock.default_loop_cpu`), not pinned on
        a single CPU.
    spin_us : float
        Real-time clock: spin (busy-wait) this long before each deadline instead of
        sleeping, us; at the period or more the loop never sleeps.
    keep_records : bool
        Keep every cycle record for :meth:`Rig.records` (False: none kept, so a run of
        any length holds no memory for them; telemetry still gets every record).
    warm_up : bool
        Real-time clock: rehearse each cycle on a shadow loop in the spin before its
        deadline, so that the real cycle finds its code in the caches
        (:mod:`learig.plant_rt.rehearsal`).
    """

    clock: Literal["virtual", "realtime"] = "virtual"
    bus: str = "virtual"
    dut: Literal["emulated", "external"] = "emulated"
    lockstep: bool = False
    seed: int = 1
    road_class: str = "B"
    road_length: float = 2000.0
    speed: float = 22.0
    dt: float = 1e-3
    params: str | None = None
    dbc: str | None = None
    rig_id: str = "rig0"
    lockstep_timeout: float = 0.5
    model: str = "four_corner"
    telemetry: bool | None = None
    telemetry_port: int = 7447
    cpu: int | None = None
    spin_us: float = DEFAULT_SPIN_US
    keep_records: bool = True
    warm_up: bool = True

    def __post_init__(self) -> None:
        if self.clock not in ("virtual", "realtime"):
            raise ConfigError("rig config", "clock",
                              f"{self.clock!r}: expected virtual or realtime")
        if self.dut not in ("emulated", "external"):
            raise ConfigError("rig config", "dut", f"{self.dut!r}: expected emulated or external")
        if not (self.dt > 0 and math.isfinite(self.dt)):
            raise ConfigError("rig config", "dt", f"must be a positive time step, got {self.dt}")
        if not self.speed >= 0:
            raise ConfigError("rig config", "speed", f"must be >= 0 m/s, got {self.speed}")
        if self.cpu is not None and self.cpu < 0:
            raise ConfigError("rig config", "cpu", f"must be a CPU number >= 0, got {self.cpu}")
        if not (self.spin_us >= 0 and math.isfinite(self.spin_us)):
            raise ConfigError("rig config", "spin_us", f"must be >= 0 us, got {self.spin_us}")

    def bus_spec(self) -> str:
        """The bus spec with a per-rig virtual channel."""
        return f"virtual:learig-{self.rig_id}" if self.bus == "virtual" else self.bus


@dataclass
class RigEvent:
    """Something that happened on the rig (stimulus, fault, safe state), at simulated time."""

    time: float
    kind: str
    detail: str = ""


class Rig:
    """A rig run: plant loop, bus, DUT and the recorded signals.

    Parameters
    ----------
    config : RigConfig
        Set-up of the run.
    params : ParamSet, optional
        Parameters (default: ``config.params`` or the shipped Table 1 set).
    """

    def __init__(self, config: RigConfig | None = None, params: ParamSet | None = None) -> None:
        self.config = config or RigConfig()
        self.params = params or load_params(self.config.params)
        self.database: RigDatabase = load_database(self.config.dbc)
        self.events: list[RigEvent] = []
        self.warnings: list[str] = []
        self.loop: PlantLoop | None = None
        self.drive: EmulatedDrive | None = None
        #: The fault injector between the plant and its bus (see :meth:`inject_fault`).
        self.faults: FaultInjector | None = None
        self._buses: list[Any] = []
        self._store = RecordStore(len(RECORD_FIELDS), keep=self.config.keep_records)
        self._ring: SampleRing | None = None
        self._since_drain = 0
        self.frames: list[tuple[float, str, int, bytes]] | None = None
        self._held = contextlib.ExitStack()  # what a run holds: the collector off, the RT set-up
        self.recorder: Recorder | None = None
        #: The real-time clock's warm-up (``None``: off, or the virtual clock).
        self.rehearsal: Rehearsal | None = None
        self._shadow_rings: list[SampleRing] = []  # closed with the rig, as its buses
        self._clock_started = False

    # -- life cycle -----------------------------------------------------------
    def start(self, *, record_frames: bool = False) -> None:
        """Open the bus, build the model and the loop, and (emulated) the drive.

        Parameters
        ----------
        record_frames : bool
            Keep every raw CAN frame (time, direction, id, data) in :attr:`frames`.
        """
        cfg = self.config
        profile = road_mod.synthesize(cfg.road_class, cfg.road_length, cfg.seed,
                                      track_width=self.params.vehicle.track_front)
        self.profile = profile
        spec = cfg.bus_spec()
        clock = make_clock(cfg.clock, cfg.dt, cfg.spin_us)
        realtime = cfg.clock == "realtime"
        cpu = (cfg.cpu if cfg.cpu is not None else default_loop_cpu()) if realtime else None
        self._ring = SampleRing(len(RECORD_FIELDS), capacity=4 * DRAIN_EVERY)
        ring: SampleRing | RingTee = self._ring
        if cfg.telemetry if cfg.telemetry is not None else realtime:
            recorder = Recorder(cfg.rig_id, cfg.telemetry_port, avoid_cpu=cpu, period=cfg.dt)
            try:
                recorder.start()
            except TelemetryError as err:
                # Telemetry is for watching; a run does not depend on it.
                self.warnings.append(f"telemetry off: {err}")
            else:
                self.recorder = recorder
                ring = RingTee(self._ring, recorder.ring)
        if record_frames:
            self.frames = []
        self.loop, self.faults, self.drive = self._closed_loop(
            spec, clock, ring, emulated=cfg.dut == "emulated", on_fault=self._fault_event)
        self.loop.lockstep_timeout = (cfg.lockstep_timeout
                                      if (cfg.lockstep and cfg.dut == "external") else None)
        self.loop.on_frame = self.frames.append if self.frames is not None else None
        warm = ""
        if realtime and cfg.warm_up:
            self.rehearsal = self._rehearsal()
            self.rehearsal.attach(clock)  # type: ignore[arg-type]
            warm = ", warm-up"
        if realtime:
            # The CPU latency request lasts as long as the rig runs (stop() drops it).
            self.warnings += realtime_setup(cpu=cpu, spin_us=cfg.spin_us, period=cfg.dt,
                                            stack=self._held)
        # No collector pauses while the rig runs; the clock starts at the first advance.
        self._held.enter_context(no_gc())
        self._clock_started = False
        pinned = f", cpu {cpu}" if cpu is not None else ""
        self._event("start", f"clock {cfg.clock}{pinned}{warm}, bus {spec}, dut {cfg.dut}, "
                    f"seed {cfg.seed}")

    def _rehearsal(self) -> Rehearsal:
        """The real-time clock's warm-up: a shadow of the loop (the same model, drive and
        frames) on a private virtual bus, with its own ring, sharing no state with it."""
        cfg = self.config
        ring = SampleRing(len(RECORD_FIELDS), capacity=256)
        self._shadow_rings.append(ring)
        shadow, _, drive = self._closed_loop(f"virtual:learig-{cfg.rig_id}-rehearsal",
                                             VirtualClock(cfg.dt), ring, emulated=True)
        assert drive is not None
        drive.log = SHADOW_LOG  # its faults are not the rig's: a user must not read them
        return Rehearsal(shadow, ring)

    def _closed_loop(self, spec: str, clock: VirtualClock | RealtimeClock,
                     ring: SampleRing | RingTee, *, emulated: bool,
                     on_fault: Callable[[float, str, str], None] | None = None,
                     ) -> tuple[PlantLoop, FaultInjector, EmulatedDrive | None]:
        """A plant loop on bus ``spec`` behind a fault injector, with the emulated drive
        on its own bus node when ``emulated``; its buses close with the rig."""
        cfg = self.config
        model = make_model(cfg.model, self.params, self.profile, cfg.speed, cfg.dt)
        # The plant talks through the fault injector: a pass-through until a fault is due.
        bus = FaultInjector(open_bus(spec), self.database, on_event=on_fault)
        self._buses.append(bus)
        drive = dut = None
        if emulated:
            dbus = open_bus(spec)
            self._buses.append(dbus)
            drive = EmulatedDrive(self.params, database=self.database)
            dut = DriveNode(dbus, drive)
            bus.attach_drive(drive)
        bus.clock = lambda: clock.now
        limits = SafetyLimits(travel_bump=self.params.strut.travel_bump,
                              travel_rebound=self.params.strut.travel_rebound,
                              peak_force=self.params.actuator.peak_force)
        loop = PlantLoop(model, bus, clock, database=self.database,
                         supervisor=SafetySupervisor(limits), dut=dut,
                         ring=ring)  # type: ignore[arg-type]
        return loop, bus, drive

    def stop(self) -> None:
        """Drain the samples and close the buses."""
        self._drain()
        self._held.close()
        if self.recorder is not None:
            self.recorder.stop()
            self.recorder = None
        for bus in self._buses:
            bus.shutdown()
        self._buses.clear()
        for ring in (self._ring, *self._shadow_rings):
            if ring is not None:
                ring.close()
        self._ring = None
        self._shadow_rings.clear()
        self.rehearsal = None
        self._event("stop")

    def __enter__(self) -> Rig:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- stimulus ---------------------------------------------------------------
    @property
    def _l(self) -> PlantLoop:
        if self.loop is None:
            raise RuntimeError("the rig is not started")
        return self.loop

    @property
    def now(self) -> float:
        """Simulated time, s."""
        return self._l.clock.now

    def _event(self, kind: str, detail: str = "") -> None:
        t = self.loop.clock.now if self.loop is not None else 0.0
        self.events.append(RigEvent(t, kind, detail))

    def set_mode(self, mode: str) -> None:
        """``"active"``, ``"passive"`` or ``"off"``."""
        self._l.set_mode(mode)
        if self.rehearsal is not None:  # the warm-up runs the code paths of the mode
            self.rehearsal.loop.set_mode(mode)
        self._event("mode", mode)

    def set_speed(self, speed: float) -> None:
        """Forward speed, m/s."""
        if not speed >= 0:
            raise ValueError(f"speed must be >= 0 m/s, got {speed}")
        self._l.model.speed = speed
        self._event("speed", f"{speed:g} m/s")

    def set_road(self, profile: road_mod.RoadProfile) -> None:
        """Drive onto a new road profile (from the front axle's position now)."""
        self._l.model.set_road(profile)
        self._event("road", profile.description)

    def set_manoeuvre(self, name: str | object, **kwargs: object) -> None:
        """Start a manoeuvre now (full-vehicle model only): ``step_steer``, ``sine_steer``, ...

        ``name`` may also be a built manoeuvre (a recorded or synthetic drive).

        Raises
        ------
        ConfigError
            On the four-corner model, which has no lateral dynamics.
        """
        model = self._l.model
        if not hasattr(model, "set_manoeuvre"):
            raise ConfigError("rig config", "model",
                              f"manoeuvres need model full_vehicle, not {model.name}")
        model.set_manoeuvre(name, **kwargs)  # type: ignore[attr-defined]
        label = name if isinstance(name, str) else getattr(name, "description", "") or \
            type(name).__name__
        self._event("manoeuvre", f"{label} {kwargs}" if kwargs else label)

    def set_roll_cancellation(self, percent: float) -> None:
        """Roll cancellation the drive is asked for, 0..100 %."""
        if not 0 <= percent <= 100:
            raise ValueError(f"roll cancellation must be 0..100 %, got {percent}")
        self._l.roll_cancellation = percent
        self._event("roll_cancellation", f"{percent:g} %")

    def estop(self) -> None:
        """E-stop now."""
        self._l.estop()
        self._event("estop")

    def rearm(self) -> bool:
        """Leave the safe state (when the demand stream is healthy); True on success."""
        ok = self._l.rearm()
        self._event("rearm", "ok" if ok else "refused: demand stream not healthy")
        return ok

    def set_background(self, work: Callable[[int], object] | None) -> None:
        """Give the loop's idle time to ``work(until_ns)`` (real-time clock only; see
        :class:`~learig.plant_rt.clock.RealtimeClock`): work of this process that would
        otherwise stall the loop between two :meth:`advance` calls, such as writing the
        evidence. It must return by the monotonic time ``until_ns`` it is given. In
        virtual time there is no idle time, and ``work`` is not called. ``None``: none.
        """
        clock = self._l.clock
        if isinstance(clock, RealtimeClock):
            clock.background = work

    def inject_fault(self, fault: FaultSpec | str, start: float = 0.0,
                     duration: float | None = None, **params: Any) -> FaultSpec:
        """Schedule a fault (see :mod:`learig.drivers.faults`); its start and end become events.

        Parameters
        ----------
        fault : FaultSpec or str
            A built fault (absolute times), or a fault type (``drop``, ``sensor_offset``,
            ``overtemp`` ...) with ``start`` (s from now), ``duration`` (s) and ``params``
            (``message``, ``direction``, ``corner``, ``value`` ...).

        Returns
        -------
        FaultSpec
            The scheduled fault.

        Raises
        ------
        ConfigError
            For a malformed fault, or a drive fault without the emulated drive.
        """
        inj = self.faults
        if inj is None or self.loop is None:
            raise RuntimeError("the rig is not started")
        spec = fault if isinstance(fault, FaultSpec) else make_fault(
            fault, self.now + start, duration if duration is not None else math.nan,
            source="inject_fault", database=self.database, **params)
        inj.schedule(spec)
        if spec.layer == "sensor":
            self.loop.sensor_fault = inj.sensor_hook
        return spec

    def _fault_event(self, t: float, kind: str, detail: str) -> None:
        self.events.append(RigEvent(t, kind, detail))

    # -- run --------------------------------------------------------------------
    def advance(self, seconds: float) -> None:
        """Run the loop for ``seconds`` of simulated time."""
        loop = self._l
        n = round(seconds / self.config.dt)
        safe_before = loop.supervisor.safe
        if not self._clock_started:
            loop.clock.start()
            self._clock_started = True
        while n > 0:
            chunk = min(n, DRAIN_EVERY - self._since_drain)
            loop.run(chunk)
            n -= chunk
            self._since_drain += chunk
            if self._since_drain >= DRAIN_EVERY:
                self._drain()
        if loop.supervisor.safe and not safe_before:
            for ev in loop.supervisor.events:
                self._event("safe_state", f"{ev.kind}: {ev.detail}")

    def _drain(self) -> None:
        if self._ring is not None:
            self._store.append(self._ring.pop_all())
        self._since_drain = 0

    # -- read -------------------------------------------------------------------
    def records(self) -> NDArray[np.float64]:
        """Every cycle record so far, one row per cycle (columns :data:`RECORD_FIELDS`).

        A view of the rig's store, not a copy: cheap to call often; later cycles do
        not change an array already returned. Empty when the config keeps no records.
        """
        self._drain()
        return self._store.view()

    def signal(self, name: str, since: float = 0.0) -> NDArray[np.float64]:
        """One recorded signal (a :data:`RECORD_FIELDS` name) from time ``since`` (s)."""
        if name not in RECORD_FIELDS:
            raise KeyError(f"unknown signal {name!r}; known: {', '.join(RECORD_FIELDS)}")
        r = self.records()
        return r[r[:, 0] >= since - 1e-12, RECORD_FIELDS.index(name)]

    @property
    def safe(self) -> bool:
        """Whether the rig is in its safe state."""
        return self._l.supervisor.safe

    def timing(self) -> dict[str, Any]:
        """The loop's timing histograms and counters."""
        loop = self._l
        out = loop.clock.timing.summary()
        out["dropped_samples"] = self._ring.dropped if self._ring is not None else 0
        out["lockstep_misses"] = loop.lockstep_misses
        out["clock"] = self.config.clock
        return out

    def health(self) -> dict[str, Any]:
        """Supervisor and E2E counters, timing, safe state."""
        sup = self._l.supervisor
        return {
            "safe": sup.safe,
            "safety_events": [dataclasses.asdict(e) for e in sup.events],
            "e2e_failures": sup.e2e_failures,
            "demands_received": sup.demands_received,
            "demand_timeouts": sup.demand_timeouts,
            "timing": self.timing(),
        }


def rig_dir(out: str | Path | None) -> Path | None:
    """The output folder, created (``None`` stays ``None``)."""
    if out is None:
        return None
    p = Path(out)
    p.mkdir(parents=True, exist_ok=True)
    return p


__all__ = ["RECORD_FIELDS", "Rig", "RigConfig", "RigEvent", "rig_dir"]
