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
import math
from collections.abc import Iterable

import numpy as np
from numba import njit
from numpy.typing import NDArray

from learig.drivers.framepack import crc16, crc_byte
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


#: Layout of a receiver's state row (:class:`E2EReceiver`, and the drive's compiled
#: step, which checks its frames on the same rows): synchronised flag, last counter,
#: timed-out flag, the time the timeout runs from (s, NaN: never), the latest status,
#: usable frames in a row, the time of the latest usable frame (s, NaN: none), the
#: timeout (s), max delta counter, data id, frame length, then one count per status.
(E2E_SYNCED, E2E_COUNTER, E2E_TIMED_OUT, E2E_REF, E2E_STATUS, E2E_CONSECUTIVE, E2E_LAST,
 E2E_TIMEOUT, E2E_MAX_DELTA, E2E_DATA_ID, E2E_LENGTH, E2E_COUNTS) = range(12)
#: Size of a receiver's state row.
E2E_ROW = E2E_COUNTS + 8

# Status values in the compiled code (E2EStatus's).
_S_OK, _S_SOME_LOST, _S_INITIAL, _S_REPEATED, _S_WRONG_SEQUENCE, _S_ERROR, _S_NO_NEW_DATA, \
    _S_TIMEOUT = range(8)


@njit(cache=True)
def _report(row: NDArray[np.float64], status: int) -> int:
    row[E2E_STATUS] = status
    row[E2E_COUNTS + status] += 1.0
    return status


@njit(cache=True)
def _enter_timeout(row: NDArray[np.float64]) -> None:
    row[E2E_TIMED_OUT] = 1.0
    row[E2E_CONSECUTIVE] = 0.0
    _report(row, _S_TIMEOUT)


@njit(cache=True)
def e2e_timed_out(row: NDArray[np.float64], now: float) -> bool:
    """True when no usable (or ``INITIAL``) frame came within the timeout before ``now``."""
    ref = row[E2E_REF]
    return ref != ref or now - ref > row[E2E_TIMEOUT]


@njit(cache=True)
def e2e_check(row: NDArray[np.float64], data: bytes, now: float) -> int:
    """E2E_P05Check of one frame at ``now`` (s) on the receiver state ``row``; returns
    the :class:`E2EStatus` value (see :meth:`E2EReceiver.check`)."""
    if row[E2E_TIMED_OUT] == 0.0 and e2e_timed_out(row, now):
        _enter_timeout(row)
    n = len(data)
    if n != row[E2E_LENGTH]:
        row[E2E_CONSECUTIVE] = 0.0
        return _report(row, _S_ERROR)
    data_id = int(row[E2E_DATA_ID])
    crc = crc16(data, 2, n, 0xFFFF)
    crc = crc_byte(crc, data_id & 0xFF)  # then the data id, low byte first
    crc = crc_byte(crc, data_id >> 8)
    if crc != (data[0] | (data[1] << 8)):
        row[E2E_CONSECUTIVE] = 0.0
        return _report(row, _S_ERROR)
    counter = data[2]
    if row[E2E_SYNCED] == 0.0 or row[E2E_TIMED_OUT] != 0.0:
        row[E2E_SYNCED] = 1.0
        row[E2E_TIMED_OUT] = 0.0
        row[E2E_COUNTER] = counter
        row[E2E_REF] = now
        row[E2E_CONSECUTIVE] = 0.0
        return _report(row, _S_INITIAL)
    delta = (counter - int(row[E2E_COUNTER])) & 0xFF
    row[E2E_COUNTER] = counter  # as E2E_P05Check: the counter is taken in every valid case
    if delta == 1:
        status = _S_OK
    elif delta == 0:
        status = _S_REPEATED
    elif delta <= row[E2E_MAX_DELTA]:
        status = _S_SOME_LOST
    else:
        status = _S_WRONG_SEQUENCE
    if status in (_S_OK, _S_SOME_LOST):  # usable
        row[E2E_CONSECUTIVE] += 1.0
        row[E2E_LAST] = now
        row[E2E_REF] = now
    else:
        row[E2E_CONSECUTIVE] = 0.0
    return _report(row, status)


@njit(cache=True)
def e2e_poll(row: NDArray[np.float64], now: float) -> int:
    """A receive cycle with no frame on ``row``: ``NO_NEW_DATA`` or ``TIMEOUT``."""
    if e2e_timed_out(row, now):
        if row[E2E_TIMED_OUT] == 0.0:
            _enter_timeout(row)
        row[E2E_STATUS] = _S_TIMEOUT
        return _S_TIMEOUT
    return _report(row, _S_NO_NEW_DATA)


class E2EReceiver:
    """Profile 5 check and receive state of one message, with status counters.

    The state is one row of floats (layout ``E2E_*``), checked by compiled code:
    a caller may hand in a row of its own array (``row``), as the emulated drive
    does to check its frames in one compiled step.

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
    row : ndarray, optional
        Where the state lives (``E2E_ROW`` floats); default a fresh array.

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

    __slots__ = ("row",)

    def __init__(self, data_id: int, length: int, max_delta_counter: int = 1,
                 timeout: float = 0.005, row: NDArray[np.float64] | None = None) -> None:
        if not 0 <= data_id <= 0xFFFF:
            raise E2EError(f"data id {data_id} is not 16-bit")
        if not 1 <= max_delta_counter <= 255:
            raise E2EError(f"max_delta_counter {max_delta_counter} outside 1..255")
        if timeout <= 0:
            raise E2EError(f"timeout must be positive, got {timeout} s")
        self.row = np.zeros(E2E_ROW) if row is None else row
        self.row[:] = 0.0
        self.row[E2E_DATA_ID] = data_id
        self.row[E2E_LENGTH] = length
        self.row[E2E_MAX_DELTA] = max_delta_counter
        self.row[E2E_TIMEOUT] = timeout
        self.reset()
        _warm_up()

    @property
    def data_id(self) -> int:
        """16-bit data id."""
        return int(self.row[E2E_DATA_ID])

    @property
    def length(self) -> int:
        """Expected frame length, bytes."""
        return int(self.row[E2E_LENGTH])

    @property
    def max_delta_counter(self) -> int:
        """Largest counter step still accepted."""
        return int(self.row[E2E_MAX_DELTA])

    @property
    def timeout(self) -> float:
        """Receive timeout, s."""
        return float(self.row[E2E_TIMEOUT])

    @property
    def status(self) -> E2EStatus:
        """The latest status."""
        return _STATUS[int(self.row[E2E_STATUS])]

    @property
    def consecutive_ok(self) -> int:
        """Usable frames in a row since the last failure, timeout or start."""
        return int(self.row[E2E_CONSECUTIVE])

    @property
    def last_usable(self) -> float | None:
        """Time of the latest usable frame, s (None: none yet)."""
        t = float(self.row[E2E_LAST])
        return None if t != t else t

    @property
    def counts(self) -> dict[E2EStatus, int]:
        """Number of times each status was reported (see the class attributes)."""
        return dict(zip(E2EStatus, (int(n) for n in self.row[E2E_COUNTS:].tolist()),
                        strict=True))

    def reset(self) -> None:
        """Back to the start state: the next valid frame is ``INITIAL`` (counts kept)."""
        r = self.row
        r[E2E_SYNCED] = r[E2E_COUNTER] = r[E2E_CONSECUTIVE] = 0.0
        r[E2E_TIMED_OUT] = 1.0
        r[E2E_REF] = r[E2E_LAST] = math.nan  # the timeout runs from the last INITIAL/usable
        r[E2E_STATUS] = E2EStatus.TIMEOUT

    def check(self, data: bytes | bytearray, now: float) -> E2EStatus:
        """Check one received frame at time ``now`` (s); return its status.

        The receiver resynchronises (``INITIAL``) at start and after a
        timeout, whether :meth:`poll` saw the timeout or this frame is the
        first after the gap (the timeout is then counted here).
        """
        return _STATUS[e2e_check(self.row, data, now)]

    def timed_out(self, now: float) -> bool:
        """True when no usable (or ``INITIAL``) frame came within the timeout before ``now``."""
        return bool(e2e_timed_out(self.row, now))

    def poll(self, now: float) -> E2EStatus:
        """Report a receive cycle with no frame: ``NO_NEW_DATA`` or ``TIMEOUT``."""
        return _STATUS[e2e_poll(self.row, now)]

    def summary(self) -> dict[str, int]:
        """Status counters by name (for logs and reports)."""
        return {s.name: n for s, n in self.counts.items()}


#: The statuses by value (the compiled code returns values).
_STATUS = tuple(E2EStatus)
_warm = False


def _warm_up() -> None:
    """Load the compiled check once per process, for the frame types callers pass
    (``bytes``; python-can's ``bytearray``): loading takes tenths of a second, which
    must not land in a real-time cycle or stall a receiver into dropping frames."""
    global _warm
    if _warm:
        return
    row = np.zeros(E2E_ROW)
    for data in (bytes(3), bytearray(3)):
        e2e_check(row, data, 0.0)
    e2e_poll(row, 0.0)
    _warm = True


def total_failures(receivers: Iterable[E2EReceiver]) -> int:
    """Frames that arrived and failed (repeated, wrong sequence, CRC) over ``receivers``."""
    return sum(int(r.row[E2E_COUNTS + s]) for r in receivers
               for s in (_S_REPEATED, _S_WRONG_SEQUENCE, _S_ERROR))
