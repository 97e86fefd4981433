"""Precompiled message codecs for the hot loop, byte for byte the same as cantools.

cantools is the reader of the DBC and the reference codec; its general
encode/decode (any byte order, multiplexing, choices, range checks) costs tens
of microseconds per 64-byte frame. :func:`compile_message` turns one cantools
message into a :class:`MessageCodec` with

* one :class:`struct.Struct` for every byte-aligned 8/16/32/64-bit integer
  (and 32/64-bit float) signal, with pad bytes for the gaps, and
* shift-and-mask extraction from the frame as one little-endian integer for
  the remaining bit fields (flags, 4-bit enums),

and generates one straight-line Python function each for encode and decode
from that layout (no loop over signals at run time). The hot loop's form of
encode, values by position (:meth:`MessageCodec.encode_values`, and the
:class:`FramePacker` the send endpoints use), is one compiled call per frame from
the same layout instead (:mod:`learig.drivers.framepack`).

Physical to raw is ``round((value - offset) / scale)`` and raw to physical
``raw * scale + offset``, the same floating-point operations cantools uses,
so the bytes and values are identical (the tests check this for every
message with random values). Two deliberate differences: values beyond a
signal's raw range (infinities included) *saturate* at it (a sensor pinned at
full scale, never a wrapped sign), where cantools raises; and the decoded
values are plain numbers, never choice names. A NaN cannot be encoded (an
error names the signal).
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from cantools.database.can import Message
from numpy.typing import NDArray

from learig.drivers import framepack as fp
from learig.errors import DbcError

_INT_CODES = {(8, False): "B", (8, True): "b", (16, False): "H", (16, True): "h",
              (32, False): "I", (32, True): "i", (64, False): "Q", (64, True): "q"}
_FLOAT_CODES = {32: "f", 64: "d"}


@dataclass(frozen=True)
class SignalLayout:
    """Where one signal lives and how it scales (precomputed from the DBC).

    Attributes
    ----------
    name : str
        Signal name.
    start, length : int
        Start bit (Intel numbering) and width, bits.
    signed, is_float : bool
        Raw representation.
    scale, offset : float
        ``physical = raw * scale + offset``.
    raw_min, raw_max : int
        Raw range of the bit field (saturation limits).
    aligned : bool
        True when the signal is decoded by the frame's struct.
    """

    name: str
    start: int
    length: int
    signed: bool
    is_float: bool
    scale: float
    offset: float
    raw_min: int
    raw_max: int
    aligned: bool


def _scaled(v: str, offset: float, scale: float) -> str:
    """Source of ``(v - offset) / scale``; an integer 0 offset is left out (``x - 0`` is
    ``x`` for every int and float, -0.0 included)."""
    if type(offset) is int and offset == 0:
        return f"{v} / {scale!r}"
    return f"({v} - {offset!r}) / {scale!r}"


def _saturated_round(x: str, lo: int, hi: int) -> str:
    """Source of ``round(x)`` saturated at ``[lo, hi]``, compared first: ``x <= lo`` rounds
    to at most ``lo`` and ``x >= hi`` to at least ``hi`` (integers), so the result is
    that of rounding then saturating, and an infinity saturates instead of raising."""
    return f"{lo} if {x} <= {lo} else ({hi} if {x} >= {hi} else round({x}))"


def _physical(raw: str, scale: float, offset: float, raw_is_float: bool) -> str:
    """Source of ``raw * scale + offset`` without the operations that change no bit.

    ``* 1`` (integer 1) is exact for ints and floats. ``+ 0`` (integer 0) is
    exact for an integer raw value times an integer or positive scale (which
    cannot give -0.0, the one float that ``+ 0`` changes); it stays for floats.
    """
    out = raw if (type(scale) is int and scale == 1) else f"{raw} * {scale!r}"
    zero = type(offset) is int and offset == 0
    if zero and not raw_is_float and (type(scale) is int or scale > 0):
        return out
    return f"{out} + {offset!r}"


class MessageCodec:
    """Encode and decode one message without cantools in the loop.

    Parameters
    ----------
    message : cantools Message
        The message to compile.

    Attributes
    ----------
    name : str
    frame_id : int
    length : int
        Frame length, bytes.
    signal_names : tuple of str
        Signal order of :meth:`encode_values` and :meth:`decode_values`.
    layouts : tuple of SignalLayout
        In the same order.
    source : str
        The generated Python source of the encode (by name) and decode (by
        name and by position) functions.
    """

    def __init__(self, message: Message) -> None:
        self.name = str(message.name)
        self.frame_id = int(message.frame_id)
        self.length = int(message.length)
        self.is_fd = bool(message.is_fd)
        layouts: list[SignalLayout] = []
        for s in message.signals:
            if s.byte_order != "little_endian":
                raise DbcError(self.name, s.name, "big-endian signals are not compiled")
            aligned = s.start % 8 == 0 and (
                (s.is_float and s.length in _FLOAT_CODES)
                or (not s.is_float and (s.length, s.is_signed) in _INT_CODES))
            if s.is_float and not aligned:
                raise DbcError(self.name, s.name, "a float signal must be byte-aligned")
            if s.is_signed:
                rmin, rmax = -(1 << (s.length - 1)), (1 << (s.length - 1)) - 1
            else:
                rmin, rmax = 0, (1 << s.length) - 1
            layouts.append(SignalLayout(
                name=s.name, start=s.start, length=s.length, signed=s.is_signed,
                is_float=s.is_float, scale=s.scale, offset=s.offset,
                raw_min=rmin, raw_max=rmax, aligned=aligned))
            if s.start + s.length > 8 * self.length:
                raise DbcError(self.name, s.name, "signal runs past the frame length")
        self.layouts = tuple(layouts)
        self.signal_names = tuple(lay.name for lay in layouts)
        self._index = {n: i for i, n in enumerate(self.signal_names)}

        # The struct covers the aligned signals in byte order, pads the rest.
        aligned_sorted = sorted((i for i, lay in enumerate(layouts) if lay.aligned),
                                key=lambda i: layouts[i].start)
        fmt, pos = "<", 0
        for i in aligned_sorted:
            lay = layouts[i]
            byte = lay.start // 8
            if byte > pos:
                fmt += f"{byte - pos}x"
            fmt += _FLOAT_CODES[lay.length] if lay.is_float else _INT_CODES[(lay.length,
                                                                               lay.signed)]
            pos = byte + lay.length // 8
        if self.length > pos:
            fmt += f"{self.length - pos}x"
        self._struct = struct.Struct(fmt)
        self._aligned = tuple(aligned_sorted)
        self._bits = tuple(i for i, lay in enumerate(layouts) if not lay.aligned)
        # Per-signal tuples for the loops (attribute access is slow in Python).
        self._enc_aligned = tuple(
            (layouts[i].name, layouts[i].offset, layouts[i].scale, layouts[i].raw_min,
             layouts[i].raw_max, layouts[i].is_float) for i in self._aligned)
        self._enc_bits = tuple(
            (layouts[i].name, layouts[i].offset, layouts[i].scale, layouts[i].raw_min,
             layouts[i].raw_max, layouts[i].start, (1 << layouts[i].length) - 1)
            for i in self._bits)
        self._dec_aligned = tuple(
            (layouts[i].name, layouts[i].scale, layouts[i].offset) for i in self._aligned)
        self._dec_bits = tuple(
            (layouts[i].name, layouts[i].start, (1 << layouts[i].length) - 1,
             (1 << (layouts[i].length - 1)) if layouts[i].signed else 0,
             1 << layouts[i].length, layouts[i].scale, layouts[i].offset)
            for i in self._bits)

        self._encode, self._decode = self._generate()

    def _is_float(self, name: str) -> bool:
        return self.layouts[self._index[name]].is_float

    def _generate(self) -> tuple[Any, Any]:
        """Straight-line encode and decode functions for this layout (no per-signal loop).

        The source is built from the layout tuples above, with every constant
        as an exact literal (``repr`` of a float round-trips), the same
        operations in the same order as cantools, and compiled once.
        """
        enc = ["def encode(values):", "    g = values.get"]
        raws = []
        for k, (name, off, sc, lo, hi, is_float) in enumerate(self._enc_aligned):
            enc.append(f"    v = g({name!r})")
            if is_float:
                enc.append(f"    r{k} = 0.0 if v is None else {_scaled('v', off, sc)}")
            else:
                enc += ["    if v is None:", f"        r{k} = 0",
                        "    else:",
                        f"        x = {_scaled('v', off, sc)}",
                        f"        r{k} = {_saturated_round('x', lo, hi)}"]
            raws.append(f"r{k}")
        enc.append(f"    data = pack({', '.join(raws)})")
        if self._enc_bits:
            enc.append("    w = 0")
            for name, off, sc, lo, hi, start, mask in self._enc_bits:
                enc += [f"    v = g({name!r})", "    if v is not None:",
                        f"        x = {_scaled('v', off, sc)}",
                        f"        r = {_saturated_round('x', lo, hi)}",
                        f"        w |= (r & {mask}) << {start}"]
            enc.append(f"    return (from_bytes(data, 'little') | w).to_bytes({self.length}, "
                       "'little')")
        else:
            enc.append("    return data")
        dec = ["def decode(data):", "    r = unpack(data)"]
        items = []
        for k, (name, sc, off) in enumerate(self._dec_aligned):
            items.append(f"{name!r}: {_physical(f'r[{k}]', sc, off, self._is_float(name))}")
        if self._dec_bits:
            dec.append("    w = from_bytes(data, 'little')")
            for k, (name, start, mask, sign, span, sc, off) in enumerate(self._dec_bits):
                dec.append(f"    b{k} = (w >> {start}) & {mask}")
                if sign:
                    dec.append(f"    if b{k} & {sign}:")
                    dec.append(f"        b{k} -= {span}")
                items.append(f"{name!r}: {_physical(f'b{k}', sc, off, False)}")
        dec.append("    return {" + ", ".join(items) + "}")
        dec_seq = self._sequence_decoder()
        scope: dict[str, Any] = {"pack": self._struct.pack, "unpack": self._struct.unpack,
                                 "from_bytes": int.from_bytes, "round": round}
        source = "\n\n".join("\n".join(f) for f in (enc, dec, dec_seq)) + "\n"
        exec(compile(source, f"<learig codec {self.name}>", "exec"), scope)
        self.source = source
        self._decode_seq = scope["decode_seq"]
        self._packer: FramePacker | None = None  # made on first use (it loads compiled code)
        return scope["encode"], scope["decode"]

    def pack_tables(self, zero: Iterable[str] = ()) -> tuple[NDArray[np.int64],
                                                              NDArray[np.float64]]:
        """The layout tables of :func:`learig.drivers.framepack.pack_frame`, in
        :attr:`signal_names` order; the signals named in ``zero`` are packed as raw 0
        whatever their values (the E2E header, which the sender overwrites).

        Raises
        ------
        DbcError
            For a name in ``zero`` that is not a signal of the message.
        """
        skip = {self.index(name) for name in zero}
        itab = np.zeros((len(self.layouts), 7), np.int64)
        ftab = np.zeros((len(self.layouts), 2))
        for i, lay in enumerate(self.layouts):
            if i in skip:
                kind = fp.ZERO
            elif lay.is_float:
                kind = fp.FLOAT32 if lay.length == 32 else fp.FLOAT64
            elif lay.length == 64 and not lay.signed:
                kind = fp.UINT64
            else:
                kind = fp.ALIGNED if lay.aligned else fp.BITS
            # no raw range in the int64 table for floats, nor for a 64-bit unsigned one
            wide = kind in (fp.UINT64, fp.FLOAT32, fp.FLOAT64)
            itab[i] = (kind, lay.start // 8, lay.length // 8, lay.start, lay.length,
                       0 if wide else lay.raw_min, 0 if wide else lay.raw_max)
            ftab[i] = (lay.offset, lay.scale)
        return itab, ftab

    def packer(self, zero: Iterable[str] = ()) -> FramePacker:
        """A compiled encoder of this message that packs the signals named in ``zero``
        as raw 0 whatever their values (see :meth:`pack_tables`)."""
        return FramePacker(self, zero)

    def _sequence_decoder(self) -> list[str]:
        dec = ["def decode_seq(data):", "    r = unpack(data)"]
        items = dict.fromkeys(self.signal_names, "")
        for k, (name, sc, off) in enumerate(self._dec_aligned):
            items[name] = _physical(f"r[{k}]", sc, off, self._is_float(name))
        if self._dec_bits:
            dec.append("    w = from_bytes(data, 'little')")
            for k, (name, start, mask, sign, span, sc, off) in enumerate(self._dec_bits):
                dec.append(f"    b{k} = (w >> {start}) & {mask}")
                if sign:
                    dec.append(f"    if b{k} & {sign}:")
                    dec.append(f"        b{k} -= {span}")
                items[name] = _physical(f"b{k}", sc, off, False)
        dec.append("    return (" + ", ".join(items.values()) + ",)")
        return dec

    # -- encode ---------------------------------------------------------------------------
    def encode(self, values: Mapping[str, float]) -> bytes:
        """Physical values by signal name to the frame's bytes.

        Signals not in ``values`` are sent as raw 0 (the E2E header is then
        written by :class:`learig.drivers.e2e.E2ESender`). Values beyond a
        signal's raw range saturate.

        Parameters
        ----------
        values : mapping
            Signal name to physical value, in the DBC's units.

        Raises
        ------
        DbcError
            For a NaN value (naming the signal).
        """
        try:
            return self._encode(values)  # type: ignore[no-any-return]
        except ValueError:  # round(nan); found after the fact, so the normal path pays nothing
            for name in self.signal_names:
                v = values.get(name)
                if v is not None and v != v:
                    raise DbcError(self.name, name, "value is NaN") from None
            raise

    def encode_values(self, values: Sequence[float]) -> bytes:
        """As :meth:`encode`, with every value given, in :attr:`signal_names` order.

        The hot loop's form: no names looked up, the same bytes.

        Raises
        ------
        DbcError
            When ``values`` does not hold one value per signal, or one is NaN.
        """
        if len(values) != len(self.signal_names):
            raise DbcError(self.name, "", f"{len(values)} values for "
                           f"{len(self.signal_names)} signals")
        if self._packer is None:
            self._packer = FramePacker(self)
        return self._packer.pack(np.asarray(values, dtype=np.float64), self._packer.index)

    # -- decode ---------------------------------------------------------------------------
    def decode(self, data: bytes | bytearray) -> dict[str, float]:
        """The frame's bytes to physical values by signal name.

        Raises
        ------
        DbcError
            When ``data`` is not the message length.
        """
        if len(data) != self.length:
            raise DbcError(self.name, "", f"frame is {len(data)} bytes, expected {self.length}")
        return self._decode(data)

    def decode_values(self, data: bytes | bytearray) -> tuple[float, ...]:
        """As :meth:`decode`, as a tuple in :attr:`signal_names` order (no dict built).

        Raises
        ------
        DbcError
            When ``data`` is not the message length.
        """
        if len(data) != self.length:
            raise DbcError(self.name, "", f"frame is {len(data)} bytes, expected {self.length}")
        return self._decode_seq(data)

    def values_decoder(self) -> Callable[[bytes | bytearray], tuple[float, ...]]:
        """:meth:`decode_values` without the length check, for a caller that has
        checked the length (the E2E check does)."""
        return self._decode_seq  # type: ignore[no-any-return]

    def index(self, name: str) -> int:
        """Position of a signal in :attr:`signal_names`."""
        try:
            return self._index[name]
        except KeyError:
            raise DbcError(self.name, name, "no such signal") from None


class FramePacker:
    """One message's compiled encoder: its layout tables and output buffer.

    Parameters
    ----------
    codec : MessageCodec
        The message.
    zero : iterable of str
        Signals packed as raw 0 whatever their values (the E2E header).

    Attributes
    ----------
    index : ndarray of int64
        ``0 .. n-1``: the ``index`` that takes signal ``i`` from ``source[i]``.
    """

    __slots__ = ("_ftab", "_itab", "_names", "_out", "index", "message")

    def __init__(self, codec: MessageCodec, zero: Iterable[str] = ()) -> None:
        self._itab, self._ftab = codec.pack_tables(zero)
        self._names, self.message = codec.signal_names, codec.name
        self.index = np.arange(len(self._names))
        self._out = np.zeros(codec.length, np.uint8)
        # The first compiled call of a process loads the code: here, not in a loop's cycle.
        fp.pack_frame(np.zeros(len(self._names)), self.index, self._itab, self._ftab, 0,
                      fp.NO_E2E, self._out)

    def pack(self, source: NDArray[np.float64], index: NDArray[np.int64], counter: int = 0,
             data_id: int = fp.NO_E2E) -> bytes:
        """The frame with signal ``i`` (in ``signal_names`` order) from ``source[index[i]]``;
        with a ``data_id`` the E2E ``counter`` and CRC written into its header.

        Raises
        ------
        DbcError
            For a NaN value (naming the signal).
        """
        bad = fp.pack_frame(source, index, self._itab, self._ftab, counter, data_id, self._out)
        if bad >= 0:
            raise DbcError(self.message, self._names[bad], "value is NaN")
        return self._out.tobytes()


def compile_message(message: Message) -> MessageCodec:
    """Compile one cantools message (see :class:`MessageCodec`)."""
    return MessageCodec(message)


def compile_database(messages: Sequence[Message]) -> dict[int, MessageCodec]:
    """Compile every message; returns codecs by frame id."""
    return {int(m.frame_id): MessageCodec(m) for m in messages}
