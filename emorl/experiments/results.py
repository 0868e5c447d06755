"""Reading a sweep folder's results: each trial with its summary, or why it has none.

The report and the sweep both read results through here, so neither imports the other's
internals.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from emorl.experiments import folders, records
from emorl.experiments.summary import HUNGRY_ENERGY


def trial_folder(root: Path, entry: Any) -> Path:
    """A trial's folder from its sweep.json entry, refused (one line) if the entry is
    malformed or points outside the sweep folder."""
    folder = entry.get("folder") if isinstance(entry, dict) else None
    if not isinstance(folder, str) or not folder:
        raise records.RunFolderError(f"{root / folders.SWEEP_FILE}: a trial without a folder")
    path = (root / folder).resolve()
    if not path.is_relative_to(root.resolve()):
        raise records.RunFolderError(
            f"{root / folders.SWEEP_FILE}: trial folder {folder!r} is outside the sweep folder"
        )
    return root / folder


METRICS = {
    "deaths_per_hour": "deaths / h",
    "mean_energy": "mean energy",
    "collisions_per_hour": "collisions / h",
    "decisions_per_hour": "decisions / h",
    "eaten_per_hour": "energy eaten / h",
    "emotion_changes_per_hour": "emotion changes / h",
    "hungry_fraction": f"time hungry (energy < {HUNGRY_ENERGY:g})",
    "direct_switches_per_hour": "happiness <-> negative switches / h",
    "mean_reward": "learner's reward / step",
}
"""The numbers of summary.json the report compares, with their labels."""
ADDED_METRICS = ("hungry_fraction", "direct_switches_per_hour", "mean_reward")
"""Metrics newer than some summaries: a summary written before one existed lacks it, and
the report shows it as n/a for that trial instead of calling the trial broken."""
SUMMARY_TABLES = {"learning_curve": list, "time_per_emotion": dict}
"""Fields of summary.json the report reads as a list or a table."""


def summary_problem(summary: Any) -> str | None:
    """Why a summary.json cannot be reported (None if it can): a corrupt or edited file
    makes its trial broken in the report instead of crashing it."""
    if not isinstance(summary, dict):
        return "summary.json is not a table of fields"
    for name in METRICS:
        value = summary.get(name)
        if value is None and name in ADDED_METRICS and name not in summary:
            continue
        if isinstance(value, bool) or not isinstance(value, int | float):
            return f"summary.json field {name!r} is {value!r}, not a number"
    for name, kind in SUMMARY_TABLES.items():
        if not isinstance(summary.get(name), kind):
            return f"summary.json field {name!r} is missing or not a {kind.__name__}"
    return None


def load_results(root: Path) -> list[dict[str, Any]]:
    """Every trial of a sweep folder with its summary or its error (for the report)."""
    root = Path(root)
    data = records.read_json(root / folders.SWEEP_FILE)
    if not isinstance(data, dict) or not isinstance(data.get("trials"), list):
        raise records.RunFolderError(f"{root / folders.SWEEP_FILE}: no list of trials")
    out = []
    for entry in data["trials"]:
        folder = trial_folder(root, entry)
        item = dict(entry)
        try:
            status = records.read_status(folder)
        except records.RunFolderError:
            item["error"] = "not run yet"
            out.append(item)
            continue
        if status.get("state") == folders.STATE_FINISHED:
            try:
                summary = records.read_json(folder / folders.SUMMARY_FILE)
                problem = summary_problem(summary)
            except records.RunFolderError as err:
                problem = str(err)
            if problem is None:
                item["summary"] = summary
            else:
                item["error"] = f"broken trial: {problem}"
        else:
            item["error"] = status.get("error") or f"trial {records.describe_state(status)}"
        out.append(item)
    return out
