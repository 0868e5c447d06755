"""Does the learner learn on the task? Emotion reward with emotion-triggered behaviours vs random.

The full version of tests/test_learning.py's comparison (SPEC 6, claim 1): the default learner
and uniform random selection over the same seeds, each a whole `emorl run` of `--duration`
simulated seconds, then per-seed and mean deaths per hour, mean energy and energy eaten per
hour, with one-sided Welch tests in the claimed direction (fewer deaths, more energy).
Usage: python tools/learning.py --duration 1800 --seeds 5 --workers 2
"""

from __future__ import annotations

import argparse

import numpy as np

from emorl.experiments import stats
from emorl.experiments.sweep import SweepConfig, results

METRICS = (
    ("deaths_per_hour", "less"),
    ("mean_energy", "greater"),
    ("eaten_per_hour", "greater"),
)
"""Summary metrics compared, each with the direction in which the learner should differ."""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=1800.0)
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default="", help="sweep folder to keep (default: temporary)")
    args = parser.parse_args()
    spec = SweepConfig(
        out=args.out,
        grid=("mind.controller.selection=learned,random",),
        set=(f"duration={args.duration}", "record=false", "figures=false"),
        seeds=args.seeds,
        workers=args.workers,
        report=False,
    )
    trials = results(spec)
    by_condition: dict[str, list[dict]] = {}
    print(f"{'condition':24} {'seed':>4} {'deaths/h':>9} {'energy':>7} {'eaten/h':>8}")
    for r in trials:
        s = r.get("summary")
        if s is None:
            raise SystemExit(f"{r['condition']} seed {r['seed']} failed: {r['error']}")
        by_condition.setdefault(r["condition"], []).append(s)
        print(
            f"{r['condition']:24} {r['seed']:4d} {s['deaths_per_hour']:9.1f} "
            f"{s['mean_energy']:7.3f} {s['eaten_per_hour']:8.3f}"
        )
    learned, random = (by_condition[f"selection={name}"] for name in ("learned", "random"))
    print()
    for key, direction in METRICS:
        a = np.array([s[key] for s in learned])
        b = np.array([s[key] for s in random])
        line = f"{key:16} learned {a.mean():7.3f}  random {b.mean():7.3f}"
        if len(a) > 1 and len(b) > 1:
            test = stats.compare(a, b, alternative=direction)
            line += f"  learned {direction} than random: p = {test.p_value:.3f}"
        print(line)


if __name__ == "__main__":
    main()
