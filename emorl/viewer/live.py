"""Following a run in progress, by reading its files only (never slowing the run).

Imports only the standard library: `--follow` waits here for the run's first rows
before the viewer loads numpy, pyarrow, viser or MuJoCo, because the wait overlaps
the run's busiest time and on a small machine every CPU-second counts against it.
"""

from __future__ import annotations

import contextlib
import json
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from emorl.experiments.folders import (
    MODEL_FILE,
    PART_GLOB,
    PARTS_DIR,
    ROLLOUT_FILE,
    STATUS_FILE,
)
from emorl.experiments.folders import STATE_RUNNING as RUNNING
from emorl.experiments.process import writer_alive

_PRIORITY = 0
"""sched_param priority: the only value SCHED_IDLE and SCHED_OTHER accept."""


def _fail(message: str) -> None:
    from emorl.experiments.records import RunFolderError

    raise RunFolderError(message)


def _signature(folder: Path) -> tuple[Any, ...]:
    """Cheap fingerprint of what a run has written: changes whenever new rows land."""
    from emorl.experiments import folders, records

    status = records.read_status(folder)
    parts_dir = folder / folders.PARTS_DIR
    parts = sorted(p.name for p in parts_dir.iterdir()) if parts_dir.is_dir() else []
    merged = folder / folders.ROLLOUT_FILE
    mtime = merged.stat().st_mtime_ns if merged.exists() else 0
    return status["state"], status["rows"], tuple(parts), mtime


class RunWatcher:
    """Polls a run folder's status.json and rollout parts; the viewer only reads files."""

    def __init__(self, folder: Path):
        self.folder = Path(folder)
        self._last: tuple[Any, ...] | None = None

    def changed(self) -> bool:
        """Whether the run wrote something since the last call (the first call: True)."""
        try:
            signature = _signature(self.folder)
        except (ValueError, OSError):  # RunFolderError is a ValueError
            return False  # mid-write or mid-merge: look again at the next poll
        if signature == self._last:
            return False
        self._last = signature
        return True

    def forget(self) -> None:
        """The next call says changed: a reload that failed is tried again."""
        self._last = None


def _peek_status(path: Path) -> dict[str, Any] | None:
    """status.json as a dict, or None while it is missing or unreadable."""
    try:
        status = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return status if isinstance(status, dict) else None


def wait_for_rows(
    folder: Path,
    poll_seconds: float,
    appear_timeout: float,
    say: Callable[[str], None] = print,
) -> None:
    """Block until a run folder being written has a model and its first rollout rows.

    Used by `--follow`, which `emorl run --view` starts before the run has written
    anything. Returns at once for a folder that already has rows; raises if the folder
    never appears or the run ends without rows.
    """
    folder = Path(folder)
    started = time.monotonic()
    said = False
    while True:
        status = _peek_status(folder / STATUS_FILE)
        if status is not None:
            has_rows = (folder / ROLLOUT_FILE).exists() or any((folder / PARTS_DIR).glob(PART_GLOB))
            if has_rows and (folder / MODEL_FILE).is_file():
                return  # the viewer checks every file properly when it loads them
            if status.get("state") == RUNNING and not writer_alive(status):
                _fail(
                    f"{folder}: the run's process ({status.get('pid')}) is gone and it wrote"
                    " no rollout rows; nothing to show"
                )
            if status.get("state") != RUNNING:
                _fail(
                    f"{folder}: the run is {status.get('state')} with no rollout rows"
                    f" ({status.get('error') or 'no error recorded'}); nothing to show"
                )
        elif time.monotonic() - started > appear_timeout:
            _fail(
                f"{folder} did not become a run folder within {appear_timeout:.0f} s;"
                " check the path"
            )
        if not said:
            say(f"emorl view: waiting for {folder} to write its first rows ...")
            said = True
        time.sleep(poll_seconds)


def _all_threads() -> list[int]:
    """This process's thread ids (Linux); scheduling policy is per thread."""
    tasks = Path("/proc/self/task")
    return [int(t.name) for t in tasks.iterdir()] if tasks.is_dir() else [0]


NICE_CEILING = 20
"""Linux's RLIMIT_NICE arithmetic: a limit of L lets a thread reach nice 20 - L."""


def may_leave_idle(euid: int, nice_limit: int, nice: int) -> bool:
    """Whether a thread may switch from SCHED_IDLE back to normal scheduling: root may;
    anyone else only where RLIMIT_NICE admits the thread's nice value (sched(7)). The
    default limit, 0, admits none, so an ordinary user who went idle would stay idle."""
    unlimited = nice_limit < 0  # RLIM_INFINITY
    return euid == 0 or unlimited or nice >= NICE_CEILING - nice_limit


def _may_leave_idle() -> bool:
    import resource  # Unix only, and needed only where SCHED_IDLE exists

    soft, _ = resource.getrlimit(resource.RLIMIT_NICE)
    return may_leave_idle(os.geteuid(), soft, os.getpriority(os.PRIO_PROCESS, 0))


def idle_priority() -> bool:
    """Run only on CPU time nobody else wants (Linux SCHED_IDLE); False where unsupported,
    or where this user could not come back from it (`may_leave_idle`).

    Stronger than nice: a niced process still takes a share of a busy core, and a
    run's loop is CPU-bound. Threads started later inherit the policy.
    """
    if not hasattr(os, "SCHED_IDLE") or not _may_leave_idle():
        return False
    for tid in _all_threads():
        os.sched_setscheduler(tid, os.SCHED_IDLE, os.sched_param(_PRIORITY))
    return True


def thread_priority(idle: bool) -> None:
    """The calling thread alone on SCHED_IDLE (or back to normal): a viewer that follows a
    run reloads its rows at idle priority while its server answers the page at normal
    priority (nothing where unsupported)."""
    if not hasattr(os, "SCHED_IDLE") or (idle and not _may_leave_idle()):
        return  # a thread that could not come back would hold the page's lock at idle
    policy = os.SCHED_IDLE if idle else os.SCHED_OTHER
    with contextlib.suppress(PermissionError):
        os.sched_setscheduler(0, policy, os.sched_param(_PRIORITY))


def normal_priority() -> None:
    """Back to ordinary scheduling once the followed run has ended (allowed unprivileged)."""
    if not hasattr(os, "SCHED_OTHER"):
        return
    for tid in _all_threads():
        # A thread may end meanwhile; a policy someone else set may not be ours to undo.
        with contextlib.suppress(PermissionError, ProcessLookupError):
            os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(_PRIORITY))
