"""The CAN fault injector on real python-can virtual buses, frame by frame, and its errors."""

from __future__ import annotations

import itertools

import can
import pytest

from learig.drivers.bus import open_bus
from learig.drivers.database import load_database
from learig.drivers.e2e import E2EStatus
from learig.drivers.endpoint import RxEndpoint, TxEndpoint
from learig.drivers.faults import FAULT_TYPES, FaultInjector, make_fault
from learig.errors import ConfigError
from learig.rig.api import Rig, RigConfig

_chan = itertools.count()


class Port:
    """Plant bus behind an injector, a DUT bus on the same virtual channel, a manual clock."""

    def __init__(self) -> None:
        spec = f"virtual:faults-test-{next(_chan)}"
        self.db = load_database()
        self.t = 0.0
        self.events: list[tuple[float, str, str]] = []
        self.inj = FaultInjector(open_bus(spec), self.db, clock=lambda: self.t,
                                 on_event=lambda t, k, d: self.events.append((t, k, d)))
        self.dut = open_bus(spec)

    def close(self) -> None:
        self.inj.shutdown()
        self.dut.shutdown()

    def fault(self, kind: str, start: float, duration: float, **kw: object) -> None:
        self.inj.schedule(make_fault(kind, start, duration, database=self.db, **kw))

    def tx_run(self, name: str, n: int, values: dict[str, float] | None = None):
        """Send ``n`` frames of ``name`` (1 ms apart) from the plant; the DUT's E2E statuses."""
        tx, rx = TxEndpoint(self.db, name), RxEndpoint(self.db, name)
        out = []
        for _ in range(n):
            self.inj.send(can.Message(arbitration_id=tx.frame_id, data=tx.frame(values or {}),
                                      is_fd=True, is_extended_id=False))
            while (m := self.dut.recv(0.0)) is not None:
                out.append((round(self.t, 4), rx.check(m.data, self.t), bytes(m.data)))
            self.t += 1e-3
        return out

    def rx_run(self, name: str, n: int, values: dict[str, float] | None = None):
        """Send ``n`` frames of ``name`` from the DUT; the plant's E2E statuses."""
        tx, rx = TxEndpoint(self.db, name), RxEndpoint(self.db, name)
        out = []
        for _ in range(n):
            self.dut.send(can.Message(arbitration_id=tx.frame_id, data=tx.frame(values or {}),
                                      is_fd=True, is_extended_id=False))
            while (m := self.inj.recv(0.0)) is not None:
                out.append((round(self.t, 4), rx.check(m.data, self.t), bytes(m.data)))
            self.t += 1e-3
        return out


@pytest.fixture
def port():
    p = Port()
    yield p
    p.close()


def statuses(rows):
    return [s for _, s, _ in rows]


def test_drop_removes_exactly_the_window_and_reports_start_and_end(port):
    port.fault("drop", 0.0035, 0.003, message="StrutState")
    rows = port.tx_run("StrutState", 10)
    assert [t for t, _, _ in rows] == [0.0, 0.001, 0.002, 0.003, 0.007, 0.008, 0.009]
    assert statuses(rows)[4] is E2EStatus.WRONG_SEQUENCE  # 3 lost: delta 4 > max 3
    assert port.inj.counts["dropped"] == 3
    kinds = [(round(t, 4), k) for t, k, _ in port.events]
    assert kinds == [(0.0035, "fault_start"), (0.0065, "fault_end")]
    assert "drop StrutState (tx)" in port.events[0][2]


def test_delay_keeps_order_and_holds_later_frames_behind(port):
    port.fault("delay", 0.0, 0.002, message="StrutTruth", delay=0.005)
    rows = port.tx_run("StrutTruth", 12)
    # frames 0 and 1 are 5 ms late; 2..6 queue behind frame 1; no reordering, no loss
    assert [t for t, _, _ in rows][:8] == [0.005] + [0.006] * 6 + [0.007]
    assert len(rows) == 12
    assert statuses(rows)[1:] == [E2EStatus.OK] * 11


def test_duplicate_reorder_corrupt_freeze_each_fail_e2e(port):
    port.fault("duplicate", 0.002, 0.001, message="ForceDemand")
    port.fault("reorder", 0.005, 0.002, message="ForceDemand")
    port.fault("corrupt_crc", 0.009, 0.001, message="ForceDemand")
    port.fault("freeze_counter", 0.012, 0.003, message="ForceDemand")
    rows = port.rx_run("ForceDemand", 18)
    at: dict[float, list[E2EStatus]] = {}
    for t, s, _ in rows:
        at.setdefault(t, []).append(s)
    assert at[0.0] == [E2EStatus.INITIAL] and at[0.001] == [E2EStatus.OK]
    assert at[0.002] == [E2EStatus.OK, E2EStatus.REPEATED]  # the duplicate
    assert 0.005 not in at  # held for the swap
    assert at[0.006] == [E2EStatus.OK_SOME_LOST, E2EStatus.WRONG_SEQUENCE]  # 6 before 5
    assert at[0.009] == [E2EStatus.ERROR]  # the corrupted CRC
    assert at[0.012] == [E2EStatus.OK]  # the counter freezes at this frame's value
    assert at[0.013] == at[0.014] == [E2EStatus.REPEATED]
    c = port.inj.counts
    assert c["duplicated"] == 1 and c["reordered"] == 2 and c["corrupted"] == 1
    assert c["rewritten"] == 3


def test_stuck_signal_passes_e2e_with_the_wrong_value(port):
    port.fault("stuck", 0.002, 0.003, message="StrutState", signal="StrutDisp_FL",
               value=0.02)
    rows = port.tx_run("StrutState", 6, {"StrutDisp_FL": 0.001})
    assert statuses(rows)[1:] == [E2EStatus.OK] * 5  # E2E cannot see it
    rx = RxEndpoint(port.db, "StrutState")
    i = rx.index("StrutDisp_FL")
    disp = [round(rx.codec.decode_values(d)[i], 4) for _, _, d in rows]
    assert disp == [0.001, 0.001, 0.02, 0.02, 0.02, 0.001]


def test_silence_mutes_the_node_both_messages(port):
    port.fault("silence", 0.0, 0.003, node="drive")
    assert port.rx_run("ForceDemand", 3) == []
    assert port.rx_run("DriveStatus", 2) != []
    assert port.inj.counts["dropped"] == 3


def test_observer_sees_the_dut_before_the_faults(port):
    port.fault("drop", 0.0, 1.0, message="ForceDemand")
    port.rx_run("ForceDemand", 2, {"DriveState": 2})
    assert port.inj.observer.states == [(0.0, 2)]  # watched though dropped


def test_pass_through_when_nothing_is_scheduled(port):
    rows = port.tx_run("StrutState", 5)
    assert statuses(rows) == [E2EStatus.INITIAL] + [E2EStatus.OK] * 4
    assert not port.inj._busy and sum(port.inj.counts.values()) == 0


@pytest.mark.parametrize("kind,params,field", [
    ("nope", {"message": "StrutState"}, "type"),
    ("drop", {"message": "NoSuchFrame"}, "message"),
    ("drop", {"message": "ForceDemand", "direction": "tx"}, "direction"),
    ("drop", {"message": "ForceDemand", "colour": 1}, "colour"),
    ("delay", {"message": "StrutState"}, "delay"),
    ("stuck", {"message": "StrutState", "signal": "ForceActual_FL"}, "signal"),
    ("silence", {"node": "gateway"}, "node"),
    ("sensor_offset", {"corner": "XX", "value": 0.01}, "corner"),
    ("sensor_offset", {"corner": "FL"}, "value"),
    ("phase_loss", {"corner": "FL", "factor": 2.0}, "factor"),
    ("sensor_noise", {"corner": "FL", "amplitude": "loud"}, "amplitude"),
])
def test_bad_faults_name_the_field(kind, params, field):
    with pytest.raises(ConfigError) as err:
        make_fault(kind, 0.0, 0.01, source="camp.yaml", **params)
    assert err.value.field == field and "camp.yaml" in str(err.value)


def test_every_type_is_documented_and_has_parameters():
    from learig.drivers.faults import PARAMS
    from learig.drivers.faults import __doc__ as doc

    assert set(PARAMS) == set(FAULT_TYPES)
    for kind in FAULT_TYPES:
        assert f"``{kind}``" in doc, kind


def test_drive_faults_need_the_emulated_drive():
    rig = Rig(RigConfig(dut="external", rig_id="faults-ext"))
    rig.start()
    try:
        with pytest.raises(ConfigError, match="physical fault"):
            rig.inject_fault("overtemp", duration=0.1, corner="FL")
        rig.inject_fault("drop", duration=0.1, message="StrutState")  # CAN faults are fine
    finally:
        rig.stop()


def test_overtemp_derates_the_limit_the_drive_applies_and_reports():
    """Force test at 3 kN: the winding held at 160 degC caps the command at the RMS rating."""
    rig = Rig(RigConfig(rig_id="faults-ot"))
    rig.start()
    try:
        loop = rig.loop
        loop.force_setpoints = [3000.0] * 4
        rig.set_mode("force_test")
        rig.advance(0.3)
        assert rig.signal("demand_FL")[-1] == pytest.approx(3000.0, abs=1)
        rig.inject_fault("overtemp", start=0.0, duration=0.3, corner="FL", temperature=160)
        rig.inject_fault("phase_loss", start=0.0, duration=0.3, corner="RR", factor=0.4)
        rig.advance(0.2)
        rating = rig.params.actuator.rms_force_rating
        assert rig.signal("demand_FL")[-1] == pytest.approx(rating, abs=1)
        assert rig.signal("demand_RR")[-1] == pytest.approx(2000.0, abs=1)  # 0.4 x 5000
        assert rig.signal("demand_FR")[-1] == pytest.approx(3000.0, abs=1)
        st = rig.faults.observer.status
        assert st["FaultOvertemp"] == 1 and st["Derate_FL"] == 1 and st["Derate_RR"] == 1
        assert st["ForceLimit_RR"] == pytest.approx(2000.0, abs=1)
        rig.advance(0.2)  # phase restored; the winding cools slowly, still derated
        assert rig.signal("demand_RR")[-1] == pytest.approx(3000.0, abs=1)
        assert rig.signal("demand_FL")[-1] < 3000.0
        kinds = [e.kind for e in rig.events]
        assert kinds.count("fault_start") == 2 and kinds.count("fault_end") == 2
    finally:
        rig.stop()


def test_sensor_faults_change_only_what_the_drive_reads():
    rig = Rig(RigConfig(rig_id="faults-sensor"))
    rig.start(record_frames=True)
    try:
        rig.set_mode("active")
        rig.advance(0.1)
        rig.inject_fault("sensor_offset", start=0.0, duration=0.05, corner="FL", value=0.01)
        rig.advance(0.1)
        rx = RxEndpoint(rig.database, "StrutState")
        i = rx.index("StrutDisp_FL")
        sent = {round(t, 3): rx.codec.decode_values(d)[i] for t, di, fid, d in rig.frames
                if di == "tx" and fid == rx.frame_id}
        rec = rig.records()
        # a record holds the state after its cycle: what cycle t sent is row t - dt's
        truth = dict(zip((round(t + 1e-3, 3) for t in rec[:, 0]), rig.signal("x2_FL"),
                         strict=True))
        assert sent[0.12] - truth[0.12] == pytest.approx(0.01, abs=1e-5)  # 5 um LSB
        assert sent[0.17] - truth[0.17] == pytest.approx(0.0, abs=1e-5)
    finally:
        rig.stop()


def test_a_fault_in_the_realtime_clock():
    """The same injector under the wall clock: the drive's strut timeout, then recovery."""
    rig = Rig(RigConfig(clock="realtime", rig_id="faults-rt", telemetry=False))
    rig.start()
    try:
        rig.set_mode("active")
        rig.advance(0.2)
        spec = rig.inject_fault("drop", start=0.05, duration=0.05, message="StrutState")
        rig.advance(0.3)
        obs = rig.faults.observer
        # run-clock times (cycle counts): a stalled VM runs late cycles back to back
        t_react = obs.first_state((3, 4), spec.start)
        # The 20 ms timeout itself is checked in virtual time. Here the bound is in cycles
        # the loop ran, not in run-clock time: a stall past the catch-up limit skips
        # cycles (the run clock jumps), which may trip the timeout earlier or make the
        # reaction show a jump later, but never takes more cycles than the timeout's 20
        # and a few to see the state.
        t = rig.records()[:, 0]
        ran = t[t >= spec.start - 1e-9]  # the cycles run from the drop's start
        assert t_react is not None and spec.start <= t_react <= ran[30], (t_react, ran[:31])
        assert obs.first_flag("FaultStrutTimeout", spec.start) is not None
        assert [e.kind for e in rig.events if e.kind.startswith("fault")] == [
            "fault_start", "fault_end"]
    finally:
        rig.stop()


def test_observer_flags_are_the_decoded_fault_and_derate_signals():
    """The observer reads the flag bits from their bytes; they are exactly the decoded
    Fault*/Derate_* signals that are 1, for every one of them alone and for mixtures,
    and ``status`` decodes the latest frame."""
    import random

    from learig.drivers.faults import DutObserver

    db = load_database()
    tx = TxEndpoint(db, "DriveStatus")
    codec = tx.codec
    obs = DutObserver(db["ForceDemand"].frame_id, codec)
    names = [n for n in codec.signal_names if n.startswith(("Fault", "Derate_"))]
    assert len(names) == 10
    rng = random.Random(4)
    base = {n: 0.0 for n in codec.signal_names}
    cases = [set()] + [{n} for n in names] + [set(rng.sample(names, 4)) for _ in range(20)]
    for i, on in enumerate(cases):
        values = {**base, **{n: 1.0 for n in on}, "WindingTemp_FL": 20.0 + i}
        obs.see(codec.frame_id, tx.frame(values), lambda i=i: float(i))
        assert obs.flags[-1][1] == frozenset(on)
        assert obs.status is not None and obs.status["WindingTemp_FL"] == pytest.approx(20.0 + i)
