"""The learner learns on the task: emotion reward with emotion-triggered behaviours vs random.

The comparison (SPEC 6, claim 1) is the `learning` sweep preset. The learner that beats
random selection is its 'timed-discount' one: the paper's learner with the discount counted
per 10 simulated seconds and every behaviour's value starting at the largest return. The
paper's own rule (0.9 per decision, values from 0) does not beat random selection here
(docs/experiments.md). `pytest -m slow` runs the full comparison over 20 seeds of half an
hour; the suite keeps a small real version: the same runs, two seeds.
"""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from emorl.experiments import stats
from emorl.experiments.presets import LEARNING, LEARNING_DURATION
from emorl.experiments.sweep import SweepConfig, results


def learned_and_random(seeds: int) -> tuple[list[dict], list[dict]]:
    """Summaries of the timed-discount learner and of random selection, seed by seed."""
    spec = SweepConfig(
        out="",  # a temporary folder
        grid=("mind.controller.selection=learned,random",),
        set=(
            f"duration={LEARNING_DURATION}",
            *(f"{k}={v}" for k, v in LEARNING["timed-discount"].items()),
            "record=false",
            "figures=false",
        ),
        seeds=seeds,
        workers=2,
        report=False,
        progress=False,
    )
    by = {"selection=learned": [], "selection=random": []}
    for r in sorted(results(spec), key=lambda r: r["seed"]):
        assert "summary" in r, r
        by[r["condition"]].append(r["summary"])
    return by["selection=learned"], by["selection=random"]


def column(runs: list[dict], key: str) -> np.ndarray:
    return np.array([r[key] for r in runs])


def test_emotion_learning_eats_more_than_random_selection():
    """Small real version: two seeds of half an hour. The learner forages: it eats more
    than random selection on each seed. Deaths are not asserted here: a half-hour trial
    has 0 to 4 of them, too few to separate two policies on two seeds (the claims'
    protocol, docs/experiments.md); on a machine whose numeric kernels round otherwise
    the two seeds gave the learner 6 and 8 deaths an hour against random's 6 and 6. The
    claim itself is judged by the claims sweep, 20 seeds of two hours."""
    learned, random = learned_and_random(seeds=2)
    eaten_l, eaten_r = column(learned, "eaten_per_hour"), column(random, "eaten_per_hour")
    assert np.all(eaten_l > eaten_r), (eaten_l, eaten_r)


@pytest.mark.slow
def test_emotion_learning_beats_random_selection_full():
    """SPEC 6, claim 1, over 20 seeds: fewer deaths, one-sided Welch test at alpha."""
    learned, random = learned_and_random(seeds=20)
    deaths_l, deaths_r = column(learned, "deaths_per_hour"), column(random, "deaths_per_hour")
    test = stats.compare(deaths_l, deaths_r, alternative="less")
    assert test.p_value < stats.ALPHA, (deaths_l.mean(), deaths_r.mean(), test)


OVERESTIMATION_SLACK = 1.25
"""How far above the largest discounted return (1 / (1 - discount)) a learned Q may end."""


def test_on_the_task_the_learner_learns_the_scale_of_its_returns(tmp_path):
    """In five simulated minutes the default (paper's) Q networks leave their initial
    near-zero values and settle within the range of discounted returns that rewards in
    [-1, 1] allow, with the expected sign of the rewards actually received."""
    import pyarrow.compute as pc

    from emorl.experiments import records
    from emorl.experiments.config import RunConfig, replace
    from emorl.experiments.run import run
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
        # Within the returns rewards allow, with slack: Q-learning's max over noisy
        # estimates overshoots the bound (overestimation, Thrun and Schwartz 1993; seed 1
        # ends at 1.14x since the second fidelity round). Past 1.25x the scale is wrong.
        assert np.all(np.abs(last) <= OVERESTIMATION_SLACK * bound), last
        assert np.abs(last - first).max() > 2.0, (first, last)  # it learned something
        mean_reward = float(np.mean(table.column("reward").to_numpy()))
        assert np.sign(last.max()) == np.sign(mean_reward) or abs(mean_reward) < 0.05


def test_a_float32_learner_makes_the_float64_learners_choices(tmp_path):
    """tools/precision.py at a tiny size: over a minute of the task the learner in float32
    keeps its Q values within 1e-4 of float64's and makes the same choices, so its robots
    live the same minute (its metrics are float64's); it holds about half the bytes."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
    import precision

    result = precision.measure(
        "mind.controller.selection=learned", seeds=2, duration=60.0, out=str(tmp_path / "p"),
        workers=2,
    )  # fmt: skip
    assert result.memory[32] < 0.55 * result.memory[64], result.memory
    assert sorted(result.first_other_choice) == sorted(result.q_difference) == [0, 1], result
    assert result.metrics[64] and all(len(v) == 2 for v in result.metrics[64].values()), result
    assert all(at == math.inf for at in result.first_other_choice.values()), result
    assert all(0.0 < gap < 1e-4 for gap in result.q_difference.values()), result
    assert result.metrics[32] == result.metrics[64]
