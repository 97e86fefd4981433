"""Calibration records: versioned files with provenance, validated on load.

A record is one JSON (or YAML) mapping::

    format: learig-calibration        # fixed
    format_version: 1
    routine: lqr | sensor | force-constant | latency | conformance
    created: 2026-12-12T06:00:00Z     # UTC, ISO 8601
    valid_until: 2027-03-12T06:00:00Z # or null: does not expire
    rig_id: rig0                      # or "*": valid on any rig (a design, not a measurement)
    software_version: 0.1.0
    data_sha256: <64 hex>             # SHA-256 of the data the result was computed from
    data: <what that data was>        # free text
    settings: {...}                   # the routine's settings
    payload: {...}                    # the result, SI units
    content_sha256: <64 hex>          # SHA-256 over everything above (canonical JSON)

The content hash is taken over the canonical JSON (sorted keys, no spaces,
``repr`` floats) of every field except ``content_sha256`` itself, so a record
edited by hand (a gain, an offset, the expiry date) without recomputing it is
refused. Loading checks, in order: the file is readable JSON/YAML, every
field is present with its type, the hash matches, the record has not expired,
and it was made on this rig (``"*"`` matches every rig). Each failure raises
:class:`~learig.errors.CalibrationError` naming the file, the field and the
reason.

The rig's *active set* (:func:`load_active_set`) is a folder or a list of
record files, by default the records shipped in ``learig/data/calibration/``;
:meth:`CalibrationSet.attachments` gives the files' names and bytes for the
evidence file.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from learig import __version__
from learig.errors import CalibrationError

#: Value of the ``format`` field.
FORMAT = "learig-calibration"
#: The record layout this code writes and reads.
FORMAT_VERSION = 1
#: ``rig_id`` of a record valid on every rig (a design rather than a measurement).
ANY_RIG = "*"
#: File suffixes read as records.
RECORD_SUFFIXES = (".json", ".yaml", ".yml")

#: Field -> (accepted types, description) of a record, in file order.
FIELDS: dict[str, tuple[tuple[type, ...], str]] = {
    "format": ((str,), "a string"),
    "format_version": ((int,), "an integer"),
    "routine": ((str,), "a string"),
    "created": ((str,), "an ISO 8601 UTC time"),
    "valid_until": ((str, type(None)), "an ISO 8601 UTC time or null"),
    "rig_id": ((str,), "a string"),
    "software_version": ((str,), "a string"),
    "data_sha256": ((str,), "64 hex digits"),
    "data": ((str,), "a string"),
    "settings": ((dict,), "a mapping"),
    "payload": ((dict,), "a mapping"),
    "content_sha256": ((str,), "64 hex digits"),
}


def _plain(obj: Any) -> Any:
    """NumPy scalars/arrays and tuples as plain JSON types (floats stay floats)."""
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [_plain(v) for v in obj.tolist()]
    if isinstance(obj, np.bool_ | bool):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating | float):
        v = float(obj)
        return v if math.isfinite(v) else None  # JSON has no NaN: unknown is null
    return obj


def canonical_json(obj: Any) -> bytes:
    """Canonical JSON bytes: sorted keys, no whitespace, shortest round-trip floats."""
    return json.dumps(_plain(obj), sort_keys=True, separators=(",", ":"), ensure_ascii=True,
                      allow_nan=False).encode("ascii")


def sha256_hex(data: bytes) -> str:
    """SHA-256 of ``data``, 64 lower-case hex digits."""
    return hashlib.sha256(data).hexdigest()


def arrays_sha256(arrays: Mapping[str, Any]) -> str:
    """SHA-256 over named arrays: for each name in sorted order, the name, its shape and
    its values as little-endian float64 bytes.

    Parameters
    ----------
    arrays : mapping
        Name -> array_like of numbers (the measured data a routine fitted).
    """
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(np.asarray(arrays[name], dtype="<f8"))
        h.update(name.encode() + b"\0" + repr(a.shape).encode() + b"\0")
        h.update(a.tobytes())
    return h.hexdigest()


def content_hash(mapping: Mapping[str, Any]) -> str:
    """The ``content_sha256`` of a record mapping (every field but itself)."""
    return sha256_hex(canonical_json({k: v for k, v in mapping.items()
                                      if k != "content_sha256"}))


def utc_now() -> _dt.datetime:
    """Now, UTC, to the second."""
    return _dt.datetime.now(_dt.UTC).replace(microsecond=0)


def format_time(t: _dt.datetime) -> str:
    """ISO 8601 UTC with a ``Z``."""
    return t.astimezone(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def parse_time(text: str) -> _dt.datetime:
    """Parse an ISO 8601 time (``Z`` or an offset; naive is taken as UTC)."""
    t = _dt.datetime.fromisoformat(text.replace("Z", "+00:00"))
    return t if t.tzinfo else t.replace(tzinfo=_dt.UTC)


@dataclass(frozen=True)
class CalibrationRecord:
    """One calibration record (see the module docstring for the fields).

    Attributes
    ----------
    routine : str
        Routine that made it.
    payload : dict
        The result, SI units.
    settings : dict
        The routine's settings.
    rig_id : str
        Rig it was made on (``"*"``: any).
    created, valid_until : str, str or None
        ISO 8601 UTC times.
    software_version : str
        learig version that made it.
    data_sha256 : str
        SHA-256 of the input data.
    data : str
        What the input data was.
    content_sha256 : str
        Hash over all of the above.
    source : str
        The file it was read from (``"<memory>"`` when made here); not stored.
    """

    routine: str
    payload: dict[str, Any]
    settings: dict[str, Any]
    rig_id: str
    created: str
    valid_until: str | None
    software_version: str
    data_sha256: str
    data: str
    content_sha256: str = ""
    format_version: int = FORMAT_VERSION
    source: str = field(default="<memory>", compare=False)

    def to_mapping(self) -> dict[str, Any]:
        """The record as written, with its content hash (recomputed)."""
        m: dict[str, Any] = {
            "format": FORMAT,
            "format_version": self.format_version,
            "routine": self.routine,
            "created": self.created,
            "valid_until": self.valid_until,
            "rig_id": self.rig_id,
            "software_version": self.software_version,
            "data_sha256": self.data_sha256,
            "data": self.data,
            "settings": _plain(self.settings),
            "payload": _plain(self.payload),
        }
        m["content_sha256"] = content_hash(m)
        return m

    def expired(self, now: _dt.datetime | None = None) -> bool:
        """Whether ``valid_until`` is past (``now`` default: the current UTC time)."""
        if self.valid_until is None:
            return False
        return parse_time(self.valid_until) < (now or utc_now())

    def summary(self) -> str:
        """One line: routine, rig, date, expiry, source."""
        until = self.valid_until or "no expiry"
        return (f"{self.routine} (rig {self.rig_id}, made {self.created}, valid until "
                f"{until}, learig {self.software_version}): {self.source}")


def make_record(routine: str, payload: Mapping[str, Any], *, settings: Mapping[str, Any],
                data_sha256: str, data: str, rig_id: str = ANY_RIG,
                valid_days: float | None = None,
                now: _dt.datetime | None = None) -> CalibrationRecord:
    """A new record with its provenance filled in.

    Parameters
    ----------
    routine : str
        Routine name.
    payload, settings : mapping
        Result and settings (NumPy values are converted).
    data_sha256 : str
        Hash of the data the result came from (:func:`arrays_sha256`, :func:`sha256_hex`).
    data : str
        What that data was.
    rig_id : str
        The rig (``"*"`` for a design valid on any rig).
    valid_days : float, optional
        Days until it expires; ``None``: never.
    now : datetime, optional
        Creation time (default now, UTC).
    """
    t = now or utc_now()
    until = None if valid_days is None else format_time(t + _dt.timedelta(days=valid_days))
    rec = CalibrationRecord(routine=routine, payload=_plain(payload), settings=_plain(settings),
                            rig_id=rig_id, created=format_time(t), valid_until=until,
                            software_version=__version__, data_sha256=data_sha256, data=data)
    return parse_record(rec.to_mapping(), "<memory>", check_expiry=False)


def write_record(record: CalibrationRecord, path: str | Path) -> Path:
    """Write ``record`` as JSON (``.json``) or YAML (``.yaml``/``.yml``); return the path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    m = record.to_mapping()
    if p.suffix.lower() in (".yaml", ".yml"):
        text = yaml.safe_dump(m, sort_keys=False)
    else:
        text = json.dumps(m, indent=2, allow_nan=False) + "\n"
    p.write_text(text, encoding="utf-8")
    return p


def _err(source: str, fld: str, reason: str) -> CalibrationError:
    return CalibrationError(source, fld, reason)


def parse_record(data: Any, source: str = "<memory>", *, rig_id: str | None = None,
                 routine: str | None = None, now: _dt.datetime | None = None,
                 check_expiry: bool = True) -> CalibrationRecord:
    """Validate a record mapping.

    Parameters
    ----------
    data : any
        The parsed file.
    source : str
        The file, for messages.
    rig_id : str, optional
        The rig loading it: a record of another rig is refused (``None``: not checked).
    routine : str, optional
        The routine expected.
    now : datetime, optional
        Time against which expiry is judged (default now).
    check_expiry : bool
        Refuse an expired record.

    Raises
    ------
    CalibrationError
        Naming the file, the field and the reason.
    """
    if not isinstance(data, Mapping):
        raise _err(source, "", f"expected a mapping (a calibration record), got "
                   f"{type(data).__name__}")
    for name, (types, what) in FIELDS.items():
        if name not in data:
            raise _err(source, name, "missing")
        v = data[name]
        if not isinstance(v, types) or (isinstance(v, bool) and bool not in types):
            raise _err(source, name, f"expected {what}, got {type(v).__name__} {v!r:.60}")
    unknown = sorted(set(data) - set(FIELDS))
    if unknown:
        raise _err(source, unknown[0], f"unknown field; known: {', '.join(FIELDS)}")
    if data["format"] != FORMAT:
        raise _err(source, "format", f"{data['format']!r}: expected {FORMAT!r}")
    if data["format_version"] != FORMAT_VERSION:
        raise _err(source, "format_version", f"{data['format_version']}: this learig reads "
                   f"version {FORMAT_VERSION}")
    for name in ("data_sha256", "content_sha256"):
        v = data[name]
        if len(v) != 64 or any(ch not in "0123456789abcdef" for ch in v):
            raise _err(source, name, f"{v!r:.70}: expected 64 lower-case hex digits")
    for name in ("created", "valid_until"):
        if data[name] is not None:
            try:
                parse_time(data[name])
            except ValueError as err:
                raise _err(source, name, f"{data[name]!r}: not an ISO 8601 time") from err
    want = content_hash(data)
    if data["content_sha256"] != want:
        raise _err(source, "content_sha256",
                   f"does not match the record's content (expected {want[:12]}..., file has "
                   f"{data['content_sha256'][:12]}...): the record was edited by hand; "
                   "rerun the routine")
    rec = CalibrationRecord(
        routine=data["routine"], payload=dict(data["payload"]), settings=dict(data["settings"]),
        rig_id=data["rig_id"], created=data["created"], valid_until=data["valid_until"],
        software_version=data["software_version"], data_sha256=data["data_sha256"],
        data=data["data"], content_sha256=data["content_sha256"],
        format_version=data["format_version"], source=source)
    if routine is not None and rec.routine != routine:
        raise _err(source, "routine", f"{rec.routine!r}: expected a {routine!r} record")
    if check_expiry and rec.expired(now):
        raise _err(source, "valid_until", f"expired on {rec.valid_until}; rerun "
                   f"'learig calibrate {rec.routine}'")
    if rig_id is not None and rec.rig_id not in (ANY_RIG, rig_id):
        raise _err(source, "rig_id", f"made on rig {rec.rig_id!r}, not on this rig "
                   f"{rig_id!r}")
    return rec


def read_record_data(path: str | Path) -> tuple[Any, bytes]:
    """The parsed mapping and the raw bytes of a record file.

    Raises
    ------
    CalibrationError
        For an unreadable file or bad JSON/YAML.
    """
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as err:
        raise _err(str(p), "", f"cannot read: {err.strerror}") from err
    try:
        text = raw.decode("utf-8")
        data = json.loads(text) if p.suffix.lower() == ".json" else yaml.safe_load(text)
    except (UnicodeDecodeError, ValueError, yaml.YAMLError) as err:
        raise _err(str(p), "", f"not valid JSON/YAML: {err}") from err
    return data, raw


def load_record(path: str | Path, *, rig_id: str | None = None, routine: str | None = None,
                now: _dt.datetime | None = None) -> CalibrationRecord:
    """Read and validate one record file (see :func:`parse_record`).

    Raises
    ------
    CalibrationError
        Naming the file, the field and the reason.
    """
    data, _ = read_record_data(path)
    return parse_record(data, str(path), rig_id=rig_id, routine=routine, now=now)


def is_record(data: Any) -> bool:
    """Whether a parsed file claims to be a calibration record (has ``format``)."""
    return isinstance(data, Mapping) and data.get("format") == FORMAT


def shipped_dir() -> Path:
    """The folder of the records shipped with learig (``learig/data/calibration``)."""
    return Path(str(resources.files("learig.data").joinpath("calibration")))


def shipped_record(name: str) -> Path:
    """Path of one shipped record file, e.g. ``ride_gains.json``."""
    return shipped_dir() / name


@dataclass
class CalibrationSet:
    """The active calibration records of a rig, by routine.

    Attributes
    ----------
    records : dict
        Routine -> record (one per routine; a later file replaces an earlier one).
    files : dict
        Routine -> ``(file name, file bytes)`` exactly as loaded.
    """

    records: dict[str, CalibrationRecord] = field(default_factory=dict)
    files: dict[str, tuple[str, bytes]] = field(default_factory=dict)

    def get(self, routine: str) -> CalibrationRecord | None:
        """The record of ``routine``, or ``None``."""
        return self.records.get(routine)

    def attachments(self) -> list[tuple[str, bytes]]:
        """``(name, bytes)`` of every record file, for the evidence's attachments.

        Names are ``calibration/<file name>``; the bytes are the file as read, so the
        content hash inside can be checked again offline.
        """
        return [(f"calibration/{name}", data) for name, data in self.files.values()]

    def summary(self) -> list[str]:
        """One line per record."""
        return [r.summary() for r in self.records.values()]


def _record_files(source: str | Path | Iterable[str | Path] | None) -> list[Path]:
    if source is None:
        source = shipped_dir()
    if isinstance(source, str | Path):
        p = Path(source)
        if p.is_dir():
            return sorted(f for f in p.iterdir() if f.suffix.lower() in RECORD_SUFFIXES)
        return [p]
    return [Path(s) for s in source]


def load_active_set(source: str | Path | Iterable[str | Path] | None = None, *,
                    rig_id: str | None = None,
                    now: _dt.datetime | None = None) -> CalibrationSet:
    """Load the rig's active calibration records.

    Parameters
    ----------
    source : path, list of paths, optional
        A folder (every ``.json``/``.yaml`` record in it), one file, or a list of files;
        default the records shipped in ``learig/data/calibration``.
    rig_id : str, optional
        This rig: records of another rig are refused (``None``: not checked).
    now : datetime, optional
        Time for the expiry check (default now).

    Raises
    ------
    CalibrationError
        For the first bad record (file, field, reason), or two records of one
        routine in the set.
    """
    out = CalibrationSet()
    for f in _record_files(source):
        data, raw = read_record_data(f)
        rec = parse_record(data, str(f), rig_id=rig_id, now=now)
        if rec.routine in out.records:
            raise _err(str(f), "routine", f"a second {rec.routine!r} record in the set "
                       f"(first: {out.records[rec.routine].source})")
        out.records[rec.routine] = rec
        out.files[rec.routine] = (f.name, raw)
    return out


def calibration_attachments(source: str | Path | Iterable[str | Path] | None = None, *,
                            rig_id: str | None = None) -> list[tuple[str, bytes]]:
    """``(name, bytes)`` of the rig's active records for the evidence file's attachments.

    The same validation as :func:`load_active_set` (a bad record raises
    :class:`~learig.errors.CalibrationError` before a run starts).
    """
    return load_active_set(source, rig_id=rig_id).attachments()
