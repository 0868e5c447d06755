"""The learner learns on the task: emotion reward with emotion-triggered behaviours vs random.

The full comparison (SPEC 6, claim 1) is slow: `pytest -m slow` runs it over five seeds of
half an hour each, and `emorl sweep --preset paper` over ten. The suite keeps a small real
version: the same runs, shorter, fewer seeds.
"""

import numpy as np
import pytest

from emorl.experiments.config import RunConfig, replace
from emorl.experiments.run import run


def condition_runs(tmp_path, selection: str, seeds: int, duration: float) -> list[dict]:
    out = []
    for seed in range(seeds):
        changes = {
            "mind.controller.selection": selection,
            "seed": seed,
            "duration": duration,
            "record": False,
            "figures": False,
            "progress": False,
            "out": str(tmp_path / f"{selection}-{seed}"),
        }
        folder = run(replace(RunConfig(), changes))
        out.append(__import__("json").loads((folder / "summary.json").read_text()))
    return out


def compare(tmp_path, seeds, duration):
    learned = condition_runs(tmp_path, "learned", seeds, duration)
    random = condition_runs(tmp_path, "random", seeds, duration)
    mean = lambda runs, key: float(np.mean([r[key] for r in runs]))  # noqa: E731
    return {
        key: (mean(learned, key), mean(random, key))
        for key in ("deaths_per_hour", "mean_energy", "eaten_per_hour")
    }


@pytest.mark.slow
def test_emotion_learning_beats_random_selection_full(tmp_path):
    """SPEC 6, claim 1. It does not hold at the current calibration: the learner eats more
    than random selection but also runs more, and dies as often (docs/experiments.md,
    "What the learner does differently from random"). Kept as the claim's check."""
    results = compare(tmp_path, seeds=5, duration=1800.0)
    (deaths_l, deaths_r), (energy_l, energy_r) = results["deaths_per_hour"], results["mean_energy"]
    assert deaths_l < deaths_r or energy_l > energy_r, results


def test_on_the_task_the_learner_learns_the_scale_of_its_returns(tmp_path):
    """Small real version: in five simulated minutes the Q networks leave their initial
    near-zero values and settle within the range of discounted returns that rewards in
    [-1, 1] allow, with the expected sign of the rewards actually received."""
    import pyarrow.compute as pc

    from emorl.experiments import records
    from emorl.mind.learner import LearnerConfig

    bound = 1.0 / (1.0 - LearnerConfig().discount)
    for seed in (0, 1):
        changes = {"seed": seed, "duration": 300.0, "figures": False, "progress": False,
                   "out": str(tmp_path / f"run-{seed}")}  # fmt: skip
        folder = run(replace(RunConfig(), changes))
        table = records.load_rollout(folder)
        decisions = table.filter(pc.field("decision"))
        q = np.stack([decisions.column(f"q_{b}").to_numpy() for b in ("avoid", "seek", "wall")])
        first, last = q[:, 0], q[:, -1]
        assert np.all(np.abs(first) < 2.0), first  # small initial weights
        # Within the returns rewards allow (10 % slack for SGD noise around the bound).
        assert np.all(np.abs(last) <= 1.1 * bound), last
        assert np.abs(last - first).max() > 2.0, (first, last)  # it learned something
        mean_reward = float(np.mean(table.column("reward").to_numpy()))
        assert np.sign(last.max()) == np.sign(mean_reward) or abs(mean_reward) < 0.05
