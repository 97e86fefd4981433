"""The fast virtual bus: python-can's channel registry, interoperable with plain virtual buses."""

from __future__ import annotations

import threading

import can
import pytest

from learig.drivers.bus import FastVirtualBus, open_bus

from .polling import wait


@pytest.fixture
def buses():
    made: list[can.BusABC] = []

    def make(kind: str, channel: str = "perf-bus") -> can.BusABC:
        bus = (open_bus(f"virtual:{channel}") if kind == "fast"
               else can.Bus(interface="virtual", channel=channel))
        made.append(bus)
        return bus

    yield make
    for bus in made:
        bus.shutdown()


def _msg(i: int) -> can.Message:
    return can.Message(arbitration_id=0x100 + i, data=bytes([i] * 8), is_extended_id=False)


def test_open_bus_virtual_is_the_fast_bus(buses):
    assert isinstance(buses("fast"), FastVirtualBus)


@pytest.mark.parametrize(("a_kind", "b_kind"), [("fast", "plain"), ("plain", "fast"),
                                                ("fast", "fast")])
def test_frames_cross_between_fast_and_plain_virtual_buses(buses, a_kind, b_kind):
    a, b = buses(a_kind), buses(b_kind)
    for i in range(3):
        a.send(_msg(i))
    got = [b.recv(0.0) for _ in range(3)]
    assert [m.arbitration_id for m in got] == [0x100, 0x101, 0x102]
    assert all(m.is_rx and m.channel == "perf-bus" and m.timestamp > 0 for m in got)
    assert b.recv(0.0) is None and a.recv(0.0) is None  # no echo of own frames
    b.send(_msg(7))
    m = a.recv(0.5)
    assert m is not None and m.arbitration_id == 0x107 and bytes(m.data) == bytes([7] * 8)


def test_extra_receivers_get_their_own_copies(buses):
    a, b, c, d = buses("fast"), buses("fast"), buses("plain"), buses("fast")
    a.send(_msg(1))
    got = [x.recv(0.0) for x in (b, c, d)]
    assert all(m is not None and m.arbitration_id == 0x101 for m in got)
    assert len({id(m) for m in got}) == 3


def test_blocking_receive_wakes_on_a_fast_send(buses):
    """A receiver blocked in ``recv`` is woken by the send, not by its timeout: the send
    comes once the receiver waits on its queue, and the frame arrives long before the
    receive would time out (a lost wake-up would return it only then)."""
    a, b = buses("fast"), buses("fast")
    got = []
    receiver = threading.Thread(target=lambda: got.append(b.recv(600.0)), daemon=True)
    receiver.start()
    # the receiver registered as a waiter on its queue (under the queue's mutex)
    assert wait(lambda: b.queue.not_empty._waiters, 60)
    a.send(_msg(2))
    assert wait(lambda: got, 60), "the blocked receive was not woken by the send"
    m = got[0]
    assert m is not None and m.arbitration_id == 0x102


def test_filters_still_apply(buses):
    a, b = buses("plain"), buses("fast")
    b.set_filters([{"can_id": 0x101, "can_mask": 0x7FF}])
    a.send(_msg(0))
    a.send(_msg(1))
    m = b.recv(0.5)  # python-can's filtered receive (recv(0) gives up at a mismatch)
    assert m is not None and m.arbitration_id == 0x101


def test_closed_bus_refuses(buses):
    a = buses("fast")
    a.shutdown()
    with pytest.raises(can.CanOperationError):
        a.send(_msg(0))
    with pytest.raises(can.CanOperationError):
        a.recv(0.0)
