"""JSON schemas of the evidence channels and their standard topic names.

Every channel of an evidence file carries a JSON Schema (draft 2020-12) so
Foxglove and other MCAP viewers show named fields. Numbers that may be
non-finite are ``number`` or ``null``: JSON has no NaN, and the writer encodes
NaN and infinities as ``null``.

Standard topics (registered by the writer on first use):

==========================  ===========================  ================================
topic                       schema                        one message per
==========================  ===========================  ================================
``/can/frames``             ``learig.CanFrame``           raw CAN frame (rx or tx)
``/drive/status``           ``learig.DriveStatus``        drive status of one corner
``/sequence/events``        ``learig.SequenceEvent``      step start/end, fault, note
``/run/measurements``       ``learig.Measurement``        judged measurement
``/run/verdicts``           ``learig.Verdict``            step or run verdict
``/run/result``             ``learig.RunResult``          the run result (at the end)
``/rig/timing``             ``learig.TimingHistogram``    timing histogram snapshot
==========================  ===========================  ================================

Caller-named flat-record channels (``learig.Record/<topic>``) carry plant cycles
(``/plant/cycle``) and decoded CAN signals (``/can/signals/<message>``): a flat
object of named fields, declared at channel creation.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

DIALECT = "https://json-schema.org/draft/2020-12/schema"

#: Schema (MCAP) encoding and message encoding of every channel.
SCHEMA_ENCODING = "jsonschema"
MESSAGE_ENCODING = "json"

TOPIC_CAN = "/can/frames"
TOPIC_DRIVE = "/drive/status"
TOPIC_EVENTS = "/sequence/events"
TOPIC_MEASUREMENTS = "/run/measurements"
TOPIC_VERDICTS = "/run/verdicts"
TOPIC_RESULT = "/run/result"
TOPIC_TIMING = "/rig/timing"
#: Conventional topics of flat-record channels.
TOPIC_PLANT = "/plant/cycle"
TOPIC_SIGNALS_PREFIX = "/can/signals/"

NUM: dict[str, Any] = {"type": ["number", "null"]}
_OUTCOME = {"enum": ["PASS", "MARGINAL", "FAIL", "ERROR", None]}
_VERDICT = {"enum": ["PASS", "MARGINAL", "FAIL", "ERROR", "INCOMPLETE"]}

#: JSON type of a flat-record field type name.
FIELD_TYPES: dict[str, dict[str, Any]] = {
    "number": NUM,
    "integer": {"type": "integer"},
    "boolean": {"type": "boolean"},
    "string": {"type": "string"},
}


def _obj(title: str, props: Mapping[str, Any], required: Sequence[str],
         extra: bool | dict[str, Any] = False, description: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {"$schema": DIALECT, "title": title, "type": "object",
                           "properties": dict(props), "required": list(required),
                           "additionalProperties": extra}
    if description:
        out["description"] = description
    return out


CAN_FRAME = _obj("learig.CanFrame", {
    "t_s": {"type": "number", "description": "log time of the frame, s"},
    "id": {"type": "integer", "minimum": 0, "maximum": 0x1FFFFFFF,
           "description": "arbitration id"},
    "dlc": {"type": "integer", "minimum": 0, "maximum": 64,
            "description": "data length, bytes"},
    "data": {"type": "string", "pattern": "^([0-9a-f]{2})*$",
             "description": "payload, lower-case hex"},
    "is_fd": {"type": "boolean"},
    "is_extended": {"type": "boolean"},
    "direction": {"enum": ["rx", "tx"], "description": "as seen by the plant side of the bus"},
    "bus": {"type": "string", "description": "bus/channel name, e.g. can0, virtual"},
}, ["t_s", "id", "dlc", "data", "is_fd", "is_extended", "direction", "bus"],
    description="One raw CAN frame.")

DRIVE_STATUS = _obj("learig.DriveStatus", {
    "t_s": {"type": "number"},
    "corner": {"type": "string", "description": "FL, FR, RL, RR"},
    "state": {"type": "string", "description": "drive state, e.g. ENABLED, SAFE, FAULT"},
    "fault": {"type": ["string", "null"], "description": "active fault, null if none"},
    "force_N": NUM, "current_A": NUM, "temperature_C": NUM, "dc_link_V": NUM,
    "derate": {**NUM, "description": "force derating factor, 0..1"},
}, ["t_s", "corner", "state"], extra=NUM,
    description="Drive status of one corner; extra numeric fields allowed.")

SEQUENCE_EVENT = _obj("learig.SequenceEvent", {
    "t_s": {"type": "number"},
    "kind": {"type": "string",
             "description": "step_start, step_end, fault_injected, fault_cleared, mode, note"},
    "step": {"type": "string"},
    "message": {"type": "string"},
    "data": {"type": "object"},
}, ["t_s", "kind", "step", "message", "data"], description="A sequence event.")

VALIDATOR = _obj("learig.Validator", {
    "kind": {"enum": ["in_range", "at_most", "at_least", "within_pct_of_reference",
                      "record_only"]},
    **{k: {"type": "number"} for k in ("low", "high", "reference", "pct", "marginal_low",
                                        "marginal_high", "marginal_pct")},
}, ["kind"])
del VALIDATOR["$schema"]

MEASUREMENT = _obj("learig.Measurement", {
    "name": {"type": "string"}, "unit": {"type": "string"}, "step": {"type": "string"},
    "value": NUM, "validator": VALIDATOR, "limits": {"type": "string"},
    "description": {"type": "string"},
    "window_s": {"type": ["array", "null"], "items": {"type": "number"},
                 "minItems": 2, "maxItems": 2},
    "error": {"type": ["string", "null"]},
    "on_fail": {"enum": ["FAIL", "ERROR"]},
    "outcome": _OUTCOME,
}, ["name", "unit", "step", "value", "validator", "limits", "outcome"],
    description="One judged measurement.")

VERDICT = _obj("learig.Verdict", {
    "t_s": {"type": "number"},
    "scope": {"enum": ["step", "run"]},
    "name": {"type": "string"},
    "verdict": _VERDICT,
}, ["t_s", "scope", "name", "verdict"], description="A step outcome or the run verdict.")

_MEAS_NO_DIALECT = {k: v for k, v in MEASUREMENT.items() if k != "$schema"}

RUN_RESULT = _obj("learig.RunResult", {
    "sequence": {"type": "string"}, "run_id": {"type": "string"},
    "started_utc": {"type": "string"}, "duration_s": {"type": "number"},
    "finished": {"type": "boolean"}, "error": {"type": ["string", "null"]},
    "verdict": _VERDICT,
    "steps": {"type": "array", "items": _obj("learig.StepResult", {
        "name": {"type": "string"}, "kind": {"type": "string"},
        "start_s": {"type": "number"}, "end_s": {"type": "number"},
        "error": {"type": ["string", "null"]}, "outcome": _OUTCOME,
        "measurements": {"type": "array", "items": _MEAS_NO_DIALECT},
    }, ["name", "measurements"])},
    "rig_health": {"type": ["object", "null"], "properties": {
        "cycles": {"type": "integer"}, "overruns": {"type": "integer"},
        "overrun_budget": {"type": "integer"}, "dropped_samples": {"type": "integer"},
        "unexpected_can_timeouts": {"type": "integer"},
        "max_wake_latency_us": NUM, "max_compute_us": NUM, "clock": {"type": "string"},
    }},
    "info": {"type": "object"},
}, ["sequence", "finished", "verdict", "steps", "rig_health"],
    description="The run result; re-judged by `learig report`.")
del RUN_RESULT["properties"]["steps"]["items"]["$schema"]

TIMING_HISTOGRAM = _obj("learig.TimingHistogram", {
    "t_s": {"type": "number"},
    "name": {"type": "string",
             "description": "wakeup_latency, compute, compute_on_time (see CycleTiming)"},
    "unit": {"type": "string"},
    "bin_edges": {"type": "array", "items": {"type": "number"}},
    "counts": {"type": "array", "items": {"type": "integer", "minimum": 0}},
    "count": {"type": "integer"}, "min": NUM, "max": NUM, "mean": NUM, "p50": NUM,
    "p99": NUM, "budget": {**NUM, "description": "the deadline or budget, same unit"},
    "overruns": {"type": "integer"},
}, ["t_s", "name", "unit", "bin_edges", "counts"],
    description="Rig timing histogram snapshot; counts has len(bin_edges) - 1 bins.")

#: Schema of each standard topic.
STANDARD_TOPICS: dict[str, dict[str, Any]] = {
    TOPIC_CAN: CAN_FRAME,
    TOPIC_DRIVE: DRIVE_STATUS,
    TOPIC_EVENTS: SEQUENCE_EVENT,
    TOPIC_MEASUREMENTS: MEASUREMENT,
    TOPIC_VERDICTS: VERDICT,
    TOPIC_RESULT: RUN_RESULT,
    TOPIC_TIMING: TIMING_HISTOGRAM,
}


def record_schema(topic: str, fields: Mapping[str, str], description: str = "") -> dict[str, Any]:
    """The schema of a flat-record channel (plant cycles, decoded signals).

    Parameters
    ----------
    topic : str
        Channel topic; the schema title is ``learig.Record<topic>``.
    fields : mapping of str to str
        Field name -> type name, one of :data:`FIELD_TYPES`. Put units in the
        names (``body_accel_mps2``, ``force_N``).
    description : str
        Shown by viewers.

    Returns
    -------
    dict
        A JSON Schema requiring every field and no others.
    """
    bad = {k: v for k, v in fields.items() if v not in FIELD_TYPES}
    if bad:
        raise ValueError(f"{topic}: unknown field types {bad}; use one of {sorted(FIELD_TYPES)}")
    return _obj(f"learig.Record{topic}", {k: FIELD_TYPES[v] for k, v in fields.items()},
                list(fields), description=description)
