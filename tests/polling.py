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
