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
    return replay_many(sensations[None], [config], dt)[0]


def replay_many(sensations: np.ndarray, configs: list[Any], dt: float) -> np.ndarray:
    """(K, T, 2) the same for K traces of one length at once: the emotion model steps
    all 2K robots together, so K trials cost about what one does."""
    k = len(configs)
    withouts = [dataclasses.replace(c, hormone_gain=0.0) for c in configs]
    model = EmotionModel([*configs, *withouts], dt)
    dominant = np.empty((sensations.shape[1], 2 * k), dtype=np.int64)
    for t in range(sensations.shape[1]):
        row = sensations[:, t]
        dominant[t] = model.step(np.concatenate([row, row])).dominant
    return np.stack([dominant[:, :k], dominant[:, k:]], axis=-1).transpose(1, 0, 2)


def changes_per_hour(dominant: np.ndarray, dt: float) -> tuple[float, float]:
    """Changes of the dominant emotion and direct happiness <-> negative switches, per
    simulated hour, of a (T,) dominant trace."""
    hours = len(dominant) * dt / HOUR
    sign = mood_sign(dominant)
    total = int(np.count_nonzero(np.diff(dominant)))
    direct = int(np.count_nonzero(sign[1:] * sign[:-1] < 0))
    return total / hours, direct / hours


def trace_inertia(folder: Path, fraction: float) -> dict[str, float]:
    """Claim 6's four numbers for one recorded run, over its last `fraction` (the report's
    `ReportConfig.settled_fraction`)."""
    return traces_inertia([folder], fraction)[0]


def traces_inertia(run_folders: list[Path], fraction: float) -> list[dict[str, float]]:
    """Claim 6's four numbers for each recorded run, over its last `fraction`; runs of one
    length and control step are replayed together."""
    names = [f"sensation_{s}" for s in SENSATIONS]
    loaded = []
    for folder in run_folders:
        config = from_dict(records.read_json(folder / folders.CONFIG_FILE))
        table = records.read_columns(folder, names)
        trace = np.stack([table.column(n).to_numpy() for n in names], axis=1)
        loaded.append((config, trace[int(len(trace) * (1.0 - fraction)) :]))
    out: list[dict[str, float] | None] = [None] * len(loaded)
    groups: dict[tuple[int, float], list[int]] = {}
    for i, (config, trace) in enumerate(loaded):
        groups.setdefault((len(trace), config.task.control_timestep), []).append(i)
    for (_, dt), members in groups.items():
        traces = np.stack([loaded[i][1] for i in members])
        moods = replay_many(traces, [loaded[i][0].mind.emotions for i in members], dt)
        for i, dominant in zip(members, moods, strict=True):
            with_total, with_direct = changes_per_hour(dominant[:, 0], dt)
            none_total, none_direct = changes_per_hour(dominant[:, 1], dt)
            out[i] = {
                "changes_with": with_total,
                "changes_without": none_total,
                "direct_with": with_direct,
                "direct_without": none_direct,
            }
    return out
