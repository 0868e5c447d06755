"""Claim 6 on one trace: the same recorded sensations felt with and without hormones.

The paper's claim is that hormones keep the robot from jumping "from one extreme emotion to
a completely different one". Two separate runs differ in everything the robot did, so
this replays one run's recorded sensations through the emotion model twice: with the
run's own hormones, and with `hormone_gain` 0. It counts, per simulated hour, the changes
of the dominant emotion and the direct switches between happiness and a negative emotion.
Only the feelings are replayed; the behaviour is the one the hormones of the run caused.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from emorl.experiments import folders, records
from emorl.experiments.config import from_dict
from emorl.experiments.summary import HOUR, mood_sign
from emorl.mind.emotions import EmotionModel
from emorl.mind.sensations import SENSATIONS


def replay_moods(sensations: np.ndarray, config: Any, dt: float) -> np.ndarray:
    """(T, 2) the dominant emotion at each step of a (T, 8) sensation trace, felt with the
    config's hormones (column 0) and with none (column 1)."""
    without = dataclasses.replace(config, hormone_gain=0.0)
    model = EmotionModel([config, without], dt)
    dominant = np.empty((len(sensations), 2), dtype=np.int64)
    for t, row in enumerate(sensations):
        dominant[t] = model.step(np.repeat(row[None], 2, axis=0)).dominant
    return dominant


def changes_per_hour(dominant: np.ndarray, dt: float) -> tuple[float, float]:
    """Changes of the dominant emotion and direct happiness <-> negative switches, per
    simulated hour, of a (T,) dominant trace."""
    hours = len(dominant) * dt / HOUR
    sign = mood_sign(dominant)
    total = int(np.count_nonzero(np.diff(dominant)))
    direct = int(np.count_nonzero(sign[1:] * sign[:-1] < 0))
    return total / hours, direct / hours


def trace_inertia(folder: Path, fraction: float = 0.5) -> dict[str, float]:
    """Claim 6's four numbers for one recorded run, over its last `fraction`."""
    config = from_dict(records.read_json(folder / folders.CONFIG_FILE))
    names = [f"sensation_{s}" for s in SENSATIONS]
    table = records.read_columns(folder, names)
    sensations = np.stack([table.column(n).to_numpy() for n in names], axis=1)
    sensations = sensations[int(len(sensations) * (1.0 - fraction)) :]
    dt = config.task.control_timestep
    dominant = replay_moods(sensations, config.mind.emotions, dt)
    with_total, with_direct = changes_per_hour(dominant[:, 0], dt)
    none_total, none_direct = changes_per_hour(dominant[:, 1], dt)
    return {
        "changes_with": with_total,
        "changes_without": none_total,
        "direct_with": with_direct,
        "direct_without": none_direct,
    }
