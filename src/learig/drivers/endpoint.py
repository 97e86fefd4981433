"""Protected send and receive endpoints: a message's codec with its E2E side.

Both the plant and the drive talk through these, so a frame is encoded,
protected, checked and decoded the same way on each side of the bus.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from learig.drivers import framepack as fp
from learig.drivers.codec import MessageCodec
from learig.drivers.database import RigDatabase
from learig.drivers.e2e import E2EReceiver, E2ESender, E2EStatus
from learig.errors import DbcError


class TxEndpoint:
    """Encode and (when the DBC protects the message) E2E-protect frames of one message.

    Parameters
    ----------
    rdb : RigDatabase
        The loaded DBC.
    name : str
        Message name.
    """

    __slots__ = ("_data_id", "_n", "_packer", "codec", "frame_id", "is_fd", "name", "sender")

    def __init__(self, rdb: RigDatabase, name: str) -> None:
        info = rdb[name]
        self.name = name
        self.codec = MessageCodec(info.message)
        self.frame_id = self.codec.frame_id
        self.is_fd = self.codec.is_fd
        self.sender = (E2ESender(info.e2e.data_id, self.codec.length)
                       if info.e2e is not None else None)
        # The compiled packer spends nothing on the header signals it overwrites.
        header = () if info.e2e is None else (info.e2e.crc_signal, info.e2e.counter_signal)
        self._packer = self.codec.packer(zero=header)
        self._data_id = fp.NO_E2E if self.sender is None else self.sender.data_id
        self._n = len(self.codec.signal_names)

    def frame(self, values: Mapping[str, float]) -> bytes:
        """The next frame's bytes for ``values`` (counter and CRC filled in)."""
        data = self.codec.encode(values)
        return self.sender.protect(data) if self.sender is not None else data

    def frame_values(self, values: Sequence[float]) -> bytes:
        """As :meth:`frame`, with every value in the codec's ``signal_names`` order.

        The values of the E2E header signals (CRC, counter) do not matter: the
        sender overwrites them.
        """
        if len(values) != self._n:
            raise DbcError(self.name, "", f"{len(values)} values for {self._n} signals")
        return self.frame_from(np.asarray(values, dtype=np.float64), self._packer.index)

    def frame_from(self, source: NDArray[np.float64], index: NDArray[np.int64]) -> bytes:
        """As :meth:`frame_values`, signal ``i`` (in ``signal_names`` order) taken from
        ``source[index[i]]``: the hot loops' form, one compiled call from their state.

        Raises
        ------
        DbcError
            For a NaN value (the counter does not advance: no frame was made).
        """
        s = self.sender
        counter = 0 if s is None else s.counter
        data = self._packer.pack(source, index, counter, self._data_id)
        if s is not None:  # only once a frame was made
            s.counter = (counter + 1) & 0xFF
        return data


class RxEndpoint:
    """Check (E2E) and decode frames of one message.

    Parameters
    ----------
    rdb : RigDatabase
        The loaded DBC.
    name : str
        Message name.
    timeout : float, optional
        Receive timeout, s; default the DBC's ``E2ETimeoutMs``.
    row : ndarray, optional
        Where the E2E receiver keeps its state (see :class:`E2EReceiver`).

    Attributes
    ----------
    last : tuple or None
        The latest usable frame's values in the codec's ``signal_names`` order
        (what the hot loops read, by :meth:`index`).
    receiver : E2EReceiver or None
        The E2E state (``None`` for an unprotected message).
    """

    __slots__ = ("_decode", "_keys", "_values", "codec", "frame_id", "last", "name",
                 "receiver")

    def __init__(self, rdb: RigDatabase, name: str, timeout: float | None = None,
                 row: NDArray[np.float64] | None = None) -> None:
        info = rdb[name]
        self.name = name
        self.codec = MessageCodec(info.message)
        self.frame_id = self.codec.frame_id
        self.last: tuple[float, ...] | None = None
        self._decode = self.codec.values_decoder()
        self._values: dict[str, float] | None = None
        # The dict's key order is the codec's decode() order (struct fields, then bits).
        names = self.codec.signal_names
        self._keys = tuple((k, names.index(k)) for k in self.codec.decode(bytes(self.codec.length)))
        e = info.e2e
        self.receiver = (E2EReceiver(e.data_id, self.codec.length, e.max_delta_counter,
                                     timeout if timeout is not None else e.timeout, row=row)
                         if e is not None else None)

    @property
    def values(self) -> dict[str, float] | None:
        """The latest usable frame's values by signal name (built on first use)."""
        if self._values is None and self.last is not None:
            last = self.last
            self._values = {k: last[i] for k, i in self._keys}
        return self._values

    def index(self, name: str) -> int:
        """Position of signal ``name`` in :attr:`last`."""
        return self.codec.index(name)

    def check(self, data: bytes | bytearray, now: float) -> E2EStatus:
        """Check a frame received at ``now`` (s); on a usable one, decode it into :attr:`last`."""
        if self.receiver is None:
            if len(data) != self.codec.length:
                return E2EStatus.ERROR
            self.last = self.codec.decode_values(data)
            self._values = None
            return E2EStatus.OK
        status = self.receiver.check(data, now)
        if status is _OK or status is _OK_SOME_LOST:  # usable, so of the message's length
            self.last = self._decode(data)
            self._values = None
        return status


_OK, _OK_SOME_LOST = E2EStatus.OK, E2EStatus.OK_SOME_LOST
