"""Frame packing compiled: physical values to a frame's bytes, E2E header included.

The hot loop sends about four frames a millisecond; in Python each costs a
``round`` and two comparisons per signal, a struct pack and the E2E CRC. One
compiled call per frame does all of it from a float64 array, with the same
floating-point operations as the reference (cantools, and
:meth:`learig.drivers.codec.MessageCodec.encode`): ``raw = round((value - offset)
/ scale)``, rounding half to even, saturated at the signal's raw range.

A message's layout is two tables (:func:`layout_tables`), one row per signal:

* ``itab`` (int64): kind (:data:`ALIGNED`, :data:`BITS`, :data:`FLOAT32`,
  :data:`FLOAT64`, :data:`ZERO`), first byte, width in bytes, start bit,
  width in bits, raw minimum and raw maximum (the last two for integers of up
  to 63 bits; :data:`UINT64` for a 64-bit unsigned field);
* ``ftab`` (float64): offset, scale.

The E2E header (Profile 5 as :class:`learig.drivers.e2e.E2ESender` writes it:
CRC-16/CCITT-FALSE over bytes 2.. then the data id, the counter in byte 2) is
written when a data id is given.

A module of its own, like :mod:`learig.drivers.corners`, so that tools which
rewrite Python bytecode can import the compiled code first.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

#: Kinds of a signal in a layout table.
ALIGNED, BITS, FLOAT32, FLOAT64, ZERO, UINT64 = range(6)
#: Columns of ``itab``.
KIND, BYTE, NBYTES, START, LENGTH, RAW_MIN, RAW_MAX = range(7)
#: Columns of ``ftab``.
OFFSET, SCALE = range(2)

#: No E2E header (the ``data_id`` argument of :func:`pack_frame`).
NO_E2E = -1


def _crc_table() -> NDArray[np.int64]:
    """CRC-16/CCITT (polynomial 0x1021, MSB first) by byte, as ``binascii.crc_hqx``."""
    table = np.empty(256, np.int64)
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
        table[byte] = crc & 0xFFFF
    return table


_CRC = _crc_table()


@njit(cache=True)
def crc16(data: NDArray[np.uint8], start: int, stop: int, crc: int) -> int:
    """CRC-16/CCITT of ``data[start:stop]`` from ``crc`` (``binascii.crc_hqx``)."""
    table = _CRC
    for i in range(start, stop):
        crc = ((crc << 8) & 0xFFFF) ^ table[((crc >> 8) ^ data[i]) & 0xFF]
    return crc


@njit(cache=True)
def crc_byte(crc: int, byte: int) -> int:
    """The CRC-16/CCITT ``crc`` continued by one more byte."""
    return ((crc << 8) & 0xFFFF) ^ _CRC[((crc >> 8) ^ byte) & 0xFF]


@njit(cache=True)
def _raw(x: float, lo: int, hi: int) -> int:
    # round() then saturate, done in the other order so that no float beyond int64
    # is converted: x <= lo rounds to at most lo (lo is an integer), x >= hi to at least hi.
    if x <= lo:
        return lo
    if x >= hi:
        return hi
    return np.int64(np.rint(x))


@njit(cache=True)
def pack_frame(source: NDArray[np.float64], index: NDArray[np.int64],
               itab: NDArray[np.int64], ftab: NDArray[np.float64], counter: int,
               data_id: int, out: NDArray[np.uint8]) -> int:
    """Encode signal ``i`` from ``source[index[i]]`` into ``out`` (zeroed first).

    With ``data_id`` (not :data:`NO_E2E`) the E2E counter and CRC are written
    into bytes 2, 0 and 1. Returns -1, or the row of the first signal whose
    value is NaN (the frame is then not valid).
    """
    out[:] = 0
    for i in range(itab.shape[0]):
        kind = itab[i, KIND]
        if kind == ZERO:
            continue
        x = (source[index[i]] - ftab[i, OFFSET]) / ftab[i, SCALE]
        if x != x:
            return i
        b = itab[i, BYTE]
        if kind == ALIGNED:
            r = _raw(x, itab[i, RAW_MIN], itab[i, RAW_MAX])
            for j in range(itab[i, NBYTES]):
                out[b + j] = (r >> (8 * j)) & 0xFF
        elif kind == BITS:
            r = _raw(x, itab[i, RAW_MIN], itab[i, RAW_MAX])
            start = itab[i, START]
            for j in range(itab[i, LENGTH]):
                if (r >> j) & 1:
                    bit = start + j
                    out[bit >> 3] |= np.uint8(1 << (bit & 7))
        elif kind == UINT64:
            if x >= 18446744073709551615.0:
                u = np.uint64(0xFFFFFFFFFFFFFFFF)
            elif x <= 0.0:
                u = np.uint64(0)
            else:
                u = np.uint64(np.rint(x))
            for j in range(8):
                out[b + j] = np.uint8((u >> np.uint64(8 * j)) & np.uint64(0xFF))
        else:
            if kind == FLOAT32:
                bits = np.int64(np.array([x], np.float32).view(np.uint32)[0])
                n = 4
            else:
                bits = np.array([x]).view(np.int64)[0]
                n = 8
            for j in range(n):
                out[b + j] = (bits >> (8 * j)) & 0xFF
    if data_id != NO_E2E:
        out[2] = counter
        crc = crc16(out, 2, out.shape[0], 0xFFFF)
        # then the data id, low byte first, as two more bytes of the message
        crc = crc_byte(crc_byte(crc, data_id & 0xFF), data_id >> 8)
        out[0] = crc & 0xFF
        out[1] = crc >> 8
    return -1


@njit(cache=True)
def _little_endian(data: bytes, start: int, n: int) -> np.uint64:
    """The ``n`` bytes of ``data`` from ``start`` as an unsigned little-endian integer."""
    u = np.uint64(0)
    for j in range(n):
        u |= np.uint64(data[start + j]) << np.uint64(8 * j)
    return u


@njit(cache=True)
def unpack_frame(data: bytes, itab: NDArray[np.int64], ftab: NDArray[np.float64],
                 out: NDArray[np.float64]) -> None:
    """Decode every signal of a frame into ``out`` (physical values, ``raw * scale +
    offset``), in table order: what :meth:`learig.drivers.codec.MessageCodec.decode_values`
    gives, as floats. ``itab`` from ``pack_tables()`` with no signal zeroed; the caller
    has checked the length."""
    for i in range(itab.shape[0]):
        kind = itab[i, KIND]
        b = itab[i, BYTE]
        if kind == BITS:
            start = itab[i, START]
            n = itab[i, LENGTH]
            r = 0
            for j in range(n):
                bit = start + j
                if (data[bit >> 3] >> (bit & 7)) & 1:
                    r |= 1 << j
            if itab[i, RAW_MIN] < 0 and r >= (1 << (n - 1)):
                r -= 1 << n
            x = float(r)
        elif kind == FLOAT32:
            x = float(np.array([np.uint32(_little_endian(data, b, 4))]).view(np.float32)[0])
        elif kind == FLOAT64:
            x = np.array([_little_endian(data, b, 8)]).view(np.float64)[0]
        else:  # ALIGNED or UINT64
            n = itab[i, NBYTES]
            u = _little_endian(data, b, n)
            if kind == UINT64:
                x = float(u)
            else:
                r = np.int64(u)
                if itab[i, RAW_MIN] < 0 and n < 8 and r >= (1 << (8 * n - 1)):
                    r -= 1 << (8 * n)
                x = float(r)
        out[i] = x * ftab[i, SCALE] + ftab[i, OFFSET]
