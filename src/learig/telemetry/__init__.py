"""Zenoh telemetry: read-only, decimated streams from the rig to monitors and Rerun.

One module per concern: :mod:`~learig.telemetry.keys` (the key space and the
stream fields), :mod:`~learig.telemetry.config` (Zenoh configuration, loopback
by default), :mod:`~learig.telemetry.codec` (the JSON payloads),
:mod:`~learig.telemetry.publisher` (the rig side), :mod:`~learig.telemetry.monitor`
(the terminal dashboard) and :mod:`~learig.telemetry.rerun_view` (Rerun views).

The package is fed by the plant, the drive and the sequence runner; it imports
none of them.
"""

from __future__ import annotations

from learig.telemetry.keys import CORNERS, DEFAULT_RIG, STREAMS
from learig.telemetry.publisher import TelemetryPublisher

__all__ = ["CORNERS", "DEFAULT_RIG", "STREAMS", "TelemetryPublisher"]
