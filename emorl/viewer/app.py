"""The viewer: a viser server with the replay scene, a timeline, plots and sweep pickers.

`ViewerApp` is the server and what every page shares: the run or sweep it serves and
the style. Each page that connects gets its own `View`, built on that page's own GUI,
scene and camera (viser's `client.gui`, `client.scene`, `client.camera`): its time,
playback, trial, camera, overlays and plots, so two people on one server never move
each other's time, and a reloaded page starts clean. In a view, a playback thread
advances the frame while playing; GUI callbacks (viser's thread pool) and the
live-follow thread change the frame or the run; one lock keeps the three from
interleaving that page's updates.
"""

from __future__ import annotations

import contextlib
import dataclasses
import html
import io
import itertools
import os
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import viser

from emorl.experiments import records
from emorl.experiments.records import RunFolderError
from emorl.viewer.data import (
    EVENT_KINDS,
    EVENT_LABELS,
    Replay,
    Target,
    Trial,
    first_replay,
    load_replay,
    next_event,
    open_target,
)
from emorl.viewer.defaults import DEFAULT_HOST, DEFAULT_PORT, EXPORT_FPS, EXPORT_MAX_FRAMES
from emorl.viewer.live import RunWatcher, thread_priority
from emorl.viewer.page import export_page
from emorl.viewer.plots import PAGE_SCRIPT, SEEK_LABEL, PlotPanel, inspection, readout
from emorl.viewer.scene import CAMERA_MODES, ReplayScene, check_model
from emorl.viewer.style import EMOTION_RGB, PlaybackStyle, PlotStyle, SceneStyle

STEP_OPTIONS = {"-1 s": -1.0, "-1": -1, "+1": 1, "+1 s": 1.0}
"""Step buttons: ints are control steps, floats are simulated seconds."""
KEYS: dict[tuple[str, str | None], tuple[str, str]] = {
    ("space", None): ("Play / pause", "play"),
    ("K", None): ("Play / pause", "play"),
    ("L", None): ("Step forward", "+1"),
    ("J", None): ("Step back", "-1"),
    ("L", "shift"): ("One second forward", "+1 s"),
    ("J", "shift"): ("One second back", "-1 s"),
    ("N", None): ("Next event (any kind)", "next"),
    ("N", "shift"): ("Previous event (any kind)", "previous"),
    ("1", None): ("Next decision", "decision"),
    ("2", None): ("Next death", "death"),
    ("3", None): ("Next collision", "collision"),
    ("4", None): ("Next emotion change", "emotion"),
}
"""Keyboard commands, (key, modifier) -> (what the command palette shows, what it does): a
STEP_OPTIONS nudge, play, or a jump (a kind of EVENT_KINDS, or any event). The left and
right arrows step too (shift: a second), through the page script (`plots.ARROW_STEPS`),
which takes them from viser's keyboard camera; J K L are the video players' keys for the
same. Up, down and W A S D Q E stay the camera's."""
CLAIM_SIDES = ("condition a", "condition b")
"""The sweep page's buttons: open a claim's first or second condition."""
TRAIL_RANGE = (0.0, 600.0, 5.0)
"""Trail slider: min, max, step (simulated seconds)."""
WINDOW_RANGE = (5.0, 600.0, 5.0)
"""Plot-window slider: min, max, step (simulated seconds)."""


def _quiet_server(host: str, port: int) -> viser.ViserServer:
    """A viser server that does not print its own banner: `emorl view` prints the URL."""
    with contextlib.redirect_stdout(io.StringIO()):
        return viser.ViserServer(host=host, port=port, verbose=False)


def colour_key() -> str:
    """The key to the body's and the trail's colours: one swatch per dominant state."""
    swatches = "".join(
        f"<span style='display:inline-block;width:0.8em;height:0.8em;margin:0 0.25em 0 0.6em;"
        f"background:rgb{rgb};border-radius:2px'></span>{html.escape(name)}"
        for name, rgb in EMOTION_RGB.items()
    )
    return f"<div style='font-size:0.85em;margin:0.3em 0.75em'>body and trail: {swatches}</div>"


def _speed_label(speed: float) -> str:
    return f"{speed:g}x"


@dataclasses.dataclass(frozen=True)
class ViewerStyle:
    """Everything tunable about the viewer, grouped by part."""

    scene: SceneStyle = SceneStyle()
    plots: PlotStyle = PlotStyle()
    playback: PlaybackStyle = PlaybackStyle()


_PYPLOT = threading.Lock()
"""One figure drawn at a time: GUI callbacks run on viser's thread pool, and two pages (or
two clicks) drawing the learning curves at once would share pyplot's state."""


class ViewerApp:
    """A running viewer on a run folder or a sweep (see `serve`): the server, and one
    `View` per connected page."""

    def __init__(
        self,
        target: Target,
        trial: Trial,
        replay: Replay,
        host: str = DEFAULT_HOST,
        port: int = DEFAULT_PORT,
        style: ViewerStyle | None = None,
        on_run_end: Callable[[], None] | None = None,
        reload_at_idle: bool = False,
    ):
        self.target = target
        self.trial, self.replay = trial, replay
        """What a new page opens on (a followed run: as far as the last page read it)."""
        self.style = style or ViewerStyle()
        self.on_run_end = on_run_end
        """Called once when a followed run finishes or fails (e.g. to restore priority)."""
        self.reload_at_idle = reload_at_idle
        """Read a followed run's new rows at idle CPU priority (its thread alone), so the
        run loses no CPU to the reloads while the page stays answered at normal priority."""
        self.views: dict[int, View] = {}
        """The connected pages' views, by viser client id, in the order they connected."""
        self._views_changed = threading.Condition()
        self._gone: set[int] = set()
        """Pages that closed before their view was built."""
        self._stop = threading.Event()
        check_model(replay)
        self.server = _quiet_server(host, port)
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)
        if not replay.running:
            self._run_ended()

    @property
    def url(self) -> str:
        return f"http://{self.server.get_host()}:{self.server.get_port()}"

    def view(self, index: int = -1, timeout: float | None = None) -> View:
        """A connected page's view (`index` in connection order; the newest by default),
        waiting up to `timeout` seconds for that many pages; TimeoutError if they did not
        connect."""
        needed = index + 1 if index >= 0 else -index
        with self._views_changed:
            if not self._views_changed.wait_for(lambda: len(self.views) >= needed, timeout):
                raise TimeoutError(f"no page {index} connected to {self.url} in {timeout} s")
            return list(self.views.values())[index]

    def close(self) -> None:
        """Stop every view's playback and following, then the server; twice does nothing."""
        if self._stop.is_set():
            return
        self._stop.set()
        for view in list(self.views.values()):
            view.close()
        with contextlib.redirect_stdout(io.StringIO()):  # viser's "Server stopped"
            self.server.stop()

    def wait(self) -> None:
        """Serve until interrupted (Ctrl-C)."""
        try:
            while not self._stop.wait(self.style.playback.follow_poll_seconds):
                pass
        except KeyboardInterrupt:
            pass
        finally:
            self.close()

    def _connect(self, client: viser.ClientHandle) -> None:
        if self._stop.is_set():
            return
        try:
            view = View(self, client)
        except Exception as error:  # the page says why in one line; the server goes on
            message = " ".join(f"{type(error).__name__}: {error}".split())
            client.gui.add_markdown(f"**emorl could not build this page:** {message}")
            raise
        with self._views_changed:
            gone = client.client_id in self._gone
            if not gone:
                self.views[client.client_id] = view
            self._views_changed.notify_all()
        if gone:  # the page closed while its view was built: nothing to show it to
            view.close()

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._views_changed:
            view = self.views.pop(client.client_id, None)
            if view is None:  # still being built (`_connect` closes it when done)
                self._gone.add(client.client_id)
            self._views_changed.notify_all()
        if view is not None:
            view.close()

    def _run_ended(self) -> None:
        if self.on_run_end is not None:
            self.on_run_end()
            self.on_run_end = None


class View:
    """One page's replay: its timeline, trial, camera, overlays and plots."""

    def __init__(self, app: ViewerApp, client: viser.ClientHandle):
        self.app, self.client = app, client
        self.target = app.target
        self.style = app.style
        self.trial = app.trial
        self.replay = app.replay
        if self.replay.status.get("state") == records.STATE_RUNNING:
            # Live when it was read: as far as it is now, not as far as the last page read
            # it (no page may have followed it since, and it may have ended meanwhile).
            with contextlib.suppress(RunFolderError):
                self.replay = load_replay(
                    self.trial.folder, model=(self.replay.model, self.replay.model_xml)
                )
                app.replay = self.replay
        self.frame = 0
        self.playing = False
        self.speed = self.style.playback.default_speed
        self.following = self.replay.running
        self.camera_mode = "arena"
        self.inspected: tuple[str, int] | None = None
        """What a click in the scene opened: ("robot", 0), ("lamp", i), or None."""
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._plots_dirty = True
        self._generation = 0
        self._picks = 0
        """Trial picks so far (`select`): a load that a newer pick overtook is dropped."""
        self._presses: dict[str, int] = {}
        """Arrow-key presses counted so far by the page, per step (`_seek_click`)."""
        self._threads: list[threading.Thread] = []
        with self._lock:  # the widgets answer as soon as they exist: not before all do
            client.scene.set_up_direction("+z")
            client.gui.configure_theme(control_width="large", show_share_button=False)
            self.scene = ReplayScene(client, self.replay, self.style.scene)
            self._clickable()
            self._aim_camera()
            self._build_gui()
            self._show(self._start_frame(), user=False)
            self._threads.append(threading.Thread(target=self._play_loop, daemon=True))
            self._threads[0].start()
            self._start_follower()

    # ------------------------------------------------------------------ public

    def set_frame(self, frame: int) -> None:
        """Show a frame, as the user scrubbing the timeline would."""
        with self._lock:
            self._show(frame, user=True)

    def play(self, playing: bool = True) -> None:
        """Start or stop playback; playing a finished run from its end starts it over."""
        with self._lock:
            if playing and self.frame >= self.replay.n - 1 and not self.replay.running:
                self._show(0, user=True)
            self.playing = playing
            self._play_button.label = "Pause" if playing else "Play"
            self._play_button.icon = viser.Icon.PLAYER_PAUSE if playing else viser.Icon.PLAYER_PLAY

    def set_speed(self, speed: float) -> None:
        """Playback speed, one of the offered multiples of real time."""
        label = _speed_label(speed)
        if label not in self._speed.options:
            raise ValueError(f"speed {speed!r}: choose one of {', '.join(self._speed.options)}")
        with self._lock:
            self.speed = float(speed)
            self._speed.value = label

    def jump(self, kind: str, forward: bool = True) -> int | None:
        """Go to the next (or previous) event of a kind in EVENT_KINDS, or of any kind
        ("any"); None if there is none."""
        with self._lock:
            kinds = EVENT_KINDS if kind == "any" else (kind,)
            frames = [next_event(self.replay, k, self.frame, forward) for k in kinds]
            frames = [f for f in frames if f is not None]
            if not frames:
                what = "event" if kind == "any" else EVENT_LABELS[kind]
                self._note(f"no {'next' if forward else 'previous'} {what}")
                return None
            frame = min(frames) if forward else max(frames)
            self._show(frame, user=True)
            return frame

    def inspect(self, kind: str, index: int = 0) -> None:
        """Show the clicked robot's or lamp's numbers beside the readout (again: close)."""
        with self._lock:
            what = (kind, index)
            self.inspected = None if self.inspected == what else what
            self._plots_dirty = True

    def _clickable(self) -> None:
        """A click on the robot or on a lamp inspects it (the scene is rebuilt per trial)."""
        self.scene.mood.on_click(lambda _: self.inspect("robot"))
        for i, meshes in enumerate(self.scene.lamp_meshes):
            for mesh in meshes:
                mesh.on_click(lambda _, i=i: self.inspect("lamp", i))

    def set_camera(self, mode: str) -> None:
        """Put this page's camera in a mode of CAMERA_MODES (again: a reset of the view);
        'follow' then rides with the robot as the timeline moves."""
        if mode not in CAMERA_MODES:
            raise ValueError(f"camera {mode!r}: choose one of {', '.join(CAMERA_MODES)}")
        with self._lock:
            self.camera_mode = mode
            if self._camera.value != mode:
                self._camera.value = mode
            self._place_cameras()

    def _place_cameras(self) -> None:
        position, look_at, up = self.scene.camera(self.camera_mode, self.frame)
        camera = self.client.camera
        with self.client.atomic():
            camera.up_direction = up
            camera.position = position
            camera.look_at = look_at

    def nudge(self, option: str, times: int = 1) -> None:
        """Move by one of STEP_OPTIONS (control steps, an int, or simulated seconds, a
        float), `times` over."""
        amount = STEP_OPTIONS[option]
        with self._lock:
            steps = round(amount / self.replay.dt) if isinstance(amount, float) else amount
            self._show(self.frame + times * steps, user=True)

    def select(self, condition: str, seed: int) -> bool:
        """Switch to another trial of the sweep, without restarting the server; False (and
        a notice saying why) where that trial cannot be read, or where a newer pick came
        while it loaded (two quick picks: the last one is shown, whichever loads first)."""
        trial = self.target.trial(condition, seed)
        with self._lock:
            self._picks += 1
            pick = self._picks
        try:
            replay = load_replay(trial.folder)
            check_model(replay)
        except RunFolderError as error:
            with self._lock:
                if pick == self._picks:
                    self._note(str(error))
                    self._sync_picker()  # the pickers go back to the run still shown
            return False
        with self._lock:
            if pick != self._picks:
                return False
            now = float(self.replay.time[self.frame])  # the other trial opens at this time
            self._generation += 1
            if trial.condition != self.trial.condition:  # overlays are seeds of one condition
                self.plots.set_overlays({})
                self._overlay.value = ""
            self.trial, self.replay = trial, replay
            trail = self.scene.trail_seconds  # the user's trail length carries over
            self.scene.remove()
            self.scene = ReplayScene(self.client, replay, self.style.scene)
            self.scene.trail_seconds = trail
            self._clickable()
            self.inspected = None
            self.plots.set_replay(replay)
            self.following = replay.running
            self._sync_run_widgets()
            self._note("")
            self._show(self._frame_at(now) if not self.following else self._start_frame(), False)
            self._sync_picker()
            self._start_follower()
        return True

    def overlay(self, text: str, typed: bool = False) -> list[int]:
        """Draw the energy and reward of other seeds of the shown condition (seed numbers
        in `text`, e.g. "1 3") faint on those plots; returns the seeds overlaid. `typed`:
        the text is the box's as the user types it, so the box is left as it is, and a
        newer keystroke's text wins over this one's."""
        seeds, known = [], set(self.target.seeds(self.trial.condition))
        for word in text.replace(",", " ").split():
            if not word.isdigit() or int(word) not in known:
                self._note(f"overlay: {word!r} is not a seed of {self.trial.condition}")
                return sorted(self.plots.overlays)
            if int(word) != self.trial.seed and int(word) not in seeds:
                seeds.append(int(word))
        overlays = {}
        for seed in seeds:
            try:
                overlays[seed] = load_replay(self.target.trial(self.trial.condition, seed).folder)
            except RunFolderError as error:
                self._note(f"overlay: {error}")
                return sorted(self.plots.overlays)
        with self._lock:
            if typed and text != self._overlay.value:  # typed on meanwhile: that one counts
                return sorted(self.plots.overlays)
            self.plots.set_overlays(overlays)
            self._plots_dirty = True
            self._note("")
            shown = " ".join(map(str, seeds))
            if not typed and self._overlay.value != shown:
                self._overlay.value = shown
        return seeds

    def close(self) -> None:
        """Stop this page's playback and following (its page closed, or the server)."""
        self._stop.set()
        for thread in self._threads:
            if thread is not threading.current_thread():
                thread.join(timeout=self.style.playback.follow_poll_seconds * 2)

    # ------------------------------------------------------------------ building

    def _aim_camera(self) -> None:
        position, look_at = self.scene.initial_camera()
        camera = self.client.camera
        camera.position = position
        camera.look_at = look_at
        camera.fov = np.deg2rad(self.style.scene.camera_fov_deg)

    def _build_gui(self) -> None:
        gui, style = self.client.gui, self.style
        gui.set_panel_label("emorl replay")
        width = f"{style.plots.number_box_em}em"  # our additions to viser's page style:
        gui.add_html(  # slider number boxes wide enough, and no "now" row in plot legends
            "<style>.mantine-Flex-root > .mantine-NumberInput-root"
            f" {{ flex: 0 0 {width} !important; width: {width} !important; }}"
            " .uplot .u-legend tr.u-series:last-child { display: none !important; }</style>"
        )
        self._title = gui.add_markdown("")
        if self.target.is_sweep:
            self._build_sweep_picker()
        with gui.add_folder("Timeline"):
            self._play_button = gui.add_button("Play", icon=viser.Icon.PLAYER_PLAY)
            self._play_button.on_click(lambda _: self.play(not self.playing))
            labels = [_speed_label(s) for s in style.playback.speeds]
            self._speed = gui.add_dropdown(
                "Speed", labels, initial_value=_speed_label(style.playback.default_speed)
            )
            self._speed.on_update(self._on_speed)
            self._slider = gui.add_slider(
                "Step", min=0, max=max(1, self.replay.n - 1), step=1, initial_value=0
            )
            self._slider.on_update(self._on_slider)
            self._goto = gui.add_number(
                "Go to t (s)", initial_value=0.0, min=0.0, step=self.replay.dt,
                hint="Simulated time to show (the nearest control step)",
            )  # fmt: skip
            self._goto.on_update(self._on_goto)
            self._step = gui.add_button_group("Nudge", list(STEP_OPTIONS))
            self._step.on_click(self._on_step)
            self._next = gui.add_button_group("Next", [EVENT_LABELS[k] for k in EVENT_KINDS])
            self._next.on_click(lambda event: self._on_jump(event, forward=True))
            self._previous = gui.add_button_group(
                "Previous", [EVENT_LABELS[k] for k in EVENT_KINDS]
            )
            self._previous.on_click(lambda event: self._on_jump(event, forward=False))
            self._follow = gui.add_checkbox(
                "Follow live end",
                initial_value=self.following,
                hint="While the run is still writing, keep showing its newest rows",
            )
            self._follow.on_update(self._on_follow)
        self._readout = gui.add_markdown("")
        self._inspect = gui.add_markdown("")
        gui.add_html(colour_key())
        self._notice = gui.add_markdown("")
        for (key, modifier), (label, action) in KEYS.items():
            command = gui.add_command(label, hotkey=key, modifier=modifier)
            command.on_trigger(lambda _, action=action: self._on_key(action))
        with gui.add_folder("Camera"):
            self._camera = gui.add_dropdown("View", list(CAMERA_MODES), initial_value="arena")
            self._camera.on_update(lambda _: self.set_camera(self._camera.value))
            reset = gui.add_button("Reset view", icon=viser.Icon.HOME)
            reset.on_click(lambda _: self.set_camera(self._camera.value))
        with gui.add_folder("Display", expand_by_default=False):
            low, high, step = TRAIL_RANGE
            trail = gui.add_slider(
                "Trail (s)", min=low, max=high, step=step, initial_value=style.scene.trail_seconds
            )
            trail.on_update(lambda _: self._set_trail(trail.value))
            low, high, step = WINDOW_RANGE
            plot_window = gui.add_slider(
                "Plot window (s)",
                min=low,
                max=high,
                step=step,
                initial_value=style.plots.window_seconds,
            )
            plot_window.on_update(lambda _: self._set_plot_window(plot_window.value))
            channels = self.replay.names("sensation")
            self._channel = gui.add_dropdown("Feeling channel", channels or [""])
            self._channel.on_update(lambda _: self._set_channel(self._channel.value))
        self._seek = gui.add_text(SEEK_LABEL, "")  # hidden by the script: plot clicks
        self._seek.on_update(lambda event: self._seek_click(self._seek.value))
        gui.add_html(
            f'<img alt="" src="data:," style="display:none" onerror="{html.escape(PAGE_SCRIPT)}">'
        )
        panel = gui.add_panel()
        self.plots = PlotPanel(self.client, self.replay, style.plots, panel)
        panel.dock_right()
        panel.set_width(style.plots.panel_width)
        gui.main_panel.dock_left()
        gui.main_panel.set_width(style.plots.controls_width)
        self._sync_run_widgets()

    def _build_sweep_picker(self) -> None:
        gui = self.client.gui
        with gui.add_folder("Sweep"):
            self._condition = gui.add_dropdown(
                "Condition", self.target.conditions, initial_value=self.trial.condition
            )
            self._seed = gui.add_dropdown(
                "Seed",
                [str(s) for s in self.target.seeds(self.trial.condition)],
                initial_value=str(self.trial.seed),
            )
            self._overlay = gui.add_text(
                "Overlay seeds",
                "",
                hint="Other seeds of this condition, e.g. 1 3: their energy and reward"
                " drawn faint on those plots",
            )

        @self._overlay.on_update
        def _(event: viser.GuiEvent) -> None:
            if event.client is not None:
                self.overlay(self._overlay.value, typed=True)

        @self._condition.on_update
        def _(event: viser.GuiEvent) -> None:
            if event.client is None:
                return
            seeds = [str(s) for s in self.target.seeds(self._condition.value)]
            self._seed.options = seeds
            self._seed.value = seeds[0]
            self.select(self._condition.value, int(seeds[0]))

        @self._seed.on_update
        def _(event: viser.GuiEvent) -> None:
            if event.client is not None:
                self.select(self._condition.value, int(self._seed.value))

        self._build_claims()

    def _build_claims(self) -> None:
        """The sweep page: the report's claims judged from the sweep's summaries, each
        opening its trials, and the learning curves of every condition."""
        from emorl.experiments.report import sweep_claims

        self.claims = {}
        try:
            judged, self._sweep_data = sweep_claims(self.target.path)
        except (RunFolderError, ValueError):  # trials not run yet, or none the report reads
            return
        gui = self.client.gui
        with gui.add_folder("Claims", expand_by_default=False):
            lines = [f"- **{row['verdict']}**: {row['claim']} ({row['compared']}, "
                     f"{row['metric']})" for _, row in judged]  # fmt: skip
            gui.add_markdown("\n".join(lines) or "*no claim's conditions in this sweep*")
            self.claims = {row["claim"]: claim for claim, row in judged}
            if self.claims:
                self._claim = gui.add_dropdown("Claim", list(self.claims))
                opens = gui.add_button_group("Open", list(CLAIM_SIDES))
                opens.on_click(lambda event: self.open_claim(self._claim.value, event.target.value))
            curves = gui.add_button("Learning curves", icon=viser.Icon.CHART_LINE)
            curves.on_click(lambda event: self._show_curves(event.client))

    def open_claim(self, claim: str, side: str = "condition a") -> None:
        """Show the first readable seed of a claim's condition a (or b, `CLAIM_SIDES`), so
        its trials are one dropdown away; the notice names the claim's comparison."""
        chosen = self.claims[claim]
        condition = chosen.a if side == CLAIM_SIDES[0] else chosen.b
        # The first seed that can be read: in a sweep under way, some are not written yet.
        if not any(self.select(condition, seed) for seed in self.target.seeds(condition)):
            self._note(f"no trial of {condition} can be shown yet")
            return
        self._note(f"{claim}: {chosen.a} vs {chosen.b}; showing {condition}")

    def _show_curves(self, client: viser.ClientHandle | None) -> None:
        """The report's learning curves of every condition, in a window over the page."""
        if client is None:
            return
        import tempfile

        from PIL import Image

        from emorl.experiments.report import learning_curves

        with _PYPLOT, tempfile.TemporaryDirectory() as tmp:  # pyplot is one state per process
            image = np.asarray(Image.open(learning_curves(self._sweep_data, Path(tmp))))
        with client.gui.add_modal("Learning curves (mean, 95 % CI over seeds)") as modal:
            client.gui.add_image(image[..., :3])
            client.gui.add_button("Close").on_click(lambda _: modal.close())

    def _sync_picker(self) -> None:
        if self.target.is_sweep:
            self._seed.options = [str(s) for s in self.target.seeds(self.trial.condition)]
            self._condition.value = self.trial.condition
            self._seed.value = str(self.trial.seed)

    def _sync_run_widgets(self) -> None:
        """Widgets that depend on which run is shown and how far it got."""
        replay = self.replay
        self._slider.max = max(1, replay.n - 1)
        deaths = replay.events["death"][: self.style.playback.max_timeline_marks]
        self._slider.marks = tuple((int(f), "") for f in deaths) or None
        self._follow.visible = replay.running
        self._follow.value = self.following
        where = (
            f"{self.trial.condition}, seed {self.trial.seed}"
            if self.target.is_sweep
            else self.trial.folder.name
        )
        self._title.content = f"**{where}** · {replay.n} steps ({replay.time[-1]:.1f} s)"

    # ------------------------------------------------------------------ callbacks

    def _on_slider(self, event: viser.GuiEvent) -> None:
        if event.client is not None:  # the user dragged it; our own updates come as None
            self.set_frame(int(self._slider.value))

    def _on_goto(self, event: viser.GuiEvent) -> None:
        if event.client is not None:  # typed by the user
            self.go_to(float(self._goto.value))

    def go_to(self, seconds: float) -> None:
        """Show the first row at or after a simulated time; outside the run, say so and stay."""
        with self._lock:
            end = float(self.replay.time[-1])
            if not 0.0 <= seconds <= end:
                self._note(f"t = {seconds:g} s is outside this run (0 .. {end:g} s)")
                return
            self._show(self._frame_at(seconds), user=True)

    def _on_speed(self, _: viser.GuiEvent) -> None:
        self.speed = float(self._speed.value.rstrip("x"))

    def _on_step(self, _: viser.GuiEvent) -> None:
        self.nudge(self._step.value)

    def _on_key(self, action: str) -> None:
        if action == "play":
            self.play(not self.playing)
        elif action in STEP_OPTIONS:
            self.nudge(action)
        elif action in ("next", "previous"):
            self.jump("any", forward=action == "next")
        else:
            self.jump(action, forward=True)

    def _on_jump(self, event: viser.GuiEvent, forward: bool) -> None:
        label = event.target.value
        kind = next(k for k, v in EVENT_LABELS.items() if v == label)
        self.jump(kind, forward)

    def _on_follow(self, event: viser.GuiEvent) -> None:
        if event.client is None:
            return
        with self._lock:
            self.following = bool(self._follow.value)
            if self.following:
                self._show(self.replay.n - 1, user=False)

    def _set_trail(self, seconds: float) -> None:
        with self._lock:
            self.scene.trail_seconds = float(seconds)
            self.scene.show(self.frame)

    def _set_plot_window(self, seconds: float) -> None:
        with self._lock:
            if self.plots.zoom is not None:
                self.zoom(None)  # and its notice goes with it
            self.plots.window_seconds = float(seconds)
            self._plots_dirty = True

    def _set_channel(self, channel: str) -> None:
        with self._lock:
            self.plots.set_channel(channel)
            self._plots_dirty = True

    # ------------------------------------------------------------------ showing

    def _seek_click(self, value: str) -> None:
        """An arrow key, or a click, drag or double-click on a plot (`plots.PAGE_SCRIPT`):
        step, go to the time under it, zoom every plot to the dragged span, or unzoom. The
        plots share their x range (`PlotPanel.span`), so a fraction of the width names one
        time."""
        words = value.split("|")[:-1]  # the last word counts the clicks
        if words[:1] == ["key"]:  # an arrow key (`plots.ARROW_STEPS`), and its presses so far
            if len(words) == 3 and words[1] in STEP_OPTIONS and words[2].isdigit():
                count = int(words[2])  # quick presses reach us as one message: count them
                presses = count - self._presses.get(words[1], 0)
                self._presses[words[1]] = count
                if presses > 0:
                    self.nudge(words[1], presses)
            return
        try:
            fractions = [float(w) for w in words if w not in ("zoom", "unzoom")]
        except ValueError:
            return
        if not all(0.0 <= f <= 1.0 for f in fractions):
            return
        with self._lock:
            low, high = self.plots.span
            times = [low + f * (high - low) for f in fractions]
            if words[:1] == ["unzoom"]:
                self.zoom(None)
            elif words[:1] == ["zoom"] and len(times) == 2:
                self.zoom((times[0], times[1]))
            elif len(times) == 1:
                self._show(self._frame_at(times[0]), user=True)

    def zoom(self, span: tuple[float, float] | None) -> None:
        """Show every plot over one span of simulated seconds, whatever the frame (None:
        back to the window that follows the timeline)."""
        with self._lock:
            if span is not None and abs(span[1] - span[0]) < self.replay.dt:
                return  # narrower than one step: nothing to show
            self.plots.set_zoom(span)
            self._plots_dirty = True
            if span is None:
                self._note("")
            else:
                low, high = self.plots.zoom
                self._note(f"plots zoomed to {low:.2f} .. {high:.2f} s: double-click a plot"
                           " or move the plot window to unzoom")  # fmt: skip

    def _frame_at(self, seconds: float) -> int:
        """The first row at or after a simulated time (the last row if the run is shorter)."""
        return int(np.clip(np.searchsorted(self.replay.time, seconds), 0, self.replay.n - 1))

    def _start_frame(self) -> int:
        return self.replay.n - 1 if self.following else 0

    def _show(self, frame: int, user: bool) -> None:
        """Pose the scene at a frame and move the slider; plots follow at their own rate."""
        last = self.replay.n - 1
        frame = int(np.clip(frame, 0, last))
        self.frame = frame
        self.scene.show(frame)
        if self.camera_mode == "follow":
            self._place_cameras()
        if self._slider.value != frame:
            self._slider.value = frame
        if user and self.replay.running:
            self.following = frame == last
            self._follow.value = self.following
        if user:
            self._note("")  # a notice ("no next death") answers the last move only
        self._plots_dirty = True

    def _note(self, text: str) -> None:
        self._notice.content = f"*{text}*" if text else ""

    def _refresh_plots(self) -> None:
        self.plots.show(self.frame)
        self._readout.content = readout(self.replay, self.frame)
        self._inspect.content = inspection(self.replay, self.frame, self.inspected)
        self._plots_dirty = False

    def _play_loop(self) -> None:
        playback = self.style.playback
        period = 1.0 / playback.render_hz
        plot_period = 1.0 / playback.plot_hz
        last_tick = last_plot = time.monotonic()
        carried = 0.0  # simulated seconds not yet shown (less than one step)
        while not self._stop.is_set():
            now = time.monotonic()
            with self._lock:
                if self.playing:
                    carried += (now - last_tick) * self.speed
                    steps = int(carried / self.replay.dt)
                    carried -= steps * self.replay.dt
                    last = self.replay.n - 1
                    if steps and self.frame < last:
                        self._show(self.frame + steps, user=False)
                    elif self.frame >= last and not self.replay.running:
                        self.play(False)
                else:
                    carried = 0.0
                if self._plots_dirty and now - last_plot >= plot_period:
                    self._refresh_plots()
                    last_plot = now
            last_tick = now
            self._stop.wait(period)

    # ------------------------------------------------------------------ live runs

    def _start_follower(self) -> None:
        if not self.replay.running:
            return
        thread = threading.Thread(
            target=self._follow_loop, args=(self._generation, self.trial.folder), daemon=True
        )
        self._threads.append(thread)
        thread.start()

    def _follow_loop(self, generation: int, folder: Path) -> None:
        """Reload the run whenever it writes; stops once it finished or failed."""
        watcher = RunWatcher(folder)  # unprimed: its first poll reloads, so no write is missed
        while not self._stop.wait(self.style.playback.follow_poll_seconds):
            if generation != self._generation:
                return
            # Unchanged files, and its process alive: nothing new. A process that died
            # without a last write (killed) is noticed here, and the run reloaded as stopped.
            if not watcher.changed() and self.replay.running:
                continue
            try:
                if self.app.reload_at_idle:  # the heavy part, reading the rows, at idle priority
                    thread_priority(idle=True)
                replay = load_replay(folder, model=(self.replay.model, self.replay.model_xml))
            except RunFolderError as error:  # mid-write, say: the next poll tries again
                self._note(f"could not reload: {error}")
                watcher.forget()
                continue
            finally:  # never hold the lock at idle priority: the page would wait on it
                if self.app.reload_at_idle:
                    thread_priority(idle=False)
            with self._lock:
                if generation != self._generation:
                    return
                self.replay = replay
                if self.trial == self.app.trial:  # a page opened next starts from here
                    self.app.replay = replay
                self.scene.set_replay(replay)
                self.plots.set_replay(replay)
                if not replay.running:
                    self.following = False
                self._sync_run_widgets()
                self._note("" if replay.running else f"run {records.describe_state(replay.status)}")
                self._show(replay.n - 1 if self.following else self.frame, user=False)
            if not replay.running:
                self._run_ended()
                return

    def _run_ended(self) -> None:
        self.app._run_ended()


def serve(
    path: Path,
    host: str = DEFAULT_HOST,
    port: int = DEFAULT_PORT,
    style: ViewerStyle | None = None,
    on_run_end: Callable[[], None] | None = None,
    reload_at_idle: bool = False,
) -> ViewerApp:
    """Check PATH (run or sweep folder) completely, then start serving it.

    Every file is read and the MJCF compiled before the server binds a port, so a
    broken folder raises RunFolderError and nothing listens.
    """
    target = open_target(Path(path))
    trial, replay = first_replay(target)
    check_model(replay)
    return ViewerApp(target, trial, replay, host, port, style, on_run_end, reload_at_idle)


def export_frames(replay: Replay, fps: float, max_frames: int) -> np.ndarray:
    """Which rows an export shows: `fps` per simulated second, at most `max_frames`."""
    stride = max(1, int(round(1.0 / (fps * replay.dt))), int(np.ceil(replay.n / max_frames)))
    frames = np.arange(0, replay.n, stride)
    if frames[-1] != replay.n - 1:
        frames = np.append(frames, replay.n - 1)
    return frames


def export_html(
    path: Path,
    out: Path,
    fps: float = EXPORT_FPS,
    max_frames: int = EXPORT_MAX_FRAMES,
    style: ViewerStyle | None = None,
    overwrite: bool = False,
) -> Path:
    """Write a self-contained HTML replay of the run (a sweep's first trial).

    The 3D scene is recorded through viser's scene serializer, one pose per frame with
    the recorded time between frames, and embedded with viser's client: it plays, pauses
    and scrubs in a browser with no server. GUI panels are not part of a serialized scene,
    so the file is a page of our own (`page.export_page`) with the scene beside the plots
    and the readout. An existing `out` is replaced only with `overwrite`.
    """
    style = style or ViewerStyle()
    out = Path(out)
    if not out.parent.is_dir():
        raise RunFolderError(f"{out.parent} does not exist; create it or pick another --export")
    if out.is_dir():
        raise RunFolderError(f"{out} is a folder; --export names the HTML file to write")
    if out.exists() and not overwrite:
        raise RunFolderError(
            f"{out} exists; pass --overwrite to replace it, or pick another --export"
        )
    target = open_target(Path(path))
    trial, replay = first_replay(target)
    check_model(replay)
    server = _quiet_server(DEFAULT_HOST, 0)
    try:
        server.scene.set_up_direction("+z")
        scene = ReplayScene(server, replay, style.scene)
        position, look_at = scene.initial_camera()
        server.initial_camera.position = position
        server.initial_camera.look_at = look_at
        server.initial_camera.fov = np.deg2rad(style.scene.camera_fov_deg)
        frames = export_frames(replay, fps, max_frames)
        scene.show(int(frames[0]))
        serializer = server.get_scene_serializer()
        for before, after in itertools.pairwise(frames):
            serializer.insert_sleep(float(replay.time[after] - replay.time[before]))
            scene.show(int(after))
        title = f"{Path(trial.folder).name} · {replay.n} steps ({replay.n * replay.dt:.1f} s)"
        page = export_page(serializer.as_html(), replay, title, frames, style.plots)
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()
    temp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    try:
        temp.write_text(page, encoding="utf-8")
        os.replace(temp, out)
    finally:
        temp.unlink(missing_ok=True)
    return out
