"""The power analysis behind the claims' protocol, from a pilot sweep.

    python tools/power.py SWEEP_FOLDER_OR_PILOT_JSON [--fraction 0.25] [--power 0.8]

(`docs/results/data/pilot.json` holds the pilot's per-trial summaries.)

For each primary metric it prints, per condition, the mean and the standard deviation
between seeds over the last half of each trial. It then takes the references' gap
(arbiter against random selection) on that metric and the margin the protocol's rule
gives (`--fraction` of the gap). Last come the seeds per arm that reach the asked
power: for an equivalence claim (TOST at the margin, true difference 0) and for a
directional claim (a true difference of the margin). The power is computed with
scipy's noncentral t, at df = 2 (n - 1) and the pooled SD of the learner conditions.
For TOST it is the lower bound 2 x (one side's power) - 1.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from emorl.experiments import stats
from emorl.experiments.report import ReportConfig, collect, gather

PRIMARY = ("eaten_per_hour", "hungry_fraction", "deaths_per_hour")
"""The protocol's primary metrics: energy eaten, time hungry, and deaths (a rate)."""
REFERENCES = ("arbiter", "random")
"""The conditions whose gap sets the margins."""
MAX_SEEDS = 10_000


def seeds_for(power: float, difference: float, sd: float, alpha: float, tost: bool) -> int:
    """Fewest seeds per arm that reach `power` (TOST: with both one-sided tests), for two
    arms of n seeds and one SD (df = 2 (n - 1))."""
    for n in range(2, MAX_SEEDS):
        p = stats.one_sided_power(difference, sd * math.sqrt(2.0 / n), 2 * (n - 1), alpha)
        if (2.0 * p - 1.0 if tost else p) >= power:
            return n
    return MAX_SEEDS


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep", type=Path)
    parser.add_argument("--fraction", type=float, default=0.25)
    parser.add_argument("--power", type=float, default=0.8)
    parser.add_argument("--alpha", type=float, default=0.05)
    args = parser.parse_args()
    data, failed = collect(gather(args.sweep, replay=False).trials, ReportConfig())
    if failed:
        print(f"{len(failed)} trials failed or are missing; they are left out")
    learners = [c for c in data if c not in REFERENCES]
    for metric in PRIMARY:
        print(f"\n## {metric} (last half of each trial)\n")
        print("| condition | seeds | mean | SD between seeds |")
        print("|---|---|---|---|")
        for condition, values in data.items():
            v = np.asarray(values[metric])
            print(f"| {condition} | {len(v)} | {v.mean():.4g} | {v.std(ddof=1):.3g} |")
        if not all(r in data for r in REFERENCES):
            continue
        gap = abs(np.mean(data["arbiter"][metric]) - np.mean(data["random"][metric]))
        margin = args.fraction * gap
        variances = [np.var(data[c][metric], ddof=1) for c in learners]
        sd = math.sqrt(float(np.mean(variances))) if variances else float("nan")
        tost = seeds_for(args.power, margin, sd, args.alpha, tost=True)
        directional = seeds_for(args.power, margin, sd, args.alpha, tost=False)
        print(
            f"\narbiter - random gap {gap:.4g}; margin ({args.fraction:g} of it) {margin:.4g};"
            f" pooled learner SD {sd:.3g}.\nSeeds per arm for power {args.power:g} at"
            f" alpha {args.alpha:g}: equivalence (TOST) {tost}, a difference of one margin"
            f" {directional}."
        )


if __name__ == "__main__":
    main()
