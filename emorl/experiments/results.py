"""Reading a sweep folder's results: each trial with its summary, or why it has none.

The report and the sweep both read results through here, so neither imports the other's
internals.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from emorl.experiments import folders, records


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
            item["summary"] = records.read_json(folder / folders.SUMMARY_FILE)
        else:
            item["error"] = status.get("error") or f"trial {status.get('state')}"
        out.append(item)
    return out
