"""Does the learner learn on the task? Emotion reward with emotion-triggered behaviours vs random.

The full version of tests/test_learning.py's comparison (SPEC 6, claim 1): the `learning`
sweep preset, two learners ('emotion', the paper's discount per decision, and
'timed-discount') and uniform random selection over the same seeds, each a whole
`emorl run` of 30 simulated minutes, then per-seed and mean deaths per hour, mean energy and
energy eaten per hour, with one-sided Welch tests of each learner against random in the
claimed direction (fewer deaths, more energy, more eaten).
Usage: python tools/learning.py --seeds 20 --workers 2 [--set KEY=VALUE ...]
"""

from __future__ import annotations

import argparse

import numpy as np

from emorl.experiments import stats
from emorl.experiments.presets import LEARNING
from emorl.experiments.sweep import SweepConfig, results

METRICS = (
    ("deaths_per_hour", "less"),
    ("mean_energy", "greater"),
    ("eaten_per_hour", "greater"),
)
"""Summary metrics compared, each with the direction in which a learner should differ."""

BASELINE = "random"
"""The condition every learner is compared with."""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default="", help="sweep folder to keep (default: temporary)")
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a config field for every condition, e.g. duration=3600 (repeatable)",
    )
    args = parser.parse_args()
    spec = SweepConfig(
        out=args.out,
        preset="learning",
        set=("record=false", "figures=false", *args.set),
        seeds=args.seeds,
        workers=args.workers,
        report=False,
    )
    by_condition: dict[str, list[dict]] = {name: [] for name in LEARNING}
    print(f"{'condition':16} {'seed':>4} {'deaths/h':>9} {'energy':>7} {'eaten/h':>8}")
    for r in results(spec):
        s = r.get("summary")
        if s is None:
            raise SystemExit(f"{r['condition']} seed {r['seed']} failed: {r['error']}")
        by_condition[r["condition"]].append(s)
        print(
            f"{r['condition']:16} {r['seed']:4d} {s['deaths_per_hour']:9.1f} "
            f"{s['mean_energy']:7.3f} {s['eaten_per_hour']:8.3f}"
        )
    baseline = by_condition[BASELINE]
    for name, runs in by_condition.items():
        if name == BASELINE:
            continue
        print(f"\n{name} vs {BASELINE}")
        for key, direction in METRICS:
            a = np.array([s[key] for s in runs])
            b = np.array([s[key] for s in baseline])
            line = f"  {key:16} {name} {a.mean():7.3f}  {BASELINE} {b.mean():7.3f}"
            if len(a) > 1 and len(b) > 1:
                test = stats.compare(a, b, alternative=direction)
                line += f"  {direction} than {BASELINE}: p = {test.p_value:.4f}"
            print(line)


if __name__ == "__main__":
    main()
