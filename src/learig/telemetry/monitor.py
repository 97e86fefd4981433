"""The live terminal dashboard: a pure state model and its Zenoh plumbing.

:class:`MonitorState` ingests decoded samples and liveliness changes and
renders a rich renderable; it knows nothing of Zenoh, so tests feed it real
received data and check the text. :class:`Monitor` subscribes to
``learig/<rig>/**`` and the rig's liveliness tokens and feeds the state.
It waits for a rig that is not up yet and survives plant restarts (the
Zenoh peer reconnects to the hub endpoint by itself).
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import zenoh
from rich.console import Group, RenderableType
from rich.panel import Panel
from rich.progress_bar import ProgressBar
from rich.table import Table
from rich.text import Text

from learig.errors import TelemetryError
from learig.telemetry import keys
from learig.telemetry.codec import decode
from learig.telemetry.config import DEFAULT_PORT, describe, load_config
from learig.telemetry.session import open_session

#: Strut travel limit, m (the LEA stroke, ± from static).
TRAVEL_LIMIT_M = 0.065
#: Actuator force limit, N (the LEA peak force).
FORCE_LIMIT_N = 5000.0
#: No sample for longer than this (s) and the data is STALE.
DEFAULT_STALE_S = 0.5

#: Streams whose age decides the rig status (the periodic ones).
_PERIODIC = ("plant/state", "drive/status", "rig/health")


def _num(sample: Mapping[str, Any] | None, key: str) -> float | None:
    value = None if sample is None else sample.get(key)
    return float(value) if isinstance(value, int | float) else None


def _fmt(value: float | None, spec: str = ".1f") -> str:
    return "-" if value is None else format(value, spec)


def _against(value: float | None, limit: float, scale: float, spec: str) -> Text:
    """``value`` (scaled for display) coloured by how close it is to ``limit``."""
    if value is None:
        return Text("-", style="dim")
    frac = abs(value) / limit
    style = "red bold" if frac >= 0.9 else "yellow" if frac >= 0.7 else "green"
    return Text(f"{format(value * scale, spec)} ({frac:4.0%})", style=style)


class MonitorState:
    """What a monitor knows about one rig, and how it looks.

    Thread-safe: Zenoh callbacks ingest while the UI thread renders.

    Parameters
    ----------
    rig_id : str
        The rig watched.
    stale_after : float
        Seconds without a periodic sample after which the data is STALE.
    clock : callable
        Monotonic clock in seconds (injectable for tests).
    travel_limit : float
        Strut travel limit, m.
    force_limit : float
        Actuator force limit, N.
    max_events : int
        How many recent sequence events to keep.
    """

    def __init__(self, rig_id: str = keys.DEFAULT_RIG, stale_after: float = DEFAULT_STALE_S,
                 clock: Callable[[], float] = time.monotonic,
                 travel_limit: float = TRAVEL_LIMIT_M, force_limit: float = FORCE_LIMIT_N,
                 max_events: int = 6) -> None:
        self.rig_id = keys.check_rig_id(rig_id)
        self.stale_after = float(stale_after)
        self.clock = clock
        self.travel_limit = travel_limit
        self.force_limit = force_limit
        self.connection = ""
        self._lock = threading.Lock()
        self.latest: dict[str, dict[str, Any]] = {}
        self.received_at: dict[str, float] = {}
        self.counts: dict[str, int] = {}
        self.alive: dict[str, bool] = {}
        self.restarts = 0
        self.events: deque[tuple[float, str, str]] = deque(maxlen=max_events)

    # ---- ingest -------------------------------------------------------------

    def ingest(self, stream: str, sample: Mapping[str, Any], now: float | None = None) -> None:
        """Take one decoded sample of ``stream`` (unknown streams are ignored)."""
        if stream not in keys.STREAMS:
            return
        now = self.clock() if now is None else now
        with self._lock:
            self.latest[stream] = dict(sample)
            self.received_at[stream] = now
            self.counts[stream] = self.counts.get(stream, 0) + 1
            if stream == "sequence/events":
                self.events.append((float(sample.get(keys.TIME_FIELD) or 0.0),
                                    str(sample.get("level", "info")), str(sample.get("text", ""))))

    def ingest_payload(self, key: str, payload: bytes, now: float | None = None) -> bool:
        """Take a raw Zenoh sample; True if it was one of this rig's streams.

        Samples of other rigs, other keys and undecodable payloads are ignored:
        a monitor must not fall over on someone else's traffic.
        """
        try:
            rig, rest = keys.split_key(key)
        except TelemetryError:
            return False
        if rig != self.rig_id or rest not in keys.STREAMS:
            return False
        try:
            sample = decode(payload)
        except TelemetryError:
            return False
        self.ingest(rest, sample, now)
        return True

    def set_alive(self, process: str, alive: bool) -> None:
        """Record a liveliness change of ``process``."""
        with self._lock:
            if alive and process == "plant" and self.alive.get("plant") is False:
                self.restarts += 1
            self.alive[process] = alive

    def ingest_liveliness(self, key: str, alive: bool) -> bool:
        """Take a liveliness sample ``learig/<rig>/alive/<process>``; True if it is ours."""
        try:
            rig, rest = keys.split_key(key)
        except TelemetryError:
            return False
        head, _, process = rest.partition("/")
        if rig != self.rig_id or head != "alive" or not process:
            return False
        self.set_alive(process, alive)
        return True

    # ---- queries ------------------------------------------------------------

    def age(self, stream: str, now: float | None = None) -> float | None:
        """Seconds since the last sample of ``stream``; None if never received."""
        now = self.clock() if now is None else now
        at = self.received_at.get(stream)
        return None if at is None else now - at

    def is_stale(self, stream: str, now: float | None = None) -> bool:
        """True if ``stream`` was received once but not within ``stale_after``."""
        age = self.age(stream, now)
        return age is not None and age > self.stale_after

    def status(self, now: float | None = None) -> str:
        """``WAITING`` (no rig yet), ``LIVE``, ``STALE`` or ``DOWN`` (plant token gone)."""
        now = self.clock() if now is None else now
        ages = [a for a in (self.age(s, now) for s in _PERIODIC) if a is not None]
        if self.alive.get("plant") is False:
            return "DOWN"
        if not ages:
            return "WAITING"
        return "STALE" if min(ages) > self.stale_after else "LIVE"

    # ---- rendering ----------------------------------------------------------

    def render(self, now: float | None = None) -> RenderableType:
        """The dashboard as a rich renderable (header, corners, body, health, sequence)."""
        now = self.clock() if now is None else now
        with self._lock:
            return Group(self._header(now), self._corners(now), self._body_and_health(now),
                         self._sequence(now))

    def _stale_tag(self, stream: str, now: float) -> str:
        age = self.age(stream, now)
        if age is None:
            return " [dim](no data)[/]"
        return f" [red bold]STALE {age:.1f} s[/]" if age > self.stale_after else ""

    def _header(self, now: float) -> RenderableType:
        status = self.status(now)
        style = {"LIVE": "bold green", "STALE": "bold red reverse", "DOWN": "bold red reverse",
                 "WAITING": "bold yellow"}[status]
        ages = [a for a in (self.age(s, now) for s in _PERIODIC) if a is not None]
        detail = {"LIVE": "receiving", "WAITING": "waiting for the rig",
                  "STALE": f"no sample for {min(ages) if ages else 0:.1f} s",
                  "DOWN": "plant process gone (liveliness lost); waiting for a restart"}[status]
        line = Text.assemble(("learig monitor ", "bold"), (f"rig {self.rig_id}  ", "cyan"),
                             (f" {status} ", style), f"  {detail}")
        procs = Text("processes: ")
        for proc in keys.PROCESSES:
            up = self.alive.get(proc)
            mark, st = ("up", "green") if up else ("down", "red") if up is False else ("?", "dim")
            procs.append(f"{proc} {mark}  ", style=st)
        for proc in sorted(set(self.alive) - set(keys.PROCESSES)):
            procs.append(f"{proc} {'up' if self.alive[proc] else 'down'}  ")
        if self.restarts:
            procs.append(f"(plant restarts seen: {self.restarts})", style="yellow")
        lines: list[RenderableType] = [line, procs]
        if self.connection:
            lines.append(Text(self.connection, style="dim"))
        return Panel(Group(*lines), border_style=style.split()[-1] if status != "LIVE" else "green")

    def _corners(self, now: float) -> RenderableType:
        plant = self.latest.get("plant/state")
        drive = self.latest.get("drive/status")
        table = Table(expand=True, title_justify="left",
                      title=f"Corners (limits ±{self.travel_limit * 1e3:.0f} mm, "
                            f"±{self.force_limit:.0f} N)"
                            + self._stale_tag("plant/state", now))
        for col in ("corner", "travel mm", "force N", "demand N", "drive force N",
                    "current A", "temp °C", "body m/s²", "flags"):
            table.add_column(col, justify="left" if col in ("corner", "flags") else "right")
        for c in keys.CORNERS:
            flags = []
            if (_num(drive, f"derate_{c}") or 0) > 0:
                flags.append("[yellow]DERATE[/]")
            if (_num(drive, f"fault_{c}") or 0) > 0:
                flags.append("[red bold]FAULT[/]")
            table.add_row(
                c,
                _against(_num(plant, f"x2_{c}"), self.travel_limit, 1e3, "+.1f"),
                _against(_num(plant, f"force_{c}"), self.force_limit, 1.0, "+.0f"),
                _against(_num(plant, f"demand_{c}"), self.force_limit, 1.0, "+.0f"),
                _against(_num(drive, f"force_{c}"), self.force_limit, 1.0, "+.0f"),
                _fmt(_num(drive, f"current_{c}")),
                _fmt(_num(drive, f"temp_{c}")),
                _fmt(_num(plant, f"body_accel_{c}"), "+.2f"),
                " ".join(flags) or ("ok" if drive else "-"),
            )
        return table

    def _body_and_health(self, now: float) -> RenderableType:
        plant = self.latest.get("plant/state")
        health = self.latest.get("rig/health")
        body = Table(title="Body" + self._stale_tag("plant/state", now), expand=True,
                     show_header=False, title_justify="left")
        body.add_column("quantity")
        body.add_column("value", justify="right")
        for label, key, spec in (("body accel (CG) m/s²", "body_accel", "+.2f"),
                                 ("heave mm", "heave", "+.1f"), ("roll °", "roll", "+.2f"),
                                 ("pitch °", "pitch", "+.2f"),
                                 ("lateral accel m/s²", "lat_accel", "+.2f"),
                                 ("speed m/s", "speed", ".1f"), ("time s", keys.TIME_FIELD, ".2f")):
            value = _num(plant, key)
            if key == "heave" and value is not None:
                value *= 1e3
            body.add_row(label, _fmt(value, spec))
        rig = Table(title="Rig timing" + self._stale_tag("rig/health", now), expand=True,
                    show_header=False, title_justify="left")
        rig.add_column("quantity")
        rig.add_column("value", justify="right")
        for label, key, bad in (("cycles", "cycles", None), ("overruns", "overruns", 0),
                                ("wake-up p50 µs", "wake_p50_us", None),
                                ("wake-up p99 µs", "wake_p99_us", None),
                                ("wake-up max µs", "wake_max_us", None),
                                ("compute p99 µs", "compute_p99_us", None),
                                ("dropped samples", "dropped", 0),
                                ("CAN timeouts", "can_timeouts", 0)):
            value = _num(health, key)
            text = Text(_fmt(value, ".0f"))
            if bad is not None and value is not None and value > bad:
                text.stylize("red bold")
            rig.add_row(label, text)
        grid = Table.grid(expand=True)
        grid.add_column(ratio=1)
        grid.add_column(ratio=1)
        grid.add_row(body, rig)
        return grid

    def _sequence(self, now: float) -> RenderableType:
        prog = self.latest.get("sequence/progress")
        lines: list[RenderableType] = []
        if prog is None:
            lines.append(Text("no sequence running", style="dim"))
        else:
            frac = min(max(_num(prog, "fraction") or 0.0, 0.0), 1.0)
            index, count = _num(prog, "index"), _num(prog, "count")
            pos = f"{index:.0f}/{count:.0f}" if index is not None and count is not None else ""
            row = Table.grid(padding=(0, 2))
            row.add_row(Text.assemble(("step ", "bold"), (str(prog.get("step", "?")), "cyan"),
                                      f"  {pos}  {frac:.0%}"),
                        ProgressBar(total=1.0, completed=frac, width=40))
            lines.append(row)
        for t, level, text in self.events:
            style = "red" if level in ("error", "fail") else "yellow" if level == "warn" else ""
            lines.append(Text(f"{t:9.3f} s  {level:<5} {text}", style=style))
        return Panel(Group(*lines), title="Sequence", title_align="left")


class Monitor:
    """Zenoh plumbing of a monitor: subscribes and feeds a :class:`MonitorState`.

    Parameters
    ----------
    rig_id : str
        The rig watched.
    zenoh_config : str, Path or zenoh.Config, optional
        JSON5 file or configuration; default ``ZENOH_CONFIG`` or the loopback
        monitor default (connect to 127.0.0.1:``port``).
    port : int
        Hub port of the default configuration.
    stale_after : float
        Seconds without data before the state says STALE.
    state : MonitorState, optional
        State to feed (a new one by default).
    on_sample : callable, optional
        Also called as ``on_sample(stream, sample)`` for each decoded sample
        (used by the Rerun live view).
    """

    def __init__(self, rig_id: str = keys.DEFAULT_RIG,
                 zenoh_config: str | Path | zenoh.Config | None = None,
                 port: int = DEFAULT_PORT, stale_after: float = DEFAULT_STALE_S,
                 state: MonitorState | None = None,
                 on_sample: Callable[[str, dict[str, Any]], None] | None = None) -> None:
        self.rig_id = keys.check_rig_id(rig_id)
        self.state = state or MonitorState(rig_id, stale_after=stale_after)
        cfg = (zenoh_config if isinstance(zenoh_config, zenoh.Config)
               else load_config(zenoh_config, "monitor", port))
        self.state.connection = describe(cfg)
        self._on_sample_cb = on_sample
        self.session = open_session(cfg, "the monitor")
        prefix = keys.rig_prefix(self.rig_id)
        self._sub = self.session.declare_subscriber(f"{prefix}/**", self._on_sample)
        self._alive = self.session.liveliness().declare_subscriber(
            keys.alive_key(self.rig_id, "*"), self._on_alive, history=True)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        payload = sample.payload.to_bytes()
        if self.state.ingest_payload(key, payload) and self._on_sample_cb is not None:
            self._on_sample_cb(keys.split_key(key)[1], decode(payload))

    def _on_alive(self, sample: zenoh.Sample) -> None:
        self.state.ingest_liveliness(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)

    def query(self, what: str = "config", timeout: float = 2.0) -> dict[str, Any] | None:
        """Ask the rig's queryable ``config`` or ``health``; None if nobody answers.

        Parameters
        ----------
        what : {"config", "health"}
            Which queryable.
        timeout : float
            Seconds to wait for the reply.
        """
        key = keys.config_key(self.rig_id) if what == "config" else keys.health_key(self.rig_id)
        for reply in self.session.get(key, timeout=timeout):
            if reply.ok is not None:
                return decode(reply.ok.payload.to_bytes())
        return None

    def wait_for(self, stream: str = "plant/state", timeout: float = 10.0) -> bool:
        """Block until a sample of ``stream`` arrives or ``timeout`` s pass; True if it did."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if stream in self.state.received_at:
                return True
            time.sleep(0.02)
        return stream in self.state.received_at

    def close(self) -> None:
        """Undeclare the subscribers and close the session."""
        if not self.session.is_closed():
            self._sub.undeclare()
            self._alive.undeclare()
            self.session.close()

    def __enter__(self) -> Monitor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
