"""Judge the task's calibration (SPEC 4): the baselines' deaths and energy per hour.

A well-calibrated task lets the hand-written arbiter survive with few or no deaths,
kills uniform random selection several times an hour, and leaves each behaviour
alone worse than the arbiter. This runs the 'calibration' sweep preset and prints
one line per trial. Usage: python tools/baselines.py --duration 1200 --seeds 2
"""

from __future__ import annotations

import argparse

from emorl.experiments.sweep import SweepConfig, results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=1200.0)
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default="", help="sweep folder to keep (default: temporary)")
    args = parser.parse_args()
    spec = SweepConfig(
        out=args.out,
        preset="calibration",
        set=(f"duration={args.duration}", "record=false", "figures=false"),
        seeds=args.seeds,
        workers=args.workers,
        report=False,
    )
    trials = results(spec)
    print(f"{'condition':12} {'seed':>4} {'deaths/h':>9} {'energy':>7} {'eaten/h':>8} "
          f"{'bumps':>6} {'coll/h':>7}")  # fmt: skip
    for r in trials:
        s = r.get("summary")
        if s is None:
            print(f"{r['condition']:12} {r['seed']:4d} failed: {r['error']}")
            continue
        print(
            f"{r['condition']:12} {r['seed']:4d} {s['deaths_per_hour']:9.1f} "
            f"{s['mean_energy']:7.3f} {s['eaten_per_hour']:8.3f} {s['bumps']:6d} "
            f"{s['collisions_per_hour']:7.1f}"
        )


if __name__ == "__main__":
    main()
