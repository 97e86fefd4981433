"""Telemetry records from an evidence file, for offline Rerun views.

Maps the evidence channels (see :mod:`learig.logs.schemas`) onto the
telemetry streams, as ``(t, stream, sample)`` records that
:func:`learig.telemetry.rerun_view.log_records` takes:

=====================  ====================  =====================================
evidence topic         stream                mapping
=====================  ====================  =====================================
``/plant/cycle``       ``plant/state``       the flat record as it is
``/drive/status``      ``drive/status``      per corner: force, current, temp, flags
``/rig/timing``        ``rig/health``        ``<name>_p99_us``, ``<name>_max_us``
``/sequence/events``   ``sequence/events``   ``kind step: message``
``/run/verdicts``      ``sequence/events``   ``verdict <name>: <verdict>``
=====================  ====================  =====================================
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

_TIMING_NAMES = {"wakeup_latency": "wake", "wake_latency": "wake", "wakeup": "wake"}


def _t(obj: Mapping[str, Any], log_time_ns: int) -> float:
    for key in ("t", "t_s"):
        if isinstance(obj.get(key), int | float):
            return float(obj[key])
    return log_time_ns * 1e-9


def _drive(obj: Mapping[str, Any]) -> dict[str, Any]:
    c = str(obj.get("corner", "")).upper()
    out: dict[str, Any] = {}
    for src, dst in (("force_N", "force"), ("current_A", "current"),
                     ("temperature_C", "temp")):
        if isinstance(obj.get(src), int | float):
            out[f"{dst}_{c}"] = obj[src]
    derate = obj.get("derate")
    if isinstance(derate, int | float):
        out[f"derate_{c}"] = int(derate < 1.0)  # a factor below 1 is derating
    out[f"fault_{c}"] = int(bool(obj.get("fault")) or obj.get("state") == "FAULT")
    return out


def _timing(obj: Mapping[str, Any]) -> dict[str, Any]:
    name = str(obj.get("name", "timing"))
    name = _TIMING_NAMES.get(name, name)
    out: dict[str, Any] = {}
    for stat in ("p99", "max", "mean"):
        if isinstance(obj.get(stat), int | float):
            out[f"{name}_{stat}_us"] = obj[stat]
    if isinstance(obj.get("overruns"), int):
        out["overruns"] = obj["overruns"]
    return out


def records_from_evidence(path: str | Path) -> Iterator[tuple[float, str, dict[str, Any]]]:
    """``(t, stream, sample)`` records of an evidence file (see the module table).

    Parameters
    ----------
    path : str or Path
        MCAP evidence file (a truncated one is read up to its last complete chunk).

    Raises
    ------
    EvidenceError
        If the file is not readable evidence.
    """
    from learig.logs.reader import EvidenceReader  # only the offline view needs it

    ev = EvidenceReader(path)
    for topic, t_ns, obj in ev.iter_messages():
        if not isinstance(obj, dict):
            continue
        t = _t(obj, t_ns)
        if topic == "/plant/cycle":
            yield t, "plant/state", {k: v for k, v in obj.items() if k not in ("t", "t_s")}
        elif topic == "/drive/status":
            yield t, "drive/status", _drive(obj)
        elif topic == "/rig/timing":
            yield t, "rig/health", _timing(obj)
        elif topic == "/sequence/events":
            kind = str(obj.get("kind", "event"))
            level = "error" if "fault" in kind else "info"
            yield t, "sequence/events", {
                "text": f"{kind} {obj.get('step', '')}: {obj.get('message', '')}",
                "level": level}
        elif topic == "/run/verdicts":
            verdict = str(obj.get("verdict", "?"))
            yield t, "sequence/events", {
                "text": f"verdict {obj.get('scope', '')} {obj.get('name', '')}: {verdict}",
                "level": "info" if verdict == "PASS" else "error"}
