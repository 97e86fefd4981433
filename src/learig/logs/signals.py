"""Finalize the evidence file on SIGINT and SIGTERM.

A signal that arrives while the writer is inside a write is deferred to the end
of that write (the MCAP chunk must not be left half-built); then the file is
closed with its summary and footer, and the signal goes on: SIGINT raises
``KeyboardInterrupt`` (the previous handler runs), SIGTERM raises
``SystemExit(128 + 15)``, so ``finally`` blocks still bring the rig to its safe
state. Signals reach only the main thread: write from the main thread.
"""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Callable, Iterable, Iterator
from types import FrameType
from typing import Any

from learig.logs.writer import EvidenceWriter

_Handler = Callable[[int, FrameType | None], Any] | int | None


def finalize_on_signals(writer: EvidenceWriter,
                        signals: Iterable[int] = (signal.SIGINT, signal.SIGTERM),
                        ) -> Callable[[], None]:
    """Make ``signals`` close ``writer`` (summary and footer) before they take effect.

    Parameters
    ----------
    writer : EvidenceWriter
        The open evidence writer.
    signals : iterable of int
        Signal numbers (default SIGINT and SIGTERM).

    Returns
    -------
    callable
        Restores the previous handlers (call it when the run is over).

    Examples
    --------
    >>> with EvidenceWriter(path) as ev:  # doctest: +SKIP
    ...     restore = finalize_on_signals(ev)
    ...     try:
    ...         run_sequence(ev)
    ...     finally:
    ...         restore()
    """
    previous: dict[int, _Handler] = {}

    def restore() -> None:
        for sig, old in previous.items():
            signal.signal(sig, old if old is not None else signal.SIG_DFL)
        previous.clear()

    def deliver(signum: int, frame: FrameType | None) -> None:
        writer.on_idle = None
        old = previous.get(signum)
        restore()
        writer.close()
        if callable(old):
            old(signum, frame)  # e.g. default_int_handler raises KeyboardInterrupt
        raise SystemExit(128 + signum)

    def handler(signum: int, frame: FrameType | None) -> None:
        if writer.closed:
            old = previous.get(signum)
            restore()
            if callable(old):
                old(signum, frame)
            raise SystemExit(128 + signum)
        if writer.busy:  # inside the MCAP library: finish this write first
            writer.on_idle = lambda: deliver(signum, None)
            return
        deliver(signum, frame)

    for sig in signals:
        old = signal.getsignal(sig)
        if old == signal.SIG_IGN:
            continue  # the parent chose to ignore it (nohup): keep that
        previous[sig] = old
        signal.signal(sig, handler)
    return restore


@contextlib.contextmanager
def finalizing(writer: EvidenceWriter, signals: Iterable[int] = (signal.SIGINT, signal.SIGTERM),
               ) -> Iterator[EvidenceWriter]:
    """Context manager form of :func:`finalize_on_signals`: handlers restored on exit.

    Parameters
    ----------
    writer : EvidenceWriter
        The open evidence writer.
    signals : iterable of int
        Signal numbers.
    """
    restore = finalize_on_signals(writer, signals)
    try:
        yield writer
    finally:
        restore()
