"""Judge the task's calibration (SPEC 4): the baselines' deaths and energy per hour.

A well-calibrated task lets the hand-written arbiter survive with few or no deaths,
kills uniform random selection several times an hour, and leaves each behaviour
alone worse than the arbiter. Usage: python tools/baselines.py --duration 1800 --seeds 2
"""

from __future__ import annotations

import argparse
import json
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from emorl.experiments.config import RunConfig, replace
from emorl.experiments.run import run

CONDITIONS = {
    "arbiter": {"mind.controller.selection": "arbiter"},
    "random": {"mind.controller.selection": "random"},
    "avoid only": {
        "mind.controller.selection": "fixed",
        "mind.controller.fixed_behaviour": "avoid",
    },
    "seek only": {"mind.controller.selection": "fixed", "mind.controller.fixed_behaviour": "seek"},
    "wall only": {"mind.controller.selection": "fixed", "mind.controller.fixed_behaviour": "wall"},
    "learned": {},
}


def trial(args: tuple[str, int, float, str]) -> tuple[str, int, dict]:
    name, seed, duration, root = args
    changes = {
        **CONDITIONS[name],
        "seed": seed,
        "duration": duration,
        "record": False,
        "figures": False,
        "progress": False,
        "out": str(Path(root) / f"{name.replace(' ', '_')}-{seed}"),
    }
    folder = run(replace(RunConfig(), changes))
    return name, seed, json.loads((folder / "summary.json").read_text())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=1800.0)
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--only", nargs="*", default=list(CONDITIONS))
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as root:
        jobs = [(n, s, args.duration, root) for n in args.only for s in range(args.seeds)]
        with ProcessPoolExecutor(args.workers) as pool:
            results = list(pool.map(trial, jobs))
    print(
        f"{'condition':12} {'seed':>4} {'deaths/h':>9} {'energy':>7} {'eaten/h':>8} "
        f"{'bumps':>6} {'coll/h':>7}"
    )
    for name, seed, s in results:
        print(
            f"{name:12} {seed:4d} {s['deaths_per_hour']:9.1f} {s['mean_energy']:7.3f} "
            f"{s['eaten_per_hour']:8.3f} {s['bumps']:6d} {s['collisions_per_hour']:7.1f}"
        )


if __name__ == "__main__":
    main()
