"""The example DQN against the built-in learner and random selection, over a few seeds.

    python tools/compare_learners.py --seconds 3600 --seeds 1 2 3

All three choose among the same three behaviours on the same trigger (the emotion
trigger), in the same world and body, for the same simulated time; a death refills the
robot in place for all three. Prints one row per arm: deaths per hour over the last half
(mean and each seed) and the mean emotion reward over the last half.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "examples"))

ARMS = ("dqn (examples/dqn.py)", "built-in learner", "random selection")


def built_in(selection: str, seed: int, seconds: float) -> dict:
    from emorl.experiments.config import RunConfig, replace
    from emorl.experiments.run import run

    with tempfile.TemporaryDirectory() as scratch:
        config = replace(RunConfig(), {
            "seed": seed, "duration": seconds, "record": False, "figures": False,
            "progress": False, "out": str(Path(scratch) / "run"),
            "mind.controller.selection": selection,
        })  # fmt: skip
        summary = json.loads((run(config) / "summary.json").read_text())
    late = [c for c in summary["learning_curve"] if c["time"] > seconds / 2.0]
    return {
        "deaths_per_hour_last_half": float(np.mean([c["deaths_per_hour"] for c in late])),
        "mean_reward_last_half": float(np.mean([c["mean_reward"] for c in late])),
    }


def trial(arm: str, seed: int, seconds: float) -> tuple[str, int, dict]:
    if arm.startswith("dqn"):
        import dqn

        return arm, seed, dqn.main(dqn.Args(seed=seed, total_seconds=seconds))
    selection = "learned" if arm == "built-in learner" else "random"
    return arm, seed, built_in(selection, seed, seconds)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3600.0)
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    with ProcessPoolExecutor(args.workers) as pool:
        jobs = [pool.submit(trial, arm, s, args.seconds) for arm in ARMS for s in args.seeds]
        results = [job.result() for job in jobs]
    print(f"\n{args.seconds:g} s per trial, seeds {args.seeds}; the last half is judged\n")
    print("| arm | deaths / h (mean) | per seed | mean emotion reward |")
    print("|---|---|---|---|")
    for arm in ARMS:
        rows = [r for a, _, r in results if a == arm]
        deaths = [r["deaths_per_hour_last_half"] for r in rows]
        reward = np.mean([r["mean_reward_last_half"] for r in rows])
        each = ", ".join(f"{d:.1f}" for d in deaths)
        print(f"| {arm} | {np.mean(deaths):.1f} | {each} | {reward:+.3f} |")


if __name__ == "__main__":
    main()
