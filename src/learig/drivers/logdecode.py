"""Decode CAN traffic (a log file or a live bus) into signals with the DBC.

Log files are read with python-can's :class:`can.LogReader`, so every format
it knows works: ``.asc`` (Vector ASCII), ``.blf`` (Vector binary), ``.log``
(candump ``-l``), ``.csv``, ``.trc``, ``.mf4``. Each data frame of a DBC
message is decoded (cantools, full decode with choice names) and, when the
message is E2E-protected, checked by a per-message receiver, so a log shows
which frames a drive would have refused and why.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

import can

from learig.drivers.database import RigDatabase
from learig.drivers.e2e import E2EReceiver
from learig.errors import BusError

#: Log formats python-can reads, by suffix.
LOG_SUFFIXES = (".asc", ".blf", ".log", ".csv", ".trc", ".mf4")


@dataclass
class DecodedFrame:
    """One decoded frame.

    Attributes
    ----------
    timestamp : float
        As logged, s.
    frame_id : int
    name : str
        Message name, ``""`` for an id not in the DBC.
    signals : dict
        Physical values (choice names where the DBC has them).
    e2e : str
        E2E status name, ``""`` for an unprotected or unknown message.
    error_frame : bool
        True for an error frame (no signals).
    """

    timestamp: float
    frame_id: int
    name: str
    signals: dict[str, object] = field(default_factory=dict)
    e2e: str = ""
    error_frame: bool = False

    def as_json(self) -> dict[str, object]:
        """A JSON-ready mapping (choice names as strings)."""
        return {"t": self.timestamp, "id": self.frame_id, "name": self.name,
                "e2e": self.e2e, "error_frame": self.error_frame,
                "signals": {k: (v if isinstance(v, int | float) else str(v))
                            for k, v in self.signals.items()}}

    def as_text(self) -> str:
        """One line: time, id, name, E2E status, ``signal=value`` pairs."""
        if self.error_frame:
            return f"{self.timestamp:.6f} 0x{self.frame_id:03X} ERROR FRAME"
        if not self.name:
            return f"{self.timestamp:.6f} 0x{self.frame_id:03X} (not in DBC)"
        sig = " ".join(f"{k}={_fmt(v)}" for k, v in self.signals.items())
        e2e = f" [{self.e2e}]" if self.e2e else ""
        return f"{self.timestamp:.6f} 0x{self.frame_id:03X} {self.name}{e2e} {sig}"


def _fmt(v: object) -> str:
    return f"{v:.6g}" if isinstance(v, float) else str(v)


class FrameDecoder:
    """Decodes frames one by one, keeping an E2E receiver per protected message.

    Parameters
    ----------
    rdb : RigDatabase
        The DBC.
    """

    def __init__(self, rdb: RigDatabase) -> None:
        self.rdb = rdb
        self.receivers: dict[int, E2EReceiver] = {}
        for info in rdb.messages.values():
            if info.e2e is not None:
                self.receivers[info.frame_id] = E2EReceiver(
                    info.e2e.data_id, info.message.length, info.e2e.max_delta_counter,
                    info.e2e.timeout)
        self.unknown = 0

    def decode(self, msg: can.Message) -> DecodedFrame:
        """Decode one python-can message."""
        if msg.is_error_frame:
            return DecodedFrame(msg.timestamp, msg.arbitration_id, "", error_frame=True)
        info = self.rdb.by_id.get(msg.arbitration_id)
        if info is None:
            self.unknown += 1
            return DecodedFrame(msg.timestamp, msg.arbitration_id, "")
        data = bytes(msg.data)
        rec = self.receivers.get(msg.arbitration_id)
        status = rec.check(data, msg.timestamp).name if rec is not None else ""
        try:
            signals = dict(info.message.decode(data, decode_choices=True, allow_truncated=True))
        except Exception as err:  # cantools: DecodeError and friends
            signals = {"decode_error": str(err)}
        return DecodedFrame(msg.timestamp, msg.arbitration_id, info.name, signals, status)


def read_log(path: str | Path) -> Iterator[can.Message]:
    """Messages of a CAN log file in any format python-can reads.

    Raises
    ------
    BusError
        For a missing file or an unknown format.
    """
    p = Path(path)
    if not p.exists():
        raise BusError(f"{p}: no such log file")
    if p.suffix.lower() not in LOG_SUFFIXES:
        raise BusError(f"{p}: unknown log format {p.suffix!r}; known: {list(LOG_SUFFIXES)}")
    try:
        yield from can.LogReader(str(p))
    except (ValueError, OSError) as err:
        raise BusError(f"{p}: cannot read log: {err}") from err


def decode_messages(rdb: RigDatabase, messages: Iterable[can.Message],
                    names: Iterable[str] | None = None) -> Iterator[DecodedFrame]:
    """Decode ``messages``; only those named in ``names`` when given.

    Raises
    ------
    DbcError
        When a name in ``names`` is not a DBC message.
    """
    wanted = None
    if names:
        wanted = set()
        for n in names:
            wanted.add(rdb[n].frame_id)
    dec = FrameDecoder(rdb)
    for msg in messages:
        if wanted is not None and msg.arbitration_id not in wanted:
            continue
        yield dec.decode(msg)


def write_decoded(frames: Iterable[DecodedFrame], out: TextIO, as_json: bool = False) -> int:
    """Write one line per frame (text or JSON lines) to a text stream; return the count."""
    n = 0
    for f in frames:
        line = json.dumps(f.as_json()) if as_json else f.as_text()
        out.write(line + "\n")
        n += 1
    return n

