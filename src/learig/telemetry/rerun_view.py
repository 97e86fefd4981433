"""Rerun views of telemetry: live from Zenoh, or offline from recorded samples.

Both paths log the same entities, so one blueprint fits both:

==============================  ==========================================
entity                          what
==============================  ==========================================
``/corners/<c>/travel``         strut travel x2, m
``/corners/<c>/body_accel``     body acceleration above the corner, m/s²
``/corners/<c>/force/demand``   force demand, N
``/corners/<c>/force/plant``    force applied in the plant, N
``/corners/<c>/force/drive``    actual force reported by the drive, N
``/corners/<c>/drive/current``  phase current, A
``/corners/<c>/drive/temp``     winding temperature, °C
``/body/<quantity>``            body accel, heave, roll, pitch, lateral accel, speed
``/plant/<field>``              other plant record fields (x1, wake-up, compute...)
``/health/<field>``             rig timing health (wake-up, compute, overruns)
``/sequence/progress``          step fraction 0..1
``/sequence/events``            sequence events (text log)
``/pose/body``, ``/pose/wheels``  a simple 3D body and wheels (display only)
==============================  ==========================================

The timeline ``sim_time`` is the sample time ``t`` in seconds. Offline,
:func:`log_records` sends each scalar series as one column batch (fast enough
for a 1 kHz evidence file); live, :class:`RerunLogger` logs sample by sample.
"""

from __future__ import annotations

import math
import threading
from collections import defaultdict
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from learig.telemetry import keys

#: Rerun application id of every learig recording.
APP_ID = "learig"
#: Timeline of the sample time ``t``, seconds.
TIMELINE = "sim_time"

# Display geometry of the 3D pose (not the vehicle parameters: a sketch).
_BODY_HALF = (2.4, 0.9, 0.25)
_BODY_Z = 0.65
_WHEEL_HALF = (0.33, 0.12, 0.33)
_WHEEL_XY = {"FL": (1.45, 0.78), "FR": (1.45, -0.78), "RL": (-1.45, 0.78),
             "RR": (-1.45, -0.78)}
_POSE_MIN_DT = 0.02  # s: offline pose at most 50 Hz, the eye sees no more

_BODY_FIELDS = ("body_accel", "heave", "roll", "pitch", "lat_accel", "speed")


def _scalar_entities(stream: str, sample: Mapping[str, Any]) -> list[tuple[str, float]]:
    """(entity path, value) pairs for the numeric fields of one sample."""
    out: list[tuple[str, float]] = []
    for field, value in sample.items():
        if field == keys.TIME_FIELD or isinstance(value, str) or value is None:
            continue
        path = entity_of(stream, field)
        if path is not None:
            out.append((path, float(value)))
    return out


def entity_of(stream: str, field: str) -> str | None:
    """Entity path of a numeric field, or None if it is not plotted.

    Parameters
    ----------
    stream : str
        Stream name, e.g. ``plant/state``.
    field : str
        Field name, e.g. ``force_fl``.
    """
    quantity, _, corner = field.rpartition("_")
    per_corner = corner in keys.CORNERS
    if stream == "plant/state":
        if per_corner and quantity == "x2":
            return f"/corners/{corner}/travel"
        if per_corner and quantity == "body_accel":
            return f"/corners/{corner}/body_accel"
        if per_corner and quantity in ("force", "demand"):
            return f"/corners/{corner}/force/{'plant' if quantity == 'force' else 'demand'}"
        if field in _BODY_FIELDS:
            return f"/body/{field}"
        return f"/plant/{field}"  # extra record fields (wake-up, compute, x1...) kept
    if stream == "drive/status" and per_corner:
        if quantity == "force":
            return f"/corners/{corner}/force/drive"
        return f"/corners/{corner}/drive/{quantity}"
    if stream == "rig/health":
        return f"/health/{field}"
    if stream == "sequence/progress" and field == "fraction":
        return "/sequence/progress"
    return None


def blueprint() -> rrb.Blueprint:
    """The learig layout: per-corner series, body motion and 3D pose, rig health."""
    corners = rrb.Grid(*[
        rrb.Vertical(
            rrb.TimeSeriesView(origin=f"/corners/{c}/force", name=f"{c} force N"),
            rrb.TimeSeriesView(origin=f"/corners/{c}/travel", name=f"{c} travel m"),
            name=c)
        for c in keys.CORNERS], grid_columns=2)
    body = rrb.Vertical(
        rrb.Spatial3DView(origin="/pose", name="pose"),
        rrb.TimeSeriesView(origin="/body", name="body motion"),
    )
    side = rrb.Vertical(
        rrb.TimeSeriesView(origin="/health", name="rig health"),
        rrb.TimeSeriesView(origin="/sequence/progress", name="sequence"),
        rrb.TextLogView(origin="/sequence/events", name="events"),
    )
    return rrb.Blueprint(rrb.Horizontal(corners, body, side, column_shares=[3, 2, 2]),
                         collapse_panels=True)


def open_recording(rig_id: str = keys.DEFAULT_RIG, *, save: str | Path | None = None,
                   spawn: bool = False, recording_id: str | None = None) -> rr.RecordingStream:
    """A recording stream with the learig blueprint, to a file or a spawned viewer.

    Parameters
    ----------
    rig_id : str
        Recorded as the recording's name.
    save : str or Path, optional
        Write an ``.rrd`` file.
    spawn : bool
        Spawn a local Rerun viewer (it serves on its own port; the SDK
        connects to it on 127.0.0.1).
    recording_id : str, optional
        Rerun recording id (default: a new one).
    """
    rec = rr.RecordingStream(APP_ID, recording_id=recording_id)
    rec.send_recording_name(f"learig {keys.check_rig_id(rig_id)}")
    if save is not None:
        rec.save(save, default_blueprint=blueprint())
    elif spawn:
        rec.spawn(default_blueprint=blueprint())
    _log_static(rec)
    return rec


def _log_static(rec: rr.RecordingStream) -> None:
    rec.log("/pose/body", rr.Boxes3D(half_sizes=[_BODY_HALF], colors=[(90, 140, 200)]),
            static=True)
    rec.log("/pose/ground", rr.Boxes3D(centers=[(0, 0, -0.005)], half_sizes=[(4.0, 2.0, 0.005)],
                                       colors=[(80, 80, 80)]), static=True)


def pose(sample: Mapping[str, Any]) -> tuple[rr.Transform3D, rr.Boxes3D]:
    """Body transform and wheel boxes of one ``plant/state`` sample (display sketch).

    The body is raised by ``heave`` and turned by ``roll`` and ``pitch``
    (degrees); each wheel centre sits under its body corner, lower by the
    strut travel. Missing fields count as zero.
    """
    def num(key: str) -> float:
        value = sample.get(key)
        return float(value) if isinstance(value, int | float) else 0.0

    heave, roll, pitch = num("heave"), math.radians(num("roll")), math.radians(num("pitch"))
    rot = _rotation(roll, pitch)
    body = rr.Transform3D(translation=(0.0, 0.0, _BODY_Z + heave), mat3x3=rot)
    centers = []
    for c in keys.CORNERS:
        x, y = _WHEEL_XY[c]
        corner_z = _BODY_Z + heave + float((rot @ np.array([x, y, -_BODY_HALF[2]]))[2])
        centers.append((x, y, corner_z - (_BODY_Z - _BODY_HALF[2] - _WHEEL_HALF[2])
                        - num(f"x2_{c}")))
    wheels = rr.Boxes3D(centers=centers, half_sizes=[_WHEEL_HALF] * 4, colors=[(40, 40, 40)])
    return body, wheels


def _rotation(roll: float, pitch: float) -> np.ndarray:
    """Rotation matrix, roll about x then pitch about y (radians)."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    return ry @ rx


class RerunLogger:
    """Logs telemetry samples one at a time (the live path).

    Parameters
    ----------
    rec : rerun.RecordingStream
        Where to log (see :func:`open_recording`).
    """

    def __init__(self, rec: rr.RecordingStream) -> None:
        self.rec = rec
        self.samples = 0
        self._lock = threading.Lock()  # Zenoh callbacks may run on several threads

    def log(self, stream: str, sample: Mapping[str, Any], t: float | None = None) -> None:
        """Log one sample of ``stream`` at time ``t`` (default: its ``t`` field)."""
        t = float(sample.get(keys.TIME_FIELD, 0.0) if t is None else t)
        with self._lock:
            self._log(stream, sample, t)

    def _log(self, stream: str, sample: Mapping[str, Any], t: float) -> None:
        self.rec.set_time(TIMELINE, duration=t)
        for path, value in _scalar_entities(stream, sample):
            self.rec.log(path, rr.Scalars(value))
        if stream == "plant/state":
            body, wheels = pose(sample)
            self.rec.log("/pose/body", body)
            self.rec.log("/pose/wheels", wheels)
        elif stream == "sequence/events":
            self.rec.log("/sequence/events", _text_log(sample))
        elif stream == "sequence/progress":
            self.rec.log("/sequence/events", rr.TextLog(
                f"step {sample.get('step', '?')} ({sample.get('index', '?')}/"
                f"{sample.get('count', '?')})", level=rr.TextLogLevel.DEBUG))
        self.samples += 1


def _text_log(sample: Mapping[str, Any]) -> rr.TextLog:
    level = str(sample.get("level", "info")).upper()
    level = {"WARN": "WARN", "ERROR": "ERROR", "FAIL": "ERROR", "DEBUG": "DEBUG"}.get(level,
                                                                                    "INFO")
    return rr.TextLog(str(sample.get("text", "")), level=level)


def log_records(rec: rr.RecordingStream,
                records: Iterable[tuple[float, str, Mapping[str, Any]]]) -> int:
    """Log a sequence of ``(t, stream, sample)`` records (the offline path).

    Scalar series go out as column batches; the 3D pose is thinned to 50 Hz;
    events and step changes are logged as text. Records need not be sorted.

    Parameters
    ----------
    rec : rerun.RecordingStream
        Where to log (see :func:`open_recording`).
    records : iterable of (float, str, mapping)
        Sample time in seconds, stream name and sample, e.g. from an evidence file.

    Returns
    -------
    int
        Number of records logged.
    """
    series: dict[str, tuple[list[float], list[float]]] = defaultdict(lambda: ([], []))
    texts: list[tuple[float, rr.TextLog]] = []
    last_pose = -math.inf
    poses: list[tuple[float, Mapping[str, Any]]] = []
    n = 0
    for t, stream, sample in records:
        t = float(t)
        n += 1
        for path, value in _scalar_entities(stream, sample):
            times, values = series[path]
            times.append(t)
            values.append(value)
        if stream == "plant/state" and t - last_pose >= _POSE_MIN_DT:
            poses.append((t, sample))
            last_pose = t
        elif stream == "sequence/events":
            texts.append((t, _text_log(sample)))
        elif stream == "sequence/progress":
            texts.append((t, rr.TextLog(f"step {sample.get('step', '?')}",
                                        level=rr.TextLogLevel.DEBUG)))
    for path, (times, values) in series.items():
        rec.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, duration=np.asarray(times))],
                         columns=rr.Scalars.columns(scalars=np.asarray(values)))
    for t, sample in poses:
        rec.set_time(TIMELINE, duration=t)
        body, wheels = pose(sample)
        rec.log("/pose/body", body)
        rec.log("/pose/wheels", wheels)
    for t, text in texts:
        rec.set_time(TIMELINE, duration=t)
        rec.log("/sequence/events", text)
    return n


def close_recording(rec: rr.RecordingStream) -> None:
    """Flush and disconnect ``rec`` (an ``.rrd`` file gets its footer and index)."""
    rec.flush()
    rec.disconnect()
