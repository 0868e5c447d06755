"""The web viewer on real run folders: replayed poses, bad folders, live runs, sweeps,
a real browser (Playwright + Debian's chromium) on the served page and on an export."""

from __future__ import annotations

import contextlib
import io
import json
import os
import resource
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from PIL import Image

from emorl.experiments import folders, records
from emorl.experiments.config import RunConfig, replace
from emorl.experiments.process import _process_start
from emorl.experiments.records import RolloutWriter, RunFolderError, create_run_folder
from emorl.experiments.run import run
from emorl.viewer import launch_background
from emorl.viewer.app import View, ViewerApp, ViewerStyle, export_html, serve
from emorl.viewer.cli import main as cli_main
from emorl.viewer.data import EVENT_KINDS, next_event, open_target
from emorl.viewer.live import may_leave_idle, wait_for_rows
from emorl.viewer.scene import ROBOT_PATH
from emorl.viewer.style import PlaybackStyle

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-background-networking",
    "--disable-gpu",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
DOCS_SCREENSHOT = Path(__file__).resolve().parents[1] / "docs" / "figures" / "viewer.png"
DOCS_VIEWPORT = {"width": 1600, "height": 1000}
"""The docs screenshot's size: room for both panels and the arena between them. Only the
test that takes the screenshot uses it."""
VIEWPORT = {"width": 1000, "height": 700}
"""Every other page's size: software WebGL's cost per frame grows with the pixels, and a
page of 1600 x 1000 made the tests that wait on redraws 2 to 3 times slower."""
EXPORT_VIEWPORT = {"width": 800, "height": 600}
"""Software WebGL is slow; the export check only needs the canvas to draw."""
PLOT_TITLES = ("Emotion intensities", "Feeling vs sensation", "Hormones", "Energy", "Reward")
RUN_SECONDS = 10.0
"""Long enough for seed 1's robot to leave its start and follow a wall."""
SETTLE_S = 1.5
"""Wall time for the page to receive and draw a change (software WebGL is slow)."""
LOAD_TIMEOUT_MS = 60_000
"""How long a page may take to load or show a window: software WebGL on 2 busy cores
took over 30 s at times. A wait, not a measurement: a page that never shows still fails."""
SCENE_CANVAS = "canvas:not(.uplot canvas)"
"""viser's 3D canvas; the plots are canvases too."""
REHIDE_TIMEOUT_MS = 10_000
"""How long the page may take to hide a hidden line again in a rebuilt chart (it looks
every 300 ms), or to show it on a click; past it the line has come back (or stayed)."""
LIVE_CHUNK = 100
LIVE_TIMEOUT_S = 10.0
LIVE_POLL_S = 0.1
POSE_ATOL = 1e-9
MIN_SPREAD = 5.0
"""Grey levels (0..255): a drawn arena has walls, floor grid and lamps; blank has ~0."""


def _run(folder: Path, seed: int, **changes) -> Path:
    config = replace(
        RunConfig(),
        {
            "seed": seed,
            "quick": True,
            "quick_duration": RUN_SECONDS,
            "out": str(folder),
            "overwrite": True,
            "progress": False,
            "figures": False,
            **changes,
        },
    )
    return run(config)


@pytest.fixture(scope="module")
def sweep(tmp_path_factory) -> Path:
    """A sweep folder of three real runs (two conditions), as `emorl sweep` lays it out."""
    root = tmp_path_factory.mktemp("sweep")
    trials = [("learned", 1), ("learned", 2), ("random", 1)]
    for condition, seed in trials:
        changes = {"mind.controller.selection": condition}
        _run(root / f"{condition}-{seed}", seed, **changes)
    pending = [("random", 2)]  # listed but not written yet, as in a sweep in progress
    sweep = {
        "trials": [
            {"condition": c, "seed": s, "folder": f"{c}-{s}", "state": "finished"}
            for c, s in trials + pending
        ]
    }
    (root / "sweep.json").write_text(json.dumps(sweep))
    return root


@pytest.fixture(scope="module")
def run_folder(sweep: Path) -> Path:
    return sweep / "learned-1"


class ProtocolPage:
    """A page as viser's client opens one (its websocket, then its first camera report,
    after which viser counts it as connected), without drawing: a real connection, for
    the tests that drive a view through its methods rather than through chromium."""

    def __init__(self, url: str):
        import msgspec
        import viser
        from viser._messages import ViewerCameraMessage
        from websockets.sync.client import connect

        protocol = f"viser-v{viser.__version__}"
        self.socket = connect(url.replace("http", "ws"), subprotocols=[protocol], max_size=None)
        camera = ViewerCameraMessage(wxyz=(1.0, 0.0, 0.0, 0.0), position=(0.0, 0.0, 1.0),
                                     fov=1.0, near=0.01, far=100.0, image_height=600,
                                     image_width=800, look_at=(0.0, 0.0, 0.0),
                                     up_direction=(0.0, 0.0, 1.0))  # fmt: skip
        self.socket.send(msgspec.msgpack.encode(camera.as_serializable_dict()))
        self._reader = threading.Thread(target=self._drain, daemon=True)
        self._reader.start()

    def _drain(self) -> None:
        """Read what the server sends, as a page would, so that it never waits on us."""
        with contextlib.suppress(Exception):
            while True:
                self.socket.recv()

    def close(self) -> None:
        self.socket.close()


@pytest.fixture()
def viewer(run_folder: Path):
    served = serve(run_folder, port=0)
    yield served
    served.close()


@pytest.fixture()
def app(viewer: ViewerApp):
    """The view of one page (a `ProtocolPage`) on the run folder."""
    page = ProtocolPage(viewer.url)
    yield viewer.view(timeout=LOAD_TIMEOUT_MS / 1000)
    page.close()


@contextlib.contextmanager
def _served_view(path: Path, **options):
    """A viewer on a run or sweep folder, and the view of one `ProtocolPage` on it."""
    served = serve(path, port=0, **options)
    page = None
    try:
        page = ProtocolPage(served.url)
        yield served.view(timeout=LOAD_TIMEOUT_MS / 1000)
    finally:  # the views stop before their page goes, so nothing is sent to a closed page
        served.close()
        if page is not None:
            page.close()


@pytest.fixture(scope="module")
def browser():
    """Debian's chromium through Playwright; missing chromium is a failure, not a skip."""
    if not CHROMIUM.exists():
        pytest.fail(
            f"{CHROMIUM} is missing: the viewer's browser tests need Debian's chromium"
            " (apt-get install chromium fonts-dejavu-core)",
            pytrace=False,
        )
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        chromium = playwright.chromium.launch(
            executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS
        )
        yield chromium
        chromium.close()


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _port_open(port: int) -> bool:
    with socket.socket() as probe:
        probe.settimeout(0.5)
        return probe.connect_ex(("127.0.0.1", port)) == 0


def _recorded_pose(folder: Path) -> np.ndarray:
    """x, y, heading read straight from the Parquet file, not through the viewer."""
    table = pq.read_table(folder / folders.ROLLOUT_FILE, columns=["x", "y", "heading"])
    return np.stack([table.column(c).to_numpy() for c in ("x", "y", "heading")], axis=1)


def _robot(app: View):
    handle = app.client.scene.get_handle_by_name(ROBOT_PATH)
    assert handle is not None, "the scene has no robot frame"
    return handle


def _wait(condition, timeout: float = LIVE_TIMEOUT_S, poll: float = 0.1) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(poll)
    return condition()


def _close_notifications(page) -> None:
    """Software WebGL makes viser show a warning toast; it would cover the scene.

    Clicked from JavaScript: Playwright's click waits for the toast's animation to end.
    """
    page.evaluate(
        "document.querySelectorAll('.mantine-Notification-closeButton').forEach(b => b.click())"
    )


def _wait_for_scene(page) -> None:
    """Wait for the 3D canvas and for viser's fade-in (the canvas is near-transparent
    until the environment map has loaded, which takes seconds in software WebGL)."""
    page.wait_for_selector(SCENE_CANVAS, timeout=LOAD_TIMEOUT_MS)
    page.wait_for_function(
        "sel => getComputedStyle(document.querySelector(sel)).opacity === '1'",
        arg=SCENE_CANVAS,
        timeout=LOAD_TIMEOUT_MS,
    )


MOVED = 10.0
"""Mean grey-level change of the 3D view beyond which the camera has moved (one step of
the robot changes a few pixels; a turned view changes most of them)."""


def _view_change(page, first: bytes, second: bytes) -> float:
    """Mean absolute grey-level change of the 3D canvas between two page screenshots."""
    box = page.locator(SCENE_CANVAS).first.bounding_box()
    crop = (box["x"], box["y"], box["x"] + box["width"], box["y"] + box["height"])
    a, b = (np.asarray(Image.open(io.BytesIO(p)).convert("L").crop(crop), float)
            for p in (first, second))  # fmt: skip
    return float(np.abs(a - b).mean())


def _plots_fit(page) -> None:
    """Every plot of the open tab lies inside the window (no scrolling to reach one), with
    an axis title on each axis and a hover legend."""
    boxes = page.evaluate(
        """() => [...document.querySelectorAll('.uplot')]
            .map(u => u.getBoundingClientRect()).filter(b => b.width > 0)
            .map(b => [b.top, b.bottom])"""
    )
    assert len(boxes) >= 3, boxes
    assert max(bottom for _, bottom in boxes) <= page.viewport_size["height"], boxes
    assert page.locator(".uplot .u-legend.u-live").count() >= 3, "the legends do not hover"
    shown = page.evaluate(
        """() => [...document.querySelectorAll('.uplot .u-legend tr.u-series')]
            .filter(r => r.getBoundingClientRect().height > 0).map(r => r.innerText)"""
    )
    assert shown and not any(label.startswith("now") for label in shown), shown


@contextlib.contextmanager
def _viewer_page(browser, viewer: ViewerApp):
    """A chromium page on the viewer, and that page's own view: the 3D scene loaded,
    software-WebGL toasts closed."""
    page = browser.new_page(viewport=VIEWPORT)
    before = len(viewer.views)
    try:
        page.goto(viewer.url)
        view = viewer.view(index=before, timeout=LOAD_TIMEOUT_MS / 1000)
        _wait_for_scene(page)
        _close_notifications(page)
        yield page, view
    finally:
        page.close()


def _canvas_spread(page, png: bytes) -> float:
    """Grey-level spread of the 3D canvas in a page screenshot: 0 for a blank canvas."""
    box = page.locator(SCENE_CANVAS).first.bounding_box()
    image = Image.open(io.BytesIO(png)).convert("L")
    crop = image.crop((box["x"], box["y"], box["x"] + box["width"], box["y"] + box["height"]))
    return float(np.asarray(crop, dtype=np.float64).std())


# --------------------------------------------------------------------------- replay


def test_replayed_pose_equals_recorded_pose(app: View, run_folder: Path):
    recorded = _recorded_pose(run_folder)
    z = float(app.replay.model.body("khepera").pos[2])
    robot = _robot(app)
    for frame in np.linspace(0, len(recorded) - 1, 7).astype(int):
        app.set_frame(int(frame))
        x, y, heading = recorded[frame]
        np.testing.assert_allclose(robot.position, [x, y, z], atol=POSE_ATOL)
        w, qx, qy, qz = robot.wxyz
        assert abs(qx) < POSE_ATOL and abs(qy) < POSE_ATOL
        np.testing.assert_allclose(2.0 * np.arctan2(qz, w), heading, atol=POSE_ATOL)


def test_lamps_rays_and_wheels_follow_the_rows(app: View):
    replay, scene = app.replay, app.scene
    frame = replay.n // 2
    app.set_frame(frame)
    for i, lit in enumerate(replay.lamp_lit[frame]):
        assert scene.lamp_lit_nodes[i].visible == lit
        assert scene.lamp_dark_nodes[i].visible == (not lit)
    assert scene.ir_range == pytest.approx(0.06)  # the last ir_table_distance entry
    assert scene.ir_rays.points.shape == (replay.ir.shape[1], 2, 3)
    lengths = np.linalg.norm(np.diff(scene.ir_rays.points, axis=1)[:, 0], axis=1)
    np.testing.assert_allclose(lengths, scene.ir_range, rtol=1e-6)
    assert len(scene.spinners) == 2, "both wheels should spin from the recorded speeds"
    before = [s.handle.wxyz.copy() for s in scene.spinners]
    app.set_frame(replay.n - 1)
    after = [s.handle.wxyz for s in scene.spinners]
    assert any(not np.allclose(b, a) for b, a in zip(before, after, strict=True))


@contextlib.contextmanager
def _every_event(replay):
    """The short test run makes decisions only: give its replay two events of every kind,
    interleaved, for the length of a test."""
    saved = dict(replay.events)
    step = replay.n // (2 * len(EVENT_KINDS) + 1)
    for i, kind in enumerate(EVENT_KINDS):
        replay.events[kind] = np.array([step * (i + 1), step * (i + 1 + len(EVENT_KINDS))])
    try:
        yield
    finally:
        replay.events.clear()
        replay.events.update(saved)


def test_events_are_read_from_the_rollout_columns():
    from emorl.viewer.data import _events

    columns = {"deaths": np.array([0, 0, 1, 1, 2]), "bump": np.array([0, 1, 0, 1, 0]),
               "decision": np.array([1, 0, 0, 1, 0])}  # fmt: skip
    dominant = np.array(["happiness", "happiness", "fear", "fear", "happiness"])
    events = _events(columns, dominant)
    expected = {"decision": [0, 3], "death": [2, 4], "collision": [1, 3], "emotion": [2, 4]}
    assert set(events) == set(EVENT_KINDS)
    for kind, frames in expected.items():
        np.testing.assert_array_equal(events[kind], frames, err_msg=kind)


def test_timeline_jumps_to_each_event(app: View, run_folder: Path):
    table = records.load_rollout(run_folder)
    decisions = np.flatnonzero(table.column("decision").to_numpy(zero_copy_only=False))
    assert len(decisions) > 1
    np.testing.assert_array_equal(app.replay.events["decision"], decisions)
    with _every_event(app.replay):
        for kind in EVENT_KINDS:
            first, second = (int(f) for f in app.replay.events[kind])
            app.set_frame(0)
            assert app.jump(kind) == first and app.frame == first, kind
            assert app.jump(kind) == second, kind
            assert app.jump(kind) is None and app.frame == second, kind
            assert app.jump(kind, forward=False) == first, kind
        app.set_frame(0)
        assert app.jump("any") == min(int(f[0]) for f in app.replay.events.values())


def test_play_pause_and_speed(app: View):
    app.set_frame(0)
    app.set_speed(16.0)
    app.play()
    assert _wait(lambda: app.frame > 0, timeout=5.0), "playback did not advance"
    app.play(False)
    time.sleep(SETTLE_S / 3)
    paused_at = app.frame
    time.sleep(SETTLE_S / 3)
    assert app.frame == paused_at, "playback went on after pause"
    with pytest.raises(ValueError):
        app.set_speed(3.0)


# --------------------------------------------------------------------------- bad input


def _truncated_copy(run_folder: Path, tmp_path: Path) -> Path:
    broken = tmp_path / "truncated"
    shutil.copytree(run_folder, broken)
    rollout = broken / folders.ROLLOUT_FILE
    rollout.write_bytes(rollout.read_bytes()[: rollout.stat().st_size // 2])
    return broken


def _bad_folders(run_folder: Path, tmp_path: Path) -> dict[str, Path]:
    not_run = tmp_path / "not-a-run"
    not_run.mkdir()
    (not_run / "notes.txt").write_text("hello")
    bad_model = tmp_path / "bad-model"
    shutil.copytree(run_folder, bad_model)
    (bad_model / "model.xml").write_text("<mujoco><worldbody><geom type='nope'/></worldbody>")
    no_sensor = tmp_path / "no-ir3"
    shutil.copytree(run_folder, no_sensor)
    xml = (no_sensor / "model.xml").read_text()
    # Renamed everywhere (site and sensor), so the MJCF compiles but lacks the site.
    (no_sensor / "model.xml").write_text(xml.replace('"ir3"', '"ir3_gone"'))
    return {
        "does not exist": tmp_path / "missing",
        "has no site 'ir3'": no_sensor,
        "truncated or corrupt": _truncated_copy(run_folder, tmp_path),
        "neither a run folder": not_run,
        "not valid MJCF": bad_model,
    }


def test_bad_folders_fail_in_one_line_before_serving(run_folder: Path, tmp_path: Path):
    for expected, folder in _bad_folders(run_folder, tmp_path).items():
        port = _free_port()
        with pytest.raises(RunFolderError) as error:
            serve(folder, port=port)
        message = str(error.value)
        assert expected in message and "\n" not in message
        assert not _port_open(port), f"a server is listening after {expected!r}"
        with pytest.raises(SystemExit) as exit_:
            cli_main([str(folder), "--port", str(port)])
        assert str(exit_.value).startswith("emorl view: ") and "\n" not in str(exit_.value)
        assert not _port_open(port)


def test_cli_module_prints_a_one_line_error(run_folder: Path, tmp_path: Path):
    broken = _truncated_copy(run_folder, tmp_path)
    result = subprocess.run(
        [sys.executable, "-m", "emorl.viewer", str(broken)], capture_output=True, text=True
    )
    assert result.returncode == 1
    assert result.stderr.count("\n") == 1 and result.stderr.startswith("emorl view: ")


# --------------------------------------------------------------------------- live runs


def test_waiting_for_a_live_run_loads_no_numpy():
    """--follow waits on the file names before it loads numpy, pyarrow or MuJoCo."""
    code = "import sys, emorl.viewer.live; print('numpy' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "False"


def _steps_as_values(table, schema) -> list[dict]:
    """A rollout's rows as the writer takes them: one (1, width) array per column group."""
    out = []
    for row in table.to_pylist():
        values = {}
        for column in schema:
            if column.kind == "string":
                values[column.key] = np.array([column.categories.index(row[column.key])])
            else:
                values[column.key] = np.array([[row[name] for name in column.names]])
        out.append(values)
    return out


def _live_copy(run_folder: Path, tmp_path: Path) -> tuple[Path, RolloutWriter, list]:
    """A run in progress made of a finished one: its folder with the finished run's
    config, metadata and model, the real writer on it, and the rows to write."""
    from emorl.mind.behaviours import BEHAVIOURS

    schema = records.rollout_schema(BEHAVIOURS, n_lamps=3)
    rows = _steps_as_values(records.load_rollout(run_folder), schema)
    live = create_run_folder(tmp_path / "live")
    for name in (folders.CONFIG_FILE, folders.METADATA_FILE, folders.MODEL_FILE):
        shutil.copy(run_folder / name, live / name)
    return live, RolloutWriter([live], [schema], chunk_rows=LIVE_CHUNK), rows


def test_live_run_is_followed_until_the_user_scrubs_back(
    run_folder: Path, tmp_path: Path, monkeypatch, browser
):
    """Replays a finished run's rows through the real writer, as a run in progress would;
    ticking *Follow live end* in chromium follows again; the reloads run at idle CPU
    priority, the page's side at normal priority."""
    from emorl.viewer import app as viewer_app

    policies = []

    def reload(*args, **kwargs):  # the real reload, noting a follower's CPU policy
        if "_follow_loop" in threading.current_thread().name:  # not a page's first load
            policies.append(os.sched_getscheduler(0))
        return load_replay(*args, **kwargs)

    load_replay = viewer_app.load_replay
    monkeypatch.setattr(viewer_app, "load_replay", reload)

    live, writer, rows = _live_copy(run_folder, tmp_path)
    waited = threading.Thread(
        target=wait_for_rows, args=(live, LIVE_POLL_S, LIVE_TIMEOUT_S, lambda _: None)
    )
    waited.start()
    for row in rows[: 2 * LIVE_CHUNK]:
        writer.append(row)
    waited.join(timeout=LIVE_TIMEOUT_S)
    assert not waited.is_alive(), "wait_for_rows did not see the first part"
    style = ViewerStyle(playback=PlaybackStyle(follow_poll_seconds=LIVE_POLL_S))
    served = serve(live, port=0, style=style, reload_at_idle=True)
    try:
        with _viewer_page(browser, served) as (page, viewer):
            assert viewer.replay.running and viewer.following
            assert viewer.frame == 2 * LIVE_CHUNK - 1
            for row in rows[2 * LIVE_CHUNK : 4 * LIVE_CHUNK]:
                writer.append(row)
            assert _wait(lambda: viewer.replay.n == 4 * LIVE_CHUNK), "new parts not loaded"
            assert _wait(lambda: viewer.frame == 4 * LIVE_CHUNK - 1), "it left the live end"
            viewer.set_frame(10)  # the user scrubs back: stay there while the run goes on
            assert not viewer.following
            box = page.get_by_role("checkbox", name="Follow live end")
            assert _wait(lambda: not box.is_checked(), timeout=10.0), "the box stayed ticked"
            box.click()  # ticking it in the page follows the live end again
            assert _wait(lambda: viewer.following and viewer.frame == 4 * LIVE_CHUNK - 1)
            viewer.set_frame(10)
            for row in rows[4 * LIVE_CHUNK :]:
                writer.append(row)
            writer.close_all()
            assert _wait(lambda: not viewer.replay.running), "the finished run was not reloaded"
            assert viewer.replay.n == len(rows) and viewer.frame == 10
            page.screenshot(path=str(tmp_path / "live.png"))
    finally:
        served.close()
    assert policies and set(policies) == {os.SCHED_IDLE}, policies
    assert os.sched_getscheduler(0) == os.SCHED_OTHER


def test_a_page_opened_later_shows_the_live_run_as_it_is_now(run_folder: Path, tmp_path):
    """A page opened while no page followed the run reads it afresh: not the rows the
    viewer had when the last page left, and not 'running' once it has finished."""

    live, writer, rows = _live_copy(run_folder, tmp_path)
    for row in rows[: 2 * LIVE_CHUNK]:
        writer.append(row)
    served = serve(live, port=0)
    try:
        assert served.replay.n == 2 * LIVE_CHUNK
        for row in rows[2 * LIVE_CHUNK : 4 * LIVE_CHUNK]:  # written with no page open
            writer.append(row)
        first = ProtocolPage(served.url)
        view = served.view(timeout=LOAD_TIMEOUT_MS / 1000)
        assert view.replay.n == 4 * LIVE_CHUNK and view.following
        first.close()
        assert _wait(lambda: not served.views), "the first page's view stayed"
        for row in rows[4 * LIVE_CHUNK :]:
            writer.append(row)
        writer.close_all()  # the run ends while no page follows it
        second = ProtocolPage(served.url)
        try:
            view = served.view(timeout=LOAD_TIMEOUT_MS / 1000)
            assert view.replay.n == len(rows) and not view.replay.running
            assert not view.following
        finally:
            second.close()
    finally:
        served.close()


def test_a_followed_run_whose_process_dies_without_a_word_reads_as_stopped(
    run_folder: Path, tmp_path
):
    """A run killed between two writes leaves its files as they were: the follower notices
    the dead process itself, reloads once and stops following."""
    from emorl.experiments.process import writer

    live, run, rows = _live_copy(run_folder, tmp_path)
    for row in rows[: 2 * LIVE_CHUNK]:
        run.append(row)
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    try:  # the run's process, as status.json names it, is the child
        status = records.read_status(live)
        mine = writer()
        assert all(status[k] == v for k, v in mine.items())
        theirs = {**mine, "pid": child.pid, "start": _process_start(child.pid)}
        (live / folders.STATUS_FILE).write_text(json.dumps({**status, **theirs}))
        served = serve(live, port=0, style=ViewerStyle(playback=PlaybackStyle(
            follow_poll_seconds=LIVE_POLL_S)))  # fmt: skip
        try:
            page = ProtocolPage(served.url)
            view = served.view(timeout=LOAD_TIMEOUT_MS / 1000)
            assert view.following and view.replay.running
            time.sleep(4 * LIVE_POLL_S)  # the follower's first poll has read the files
            child.kill()
            child.wait()
            assert _wait(lambda: not view.following, timeout=10.0), "still following"
            assert not view.replay.running and "stopped" in view._notice.content
            page.close()
        finally:
            served.close()
    finally:
        child.kill()
        child.wait()


def test_only_a_thread_that_may_come_back_goes_idle():
    """Linux refuses an ordinary user's way back from SCHED_IDLE unless RLIMIT_NICE admits
    its nice value; a viewer that went idle there would stay idle, lock and all."""
    assert may_leave_idle(euid=0, nice_limit=0, nice=0)  # root
    assert not may_leave_idle(euid=1000, nice_limit=0, nice=0)  # the default limit
    assert not may_leave_idle(euid=1000, nice_limit=0, nice=19)
    assert may_leave_idle(euid=1000, nice_limit=20, nice=0)  # nice 0 admitted
    assert not may_leave_idle(euid=1000, nice_limit=10, nice=5)  # only nice >= 10
    assert may_leave_idle(euid=1000, nice_limit=resource.RLIM_INFINITY, nice=0)


def test_launch_background_serves_the_run(run_folder: Path):
    port = _free_port()
    process = launch_background(run_folder, port=port)
    try:
        assert _wait(lambda: _port_open(port), timeout=30.0), "the background viewer never served"
        assert process.poll() is None
    finally:
        process.terminate()
        process.wait(timeout=10)


# --------------------------------------------------------------------------- sweeps


def test_sweep_switches_runs_without_restarting(sweep: Path):
    target = open_target(sweep)
    assert target.is_sweep and target.conditions == ["learned", "random"]
    assert target.seeds("learned") == [1, 2] and target.seeds("random") == [1, 2]
    with _served_view(sweep) as viewer:
        port = viewer.app.server.get_port()
        assert viewer.trial.condition == "learned" and viewer.trial.seed == 1
        assert viewer._condition.options == ("learned", "random")
        viewer._set_trail(123.0)  # the user's trail length carries over to the next trial
        viewer.select("random", 1)
        assert viewer.replay.folder == sweep / "random-1"
        assert viewer.scene.trail_seconds == 123.0
        assert not viewer.plots.handles["q"].visible, "a random controller has no Q values"
        viewer.set_frame(viewer.replay.n - 1)
        x, y, _ = _recorded_pose(sweep / "random-1")[-1]
        np.testing.assert_allclose(_robot(viewer).position[:2], [x, y], atol=POSE_ATOL)
        viewer.set_frame(123)
        viewer.select("learned", 2)  # another trial opens at the same simulated time
        assert viewer.replay.folder == sweep / "learned-2"
        assert viewer.frame == 123 and viewer.replay.time[123] == pytest.approx(123 * 0.02)
        viewer.select("random", 2)  # not written yet: say so and keep showing learned-2
        assert viewer.replay.folder == sweep / "learned-2"
        assert "does not exist" in viewer._notice.content
        assert (viewer._condition.value, viewer._seed.value) == ("learned", "2")
        # The Q plot, hidden for a baseline, shows the window of the time it comes back at.
        viewer.select("random", 1)
        viewer.set_frame(viewer.replay.n - 1)
        viewer.select("learned", 1)
        with viewer._lock:
            viewer._refresh_plots()
            assert tuple(viewer.plots.handles["q"].scales["x"]["range"]) == viewer.plots.span
        assert viewer.app.server.get_port() == port


def test_of_two_quick_picks_the_last_is_shown_whichever_loads_first(sweep: Path, monkeypatch):
    """Trial picks run on viser's thread pool side by side; a slow load of an earlier pick
    must not replace the later one, and the pickers must say what is shown."""
    from emorl.viewer import app as viewer_app

    load_replay = viewer_app.load_replay

    def slow_for_random(folder, *args, **kwargs):
        if folder.name == "random-1":
            time.sleep(2.0)
        return load_replay(folder, *args, **kwargs)

    monkeypatch.setattr(viewer_app, "load_replay", slow_for_random)
    with _served_view(sweep) as viewer:
        earlier = threading.Thread(target=viewer.select, args=("random", 1))
        earlier.start()
        time.sleep(0.5)
        assert viewer.select("learned", 2)  # the later pick, loaded first
        earlier.join()
        assert viewer.replay.folder == sweep / "learned-2"
        assert (viewer._condition.value, viewer._seed.value) == ("learned", "2")


@pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection")
def test_a_page_closed_while_its_view_is_built_leaves_no_view(run_folder: Path, monkeypatch):
    from emorl.viewer import app as viewer_app

    built = threading.Event()
    aim = viewer_app.View._aim_camera

    def slow_aim(self):  # the build takes a while, as on a busy machine
        time.sleep(1.5)
        aim(self)
        built.set()

    monkeypatch.setattr(viewer_app.View, "_aim_camera", slow_aim)
    served = serve(run_folder, port=0)
    try:
        page = ProtocolPage(served.url)
        time.sleep(0.5)
        page.close()  # closed before its view is ready
        assert built.wait(timeout=30.0)
        time.sleep(1.0)
        assert not served.views, "a view of a closed page was kept (and its threads ran on)"
    finally:
        served.close()


# --------------------------------------------------------------------------- browser


def test_browser_shows_scene_plots_and_moves_the_robot(viewer: ViewerApp, browser, tmp_path):
    page = browser.new_page(viewport=DOCS_VIEWPORT)
    try:
        page.goto(viewer.url)
        app = viewer.view(timeout=LOAD_TIMEOUT_MS / 1000)
        _wait_for_scene(page)
        labels = ["Timeline", "Play", "Next", *PLOT_TITLES[:3]]
        page.wait_for_function(
            "labels => labels.every(l => document.body.innerText.includes(l))",
            arg=labels,
            timeout=LOAD_TIMEOUT_MS,
        )
        _close_notifications(page)
        _plots_fit(page)
        page.get_by_role("tab", name="Energy & learning").click()
        page.wait_for_function(
            "labels => labels.every(l => document.body.innerText.includes(l))",
            arg=list(PLOT_TITLES[3:]),
            timeout=LOAD_TIMEOUT_MS,
        )
        _plots_fit(page)
        page.get_by_role("tab", name="Emotions").click()
        _close_notifications(page)
        robot = _robot(app)
        app.set_frame(0)
        time.sleep(SETTLE_S)
        start = robot.position.copy()
        first = page.screenshot()
        page.get_by_role("button", name="+1 s").click()  # the user nudges the timeline
        assert _wait(lambda: app.frame == round(1.0 / app.replay.dt))
        closest = int(np.argmax(app.replay.ir.max(axis=1)))  # red rays make a telling picture
        app.set_frame(closest if closest > 0 else app.replay.n - 1)
        time.sleep(SETTLE_S)
        assert np.linalg.norm(robot.position[:2] - start[:2]) > app.scene.style.trail_thickness
        last = page.screenshot(path=str(tmp_path / "viewer.png"))
        assert first != last, "the page did not change when the timeline moved"
        assert _canvas_spread(page, last) > MIN_SPREAD, "the 3D view is blank"
        if os.environ.get("EMORL_UPDATE_DOCS"):  # refresh the docs' picture on request only
            DOCS_SCREENSHOT.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(tmp_path / "viewer.png", DOCS_SCREENSHOT)
    finally:
        page.close()


def test_an_export_never_replaces_a_file_unless_told(run_folder: Path, tmp_path):
    existing = tmp_path / "notes.html"
    existing.write_text("my notes")
    with pytest.raises(RunFolderError, match="exists; pass --overwrite"):
        export_html(run_folder, existing)
    assert existing.read_text() == "my notes"
    export_html(run_folder, existing, max_frames=2, overwrite=True)
    assert "__VISER_EMBED_DATA__" in existing.read_text()


def test_exported_html_plays_without_a_server(run_folder: Path, browser, tmp_path):
    out = export_html(run_folder, tmp_path / "replay.html")
    html = out.read_text()
    assert "__VISER_EMBED_DATA__" in html
    page = browser.new_page(viewport=EXPORT_VIEWPORT)
    requests: list[str] = []
    failed: list[str] = []
    console: list[str] = []
    page.on("request", lambda request: requests.append(request.url))
    page.on("requestfailed", lambda request: failed.append(request.url))
    page.on("console", lambda message: console.append(message.text))
    try:
        page.goto(out.as_uri())
        scene = page.frame_locator("iframe")  # viser's scene, in our page beside the plots
        frame = next(f for f in page.frames if f != page.main_frame)
        _wait_for_scene(frame)
        assert _wait(lambda: any("Embedded data loaded" in m for m in console)), console
        _close_notifications(frame)
        time.sleep(SETTLE_S)
        shot = page.screenshot(path=str(tmp_path / "export.png"))
        box = scene.locator(SCENE_CANVAS).first.bounding_box()
        image = Image.open(io.BytesIO(shot)).convert("L")
        crop = image.crop((box["x"], box["y"], box["x"] + box["width"], box["y"] + box["height"]))
        assert np.asarray(crop, float).std() > MIN_SPREAD, "the exported scene did not render"
        # the plots and the readout, offline, with a slider of their own
        titles = page.locator("figcaption").all_inner_texts()
        assert set(PLOT_TITLES) <= {t.split(":")[0] for t in titles} | set(titles), titles
        assert page.locator("svg.plot polyline").count() >= len(PLOT_TITLES)
        first = page.locator("#readout").inner_text()
        now = page.locator("svg.plot .now").first.get_attribute("x1")
        last = page.locator("#time").get_attribute("max")
        page.locator("#time").fill(last)
        assert page.locator("#readout").inner_text() != first and first.startswith("t = 0.00 s")
        assert page.locator("svg.plot .now").first.get_attribute("x1") != now
    finally:
        page.close()
    assert not failed, f"failed requests: {failed}"
    remote = [u for u in requests if not u.startswith(("file:", "data:", "blob:"))]
    assert not remote, f"the export asked a server for {remote}"
    assert not any("Connecting to" in m for m in console)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--port", "99999"], "--port 99999: give a port 1 .. 65535"),
        (["--port", "-5"], "--port -5: give a port 1 .. 65535"),
        (["--host", "10.255.255.1", "--port", "8090"], "cannot listen there"),
        (["--host", "10.255.255.1"], "--host 10.255.255.1: cannot listen there"),
        (["--host", "no such host"], "does not resolve"),
        (["--port", "{taken}"], "is in use on 127.0.0.1; pick another"),
    ],
    ids=[
        "port too high",
        "negative port",
        "foreign host",
        "foreign host, no port",
        "unresolvable host",
        "port in use",
    ],
)
def test_a_bad_host_or_port_is_one_line_and_never_hangs(run_folder: Path, args, message):
    import socket

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = str(taken.getsockname()[1])
        argv = [a.replace("{taken}", port) for a in args]
        result = subprocess.run(
            [sys.executable, "-m", "emorl.cli", "view", str(run_folder), *argv],
            capture_output=True, text=True, timeout=60,
        )  # fmt: skip
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message.replace("{taken}", port) in lines[0], result.stderr


def test_a_notice_answers_the_last_move_only(viewer: ViewerApp, browser):
    """'No next death' goes away with the next move of the timeline and on a reload; the
    jump rows carry no half-sentence tooltip."""
    with _viewer_page(browser, viewer) as (page, app):
        text = lambda: page.evaluate("document.body.innerText")  # noqa: E731
        app.set_frame(app.replay.n - 1)
        page.get_by_role("button", name="decision").first.click()  # Next: none after the end
        assert _wait(lambda: "no next decision" in text(), timeout=10.0), text()
        page.get_by_role("button", name="-1 s").click()
        assert _wait(lambda: "no next decision" not in text(), timeout=10.0), "notice stayed"
        assert app.jump("decision", forward=True) is None  # the notice again, then a reload
        assert _wait(lambda: "no next decision" in text(), timeout=10.0)
        page.reload()
        _wait_for_scene(page)
        assert _wait(lambda: "no next decision" not in text(), timeout=10.0), "survived reload"
        assert "Jump back to the last" not in page.content()


def _step_box(page) -> str:
    """The value the page's Step slider shows in its number box."""
    return page.evaluate(
        """() => [...document.querySelectorAll('.mantine-Slider-root')].map(r =>
            r.parentElement.parentElement.querySelector('.mantine-NumberInput-input'))
            .filter(i => i && i.getBoundingClientRect().width > 0)[0].value"""
    )


def test_two_pages_on_one_server_keep_their_own_time(viewer: ViewerApp, browser, tmp_path):
    """Two people on one server: each page plays, steps and points its camera on its
    own, and neither moves the other's time (they shared one timeline before)."""
    with _viewer_page(browser, viewer) as (first, a), _viewer_page(browser, viewer) as (second, b):
        assert a is not b and len(viewer.views) == 2
        second_start = b.frame
        first.get_by_role("button", name="+1 s").click()  # the first user nudges a second
        one_second = round(1.0 / a.replay.dt)
        assert _wait(lambda: a.frame == one_second, timeout=10.0)
        second.get_by_role("button", name="+1", exact=True).click()  # the second, one step
        assert _wait(lambda: b.frame == second_start + 1, timeout=10.0)
        second.keyboard.press("Space")  # the second plays; the first stays where it was
        assert _wait(lambda: b.playing and b.frame > second_start + 1, timeout=10.0)
        time.sleep(SETTLE_S)
        assert not a.playing and a.frame == one_second
        assert _wait(lambda: _step_box(first) == str(one_second), timeout=10.0), _step_box(first)
        b.play(False)
        assert _wait(lambda: _step_box(second) == str(b.frame), timeout=10.0)
        assert _step_box(second) != _step_box(first)
        b.set_camera("top-down")
        assert a.camera_mode == "arena" and b.camera_mode == "top-down"
        assert not np.allclose(a.client.camera.position, b.client.camera.position)
        first.screenshot(path=str(tmp_path / "first.png"))
        second.screenshot(path=str(tmp_path / "second.png"))
    assert _wait(lambda: not viewer.views, timeout=10.0), "closed pages kept their views"


def test_the_step_box_holds_a_default_runs_six_digit_steps(viewer: ViewerApp, browser):
    """A default run has 180,000 steps; the slider's number box must show 179999 whole
    (it showed 149999 as '.49999'). Measured with the box's own font in chromium."""
    with _viewer_page(browser, viewer) as (page, app):
        room = page.evaluate(
            """() => [...document.querySelectorAll('.mantine-NumberInput-input')]
                .filter(i => i.getBoundingClientRect().width > 0).map(i => {
                  const s = getComputedStyle(i);
                  const c = document.createElement('canvas').getContext('2d');
                  c.font = s.font;
                  const pad = parseFloat(s.paddingLeft) + parseFloat(s.paddingRight);
                  const inner = i.clientWidth - pad;
                  return inner - c.measureText('179999').width; })"""
        )
        assert room and min(room) >= 0, f"a number box is too narrow by {-min(room):.1f} px"


def test_the_keyboard_plays_steps_and_jumps(viewer: ViewerApp, browser, tmp_path):
    """Space plays and pauses, J and L or the left and right arrows step, with shift a
    second, N jumps to the
    next event and shift+N back, 1 to the next decision: pressed in chromium, and the 3D
    view stays where it was (viser's camera keys are left alone)."""
    with _viewer_page(browser, viewer) as (page, app):
        page.mouse.click(VIEWPORT["width"] // 2, VIEWPORT["height"] // 2)  # focus the 3D view
        for frame in (99, 100):  # viser redraws on change only: the second move redraws the
            app.set_frame(frame)  # view once the environment map's lighting has loaded
            time.sleep(SETTLE_S)
        before = page.screenshot()
        page.keyboard.press("L")
        assert _wait(lambda: app.frame == 101, timeout=10.0), app.frame
        page.keyboard.press("J")
        assert _wait(lambda: app.frame == 100, timeout=10.0), app.frame
        page.keyboard.press("L")
        assert _wait(lambda: app.frame == 101, timeout=10.0), app.frame
        time.sleep(SETTLE_S)
        assert _view_change(page, before, page.screenshot()) < MOVED, "the camera moved"
        page.keyboard.press("ArrowRight")  # the arrows step too, and leave the camera
        assert _wait(lambda: app.frame == 102, timeout=10.0), app.frame
        page.keyboard.press("ArrowLeft")
        assert _wait(lambda: app.frame == 101, timeout=10.0), app.frame
        for _ in range(5):  # quicker than viser sends: each press still counts
            page.keyboard.press("ArrowRight")
        assert _wait(lambda: app.frame == 106, timeout=10.0), app.frame
        time.sleep(SETTLE_S)
        assert app.frame == 106, "a press counted twice"
        for _ in range(5):
            page.keyboard.press("ArrowLeft")
        assert _wait(lambda: app.frame == 101, timeout=10.0), app.frame
        time.sleep(SETTLE_S)
        assert _view_change(page, before, page.screenshot()) < MOVED, "the arrows turned it"
        second = round(1.0 / app.replay.dt)
        page.keyboard.press("Shift+ArrowRight")
        assert _wait(lambda: app.frame == 101 + second, timeout=10.0), app.frame
        page.keyboard.press("Shift+ArrowLeft")
        assert _wait(lambda: app.frame == 101, timeout=10.0), app.frame
        page.keyboard.press("Shift+J")
        assert _wait(lambda: app.frame == 101 - second, timeout=10.0), app.frame
        start = app.frame
        after = min(f for k in ("decision", "death", "collision", "emotion")
                    if (f := next_event(app.replay, k, start)) is not None)  # fmt: skip
        page.keyboard.press("N")
        assert _wait(lambda: app.frame == after, timeout=10.0), (app.frame, after)
        page.keyboard.press("Shift+N")
        assert _wait(lambda: app.frame < after, timeout=10.0)
        decision = next_event(app.replay, "decision", app.frame)
        page.keyboard.press("1")
        assert _wait(lambda: app.frame == decision, timeout=10.0)
        page.keyboard.press("Space")
        assert _wait(lambda: app.playing, timeout=10.0), "space did not play"
        page.keyboard.press("Space")
        assert _wait(lambda: not app.playing, timeout=10.0), "space did not pause"
        page.screenshot(path=str(tmp_path / "keys.png"))


def test_the_camera_follows_the_robot_looks_down_and_resets(viewer: ViewerApp, browser, tmp_path):
    with _viewer_page(browser, viewer) as (page, app):
        client = app.client
        app.set_frame(app.replay.n // 2)
        time.sleep(SETTLE_S)
        arena = page.screenshot()
        page.get_by_role("combobox", name="View").click()  # the Camera > View dropdown
        page.get_by_role("option", name="top-down").click()
        assert _wait(lambda: app.camera_mode == "top-down", timeout=10.0)
        assert _wait(lambda: client.camera.position[2] > 1.0, timeout=10.0)
        np.testing.assert_allclose(client.camera.position[:2], 0.0, atol=1e-6)
        time.sleep(SETTLE_S)
        top = page.screenshot(path=str(tmp_path / "top-down.png"))
        assert _view_change(page, arena, top) > MOVED, "the top-down view looks like the arena"
        app.set_camera("follow")
        robot = _robot(app).position
        assert _wait(lambda: np.linalg.norm(client.camera.look_at - robot) < 1e-6, timeout=10.0)
        app.set_frame(app.replay.n // 2 + round(2.0 / app.replay.dt))  # two seconds on
        moved = _robot(app).position
        assert _wait(lambda: np.linalg.norm(client.camera.look_at - moved) < 1e-6, timeout=10.0)
        page.screenshot(path=str(tmp_path / "follow.png"))
        app.set_camera("arena")  # the reset
        position, look_at = app.scene.initial_camera()
        assert _wait(lambda: np.allclose(client.camera.position, position), timeout=10.0)


def test_the_body_wears_the_dominant_emotion_with_a_key(viewer: ViewerApp, app: View, browser):
    from emorl.viewer.style import EMOTION_RGB

    # The short test run is happy throughout: give a few of its frames the other states.
    frames = {mood: 10 + 20 * i for i, mood in enumerate(EMOTION_RGB)}
    dominant = app.replay.dominant
    if dominant.dtype.kind == "U":  # room for the longest name
        dominant = dominant.astype(f"<U{max(map(len, EMOTION_RGB))}")
        object.__setattr__(app.replay, "dominant", dominant)  # the replay is frozen
    for mood, frame in frames.items():
        dominant[frame] = mood
    for mood, frame in frames.items():
        app.set_frame(frame)
        assert tuple(app.scene.mood.color) == EMOTION_RGB[mood], mood
    page = browser.new_page(viewport=VIEWPORT)
    try:
        page.goto(viewer.url)
        _wait_for_scene(page)  # the key is a widget: it may arrive after the scene
        page.wait_for_function(
            "() => document.body.innerText.includes('body and trail:')", timeout=LOAD_TIMEOUT_MS
        )
        text = page.evaluate("document.body.innerText")
        assert all(m in text for m in EMOTION_RGB), text[:300]
    finally:
        page.close()


def test_every_plot_ticks_the_events_in_its_window(app: View):
    from emorl.viewer.plots import chart_data, tick_heights, window

    replay, plots = app.replay, app.plots
    with _every_event(replay):
        for kind in EVENT_KINDS:
            frame = int(replay.events[kind][0])
            index = window(replay, frame, plots.window_seconds, plots.style)
            for key, chart in plots.charts.items():
                data = chart_data(replay, chart, plots.extra, index, frame, plots.style)
                ticks = data[1 + len(chart.lines) + EVENT_KINDS.index(kind)]
                at = np.flatnonzero(np.isfinite(ticks))
                assert at.size, f"no {kind} tick on the {key} plot"
                assert np.all(ticks[at] == tick_heights(plots.style)[kind])
                nearest = np.min(np.abs(data[0][at] - replay.time[frame]))
                assert nearest <= 2 * replay.dt * max(1, len(index) // plots.style.max_points + 1)


def test_a_click_on_the_robot_or_a_lamp_inspects_it(viewer: ViewerApp, browser, tmp_path):
    with _viewer_page(browser, viewer) as (page, app):
        text = lambda: page.evaluate("document.body.innerText")  # noqa: E731
        app.set_camera("follow")  # the robot sits at the centre of the 3D view
        time.sleep(SETTLE_S)
        box = page.locator(SCENE_CANVAS).first.bounding_box()
        centre = (box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
        page.mouse.click(*centre)
        assert _wait(lambda: app.inspected == ("robot", 0), timeout=10.0), app.inspected
        assert _wait(lambda: "IR counts" in text() and "light counts" in text(), timeout=10.0)
        page.screenshot(path=str(tmp_path / "inspect.png"))
        page.mouse.click(*centre)  # again: closed
        assert _wait(lambda: app.inspected is None and "IR counts" not in text(), timeout=10.0)
        app.inspect("lamp", 1)
        assert _wait(lambda: "lamp 1" in text() and "energy" in text(), timeout=10.0)


def test_go_to_a_time_typed_in_the_box(viewer: ViewerApp, browser):
    with _viewer_page(browser, viewer) as (page, app):
        box = page.get_by_role("textbox", name="Go to t (s)")
        box.fill("3.5")
        box.press("Enter")
        assert _wait(lambda: app.frame == round(3.5 / app.replay.dt), timeout=10.0), app.frame
        app.go_to(1e6)  # outside the run: a notice, and the view stays
        assert app.frame == round(3.5 / app.replay.dt)
        text = lambda: page.evaluate("document.body.innerText")  # noqa: E731
        assert _wait(lambda: "outside this run" in text(), timeout=10.0)


def test_a_video_clip_renders_the_replay_from_and_to_a_time(run_folder: Path, tmp_path):
    """MuJoCo's offscreen renderer (EGL) and ffmpeg: the clip has one frame per 1/30 s of
    the asked span, the robot moves in it, and bad requests are one line."""
    import imageio_ffmpeg

    out = tmp_path / "clip.mp4"
    result = subprocess.run(
        [sys.executable, "-m", "emorl.cli", "view", str(run_folder), "--video", str(out),
         "--video-from", "2", "--video-to", "4"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    reader = imageio_ffmpeg.read_frames(str(out))
    meta = next(reader)
    width, height = meta["size"]
    frames = [np.frombuffer(f, np.uint8).reshape(height, width, 3) for f in reader]
    assert len(frames) == 60 and frames[0].std() > 10.0, "an empty or blank clip"
    assert np.abs(frames[0].astype(float) - frames[-1]).mean() > 0.1, "nothing moved"
    for args, message in (
        (["--video", str(out)], "exists; pass --overwrite"),
        (["--video", str(tmp_path / "clip.avi")], "name an .mp4 file"),
        (["--video", str(tmp_path / "b.mp4"), "--video-from", "5", "--video-to", "1"],
         "give simulated seconds after --video-from"),
        (["--video", str(tmp_path / "b.mp4"), "--video-to", "1e6"], "the run ends at"),
        (["--video", str(tmp_path / "b.mp4"), "--export", str(tmp_path / "b.html")],
         "--export and --video are alternatives"),
        (["--video-from", "1"], "bound a --video clip: give --video too"),
        (["--export", str(tmp_path)], "is a folder; --export names the HTML file"),
    ):  # fmt: skip
        bad = subprocess.run(
            [sys.executable, "-m", "emorl.cli", "view", str(run_folder), *args],
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        assert bad.returncode == 1 and len(bad.stderr.strip().splitlines()) == 1, bad.stderr
        assert message in bad.stderr
    assert not (tmp_path / "b.mp4").exists() and not (tmp_path / "b.html").exists()


def test_a_clip_is_drawn_in_its_style_and_from_the_last_frame_has_that_frame(
    run_folder: Path, tmp_path
):
    import imageio_ffmpeg

    from emorl.viewer.video import VideoStyle, render_clip

    end = float(records.load_rollout(run_folder).column("time").to_numpy()[-1])
    out = render_clip(run_folder, tmp_path / "end.mp4", start=end,
                      style=VideoStyle(width=320, height=240, fps=10.0))  # fmt: skip
    reader = imageio_ffmpeg.read_frames(str(out))
    assert next(reader)["size"] == (320, 240)
    frames = list(reader)
    assert len(frames) == 1, "from the last frame on, the clip is that frame"


def test_a_clip_killed_while_rendering_leaves_no_file(run_folder: Path, tmp_path):
    """`kill` stops a clip's render as Ctrl-C does: one line, and neither the clip nor its
    unfinished temporary file is left behind."""
    out = tmp_path / "clip.mp4"
    clip = subprocess.Popen(
        [sys.executable, "-m", "emorl.cli", "view", str(run_folder), "--video", str(out)],
        stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    assert _wait(lambda: any(tmp_path.glob(".clip.mp4.*.tmp.mp4")), timeout=120.0, poll=0.01)
    clip.terminate()
    _, errors = clip.communicate(timeout=60)
    assert clip.returncode == 1 and errors.strip().splitlines() == [
        "emorl view: interrupted; no clip was written"
    ], errors
    assert list(tmp_path.iterdir()) == []


def test_plots_and_trail_are_sent_only_when_they_change(app: View):
    from emorl.viewer.plots import window, x_range

    replay, plots = app.replay, app.plots

    def drawn(frame):
        index = window(replay, frame, plots.window_seconds, plots.style)
        return plots._drawn(frame, index, x_range(replay, index, plots.style))

    frame = next(f for f in range(replay.n // 2, replay.n - 1) if drawn(f) == drawn(f + 1))
    index = window(replay, frame, plots.window_seconds, plots.style)
    assert np.array_equal(index, window(replay, frame + 1, plots.window_seconds, plots.style))
    later = next(f for f in range(frame, replay.n) if drawn(f) != drawn(frame))
    handle = plots.handles["emotion"]
    with app._lock:  # the viewer's own refreshes wait
        plots.show(frame)
        sent = handle.data
        plots.show(frame + 1)  # the same window, the now-line in the same place: not sent
        assert handle.data is sent
        plots.show(later)
        assert handle.data is not sent  # the now-line moved a position: sent again
        scene = app.scene
        sample = frame // scene._trail_stride() * scene._trail_stride()
        scene.show(sample)
        trail = scene.trail.points
        scene.show(sample + 1)  # no new trail sample: the trail is not sent again
        assert scene.trail.points is trail
        scene.show(sample + scene._trail_stride())
        assert scene.trail.points is not trail
    span = handle.scales["x"]["range"]
    assert span[0] < replay.time[index[0]] and span[1] > replay.time[index[-1]]


def test_other_seeds_overlay_the_energy_and_reward_plots(sweep: Path, browser, tmp_path):
    from emorl.viewer.plots import overlay_column

    served = serve(sweep, port=0)
    try:
        with _viewer_page(browser, served) as (page, viewer):
            assert (viewer.trial.condition, viewer.trial.seed) == ("learned", 1)
            assert viewer.overlay("2, 1") == [2]  # the shown seed itself is not overlaid
            energy = viewer.plots.charts["energy"]
            assert [line.label for line in energy.lines] == ["energy", "seed 2"]
            other = _recorded_energy(sweep / "learned-2")
            n = min(len(other), viewer.replay.n)
            np.testing.assert_array_equal(
                viewer.plots.extra[overlay_column(2, "energy")][:n], other[:n]
            )
            assert "seed 2" in [s["label"] for s in viewer.plots.handles["reward"].series]
            assert viewer.overlay("7") == [2]
            assert "not a seed of learned" in viewer._notice.content
            assert viewer.overlay("") == [] and viewer._overlay.value == ""
            box = (  # viser's label names no input: the input in the label's row
                page.locator("label", has_text="Overlay seeds")
                .locator("xpath=ancestor::div[contains(@class, 'mantine-Flex-root')][1]")
                .locator("input")
            )
            box.press_sequentially("2 ", delay=150)  # as the user types: every key is sent
            assert _wait(lambda: sorted(viewer.plots.overlays) == [2], timeout=10.0)
            time.sleep(SETTLE_S)
            assert box.input_value() == "2 ", "the box was rewritten under the user's keys"
            viewer.set_frame(viewer.replay.n // 2)
            page.get_by_role("tab", name="Energy & learning").click()
            page.wait_for_function(
                "() => [...document.querySelectorAll('.uplot .u-legend')]"
                ".some(l => l.innerText.includes('seed 2'))",
                timeout=LOAD_TIMEOUT_MS,
            )
            page.screenshot(path=str(tmp_path / "overlay.png"))
            viewer.select("random", 1)  # another condition: its own seeds, no overlay
            assert [line.label for line in viewer.plots.charts["energy"].lines] == ["energy"]
    finally:
        served.close()


def _recorded_energy(folder: Path) -> np.ndarray:
    return pq.read_table(folder / folders.ROLLOUT_FILE, columns=["energy"]).column(0).to_numpy()


def test_a_click_on_a_plot_seeks_to_the_time_under_it(viewer: ViewerApp, browser, tmp_path):
    with _viewer_page(browser, viewer) as (page, app):
        app.set_frame(0)
        time.sleep(SETTLE_S)
        over = page.locator(".uplot .u-over").first
        box = over.bounding_box()
        low, high = app.plots.span
        for fraction in (0.75, 0.25):
            page.mouse.click(box["x"] + fraction * box["width"], box["y"] + box["height"] / 2)
            wanted = low + fraction * (high - low)
            assert _wait(lambda w=wanted: abs(app.replay.time[app.frame] - w) < 3 * app.replay.dt)
        rows = page.evaluate(
            "() => [...document.querySelectorAll('label')]"
            ".filter(l => l.textContent.trim() === 'emorl-plot-seek')"
            ".map(l => l.getBoundingClientRect().height)"
        )
        assert rows == [0], "the plot-seek box is not hidden"
        page.screenshot(path=str(tmp_path / "seek.png"))


def test_the_page_s_condition_and_seed_pickers_open_that_trial(sweep: Path, browser):
    """The Sweep folder's dropdowns, used in the page as a user would, switch the trial."""
    served = serve(sweep, port=0)
    try:
        with _viewer_page(browser, served) as (page, viewer):
            assert viewer.replay.folder == sweep / "learned-1"
            page.get_by_role("combobox", name="Condition").click()
            page.get_by_role("option", name="random").click()
            assert _wait(lambda: viewer.replay.folder == sweep / "random-1", timeout=10.0)
            assert viewer._seed.options == ("1", "2")
            page.get_by_role("combobox", name="Condition").click()
            page.get_by_role("option", name="learned").click()
            assert _wait(lambda: viewer.replay.folder == sweep / "learned-1", timeout=10.0)
            page.get_by_role("combobox", name="Seed").click()
            page.get_by_role("option", name="2", exact=True).click()
            assert _wait(lambda: viewer.replay.folder == sweep / "learned-2", timeout=10.0)
    finally:
        served.close()


@pytest.fixture(scope="module")
def paper_sweep(tmp_path_factory) -> Path:
    """The paper preset's conditions, 2 seeds of 4 s: every claim has its two conditions."""
    from emorl.experiments.sweep import SweepConfig, sweep

    spec = SweepConfig(out=str(tmp_path_factory.mktemp("paper") / "sweep"), preset="paper",
                       set=("duration=4", "figures=false"), seeds=2, backend="serial",
                       progress=False, report=False)  # fmt: skip
    return sweep(spec)


def test_the_sweep_page_lists_the_claims_and_opens_their_trials(paper_sweep, browser, tmp_path):
    served = serve(paper_sweep, port=0)
    try:
        with _viewer_page(browser, served) as (page, viewer):
            first = next(iter(viewer.claims))
            assert first.startswith("1. Behaviour-based learning")
            viewer.open_claim(first, "condition b")
            assert (viewer.trial.condition, viewer.trial.seed) == ("random", 0)
            assert viewer._condition.value == "random"
            assert "emotion vs random" in viewer._notice.content
            # The notice is the last message open_claim sends: once the page shows it, the
            # new trial's scene and widgets are in and the panel no longer moves under a click.
            page.wait_for_function(
                "text => document.body.innerText.includes(text)",
                arg="showing random",
                timeout=LOAD_TIMEOUT_MS,
            )
            page.get_by_text("Claims", exact=True).click()
            page.get_by_role("button", name="Learning curves").click()
            page.wait_for_selector(".mantine-Modal-content img", timeout=LOAD_TIMEOUT_MS)
            assert page.locator(".mantine-Modal-content img").bounding_box()["width"] > 200
            page.screenshot(path=str(tmp_path / "claims.png"))
            page.get_by_role("button", name="Close").click()
            page.get_by_role("button", name="condition a").click()  # the user's way in
            wanted = viewer.claims[first].a
            assert _wait(lambda: viewer.trial.condition == wanted, timeout=10.0), wanted
    finally:
        served.close()


def test_a_claim_opens_the_first_seed_that_is_written(paper_sweep: Path, tmp_path):
    """In a sweep under way a condition's first seed may not be written yet: the claim
    opens the next one, and says so only where none can be shown."""
    copy = tmp_path / "sweep"
    shutil.copytree(paper_sweep, copy)
    plan = json.loads((copy / folders.SWEEP_FILE).read_text())
    unwritten = next(t for t in plan["trials"] if t["condition"] == "random" and t["seed"] == 0)
    shutil.rmtree(copy / unwritten["folder"])
    with _served_view(copy) as viewer:
        first = next(iter(viewer.claims))
        viewer.open_claim(first, "condition b")
        assert (viewer.trial.condition, viewer.trial.seed) == ("random", 1)
        assert "showing random" in viewer._notice.content
        for t in plan["trials"]:
            if t["condition"] == "random" and t["seed"] == 1:
                shutil.rmtree(copy / t["folder"])
        viewer.open_claim(first, "condition a")
        shown = viewer.trial
        viewer.open_claim(first, "condition b")
        assert viewer.trial == shown, "it left the trial shown for one it could not read"
        assert "no trial of random can be shown yet" in viewer._notice.content


def test_a_line_hidden_from_a_legend_stays_hidden_when_the_window_moves(viewer: ViewerApp, browser):
    """New scales make viser rebuild a chart with every line shown; the page hides again
    what the user hid (by plot and line), and shows it when it is clicked again."""
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    off = (  # the first plot's second legend entry (the first is time): hidden?
        "() => document.querySelector('.uplot').querySelectorAll('.u-legend .u-series')[1]"
        ".classList.contains('u-off')"
    )
    with _viewer_page(browser, viewer) as (page, app):
        entry = page.locator(".uplot").first.locator(".u-legend .u-series").nth(1)
        entry.locator("th").click()
        assert page.evaluate(off), "the click did not hide the line"
        for window in (10.0, 20.0):  # each a new x range: the chart is rebuilt
            app._set_plot_window(window)
            assert _wait(lambda w=window: app.plots.window_seconds == w)
            time.sleep(SETTLE_S)  # the rebuilt chart shows every line at first
            try:  # the page re-hides it within its 300 ms poll, a busy page later
                page.wait_for_function(off, timeout=REHIDE_TIMEOUT_MS)
            except PlaywrightTimeout:
                pytest.fail(f"the line came back with a {window:g} s window")
        entry.locator("th").click()
        try:
            page.wait_for_function(f"() => !({off})()", timeout=REHIDE_TIMEOUT_MS)
        except PlaywrightTimeout:
            pytest.fail("a second click did not show it again")


def test_a_drag_on_one_plot_zooms_every_plot_and_a_double_click_unzooms(
    viewer: ViewerApp, browser, tmp_path
):
    """Zoom linked across the plots: the dragged span becomes every plot's x range, on
    both tabs, and stays while the timeline moves; a double-click brings the window back."""
    with _viewer_page(browser, viewer) as (page, app):
        app.set_frame(app.replay.n // 2)
        time.sleep(SETTLE_S)
        box = page.locator(".uplot .u-over").first.bounding_box()
        low, high = app.plots.span
        y = box["y"] + box["height"] / 2
        page.mouse.move(box["x"] + 0.25 * box["width"], y)
        page.mouse.down()
        page.mouse.move(box["x"] + 0.5 * box["width"], y, steps=5)
        page.mouse.up()
        wanted = (low + 0.25 * (high - low), low + 0.5 * (high - low))
        assert _wait(lambda: app.plots.zoom is not None, timeout=10.0), "the drag did not zoom"
        np.testing.assert_allclose(app.plots.zoom, wanted, atol=(high - low) * 0.01)
        assert _wait(lambda: app.plots.span == app.plots.zoom, timeout=10.0)
        for key, handle in app.plots.handles.items():  # every plot, the hidden tab's too
            if handle.visible:
                assert tuple(handle.scales["x"]["range"]) == app.plots.zoom, key
        frame = app.frame
        assert frame == app.replay.n // 2, "a drag is not a click: the time did not move"
        app.set_frame(frame + 10)  # the timeline moves on; the zoom stays
        time.sleep(SETTLE_S)
        assert app.plots.span == app.plots.zoom
        page.screenshot(path=str(tmp_path / "zoomed.png"))
        page.mouse.dblclick(box["x"] + 0.5 * box["width"], y)
        assert _wait(lambda: app.plots.zoom is None, timeout=10.0), "the double-click kept it"
        assert _wait(lambda: app.plots.span[1] - app.plots.span[0] > wanted[1] - wanted[0])
        page.screenshot(path=str(tmp_path / "unzoomed.png"))
        app.zoom(wanted)  # moving the plot window unzooms too, and the notice goes with it
        assert "plots zoomed" in app._notice.content
        app._set_plot_window(30.0)
        assert app.plots.zoom is None and app._notice.content == ""
