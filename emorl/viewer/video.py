"""`emorl view RUN --video out.mp4 --from T --to T`: a clip of a replay, for talks and papers.

Rendered by MuJoCo's own offscreen renderer from the run's `model.xml`: each frame poses
the robot from the rollout (x, y, heading) and switches the lamps' lights as recorded,
then renders the arena from the viewer's initial camera. Nothing is re-simulated. The
clip is H.264 in MP4, encoded by the ffmpeg that `imageio-ffmpeg` ships. OpenGL comes
from EGL (Mesa's software renderer where there is no GPU), in a child process, because
emorl keeps MuJoCo's rendering off (`MUJOCO_GL=disable`) everywhere else.
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np

from emorl.experiments.records import RunFolderError

VIDEO_GL = "egl"
"""MuJoCo's OpenGL backend for the clip (EGL renders without a display)."""


@dataclasses.dataclass(frozen=True)
class VideoStyle:
    """How a clip looks."""

    width: int = 960
    """Frame width (px)."""
    height: int = 720
    """Frame height (px)."""
    fps: float = 30.0
    """Frames per second of wall time in the clip; one second of it is one simulated
    second (real time)."""
    quality: int = 7
    """ffmpeg's quality, 0 (worst) to 10 (best)."""
    azimuth_deg: float = 90.0
    """Camera azimuth (MuJoCo's convention): 90 looks north, from the south, as the viewer
    opens; its elevation and distance are the viewer's (`SceneStyle`)."""


def check_clip(path: Path, out: Path, start: float, stop: float | None, overwrite: bool) -> None:
    """Refuse a bad clip request in one line before anything is rendered."""
    out = Path(out)
    if out.suffix.lower() != ".mp4":
        raise RunFolderError(f"--video {out}: name an .mp4 file")
    if not out.parent.is_dir():
        raise RunFolderError(f"{out.parent} does not exist; create it or pick another --video")
    if out.exists() and not overwrite:
        raise RunFolderError(f"{out} exists; pass --overwrite to replace it, or pick another")
    if not (np.isfinite(start) and start >= 0.0) or (stop is not None and not stop > start):
        raise RunFolderError(
            f"--video-from {start} --video-to {stop}: give 0 <= from < to (simulated seconds)"
        )


def render_clip(
    path: Path,
    out: Path,
    start: float = 0.0,
    stop: float | None = None,
    overwrite: bool = False,
    style: VideoStyle = VideoStyle(),
) -> Path:
    """Render the replay of a run (a sweep's first trial) from `start` to `stop` simulated
    seconds (the end if None) into an MP4 file, in a child process with OpenGL on."""
    check_clip(path, out, start, stop, overwrite)
    look = json.dumps(dataclasses.asdict(style))  # the child draws as the caller asked
    command = [sys.executable, "-m", "emorl.viewer.video", look, str(path), str(out), str(start)]
    command += [] if stop is None else [str(stop)]
    env = {**os.environ, "MUJOCO_GL": VIDEO_GL, "PYOPENGL_PLATFORM": VIDEO_GL}
    child = subprocess.Popen(
        command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    )
    try:
        _, errors = child.communicate()
    except BaseException:  # Ctrl-C or kill: the child removes its unfinished file
        child.terminate()
        child.wait()
        raise
    if child.returncode != 0:
        lines = errors.strip().splitlines() or ["the renderer failed"]
        raise RunFolderError(lines[-1])
    return Path(out)


def _render(path: Path, out: Path, start: float, stop: float | None, style: VideoStyle) -> None:
    """The child's work: pose, render and encode every frame, then swap the file in."""
    try:
        import imageio_ffmpeg
    except ImportError:
        raise RunFolderError("--video needs imageio-ffmpeg: pip install 'emorl[video]'") from None
    import mujoco

    from emorl.viewer.data import first_replay, open_target
    from emorl.viewer.scene import (
        LAMP_NAME,
        arena_half_width,
        check_model,
        free_body,
        heading_wxyz,
    )
    from emorl.viewer.style import SceneStyle

    _, replay = first_replay(open_target(Path(path)))
    check_model(replay)
    end = float(replay.time[-1])
    stop = end if stop is None else stop
    if start > end:
        raise RunFolderError(f"--video-from {start}: the run ends at {end:g} s")
    if stop > end:
        raise RunFolderError(
            f"--video-to {stop}: the run ends at {end:g} s; give a time up to it, or leave"
            " --video-to out for the end"
        )
    model = replay.model
    data = mujoco.MjData(model)
    body = free_body(model)
    joint = int(np.flatnonzero(model.jnt_bodyid == body)[0])
    address = int(model.jnt_qposadr[joint])
    z = float(model.qpos0[address + 2])
    lights = [
        mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_LIGHT, LAMP_NAME.format(index=i))
        for i in range(replay.lamp_lit.shape[1])
    ]
    scene = SceneStyle()
    camera = mujoco.MjvCamera()
    camera.lookat[:] = 0.0
    camera.distance = scene.camera_distance * arena_half_width(model)
    camera.elevation = -scene.camera_elevation_deg
    camera.azimuth = style.azimuth_deg
    option = mujoco.MjvOption()
    option.flags[mujoco.mjtVisFlag.mjVIS_RANGEFINDER] = False  # 40 IR rays would hide the robot
    times = np.arange(start, stop, 1.0 / style.fps)
    if times.size == 0:  # from the last frame, or a span shorter than one frame: that frame
        times = np.array([start])
    rows = np.clip(np.searchsorted(replay.time, times), 0, replay.n - 1)
    temp = out.with_name(f".{out.name}.{os.getpid()}.tmp.mp4")
    renderer = mujoco.Renderer(model, style.height, style.width)
    writer = imageio_ffmpeg.write_frames(
        str(temp), (style.width, style.height), fps=style.fps, quality=style.quality,
        macro_block_size=1,
    )  # fmt: skip
    try:
        writer.send(None)
        for row in rows:
            columns = replay.columns
            data.qpos[address : address + 3] = columns["x"][row], columns["y"][row], z
            data.qpos[address + 3 : address + 7] = heading_wxyz(columns["heading"][row])
            for light, lit in zip(lights, replay.lamp_lit[row], strict=True):
                if light >= 0:
                    model.light_active[light] = bool(lit)
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera, scene_option=option)
            writer.send(np.ascontiguousarray(renderer.render()))
        writer.close()
        os.replace(temp, out)
    finally:
        renderer.close()
        temp.unlink(missing_ok=True)


def _stop(signum: int, frame: object) -> None:
    """`kill` ends the render as Ctrl-C does: through `finally`, which removes the
    unfinished file."""
    raise KeyboardInterrupt


def _leave(error: str | None) -> None:
    """End the child at once, its one-line error (if any) the last thing it wrote. A
    normal exit runs the native libraries' teardown, and under load one of their threads
    can abort there ("terminate called without an active exception"): that line would
    then replace the child's own, and a finished clip would read as failed."""
    if error is not None:
        print(error, file=sys.stderr)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0 if error is None else 1)


if __name__ == "__main__":
    signal.signal(signal.SIGTERM, _stop)
    look, *args = sys.argv[1:]
    try:
        stop = float(args[3]) if len(args) > 3 else None
        _render(Path(args[0]), Path(args[1]), float(args[2]), stop, VideoStyle(**json.loads(look)))
    except (RunFolderError, ValueError, OSError) as error:
        _leave(" ".join(str(error).split()))
    except KeyboardInterrupt:
        _leave("the clip was stopped before its end; nothing was written")
    _leave(None)
