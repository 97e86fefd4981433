"""Hand-made inline SVG charts for the self-contained HTML report.

No plotting library: line charts (min/max decimated so long runs stay small),
step histograms and bar charts, each a standalone ``<svg>`` string. Charts
draw data only; no verdict logic lives here.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from html import escape

import numpy as np

#: Series colours (colour-blind friendly, Okabe-Ito).
PALETTE = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000",
           "#F0E442")
W, H = 760, 260
_L, _R, _T, _B = 64, 16, 28, 40  # margins, px


@dataclass(frozen=True)
class Series:
    """One line of a chart.

    Attributes
    ----------
    label : str
        Legend text.
    x, y : ndarray
        Coordinates (NaN breaks are dropped).
    """

    label: str
    x: np.ndarray
    y: np.ndarray


@dataclass(frozen=True)
class Band:
    """A shaded x interval (a sequence step) with a label.

    Attributes
    ----------
    label : str
        Text at the top of the band.
    x0, x1 : float
        Interval, in x units.
    """

    label: str
    x0: float
    x1: float


def decimate(x: np.ndarray, y: np.ndarray, buckets: int = 600) -> tuple[np.ndarray, np.ndarray]:
    """Min/max decimation: at most ``2 * buckets`` points that keep every peak."""
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    n = x.size
    if n <= 2 * buckets:
        return x, y
    per = n // buckets
    m = per * buckets
    xb, yb = x[:m].reshape(buckets, per), y[:m].reshape(buckets, per)
    i_min, i_max = yb.argmin(axis=1), yb.argmax(axis=1)
    rows = np.arange(buckets)
    lo, hi = np.minimum(i_min, i_max), np.maximum(i_min, i_max)
    xs = np.column_stack([xb[rows, lo], xb[rows, hi]]).ravel()
    ys = np.column_stack([yb[rows, lo], yb[rows, hi]]).ravel()
    return np.append(xs, x[m:]), np.append(ys, y[m:])


def _nice_ticks(lo: float, hi: float, n: int = 5) -> list[float]:
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        return [lo]
    raw = (hi - lo) / n
    mag = 10 ** math.floor(math.log10(raw))
    step = min((m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw), default=raw)
    first = math.ceil(lo / step) * step
    return [first + k * step for k in range(int((hi - first) / step + 1e-9) + 1)]


def _fmt(v: float) -> str:
    return f"{v:.4g}"


class _Frame:
    """Maps data to pixels and draws the axes."""

    def __init__(self, xlim: tuple[float, float], ylim: tuple[float, float]) -> None:
        x0, x1 = xlim
        y0, y1 = ylim
        if x1 <= x0:
            x0, x1 = x0 - 0.5, x0 + 0.5
        if y1 <= y0:
            pad = abs(y0) * 0.1 or 1.0
            y0, y1 = y0 - pad, y1 + pad
        self.x0, self.x1, self.y0, self.y1 = x0, x1, y0, y1

    def px(self, x: np.ndarray | float) -> np.ndarray | float:
        return _L + (np.asarray(x) - self.x0) / (self.x1 - self.x0) * (W - _L - _R)

    def py(self, y: np.ndarray | float) -> np.ndarray | float:
        return H - _B - (np.asarray(y) - self.y0) / (self.y1 - self.y0) * (H - _T - _B)

    def axes(self, title: str, xlabel: str, ylabel: str) -> list[str]:
        out = [f'<rect x="{_L}" y="{_T}" width="{W - _L - _R}" height="{H - _T - _B}" '
               'fill="#fff" stroke="#999"/>',
               f'<text x="{W / 2}" y="18" text-anchor="middle" font-weight="bold">'
               f'{escape(title)}</text>',
               f'<text x="{W / 2}" y="{H - 6}" text-anchor="middle">{escape(xlabel)}</text>',
               f'<text x="14" y="{H / 2}" text-anchor="middle" '
               f'transform="rotate(-90 14 {H / 2})">{escape(ylabel)}</text>']
        for t in _nice_ticks(self.x0, self.x1):
            x = float(self.px(t))
            out.append(f'<line x1="{x:.1f}" y1="{H - _B}" x2="{x:.1f}" y2="{H - _B + 4}" '
                       'stroke="#666"/>'
                       f'<text x="{x:.1f}" y="{H - _B + 16}" text-anchor="middle">{_fmt(t)}</text>')
        for t in _nice_ticks(self.y0, self.y1):
            y = float(self.py(t))
            out.append(f'<line x1="{_L}" y1="{y:.1f}" x2="{W - _R}" y2="{y:.1f}" '
                       'stroke="#eee"/>'
                       f'<text x="{_L - 4}" y="{y + 4:.1f}" text-anchor="end">{_fmt(t)}</text>')
        return out


def _svg(parts: Sequence[str], label: str) -> str:
    return (f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {W} {H}" width="{W}" '
            f'height="{H}" role="img" aria-label="{escape(label)}" font-family="sans-serif" '
            f'font-size="11">' + "".join(parts) + "</svg>")


def _legend(labels: Sequence[str]) -> list[str]:
    out = []
    for i, lab in enumerate(labels):
        x = _L + 8 + (i % 4) * 170
        y = _T + 14 + (i // 4) * 14
        c = PALETTE[i % len(PALETTE)]
        out.append(f'<line x1="{x}" y1="{y - 4}" x2="{x + 16}" y2="{y - 4}" stroke="{c}" '
                   f'stroke-width="2"/><text x="{x + 20}" y="{y}">{escape(lab[:28])}</text>')
    return out


def line_chart(series: Sequence[Series], title: str, xlabel: str, ylabel: str,
               bands: Sequence[Band] = ()) -> str:
    """A line chart of ``series`` over shaded ``bands``; empty series are skipped.

    Parameters
    ----------
    series : sequence of Series
        The lines.
    title, xlabel, ylabel : str
        Labels (units in the axis labels).
    bands : sequence of Band
        Shaded intervals, e.g. the sequence steps.

    Returns
    -------
    str
        An ``<svg>`` element.
    """
    lines = [(s.label, *decimate(np.asarray(s.x, float), np.asarray(s.y, float)))
             for s in series]
    lines = [ln for ln in lines if ln[1].size]
    if not lines:
        return _svg([f'<text x="20" y="40">{escape(title)}: no data</text>'], title)
    xs = np.concatenate([ln[1] for ln in lines])
    ys = np.concatenate([ln[2] for ln in lines])
    fr = _Frame((float(xs.min()), float(xs.max())), (float(ys.min()), float(ys.max())))
    parts = fr.axes(title, xlabel, ylabel)
    for i, b in enumerate(bands):
        a, z = max(b.x0, fr.x0), min(b.x1, fr.x1)
        if z <= a:
            continue
        xa, xz = float(fr.px(a)), float(fr.px(z))
        parts.append(f'<rect x="{xa:.1f}" y="{_T}" width="{xz - xa:.1f}" '
                     f'height="{H - _T - _B}" fill="{"#f3f3f3" if i % 2 else "#e8eef6"}"/>'
                     f'<text x="{xa + 3:.1f}" y="{H - _B - 4}" fill="#555">'
                     f'{escape(b.label[:24])}</text>')
    for i, (_, x, y) in enumerate(lines):
        pts = " ".join(f"{a:.1f},{b:.1f}" for a, b in zip(fr.px(x), fr.py(y), strict=True))
        parts.append(f'<polyline fill="none" stroke="{PALETTE[i % len(PALETTE)]}" '
                     f'stroke-width="1.2" points="{pts}"/>')
    parts += _legend([ln[0] for ln in lines])
    return _svg(parts, title)


def step_histogram(edges: np.ndarray, counts: Sequence[tuple[str, np.ndarray]], title: str,
                   xlabel: str, ylabel: str) -> str:
    """Outlined histograms sharing ``edges`` (e.g. force-level distributions per step).

    Parameters
    ----------
    edges : ndarray
        Bin edges, ``n + 1``.
    counts : sequence of (label, ndarray)
        Heights per bin, ``n`` each.
    title, xlabel, ylabel : str
        Labels.
    """
    counts = [(lab, np.asarray(c, float)) for lab, c in counts if np.asarray(c).size]
    if not counts or len(edges) < 2:
        return _svg([f'<text x="20" y="40">{escape(title)}: no data</text>'], title)
    top = max(float(c.max()) for _, c in counts) or 1.0
    fr = _Frame((float(edges[0]), float(edges[-1])), (0.0, top * 1.08))
    parts = fr.axes(title, xlabel, ylabel)
    for i, (_, c) in enumerate(counts):
        pts = [f"{float(fr.px(edges[0])):.1f},{float(fr.py(0)):.1f}"]
        for k, v in enumerate(c):
            y = float(fr.py(v))
            pts.append(f"{float(fr.px(edges[k])):.1f},{y:.1f}")
            pts.append(f"{float(fr.px(edges[k + 1])):.1f},{y:.1f}")
        pts.append(f"{float(fr.px(edges[-1])):.1f},{float(fr.py(0)):.1f}")
        parts.append(f'<polyline fill="none" stroke="{PALETTE[i % len(PALETTE)]}" '
                     f'stroke-width="1.5" points="{" ".join(pts)}"/>')
    parts += _legend([lab for lab, _ in counts])
    return _svg(parts, title)


def bar_chart(edges: Sequence[float], counts: Sequence[float], title: str, xlabel: str,
              ylabel: str, marker: float | None = None, marker_label: str = "") -> str:
    """Filled bars over ``edges`` (e.g. a rig timing histogram), with an optional marker line.

    Parameters
    ----------
    edges : sequence of float
        Bin edges, ``len(counts) + 1``.
    counts : sequence of float
        Bar heights.
    title, xlabel, ylabel : str
        Labels.
    marker : float, optional
        An x value to mark (a deadline or budget).
    marker_label : str
        Text beside the marker.
    """
    e = np.asarray(edges, float)
    c = np.asarray(counts, float)
    if e.size < 2 or c.size != e.size - 1:
        return _svg([f'<text x="20" y="40">{escape(title)}: no data</text>'], title)
    hi_x = max(float(e[-1]), marker or -math.inf)
    fr = _Frame((float(e[0]), hi_x), (0.0, float(c.max() or 1.0) * 1.08))
    parts = fr.axes(title, xlabel, ylabel)
    for k, v in enumerate(c):
        xa, xz = float(fr.px(e[k])), float(fr.px(e[k + 1]))
        y = float(fr.py(v))
        parts.append(f'<rect x="{xa:.1f}" y="{y:.1f}" width="{max(xz - xa - 1, 0.5):.1f}" '
                     f'height="{H - _B - y:.1f}" fill="{PALETTE[0]}"/>')
    if marker is not None and math.isfinite(marker):
        x = float(fr.px(marker))
        parts.append(f'<line x1="{x:.1f}" y1="{_T}" x2="{x:.1f}" y2="{H - _B}" stroke="#D55E00" '
                     f'stroke-dasharray="4 3"/><text x="{x - 4:.1f}" y="{_T + 12}" '
                     f'text-anchor="end" fill="#D55E00">{escape(marker_label)}</text>')
    return _svg(parts, title)


def limit_bar(value: float | None, lo: float, hi: float, mlo: float, mhi: float) -> str:
    """A small inline chart of one value against its limits and marginal band.

    Parameters
    ----------
    value : float or None
        The measured value.
    lo, hi : float
        Limits (may be infinite).
    mlo, mhi : float
        Marginal band (equal to the limits when there is none).
    """
    w, h = 160, 18
    finite = [v for v in (lo, hi, mlo, mhi, value) if v is not None and math.isfinite(v)]
    if not finite:
        return ""
    a, z = min(finite), max(finite)
    span = (z - a) or abs(a) or 1.0
    a, z = a - 0.15 * span, z + 0.15 * span

    def px(v: float) -> float:
        v = min(max(v, a), z)
        return 4 + (v - a) / (z - a) * (w - 8)

    lo_x = px(lo if math.isfinite(lo) else a)
    hi_x = px(hi if math.isfinite(hi) else z)
    parts = [f'<rect x="0" y="7" width="{w}" height="4" fill="#f4c7c3"/>',
             f'<rect x="{lo_x:.1f}" y="7" width="{hi_x - lo_x:.1f}" height="4" fill="#f9e79f"/>',
             f'<rect x="{px(max(mlo, lo) if math.isfinite(mlo) else a):.1f}" y="7" '
             f'width="{max(px(mhi if math.isfinite(mhi) else z) - px(mlo if math.isfinite(mlo) else a), 0):.1f}" '  # noqa: E501
             'height="4" fill="#a9dfbf"/>']
    if value is not None and math.isfinite(value):
        parts.append(f'<circle cx="{px(value):.1f}" cy="9" r="4" fill="#222"/>')
    return (f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" '
            f'viewBox="0 0 {w} {h}" role="img" aria-label="value against limits">'
            + "".join(parts) + "</svg>")
