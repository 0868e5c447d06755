"""`emorl view PATH`: serve a replay of a run or sweep folder, or export one to HTML."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from emorl.viewer.defaults import DEFAULT_HOST, DEFAULT_PORT, EXPORT_FPS, EXPORT_MAX_FRAMES

PROG = "emorl view"
BYTES_PER_MB = 1e6
NICE_FALLBACK = 19
"""Where idle scheduling is missing (not Linux), the lowest ordinary priority."""


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=PROG,
        description="Replay a run folder or browse a sweep folder in a web viewer (viser).",
    )
    p.add_argument("path", type=Path, help="a run folder (emorl run) or a sweep folder")
    p.add_argument("--host", default=DEFAULT_HOST, help=f"address to bind (default {DEFAULT_HOST})")
    p.add_argument(
        "--port", type=int, default=DEFAULT_PORT, help=f"port (default {DEFAULT_PORT}; next free)"
    )
    p.add_argument(
        "--follow",
        action="store_true",
        help="the run is being written: wait for its first rows, then follow it live",
    )
    p.add_argument(
        "--export", type=Path, metavar="OUT.html", help="write a self-contained HTML replay"
    )
    p.add_argument(
        "--export-fps",
        type=float,
        default=EXPORT_FPS,
        help=f"frames per simulated second in the export (default {EXPORT_FPS:g})",
    )
    p.add_argument(
        "--export-max-frames",
        type=int,
        default=EXPORT_MAX_FRAMES,
        help=f"most frames in the export; fps is lowered beyond (default {EXPORT_MAX_FRAMES})",
    )
    p.add_argument(
        "--background",
        action="store_true",
        help="yield the CPU to the run being followed (idle priority until it ends)",
    )
    return p


def main(argv: list[str]) -> None:
    """Parse `argv` (without the program name) and view or export; errors exit in one line."""
    args = parser().parse_args(argv)
    if args.export_fps <= 0 or args.export_max_frames < 2:
        raise SystemExit(f"{PROG}: --export-fps must be > 0 and --export-max-frames >= 2")
    # Light imports first: a background viewer waits for the run's first rows before it
    # loads viser and MuJoCo, and at idle priority it never takes CPU from the run.
    from emorl.experiments.folders import SWEEP_FILE
    from emorl.viewer.live import idle_priority, normal_priority, wait_for_rows
    from emorl.viewer.style import PlaybackStyle

    if args.background and not idle_priority():
        os.nice(NICE_FALLBACK)
    try:
        if args.follow and args.export is None and not (args.path / SWEEP_FILE).is_file():
            playback = PlaybackStyle()
            wait_for_rows(args.path, playback.follow_poll_seconds, playback.appear_timeout_seconds)
        from emorl.viewer.app import export_html, serve

        if args.export is not None:
            out = export_html(args.path, args.export, args.export_fps, args.export_max_frames)
            print(f"{PROG}: wrote {out} ({out.stat().st_size / BYTES_PER_MB:.1f} MB)")
            return
        on_run_end = normal_priority if args.background else None
        app = serve(args.path, host=args.host, port=args.port, on_run_end=on_run_end)
    except (ValueError, OSError) as error:  # bad input; RunFolderError is a ValueError
        raise SystemExit(f"{PROG}: {' '.join(str(error).split())}") from None
    except KeyboardInterrupt:
        return
    print(f"{PROG}: serving {args.path} at {app.url} (Ctrl-C to stop)", flush=True)
    app.wait()
