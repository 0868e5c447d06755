"""The metrics of a run, accumulated step by step so no rollout needs re-reading.

`Tally` sees every control step; `summarize` turns it into `summary.json`:
deaths, collisions, energy eaten, behaviour switches and decisions per
simulated hour, mean energy, the share of time under each dominant emotion,
and a learning curve (the same metrics per window of simulated time).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from emorl.mind.controller import MindStep
from emorl.mind.emotions import EMOTIONS
from emorl.world.task import Counters, Foraging

HOUR = 3600.0
SAMPLE_PERIOD = 1.0
"""Seconds between the samples kept for figures: a 1 h run keeps 3600 points."""
MOODS = (*EMOTIONS, "neutral")
"""Dominant-emotion labels; index -1 (NEUTRAL) is the last one."""


class Tally:
    """Running sums over a run, plus a downsampled trace for the figures."""

    def __init__(self, choices: tuple[str, ...], dt: float, window: float):
        self.choices, self.dt = choices, dt
        self.window_steps = max(1, round(window / dt))
        self.sample_steps = max(1, round(SAMPLE_PERIOD / dt))
        self.steps = 0
        self.energy_sum = 0.0
        self.reward_sum = 0.0
        self.mood_steps = np.zeros(len(MOODS), dtype=np.int64)
        self.choice_steps = np.zeros(len(choices), dtype=np.int64)
        self.switches = 0
        self.decisions = 0
        self.mood_changes = 0
        self._last_choice = -1
        self._last_mood = None
        self._window = [0.0, 0.0, 0.0]  # energy sum, reward sum, steps
        self._window_start = Counters()
        self.curve: list[dict[str, float]] = []
        self.trace: dict[str, list] = {k: [] for k in ("time", "energy", "dominant", "choice")}
        self.trace["intensities"] = []

    def add(self, obs: Mapping[str, np.ndarray], m: MindStep, counters: Counters) -> None:
        energy = float(obs["energy"][0])
        self.energy_sum += energy
        self.reward_sum += m.reward
        self.mood_steps[m.dominant] += 1
        self.choice_steps[m.choice] += 1
        self.decisions += m.decision
        if m.choice != self._last_choice and self._last_choice >= 0:
            self.switches += 1
        self._last_choice = m.choice
        if self._last_mood is not None and m.dominant != self._last_mood:
            self.mood_changes += 1
        self._last_mood = m.dominant
        window = self._window  # energy sum, reward sum, steps: Python floats, the same sums
        window[0] += energy
        window[1] += m.reward
        window[2] += 1.0
        if self.steps % self.sample_steps == 0:
            trace = self.trace
            trace["time"].append(self.steps * self.dt)
            trace["energy"].append(energy)
            trace["dominant"].append(m.dominant)
            trace["choice"].append(m.choice)
            trace["intensities"].append(m.intensities.copy())
        self.steps += 1
        if self.steps % self.window_steps == 0:
            self._close_window(counters)

    def _close_window(self, counters: Counters) -> None:
        energy, reward, n = self._window
        start = self._window_start
        hours = n * self.dt / HOUR
        self.curve.append(
            {
                "time": self.steps * self.dt,
                "mean_energy": energy / n,
                "mean_reward": reward / n,
                "deaths_per_hour": (counters.deaths - start.deaths) / hours,
                "collisions_per_hour": (counters.collisions - start.collisions) / hours,
                "eaten_per_hour": (counters.eaten - start.eaten) / hours,
            }
        )
        self._window = [0.0, 0.0, 0.0]
        self._window_start = Counters(**vars(counters))


def summarize(tally: Tally, task: Foraging, config) -> dict[str, Any]:
    """The run's metrics, all rates per simulated hour."""
    counters = task.counters
    seconds = tally.steps * tally.dt
    hours = seconds / HOUR
    return {
        "simulated_seconds": seconds,
        "steps": tally.steps,
        "deaths": counters.deaths,
        "collisions": counters.collisions,
        "bumps": counters.bumps,
        "energy_eaten": counters.eaten,
        "deaths_per_hour": counters.deaths / hours,
        "collisions_per_hour": counters.collisions / hours,
        "eaten_per_hour": counters.eaten / hours,
        "switches_per_hour": tally.switches / hours,
        "decisions_per_hour": tally.decisions / hours,
        "emotion_changes_per_hour": tally.mood_changes / hours,
        "mean_emotion_episode": seconds / (tally.mood_changes + 1),
        "mean_energy": tally.energy_sum / max(1, tally.steps),
        "mean_reward": tally.reward_sum / max(1, tally.steps),
        "time_per_emotion": {
            mood: float(n) / max(1, tally.steps)
            for mood, n in zip(MOODS, tally.mood_steps, strict=True)
        },
        "time_per_behaviour": {
            name: float(n) / max(1, tally.steps)
            for name, n in zip(tally.choices, tally.choice_steps, strict=True)
        },
        "learning_curve": tally.curve,
    }
