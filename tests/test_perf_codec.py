"""The hot-loop forms give the same bits as the general ones they replace."""

from __future__ import annotations

import binascii
import math
import random

import pytest

from learig.drivers.codec import MessageCodec
from learig.drivers.database import load_database
from learig.drivers.e2e import E2EReceiver, E2ESender
from learig.drivers.endpoint import RxEndpoint, TxEndpoint
from learig.lea import electrical_power

MESSAGES = ("StrutState", "StrutTruth", "BodyMotion", "RigControl", "ForceDemand",
            "DriveStatus")


def _random_values(codec: MessageCodec, rng: random.Random) -> list[float]:
    out: list[float] = []
    for lay in codec.layouts:
        lo = lay.raw_min * lay.scale + lay.offset
        hi = lay.raw_max * lay.scale + lay.offset
        lo, hi = min(lo, hi), max(lo, hi)
        v = rng.uniform(lo - 0.1 * (hi - lo), hi + 0.1 * (hi - lo))
        r = rng.random()
        out.append(int(v) if r < 0.2 else (-0.0 if r < 0.25 else v))
    return out


@pytest.mark.parametrize("name", MESSAGES)
def test_sequence_forms_match_the_mapping_forms(name):
    codec = MessageCodec(load_database()[name].message)
    rng = random.Random(name)
    for _ in range(500):
        values = _random_values(codec, rng)
        data = codec.encode(dict(zip(codec.signal_names, values, strict=True)))
        assert codec.encode_values(values) == data
        by_name = codec.decode(data)
        seq = codec.decode_values(data)
        ref = tuple(by_name[n] for n in codec.signal_names)
        assert seq == ref and [type(v) for v in seq] == [type(v) for v in ref]


def _protect_reference(sender_id: bytes, counter: int, data: bytes) -> bytes:
    # The bytearray form the sender used before (the Profile 5 layout, written out).
    buf = bytearray(data)
    buf[2] = counter
    crc = binascii.crc_hqx(sender_id, binascii.crc_hqx(memoryview(buf)[2:], 0xFFFF))
    buf[0], buf[1] = crc & 0xFF, crc >> 8
    return bytes(buf)


def test_e2e_sender_matches_the_reference_layout():
    rng = random.Random(5)
    tx = E2ESender(0x1110, 48)
    for _ in range(600):
        data = bytes(rng.randrange(256) for _ in range(48))
        counter = tx.counter
        assert tx.protect(data) == _protect_reference(tx._id, counter, data)


@pytest.mark.parametrize("name", MESSAGES)
def test_endpoints_round_trip_and_keep_the_dict_view(name):
    rdb = load_database()
    tx, rx = TxEndpoint(rdb, name), RxEndpoint(rdb, name)
    rng = random.Random(name + "ep")
    for k in range(50):
        values = _random_values(tx.codec, rng)
        a = tx.frame_values(values)
        b = TxEndpoint(rdb, name)
        b.sender.counter = (tx.sender.counter - 1) & 0xFF  # same counter for the mapping form
        assert b.frame(dict(zip(tx.codec.signal_names, values, strict=True))) == a
        rx.check(a, k * 1e-3)
    assert rx.last is not None
    assert rx.values == tx.codec.decode(a)
    assert list(rx.values) == list(tx.codec.decode(a))  # same key order as decode()
    assert rx.last[rx.index(tx.codec.signal_names[-1])] == rx.values[tx.codec.signal_names[-1]]


def test_counts_view_is_a_dict_by_status():
    rx = E2EReceiver(0x1110, 48, 3, 0.02)
    tx = E2ESender(0x1110, 48)
    for k in range(3):
        rx.check(tx.protect(bytes(48)), k * 1e-3)
    counts = rx.counts
    assert counts[type(rx.status).INITIAL] == 1 and counts[type(rx.status).OK] == 2
    assert sum(counts.values()) == 3


def test_drive_power_formula_is_electrical_power_bit_for_bit(params):
    act = params.actuator
    r, kf = act.winding_resistance, act.force_constant
    rng = random.Random(3)
    for _ in range(20000):
        f = rng.uniform(-5000.0, 5000.0) * 10.0 ** rng.uniform(-6, 0)
        v = rng.uniform(-2.0, 2.0)
        mine = f * v + r * (f / kf) ** 2
        ref = float(electrical_power(f, v, act))
        assert mine == ref or (math.isnan(mine) and math.isnan(ref))
