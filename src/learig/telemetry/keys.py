"""The telemetry key space under ``learig/<rig-id>/...`` and the fields of each stream.

A sample is a flat mapping of field name to number (or string for the
sequence streams). Per-corner fields end in ``_<corner>`` (``x2_FL``), the
naming of the plant loop's cycle record, so a record row can be published
as it is; ``x2`` is the strut (suspension) travel. The field names below
are the contract between the rig (publisher) and the monitors and Rerun
views; a missing field is shown as unknown, an extra field is carried along.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from learig.errors import TelemetryError

#: First segment of every learig key expression.
ROOT = "learig"

#: Rig id used when none is given.
DEFAULT_RIG = "rig0"

#: Corner names, in the order front-left, front-right, rear-left, rear-right.
CORNERS: tuple[str, ...] = ("FL", "FR", "RL", "RR")

#: Processes that hold a liveliness token ``learig/<rig>/alive/<process>``.
PROCESSES: tuple[str, ...] = ("plant", "drive", "sequence")

#: Key of the payload's source time, in seconds; reserved in every sample.
TIME_FIELD = "t"

_RIG_ID = re.compile(r"^[A-Za-z0-9_-]{1,64}$")


@dataclass(frozen=True)
class Stream:
    """One telemetry stream.

    Attributes
    ----------
    name : str
        Key suffix under ``learig/<rig-id>/``, e.g. ``plant/state``.
    schema : str
        Schema id carried in the Zenoh encoding (``application/json;<schema>``).
    rate_hz : float or None
        Default publish rate, Hz of the caller's time base; None publishes every sample.
    fields : dict of str to str
        Documented field name -> unit.
    """

    name: str
    schema: str
    rate_hz: float | None
    fields: dict[str, str]


def _per_corner(**quantities: str) -> dict[str, str]:
    return {f"{q}_{c}": unit for q, unit in quantities.items() for c in CORNERS}


#: Stream name -> definition. The schema ids are versioned: bump on a breaking change.
STREAMS: dict[str, Stream] = {
    "plant/state": Stream(
        "plant/state", "learig.plant_state.v1", 100.0,
        {**_per_corner(x2="m", force="N", demand="N", body_accel="m/s^2"),
         "body_accel": "m/s^2", "heave": "m", "roll": "deg", "pitch": "deg",
         "lat_accel": "m/s^2", "speed": "m/s"}),
    "drive/status": Stream(
        "drive/status", "learig.drive_status.v1", 100.0,
        _per_corner(force="N", current="A", temp="degC", derate="0/1", fault="0/1")),
    "rig/health": Stream(
        "rig/health", "learig.rig_health.v1", 10.0,
        {"cycles": "1", "overruns": "1", "wake_p50_us": "us", "wake_p99_us": "us",
         "wake_max_us": "us", "compute_p99_us": "us", "dropped": "1", "can_timeouts": "1"}),
    "sequence/progress": Stream(
        "sequence/progress", "learig.sequence_progress.v1", None,
        {"step": "text", "index": "1", "count": "1", "fraction": "0..1"}),
    "sequence/events": Stream(
        "sequence/events", "learig.sequence_event.v1", None,
        {"text": "text", "level": "text"}),
}

#: Schema ids of the two queryables' replies.
CONFIG_SCHEMA = "learig.rig_config.v1"
HEALTH_SCHEMA = STREAMS["rig/health"].schema


def check_rig_id(rig_id: str) -> str:
    """Return ``rig_id`` if it is one plain key segment, else raise.

    Parameters
    ----------
    rig_id : str
        Letters, digits, ``_`` and ``-``; no ``/`` or wildcards, so one rig
        can never address another's keys.

    Raises
    ------
    TelemetryError
        If the id is empty, too long or holds other characters.
    """
    if not _RIG_ID.match(rig_id):
        raise TelemetryError(f"rig id {rig_id!r}: use 1 to 64 of A-Z a-z 0-9 _ -")
    return rig_id


def stream(name: str) -> Stream:
    """The stream called ``name``; a :class:`TelemetryError` lists the known ones."""
    try:
        return STREAMS[name]
    except KeyError:
        raise TelemetryError(
            f"unknown telemetry stream {name!r}; known: {', '.join(STREAMS)}") from None


def rig_prefix(rig_id: str) -> str:
    """``learig/<rig-id>``."""
    return f"{ROOT}/{check_rig_id(rig_id)}"


def stream_key(rig_id: str, name: str) -> str:
    """Key expression of stream ``name`` on rig ``rig_id``."""
    return f"{rig_prefix(rig_id)}/{stream(name).name}"


def alive_key(rig_id: str, process: str) -> str:
    """Liveliness key ``learig/<rig-id>/alive/<process>``."""
    if process != "*":
        check_rig_id(process)  # same alphabet: one segment
    return f"{rig_prefix(rig_id)}/alive/{process}"


def config_key(rig_id: str) -> str:
    """Queryable key of the rig configuration."""
    return f"{rig_prefix(rig_id)}/config"


def health_key(rig_id: str) -> str:
    """Queryable key of the current rig health."""
    return f"{rig_prefix(rig_id)}/health"


def split_key(key: str) -> tuple[str, str]:
    """Split ``learig/<rig>/<rest>`` into ``(rig, rest)``.

    Raises
    ------
    TelemetryError
        If the key is not under ``learig/``.
    """
    parts = key.split("/", 2)
    if len(parts) != 3 or parts[0] != ROOT:
        raise TelemetryError(f"not a learig telemetry key: {key!r}")
    return parts[1], parts[2]
