"""The export's own page around viser's scene: the plots and the readout, offline.

viser's scene serializer records the 3D replay and its client plays it from one HTML
file, but it carries no GUI panels. `export_page` puts that file in an iframe and draws,
beside it, the viewer's plots over the whole run as inline SVG (no script library, no
network) with a time slider of its own: moving it moves a now-line on every plot and shows
the viewer's readout at that time. viser's embedded player exposes no time to the page
around it, so its playback and the slider are separate controls.
"""

from __future__ import annotations

import html
import json
import re

import numpy as np

from emorl.viewer.data import Replay
from emorl.viewer.plots import (
    CHOSEN_COLUMN,
    TIME_LABEL,
    Chart,
    chosen_q,
    emotion_chart,
    energy_chart,
    feeling_chart,
    has_q,
    hormone_chart,
    q_chart,
    readout,
    reward_chart,
)
from emorl.viewer.style import PlotStyle, css

SVG_WIDTH, SVG_HEIGHT = 460, 150
"""Plot size in the page (px), the plot area inside the margins below."""
MARGIN_LEFT, MARGIN_RIGHT, MARGIN_TOP, MARGIN_BOTTOM = 52, 10, 8, 30
MAX_POINTS = 1200
"""Samples per line over the whole run: a run of any length draws in the same bytes."""
Y_TICKS = 3
X_TICKS = 5


def _charts(replay: Replay, style: PlotStyle) -> list[Chart]:
    names = replay.names("sensation")
    charts = [emotion_chart(replay, style)]
    if names:
        charts.append(feeling_chart(replay, names[0], style))
    charts += [hormone_chart(replay, style), energy_chart(replay), reward_chart(replay, style)]
    if has_q(replay):
        charts.append(q_chart(replay, style))
    return charts


def _y_range(chart: Chart, values: list[np.ndarray]) -> tuple[float, float]:
    if chart.y_range is not None:
        return chart.y_range
    finite = np.concatenate([v[np.isfinite(v)] for v in values] or [np.zeros(1)])
    low, high = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    if high - low < max(chart.min_span, 1e-9):
        middle, half = (low + high) / 2.0, max(chart.min_span, 1e-9) / 2.0
        low, high = middle - half, middle + half
    return low, high


def chart_svg(replay: Replay, chart: Chart, style: PlotStyle, key: str) -> str:
    """One plot as SVG over the whole run: lines, axes with titles and ticks, a legend,
    and a now-line (`id` now-KEY) the page's slider moves."""
    index = np.unique(np.linspace(0, replay.n - 1, min(replay.n, MAX_POINTS)).astype(int))
    t = replay.time[index]
    extra = {CHOSEN_COLUMN: chosen_q(replay)}
    values = []
    for line in chart.lines:
        if line.constant is not None:
            values.append(np.full(len(index), line.constant))
        else:
            column = extra[line.column] if line.column in extra else replay.columns[line.column]
            values.append(np.asarray(column[index], dtype=float))
    low, high = _y_range(chart, values)
    t0, t1 = float(replay.time[0]), float(max(replay.time[-1], replay.time[0] + replay.dt))
    inner_w = SVG_WIDTH - MARGIN_LEFT - MARGIN_RIGHT
    inner_h = SVG_HEIGHT - MARGIN_TOP - MARGIN_BOTTOM

    def x(v):
        return MARGIN_LEFT + (np.asarray(v) - t0) / (t1 - t0) * inner_w

    def y(v):
        return MARGIN_TOP + (1.0 - (np.asarray(v) - low) / (high - low)) * inner_h

    parts = [f'<svg class="plot" viewBox="0 0 {SVG_WIDTH} {SVG_HEIGHT}" width="{SVG_WIDTH}"'
             f' height="{SVG_HEIGHT}" data-t0="{t0}" data-t1="{t1}">']  # fmt: skip
    parts.append(f'<rect x="{MARGIN_LEFT}" y="{MARGIN_TOP}" width="{inner_w}" height="{inner_h}"'
                 ' fill="none" stroke="#bbb"/>')  # fmt: skip
    for v in np.linspace(low, high, Y_TICKS):
        parts.append(f'<text x="{MARGIN_LEFT - 4}" y="{y(v) + 3:.1f}" class="tick"'
                     f' text-anchor="end">{v:.3g}</text>')  # fmt: skip
    for v in np.linspace(t0, t1, X_TICKS):
        parts.append(f'<text x="{x(v):.1f}" y="{SVG_HEIGHT - MARGIN_BOTTOM + 12}" class="tick"'
                     f' text-anchor="middle">{v:.3g}</text>')  # fmt: skip
    parts.append(f'<text x="{MARGIN_LEFT + inner_w / 2}" y="{SVG_HEIGHT - 3}" class="axis"'
                 f' text-anchor="middle">{html.escape(TIME_LABEL)}</text>')  # fmt: skip
    label = html.escape(chart.y_label)
    parts.append(f'<text transform="translate(11 {MARGIN_TOP + inner_h / 2}) rotate(-90)"'
                 f' class="axis" text-anchor="middle">{label}</text>')  # fmt: skip
    for line, v in zip(chart.lines, values, strict=True):
        finite = np.isfinite(v)
        if not finite.any():
            continue
        points = " ".join(
            f"{a:.1f},{b:.1f}" for a, b in zip(x(t[finite]), y(np.clip(v[finite], low, high)),
                                                strict=True)
        )  # fmt: skip
        width = style.line_width * (3.0 if line.wide else 1.0)
        dash = f' stroke-dasharray="{" ".join(map(str, style.dash))}"' if line.dashed else ""
        opacity = ' stroke-opacity="0.35"' if line.wide else ""
        parts.append(f'<polyline fill="none" stroke="{css(line.rgb)}" stroke-width="{width}"'
                     f'{dash}{opacity} points="{points}"/>')  # fmt: skip
    parts.append(f'<line id="now-{key}" class="now" x1="{MARGIN_LEFT}" x2="{MARGIN_LEFT}"'
                 f' y1="{MARGIN_TOP}" y2="{MARGIN_TOP + inner_h}"'
                 f' stroke="{css(style.cursor_rgb)}" stroke-width="1.5"/>')  # fmt: skip
    parts.append("</svg>")
    legend = " ".join(
        f'<span class="key"><i style="background:{css(line.rgb)}"></i>{html.escape(line.label)}'
        "</span>"
        for line in chart.lines
    )
    return (f'<figure><figcaption>{html.escape(chart.title)}</figcaption>{"".join(parts)}'
            f'<div class="legend">{legend}</div></figure>')  # fmt: skip


def _markdown_html(text: str) -> str:
    """The readout's Markdown (bold and paragraphs only) as HTML."""
    escaped = html.escape(text)
    bold = re.sub(r"\*\*(.+?)\*\*", r"<b>\1</b>", escaped)
    return "".join(f"<p>{p}</p>" for p in bold.split("\n\n") if p)


STYLE = """
body{margin:0;font-family:sans-serif;display:flex;height:100vh}
#scene{flex:1 1 auto;min-width:0}#scene iframe{border:0;width:100%;height:100%}
#side{flex:0 0 500px;overflow-y:auto;padding:8px 12px;box-sizing:border-box;font-size:13px}
h1{font-size:15px;margin:4px 0}figure{margin:6px 0}figcaption{font-weight:bold;font-size:13px}
.tick{font-size:9px;fill:#555}.axis{font-size:10px;fill:#222}
.legend{font-size:11px}.key{margin-right:8px}
.key i{display:inline-block;width:10px;height:10px;margin-right:3px;vertical-align:middle}
#time{width:100%}#readout p{margin:3px 0}
"""

SCRIPT = """
const frames = DATA.times, readouts = DATA.readouts;
const slider = document.getElementById('time');
function show(k) {
  const t = frames[k];
  document.querySelectorAll('svg.plot').forEach(svg => {
    const t0 = +svg.dataset.t0, t1 = +svg.dataset.t1, now = svg.querySelector('.now');
    const x = LEFT + (t - t0) / (t1 - t0) * (WIDTH - LEFT - RIGHT);
    now.setAttribute('x1', x); now.setAttribute('x2', x);
  });
  document.getElementById('readout').innerHTML = readouts[k];
}
slider.addEventListener('input', () => show(+slider.value));
show(0);
"""


def export_page(scene_html: str, replay: Replay, title: str, frames: np.ndarray,
                style: PlotStyle | None = None) -> str:  # fmt: skip
    """One HTML page: viser's scene (`scene_html`) beside the run's plots, and a slider
    over `frames` that moves the plots' now-lines and the readout."""
    style = style or PlotStyle()
    charts = _charts(replay, style)
    svgs = "".join(chart_svg(replay, chart, style, str(k)) for k, chart in enumerate(charts))
    data = {
        "times": [float(replay.time[f]) for f in frames],
        "readouts": [_markdown_html(readout(replay, int(f))) for f in frames],
    }
    script = (SCRIPT.replace("LEFT", str(MARGIN_LEFT)).replace("RIGHT", str(MARGIN_RIGHT))
              .replace("WIDTH", str(SVG_WIDTH))
              .replace("DATA", json.dumps(data).replace("</", "<\\/")))  # fmt: skip
    return (
        "<!doctype html><html><head><meta charset='utf-8'>"
        f"<title>emorl replay: {html.escape(title)}</title><style>{STYLE}</style></head><body>"
        f'<div id="scene"><iframe title="3D replay" srcdoc="{html.escape(scene_html)}">'
        "</iframe></div>"
        f'<div id="side"><h1>{html.escape(title)}</h1>'
        "<label for='time'>time (the plots' and readout's; the scene has its own player)"
        f"</label><input id='time' type='range' min='0' max='{len(frames) - 1}' value='0'>"
        f"<div id='readout'></div>{svgs}</div><script>{script}</script></body></html>"
    )
