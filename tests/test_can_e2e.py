"""E2E Profile 5: the CRC, the sender, and every state of the receiver."""

from __future__ import annotations

import pytest

from learig.drivers.database import load_database
from learig.drivers.e2e import (
    E2EReceiver,
    E2ESender,
    E2EStatus,
    crc16_ccitt_false,
    profile5_crc,
)
from learig.drivers.endpoint import RxEndpoint, TxEndpoint
from learig.errors import E2EError

DATA_ID = 0x1110
LENGTH = 16
DT = 1e-3


def test_crc_is_ccitt_false():
    assert crc16_ccitt_false(b"123456789") == 0x29B1  # the catalogued check value


def test_protected_frame_layout():
    tx = E2ESender(DATA_ID, LENGTH)
    payload = bytes(range(LENGTH))
    f0, f1 = tx.protect(payload), tx.protect(payload)
    assert f0[2] == 0 and f1[2] == 1  # counter in byte 2
    assert f0[3:] == payload[3:]
    crc = f0[0] | f0[1] << 8  # little-endian in bytes 0..1
    assert crc == profile5_crc(f0, DATA_ID)
    # over counter + payload, then the data id low byte, high byte
    assert crc == crc16_ccitt_false(f0[2:] + bytes((DATA_ID & 0xFF, DATA_ID >> 8)))


def make(max_delta=1, timeout=0.005):
    return E2ESender(DATA_ID, LENGTH), E2EReceiver(DATA_ID, LENGTH, max_delta, timeout)


def run(tx, rx, n, t0=0.0):
    payload = bytes(LENGTH)
    return [rx.check(tx.protect(payload), t0 + k * DT) for k in range(n)]


def test_first_frame_is_initial_then_ok():
    tx, rx = make()
    assert run(tx, rx, 4) == [E2EStatus.INITIAL] + [E2EStatus.OK] * 3
    assert rx.consecutive_ok == 3
    assert not E2EStatus.INITIAL.usable and E2EStatus.OK.usable


def test_repeated_frame():
    tx, rx = make()
    run(tx, rx, 3)
    frame = tx.protect(bytes(LENGTH))
    assert rx.check(frame, 0.003) == E2EStatus.OK
    assert rx.check(frame, 0.004) == E2EStatus.REPEATED
    assert rx.consecutive_ok == 0
    assert rx.counts[E2EStatus.REPEATED] == 1


def test_skipped_frame_is_wrong_sequence_then_resyncs():
    tx, rx = make(max_delta=1)
    run(tx, rx, 3)
    tx.protect(bytes(LENGTH))  # lost on the bus
    assert rx.check(tx.protect(bytes(LENGTH)), 0.004) == E2EStatus.WRONG_SEQUENCE
    assert rx.check(tx.protect(bytes(LENGTH)), 0.005) == E2EStatus.OK


def test_skip_within_max_delta_is_ok_some_lost():
    tx, rx = make(max_delta=3)
    run(tx, rx, 3)
    tx.protect(bytes(LENGTH))
    tx.protect(bytes(LENGTH))
    assert rx.check(tx.protect(bytes(LENGTH)), 0.004) == E2EStatus.OK_SOME_LOST
    for _ in range(3):
        tx.protect(bytes(LENGTH))
    assert rx.check(tx.protect(bytes(LENGTH)), 0.005) == E2EStatus.WRONG_SEQUENCE


def test_counter_wraps_from_255_to_0():
    tx, rx = make()
    tx.counter = 250
    statuses = run(tx, rx, 10)
    assert statuses[0] == E2EStatus.INITIAL
    assert statuses[1:] == [E2EStatus.OK] * 9
    assert tx.counter == 4  # 250 + 10 wrapped


def test_crc_error_on_a_flipped_bit_and_on_another_data_id():
    tx, rx = make()
    run(tx, rx, 2)
    bad = bytearray(tx.protect(bytes(LENGTH)))
    bad[9] ^= 0x10
    assert rx.check(bytes(bad), 0.002) == E2EStatus.ERROR
    other = E2ESender(DATA_ID + 1, LENGTH)
    other.counter = 4
    assert rx.check(other.protect(bytes(LENGTH)), 0.003) == E2EStatus.ERROR
    assert rx.check(bytes(LENGTH - 1), 0.004) == E2EStatus.ERROR  # wrong length
    assert rx.counts[E2EStatus.ERROR] == 3
    assert rx.consecutive_ok == 0


def test_timeout_then_resynchronisation():
    tx, rx = make(timeout=0.005)
    run(tx, rx, 3)  # last frame at 2 ms
    assert rx.poll(0.004) == E2EStatus.NO_NEW_DATA
    assert rx.poll(0.0071) == E2EStatus.TIMEOUT
    assert rx.poll(0.008) == E2EStatus.TIMEOUT
    assert rx.counts[E2EStatus.TIMEOUT] == 1  # counted once per entry
    for _ in range(20):  # the sender went on; the receiver must not judge the jump
        tx.protect(bytes(LENGTH))
    assert rx.check(tx.protect(bytes(LENGTH)), 0.030) == E2EStatus.INITIAL
    assert rx.check(tx.protect(bytes(LENGTH)), 0.031) == E2EStatus.OK


def test_a_late_frame_after_a_gap_counts_the_timeout_without_a_poll():
    tx, rx = make(timeout=0.005)
    run(tx, rx, 2)
    assert rx.check(tx.protect(bytes(LENGTH)), 0.050) == E2EStatus.INITIAL
    assert rx.counts[E2EStatus.TIMEOUT] == 1


def test_repeats_alone_time_out():
    tx, rx = make(timeout=0.005)
    run(tx, rx, 2)
    frame = tx.protect(bytes(LENGTH))
    rx.check(frame, 0.002)
    for k in range(3, 7):
        assert rx.check(frame, k * DT) == E2EStatus.REPEATED
    assert rx.timed_out(0.0095)
    # a stale sender never becomes fresh: after the timeout it is only INITIAL again
    assert rx.check(frame, 0.0095) == E2EStatus.INITIAL
    assert rx.counts[E2EStatus.TIMEOUT] == 1


def test_bad_configuration_is_refused():
    with pytest.raises(E2EError, match="16-bit"):
        E2ESender(0x10000, 8)
    with pytest.raises(E2EError, match="header"):
        E2ESender(1, 2)
    with pytest.raises(E2EError, match="expects 16"):
        E2ESender(1, 16).protect(bytes(8))


def test_endpoints_apply_only_usable_frames():
    rdb = load_database()
    tx, rx = TxEndpoint(rdb, "ForceDemand"), RxEndpoint(rdb, "ForceDemand")
    assert rx.check(tx.frame({"ForceDemand_FL": 100.0}), 0.0) == E2EStatus.INITIAL
    assert rx.values is None  # INITIAL only synchronises
    assert rx.check(tx.frame({"ForceDemand_FL": 200.0}), 0.001) == E2EStatus.OK
    assert rx.values["ForceDemand_FL"] == 200.0
    bad = bytearray(tx.frame({"ForceDemand_FL": 9000.0}))
    bad[4] ^= 0xFF
    assert rx.check(bytes(bad), 0.002) == E2EStatus.ERROR
    assert rx.values["ForceDemand_FL"] == 200.0  # the failed frame was not applied


def test_a_new_receiver_has_the_compiled_check_loaded():
    """Building a receiver loads the compiled check for bytes and bytearray frames, so the
    first frame of a run does not stall the receiver (tenths of a second) into dropping
    the frames behind it. In a fresh process, where nothing else has called it."""
    import subprocess
    import sys

    code = ("from learig.drivers.e2e import E2EReceiver, e2e_check, e2e_poll\n"
            "E2EReceiver(0x1110, 16)\n"
            "print(sorted(str(s[1]) for s in e2e_check.signatures), len(e2e_poll.signatures))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True).stdout
    assert "bytearray" in out and "readonly bytes" in out and out.strip().endswith("1"), out
