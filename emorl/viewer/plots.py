"""Plots synchronized with the replay: uPlot panels that slide with the timeline.

Each refresh sends a window of simulated time around the current frame, subsampled to
a fixed number of points, with a vertical "now" line. uPlot's aligned mode has one x
per sample, so the line is three extra samples at the current time on a hidden 0..1
scale (below, above, below its range: uPlot clips to the plot area); the data series
get interpolated values there, so nothing else changes.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json

import numpy as np
import viser
import viser.uplot as uplot

from emorl.viewer.data import EVENT_KINDS, EVENT_LABELS, Replay
from emorl.viewer.style import (
    BEHAVIOUR_RGB,
    CHANNEL_RGB,
    EMOTION_RGB,
    EVENT_RGB,
    FALLBACK_RGB,
    PlotStyle,
    Rgb,
    css,
)

CURSOR_SCALE = "now"
CURSOR_LOW, CURSOR_HIGH = -1.0, 2.0
"""Values of the now-line samples: outside the cursor scale's 0..1 so it spans the plot."""
CURSOR_RANGE = (0.0, 1.0)
CURSOR_SAMPLES = 3
UNIT_RANGE = (0.0, 1.0)
"""Emotion intensities and energy live in 0..1; a fixed axis keeps panels comparable."""
CHOSEN_WIDTH_FACTOR = 3.0
CHOSEN_ALPHA = 0.35
"""The Q value of the behaviour that ran is drawn wide and faint under the others."""


@dataclasses.dataclass(frozen=True)
class Line:
    """One plotted series: a rollout column, or a constant (a threshold)."""

    label: str
    rgb: Rgb
    column: str = ""
    constant: float | None = None
    dashed: bool = False
    wide: bool = False


@dataclasses.dataclass(frozen=True)
class Chart:
    title: str
    lines: tuple[Line, ...]
    y_range: tuple[float, float] | None = None
    y_label: str = ""
    """The y axis' title, with its unit."""
    min_span: float = 0.0
    """Least y range shown (around the data) when `y_range` is not fixed: a nearly flat
    series would otherwise get a single tick."""


TIME_LABEL = "simulated time (s)"
PLOT_TABS = {
    "Emotions": ("emotion", "feeling", "hormone"),
    "Energy & learning": ("energy", "reward", "q"),
}
"""The plots by tab: three a tab, so that each tab's plots fit a 1000 px high window."""
EVENT_SCALE = "events"
"""The hidden 0..1 scale the event ticks sit on, one row per kind."""
SEEK_LABEL = "emorl-plot-seek"
"""The hidden text box our page script (`PAGE_SCRIPT`) writes the page's clicks, drags
and arrow keys to."""
ARROW_STEPS = {"ArrowRight": "+1", "ArrowLeft": "-1"}
"""The arrow keys the page script takes from viser's keyboard camera, as the STEP_OPTIONS
nudge each sends; with shift, the same a second (`+1 s`)."""
DRAG_PX = 5
"""Pixels a press must move before its release is a zoom rather than a click."""
PAGE_SCRIPT = (
    """(() => { if (window.emorlSeek) return; window.emorlSeek = true;
  const box = () => {
    const label = [...document.querySelectorAll('label')]
      .find(l => l.textContent.trim() === 'LABEL');
    let row = label, input = null;
    for (let k = 0; label && k < 6 && !input; k++) {
      row = row.parentElement; if (!row) break; input = row.querySelector('input'); }
    return input ? {input, row} : null; };
  let clicks = 0, start = null, dragged = false; const presses = {};
  const over = event => event.target.closest && event.target.closest('.uplot .u-over');
  const at = (o, event) => { const r = o.getBoundingClientRect();
    return Math.min(1, Math.max(0, (event.clientX - r.left) / r.width)).toFixed(6); };
  const send = text => { const found = box(); if (!found) return;
    Object.getOwnPropertyDescriptor(HTMLInputElement.prototype, 'value').set
      .call(found.input, text + '|' + (++clicks));
    found.input.dispatchEvent(new Event('input', {bubbles: true})); };
  document.addEventListener('mousedown', event => { const o = over(event);
    start = o ? {o, x: event.clientX, f: at(o, event)} : null; }, true);
  document.addEventListener('mouseup', event => {
    dragged = !!start && Math.abs(event.clientX - start.x) > DRAG_PX;
    if (dragged) send('zoom|' + start.f + '|' + at(start.o, event)); start = null; }, true);
  document.addEventListener('click', event => { const o = over(event);
    if (o && !dragged) send(at(o, event)); dragged = false; }, true);
  document.addEventListener('dblclick', event => { if (over(event)) send('unzoom'); }, true);
  const arrows = ARROWS, typing = /^(INPUT|TEXTAREA|SELECT)$/;
  window.addEventListener('keydown', event => { const t = event.target;
    if (!(event.key in arrows) || event.ctrlKey || event.altKey || event.metaKey) return;
    if (t && (typing.test(t.tagName) || t.isContentEditable
              || (t.getAttribute && t.getAttribute('role') === 'slider'))) return;
    event.stopPropagation(); event.preventDefault();
    const step = arrows[event.key] + (event.shiftKey ? ' s' : '');
    presses[step] = (presses[step] || 0) + 1;  // viser keeps the latest of quick sends:
    send('key|' + step + '|' + presses[step]); }, true);  // the count says how many
  // A line hidden from a legend stays hidden: new scales make viser rebuild the chart,
  // which shows every series again, so the page re-hides what the user hid, by plot title.
  const hidden = {}, name = e => (e.querySelector('.u-label') || e).textContent.trim();
  const plot = e => { const t = e.closest('.uplot').querySelector('.u-title');
    return t ? t.textContent : ''; };
  document.addEventListener('click', event => { if (!event.isTrusted) return;
    const e = event.target.closest && event.target.closest('.u-legend .u-series');
    if (!e) return; const set = hidden[plot(e)] = hidden[plot(e)] || new Set();
    set.has(name(e)) ? set.delete(name(e)) : set.add(name(e)); }, true);
  setInterval(() => { const found = box();
    if (found && found.row.style.display !== 'none') found.row.style.display = 'none';
    document.querySelectorAll('.uplot .u-legend .u-series').forEach(e => {
      const set = hidden[plot(e)], cell = e.querySelector('th');
      if (set && set.has(name(e)) && !e.classList.contains('u-off') && cell) cell.click(); });
  }, 300);
})()""".replace("LABEL", SEEK_LABEL)
    .replace("DRAG_PX", str(DRAG_PX))
    .replace("ARROWS", json.dumps(ARROW_STEPS))
)
"""Our small client addition (viser's plot handles have no click or zoom callback): a
click on any plot writes where it landed, as a fraction of the plot's width, a drag
across one writes `zoom|from|to` (fractions), a double-click writes `unzoom`, and the
left and right arrows (outside a text box or slider) write `key|NUDGE`, each with a
count, to the hidden text box `SEEK_LABEL`, which viser sends to the server like any
input. The arrows are taken before viser's keyboard camera sees them (a hotkey would
step and turn the view at once). It runs from an image's onerror in viser's HTML
element (viser inserts HTML without running its scripts)."""

SYNC_KEY = "emorl-plots"
"""uPlot cursor-sync group: hovering one plot shows the same time on all."""


def emotion_chart(replay: Replay, style: PlotStyle) -> Chart:
    threshold = replay.config.get("mind", {}).get("emotions", {}).get("selection_threshold")
    lines = [
        Line(name, EMOTION_RGB.get(name, FALLBACK_RGB), f"emotion_{name}")
        for name in replay.names("emotion")
    ]
    if threshold is not None:
        lines.append(Line("threshold", style.threshold_rgb, constant=float(threshold), dashed=True))
    return Chart("Emotion intensities", tuple(lines), UNIT_RANGE, "intensity (0..1)")


def feeling_chart(replay: Replay, channel: str, style: PlotStyle) -> Chart:
    names = replay.names("sensation")
    rgb = CHANNEL_RGB[names.index(channel) % len(CHANNEL_RGB)] if channel in names else FALLBACK_RGB
    return Chart(
        f"Feeling vs sensation: {channel}",
        (
            Line("sensation", rgb, f"sensation_{channel}", dashed=True),
            Line("feeling", rgb, f"feeling_{channel}"),
        ),
        y_label="level (0..1)",
        min_span=style.min_span,
    )


def hormone_chart(replay: Replay, style: PlotStyle) -> Chart:
    names = replay.names("hormone")
    lines = tuple(
        Line(name, CHANNEL_RGB[i % len(CHANNEL_RGB)], f"hormone_{name}")
        for i, name in enumerate(names)
    )
    return Chart("Hormones", lines, y_label="hormone level", min_span=style.min_span)


def energy_chart(replay: Replay) -> Chart:
    return Chart(
        "Energy",
        (Line("energy", EMOTION_RGB["happiness"], "energy"),),
        UNIT_RANGE,
        "energy (full = 1)",
    )


def reward_chart(replay: Replay, style: PlotStyle) -> Chart:
    line = Line("reward", EMOTION_RGB["sadness"], "reward")
    return Chart("Reward", (line,), y_label="reward (-1..1)", min_span=style.min_span)


CHOSEN_COLUMN = "q_chosen"
"""Derived column: the Q value of the behaviour running at each step."""
OVERLAID = {"energy": "energy", "reward": "reward"}
"""Plot -> the column other seeds' runs overlay on it (sweeps: *Overlay seeds*)."""
OVERLAY_RGB: tuple[Rgb, ...] = ((150, 150, 150), (110, 170, 200), (200, 150, 110), (160, 130, 190))
"""Faint colours of overlaid seeds, in turn."""


def overlay_column(seed: int, column: str) -> str:
    """The derived column of another seed's run on a plot."""
    return f"seed {seed}: {column}"


def q_chart(replay: Replay, style: PlotStyle) -> Chart:
    lines = [
        Line(name, BEHAVIOUR_RGB.get(name, FALLBACK_RGB), f"q_{name}") for name in replay.names("q")
    ]
    lines.append(Line("running", style.cursor_rgb, CHOSEN_COLUMN, wide=True))
    return Chart(
        "Q values (wide: behaviour running)", tuple(lines), y_label="Q (return)",
        min_span=style.min_span,
    )  # fmt: skip


def chosen_q(replay: Replay) -> np.ndarray:
    """Q of the running behaviour per step (NaN where the behaviour has no Q column)."""
    out = np.full(replay.n, np.nan)
    for name in replay.names("q"):
        rows = replay.behaviour == name
        out[rows] = replay.columns[f"q_{name}"][rows]
    return out


def has_q(replay: Replay) -> bool:
    """Baselines record NaN Q values: their Q plot is hidden."""
    return any(np.isfinite(replay.columns[f"q_{name}"]).any() for name in replay.names("q"))


def window(replay: Replay, frame: int, seconds: float, style: PlotStyle) -> np.ndarray:
    """Frame indices shown around `frame`: a window of simulated time, subsampled on fixed
    steps and moved in whole pages (`PlotStyle.page_fraction`), so that neighbouring
    frames share their window and its samples."""
    steps = max(2, int(round(seconds / replay.dt)))
    stride = max(1, int(np.ceil(steps / style.max_points)))
    page = max(stride, int(round(steps * style.page_fraction / stride)) * stride)
    wanted = frame - int(round(steps * style.window_past))
    start = int(round(wanted / page)) * page
    start = int(np.clip(start, 0, max(0, replay.n - steps)))
    stop = min(replay.n, start + steps)
    return np.arange(start, stop, stride)


def tick_heights(style: PlotStyle) -> dict[str, float]:
    """Each event kind's row on the event scale."""
    top, bottom = style.tick_rows
    return dict(zip(EVENT_KINDS, np.linspace(top, bottom, len(EVENT_KINDS)), strict=True))


def event_ticks(replay: Replay, x: np.ndarray, style: PlotStyle) -> list[np.ndarray]:
    """Per event kind, its row height at the samples nearest its events in the window
    (NaN elsewhere): ticks where deaths, collisions, emotion changes and decisions are."""
    out = []
    for kind, height in tick_heights(style).items():
        ticks = np.full(len(x), np.nan)
        times = replay.time[replay.events[kind]]
        times = times[(times >= x[0]) & (times <= x[-1])]
        if times.size:
            ticks[np.clip(np.searchsorted(x, times), 0, len(x) - 1)] = height
        out.append(ticks)
    return out


def chart_data(
    replay: Replay,
    chart: Chart,
    extra: dict[str, np.ndarray],
    index: np.ndarray,
    frame: int,
    style: PlotStyle,
) -> tuple[np.ndarray, ...]:
    """(x, *lines, *event ticks, now-line) for uPlot, the now-line samples inserted in
    time order."""
    times = replay.time[index]
    now = float(replay.time[frame])
    at = int(np.searchsorted(times, now, side="right"))
    x = np.insert(times, at, [now] * CURSOR_SAMPLES)
    out = [x]
    for line in chart.lines:
        if line.constant is not None:
            out.append(np.full(len(x), line.constant))
            continue
        column = extra[line.column] if line.column in extra else replay.columns[line.column]
        values = column[index]
        current = float(column[frame])
        out.append(np.insert(values, at, [current] * CURSOR_SAMPLES))
    out += event_ticks(replay, x, style)
    cursor = np.full(len(x), CURSOR_LOW)
    cursor[at + 1] = CURSOR_HIGH
    out.append(cursor)
    return tuple(out)


def chart_series(chart: Chart, style: PlotStyle) -> tuple[uplot.Series, ...]:
    series: list[uplot.Series] = [uplot.Series(label="time (s)")]
    for line in chart.lines:
        entry = uplot.Series(label=line.label, stroke=css(line.rgb), width=style.line_width)
        if line.dashed:
            entry["dash"] = style.dash
        if line.wide:
            entry["width"] = style.line_width * CHOSEN_WIDTH_FACTOR
            entry["stroke"] = css(line.rgb, CHOSEN_ALPHA)
        series.append(entry)
    for kind in EVENT_KINDS:
        rgb = css(EVENT_RGB.get(kind, FALLBACK_RGB))
        series.append(
            uplot.Series(
                label=EVENT_LABELS[kind],
                stroke=rgb,
                width=0,
                scale=EVENT_SCALE,
                auto=False,
                points=uplot.Series_Points(show=True, size=style.tick_size, fill=rgb),
            )
        )
    series.append(
        uplot.Series(
            label="now",
            stroke=css(style.cursor_rgb),
            width=style.line_width,
            scale=CURSOR_SCALE,
            auto=False,
            points=uplot.Series_Points(show=False),
        )
    )
    return tuple(series)


def zoomed_window(replay: Replay, span: tuple[float, float], style: PlotStyle) -> np.ndarray:
    """Frame indices inside a zoomed time span, subsampled to `max_points`."""
    low, high = np.searchsorted(replay.time, span[0]), np.searchsorted(replay.time, span[1])
    low, high = int(min(low, replay.n - 2)), int(max(high, low + 2))
    stride = max(1, int(np.ceil((high - low) / style.max_points)))
    return np.arange(low, min(high, replay.n), stride)


def x_range(replay: Replay, index: np.ndarray, style: PlotStyle) -> tuple[float, float]:
    """The window's time span and a margin each side (the now-line shows at both ends)."""
    low, high = float(replay.time[index[0]]), float(replay.time[index[-1]])
    margin = max(high - low, replay.dt) * style.edge_margin
    return low - margin, high + margin


def chart_scales(
    chart: Chart,
    y_range: tuple[float, float] | None = None,
    x_range: tuple[float, float] | None = None,
) -> dict[str, uplot.Scale]:
    scales: dict[str, uplot.Scale] = {
        "x": uplot.Scale(time=False, range=x_range) if x_range else uplot.Scale(time=False),
        CURSOR_SCALE: uplot.Scale(range=CURSOR_RANGE),
        EVENT_SCALE: uplot.Scale(range=CURSOR_RANGE),
    }
    y_range = chart.y_range if chart.y_range is not None else y_range
    if y_range is not None:
        scales["y"] = uplot.Scale(range=y_range)
    return scales


def chart_axes(chart: Chart) -> tuple[uplot.Axis, uplot.Axis]:
    return uplot.Axis(label=TIME_LABEL), uplot.Axis(label=chart.y_label)


def y_range(chart: Chart, data: tuple[np.ndarray, ...]) -> tuple[float, float] | None:
    """The y range a chart with a `min_span` shows for this window's data (None: uPlot's
    own, when the data already span enough)."""
    if chart.y_range is not None or chart.min_span <= 0.0:
        return None
    lines = data[1 : 1 + len(chart.lines)]  # not x, the event ticks or the now-line
    values = np.concatenate([np.ravel(d) for d in lines])
    values = values[np.isfinite(values)]
    if values.size == 0:
        return None
    low, high = float(values.min()), float(values.max())
    if high - low >= chart.min_span:
        return None
    middle = (low + high) / 2.0
    return middle - chart.min_span / 2.0, middle + chart.min_span / 2.0


class PlotPanel:
    """The plot handles of one page, refreshed from its replay and frame."""

    def __init__(
        self,
        server: viser.ViserServer | viser.ClientHandle,
        replay: Replay,
        style: PlotStyle | None = None,
        panel: viser.PanelHandle | None = None,
    ):
        self.server = server
        self.style = style or PlotStyle()
        self.window_seconds = self.style.window_seconds
        names = replay.names("sensation")
        self.channel = names[0] if names else ""
        self.replay = replay
        self.overlays: dict[int, Replay] = {}
        """Other seeds' runs drawn faint on the overlaid plots, by seed."""
        self.zoom: tuple[float, float] | None = None
        """The simulated-time span every plot shows while zoomed (None: the window that
        follows the timeline)."""
        self.charts = self._charts(replay)
        self.extra = self._extra(replay)
        self.handles: dict[str, viser.GuiUplotHandle] = {}
        self.ranges: dict[str, tuple[float, float] | None] = {}
        self.spans: dict[str, tuple[float, float]] = {}
        """The x span each plot was last sent: a plot hidden meanwhile (Q, for a baseline)
        missed the windows that passed, and gets its own when it shows again."""
        self._sent: tuple | None = None
        """What the plots last drew (`_drawn`): a refresh that would draw the same sends
        nothing."""
        index = window(replay, 0, self.window_seconds, self.style)
        self.span = x_range(replay, index, self.style)
        for tab, keys in PLOT_TABS.items():
            place = panel.add_tab(tab, viser.Icon.CHART_LINE) if panel else contextlib.nullcontext()
            with place:
                for key in keys:
                    chart = self.charts[key]
                    data = chart_data(replay, chart, self.extra, index, 0, self.style)
                    self.ranges[key] = y_range(chart, data)
                    self.spans[key] = self.span
                    self.handles[key] = server.gui.add_uplot(
                        data=data,
                        series=chart_series(chart, self.style),
                        title=chart.title,
                        scales=chart_scales(chart, self.ranges[key], self.span),
                        axes=chart_axes(chart),
                        legend=uplot.Legend(show=True, live=True),
                        cursor=uplot.Cursor(sync=uplot.Cursor_Sync(key=SYNC_KEY)),
                        height=self.style.height,
                        padding=self.style.padding,
                    )
        self.handles["q"].visible = has_q(replay)

    def _charts(self, replay: Replay) -> dict[str, Chart]:
        charts = {
            "emotion": emotion_chart(replay, self.style),
            "feeling": feeling_chart(replay, self.channel, self.style),
            "hormone": hormone_chart(replay, self.style),
            "energy": energy_chart(replay),
            "reward": reward_chart(replay, self.style),
            "q": q_chart(replay, self.style),
        }
        for key, column in OVERLAID.items():
            chart = charts[key]
            rgb = [OVERLAY_RGB[k % len(OVERLAY_RGB)] for k in range(len(self.overlays))]
            lines = tuple(
                Line(f"seed {seed}", colour, overlay_column(seed, column))
                for seed, colour in zip(self.overlays, rgb, strict=True)
            )
            charts[key] = dataclasses.replace(chart, lines=chart.lines + lines)
        return charts

    def _extra(self, replay: Replay) -> dict[str, np.ndarray]:
        """Derived columns: the running behaviour's Q, and each overlaid seed's columns on
        this run's steps (NaN past the other run's end)."""
        extra = {CHOSEN_COLUMN: chosen_q(replay)}
        for seed, other in self.overlays.items():
            for column in OVERLAID.values():
                values = np.full(replay.n, np.nan)
                n = min(replay.n, other.n)
                values[:n] = other.columns[column][:n]
                extra[overlay_column(seed, column)] = values
        return extra

    def set_overlays(self, overlays: dict[int, Replay]) -> None:
        """Draw other seeds' energy and reward faint beside this run's (none: {})."""
        self.overlays = dict(overlays)
        self.set_replay(self.replay)

    def set_replay(self, replay: Replay) -> None:
        """New rows or another run: charts keep their handles, lines follow the columns."""
        self.replay = replay
        self.extra = self._extra(replay)
        charts = self._charts(replay)
        for key, chart in charts.items():
            if chart != self.charts.get(key):
                handle = self.handles[key]
                handle.series = chart_series(chart, self.style)
                handle.title = chart.title
                handle.axes = chart_axes(chart)
                handle.scales = chart_scales(chart, self.ranges.get(key), self.span)
                self.spans[key] = self.span
        self.charts = charts
        self.handles["q"].visible = has_q(replay)
        self._sent = None

    def set_zoom(self, span: tuple[float, float] | None) -> None:
        """Show every plot over one span of simulated time (None: follow the timeline)."""
        self.zoom = None if span is None else (float(min(span)), float(max(span)))
        self._sent = None

    def set_channel(self, channel: str) -> None:
        self.channel = channel
        self.set_replay(self.replay)

    def _drawn(self, frame: int, index: np.ndarray, span: tuple[float, float]) -> tuple:
        """What a refresh at `frame` draws: the run's rows, the window, and the now-line's
        position among `PlotStyle.now_steps` across it."""
        replay = self.replay
        now = (float(replay.time[frame]) - span[0]) / (span[1] - span[0])
        where = int(round(now * self.style.now_steps))
        return (id(replay), replay.n, self.window_seconds, self.zoom, int(index[0]), len(index),
                where)  # fmt: skip

    def show(self, frame: int) -> None:
        """Send the plots for a frame, unless they would draw what they already show: the
        window moves in pages and the now-line in steps, so most refreshes send nothing.
        viser's uPlot handle takes whole series only, so a refresh that is sent resends
        every series of the plots."""
        replay = self.replay
        if self.zoom is None:
            index = window(replay, frame, self.window_seconds, self.style)
            span = x_range(replay, index, self.style)
        else:
            index, span = zoomed_window(replay, self.zoom, self.style), self.zoom
        drawn = self._drawn(frame, index, span)
        if drawn == self._sent:
            return
        self._sent = drawn
        with self.server.atomic():
            for key, chart in self.charts.items():
                handle = self.handles[key]
                if handle.visible:
                    data = chart_data(replay, chart, self.extra, index, frame, self.style)
                    wanted = y_range(chart, data)
                    if span != self.spans.get(key) or wanted != self.ranges.get(key):
                        self.ranges[key], self.spans[key] = wanted, span  # a new window or y
                        handle.scales = chart_scales(chart, wanted, span)
                    handle.data = data
        self.span = span  # last: `span` is what every plot already shows


def readout(replay: Replay, frame: int) -> str:
    """Markdown of the values at the current frame, for reading what the plots show."""
    c = replay.columns
    emotions = " · ".join(f"{n} {c[f'emotion_{n}'][frame]:.2f}" for n in replay.names("emotion"))
    q = " · ".join(
        f"{n} {c[f'q_{n}'][frame]:+.3f}"
        for n in replay.names("q")
        if np.isfinite(c[f"q_{n}"][frame])
    )
    status = replay.status["state"]
    collisions = c["collisions"][frame] if "collisions" in c else c["bump"][: frame + 1].sum()
    return "\n".join(
        [
            f"**t = {replay.time[frame]:.2f} s** (step {int(c['step'][frame])} of {replay.n},"
            f" run {status})",
            "",
            f"**{replay.dominant[frame]}**, running **{replay.behaviour[frame]}**"
            + (" (decision)" if c["decision"][frame] else ""),
            "",
            f"energy {c['energy'][frame]:.3f} · reward {c['reward'][frame]:+.3f}"
            f" · deaths {int(c['deaths'][frame])} · collisions {int(collisions)}",
            "",
            f"emotions: {emotions}",
            "",
            f"Q: {q or 'none (baseline controller)'}",
        ]
    )


def inspection(replay: Replay, frame: int, what: tuple[str, int] | None) -> str:
    """Markdown of what the user clicked in the scene, at the current frame: the robot's
    per-sensor IR and light counts, or a lamp's state and energy."""
    if what is None:
        return ""
    c = replay.columns
    kind, index = what
    if kind == "robot":
        ir = " · ".join(f"{i}: {v:.0f}" for i, v in enumerate(replay.ir[frame]))
        light = " · ".join(
            f"{i}: {c[f'light_{i}'][frame]:.0f}" for i in range(len(replay.ir[frame]))
        )
        return f"**robot** (click again to close)\n\nIR counts: {ir}\n\nlight counts: {light}"
    lit = bool(replay.lamp_lit[frame][index])
    energy = float(c[f"lamp_energy_{index}"][frame])
    window = float(replay.lamp_window[frame][index]) * replay.dt
    releasing = f", releasing food for {window:.1f} s more" if window > 0 else ""
    state = "lit" if lit else "dark (empty, refilling)"
    return f"**lamp {index}** (click again to close)\n\n{state}, energy {energy:.3f}{releasing}"
