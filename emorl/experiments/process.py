"""Which process writes a run, and whether it is still alive.

status.json records the writer's pid, host and start time, so that a run whose process was
killed can be told from one still running (by `emorl view`, the report and resume) instead
of saying "running" forever. Standard library only: the viewer's live wait imports it.
"""

from __future__ import annotations

import os
import socket
from pathlib import Path
from typing import Any

ZOMBIE_STATES = ("Z", "X")
"""/proc states of a process that has exited (a zombie not yet reaped, or dead)."""


def _stat(pid: int) -> list[str] | None:
    """The fields of /proc/<pid>/stat after the command name (state first), or None."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None


def _process_start(pid: int) -> int | None:
    """When a process started (clock ticks since boot), to tell a live writer from a new
    process that reuses its pid; None where the system does not say."""
    fields = _stat(pid)
    return None if fields is None else int(fields[19])  # stat's field 22


def writer() -> dict[str, Any]:
    """Which process writes a run: its pid, host and start, so that readers can tell a
    run whose process was killed from one still running."""
    return {"pid": os.getpid(), "host": socket.gethostname(), "start": _process_start(os.getpid())}


def writer_alive(status: dict[str, Any]) -> bool:
    """Whether a running run's process is still alive (True when that cannot be told:
    another host, or a status without a pid)."""
    pid, host = status.get("pid"), status.get("host")
    if not isinstance(pid, int) or host != socket.gethostname():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # alive, someone else's
    fields = _stat(pid)
    if fields is None:
        return True  # no /proc: the pid answers, so take it as alive
    if fields[0] in ZOMBIE_STATES:
        return False
    start = status.get("start")
    return start is None or int(fields[19]) == start
