"""Reports from the evidence file alone: report.html, summary.json and junit.xml.

:func:`write_reports` is what ``learig report EVIDENCE.mcap --out DIR`` runs and
what the run itself calls after closing its evidence, so both give the same
verdicts. Verdicts come from :mod:`learig.logs.results` (the run result is
re-judged from its recorded values and limits); this module only lays them out.
A truncated file is ``INCOMPLETE``, never ``PASS``. Plots use whatever channels
exist and skip missing ones.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from collections.abc import Iterable
from dataclasses import dataclass
from datetime import UTC, datetime
from html import escape
from pathlib import Path
from typing import Any

import numpy as np

from learig.errors import EvidenceError
from learig.logs import plots
from learig.logs import schemas as sch
from learig.logs.reader import EvidenceReader
from learig.logs.results import EXIT_STATUS, Measurement, Outcome, RigHealth, RunResult, Verdict
from learig.logs.writer import json_safe

SUMMARY_SCHEMA = "learig.summary/1"
#: Most time-series charts per report.
MAX_SERIES_CHARTS = 8
_COLOURS = {"PASS": "#1e8449", "MARGINAL": "#b9770e", "FAIL": "#c0392b", "ERROR": "#7d3c98",
            "INCOMPLETE": "#7d3c98"}


@dataclass(frozen=True)
class Report:
    """What :func:`write_reports` wrote.

    Attributes
    ----------
    verdict : Verdict
        The run verdict from the evidence alone.
    exit_status : int
        0 PASS, 1 FAIL, 2 ERROR or INCOMPLETE.
    html, summary, junit : Path
        The files written.
    """

    verdict: Verdict
    exit_status: int
    html: Path
    summary: Path
    junit: Path


# ----------------------------------------------------------------- summary
def _check_dict(m: Measurement) -> dict[str, Any]:
    v = m.value
    return {"step": m.step, "name": m.name,
            "value": v if v is None or math.isfinite(v) else None, "unit": m.unit,
            "limits": m.limits, "validator": m.validator.as_dict(),
            "outcome": str(m.outcome), "error": m.error, "description": m.description}


def summarize(ev: EvidenceReader, result: RunResult | None = None) -> dict[str, Any]:
    """The ``summary.json`` object: verdict, every check, rig health, identity, hash.

    Parameters
    ----------
    ev : EvidenceReader
        The evidence.
    result : RunResult, optional
        The run result (default: :meth:`EvidenceReader.run_result`).
    """
    res = result or ev.run_result()
    verdict = res.verdict_for(ev.complete)
    checks = res.checks()
    counts = {o.value: 0 for o in Outcome}
    for c in checks:
        counts[str(c.outcome)] += 1
    return {
        "schema": SUMMARY_SCHEMA,
        "sequence": res.sequence, "run_id": res.run_id, "started_utc": res.started_utc,
        "duration_s": res.duration_s,
        "verdict": str(verdict), "exit_status": EXIT_STATUS[verdict],
        "recorded_verdict": ev.recorded_verdict,
        "complete": ev.complete, "incomplete_reason": ev.incomplete_reason,
        "finished": res.finished, "error": res.error,
        "counts": counts,
        "steps": [{"name": s.name, "kind": s.kind, "start_s": s.start_s, "end_s": s.end_s,
                   "outcome": str(s.outcome), "error": s.error} for s in res.steps],
        "checks": [_check_dict(c) for c in checks],
        "rig_health": ({**res.rig_health.as_dict(), "ok": res.rig_health.ok}
                       if res.rig_health is not None else None),
        "info": res.info,
        "evidence": {"file": ev.path.name, "sha256": ev.sha256, "size_bytes": ev.size_bytes,
                     "chunks": ev.chunks, "last_log_time_s": _t_s(ev.last_log_time_ns),
                     "messages": {t: ev.count(t) for t in ev.topics()},
                     "attachments": sorted(ev.attachments)},
        "software": ev.identity,
    }


def _t_s(t_ns: int | None) -> float | None:
    return None if t_ns is None else t_ns * 1e-9


# ------------------------------------------------------------------- junit
def junit_xml(summary: dict[str, Any]) -> str:
    """JUnit XML: one testsuite per run, one testcase per check.

    FAIL checks carry a ``<failure>``, ERROR checks an ``<error>``; an
    incomplete run or a run-level error adds a ``run`` testcase with an
    ``<error>``; a step that erred without measurements adds one for the step.

    Parameters
    ----------
    summary : dict
        The :func:`summarize` object.
    """
    seq = summary["sequence"]
    cases: list[ET.Element] = []

    def case(classname: str, name: str, outcome: str, message: str, text: str) -> None:
        tc = ET.Element("testcase", classname=classname, name=name, time="0")
        if outcome == "FAIL":
            ET.SubElement(tc, "failure", message=message, type="FAIL").text = text
        elif outcome in ("ERROR", "INCOMPLETE"):
            ET.SubElement(tc, "error", message=message, type=outcome).text = text
        elif outcome == "MARGINAL":
            ET.SubElement(tc, "system-out").text = f"MARGINAL: {message}"
        cases.append(tc)

    for c in summary["checks"]:
        value = "not measured" if c["value"] is None else f"{c['value']:.6g} {c['unit']}"
        msg = c["error"] or f"{value}; limits {c['limits']}"
        case(f"learig.{seq}.{c['step'] or 'run'}", c["name"], c["outcome"], msg,
             f"{c['name']} = {value}\nlimits: {c['limits']}\noutcome: {c['outcome']}")
    measured_steps = {c["step"] for c in summary["checks"]}
    for s in summary["steps"]:
        if s["error"] and s["name"] not in measured_steps:
            case(f"learig.{seq}", s["name"], "ERROR", s["error"], s["error"])
    if not summary["complete"] or not summary["finished"] or summary["error"]:
        why = summary["error"] or summary["incomplete_reason"] or "the run did not finish"
        case(f"learig.{seq}", "run", "ERROR" if summary["error"] else "INCOMPLETE", why, why)

    n_fail = sum(1 for tc in cases if tc.find("failure") is not None)
    n_err = sum(1 for tc in cases if tc.find("error") is not None)
    root = ET.Element("testsuites", name="learig", tests=str(len(cases)),
                      failures=str(n_fail), errors=str(n_err))
    suite = ET.SubElement(root, "testsuite", name=seq, tests=str(len(cases)),
                          failures=str(n_fail), errors=str(n_err), skipped="0",
                          time=f"{summary['duration_s']:.3f}",
                          timestamp=summary["started_utc"] or "")
    props = ET.SubElement(suite, "properties")
    for k, v in (("verdict", summary["verdict"]),
                 ("evidence_sha256", summary["evidence"]["sha256"]),
                 ("git_sha", summary["software"].get("git_sha", "unknown")),
                 ("learig_version", summary["software"].get("learig_version", "")),
                 ("complete", str(summary["complete"]).lower())):
        ET.SubElement(props, "property", name=k, value=str(v))
    suite.extend(cases)
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


# -------------------------------------------------------------------- html
_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,sans-serif;margin:24px;color:#222;
max-width:1100px}
h1{font-size:22px;margin:0 0 8px} h2{font-size:17px;margin:28px 0 8px;border-bottom:1px solid #ddd}
.verdict{display:inline-block;padding:6px 16px;border-radius:4px;color:#fff;font-weight:bold;
font-size:20px} table{border-collapse:collapse;margin:6px 0;font-size:13px}
td,th{border:1px solid #ccc;padding:3px 8px;text-align:left;vertical-align:middle}
th{background:#f2f2f2} td.num{text-align:right;font-variant-numeric:tabular-nums}
td.o{color:#fff;font-weight:bold;text-align:center} .mono{font-family:ui-monospace,monospace;
font-size:12px;word-break:break-all} .note{color:#555;font-size:13px} figure{margin:8px 0}
"""


def _outcome_cell(o: str) -> str:
    return f'<td class="o" style="background:{_COLOURS.get(o, "#555")}">{escape(o)}</td>'


def _table(rows: Iterable[tuple[str, str]], cls: str = "") -> str:
    body = "".join(f"<tr><th>{escape(k)}</th><td class='{cls}'>{escape(v)}</td></tr>"
                   for k, v in rows)
    return f"<table>{body}</table>"


def _verdict_table(res: RunResult) -> str:
    rows = []
    for m in res.checks():
        lo, hi = m.validator.bounds()
        mlo, mhi = m.validator.marginal_bounds()
        bar = "" if m.validator.kind == "record_only" else plots.limit_bar(m.value, lo, hi, mlo,
                                                                             mhi)
        value = "—" if m.value is None else f"{m.value:.6g}"
        rows.append(f"<tr><td>{escape(m.step)}</td><td>{escape(m.name)}</td>"
                    f"<td class='num'>{value}</td><td>{escape(m.unit)}</td>"
                    f"<td>{escape(m.limits)}</td><td>{bar}</td>{_outcome_cell(str(m.outcome))}"
                    f"<td>{escape(m.error or m.description)}</td></tr>")
    return ('<table id="verdict-table"><thead><tr><th>step</th><th>check</th><th>value</th>'
            "<th>unit</th><th>limits</th><th>against limits</th><th>outcome</th><th>note</th>"
            "</tr></thead><tbody>" + "".join(rows) + "</tbody></table>")


def _bands(res: RunResult, ev: EvidenceReader) -> list[plots.Band]:
    bands = [plots.Band(s.name, s.start_s, s.end_s) for s in res.steps if s.end_s > s.start_s]
    if bands:
        return bands
    starts: dict[str, float] = {}
    for _, e in ev.messages(sch.TOPIC_EVENTS):  # a killed run has events but no result
        if e.get("kind") == "step_start":
            starts[e.get("step", "")] = float(e["t_s"])
        elif e.get("kind") == "step_end" and e.get("step", "") in starts:
            bands.append(plots.Band(e["step"], starts.pop(e["step"]), float(e["t_s"])))
    end = (ev.last_log_time_ns or 0) * 1e-9
    bands += [plots.Band(f"{name} (unfinished)", t0, end) for name, t0 in starts.items()
              if end > t0]
    return bands


def _record_topics(ev: EvidenceReader) -> list[str]:
    return [t for t, c in ev.channels.items() if c.schema_name.startswith("learig.Record")]


def _numeric_fields(ev: EvidenceReader, topic: str) -> list[str]:
    props = ev.channels[topic].schema.get("properties", {})
    return [k for k, v in props.items() if "number" in str(v.get("type", ""))]


def _plots(ev: EvidenceReader, res: RunResult) -> list[str]:
    figs: list[str] = []
    bands = _bands(res, ev)
    charts = 0
    roll: list[plots.Series] = []
    force_sets: list[tuple[str, np.ndarray, np.ndarray]] = []
    for topic in _record_topics(ev):
        if not ev.count(topic):
            continue
        fields = _numeric_fields(ev, topic)
        chosen = [f for f in ev.channels[topic].metadata.get("learig.plot", "").split(",") if f]
        chosen = chosen or fields[:4]
        for f in fields:
            t, y = ev.series(topic, f)
            if "roll" in f.lower():
                roll.append(plots.Series(f"{topic} {f}", t, y))
            if "force" in f.lower():
                force_sets.append((f"{topic} {f}", t, y))
            if f in chosen and charts < MAX_SERIES_CHARTS:
                charts += 1
                figs.append(plots.line_chart([plots.Series(f, t, y)], f"{topic}: {f}",
                                             "time, s", f, bands))
                if len(bands) >= 2:  # passive vs active: each step from its own start
                    figs.append(plots.line_chart(
                        [plots.Series(b.label, t[(t >= b.x0) & (t <= b.x1)] - b.x0,
                                      y[(t >= b.x0) & (t <= b.x1)]) for b in bands],
                        f"{f} by step (each from its step start)", "time in step, s", f))
    if ev.count(sch.TOPIC_DRIVE):
        by_corner: dict[str, list[tuple[float, float]]] = {}
        for t, d in ev.messages(sch.TOPIC_DRIVE):
            if isinstance(d.get("force_N"), int | float):
                by_corner.setdefault(str(d.get("corner", "?")), []).append((t * 1e-9, d["force_N"]))
        for corner, pts in by_corner.items():
            a = np.asarray(pts, float)
            force_sets.append((f"drive {corner} force_N", a[:, 0], a[:, 1]))
    if roll:
        figs.append(plots.line_chart(roll, "Roll response", "time, s", "roll", bands))
    if force_sets:
        figs.append(_force_distribution(force_sets, bands))
    for name, msg in _last_timing(ev).items():
        figs.append(plots.bar_chart(
            msg["bin_edges"], msg["counts"], f"Rig timing: {name} ({msg.get('count', '?')} samples,"
            f" max {msg.get('max', '?')} {msg['unit']})", f"{name}, {msg['unit']}", "cycles",
            marker=msg.get("budget"), marker_label="budget"))
    return figs


def _force_distribution(sets: list[tuple[str, np.ndarray, np.ndarray]],
                        bands: list[plots.Band]) -> str:
    """Force-level distribution (the paper's Figure 5): share of time per |F| bin."""
    groups: list[tuple[str, np.ndarray]] = []
    for label, t, y in sets:
        if len(bands) >= 2 and len(sets) <= 2:
            groups += [(f"{label} [{b.label}]", y[(t >= b.x0) & (t <= b.x1)]) for b in bands]
        else:
            groups.append((label, y))
    groups = [(lab, np.abs(v[np.isfinite(v)])) for lab, v in groups]
    groups = [(lab, v) for lab, v in groups if v.size][:8]
    if not groups:
        return plots.step_histogram(np.array([0.0]), [], "Force-level distribution", "", "")
    top = max(float(v.max()) for _, v in groups) or 1.0
    edges = np.linspace(0.0, top, 41)
    hists = [(lab, np.histogram(v, edges)[0] / v.size * 100.0) for lab, v in groups]
    return plots.step_histogram(edges, hists, "Force-level distribution (cf. paper Fig. 5)",
                                "|force|, N", "share of samples, %")


def _last_timing(ev: EvidenceReader) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for _, m in ev.messages(sch.TOPIC_TIMING):
        out[str(m.get("name", "?"))] = m
    return out


def _health_rows(rh: RigHealth | None) -> list[tuple[str, str]]:
    if rh is None:
        return [("timing contract", "not recorded: the run did not write its result")]
    return [("clock", rh.clock), ("cycles", str(rh.cycles)),
            ("overruns", f"{rh.overruns} (budget {rh.overrun_budget})"),
            ("dropped samples", str(rh.dropped_samples)),
            ("unexpected CAN timeouts", str(rh.unexpected_can_timeouts)),
            ("max wake latency", "—" if rh.max_wake_latency_us is None
             else f"{rh.max_wake_latency_us:.1f} µs"),
            ("max compute", "—" if rh.max_compute_us is None else f"{rh.max_compute_us:.1f} µs"),
            ("timing contract", "kept" if rh.ok else "BROKEN — the run cannot pass")]


def render_html(ev: EvidenceReader, summary: dict[str, Any],
                result: RunResult | None = None) -> str:
    """The self-contained report page (inline CSS and SVG, no external resources).

    Parameters
    ----------
    ev : EvidenceReader
        The evidence (for plots, events and attachments).
    summary : dict
        The :func:`summarize` object (verdicts, identity, hash).
    result : RunResult, optional
        The run result (default: :meth:`EvidenceReader.run_result`).
    """
    res = result or ev.run_result()
    v = summary["verdict"]
    head = [("sequence", res.sequence), ("run id", res.run_id or "—"),
            ("started (UTC)", res.started_utc or "—"), ("duration", f"{res.duration_s:.3f} s"),
            ("evidence complete", "yes" if ev.complete else f"NO — {ev.incomplete_reason}"),
            ("recorded verdict", summary["recorded_verdict"] or "— (no result recorded)")]
    if res.error:
        head.append(("run error", res.error))
    health = _health_rows(res.rig_health)
    ident = sorted(summary["software"].items())
    evid = [("file", ev.path.name), ("SHA-256", ev.sha256), ("size", f"{ev.size_bytes} bytes"),
            ("chunks", str(ev.chunks)), ("MCAP library", ev.library)]
    channels = "".join(f"<tr><td>{escape(t)}</td><td>{escape(c.schema_name)}</td>"
                       f"<td class='num'>{ev.count(t)}</td></tr>" for t, c in ev.channels.items())
    atts = "".join(f"<tr><td>{escape(a.name)}</td><td>{escape(a.media_type)}</td>"
                   f"<td class='num'>{len(a.data)}</td></tr>" for a in ev.attachments.values())
    events = ev.messages(sch.TOPIC_EVENTS)
    ev_rows = "".join(f"<tr><td class='num'>{e.get('t_s', t * 1e-9):.3f}</td>"
                      f"<td>{escape(str(e.get('kind', '')))}</td>"
                      f"<td>{escape(str(e.get('step', '')))}</td>"
                      f"<td>{escape(str(e.get('message', '')))}</td></tr>"
                      for t, e in events[:300])
    more = f"<p class='note'>… {len(events) - 300} more events</p>" if len(events) > 300 else ""
    figs = "".join(f"<figure>{f}</figure>" for f in _plots(ev, res))
    counts = ", ".join(f"{n} {k}" for k, n in summary["counts"].items() if n)
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>learig report: {escape(res.sequence)} — {escape(v)}</title>
<style>{_CSS}</style></head><body>
<h1>learig acceptance report: {escape(res.sequence)}</h1>
<p><span class="verdict" id="verdict"
 style="background:{_COLOURS.get(v, '#555')}">{escape(v)}</span>
&nbsp; <span class="note">{escape(counts)}</span></p>
{_table(head)}
<h2>Verdicts</h2>
{_verdict_table(res)}
<h2>Rig health</h2>
{_table(health)}
<h2>Plots</h2>
{figs or "<p class='note'>No plottable channels in the evidence.</p>"}
<h2>Sequence events</h2>
<table><tr><th>t, s</th><th>kind</th><th>step</th><th>message</th></tr>{ev_rows}</table>{more}
<h2>Evidence</h2>
{_table(evid, "mono")}
<table><tr><th>topic</th><th>schema</th><th>messages</th></tr>{channels}</table>
<h3>Attachments</h3>
<table><tr><th>name</th><th>type</th><th>bytes</th></tr>{atts}</table>
<h2>Software identity</h2>
{_table(ident, "mono")}
<p class="note">Rebuilt from the evidence file alone by <code>learig report</code>
({escape(datetime.now(UTC).strftime('%Y-%m-%d %H:%M:%SZ'))}).</p>
</body></html>
"""


# ------------------------------------------------------------------- entry
def write_reports(evidence: str | Path, out_dir: str | Path) -> Report:
    """Rebuild ``out_dir``/report.html, summary.json and junit.xml from ``evidence``.

    Parameters
    ----------
    evidence : str or Path
        The MCAP evidence file.
    out_dir : str or Path
        Output folder (created if missing).

    Returns
    -------
    Report
        The verdict, exit status and file paths.

    Raises
    ------
    EvidenceError
        If the evidence is unreadable or corrupt, or the folder cannot be written.
    """
    ev = EvidenceReader(evidence)
    res = ev.run_result()
    summary = summarize(ev, res)
    out = Path(out_dir)
    paths = (out / "report.html", out / "summary.json", out / "junit.xml")
    try:
        out.mkdir(parents=True, exist_ok=True)
        paths[1].write_text(json.dumps(json_safe(summary), indent=2, allow_nan=False) + "\n")
        paths[2].write_text(junit_xml(summary))
        paths[0].write_text(render_html(ev, summary, res))
    except OSError as err:
        raise EvidenceError(out, "", f"cannot write the report: {err.strerror or err}") from err
    verdict = Verdict(summary["verdict"])
    return Report(verdict, EXIT_STATUS[verdict], *paths)
