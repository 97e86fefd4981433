"""End-to-end (E2E) protection: AUTOSAR E2E Profile 5 and the receiver state machine.

Profile 5 (AUTOSAR Classic Platform, "Specification of SW-C End-to-End
Communication Protection Library", E2E Profile 5), with the header at
offset 0, as the rig DBC lays it out:

====== ====== ===================================================
byte   bits   content
====== ====== ===================================================
0..1   16     CRC, little-endian (low byte first)
2      8      alive counter, +1 per frame, 255 wraps to 0
3..    ...    the payload
====== ====== ===================================================

The CRC is CRC-16/CCITT-FALSE (polynomial 0x1021, initial value 0xFFFF, no
reflection, no final XOR; check value 0x29B1 for ``"123456789"``) over the
bytes after the CRC (counter and payload, up to the frame length) followed by
the 16-bit data id, low byte then high byte. The data id is not transmitted:
a frame sent under another id (a mis-routed or masquerading frame) fails the
CRC. ``binascii.crc_hqx`` computes exactly this CRC (CRC-CCITT, non-reflected,
caller's initial value) in C.

The receiver's per-frame check follows E2E_P05Check: a CRC or length error is
``ERROR``; otherwise the counter step ``delta = (received - last) mod 256``
gives ``REPEATED`` (0), ``OK`` (1), ``OK_SOME_LOST`` (2..MaxDeltaCounter) or
``WRONG_SEQUENCE`` (above). Two additions, both conservative: the first valid
frame after start or after a timeout is ``INITIAL`` (it only synchronises the
counter, as in Profiles 1 and 2), and a receiver polled without a frame reports
``NO_NEW_DATA`` until the last usable frame is older than the timeout, then
``TIMEOUT``. Only ``OK`` and ``OK_SOME_LOST`` frames are *usable*: a frame in
any other state is never applied.
"""

from __future__ import annotations

import binascii
import enum
from collections.abc import Iterable

from learig.errors import E2EError

#: Bytes of the Profile 5 header (CRC 2, counter 1).
HEADER_BYTES = 3


def crc16_ccitt_false(data: bytes | bytearray, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE of ``data``, continuing from ``crc``."""
    return binascii.crc_hqx(data, crc)


def profile5_crc(data: bytes | bytearray, data_id: int) -> int:
    """The Profile 5 CRC of a frame (header at offset 0) under ``data_id``."""
    crc = binascii.crc_hqx(memoryview(data)[2:], 0xFFFF)
    return binascii.crc_hqx(bytes((data_id & 0xFF, (data_id >> 8) & 0xFF)), crc)


class E2EStatus(enum.IntEnum):
    """Result of checking one receive cycle."""

    OK = 0
    """Valid, the next counter value."""
    OK_SOME_LOST = 1
    """Valid, up to ``max_delta_counter - 1`` frames lost in between."""
    INITIAL = 2
    """Valid CRC, first frame since start or timeout: synchronises the counter only."""
    REPEATED = 3
    """Valid CRC, same counter as the last frame (a stale repeat)."""
    WRONG_SEQUENCE = 4
    """Valid CRC, counter jumped by more than ``max_delta_counter``."""
    ERROR = 5
    """CRC mismatch (corruption, or another data id) or wrong length."""
    NO_NEW_DATA = 6
    """Polled with no frame, still within the timeout."""
    TIMEOUT = 7
    """No usable frame for longer than the timeout."""

    @property
    def usable(self) -> bool:
        """True when the frame's data may be applied."""
        return self in (E2EStatus.OK, E2EStatus.OK_SOME_LOST)

    @property
    def failure(self) -> bool:
        """True for a frame that arrived and failed (repeated, sequence, CRC)."""
        return self in (E2EStatus.REPEATED, E2EStatus.WRONG_SEQUENCE, E2EStatus.ERROR)


class E2ESender:
    """Profile 5 protection on the sending side.

    Parameters
    ----------
    data_id : int
        16-bit data id of the message.
    length : int
        Frame length, bytes (the DLC).
    """

    __slots__ = ("_id", "counter", "data_id", "length")

    def __init__(self, data_id: int, length: int) -> None:
        if not 0 <= data_id <= 0xFFFF:
            raise E2EError(f"data id {data_id} is not 16-bit")
        if length < HEADER_BYTES:
            raise E2EError(f"frame of {length} bytes cannot hold the {HEADER_BYTES}-byte header")
        self.data_id = data_id
        self.length = length
        self._id = bytes((data_id & 0xFF, data_id >> 8))
        self.counter = 0  # the counter of the next frame

    def protect(self, data: bytes | bytearray) -> bytes:
        """Write counter and CRC into a copy of ``data``; return it (bytes).

        Raises
        ------
        E2EError
            When ``data`` is not ``length`` bytes long.
        """
        if len(data) != self.length:
            raise E2EError(f"frame is {len(data)} bytes, data id 0x{self.data_id:04X} "
                           f"expects {self.length}")
        # Two small concatenations are cheaper than a bytearray edited in place.
        body = _BYTE[self.counter] + data[3:]
        crc = binascii.crc_hqx(self._id, binascii.crc_hqx(body, 0xFFFF))
        self.counter = (self.counter + 1) & 0xFF
        return crc.to_bytes(2, "little") + body


#: One-byte ``bytes`` objects by value (the alive counter), made once.
_BYTE = tuple(bytes((i,)) for i in range(256))


class E2EReceiver:
    """Profile 5 check and receive state of one message, with status counters.

    Parameters
    ----------
    data_id : int
        16-bit data id of the message.
    length : int
        Expected frame length, bytes.
    max_delta_counter : int
        Largest counter step still accepted (1: any lost frame is a wrong sequence).
    timeout : float
        Time without a usable frame after which :meth:`poll` reports ``TIMEOUT``, s.

    Attributes
    ----------
    status : E2EStatus
        The latest status (``TIMEOUT`` before any frame).
    counts : dict
        Number of times each status was reported (``TIMEOUT`` counted once per
        entry into the timed-out state); a fresh dict on each read.
    consecutive_ok : int
        Usable frames in a row since the last failure, timeout or start.
    last_usable : float or None
        Time of the latest usable frame, s.
    """

    def __init__(self, data_id: int, length: int, max_delta_counter: int = 1,
                 timeout: float = 0.005) -> None:
        if not 0 <= data_id <= 0xFFFF:
            raise E2EError(f"data id {data_id} is not 16-bit")
        if not 1 <= max_delta_counter <= 255:
            raise E2EError(f"max_delta_counter {max_delta_counter} outside 1..255")
        if timeout <= 0:
            raise E2EError(f"timeout must be positive, got {timeout} s")
        self.data_id = data_id
        self.length = length
        self.max_delta_counter = max_delta_counter
        self.timeout = timeout
        self._id = bytes((data_id & 0xFF, data_id >> 8))
        # Counts by status value: a list, since hashing an enum member runs Python code.
        self._n = [0] * len(E2EStatus)
        self.reset()

    @property
    def counts(self) -> dict[E2EStatus, int]:
        """Number of times each status was reported (see the class attributes)."""
        return dict(zip(E2EStatus, self._n, strict=True))

    def reset(self) -> None:
        """Back to the start state: the next valid frame is ``INITIAL``."""
        self._synced = False
        self._counter = 0
        self._timed_out = True
        self._ref: float | None = None  # last INITIAL or usable frame: the timeout runs from it
        self.status = E2EStatus.TIMEOUT
        self.consecutive_ok = 0
        self.last_usable: float | None = None

    def _report(self, status: E2EStatus) -> E2EStatus:
        self.status = status
        self._n[status] += 1
        return status

    def _enter_timeout(self) -> None:
        self._timed_out = True
        self.consecutive_ok = 0
        self._report(E2EStatus.TIMEOUT)

    def check(self, data: bytes | bytearray, now: float) -> E2EStatus:
        """Check one received frame at time ``now`` (s); return its status.

        The receiver resynchronises (``INITIAL``) at start and after a
        timeout, whether :meth:`poll` saw the timeout or this frame is the
        first after the gap (the timeout is then counted here).
        """
        ref = self._ref  # timed_out(), inline: this runs for every frame
        if not self._timed_out and (ref is None or now - ref > self.timeout):
            self._enter_timeout()
        if len(data) != self.length:
            self.consecutive_ok = 0
            return self._report(E2EStatus.ERROR)
        # a copy of the <= 62 bytes is cheaper than a memoryview slice
        crc = binascii.crc_hqx(self._id, binascii.crc_hqx(data[2:], 0xFFFF))
        if crc != (data[0] | (data[1] << 8)):
            self.consecutive_ok = 0
            return self._report(E2EStatus.ERROR)
        counter = data[2]
        if not self._synced or self._timed_out:
            self._synced = True
            self._timed_out = False
            self._counter = counter
            self._ref = now
            self.consecutive_ok = 0
            return self._report(E2EStatus.INITIAL)
        delta = (counter - self._counter) & 0xFF
        self._counter = counter  # as E2E_P05Check: the counter is taken in every valid case
        if delta == 1:
            status = _OK
        elif delta == 0:
            status = _REPEATED
        elif delta <= self.max_delta_counter:
            status = _OK_SOME_LOST
        else:
            status = _WRONG_SEQUENCE
        if status is _OK or status is _OK_SOME_LOST:  # usable
            self.consecutive_ok += 1
            self.last_usable = now
            self._ref = now
        else:
            self.consecutive_ok = 0
        self.status = status
        self._n[status] += 1
        return status

    def timed_out(self, now: float) -> bool:
        """True when no usable (or ``INITIAL``) frame came within the timeout before ``now``."""
        ref = self._ref
        return ref is None or now - ref > self.timeout

    def poll(self, now: float) -> E2EStatus:
        """Report a receive cycle with no frame: ``NO_NEW_DATA`` or ``TIMEOUT``."""
        ref = self._ref  # timed_out(), inline: this runs for every stream every cycle
        if ref is None or now - ref > self.timeout:
            if not self._timed_out:
                self._enter_timeout()
            self.status = E2EStatus.TIMEOUT
            return self.status
        self.status = _NO_NEW_DATA
        self._n[_NO_NEW_DATA] += 1
        return _NO_NEW_DATA

    def summary(self) -> dict[str, int]:
        """Status counters by name (for logs and reports)."""
        return {s.name: n for s, n in self.counts.items()}


_OK, _OK_SOME_LOST = E2EStatus.OK, E2EStatus.OK_SOME_LOST
_REPEATED, _WRONG_SEQUENCE = E2EStatus.REPEATED, E2EStatus.WRONG_SEQUENCE
_NO_NEW_DATA = E2EStatus.NO_NEW_DATA


def total_failures(receivers: Iterable[E2EReceiver]) -> int:
    """Frames that arrived and failed (repeated, wrong sequence, CRC) over ``receivers``."""
    return sum(r._n[s] for r in receivers
               for s in (E2EStatus.REPEATED, E2EStatus.WRONG_SEQUENCE, E2EStatus.ERROR))
