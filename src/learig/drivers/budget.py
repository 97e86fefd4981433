"""Worst-case bus load of the rate plan, with bit stuffing, from the DBC.

Classic CAN (ISO 11898-1, base frame format), worst case from Davis, Burns,
Bril and Lukkien, "Controller Area Network (CAN) schedulability analysis:
Refuted, revisited and revised", Real-Time Systems 35 (2007), eq. (1):

.. math:: C = 8s + g + 13 + \\lfloor (g + 8s - 1) / 4 \\rfloor

bits for ``s`` data bytes, with ``g = 34`` bits subject to stuffing for an
11-bit id (``g = 54`` for 29-bit), the 13 unstuffed bits being CRC delimiter,
ACK, EOF and the 3-bit intermission. A full 8-byte frame is 135 bits.

CAN FD (ISO 11898-1:2015 FD frame format; bit rate switch from the BRS bit to
the CRC delimiter), counted conservatively:

* arbitration phase at the nominal rate: SOF, 11-bit id, RRS, IDE, FDF, res,
  BRS (17 bits; 36 with a 29-bit id) plus their worst-case dynamic stuff bits
  ``floor((17 - 1) / 4)``;
* data phase at the data rate: ESI, DLC and ``8n`` data bits, with
  ``ceil((5 + 8n) / 4)`` dynamic stuff bits (a stuff run may carry over from
  the arbitration phase, so this bounds the split), then the stuff count
  (4 bits), the CRC (17 bits for ``n <= 16``, 21 above) and the fixed stuff
  bits, one before the stuff count and one after every fourth bit of stuff
  count and CRC (6 for CRC-17, 7 for CRC-21);
* back at the nominal rate: CRC delimiter (counted whole at the nominal rate),
  ACK slot and delimiter, EOF (7) and intermission (3).

Without BRS the whole frame runs at the nominal rate. The load of a message
is its worst-case frame time over its cycle time; the plan's load is the sum.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from cantools.database.can import Message

from learig.drivers.database import MessageInfo, RigDatabase

#: The design rule: worst-case load at most this, percent.
LOAD_LIMIT_PCT = 50.0


def classic_frame_bits(n_bytes: int, extended: bool = False) -> int:
    """Worst-case bits of a classic CAN data frame with ``n_bytes`` (0..8), incl. intermission.

    Davis et al. (2007), eq. (1).
    """
    if not 0 <= n_bytes <= 8:
        raise ValueError(f"a classic CAN frame carries 0..8 bytes, not {n_bytes}")
    g = 54 if extended else 34
    return 8 * n_bytes + g + 13 + (g + 8 * n_bytes - 1) // 4


def fd_frame_bits(n_bytes: int, extended: bool = False) -> tuple[int, int]:
    """Worst-case bits of a CAN FD frame: ``(nominal-rate bits, data-rate bits)``.

    See the module docstring for the field list. ``n_bytes`` is the DLC's
    byte count (0..8, 12, 16, 20, 24, 32, 48, 64).
    """
    if n_bytes not in FD_LENGTHS:
        raise ValueError(f"{n_bytes} bytes is not a CAN FD frame length; valid: {FD_LENGTHS}")
    arb = 36 if extended else 17
    arb_stuff = (arb - 1) // 4
    dyn = 5 + 8 * n_bytes  # ESI, DLC, data
    dyn_stuff = math.ceil(dyn / 4)
    crc = 17 if n_bytes <= 16 else 21
    fixed_stuff = 1 + (4 + crc - 1) // 4
    nominal = arb + arb_stuff + 1 + 2 + 7 + 3  # + CRC delimiter, ACK, EOF, intermission
    data = dyn + dyn_stuff + 4 + crc + fixed_stuff
    return nominal, data


#: Valid CAN FD payload lengths, bytes.
FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)


@dataclass(frozen=True)
class MessageLoad:
    """One message's share of the bus.

    Attributes
    ----------
    id : int
        Arbitration id.
    name : str
    cycle_time_ms : float
        Send period, ms.
    length : int
        Bytes per frame.
    frames : int
        Frames per cycle (1 on the CAN FD plan; more when split into classic frames).
    bits : int
        Worst-case bits per cycle, all phases.
    nominal_bits, data_bits : int
        Of which at the nominal and the data bit rate.
    frame_time_us : float
        Worst-case bus time per cycle, µs.
    load_pct : float
        Worst-case bus load, percent.
    """

    id: int
    name: str
    cycle_time_ms: float
    length: int
    frames: int
    bits: int
    nominal_bits: int
    data_bits: int
    frame_time_us: float
    load_pct: float


@dataclass(frozen=True)
class BusLoad:
    """The worst-case load of a plan on one bus configuration.

    Attributes
    ----------
    protocol : {"CAN FD", "classic CAN"}
    nominal_bitrate, data_bitrate : int
        Bit/s (equal for classic CAN).
    worst_case_load_pct : float
        Sum over the messages, percent.
    messages : list of MessageLoad
    """

    protocol: str
    nominal_bitrate: int
    data_bitrate: int
    worst_case_load_pct: float
    messages: list[MessageLoad]

    @property
    def fits(self) -> bool:
        """True when the load is within :data:`LOAD_LIMIT_PCT`."""
        return self.worst_case_load_pct <= LOAD_LIMIT_PCT

    def as_json(self) -> dict[str, object]:
        """Plain mapping for ``--json`` (ids as integers)."""
        return {
            "protocol": self.protocol,
            "worst_case_load_pct": self.worst_case_load_pct,
            "nominal_bitrate": self.nominal_bitrate,
            "data_bitrate": self.data_bitrate,
            "limit_pct": LOAD_LIMIT_PCT,
            "fits": self.fits,
            "messages": [asdict(m) for m in self.messages],
        }


def _used_bytes(message: Message) -> int:
    sigs = message.signals
    return max((s.start + s.length + 7) // 8 for s in sigs) if sigs else 0


def fd_load(rdb: RigDatabase, nominal_bitrate: int | None = None,
            data_bitrate: int | None = None) -> BusLoad:
    """Worst-case load of the DBC's plan as it is (CAN FD frames with BRS).

    Parameters
    ----------
    rdb : RigDatabase
        The plan.
    nominal_bitrate, data_bitrate : int, optional
        Bit/s; default the DBC's ``Baudrate`` and ``BaudrateCANFD``.
    """
    fn = nominal_bitrate or rdb.nominal_bitrate
    fd = data_bitrate or rdb.data_bitrate
    rows = []
    for info in sorted(rdb.messages.values(), key=lambda i: i.frame_id):
        m = info.message
        ext = bool(m.is_extended_frame)
        if m.is_fd:
            nb, db_ = fd_frame_bits(m.length, ext)
            brs = _brs(info)
            if not brs:
                nb, db_ = nb + db_, 0
        else:
            nb, db_ = classic_frame_bits(m.length, ext), 0
        t = nb / fn + db_ / fd
        rows.append(_row(info, 1, nb, db_, t))
    return BusLoad("CAN FD", fn, fd, sum(r.load_pct for r in rows), rows)


def classic_load(rdb: RigDatabase, bitrate: int | None = None) -> BusLoad:
    """Worst-case load of the same signals and rates on classic CAN (a lower bound).

    Each message's used bytes are split into 8-byte classic frames at the
    same cycle time, with no extra E2E header per frame, so the real figure
    would be higher still.

    Parameters
    ----------
    bitrate : int, optional
        Bit/s; default the DBC's ``Baudrate``.
    """
    fn = bitrate or rdb.nominal_bitrate
    rows = []
    for info in sorted(rdb.messages.values(), key=lambda i: i.frame_id):
        m = info.message
        used = _used_bytes(m)
        frames = max(1, math.ceil(used / 8))
        bits = sum(classic_frame_bits(min(8, used - 8 * k), bool(m.is_extended_frame))
                   for k in range(frames)) if used else classic_frame_bits(0)
        rows.append(_row(info, frames, bits, 0, bits / fn))
    return BusLoad("classic CAN", fn, fn, sum(r.load_pct for r in rows), rows)


def _brs(info: MessageInfo) -> bool:
    m = info.message
    attrs = m.dbc.attributes if m.dbc is not None else {}
    if "CANFD_BRS" in attrs:
        return str(attrs["CANFD_BRS"].value) == "1"
    return True


def _row(info: MessageInfo, frames: int, nb: int, db_: int, t: float) -> MessageLoad:
    m = info.message
    cycle = info.cycle_time
    return MessageLoad(
        id=int(m.frame_id), name=str(m.name), cycle_time_ms=cycle * 1e3, length=int(m.length),
        frames=frames, bits=nb + db_, nominal_bits=nb, data_bits=db_,
        frame_time_us=t * 1e6, load_pct=100.0 * t / cycle if cycle > 0 else 0.0)
