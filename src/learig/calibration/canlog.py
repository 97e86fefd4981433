"""Raw CAN frames for the calibration routines: decode, hash, read and write logs.

A frame is ``(t, direction, frame_id, data)``: time (s), ``"tx"`` (sent by the
plant) or ``"rx"`` (received by it), arbitration id and payload; the rig's
frame recorder (``Rig.start(record_frames=True)``) gives exactly that. Logs are
any format python-can reads and writes (``.asc``, ``.blf``, ``.log``, ...) or an
MCAP evidence file (its ``/can/frames`` channel).
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable, Sequence
from pathlib import Path

import can
import numpy as np
from numpy.typing import NDArray

from learig.drivers.database import RigDatabase
from learig.drivers.logdecode import read_log
from learig.errors import CalibrationError

#: ``(t s, "tx" | "rx", frame id, data)``.
Frame = tuple[float, str, int, bytes]


def decode(frames: Iterable[Frame], database: RigDatabase, name: str,
           direction: str | None = None) -> dict[str, NDArray[np.float64]]:
    """Every frame of message ``name`` decoded into arrays, one per signal, plus ``t``.

    Parameters
    ----------
    frames : iterable of Frame
        Raw frames.
    database : RigDatabase
        The DBC.
    name : str
        Message name (``StrutState``, ``ForceDemand``, ...).
    direction : {"tx", "rx"}, optional
        Only frames of that direction.
    """
    info = database[name]
    fid, msg = info.frame_id, info.message
    t: list[float] = []
    rows: list[dict[str, float]] = []
    for ft, d, i, data in frames:
        if i != fid or (direction is not None and d != direction):
            continue
        try:
            rows.append(msg.decode(bytes(data), decode_choices=False, allow_truncated=True))
        except Exception:  # a damaged frame carries no calibration data
            continue
        t.append(ft)
    out = {"t": np.asarray(t, dtype=float)}
    for sig in msg.signals:
        out[sig.name] = np.asarray([float(r.get(sig.name, np.nan)) for r in rows], dtype=float)
    return out


def frames_sha256(frames: Iterable[Frame]) -> str:
    """SHA-256 over the frames (time as ``repr``, direction, id, payload), in order."""
    h = hashlib.sha256()
    for t, d, i, data in frames:
        h.update(f"{t!r} {d} {i} ".encode() + bytes(data).hex().encode() + b"\n")
    return h.hexdigest()


def write_log(frames: Sequence[Frame], path: str | Path, channel: str = "can0") -> Path:
    """Write frames as a CAN log (format from the suffix, python-can), CAN FD kept."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    with can.Logger(str(p)) as logger:
        for t, d, i, data in frames:
            logger.on_message_received(can.Message(
                timestamp=t, arbitration_id=i, data=bytes(data), is_extended_id=False,
                is_fd=len(data) > 8, bitrate_switch=len(data) > 8, is_rx=d == "rx",
                channel=channel))
    return p


def read_frames(path: str | Path) -> list[Frame]:
    """Frames of a CAN log (python-can formats) or an MCAP evidence file.

    Raises
    ------
    CalibrationError
        For a missing or unreadable file.
    """
    p = Path(path)
    if p.suffix.lower() == ".mcap":
        from learig.logs.reader import EvidenceReader
        from learig.logs.schemas import TOPIC_CAN

        try:
            reader = EvidenceReader(p)
            msgs = reader.messages(TOPIC_CAN)
        except (OSError, ValueError) as err:
            raise CalibrationError(str(p), "", f"cannot read the evidence file: {err}") from err
        out = []
        for _, m in msgs:
            try:
                out.append((float(m["t_s"]), str(m.get("direction", "rx")), int(m["id"]),
                            bytes.fromhex(m["data"])))
            except (KeyError, TypeError, ValueError) as err:
                raise CalibrationError(str(p), TOPIC_CAN, f"bad frame {m!r:.80}: {err}") from err
        return out
    try:
        return [(float(m.timestamp), "rx" if m.is_rx else "tx", int(m.arbitration_id),
                 bytes(m.data)) for m in read_log(p) if not m.is_error_frame]
    except (OSError, ValueError) as err:
        raise CalibrationError(str(p), "", f"cannot read the CAN log: {err}") from err
