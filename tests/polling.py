"""Waiting for something another process or thread makes true (telemetry arriving)."""

from __future__ import annotations

import time
from collections.abc import Callable


def wait(cond: Callable[[], object], timeout: float = 5.0) -> bool:
    """Poll ``cond`` every 10 ms until it is true or ``timeout`` (s) ran out; its last value."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.01)
    return bool(cond())


def run_until(cond: Callable[[], object], step: Callable[[], object],
              timeout: float = 60.0) -> bool:
    """Call ``step`` (run more of a loop) until ``cond`` is true or ``timeout`` (s) of
    wall time ran out; ``cond``'s last value. For an event that comes when the machine
    lets it (a real-time loop's idle time): wait for it, not for a fixed amount of work."""
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() >= deadline:
            return bool(cond())
        step()
    return True
