"""Telemetry payloads: one JSON object per sample, ``{"t": <s>, <field>: <value>, ...}``.

Encoding is on the publisher's per-sample path, so it uses orjson (a project
dependency, about 1 µs for a plant-state sample; ``json`` is the fallback):
floats in shortest round-trip form, numpy scalars as numbers, NaN and
infinities as ``null`` (JSON has neither).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from typing import Any

import zenoh

from learig.errors import TelemetryError
from learig.telemetry.keys import TIME_FIELD

try:
    import orjson
except ImportError:  # pragma: no cover - orjson is a dependency
    orjson = None


def encoding(schema: str) -> zenoh.Encoding:
    """``application/json`` with the schema id as its suffix."""
    return zenoh.Encoding.APPLICATION_JSON.with_schema(schema)


def _plain(value: Any) -> Any:
    """A JSON-safe version of one value (numpy scalars, non-finite floats)."""
    if hasattr(value, "item"):  # numpy scalar
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if value is None or isinstance(value, int | float | bool | str):
        return value
    raise TypeError(f"{value!r} of type {type(value).__name__} is not a number or a string")


class SampleEncoder:
    """Encodes samples to JSON bytes (a class so a faster encoder can replace it)."""

    _OPTIONS = 0 if orjson is None else orjson.OPT_SERIALIZE_NUMPY

    def encode(self, sample: Mapping[str, Any], t: float) -> bytes:
        """JSON bytes of ``sample`` with the source time ``t`` (seconds) first.

        Raises
        ------
        TelemetryError
            If a value is neither a number nor a string.
        """
        body = {TIME_FIELD: t, **sample}
        try:
            if orjson is not None:
                return orjson.dumps(body, option=self._OPTIONS)
            return json.dumps({k: _plain(v) for k, v in body.items()},
                              separators=(",", ":"), allow_nan=False).encode()
        except TypeError as err:  # orjson.JSONEncodeError is a TypeError
            raise TelemetryError(f"telemetry sample not encodable: {err}") from err


def decode(payload: bytes | bytearray | memoryview | str) -> dict[str, Any]:
    """The sample dict of a telemetry payload (``"t"`` included).

    Raises
    ------
    TelemetryError
        If the payload is not a JSON object.
    """
    try:
        out = orjson.loads(payload) if orjson is not None else json.loads(payload)
    except (ValueError, UnicodeDecodeError) as err:
        raise TelemetryError(f"telemetry payload is not JSON: {err}") from err
    if not isinstance(out, dict):
        raise TelemetryError("telemetry payload is not a JSON object")
    return out
