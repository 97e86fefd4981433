"""Telemetry payloads: one JSON object per sample, ``{"t": <s>, <field>: <value>, ...}``.

Encoding is on the publisher's per-sample path, so the common case (all values
are floats or ints) goes through a cached ``%``-template per field layout:
floats with 9 significant digits, ints exact. That is several times cheaper
than ``json.dumps`` (whose shortest-repr float formatting dominates) and
still valid JSON; non-finite floats become ``null``. Other layouts (strings,
bools, other numpy scalars) take the ``json`` path.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import zenoh

from learig.errors import TelemetryError
from learig.telemetry.keys import TIME_FIELD

#: Sample value types that the template path formats.
_FLOAT_TYPES = frozenset({float, np.float64, np.float32})
_INT_TYPES = frozenset({int, np.int64, np.int32, np.uint32, np.uint64})
_MAX_LAYOUTS = 64  # cache bound: a caller with ever-changing layouts stays correct


def encoding(schema: str) -> zenoh.Encoding:
    """``application/json`` with the schema id as its suffix."""
    return zenoh.Encoding.APPLICATION_JSON.with_schema(schema)


def _plain(value: Any) -> Any:
    """A JSON-safe version of one value (numpy scalars, bools, non-finite floats)."""
    if isinstance(value, bool | str) or value is None:
        return value
    if hasattr(value, "item"):  # numpy scalar
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, int | float | bool | str):
        return value
    raise TelemetryError(f"telemetry value {value!r} of type {type(value).__name__} "
                         "is not a number or a string")


class SampleEncoder:
    """Encodes samples to JSON bytes, with a template cache per field layout."""

    def __init__(self) -> None:
        self._templates: dict[tuple[Any, ...], str | None] = {}

    def _template(self, layout: tuple[Any, ...], sample: Mapping[str, Any]) -> str | None:
        slots = []
        for key, value in sample.items():
            if type(value) in _FLOAT_TYPES:
                slots.append(f"{json.dumps(key)}:%.9g")
            elif type(value) in _INT_TYPES:
                slots.append(f"{json.dumps(key)}:%d")
            else:
                return None  # json path for this layout
        body = ",".join(slots)
        return f'{{"{TIME_FIELD}":%r' + ("," + body if body else "") + "}"

    def encode(self, sample: Mapping[str, Any], t: float) -> bytes:
        """JSON bytes of ``sample`` with the source time ``t`` (seconds).

        Raises
        ------
        TelemetryError
            If a value is neither a number nor a string.
        """
        layout = (*sample, *map(type, sample.values()))
        try:
            tpl = self._templates[layout]
        except KeyError:
            if len(self._templates) >= _MAX_LAYOUTS:
                self._templates.clear()
            tpl = self._templates[layout] = self._template(layout, sample)
        if tpl is not None:
            text = tpl % (float(t), *sample.values())
            if "nan" in text or "inf" in text:  # rare; a key like "info" only costs time
                text = _fix_non_finite(text)  # %g writes nan / inf, which are not JSON
            return text.encode()
        body = {TIME_FIELD: float(t), **{k: _plain(v) for k, v in sample.items()}}
        try:
            return json.dumps(body, separators=(",", ":"), allow_nan=False).encode()
        except ValueError as err:  # non-finite t
            raise TelemetryError(f"telemetry sample not encodable: {err}") from err


def _fix_non_finite(text: str) -> str:
    """Replace ``nan``/``inf`` values written by ``%g`` with ``null``."""
    for bad in (":-nan", ":nan", ":-inf", ":inf"):
        text = text.replace(bad + ",", ":null,").replace(bad + "}", ":null}")
    return text


def decode(payload: bytes | bytearray | memoryview | str) -> dict[str, Any]:
    """The sample dict of a telemetry payload (``"t"`` included).

    Raises
    ------
    TelemetryError
        If the payload is not a JSON object.
    """
    try:
        out = json.loads(payload)
    except (ValueError, UnicodeDecodeError) as err:
        raise TelemetryError(f"telemetry payload is not JSON: {err}") from err
    if not isinstance(out, dict):
        raise TelemetryError("telemetry payload is not a JSON object")
    return out
