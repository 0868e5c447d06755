"""Start a viewer beside a run, in its own process, so the run never waits for it."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from emorl.viewer.defaults import DEFAULT_HOST


def viewer_command(folder: Path, host: str = DEFAULT_HOST, port: int | None = None) -> list[str]:
    """The command line `launch_background` runs (no port: the default, or the next free)."""
    command = [sys.executable, "-m", "emorl.viewer", str(folder), "--follow", "--host", host]
    return command + ([] if port is None else ["--port", str(port)]) + ["--background"]


def launch_background(
    folder: Path, host: str = DEFAULT_HOST, port: int | None = None
) -> subprocess.Popen:
    """Start `python -m emorl.viewer FOLDER --follow` and return at once.

    The viewer waits for the run's first rows, prints its URL, then follows the run by
    reading its files only, at idle CPU priority until the run ends (`--background`).
    It shares the terminal (and so Ctrl-C) with the caller and keeps serving after the
    run ends; stop it with `.terminate()`.
    """
    return subprocess.Popen(viewer_command(Path(folder), host, port), stdin=subprocess.DEVNULL)
