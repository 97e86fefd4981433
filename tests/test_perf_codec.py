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

from . import reference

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


def test_drive_corners_follow_the_documented_lea_winding_and_power(params):
    """The drive's compiled corner step (:func:`learig.drivers.corners.step_corners`)
    against plain-Python references of its documented equations (tests/reference.py):
    the demand clamped to the force limit, the LEA's delay and lag, the winding's limit,
    and the DC-link power, bit for bit that of the general form
    (:func:`learig.lea.electrical_power`), from beyond the peak force down to millinewtons."""
    import numpy as np

    from learig.drivers.corners import step_corners
    from learig.drivers.thermal import ThermalParams, winding_row
    from learig.lea import lea_row

    act = params.actuator
    r, kf, dt = act.winding_resistance, act.force_constant, 1e-3
    thermal = ThermalParams(time_constant=0.05)  # fast: corner FL derates within the run
    lea = np.array([lea_row(act, dt) for _ in range(4)])
    th = np.array([winding_row(act, thermal, dt) for _ in range(4)])
    command, force, power = np.zeros(4), np.zeros(4), np.zeros(4)
    limit = np.full(4, act.peak_force)
    ref_lea = [reference.Lea(act.delay, act.bandwidth, act.peak_force, dt) for _ in range(4)]
    ref_winding = [reference.Winding(act, thermal, dt) for _ in range(4)]
    ref_limit = [act.peak_force] * 4
    scale = (1.6, 1e-2, 1e-4, 1e-6)  # FL beyond the peak force, the others ever smaller
    rng = random.Random(3)
    bad, not_same_bits, derated = [], 0, 0
    for k in range(5000):
        demand = np.array([s * rng.uniform(-5000.0, 5000.0) for s in scale])
        velocity = np.array([rng.uniform(-2.0, 2.0) for _ in range(4)])
        step_corners(demand, lea, th, velocity, r, kf, command, force, limit, power)
        general = electrical_power(force, velocity, act)
        for i in range(4):
            u = reference.clamp(float(demand[i]), ref_limit[i])
            f = ref_lea[i].step(u)
            ref_limit[i] = ref_winding[i].step_limit(f)
            p = reference.electrical_power(f, float(velocity[i]), kf, r)
            got, want = (command[i], force[i], limit[i], power[i]), (u, f, ref_limit[i], p)
            if not all(math.isclose(g, w, rel_tol=1e-9, abs_tol=1e-12)
                       for g, w in zip(got, want, strict=True)):
                bad.append((k, i, got, want))
            not_same_bits += power[i] != general[i]
        derated += ref_limit[0] < act.rms_force_rating + 0.5 * (act.peak_force -
                                                                act.rms_force_rating)
    assert not bad, bad[:5]
    assert not_same_bits == 0
    assert derated > 1000  # the limit clamped FL's demand for much of the run


def test_compiled_crc_matches_binascii():
    import numpy as np

    from learig.drivers.framepack import crc16

    rng = random.Random(16)
    for _ in range(300):
        data = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 65)))
        init = rng.randrange(0x10000)
        assert crc16(np.frombuffer(data, np.uint8), 0, len(data), init) == \
            binascii.crc_hqx(data, init)


def _every_kind_message():
    """A message with every signal kind the packer has: aligned and unaligned, signed and
    unsigned integers up to 64 bits, float32 and float64, offsets and fractional scales."""
    from cantools.database.can import Message, Signal
    from cantools.database.conversion import BaseConversion

    def sig(name, start, length, signed=False, scale=1, offset=0, is_float=False):
        return Signal(name, start, length, byte_order="little_endian", is_signed=signed,
                      conversion=BaseConversion.factory(scale=scale, offset=offset,
                                                        is_float=is_float))

    return Message(0x123, "Kinds", 40, [
        sig("Flag", 0, 1), sig("Nibble", 1, 4, signed=True, scale=0.5, offset=-1),
        sig("Odd", 5, 11, scale=0.25), sig("U8", 16, 8, offset=-100),
        sig("S16", 24, 16, signed=True, scale=0.001, offset=2.5), sig("U32", 40, 32, scale=3),
        sig("F32", 72, 32, is_float=True), sig("F64", 104, 64, is_float=True, scale=2,
                                                  offset=1),
        sig("S64", 168, 64, signed=True), sig("U64", 232, 64, scale=0.5),
    ], is_fd=True)


def test_packer_encodes_every_signal_kind_like_cantools():
    message = _every_kind_message()
    codec = MessageCodec(message)
    rng = random.Random(64)
    for _ in range(400):
        values = {}
        for s in message.signals:
            if s.is_float:
                values[s.name] = rng.uniform(-1e6, 1e6)
                continue
            n = s.length
            lo, hi = (-(1 << (n - 1)), (1 << (n - 1)) - 1) if s.is_signed else (0, (1 << n) - 1)
            # wide fields: raw values a double holds exactly, so cantools agrees
            lo, hi = max(lo, -(1 << 52)), min(hi, 1 << 52)
            values[s.name] = rng.randint(lo, hi) * s.scale + s.offset
        seq = [values[n] for n in codec.signal_names]
        ref = message.encode(values, scaling=True, strict=False)
        assert codec.encode_values(seq) == ref
        assert codec.encode(values) == ref


def test_packer_saturates_infinities_and_names_a_nan():
    from learig.errors import DbcError

    rdb = load_database()
    tx = TxEndpoint(rdb, "ForceDemand")
    names = tx.codec.signal_names
    values = [0.0] * len(names)
    values[names.index("ForceDemand_FL")] = math.inf
    values[names.index("ForceDemand_FR")] = -math.inf
    d = tx.codec.decode(tx.frame_values(values))
    assert d["ForceDemand_FL"] == 16383.5 and d["ForceDemand_FR"] == -16384.0
    assert tx.codec.decode(tx.codec.encode(dict(zip(names, values, strict=True)))) == \
        tx.codec.decode(tx.codec.encode_values(values))
    counter = tx.sender.counter
    values[names.index("ForceActual_RR")] = math.nan
    with pytest.raises(DbcError, match=r"ForceDemand.*ForceActual_RR.*NaN"):
        tx.frame_values(values)
    assert tx.sender.counter == counter  # no frame was made
    with pytest.raises(DbcError, match=r"ForceDemand.*ForceActual_RR.*NaN"):
        tx.frame(dict(zip(names, values, strict=True)))
    assert tx.sender.counter == counter


def _same(a: float, b: float) -> bool:
    """Equal bits: NaN as NaN, and the sign of a zero kept."""
    if a != a or b != b:
        return a != a and b != b
    return a == b and math.copysign(1.0, a) == math.copysign(1.0, b)


@pytest.mark.parametrize("name", [*MESSAGES, "Kinds"])
def test_compiled_unpack_decodes_like_the_sequence_decoder(name):
    """The drive's compiled decode (framepack.unpack_frame) gives decode_values' values,
    every bit, for random frames: every DBC message and every signal kind."""
    import numpy as np

    from learig.drivers.framepack import unpack_frame

    message = _every_kind_message() if name == "Kinds" else load_database()[name].message
    codec = MessageCodec(message)
    itab, ftab = codec.pack_tables()
    out = np.zeros(len(codec.signal_names))
    rng = random.Random(name)
    for _ in range(500):
        data = bytes(rng.randrange(256) for _ in range(codec.length))
        unpack_frame(data, itab, ftab, out)
        ref = codec.decode_values(data)
        got = out.tolist()
        bad = [(n, r, g) for n, r, g in zip(codec.signal_names, ref, got, strict=True)
               if not _same(float(r), g)]
        assert not bad, bad


def test_receiver_state_lives_in_its_row():
    """A receiver on a row of a caller's array: the compiled check on that row is the
    receiver's own (as the drive's step checks its frames)."""
    import numpy as np

    from learig.drivers.e2e import E2E_ROW, E2EStatus, e2e_check

    rows = np.zeros((2, E2E_ROW))
    rx = E2EReceiver(0x1110, 16, 2, 0.01, row=rows[1])
    tx = E2ESender(0x1110, 16)
    assert rx.check(tx.protect(bytes(16)), 0.0) is E2EStatus.INITIAL
    assert e2e_check(rows[1], tx.protect(bytes(16)), 0.001) == E2EStatus.OK
    tx.protect(bytes(16))  # lost
    assert rx.check(tx.protect(bytes(16)), 0.002) is E2EStatus.OK_SOME_LOST
    assert rx.consecutive_ok == 2 and rx.last_usable == 0.002
    assert rx.counts[E2EStatus.OK] == 1 and rx.status is E2EStatus.OK_SOME_LOST
    assert not rows[0].any()  # the neighbouring row untouched
    assert rx.poll(0.005) is E2EStatus.NO_NEW_DATA
    assert rx.poll(0.0125) is E2EStatus.TIMEOUT and rx.timed_out(0.0125)
    rx.reset()
    assert rx.last_usable is None and rx.counts[E2EStatus.TIMEOUT] == 1
