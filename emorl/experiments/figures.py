"""The PNG figures of a run folder: energy and emotions, the behaviour timeline, the learning
curve. Drawn from the folder's own files, so they can be drawn when a run ends or at any
time afterwards (`emorl figures FOLDER`, for a run or a whole sweep)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless: figures go to files, never to a screen
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pyarrow as pa  # noqa: E402

from emorl.experiments import folders, records  # noqa: E402
from emorl.experiments.records import config_number  # noqa: E402
from emorl.mind.emotions import EMOTIONS, MOODS  # noqa: E402

COLOURS = {
    "happiness": "tab:green",
    "sadness": "tab:blue",
    "fear": "tab:purple",
    "anger": "tab:red",
}
SAMPLE_PERIOD = 1.0
"""Seconds between the rollout rows a figure plots: a 1 h run plots 3600 points."""
DPI = 110
"""Resolution of every emorl figure."""


def save(fig, path: Path) -> Path:
    """Write a figure as PNG and free it (figures are many in a sweep's report)."""
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def draw(folder: Path) -> list[Path]:
    """Write the figures of a finished run into its figures/ folder; return their paths.

    A run that is not finished, or whose files are corrupt, is a RunFolderError before
    anything is written.
    """
    folder = Path(folder)
    status = records.read_status(folder)
    if status["state"] != folders.STATE_FINISHED:
        raise records.RunFolderError(
            f"{folder} is {records.describe_state(status)}, not finished: figures are drawn"
            " from finished runs; finish it with emorl run first"
        )
    return render(folder, status["rows"])


def render(folder: Path, rows: int) -> list[Path]:
    """Draw a run's figures (the run itself calls this as it ends, before it is marked
    finished). The learning curve comes from summary.json; the traces from the rollout,
    so a run recorded without one (`--no-record`) gets the learning curve only.
    """
    folder = Path(folder)
    summary = records.read_json(folder / folders.SUMMARY_FILE)
    path = folder / folders.CONFIG_FILE
    config = records.read_json(path)
    recorded = config.get("record", True) and rows > 0
    if recorded:  # checked before anything is drawn
        config_number(config, "task.control_timestep", path)
        config_number(config, "mind.emotions.selection_threshold", path, positive=False)
    table = records.read_columns(folder, TRACES) if recorded else None
    out = folder / folders.FIGURES_DIR
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    if table is not None:
        paths += _traces(table, config, out)

    fig, axes = plt.subplots(1, 3, figsize=(11, 3))
    curve = summary.get("learning_curve") or []
    minutes = [c["time"] / 60.0 for c in curve]
    labels = (("mean_energy", "energy"), ("deaths_per_hour", "deaths / h"),
              ("mean_reward", "reward"))  # fmt: skip
    for ax, (key, unit) in zip(axes, labels, strict=True):
        ax.plot(minutes, [c[key] for c in curve], marker="o", ms=3)
        ax.set_title(key.replace("_", " "))
        ax.set_xlabel("simulated time (min)")
        ax.set_ylabel(unit)
    paths.append(save(fig, out / "learning_curve.png"))
    return paths


TRACES = ("time", "energy", "dominant", "behaviour", "emotion_", "q_")
"""The rollout columns the traces draw (names, or prefixes ending in '_'); only these are
read, so a long rollout's figures need little memory."""


def _traces(table: pa.Table, config: dict, out: Path) -> list[Path]:
    every = max(1, round(SAMPLE_PERIOD / config["task"]["control_timestep"]))
    keep = np.arange(0, table.num_rows, every)
    column = lambda name: table.column(name).to_numpy()[keep]  # noqa: E731
    minutes = column("time") / 60.0
    paths = []

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(10, 5), sharex=True)
    top.plot(minutes, column("energy"), color="black", lw=1)
    top.set_ylabel("energy")
    top.set_ylim(0, 1.05)
    for name in EMOTIONS:
        bottom.plot(minutes, column(f"emotion_{name}"), lw=0.8, label=name, color=COLOURS[name])
    threshold = config["mind"]["emotions"]["selection_threshold"]
    bottom.axhline(threshold, color="grey", ls="--", lw=0.8, label="selection threshold")
    bottom.set_ylabel("intensity")
    bottom.set_xlabel("simulated time (min)")
    bottom.legend(loc="upper right", fontsize=7, ncol=5)
    paths.append(save(fig, out / "energy_emotions.png"))

    choices = [name[2:] for name in table.column_names if name.startswith("q_")]
    behaviour = np.asarray(table.column("behaviour").to_pylist(), dtype=object)[keep]
    dominant = np.asarray(table.column("dominant").to_pylist(), dtype=object)[keep]
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(10, 3.5), sharex=True)
    top.scatter(minutes, [choices.index(b) for b in behaviour], s=2, marker="|")
    top.set_yticks(range(len(choices)), choices)
    top.set_title("behaviour in force")
    bottom.scatter(minutes, [MOODS.index(d) for d in dominant], s=2, marker="|", c="tab:orange")
    bottom.set_yticks(range(len(MOODS)), MOODS)
    bottom.set_xlabel("simulated time (min)")
    paths.append(save(fig, out / "behaviour_timeline.png"))
    return paths
