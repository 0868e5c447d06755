"""The PNG figures of a run: energy and emotions, the behaviour timeline, the learning curve."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless: figures go to files, never to a screen
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from emorl.experiments.summary import MOODS, Tally  # noqa: E402
from emorl.mind.emotions import EMOTIONS  # noqa: E402

COLOURS = {
    "happiness": "tab:green",
    "sadness": "tab:blue",
    "fear": "tab:purple",
    "anger": "tab:red",
}


def draw(folder: Path, tally: Tally, config) -> list[Path]:
    """Write the figures of a run into `folder` and return their paths."""
    folder.mkdir(parents=True, exist_ok=True)
    t = np.asarray(tally.trace["time"]) / 60.0
    paths = []

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(10, 5), sharex=True)
    top.plot(t, tally.trace["energy"], color="black", lw=1)
    top.set_ylabel("energy")
    top.set_ylim(0, 1.05)
    intensities = np.asarray(tally.trace["intensities"]).reshape(len(t), len(EMOTIONS))
    for i, name in enumerate(EMOTIONS):
        bottom.plot(t, intensities[:, i], lw=0.8, label=name, color=COLOURS[name])
    threshold = config.mind.emotions.selection_threshold
    bottom.axhline(threshold, color="grey", ls="--", lw=0.8, label="selection threshold")
    bottom.set_ylabel("intensity")
    bottom.set_xlabel("simulated time (min)")
    bottom.legend(loc="upper right", fontsize=7, ncol=5)
    paths.append(save(fig, folder / "energy_emotions.png"))

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(10, 3.5), sharex=True)
    top.scatter(t, tally.trace["choice"], s=2, marker="|")
    top.set_yticks(range(len(tally.choices)), tally.choices)
    top.set_title("behaviour in force")
    moods = np.asarray(tally.trace["dominant"]) % len(MOODS)
    bottom.scatter(t, moods, s=2, marker="|", c="tab:orange")
    bottom.set_yticks(range(len(MOODS)), MOODS)
    bottom.set_xlabel("simulated time (min)")
    paths.append(save(fig, folder / "behaviour_timeline.png"))

    fig, axes = plt.subplots(1, 3, figsize=(11, 3))
    curve = tally.curve
    ct = [c["time"] / 60.0 for c in curve]
    for ax, key in zip(axes, ("mean_energy", "deaths_per_hour", "mean_reward"), strict=True):
        ax.plot(ct, [c[key] for c in curve], marker="o", ms=3)
        ax.set_title(key.replace("_", " "))
        ax.set_xlabel("simulated time (min)")
    paths.append(save(fig, folder / "learning_curve.png"))
    return paths


DPI = 110
"""Resolution of every emorl figure."""


def save(fig, path: Path) -> Path:
    """Write a figure as PNG and free it (figures are many in a sweep's report)."""
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path
