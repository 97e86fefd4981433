"""Evidence writer and reader on real MCAP files: round trip, schemas, interop, errors."""

from __future__ import annotations

import functools
import math
import os
from pathlib import Path

import can
import jsonschema
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader

from learig.errors import EvidenceError
from learig.logs import schemas as sch
from learig.logs.example import PLANT_FIELDS, write_example
from learig.logs.identity import git_sha, software_identity
from learig.logs.reader import EvidenceReader
from learig.logs.results import Verdict
from learig.logs.writer import EvidenceWriter


@pytest.fixture(scope="module")
def example(tmp_path_factory):
    path = tmp_path_factory.mktemp("ev") / "evidence.mcap"
    result = write_example(path, step_s=1.0)
    return path, result


def test_every_channel_kind_round_trips(tmp_path):
    path = tmp_path / "all.mcap"
    with EvidenceWriter(path, metadata={"seed": 7, "clock": "realtime", "sequence": "rt"}) as ev:
        ev.add_attachment("rig.yaml", "bus: vcan0\n")
        ev.add_attachment("learig_rig.dbc", b"VERSION \"\"\n", log_time_ns=5)
        ev.add_attachment("calibration.json", Path(__file__))  # a Path is read
        ev.add_metadata("calibration", {"force_constant_N_per_A": 80.5, "id": "cal-1"})
        plant = ev.add_record_channel("/plant/cycle", ["t_s", "x1_m", "force_N"])
        sig = ev.add_record_channel("/can/signals/LEA_Demand_FL",
                                    {"force_N": "number", "alive": "integer", "ok": "boolean",
                                     "mode": "string"})
        ev.write_record(plant, 1_000_000, (0.001, 1.5e-3, math.nan))
        ev.write_record("/plant/cycle", 2_000_000, [0.002, -2.0e-3, 12.5])
        ev.write_record(sig, 1_000_000, (100.0, 3, True, "ACTIVE"))
        ev.write_can(1_000_000, 0x18FF0010, b"\x00\x01\xfe\xff", direction="tx", bus="can0",
                     is_extended=True)
        ev.write_can(1_500_000, 0x120, bytes(range(64)), direction="rx", bus='odd "bus"',
                     is_fd=True)
        ev.write_can_message(1_600_000, can.Message(arbitration_id=0x7, data=b"\x01",
                                                    is_extended_id=False, channel="vcan0"))
        ev.write_drive_status(1_000_000, "FR", "FAULT", fault="phase_loss", force_N=0.0,
                              derate=0.5)
        ev.write_event(0, "fault_injected", "faults", "drop 0x110", target=0x110, duration_s=0.1)
        ev.write_timing(2_000_000, "wake_latency", "us", [0, 10, 20], [7, 3], max=19.0, p99=18.0)
        ev.write_verdict(2_000_000, "step", "faults", "MARGINAL")
    r = EvidenceReader(path)
    assert r.complete and r.incomplete_reason is None
    assert r.identity["seed"] == "7" and r.identity["clock"] == "realtime"
    for key in ("learig_version", "git_sha", "python", "host", "package.mcap"):
        assert r.identity[key]
    assert r.metadata["calibration"] == {"force_constant_N_per_A": "80.5", "id": "cal-1"}
    assert r.attachments["rig.yaml"].text == "bus: vcan0\n"
    assert r.attachments["rig.yaml"].media_type == "application/yaml"
    assert r.attachments["learig_rig.dbc"].log_time_ns == 5
    assert r.attachments["calibration.json"].data == Path(__file__).read_bytes()
    assert r.messages("/plant/cycle") == [
        (1_000_000, {"t_s": 0.001, "x1_m": 1.5e-3, "force_N": None}),  # NaN -> null
        (2_000_000, {"t_s": 0.002, "x1_m": -2.0e-3, "force_N": 12.5})]
    assert r.messages("/can/signals/LEA_Demand_FL")[0][1] == {
        "force_N": 100.0, "alive": 3, "ok": True, "mode": "ACTIVE"}
    frames = [m for _, m in r.messages(sch.TOPIC_CAN)]
    assert frames[0] == {"t_s": 0.001, "id": 0x18FF0010, "dlc": 4, "data": "0001feff",
                         "is_fd": False, "is_extended": True, "direction": "tx", "bus": "can0"}
    assert bytes.fromhex(frames[1]["data"]) == bytes(range(64)) and frames[1]["is_fd"]
    assert frames[1]["bus"] == 'odd "bus"' and frames[1]["dlc"] == 64
    assert frames[2]["bus"] == "vcan0" and frames[2]["id"] == 7
    ds = r.messages(sch.TOPIC_DRIVE)[0][1]
    assert ds["corner"] == "FR" and ds["fault"] == "phase_loss" and ds["derate"] == 0.5
    evt = r.messages(sch.TOPIC_EVENTS)[0][1]
    assert evt["kind"] == "fault_injected" and evt["data"] == {"target": 0x110,
                                                              "duration_s": 0.1}
    assert r.messages(sch.TOPIC_TIMING)[0][1]["counts"] == [7, 3]
    assert r.recorded_result is None
    assert r.verdict is Verdict.INCOMPLETE  # complete file, but no result: never PASS


def test_example_round_trip_and_result(example):
    path, result = example
    r = EvidenceReader(path)
    assert r.complete and r.chunks >= 2
    assert r.count("/plant/cycle") == 2000 and r.count(sch.TOPIC_CAN) == 4000
    assert r.channels["/plant/cycle"].fields == list(PLANT_FIELDS)
    assert r.channels["/plant/cycle"].metadata["learig.plot"] == "body_accel_mps2,force_N"
    assert r.recorded_result == result
    assert r.verdict is result.verdict is Verdict.PASS
    assert r.recorded_verdict == "PASS"
    t, f = r.series("/plant/cycle", "force_N")
    assert t.size == f.size == 2000 and t[1] - t[0] == pytest.approx(1e-3)
    assert [m.name for m in r.run_result().checks()] == [m.name for m in result.checks()]


def test_schemas_are_valid_and_every_message_validates(example, tmp_path):
    for schema in sch.STANDARD_TOPICS.values():
        jsonschema.Draft202012Validator.check_schema(schema)
    test_every_channel_kind_round_trips(tmp_path)
    for path in (example[0], tmp_path / "all.mcap"):
        r = EvidenceReader(path)
        n = 0
        for topic, info in r.channels.items():
            jsonschema.Draft202012Validator.check_schema(info.schema)
            validator = jsonschema.Draft202012Validator(info.schema)
            for _, obj in r.messages(topic):
                validator.validate(obj)
                n += 1
        assert n == sum(r.count(t) for t in r.topics()) > 0


def test_standard_mcap_readers_read_it(example):
    path, _ = example
    r = EvidenceReader(path)
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary.statistics.message_count == sum(r.count(t) for t in r.topics())
        assert {c.topic for c in summary.channels.values()} == set(r.topics())
        assert sum(1 for _ in reader.iter_messages(topics=["/plant/cycle"])) == 2000
        assert {a.name for a in reader.iter_attachments()} == set(r.attachments)
    with open(path, "rb") as f:
        assert sum(1 for _ in StreamReader(f, validate_crcs=True).records) > 0


def test_not_mcap_or_corrupt_files_name_the_file(tmp_path, example):
    text = tmp_path / "notes.mcap"
    text.write_text("hello, not an MCAP file\n")
    with pytest.raises(EvidenceError, match=r"notes\.mcap: not an MCAP file"):
        EvidenceReader(text)
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(EvidenceError, match=r"empty\.mcap: not an MCAP file .*empty"):
        EvidenceReader(empty)
    with pytest.raises(EvidenceError, match=r"missing\.mcap: cannot read"):
        EvidenceReader(tmp_path / "missing.mcap")
    blob = bytearray(example[0].read_bytes())
    at = blob.find(b"lz4") + 200  # inside the first chunk's compressed data
    blob[at] ^= 0xFF
    bad = tmp_path / "flipped.mcap"
    bad.write_bytes(bytes(blob))
    with pytest.raises(EvidenceError, match=r"flipped\.mcap: chunk at byte \d+: corrupt") as ei:
        EvidenceReader(bad)
    assert ei.value.source == str(bad)
    blob = bytearray(example[0].read_bytes())
    blob[8] = 0x42  # the header record's opcode
    bad.write_bytes(bytes(blob))
    with pytest.raises(EvidenceError, match="unknown record opcode"):
        EvidenceReader(bad)


def test_writer_errors_are_evidence_errors(tmp_path):
    with pytest.raises(EvidenceError, match="cannot create"):
        EvidenceWriter(tmp_path / "no" / "such" / "dir" / "x.mcap")
    ev = EvidenceWriter(tmp_path / "x.mcap")
    with pytest.raises(EvidenceError, match=r"/nope: channel not registered"):
        ev.write("/nope", 0, {})
    ch = ev.add_record_channel("/plant/cycle", ["a", "b"])
    with pytest.raises(EvidenceError, match="1 values for 2 fields"):
        ev.write_record(ch, 0, [1.0])
    with pytest.raises(EvidenceError, match="registered twice"):
        ev.add_record_channel("/plant/cycle", ["a"])
    with pytest.raises(EvidenceError, match="direction"):
        ev.write_can(0, 1, b"", direction="sideways")
    with pytest.raises(EvidenceError, match=r"plot fields \['c'\]"):
        ev.add_record_channel("/other", ["a"], plot=["c"])
    ev.close()
    ev.close()  # idempotent
    with pytest.raises(EvidenceError, match="write after close"):
        ev.write_record(ch, 0, [1.0, 2.0])


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_full_disk_is_a_clear_error():
    with (pytest.raises(EvidenceError, match=r"/dev/full: write failed: No space left"),
          EvidenceWriter("/dev/full", flush_interval_s=0.001) as ev):
        for k in range(10_000):
            ev.write_can(k * 1_000_000, 1, b"12345678")


def test_identity_tolerates_no_git(tmp_path, monkeypatch):
    monkeypatch.delenv("LEARIG_GIT_SHA", raising=False)
    assert git_sha(tmp_path) == "unknown" or len(git_sha(tmp_path)) == 40
    monkeypatch.setenv("LEARIG_GIT_SHA", "abc123")
    ident = software_identity({"seed": 3, "dut": "emulated", "gains": [1, 2]})
    assert ident["git_sha"] == "abc123" and ident["seed"] == "3"
    assert all(isinstance(v, str) for v in ident.values())


@functools.cache
def _small_file() -> bytes:
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "small.mcap"
        write_example(path, step_s=0.05, flush_interval_s=0.02)
        return path.read_bytes()


@settings(max_examples=150, deadline=None)
@given(data=st.data())
def test_damaged_files_give_evidence_errors_only(data, tmp_path_factory):
    blob = bytearray(_small_file())
    for _ in range(data.draw(st.integers(1, 4))):
        blob[data.draw(st.integers(0, len(blob) - 1))] = data.draw(st.integers(0, 255))
    blob = blob[:data.draw(st.integers(0, len(blob)))]
    path = tmp_path_factory.mktemp("fuzz") / "damaged.mcap"
    path.write_bytes(bytes(blob))
    try:
        r = EvidenceReader(path)
        for t in r.topics():
            r.messages(t)
        r.run_result()
    except EvidenceError as err:
        assert str(path) in str(err)
