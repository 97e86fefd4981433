"""The compiled codec against cantools, byte for byte, for every message of the DBC."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from learig.drivers.codec import MessageCodec
from learig.drivers.database import load_database
from learig.errors import DbcError

RDB = load_database()
MESSAGES = sorted(RDB.messages)


def _raw_range(sig):
    """Raw integers whose physical value lies inside the DBC's [minimum, maximum]."""
    lo = round((sig.minimum - sig.offset) / sig.scale)
    hi = round((sig.maximum - sig.offset) / sig.scale)
    n = sig.length
    rmin, rmax = (-(1 << (n - 1)), (1 << (n - 1)) - 1) if sig.is_signed else (0, (1 << n) - 1)
    return max(lo, rmin), min(hi, rmax)


@st.composite
def physical_values(draw, message):
    """A value per signal: exact raw multiples or arbitrary floats within the range."""
    out = {}
    for s in message.signals:
        lo, hi = _raw_range(s)
        if draw(st.booleans()):
            out[s.name] = draw(st.integers(lo, hi)) * s.scale + s.offset
        else:
            out[s.name] = draw(st.floats(lo * s.scale + s.offset, hi * s.scale + s.offset,
                                         allow_nan=False, allow_infinity=False))
    return out


@pytest.mark.parametrize("name", MESSAGES)
def test_every_message_encodes_and_decodes_like_cantools(name):
    message = RDB[name].message
    codec = MessageCodec(message)

    @settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
    @given(physical_values(message))
    def check(values):
        ref = message.encode(values, scaling=True, strict=True)
        got = codec.encode(values)
        assert got == ref
        assert codec.decode(ref) == message.decode(ref, decode_choices=False)
        # and the round trip through our own codec is stable
        assert codec.encode(codec.decode(got)) == got

    check()


@pytest.mark.parametrize("name", MESSAGES)
def test_random_bytes_decode_like_cantools(name):
    message = RDB[name].message
    codec = MessageCodec(message)

    @settings(max_examples=100, deadline=None)
    @given(st.binary(min_size=message.length, max_size=message.length))
    def check(data):
        assert codec.decode(data) == message.decode(data, decode_choices=False)

    check()


def test_out_of_range_values_saturate_instead_of_wrapping():
    codec = MessageCodec(RDB["ForceDemand"].message)
    d = codec.decode(codec.encode({"ForceDemand_FL": 1e6, "ForceDemand_FR": -1e6}))
    assert d["ForceDemand_FL"] == pytest.approx(16383.5)
    assert d["ForceDemand_FR"] == pytest.approx(-16384.0)


def test_missing_signals_are_raw_zero_and_wrong_length_is_an_error():
    codec = MessageCodec(RDB["StrutState"].message)
    assert codec.encode({}) == bytes(codec.length)
    with pytest.raises(DbcError, match=r"StrutState.*expected 48"):
        codec.decode(bytes(8))


def test_tuple_api_follows_signal_order():
    codec = MessageCodec(RDB["BodyMotion"].message)
    values = [0.0] * len(codec.signal_names)
    values[codec.index("LatAccel")] = 3.5
    assert codec.decode_values(codec.encode_values(values))[codec.index("LatAccel")] == 3.5
    with pytest.raises(DbcError, match="no such signal"):
        codec.index("Nope")
