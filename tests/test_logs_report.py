"""Reports from the evidence alone: `learig report`, summary.json, JUnit, HTML in Chromium."""

from __future__ import annotations

import json
import shutil
import struct
import subprocess
import sys
import xml.etree.ElementTree as ET
import zlib
from pathlib import Path

import pytest

from learig.logs.example import write_example
from learig.logs.reader import EvidenceReader
from learig.logs.report import write_reports
from learig.logs.results import Measurement, RunResult, Verdict, at_most, step_from
from learig.logs.writer import EvidenceWriter

CHROMIUM = next((p for p in ("/usr/bin/chromium", shutil.which("chromium") or "",
                             shutil.which("chromium-browser") or "") if p and Path(p).exists()),
                None)


def learig_report(evidence: Path, out: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "learig", "report", str(evidence), "--out",
                           str(out)], capture_output=True, text=True, timeout=120)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Example runs that PASS, FAIL (a deliberately low limit) and ERROR (rig overruns)."""
    base = tmp_path_factory.mktemp("runs")
    out = {}
    for name, kw in (("pass", {}), ("fail", {"peak_limit_N": 300.0}), ("error", {"overruns": 4})):
        path = base / name / "evidence.mcap"
        path.parent.mkdir()
        out[name] = (path, write_example(path, step_s=1.0, **kw))
    return out


@pytest.mark.parametrize("name,verdict,code", [("pass", "PASS", 0), ("fail", "FAIL", 1),
                                               ("error", "ERROR", 2)])
def test_learig_report_gives_the_runs_verdicts(runs, tmp_path, name, verdict, code):
    path, result = runs[name]
    proc = learig_report(path, tmp_path)
    assert proc.returncode == code, proc.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["verdict"] == str(result.verdict) == verdict
    assert summary["recorded_verdict"] == verdict and summary["complete"] is True
    assert [(c["step"], c["name"], c["outcome"]) for c in summary["checks"]] == [
        (m.step, m.name, str(m.outcome)) for m in result.checks()]
    assert summary["evidence"]["sha256"] == EvidenceReader(path).sha256
    assert summary["software"]["git_sha"]
    # The run writes its reports through the same function: identical verdicts.
    rep = write_reports(path, tmp_path / "inproc")
    again = json.loads(rep.summary.read_text())
    assert again["verdict"] == summary["verdict"] and again["checks"] == summary["checks"]


def test_junit_has_one_testcase_per_check(runs, tmp_path):
    for name, (path, result) in runs.items():
        rep = write_reports(path, tmp_path / name)
        root = ET.parse(rep.junit).getroot()
        suites = root.findall("testsuite")
        assert len(suites) == 1 and suites[0].get("name") == "example"
        cases = suites[0].findall("testcase")
        assert [c.get("name") for c in cases] == [m.name for m in result.checks()]
        failed = [c.get("name") for c in cases if c.find("failure") is not None]
        erred = [c.get("name") for c in cases if c.find("error") is not None]
        assert failed == (["force_peak"] if name == "fail" else [])
        assert erred == (["rig.overruns"] if name == "error" else [])
        assert suites[0].get("tests") == str(len(cases))
        assert suites[0].get("failures") == str(len(failed))


def test_missing_channels_are_skipped(tmp_path):
    path = tmp_path / "bare.mcap"
    result = RunResult("bare", (step_from("only", [Measurement("x", "N", at_most(1.0), 0.5)]),))
    with EvidenceWriter(path) as ev:
        ev.write_result(result)
    rep = write_reports(path, tmp_path / "out")
    assert rep.verdict is Verdict.PASS
    assert "No plottable channels" in rep.html.read_text()


def _png_is_not_blank(png: Path) -> bool:
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, idat = 8, b""
    while pos < len(data):
        n, kind = struct.unpack(">I4s", data[pos:pos + 8])
        if kind == b"IDAT":
            idat += data[pos + 8:pos + 8 + n]
        pos += 12 + n
    pixels = zlib.decompress(idat)
    return len(set(pixels[: 2_000_000])) > 16


def test_report_renders_in_headless_chromium(runs, tmp_path):
    assert CHROMIUM is not None, "Debian's chromium is needed (scripts/test installs it)"
    path, result = runs["fail"]
    rep = write_reports(path, tmp_path / "report")
    html = rep.html.resolve()
    text = html.read_text()
    assert "<link" not in text and "<script" not in text and "http://" not in text.replace(
        "http://www.w3.org/2000/svg", "")  # self-contained
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
             "--disable-component-update", "--disable-sync", "--no-first-run",
             f"--user-data-dir={tmp_path / 'profile'}"]
    png = tmp_path / "shot.png"
    subprocess.run([CHROMIUM, *flags, f"--screenshot={png}", "--window-size=1280,2000",
                    f"file://{html}"], capture_output=True, timeout=120, check=True)
    assert png.exists() and png.stat().st_size > 10_000
    assert _png_is_not_blank(png)
    dom = subprocess.run([CHROMIUM, *flags, "--dump-dom", f"file://{html}"],
                         capture_output=True, text=True, timeout=120, check=True).stdout
    assert '<table id="verdict-table">' in dom
    table = dom[dom.index('<table id="verdict-table">'):]
    table = table[:table.index("</table>")]
    assert table.count("<tr>") == 1 + len(result.checks())  # header + one row per check
    assert "force_peak" in table and ">FAIL<" in table
    assert 'id="verdict"' in dom and "<svg" in dom


def test_learig_report_on_a_bad_file_is_a_clear_error(tmp_path):
    bad = tmp_path / "run.mcap"
    bad.write_text("not evidence")
    proc = learig_report(bad, tmp_path / "out")
    assert proc.returncode == 2
    assert f"{bad}: not an MCAP file" in proc.stderr
