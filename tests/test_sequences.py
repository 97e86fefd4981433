"""The sequence engine: validation errors, verdicts, evidence, reports, the plugin."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from learig.errors import SequenceError
from learig.logs.reader import EvidenceReader
from learig.logs.results import Verdict
from learig.plant_rt.loop import RECORD_FIELDS
from learig.rig.api import RigConfig
from learig.test_sequences import library, load_sequence, run_sequence
from learig.test_sequences.checks import parse_check
from learig.test_sequences.library import find, library_files
from learig.test_sequences.sequence import Sequence
from learig.test_sequences.steps import MeasureStep, ModeStep, SettleStep

from .polling import run_until

SHORT = """\
name: short_ride
description: a short passive/active ride
rig: {model: four_corner, speed: 22.0, road: {class: B, length: 400, seed: 3}}
steps:
  - mode: passive
  - settle: 1.0
  - measure:
      name: passive
      duration: 4.0
      checks:
        - {name: passive_accel, signal: body_accel_*, stat: rms, combine: mean, unit: m/s^2}
  - road: {restart: true}
  - mode: active
  - settle: 1.0
  - measure:
      name: active
      duration: 4.0
      checks:
        - {name: accel_ratio, signal: body_accel_*, stat: rms, combine: mean,
           relative_to: passive_accel, limits: {at_most: LIMIT}}
        - {name: force_peak, signal: force_*, stat: peak, unit: N, limits: {at_most: 5000}}
"""


def _write(tmp_path: Path, text: str, name: str = "seq.yaml") -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def learig(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "learig", *args], capture_output=True,
                          text=True, timeout=600)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A passing and a failing run of the short sequence (deliberately wrong limit)."""
    base = tmp_path_factory.mktemp("seq")
    out = {}
    for tag, limit in (("pass", "0.95"), ("fail", "0.30")):
        path = _write(base, SHORT.replace("LIMIT", limit), f"{tag}.yaml")
        outcome = run_sequence(load_sequence(path), base / tag, RigConfig(rig_id=f"seq{tag}"),
                               progress=False)
        out[tag] = outcome
    return out


def test_passing_run_writes_every_output(runs):
    o = runs["pass"]
    assert o.report.verdict is Verdict.PASS and o.exit_status == 0
    out = o.evidence.parent
    for name in ("evidence.mcap", "report.html", "summary.json", "junit.xml"):
        assert (out / name).stat().st_size > 0
    ev = EvidenceReader(o.evidence)
    assert ev.complete
    topics = set(ev.channels)
    for t in ("/plant/cycle", "/can/frames", "/can/signals/StrutState", "/can/signals/ForceDemand",
              "/drive/status", "/sequence/events", "/run/measurements", "/run/result",
              "/rig/timing"):
        assert t in topics, t
    names = set(ev.attachments)
    assert {"sequence.yaml", "vehicle_params.yaml", "learig_rig.dbc", "rig_config.json"} <= names
    assert ev.metadata["learig"]["seed"] == "3" and ev.metadata["learig"]["clock"] == "virtual"
    cycles = list(ev.messages("/plant/cycle"))
    assert len(cycles) == 10000  # every plant cycle (10 s)
    frames = list(ev.messages("/can/frames"))
    assert len(frames) > 3 * 10000  # every raw frame, both ways
    assert {f["direction"] for _, f in frames} == {"tx", "rx"}


def test_a_realtime_run_keeps_its_timing_histograms_in_the_evidence(tmp_path):
    """The clock's histograms go into the evidence with the schema's stats, and the
    offline Rerun view reads them as the monitor names them (the verdict is not asserted:
    on a stalling machine the rig-health check may fail the run, as it should)."""
    from learig.telemetry.evidence import records_from_evidence

    path = _write(tmp_path, """\
        name: rt_short
        rig: {model: four_corner, speed: 22.0, road: {class: B, length: 100, seed: 3}}
        steps:
          - mode: active
          - measure:
              name: ride
              duration: 1.5
              checks:
                - {name: accel, signal: body_accel_*, stat: rms, combine: mean, unit: m/s^2}
        """)
    o = run_sequence(load_sequence(path), tmp_path / "out",
                     RigConfig(clock="realtime", rig_id="seq-rt", telemetry=False),
                     progress=False)
    ev = EvidenceReader(o.evidence)
    hists = {m["name"]: m for _, m in ev.messages("/rig/timing")}
    assert set(hists) == {"wakeup_latency", "compute", "compute_on_time"}
    cycles = len(list(ev.messages("/plant/cycle")))
    assert hists["compute"]["count"] == sum(hists["compute"]["counts"]) == cycles >= 1500
    assert hists["compute_on_time"]["count"] <= cycles
    for m in hists.values():
        assert {"p50", "p99", "max", "mean"} <= set(m) and m["unit"] == "us"
        assert not any(k.endswith("_us") for k in m)
    health = [s for _, stream, s in records_from_evidence(o.evidence) if stream == "rig/health"]
    merged = {k: v for s in health for k, v in s.items()}
    assert merged["wake_p99_us"] == hists["wakeup_latency"]["p99"]
    assert merged["compute_p99_us"] == hists["compute"]["p99"]
    assert merged["compute_on_time_max_us"] == hists["compute_on_time"]["max"]


def _evidence_of(rig, path):
    from learig.logs.writer import EvidenceWriter
    from learig.test_sequences.runner import _Evidence

    writer = EvidenceWriter(path)
    return writer, _Evidence(writer, rig, "virtual")


def test_the_evidence_pump_returns_by_its_time_and_loses_nothing(tmp_path):
    """A pump given a time already past writes one short piece and says it is not done;
    pumps in such pieces write exactly the records and frames one full pump writes."""
    import time

    from learig.rig.api import Rig

    files = {}
    for way in ("pieces", "whole"):
        rig = Rig(RigConfig(seed=2, rig_id=f"pump-{way}"))
        rig.start(record_frames=True)
        try:
            rig.set_mode("active")
            rig.advance(0.3)
            writer, ev = _evidence_of(rig, tmp_path / f"{way}.mcap")
            if way == "pieces":
                assert ev.pump(time.monotonic_ns()) is False
                assert 0 < ev._rows < rig.records().shape[0]
                pieces = 1
                while not ev.pump(time.monotonic_ns()):
                    pieces += 1
                assert pieces > 10
            else:
                assert ev.pump() is True
            writer.close()
        finally:
            rig.stop()
        r = EvidenceReader(tmp_path / f"{way}.mcap")
        files[way] = ([m for _, m in r.messages("/plant/cycle")],
                      [m for _, m in r.messages("/can/frames")])
    rows, frames = files["pieces"]
    assert len(rows) == 300 and len(frames) > 600
    assert files["pieces"] == files["whole"]


def test_a_realtime_rig_writes_the_evidence_in_its_idle_time(tmp_path):
    """In real time the sequence's evidence pump runs as the clock's background work:
    written while the loop runs (not only between ``advance`` calls), every cycle once
    and in order, with the values the rig recorded."""
    from learig.rig.api import Rig

    rig = Rig(RigConfig(clock="realtime", rig_id="pump-rt", telemetry=False))
    rig.start(record_frames=True)
    calls = []  # (rows written before, after) of each background call
    try:
        writer, ev = _evidence_of(rig, tmp_path / "rt.mcap")

        def background(until_ns):
            before = ev._rows
            ev.background(until_ns)
            calls.append((before, ev._rows))

        rig.set_background(background)
        rig.set_mode("active")
        rig.advance(0.5)
        # Idle time comes when the machine gives the loop some (a loaded one may not, for
        # a while): run on until a background call found records waiting and wrote them.
        assert run_until(lambda: any(after > before for before, after in calls),
                         lambda: rig.advance(0.1), 60)
        idle_work = rig.timing()["idle_work"]
        rig.set_background(None)
        ev.pump()
        recs = rig.records().copy()
        writer.close()
    finally:
        rig.stop()
    assert idle_work == len(calls) > 0  # the clock's background work, each time counted
    rows = [m for _, m in EvidenceReader(tmp_path / "rt.mcap").messages("/plant/cycle")]
    assert [m["t"] for m in rows] == recs[:, 0].tolist()
    assert [m["x2_FL"] for m in rows] == recs[:, RECORD_FIELDS.index("x2_FL")].tolist()


def test_a_background_pump_that_fails_stops_and_the_next_pump_reports_it(tmp_path):
    """A write error met in the loop's idle time (here the file-size limit the OS
    enforces, as a full disk would) does not stop the loop: the background work detaches
    itself, and the next pump outside the loop raises the error, naming the file, so the
    run cannot pass on evidence it lost."""
    import resource
    import signal

    from learig.errors import EvidenceError
    from learig.rig.api import Rig

    rig = Rig(RigConfig(clock="realtime", rig_id="pump-full", telemetry=False))
    rig.start(record_frames=True)
    limits = resource.getrlimit(resource.RLIMIT_FSIZE)
    old = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # the write fails, with EFBIG
    writer, ev = _evidence_of(rig, tmp_path / "big.mcap")
    try:
        resource.setrlimit(resource.RLIMIT_FSIZE, (200_000, limits[1]))
        rig.set_background(ev.background)
        rig.set_mode("active")
        rig.advance(0.5)
        # The file reaches its limit as fast as the loop's idle time lets the pump write
        # (on a loaded machine, more slowly): run on until the background work met it.
        ran = [500]

        def more():
            rig.advance(0.1)
            ran[0] += 100

        assert run_until(lambda: rig.loop.clock.background is None, more, 60)  # detached
        assert rig.timing()["cycles"] == ran[0]  # the loop ran on, every cycle asked for
        with pytest.raises(EvidenceError, match=r"big\.mcap.*File too large"):
            ev.pump()
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, limits)
        signal.signal(signal.SIGXFSZ, old)
        writer.close()  # failed: it writes nothing more
        rig.stop()


def test_wrong_limit_fails_with_the_measurement_named(runs):
    o = runs["fail"]
    assert o.report.verdict is Verdict.FAIL and o.exit_status == 1
    summary = json.loads(o.report.summary.read_text())
    failed = [c["name"] for c in summary["checks"] if c["outcome"] == "FAIL"]
    assert failed == ["accel_ratio"]
    root = ET.parse(o.report.junit).getroot()
    cases = {tc.get("name"): tc for tc in root.iter("testcase")}
    assert cases["accel_ratio"].find("failure") is not None
    assert cases["force_peak"].find("failure") is None


def test_report_rebuilt_from_evidence_gives_the_same_verdicts(runs, tmp_path):
    o = runs["fail"]
    r = learig("report", str(o.evidence), "--out", str(tmp_path))
    assert r.returncode == 1, r.stderr
    again = json.loads((tmp_path / "summary.json").read_text())
    first = json.loads(o.report.summary.read_text())
    assert again["verdict"] == first["verdict"] == "FAIL"
    assert [(c["name"], c["outcome"], c["value"]) for c in again["checks"]] == \
        [(c["name"], c["outcome"], c["value"]) for c in first["checks"]]


@pytest.mark.parametrize(
    ("text", "line", "field", "reason"),
    [
        ("name: x\nsteps:\n  - mode: passive\n  - fly: 3\n", 4, "steps[1].fly",
         "unknown step kind"),
        ("name: x\nsteps:\n  - settle: -1\n", 3, "steps[0].settle", "positive"),
        ("name: x\nsteps:\n  - measure:\n      name: m\n      duration: 1\n      checks:\n"
         "        - {name: a, signal: nope, stat: rms}\n", 7, "checks[0].signal",
         "unknown signal"),
        ("name: x\nsteps:\n  - measure:\n      name: m\n      duration: 1\n      checks:\n"
         "        - {name: a, signal: x1_FL, stat: median}\n", 7, "checks[0].stat",
         "unknown statistic"),
        ("name: x\nsteps:\n  - measure:\n      name: m\n      duration: 1\n      checks:\n"
         "        - {name: a, signal: x1_FL, stat: rms, relative_to: later}\n", None,
         "checks[0]", "not an earlier measurement"),
        ("name: x\nrig: {model: four_corner}\nsteps:\n  - step_steer: {speed: 20, steer_deg: 2}\n",
         None, "steps[0].step_steer", "full_vehicle"),
        ("name: x\nsteps: [mode: passive\n", 3, "", "not valid YAML"),
        ("steps:\n  - mode: passive\n", 1, "name", "missing"),
        ("name: x\nname: y\nsteps:\n  - mode: passive\n", 2, "name", "duplicate key"),
        ("name: x\nsteps:\n  - measure:\n      name: m\n      duration: 1\n      checks:\n"
         "        - {name: a, signal: x1_FL, stat: rms, limits: {at_most: big}}\n", 7,
         "limits", "not a number"),
    ],
)
def test_malformed_sequence_names_file_line_field_reason(tmp_path, text, line, field, reason):
    path = _write(tmp_path, text, "bad.yaml")
    with pytest.raises(SequenceError) as exc:
        load_sequence(path)
    msg = str(exc.value)
    assert "bad.yaml" in msg and field in msg and reason in msg, msg
    if line is not None:
        assert exc.value.line == line, msg


def test_learig_run_on_a_malformed_file_is_an_error_and_runs_nothing(tmp_path):
    path = _write(tmp_path, "name: x\nsteps:\n  - mode: sideways\n", "bad.yaml")
    out = tmp_path / "out"
    r = learig("run", str(path), "--out", str(out))
    assert r.returncode == 2
    assert f"{path}:3" in r.stderr and "steps[0].mode" in r.stderr
    assert not out.exists()


def test_rig_fault_is_an_error_never_a_pass(tmp_path):
    # An external DUT that is not there: the demand stream never starts.
    seq = Sequence("no_dut", [ModeStep("active"), MeasureStep(
        "m", 1.0, (parse_check({"name": "peak", "signal": "force_FL", "stat": "peak",
                                "limits": {"at_most": 5000}}, "c", "<py>", 0),))])
    o = run_sequence(seq, tmp_path, RigConfig(dut="external", rig_id="nodut"), progress=False)
    assert o.report.verdict is Verdict.ERROR and o.exit_status == 2
    assert "demand_timeout" in (o.result.error or "")


def test_python_api_sequence(tmp_path):
    check = parse_check({"name": "passive_x2", "signal": "x2_*", "stat": "peak",
                         "limits": {"at_most": 0.065}}, "c", "<py>", 0)
    seq = Sequence("scripted", [ModeStep("passive"), SettleStep(0.5),
                                MeasureStep("m", 1.0, (check,))], road={"class": "C",
                                                                      "length": 200, "seed": 2})
    assert seq.duration == pytest.approx(1.5)
    o = run_sequence(seq, tmp_path, RigConfig(rig_id="api"), progress=False)
    assert o.report.verdict is Verdict.PASS
    assert o.result.checks()[0].name == "passive_x2"


def test_library_loads_and_lists(tmp_path):
    seqs = library()
    assert {s.name for s in seqs} >= {"ride_b_road_22", "ride_full_vehicle", "step_steer_20",
                                      "bump", "sine_sweep"}
    assert len(library_files()) == len(seqs)
    r = learig("sequences")
    lines = r.stdout.strip().splitlines()
    assert len(lines) == len(seqs)
    for line, s in zip(lines, sorted(seqs, key=lambda s: s.name), strict=True):
        assert line.split()[0] == s.name and f"{s.duration:.1f} s" in line
    assert find("bump").name == "bump"
    with pytest.raises(SequenceError, match="library: "):
        find("no_such_sequence")
