"""A calibration routine's small report: one self-contained HTML page with SVG plots.

Hand-made SVG (no plotting library): a line or point plot of a few series on
linear axes, and a table of figures. The page embeds the record's provenance
so it reads on its own; the record file is the source of truth.
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from learig.calibration.records import CalibrationRecord

_COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b")
#: Most points drawn per line / per point series (longer ones are decimated: page size).
MAX_POINTS = 1500
MAX_MARKERS = 400


@dataclass(frozen=True)
class Series:
    """One series of a plot.

    Attributes
    ----------
    x, y : array_like
        Data, in the axis units.
    label : str
        Legend text.
    points : bool
        Draw points instead of a line.
    """

    x: Any
    y: Any
    label: str
    points: bool = False


def _ticks(lo: float, hi: float, n: int = 5) -> list[float]:
    span = hi - lo
    step = 10 ** math.floor(math.log10(span / n))
    for m in (1, 2, 5, 10):
        if span / (m * step) <= n:
            step *= m
            break
    start = math.ceil(lo / step) * step
    return [start + i * step for i in range(int((hi - start) / step + 1e-9) + 1)]


def svg_plot(series: Sequence[Series], *, title: str, xlabel: str, ylabel: str,
             width: int = 640, height: int = 360) -> str:
    """An SVG plot of ``series`` (lines or points) with axes, ticks and a legend."""
    left, right, top, bottom = 70, 20, 30, 45
    xs = [np.asarray(s.x, dtype=float) for s in series]
    ys = [np.asarray(s.y, dtype=float) for s in series]
    allx = np.concatenate([x[np.isfinite(x)] for x in xs]) if xs else np.zeros(1)
    ally = np.concatenate([y[np.isfinite(y)] for y in ys]) if ys else np.zeros(1)
    x0, x1 = (float(allx.min()), float(allx.max())) if allx.size else (0.0, 1.0)
    y0, y1 = (float(ally.min()), float(ally.max())) if ally.size else (0.0, 1.0)
    if x1 <= x0:
        x0, x1 = x0 - 1.0, x1 + 1.0
    if y1 <= y0:
        y0, y1 = y0 - 1.0, y1 + 1.0
    pad = 0.05 * (y1 - y0)
    y0, y1 = y0 - pad, y1 + pad
    pw, ph = width - left - right, height - top - bottom

    def px(v: np.ndarray | float) -> Any:
        return left + (np.asarray(v) - x0) / (x1 - x0) * pw

    def py(v: np.ndarray | float) -> Any:
        return top + (1.0 - (np.asarray(v) - y0) / (y1 - y0)) * ph

    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
           f'font-family="sans-serif" font-size="11">',
           f'<text x="{width / 2}" y="16" text-anchor="middle" font-size="13">'
           f'{html.escape(title)}</text>',
           f'<rect x="{left}" y="{top}" width="{pw}" height="{ph}" fill="none" stroke="#888"/>']
    for t in _ticks(x0, x1):
        X = float(px(t))
        out.append(f'<line x1="{X:.1f}" y1="{top + ph}" x2="{X:.1f}" y2="{top + ph + 4}" '
                   'stroke="#888"/>')
        out.append(f'<text x="{X:.1f}" y="{top + ph + 16}" text-anchor="middle">{t:g}</text>')
    for t in _ticks(y0, y1):
        Y = float(py(t))
        out.append(f'<line x1="{left - 4}" y1="{Y:.1f}" x2="{left + pw}" y2="{Y:.1f}" '
                   'stroke="#eee"/>')
        out.append(f'<text x="{left - 6}" y="{Y + 4:.1f}" text-anchor="end">{t:.4g}</text>')
    out.append(f'<text x="{left + pw / 2}" y="{height - 8}" text-anchor="middle">'
               f'{html.escape(xlabel)}</text>')
    out.append(f'<text x="14" y="{top + ph / 2}" text-anchor="middle" '
               f'transform="rotate(-90 14 {top + ph / 2})">{html.escape(ylabel)}</text>')
    for i, (s, x, y) in enumerate(zip(series, xs, ys, strict=True)):
        c = _COLOURS[i % len(_COLOURS)]
        keep = np.isfinite(x) & np.isfinite(y)
        x, y = x[keep], y[keep]
        most = MAX_MARKERS if s.points else MAX_POINTS
        if x.size > most:
            idx = np.linspace(0, x.size - 1, most).astype(int)
            x, y = x[idx], y[idx]
        X, Y = px(x), py(y)
        if s.points:
            out += [f'<circle cx="{a:.1f}" cy="{b:.1f}" r="2" fill="{c}"/>'
                    for a, b in zip(X, Y, strict=True)]
        elif x.size:
            pts = " ".join(f"{a:.1f},{b:.1f}" for a, b in zip(X, Y, strict=True))
            out.append(f'<polyline points="{pts}" fill="none" stroke="{c}" stroke-width="1.2"/>')
        out.append(f'<text x="{left + 8}" y="{top + 14 + 13 * i}" fill="{c}">'
                   f'{html.escape(s.label)}</text>')
    out.append("</svg>")
    return "\n".join(out)


def table(rows: Sequence[Sequence[Any]], header: Sequence[str]) -> str:
    """An HTML table (numbers printed with 6 significant digits)."""

    def cell(v: Any) -> str:
        return html.escape(f"{v:.6g}" if isinstance(v, float) else str(v))

    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{cell(v)}</td>" for v in r) + "</tr>" for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def write_report(path: str | Path, title: str, record: CalibrationRecord,
                 blocks: Sequence[str], notes: Sequence[str] = ()) -> Path:
    """Write the report page: title, provenance, notes, then ``blocks`` (SVG/HTML).

    Parameters
    ----------
    path : path
        The ``.html`` file.
    title : str
        Page title.
    record : CalibrationRecord
        Its provenance heads the page.
    blocks : sequence of str
        SVG plots and tables, in order.
    notes : sequence of str
        Short paragraphs (plain text).
    """
    prov: Mapping[str, Any] = {
        "routine": record.routine, "rig": record.rig_id, "created": record.created,
        "valid until": record.valid_until or "no expiry",
        "learig": record.software_version, "data": record.data,
        "data SHA-256": record.data_sha256, "content SHA-256": record.content_sha256,
    }
    page = ["<!DOCTYPE html>", "<html><head><meta charset='utf-8'>",
            f"<title>{html.escape(title)}</title>",
            "<style>body{font-family:sans-serif;max-width:60em;margin:1em auto}"
            "td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}"
            "table{border-collapse:collapse;margin:0.5em 0}</style></head><body>",
            f"<h1>{html.escape(title)}</h1>",
            table([(k, v) for k, v in prov.items()], ("provenance", "")),
            *(f"<p>{html.escape(n)}</p>" for n in notes),
            *blocks, "</body></html>"]
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text("\n".join(page), encoding="utf-8")
    return p
