"""Fault injection at the plant's CAN port, on its sensors and in the emulated drive.

:class:`FaultInjector` is a python-can bus (a :class:`can.BusABC` proxy) around
the plant's own bus: the rig hands it to the plant loop in place of that bus,
so the loop's code does not change and every frame between plant and DUT
passes through it, under either clock. Faults are scheduled on the rig's run
clock (simulated seconds: the virtual clock's time, or the real-time clock's
cycle time) and act on the frames of one message in one direction:

``tx``
    frames the plant sends to the DUT (``StrutState``, ``StrutTruth``,
    ``BodyMotion``, ``RigControl``);
``rx``
    frames the DUT sends to the plant (``ForceDemand``, ``DriveStatus``).

CAN fault types (:data:`FAULT_TYPES`):

``drop``
    the frames do not arrive.
``delay``
    each frame arrives ``delay`` s late (in order; frames sent after the fault
    queue behind the late ones, as on a congested gateway).
``duplicate``
    each frame arrives twice (the E2E receiver sees ``REPEATED``).
``reorder``
    frames arrive in swapped pairs (``WRONG_SEQUENCE`` at the receiver).
``corrupt_crc``
    the E2E CRC bytes are inverted (``ERROR`` at the receiver).
``freeze_counter``
    the alive counter stays at its value at the fault's start; the CRC is
    recomputed, so only the counter gives it away (``REPEATED``).
``stuck``
    one signal (``signal``) holds ``value`` (default: its value when the fault
    starts); counter and CRC are rewritten valid, so E2E cannot see it.
``silence``
    the node (``node: plant`` or ``drive``) is bus-off: none of its frames
    arrive.

Sensor faults (plant side, the ``StrutDisp`` sensor of ``corner`` or ``all``
corners, through the loop's sensor hook :meth:`FaultInjector.sensor_hook`):
``sensor_offset`` (adds ``value``, m), ``sensor_gain`` (multiplies by
``value``), ``sensor_stuck`` (holds ``value`` or the reading at the start),
``sensor_noise`` (adds white noise of RMS ``amplitude``, m, seeded),
``sensor_spike`` (adds ``value`` for the fault's duration, default one step).

Drive faults (the in-process :class:`~learig.drivers.emulated.EmulatedDrive`
only, :meth:`FaultInjector.attach_drive`; on the real rig these are physical:
a heated winding, an open phase, a lowered DC-link supply): ``overtemp``
(the winding of ``corner`` held at ``temperature`` °C, default 160: thermal
derating, ``FaultOvertemp``), ``phase_loss`` (the corner's force capacity
scaled by ``factor``, default 0.5), ``undervoltage`` (every corner's force
capacity scaled by ``factor``, default 0.5). The DBC has no phase-loss or
undervoltage flag: the drive reports them as ``Derate_*`` with the lowered
``ForceLimit_*``.

Every fault's start and end is reported to ``on_event`` (the rig puts them in
its events, hence in the evidence). The injector also watches the DUT's
frames as they arrive at the port, before any fault acts on them
(:class:`DutObserver`): its ``DriveState`` and its ``DriveStatus`` flags, with
the time of each change, which is what the fault checks judge.
"""

from __future__ import annotations

import math
import random
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import can

from learig.drivers.codec import MessageCodec
from learig.drivers.database import RigDatabase, load_database
from learig.drivers.e2e import profile5_crc
from learig.errors import ConfigError, DbcError

CORNERS = ("FL", "FR", "RL", "RR")

#: Fault type -> (layer, one-line description). Layers: ``can``, ``sensor``, ``drive``.
FAULT_TYPES: dict[str, tuple[str, str]] = {
    "drop": ("can", "frames of the message do not arrive"),
    "delay": ("can", "frames arrive `delay` s late, in order"),
    "duplicate": ("can", "each frame arrives twice"),
    "reorder": ("can", "frames arrive in swapped pairs"),
    "corrupt_crc": ("can", "the E2E CRC is inverted"),
    "freeze_counter": ("can", "the alive counter holds, CRC recomputed"),
    "stuck": ("can", "one signal holds a value, E2E valid"),
    "silence": ("can", "one node is bus-off (node: plant or drive)"),
    "sensor_offset": ("sensor", "StrutDisp reads `value` m more"),
    "sensor_gain": ("sensor", "StrutDisp reads `value` times the travel"),
    "sensor_stuck": ("sensor", "StrutDisp holds `value` (default: the reading at the start)"),
    "sensor_noise": ("sensor", "StrutDisp gets white noise of RMS `amplitude` m"),
    "sensor_spike": ("sensor", "StrutDisp reads `value` m more for the duration"),
    "overtemp": ("drive", "winding of `corner` held at `temperature` degC"),
    "phase_loss": ("drive", "force capacity of `corner` scaled by `factor`"),
    "undervoltage": ("drive", "force capacity of every corner scaled by `factor`"),
}

#: Parameters each fault type takes besides type, start, duration, name.
PARAMS: dict[str, frozenset[str]] = {
    "drop": frozenset({"message", "direction"}),
    "delay": frozenset({"message", "direction", "delay"}),
    "duplicate": frozenset({"message", "direction"}),
    "reorder": frozenset({"message", "direction"}),
    "corrupt_crc": frozenset({"message", "direction"}),
    "freeze_counter": frozenset({"message", "direction"}),
    "stuck": frozenset({"message", "direction", "signal", "value"}),
    "silence": frozenset({"node", "direction"}),
    "sensor_offset": frozenset({"corner", "value"}),
    "sensor_gain": frozenset({"corner", "value"}),
    "sensor_stuck": frozenset({"corner", "value"}),
    "sensor_noise": frozenset({"corner", "amplitude", "seed"}),
    "sensor_spike": frozenset({"corner", "value"}),
    "overtemp": frozenset({"corner", "temperature"}),
    "phase_loss": frozenset({"corner", "factor"}),
    "undervoltage": frozenset({"factor"}),
}


@dataclass(frozen=True)
class FaultSpec:
    """One fault: what, where, when.

    Attributes
    ----------
    type : str
        A :data:`FAULT_TYPES` name.
    start : float
        Start on the run clock, s (absolute).
    duration : float
        How long it acts, s.
    name : str
        Label in events and measurement names (default from type, target and duration).
    message : str or None
        Target message (CAN faults but ``silence``).
    direction : {"tx", "rx"} or None
        ``tx`` plant to DUT, ``rx`` DUT to plant (from the message's sender when omitted).
    signal : str or None
        ``stuck``: the signal that holds.
    value : float or None
        ``stuck``, ``sensor_*``: the value (signal units; m for the sensor, a factor for
        ``sensor_gain``).
    delay : float
        ``delay``: how late the frames arrive, s.
    node : str or None
        ``silence``: ``plant`` or ``drive``.
    corner : str or None
        Sensor and drive faults: ``FL`` .. ``RR`` or ``all``.
    amplitude : float
        ``sensor_noise``: RMS noise, m.
    seed : int
        ``sensor_noise``: noise seed.
    temperature : float
        ``overtemp``: winding temperature held, °C.
    factor : float
        ``phase_loss``, ``undervoltage``: remaining share of the force capacity.
    """

    type: str
    start: float
    duration: float
    name: str = ""
    message: str | None = None
    direction: str | None = None
    signal: str | None = None
    value: float | None = None
    delay: float = 0.0
    node: str | None = None
    corner: str | None = None
    amplitude: float = 0.0
    seed: int = 0
    temperature: float = 160.0
    factor: float = 0.5

    @property
    def end(self) -> float:
        """End on the run clock, s."""
        return self.start + self.duration

    @property
    def layer(self) -> str:
        """``can``, ``sensor`` or ``drive``."""
        return FAULT_TYPES[self.type][0]

    def describe(self) -> str:
        """One line for events and reports."""
        what = self.type
        if self.layer == "can":
            target = self.message or f"node {self.node}"
            what += f" {target} ({self.direction})"
            if self.type == "delay":
                what += f" by {1e3 * self.delay:g} ms"
            if self.type == "stuck":
                what += f" {self.signal}" + (f" = {self.value:g}" if self.value is not None
                                             else " at its value")
        else:
            if self.corner:
                what += f" {self.corner}"
            if self.type in ("phase_loss", "undervoltage"):
                what += f" x{self.factor:g}"
            elif self.type == "overtemp":
                what += f" {self.temperature:g} degC"
            elif self.type == "sensor_noise":
                what += f" {1e3 * self.amplitude:g} mm RMS"
            elif self.value is not None:
                what += f" {self.value:g}"
        return f"{what} for {1e3 * self.duration:g} ms [{self.name}]"


def default_name(spec: FaultSpec) -> str:
    """``drop_ForceDemand_50ms``: type, target and duration, for measurement names."""
    target = spec.message or spec.node or spec.corner or "all"
    if spec.type == "stuck" and spec.signal:
        target = spec.signal
    return f"{spec.type}_{target}_{1e3 * spec.duration:g}ms"


def make_fault(type: str, start: float, duration: float, *, source: str = "fault",
               database: RigDatabase | None = None, **params: Any) -> FaultSpec:
    """A validated :class:`FaultSpec`.

    Parameters
    ----------
    type : str
        A :data:`FAULT_TYPES` name.
    start, duration : float
        On the run clock, s.
    source : str
        Where the fault is declared (errors name it).
    database : RigDatabase, optional
        The DBC the message and signal names are checked against (default the shipped one).
    **params
        The type's parameters (:data:`PARAMS`), and ``name``.

    Raises
    ------
    ConfigError
        Naming ``source``, the field and the reason (unknown type or parameter,
        unknown message or signal, wrong direction, bad number).
    """
    if type not in FAULT_TYPES:
        raise ConfigError(source, "type", f"unknown fault type {type!r}; known: "
                          f"{', '.join(FAULT_TYPES)}")
    allowed = PARAMS[type] | {"name"}
    extra = sorted(set(params) - allowed)
    if extra:
        raise ConfigError(source, extra[0], f"not a parameter of {type}; known: "
                          f"{sorted(allowed)}")
    for key, val in (("start", start), ("duration", duration)):
        if isinstance(val, bool) or not isinstance(val, int | float) or not math.isfinite(val):
            raise ConfigError(source, key, f"not a number: {val!r}")
    if start < 0:
        raise ConfigError(source, "start", f"must be >= 0 s, got {start}")
    if not duration > 0:
        raise ConfigError(source, "duration", f"must be positive, got {duration}")
    kw: dict[str, Any] = {}
    for key in ("value", "delay", "amplitude", "temperature", "factor"):
        if key in params:
            v = params[key]
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ConfigError(source, key, f"not a number: {v!r}")
            kw[key] = float(v)
    layer = FAULT_TYPES[type][0]
    rdb = database or load_database()
    direction = params.get("direction")
    if direction is not None and direction not in ("tx", "rx"):
        raise ConfigError(source, "direction", f"{direction!r}: expected tx (plant to DUT) "
                          "or rx (DUT to plant)")
    if layer == "can" and type != "silence":
        msg = params.get("message")
        if not isinstance(msg, str) or msg not in rdb.messages:
            raise ConfigError(source, "message", f"{msg!r}: expected a DBC message; known: "
                              f"{', '.join(sorted(rdb.messages))}")
        sender = "tx" if "Plant" in (rdb[msg].message.senders or ["Plant"]) else "rx"
        if direction is not None and direction != sender:
            raise ConfigError(source, "direction", f"{msg} goes {sender} (sent by "
                              f"{'the plant' if sender == 'tx' else 'the DUT'}), not {direction}")
        kw["message"], kw["direction"] = msg, sender
        if type in ("corrupt_crc", "freeze_counter") and rdb[msg].e2e is None:
            raise ConfigError(source, "message", f"{msg} has no E2E protection to corrupt")
        if type == "delay" and not kw.get("delay", 0.0) > 0:
            raise ConfigError(source, "delay", "a delay fault needs delay > 0 s")
        if type == "stuck":
            sig = params.get("signal")
            names = MessageCodec(rdb[msg].message).signal_names
            if sig not in names:
                raise ConfigError(source, "signal", f"{sig!r}: not a signal of {msg}; known: "
                                  f"{', '.join(names)}")
            kw["signal"] = sig
    elif type == "silence":
        node = params.get("node")
        if node is None and direction is not None:
            node = "plant" if direction == "tx" else "drive"
        if node not in ("plant", "drive"):
            raise ConfigError(source, "node", f"{node!r}: expected plant or drive")
        kw["node"], kw["direction"] = node, ("tx" if node == "plant" else "rx")
        if direction is not None and direction != kw["direction"]:
            raise ConfigError(source, "direction", f"node {node} sends {kw['direction']}")
    else:
        corner = params.get("corner", "all" if type == "undervoltage" else None)
        if type == "undervoltage":
            corner = "all"
        if corner not in (*CORNERS, "all"):
            raise ConfigError(source, "corner", f"{corner!r}: expected FL, FR, RL, RR or all")
        if type in ("overtemp", "phase_loss") and corner == "all":
            pass  # every winding, every phase: allowed
        kw["corner"] = corner
        if type in ("sensor_offset", "sensor_gain", "sensor_spike") and "value" not in kw:
            raise ConfigError(source, "value", f"{type} needs a value")
        if type == "sensor_noise":
            if not kw.get("amplitude", 0.0) > 0:
                raise ConfigError(source, "amplitude", "sensor_noise needs amplitude > 0 m")
            seed = params.get("seed", 0)
            if isinstance(seed, bool) or not isinstance(seed, int):
                raise ConfigError(source, "seed", f"not a whole number: {seed!r}")
            kw["seed"] = seed
        if type in ("phase_loss", "undervoltage") and not 0 <= kw.get("factor", 0.5) <= 1:
            raise ConfigError(source, "factor", f"must be 0..1, got {kw['factor']}")
    name = params.get("name")
    if name is not None and (not isinstance(name, str) or not name.strip()):
        raise ConfigError(source, "name", f"must be a non-empty string, got {name!r}")
    spec = FaultSpec(type=type, start=float(start), duration=float(duration), **kw)
    return replace(spec, name=name.strip() if name else default_name(spec))


# ---------------------------------------------------------------------------------------
@dataclass
class DutObserver:
    """What the DUT says on the bus, with the time of each change (run clock, s).

    Fed every frame as it arrives at the plant's port, before any fault acts
    on it: so a fault that hides the DUT's frames from the plant does not hide
    the DUT's reaction from the checks.

    Attributes
    ----------
    states : list of (float, int)
        ``(time, DriveState)`` at each change, from ``ForceDemand``.
    flags : list of (float, frozenset)
        ``(time, set flags)`` at each change, from ``DriveStatus``: the
        ``Fault*`` and ``Derate_*`` signals that are 1.
    """

    force_id: int
    status_codec: MessageCodec
    states: list[tuple[float, int]] = field(default_factory=list)
    flags: list[tuple[float, frozenset[str]]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self._status_id = self.status_codec.frame_id
        flags = [lay for lay in self.status_codec.layouts
                 if lay.name.startswith(("Fault", "Derate_"))]
        # Flags are one-bit fields (little-endian bit numbering): read from their byte, so
        # a frame is decoded only when asked for (``status``), not once per frame here.
        bad = [lay.name for lay in flags if (lay.length, lay.scale, lay.offset, lay.signed,
                                             lay.is_float) != (1, 1, 0, False, False)]
        if bad:
            raise DbcError(self.status_codec.name, bad[0],
                           "a Fault*/Derate_* flag must be a one-bit unsigned signal")
        self._flag_bits = tuple((lay.name, lay.start // 8, 1 << (lay.start % 8))
                                for lay in flags)
        self._state = -1
        self._flags: frozenset[str] | None = None
        self._status_data: bytes | bytearray | None = None

    @property
    def status(self) -> dict[str, float] | None:
        """The latest ``DriveStatus`` values by signal name (None before the first)."""
        data = self._status_data
        if data is None:
            return None
        v = self.status_codec.decode_values(data)
        return dict(zip(self.status_codec.signal_names, v, strict=True))

    def see(self, fid: int, data: bytes | bytearray, now: Callable[[], float]) -> None:
        """Take one frame from the DUT; ``now()`` gives the run time."""
        if fid == self.force_id:
            if len(data) > 3 and data[3] != self._state:
                self._state = data[3]
                self.states.append((now(), data[3]))
        elif fid == self._status_id and len(data) == self.status_codec.length:
            self._status_data = bytes(data)  # a backend may reuse its buffer
            flags = frozenset([n for n, byte, bit in self._flag_bits if data[byte] & bit])
            if flags != self._flags:
                self._flags = flags
                self.flags.append((now(), flags))

    def state_at(self, t: float) -> int | None:
        """The DUT's ``DriveState`` at run time ``t`` (None before the first frame)."""
        out = None
        for ts, s in self.states:
            if ts > t + 1e-12:
                break
            out = s
        return out

    def first_state(self, states: Sequence[int], since: float,
                    until: float = math.inf) -> float | None:
        """First time in ``[since, until]`` the DUT was in one of ``states`` (s), or None."""
        prev = self.state_at(since)
        if prev in states:
            return since
        for ts, s in self.states:
            if since < ts <= until and s in states:
                return ts
        return None

    def flags_at(self, t: float) -> frozenset[str]:
        """The flags set in the DUT's ``DriveStatus`` at run time ``t``.

        Parameters
        ----------
        t : float
            Run time, s.

        Returns
        -------
        frozenset of str
            The ``Fault*`` and ``Derate_*`` signals that were 1 in the last
            ``DriveStatus`` before or at ``t`` (empty before the first).
        """
        out: frozenset[str] = frozenset()
        for ts, f in self.flags:
            if ts > t + 1e-12:
                break
            out = f
        return out

    def first_flag(self, name: str, since: float, until: float = math.inf) -> float | None:
        """First time in ``[since, until]`` the flag ``name`` was set (s), or None."""
        prev: frozenset[str] = frozenset()
        for ts, f in self.flags:
            if ts <= since:
                prev = f
            elif ts <= until and name in f:
                return ts
        return since if name in prev else None


# ---------------------------------------------------------------------------------------
class _Active:
    """A CAN fault being applied, with its per-fault state."""

    __slots__ = ("data_id", "frozen", "held", "spec", "stuck_index", "stuck_value")

    def __init__(self, spec: FaultSpec, data_id: int | None,
                 stuck_index: int | None) -> None:
        self.spec = spec
        self.data_id = data_id
        self.held: can.Message | None = None
        self.frozen: int | None = None
        self.stuck_index = stuck_index
        self.stuck_value = spec.value


def _copy(msg: can.Message, data: bytes | bytearray | None = None) -> can.Message:
    return can.Message(arbitration_id=msg.arbitration_id,
                       data=bytes(msg.data) if data is None else bytes(data),
                       is_extended_id=msg.is_extended_id, is_fd=msg.is_fd,
                       bitrate_switch=msg.bitrate_switch, timestamp=msg.timestamp)


class FaultInjector(can.BusABC):
    """The plant's bus with faults: a python-can bus proxy (see the module docstring).

    Parameters
    ----------
    bus : can.BusABC
        The plant's own bus.
    database : RigDatabase, optional
        The DBC (message ids, E2E data ids, signals).
    clock : callable, optional
        Returns the run time, s (the rig sets it to its loop clock).
    on_event : callable, optional
        ``on_event(time, kind, detail)`` at each fault start (``fault_start``) and end
        (``fault_end``).

    Attributes
    ----------
    faults : dict
        Every scheduled fault by name.
    observer : DutObserver
        The DUT's state and flags as they arrived.
    counts : dict
        Frames dropped, delayed, duplicated, reordered, corrupted, rewritten.
    """

    def __init__(self, bus: can.BusABC, database: RigDatabase | None = None,
                 clock: Callable[[], float] | None = None,
                 on_event: Callable[[float, str, str], None] | None = None) -> None:
        self.inner = bus
        self.db = rdb = database or load_database()
        self.clock: Callable[[], float] = clock or (lambda: 0.0)
        self.on_event = on_event
        self.channel_info = f"faults on {getattr(bus, 'channel_info', 'bus')}"
        self.faults: dict[str, FaultSpec] = {}
        self.counts = dict.fromkeys(("dropped", "delayed", "duplicated", "reordered",
                                     "corrupted", "rewritten"), 0)
        self._codecs = {info.frame_id: MessageCodec(info.message)
                        for info in rdb.messages.values()}
        self._data_id = {info.frame_id: info.e2e.data_id for info in rdb.messages.values()
                         if info.e2e is not None}
        self.observer = DutObserver(rdb["ForceDemand"].frame_id,
                                    self._codecs[rdb["DriveStatus"].frame_id])
        self._see = self.observer.see
        self._pending: list[FaultSpec] = []
        self._next = math.inf  # run time of the next start or end
        self._can: dict[str, dict[int | None, list[_Active]]] = {"tx": {}, "rx": {}}
        self._sensor: list[tuple[FaultSpec, list[float | None], random.Random | None]] = []
        self._drive: Any = None
        self._drive_active: list[FaultSpec] = []
        self._held: dict[str, dict[int, deque[tuple[float, can.Message]]]] = {"tx": {},
                                                                               "rx": {}}
        self._rx_ready: deque[can.Message] = deque()
        self._busy = False  # anything scheduled, active or held: the slow path
        self.events: list[tuple[float, str, str]] = []
        super().__init__(channel=getattr(bus, "channel_info", None))

    # -- schedule -------------------------------------------------------------------------
    def schedule(self, spec: FaultSpec) -> None:
        """Add a fault; it acts from ``spec.start`` to ``spec.end`` on the run clock.

        Raises
        ------
        ConfigError
            For a fault name already used, or a drive fault with no drive attached.
        """
        if spec.name in self.faults:
            raise ConfigError("fault", "name", f"fault name {spec.name!r} used twice")
        if spec.layer == "drive" and self._drive is None:
            raise ConfigError("fault", "type", f"{spec.type} needs the in-process emulated "
                              "drive (dut: emulated); on the real rig it is a physical fault")
        self.faults[spec.name] = spec
        self._pending.append(spec)
        self._pending.sort(key=lambda s: s.start)
        self._busy = True
        self._next = min(self._next, spec.start)

    def attach_drive(self, drive: Any) -> None:
        """Let drive faults act on ``drive`` (an :class:`~learig.drivers.emulated.EmulatedDrive`).

        A drive fault acts through the fault inputs of the drive's per-corner
        winding models (:class:`~learig.drivers.thermal.WindingThermal`: the share
        of the force limit left, a temperature held), which the drive's compiled
        step reads; with no fault acting they change nothing.
        """
        self._drive = drive

    def active(self, now: float | None = None) -> list[FaultSpec]:
        """Faults acting at ``now`` (default the clock's time)."""
        t = self.clock() if now is None else now
        return [s for s in self.faults.values() if s.start <= t < s.end]

    def _emit(self, t: float, kind: str, spec: FaultSpec) -> None:
        detail = spec.describe()
        self.events.append((t, kind, detail))
        if self.on_event is not None:
            self.on_event(t, kind, detail)

    def _update(self, now: float) -> None:
        """Start and end the faults due at ``now``."""
        if now < self._next:
            return
        while self._pending and self._pending[0].start <= now:
            spec = self._pending.pop(0)
            self._start(spec, now)
        for direction, table in self._can.items():
            for key, acts in list(table.items()):
                for a in list(acts):
                    if a.spec.end <= now:
                        acts.remove(a)
                        if a.held is not None:  # a reordered frame still held goes out now
                            self._queue(direction, a.held, now)
                        self._emit(a.spec.end, "fault_end", a.spec)
                if not acts:
                    del table[key]
        for entry in list(self._sensor):
            if entry[0].end <= now:
                self._sensor.remove(entry)
                self._emit(entry[0].end, "fault_end", entry[0])
        for spec in list(self._drive_active):
            if spec.end <= now:
                self._drive_active.remove(spec)
                self._apply_drive()
                self._emit(spec.end, "fault_end", spec)
        ends = [a.spec.end for t in self._can.values() for acts in t.values() for a in acts]
        ends += [e[0].end for e in self._sensor] + [s.end for s in self._drive_active]
        self._next = min([*ends, *(s.start for s in self._pending[:1]), math.inf])
        self._settle()

    def _settle(self) -> None:
        """Back to the pass-through path once nothing is scheduled, active or held."""
        self._busy = (self._next < math.inf or any(self._held["tx"].values())
                      or any(self._held["rx"].values()) or bool(self._rx_ready))

    def _start(self, spec: FaultSpec, now: float) -> None:
        if spec.layer == "can":
            fid = None if spec.type == "silence" else self.db[spec.message or ""].frame_id
            idx = None
            if spec.type == "stuck":
                idx = self._codecs[fid].index(spec.signal or "")  # type: ignore[index]
            act = _Active(spec, self._data_id.get(fid) if fid is not None else None, idx)
            self._can[spec.direction or "tx"].setdefault(fid, []).append(act)
        elif spec.layer == "sensor":
            rng = random.Random(spec.seed) if spec.type == "sensor_noise" else None
            self._sensor.append((spec, [spec.value] * 4, rng))
        else:
            self._drive_active.append(spec)
            self._apply_drive()
        self._emit(spec.start, "fault_start", spec)

    def _apply_drive(self) -> None:
        for i, th in enumerate(self._drive.thermal.values()):  # FL..RR
            scale, hold = 1.0, None
            for s in self._drive_active:
                if s.corner not in (CORNERS[i], "all"):
                    continue
                if s.type == "overtemp":
                    hold = max(hold or -math.inf, s.temperature)
                else:
                    scale *= s.factor
            th.scale, th.hold = scale, hold  # the hold raises the winding at once

    # -- the frame path -------------------------------------------------------------------
    def _queue(self, direction: str, msg: can.Message, due: float) -> None:
        self._held[direction].setdefault(msg.arbitration_id, deque()).append((due, msg))
        self._busy = True

    def _due(self, direction: str, now: float) -> list[can.Message]:
        out = []
        for q in self._held[direction].values():
            while q and q[0][0] <= now + 1e-12:
                out.append(q.popleft()[1])
        return out

    def _apply(self, direction: str, msg: can.Message, now: float) -> list[can.Message]:
        table = self._can[direction]
        fid = msg.arbitration_id
        acts = table.get(None) or table.get(fid)
        q = self._held[direction].get(fid)
        if not acts:
            if q:  # behind frames still delayed: keep the order
                self._queue(direction, msg, now)
                return []
            return [msg]
        c = self.counts
        a = acts[-1]  # the newest fault on the message wins
        kind = a.spec.type
        if kind in ("drop", "silence"):
            c["dropped"] += 1
            return []
        if kind == "delay":
            c["delayed"] += 1
            self._queue(direction, msg, now + a.spec.delay)
            return []
        if kind == "duplicate":
            c["duplicated"] += 1
            return [msg, _copy(msg)]
        if kind == "reorder":
            if a.held is None:
                a.held = msg
                return []
            held, a.held = a.held, None
            c["reordered"] += 2
            return [msg, held]
        data = bytearray(msg.data)
        if kind == "corrupt_crc":
            data[0] ^= 0xFF
            data[1] ^= 0xFF
            c["corrupted"] += 1
            return [_copy(msg, data)]
        if len(data) < 3 or (a.data_id is None and kind == "freeze_counter"):
            return [msg]
        if kind == "freeze_counter":
            if a.frozen is None:
                a.frozen = data[2]
            data[2] = a.frozen
        elif kind == "stuck":
            codec = self._codecs[fid]
            if len(data) != codec.length:
                return [msg]
            values = list(codec.decode_values(data))
            if a.stuck_value is None:
                a.stuck_value = values[a.stuck_index]  # type: ignore[index]
            values[a.stuck_index] = a.stuck_value  # type: ignore[index]
            body = bytearray(codec.encode_values(values))
            body[:3] = data[:3]
            data = body
        if a.data_id is not None:
            crc = profile5_crc(data, a.data_id)
            data[0], data[1] = crc & 0xFF, crc >> 8
        c["rewritten"] += 1
        return [_copy(msg, data)]

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Send a plant frame through the ``tx`` faults."""
        if not self._busy:
            self.inner.send(msg, timeout)
            return
        now = self.clock()
        self._update(now)
        send = self.inner.send
        for m in self._due("tx", now):
            send(m, timeout)
        for m in self._apply("tx", msg, now):
            send(m, timeout)
        if self._next == math.inf:
            self._settle()

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """Receive a DUT frame through the ``rx`` faults (watched before they act)."""
        if not self._busy:
            msg = self.inner.recv(timeout)
            if msg is not None and not msg.is_error_frame:
                self._see(msg.arbitration_id, msg.data, self.clock)
            return msg
        now = self.clock()
        self._update(now)
        ready = self._rx_ready
        ready.extend(self._due("rx", now))
        while True:
            if ready:
                return ready.popleft()
            msg = self.inner.recv(timeout)
            if msg is None:
                if self._next == math.inf:
                    self._settle()
                return None
            if msg.is_error_frame:
                return msg
            self._see(msg.arbitration_id, msg.data, self.clock)
            ready.extend(self._apply("rx", msg, now))
            if not ready and timeout:  # a fault ate it; wait no longer than asked
                return None

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return self.recv(timeout), True

    # -- the sensor hook ------------------------------------------------------------------
    def sensor_hook(self, now: float, disp: Sequence[float]) -> Sequence[float]:
        """The displacement each corner's sensor reports at ``now`` (m), faults applied.

        The plant loop calls it with the (calibration-hooked) readings ``FL..RR``.
        """
        self._update(now)
        if not self._sensor:
            return disp
        out = list(disp)
        for spec, held, rng in self._sensor:
            for i, c in enumerate(CORNERS):
                if spec.corner not in (c, "all"):
                    continue
                kind = spec.type
                if kind == "sensor_offset" or kind == "sensor_spike":
                    out[i] += spec.value or 0.0
                elif kind == "sensor_gain":
                    out[i] *= spec.value if spec.value is not None else 1.0
                elif kind == "sensor_stuck":
                    if held[i] is None:
                        held[i] = out[i]
                    out[i] = held[i]  # type: ignore[assignment]
                elif rng is not None:
                    out[i] += rng.gauss(0.0, spec.amplitude)
        return out

    # -- python-can housekeeping ----------------------------------------------------------
    def shutdown(self) -> None:
        """Shut the wrapped bus down."""
        super().shutdown()
        self.inner.shutdown()

    @property
    def state(self) -> can.BusState:  # type: ignore[override]
        """The wrapped bus's state."""
        return self.inner.state

    def fileno(self) -> int:
        """The wrapped bus's file descriptor (where it has one)."""
        return self.inner.fileno()


def schedule_from_mapping(injector: FaultInjector, data: Mapping[str, Any], now: float,
                          source: str = "fault") -> FaultSpec:
    """Schedule a fault given as a mapping (``type``, ``start`` relative to ``now``, ...)."""
    params = dict(data)
    kind = params.pop("type", None)
    start = params.pop("start", 0.0)
    duration = params.pop("duration", None)
    if duration is None:
        raise ConfigError(source, "duration", "missing")
    spec = make_fault(str(kind), now + start, duration, source=source,
                      database=injector.db, **params)
    injector.schedule(spec)
    return spec


__all__ = ["FAULT_TYPES", "PARAMS", "DutObserver", "FaultInjector", "FaultSpec",
           "default_name", "make_fault", "schedule_from_mapping"]
