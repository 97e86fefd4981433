"""The rig's record store: every cycle record of a run, in one table that grows.

The loop's records reach the rig in batches (a drain of the sample ring every
few hundred cycles), and sequences read the whole table often (the evidence
pump every 0.5 s, ``wait_until`` every 10 ms). A table that grows by doubling
makes both cheap: appending a batch is amortized O(batch), and reading is a
view of the rows so far, not a copy (a list of batches concatenated on each
read made a long run quadratic: 36 % of a 300 s sequence's wall time).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


class RecordStore:
    """Rows of ``width`` float64, appended in batches, read as one array.

    Parameters
    ----------
    width : int
        Floats per row.
    capacity : int
        Rows to allocate at first (it doubles when full).
    keep : bool
        Keep the rows (False: count them and drop them, for runs that read none:
        their memory then does not grow with the run).
    """

    __slots__ = ("_buf", "_n", "keep", "rows_seen", "width")

    def __init__(self, width: int, capacity: int = 4096, keep: bool = True) -> None:
        self.width = width
        self.keep = keep
        self._buf = np.empty((max(1, capacity) if keep else 0, width))
        self._n = 0
        #: Rows appended so far, kept or not.
        self.rows_seen = 0

    def __len__(self) -> int:
        return self._n

    def append(self, rows: NDArray[np.float64]) -> None:
        """Add a batch of rows (shape ``(k, width)``) at the end."""
        if rows.ndim != 2 or rows.shape[1] != self.width:
            raise ValueError(f"rows of shape {rows.shape}; the store holds rows of "
                             f"{self.width}")
        k = rows.shape[0]
        self.rows_seen += k
        if not self.keep or k == 0:
            return
        need = self._n + k
        if need > self._buf.shape[0]:
            grown = np.empty((max(need, 2 * self._buf.shape[0]), self.width))
            grown[:self._n] = self._buf[:self._n]
            self._buf = grown
        self._buf[self._n:need] = rows
        self._n = need

    def view(self) -> NDArray[np.float64]:
        """The rows so far, oldest first: a view (later appends do not change it)."""
        return self._buf[:self._n]

    def clear(self) -> None:
        """Drop every row (the allocation is kept)."""
        self._n = 0
