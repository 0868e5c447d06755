"""The metrics of B runs, accumulated step by step so that no rollout needs re-reading.

`Tally` sees every control step of every run of a batch; `summarize` turns one run's row
of it into `summary.json`: deaths, collisions, energy eaten, behaviour switches and
decisions per simulated hour, mean energy, the share of time under each dominant emotion,
and a learning curve (the same metrics per window of simulated time).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from emorl.arrays import NUMPY, Array, move, to_numpy
from emorl.mind.controller import MindStep
from emorl.mind.emotions import MOODS, POSITIVE
from emorl.world.task import Counters

HOUR = 3600.0

NEGATIVE = ~np.array(POSITIVE)
"""Which of EMOTIONS are negative (sadness, fear, anger); the dominant state NEUTRAL is -1."""

HUNGRY_ENERGY = 0.2
"""Energy below which a robot counts as hungry: the time spent so is a survival metric that,
unlike mean energy, a death's refill does not flatter."""


def mood_sign(dominant: Any, negative: Any = NEGATIVE, xp: Any = NUMPY) -> Any:
    """+1 for a positive dominant emotion, -1 for a negative one, 0 for neutral: a direct
    switch is a step where the sign flips between +1 and -1 (`negative`: NEGATIVE in the
    namespace `xp` of `dominant`)."""
    sign = xp.where(negative[xp.maximum(dominant, 0)], -1, 1)
    return xp.where(dominant >= 0, sign, 0)


class Tally:
    """Running sums over B runs (one row each), and each run's learning curve; on the
    namespace `xp` and `device` of the batch's observations (`to_host`: back to numpy)."""

    def __init__(
        self,
        choices: Sequence[tuple[str, ...]],
        dt: float,
        window: float,
        xp: Any = NUMPY,
        device: Any = None,
    ):
        n = len(choices)
        self.choices, self.dt, self.xp = list(choices), dt, xp
        self.window_steps = max(1, round(window / dt))
        self.steps = 0
        zeros = lambda *shape, dtype=xp.float64: xp.zeros(shape, dtype=dtype, device=device)  # noqa: E731
        self.energy_sum, self.reward_sum = zeros(n), zeros(n)
        self.mood_steps = zeros(n, len(MOODS), dtype=xp.int64)
        self.choice_steps = zeros(n, len(choices[0]), dtype=xp.int64)
        self.switches = zeros(n, dtype=xp.int64)
        self.decisions = zeros(n, dtype=xp.int64)
        self.mood_changes = zeros(n, dtype=xp.int64)
        self.direct_switches = zeros(n, dtype=xp.int64)
        """Dominant-emotion changes straight from happiness to a negative emotion or back,
        with no neutral between: the jumps the paper says hormones prevent."""
        self._negative = xp.asarray(NEGATIVE, device=device)
        self._last_choice = zeros(n, dtype=xp.int64) - 1
        self._last_mood = zeros(n, dtype=xp.int64) - 1
        self._last_sign = mood_sign(self._last_mood, self._negative, xp)
        self.hungry_steps = zeros(n, dtype=xp.int64)
        self._window_hungry = zeros(n, dtype=xp.int64)
        self._window_energy, self._window_reward = zeros(n), zeros(n)
        self._window_start: Counters | None = None
        self._window_counts = self._counts()
        self.curves: list[list[dict[str, float]]] = [[] for _ in range(n)]
        self._robots = xp.arange(n, device=device)

    def to_host(self) -> Tally:
        """Bring the sums back to numpy, for `summarize`."""
        move(self, NUMPY)
        self.xp = NUMPY
        return self

    def _copy(self, x: Any) -> Any:
        return self.xp.asarray(x, copy=True)

    def add(self, obs: Mapping[str, Array], m: MindStep, counters: Counters) -> None:
        if self._window_start is None:
            self._window_start = counters.copy()
        energy = obs["energy"]
        self.energy_sum += energy
        self.reward_sum += m.reward
        self.hungry_steps += energy < HUNGRY_ENERGY
        self.mood_steps[self._robots, m.dominant] += 1  # NEUTRAL (-1): the last column
        self.choice_steps[self._robots, m.choice] += 1
        self.decisions += m.decision
        self.switches += (m.choice != self._last_choice) & (self._last_choice >= 0)
        self._last_choice = self._copy(m.choice)
        sign = mood_sign(m.dominant, self._negative, self.xp)  # +1 positive, -1 negative, 0
        if self.steps:
            self.mood_changes += m.dominant != self._last_mood
            self.direct_switches += self._last_sign * sign < 0
        self._last_mood, self._last_sign = self._copy(m.dominant), sign
        self._window_energy += energy
        self._window_reward += m.reward
        self.steps += 1
        if self.steps % self.window_steps == 0:
            self._close_window(counters)

    def _counts(self) -> dict[str, np.ndarray]:
        """The running counts a window reports as rates, as they stand now."""
        return {
            "decisions_per_hour": self._copy(self.decisions),
            "emotion_changes_per_hour": self._copy(self.mood_changes),
            "switches_per_hour": self._copy(self.switches),
            "direct_switches_per_hour": self._copy(self.direct_switches),
        }

    def _close_window(self, counters: Counters) -> None:
        n, start = self.window_steps, self._window_start
        hours = n * self.dt / HOUR
        counts = {
            "deaths_per_hour": counters.deaths - start.deaths,
            "collisions_per_hour": counters.collisions - start.collisions,
            "eaten_per_hour": counters.eaten - start.eaten,
        }
        now = self._counts()
        counts.update({k: now[k] - self._window_counts[k] for k in now})
        hungry = to_numpy(self.hungry_steps - self._window_hungry)
        self._window_counts, self._window_hungry = now, self._copy(self.hungry_steps)
        # To the host once a window, then divided there in float64 (torch would divide
        # integer counts in its default float32).
        rates = {name: to_numpy(value) / hours for name, value in counts.items()}
        rates["hungry_fraction"] = hungry / n
        energy, reward = to_numpy(self._window_energy), to_numpy(self._window_reward)
        for run, curve in enumerate(self.curves):
            point = {
                "time": self.steps * self.dt,
                "mean_energy": float(energy[run] / n),
                "mean_reward": float(reward[run] / n),
            }
            point.update({name: float(value[run]) for name, value in rates.items()})
            curve.append(point)
        self._window_energy = self.xp.zeros_like(self._window_energy)
        self._window_reward = self.xp.zeros_like(self._window_reward)
        self._window_start = counters.copy()


def summarize(tally: Tally, counters: Counters, run: int) -> dict[str, Any]:
    """One run's metrics, all rates per simulated hour."""
    steps = max(1, tally.steps)
    seconds = tally.steps * tally.dt
    hours = seconds / HOUR
    deaths, collisions = int(counters.deaths[run]), int(counters.collisions[run])
    eaten = float(counters.eaten[run])
    return {
        "simulated_seconds": seconds,
        "steps": tally.steps,
        "deaths": deaths,
        "collisions": collisions,
        "bumps": int(counters.bumps[run]),
        "energy_eaten": eaten,
        "deaths_per_hour": deaths / hours,
        "collisions_per_hour": collisions / hours,
        "eaten_per_hour": eaten / hours,
        "switches_per_hour": int(tally.switches[run]) / hours,
        "decisions_per_hour": int(tally.decisions[run]) / hours,
        "emotion_changes_per_hour": int(tally.mood_changes[run]) / hours,
        "direct_switches_per_hour": int(tally.direct_switches[run]) / hours,
        "mean_emotion_episode": seconds / (int(tally.mood_changes[run]) + 1),
        "mean_energy": float(tally.energy_sum[run] / steps),
        "hungry_fraction": float(tally.hungry_steps[run] / steps),
        "mean_reward": float(tally.reward_sum[run] / steps),
        "time_per_emotion": {
            mood: float(n) / steps for mood, n in zip(MOODS, tally.mood_steps[run], strict=True)
        },
        "time_per_behaviour": {
            name: float(n) / steps
            for name, n in zip(tally.choices[run], tally.choice_steps[run], strict=True)
        },
        "learning_curve": tally.curves[run],
    }
