"""Reading a sweep folder's results: each trial with its summary, or why it has none.

The report and the sweep both read results through here, so neither imports the other's
internals.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from emorl.experiments import folders, records


def load_results(root: Path) -> list[dict[str, Any]]:
    """Every trial of a sweep folder with its summary or its error (for the report)."""
    root = Path(root)
    data = records.read_json(root / folders.SWEEP_FILE)
    out = []
    for entry in data["trials"]:
        folder = root / entry["folder"]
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
