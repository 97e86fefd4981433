"""Telemetry payloads and the key space."""

from __future__ import annotations

import numpy as np
import pytest

from learig.errors import TelemetryError
from learig.telemetry import keys
from learig.telemetry.codec import SampleEncoder, decode, encoding


def test_round_trip_with_numpy_and_non_finite_values():
    enc = SampleEncoder()
    sample = {"x2_FL": 0.0123, "force_FL": np.float64(-512.5), "cycles": np.int64(7),
              "bad": float("nan"), "inf": float("inf"), "step": "ramp", "flag": True}
    out = decode(enc.encode(sample, 1.25))
    assert out == {"t": 1.25, "x2_FL": 0.0123, "force_FL": -512.5, "cycles": 7, "bad": None,
                   "inf": None, "step": "ramp", "flag": True}


def test_unencodable_value_is_a_telemetry_error():
    with pytest.raises(TelemetryError, match="not encodable"):
        SampleEncoder().encode({"a": object()}, 0.0)


def test_decode_rejects_non_objects():
    with pytest.raises(TelemetryError):
        decode(b"[1, 2]")
    with pytest.raises(TelemetryError):
        decode(b"{not json")


def test_encoding_carries_the_schema():
    assert str(encoding("learig.plant_state.v1")) == "application/json;learig.plant_state.v1"


def test_key_space():
    assert keys.stream_key("rig7", "plant/state") == "learig/rig7/plant/state"
    assert keys.alive_key("rig7", "drive") == "learig/rig7/alive/drive"
    assert keys.config_key("rig7") == "learig/rig7/config"
    assert keys.health_key("rig7") == "learig/rig7/health"
    assert keys.split_key("learig/rig7/drive/status") == ("rig7", "drive/status")
    assert set(keys.STREAMS) == {"plant/state", "drive/status", "rig/health",
                                 "sequence/progress", "sequence/events"}
    assert keys.STREAMS["plant/state"].rate_hz == 100.0
    assert "x2_FL" in keys.STREAMS["plant/state"].fields


@pytest.mark.parametrize("bad", ["", "a/b", "rig*", "**", "r" * 65, "rig 1"])
def test_rig_id_must_be_one_plain_segment(bad):
    with pytest.raises(TelemetryError, match="rig id"):
        keys.check_rig_id(bad)


def test_unknown_stream_lists_the_known_ones():
    with pytest.raises(TelemetryError, match="plant/state"):
        keys.stream("plant/stat")
