"""`emorl view PATH`: serve a replay of a run or sweep folder, or export one to HTML."""

from __future__ import annotations

import dataclasses
import errno
import math
import os
import socket
import sys
from pathlib import Path

import tyro

from emorl.viewer.defaults import DEFAULT_HOST, DEFAULT_PORT, EXPORT_FPS, EXPORT_MAX_FRAMES

PROG = "emorl view"
BYTES_PER_MB = 1e6
MAX_PORT = 65535
NICE_FALLBACK = 19
"""Where idle scheduling is missing (not Linux), the lowest ordinary priority."""


@dataclasses.dataclass(frozen=True)
class ViewOptions:
    """Replay a run folder or browse a sweep folder in a web viewer (viser)."""

    path: tyro.conf.Positional[Path]
    """A run folder (emorl run) or a sweep folder (emorl sweep)."""
    host: str = DEFAULT_HOST
    """Address to bind; the default serves this machine only."""
    port: int | None = None
    """Port to listen on. Left out: 8080, or the next free one if that is taken; a port
    given here is used or refused (an SSH tunnel points at it)."""
    follow: bool = False
    """The run is being written: wait for its first rows, then follow it live."""
    export: Path | None = None
    """Write a self-contained HTML replay to this file instead of serving."""
    video: Path | None = None
    """Render a clip of the replay to this .mp4 file (MuJoCo's offscreen renderer)."""
    video_from: float = 0.0
    """Simulated second the clip starts at."""
    video_to: float | None = None
    """Simulated second the clip ends at (default: the run's end)."""
    overwrite: bool = False
    """Replace an existing --export or --video file (without it, one is refused)."""
    export_fps: float = EXPORT_FPS
    """Frames per simulated second in the export."""
    export_max_frames: int = EXPORT_MAX_FRAMES
    """Most frames in the export; the frame rate is lowered beyond."""
    background: bool = False
    """Yield the CPU to the run being followed: idle priority while waiting for its first
    rows, then for each reload of its rows (loading once, and the page itself, run at
    normal priority)."""

    def __post_init__(self):
        if self.port is not None and not 0 <= self.port <= MAX_PORT:
            raise ValueError(f"port = {self.port}: give a port 1 .. {MAX_PORT} (0: any free one)")
        if not (math.isfinite(self.video_from) and self.video_from >= 0.0):
            raise ValueError(f"video_from = {self.video_from}: give simulated seconds >= 0")
        if self.video_to is not None and not (
            math.isfinite(self.video_to) and self.video_to > self.video_from
        ):
            raise ValueError(
                f"video_to = {self.video_to}: give simulated seconds after --video-from"
            )
        if self.export is not None and self.video is not None:
            raise ValueError("--export and --video are alternatives: give one per command")
        clip = self.video_from != 0.0 or self.video_to is not None
        if clip and self.video is None:
            raise ValueError("--video-from and --video-to bound a --video clip: give --video too")
        if not self.export_fps > 0:
            raise ValueError(f"export_fps = {self.export_fps}: must be > 0 frames per second")
        if self.export_max_frames < 2:
            raise ValueError(f"export_max_frames = {self.export_max_frames}: must be >= 2")


def check_address(host: str, port: int) -> None:
    """Refuse, in one line and at once, an address this machine cannot listen on: a host
    that does not resolve or is not one of its addresses, or a named port already taken.
    (viser's server thread would die on it, and the viewer would wait forever.)"""
    try:
        family, kind, proto, _, address = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)[0]
    except socket.gaierror as error:
        raise ValueError(
            f"--host {host!r} does not resolve ({error.strerror}); give an address of this"
            " machine, such as 127.0.0.1"
        ) from None
    with socket.socket(family, kind, proto) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind(address)
        except OSError as error:
            if error.errno == errno.EADDRINUSE:
                raise ValueError(
                    f"--port {port} is in use on {host}; pick another, or leave --port out to"
                    f" take {DEFAULT_PORT} or the next free port"
                ) from None
            raise ValueError(
                f"--host {host}: cannot listen there ({error.strerror}); give an"
                " address of this machine, such as 127.0.0.1"
            ) from None


def view(options: ViewOptions) -> None:
    """View or export as the options say; bad input raises ValueError with one line."""
    # Light imports first: a background viewer waits for the run's first rows, at idle
    # priority, before it loads viser and MuJoCo (about 1.5 CPU-seconds, once).
    from emorl.experiments.folders import SWEEP_FILE
    from emorl.viewer.live import idle_priority, normal_priority, wait_for_rows
    from emorl.viewer.style import PlaybackStyle

    if options.background and not idle_priority() and not hasattr(os, "SCHED_IDLE"):
        os.nice(NICE_FALLBACK)  # (an ordinary user, on Linux, waits at normal priority:
        # nice could not be undone either, and the wait's one poll a second costs nothing)
    path = options.path
    try:
        if options.follow and options.export is None and not (path / SWEEP_FILE).is_file():
            playback = PlaybackStyle()
            wait_for_rows(path, playback.follow_poll_seconds, playback.appear_timeout_seconds)
        if options.background:  # rows to show: load and serve at normal priority, so the
            normal_priority()  # URL comes in seconds even with every core busy
    except KeyboardInterrupt:
        return
    if options.video is not None:  # Ctrl-C or kill reaches the CLI: "no clip was written"
        from emorl.viewer.video import render_clip

        out = render_clip(
            path, options.video, options.video_from, options.video_to, options.overwrite
        )
        print(f"{PROG}: wrote {out} ({out.stat().st_size / BYTES_PER_MB:.1f} MB)")
        return
    try:
        from emorl.viewer.app import export_html, serve

        if options.export is not None:
            out = export_html(
                path,
                options.export,
                options.export_fps,
                options.export_max_frames,
                overwrite=options.overwrite,
            )
            print(f"{PROG}: wrote {out} ({out.stat().st_size / BYTES_PER_MB:.1f} MB)")
            return
        on_run_end = normal_priority if options.background else None
        port = DEFAULT_PORT if options.port is None else options.port
        if options.port is not None:
            check_address(options.host, port)
        else:
            check_address(options.host, 0)  # the host must be ours; the default port may move
        app = serve(path, host=options.host, port=port, on_run_end=on_run_end,
                    reload_at_idle=options.background)  # fmt: skip
    except KeyboardInterrupt:
        return
    print(f"{PROG}: serving {path} at {app.url} (Ctrl-C to stop)", flush=True)
    app.wait()


def main(argv: list[str] | None = None) -> None:
    """`python -m emorl.viewer`: the same command as `emorl view`, without loading the
    rest of emorl first (a background viewer starts light); errors exit in one line."""
    from emorl.options import parse

    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        view(parse(ViewOptions, argv, prog=PROG))
    except (ValueError, OSError) as error:  # bad input; RunFolderError is a ValueError
        raise SystemExit(f"{PROG}: {' '.join(str(error).split())}") from None
