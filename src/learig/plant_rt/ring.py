"""A single-producer, single-consumer ring of fixed-width records in shared memory.

The real-time loop writes one record (a row of float64) per cycle; another
process (the recorder: evidence and telemetry) reads them in batches, outside
the loop's interpreter lock, so a slow disk or monitor cannot stall the loop.
A full ring never blocks the writer: the record is dropped and counted, and
the count is part of the run's timing contract.

Layout: a header of four little-endian uint64 (write index, read index,
dropped count, width) followed by ``capacity x width`` float64. The writer
fills the row, then publishes it by storing the new write index; the reader
reads the write index, then the rows (x86 and ARM64 keep that store order for
aligned 8-byte stores made by one thread).
"""

from __future__ import annotations

import struct
from multiprocessing import shared_memory

import numpy as np
from numpy.typing import NDArray

_HEADER = struct.Struct("<4Q")
_W, _R, _D, _WIDTH = 0, 8, 16, 24


class SampleRing:
    """The ring, on a new or an existing shared-memory block.

    Parameters
    ----------
    width : int
        Floats per record.
    capacity : int
        Records the ring holds (default 8192: 8 s at 1 kHz).
    name : str or None
        Attach to the existing block of that name instead of creating one.
    """

    def __init__(self, width: int, capacity: int = 8192, name: str | None = None) -> None:
        size = _HEADER.size + capacity * width * 8
        if name is None:
            self.shm = shared_memory.SharedMemory(create=True, size=size)
            _HEADER.pack_into(self.shm.buf, 0, 0, 0, 0, width)
            self.owner = True
        else:
            self.shm = shared_memory.SharedMemory(name=name)
            self.owner = False
            stored = struct.unpack_from("<Q", self.shm.buf, _WIDTH)[0]
            if stored != width:
                raise ValueError(f"ring {name} holds records of {stored} floats, not {width}")
        self.width = width
        self.capacity = capacity
        self._rows: NDArray[np.float64] = np.ndarray(
            (capacity, width), dtype=np.float64, buffer=self.shm.buf, offset=_HEADER.size
        )
        self._pack = struct.Struct(f"<{width}d").pack_into
        self._q = struct.Struct("<Q")
        self._buf = self.shm.buf
        self._row_bytes = width * 8
        # The writer's own copies of the indices (there is one writer): the write index,
        # and the read index as last read, re-read only when the ring looks full.
        self._w = self._get(_W)
        self._r_seen = self._get(_R)

    @property
    def name(self) -> str:
        """Name of the shared-memory block, for the other process to attach."""
        return self.shm.name

    def _get(self, off: int) -> int:
        return self._q.unpack_from(self.shm.buf, off)[0]

    def push(self, values: list[float] | tuple[float, ...]) -> bool:
        """Write one record (``width`` floats); False when full and dropped.

        Only one object may write to a ring (it keeps its own write index).
        """
        buf, w = self._buf, self._w
        if w - self._r_seen >= self.capacity:
            self._r_seen = self._q.unpack_from(buf, _R)[0]
            if w - self._r_seen >= self.capacity:
                self._q.pack_into(buf, _D, self._q.unpack_from(buf, _D)[0] + 1)
                return False
        self._pack(buf, _HEADER.size + (w % self.capacity) * self._row_bytes, *values)
        self._w = w + 1
        self._q.pack_into(buf, _W, w + 1)  # publish after the row is written
        return True

    def pop_all(self, limit: int | None = None) -> NDArray[np.float64]:
        """Take every record written so far (at most ``limit``), oldest first (a copy)."""
        w, r = self._get(_W), self._get(_R)
        n = w - r if limit is None else min(w - r, limit)
        if n <= 0:
            return np.empty((0, self.width))
        start = r % self.capacity
        idx = (start + np.arange(n)) % self.capacity
        out = self._rows[idx].copy()
        self._q.pack_into(self.shm.buf, _R, r + n)
        return out

    def discard(self) -> None:
        """Drop every record written so far, unread (no copy)."""
        self._q.pack_into(self.shm.buf, _R, self._get(_W))

    @property
    def dropped(self) -> int:
        """Records dropped because the ring was full."""
        return self._get(_D)

    @property
    def written(self) -> int:
        """Records written (published) so far."""
        return self._get(_W)

    def close(self) -> None:
        """Detach; the creating side also frees the block."""
        del self._rows, self._buf
        self.shm.close()
        if self.owner:
            self.shm.unlink()
