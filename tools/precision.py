"""What does a float32 learner change? One condition's seeds run with the learner in float64
and in float32 (`mind.learner.float_bits`), compared.

    python tools/precision.py [--condition mind.controller.selection=learned] [--seeds 10]
                              [--duration 7200] [--out sweeps/precision]

Prints the learner's memory a robot at each precision; for each seed, the simulated time at
which its float32 run first chooses another behaviour than its float64 run (until then the
two runs differ only in the learner's own numbers) and the largest difference of a Q value
before it; then each primary metric of the claims' protocol tested for equivalence (TOST) at
the protocol's margins, on the report's settled window, as tools/backends.py does for the
two physics backends. Both precisions run on the C physics and numpy, so only the learner's
precision differs. The sweep is resumable (rerun with the same --out).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
from backends import METRICS, print_equivalence  # tools/backends.py, beside this script

from emorl.experiments import folders
from emorl.experiments.report import ReportConfig, settled
from emorl.experiments.results import load_results
from emorl.experiments.sweep import SweepConfig, sweep
from emorl.mind.behaviours import BEHAVIOURS
from emorl.mind.learner import FLOAT_DTYPES, LearnerConfig, QLearner, learner_random
from emorl.mind.sensations import SENSATIONS


def memory_per_robot(bits: int) -> int:
    """Bytes of one robot's learner (networks and replay memory) at the default sizes."""
    config = LearnerConfig(float_bits=bits)
    learner = QLearner([config], len(SENSATIONS), len(BEHAVIOURS), learner_random([0]))
    return sum(v.nbytes for v in vars(learner).values() if isinstance(v, np.ndarray))


def first_difference(a: Path, b: Path) -> tuple[float, float]:
    """(simulated seconds of the first control step at which the two rollouts' behaviours
    differ, or inf; the largest |Q| difference before that step)."""
    q = [name for name in pq.read_schema(a / folders.ROLLOUT_FILE).names if name.startswith("q_")]
    columns = ["time", "behaviour", *q]
    x, y = (pq.read_table(f / folders.ROLLOUT_FILE, columns=columns) for f in (a, b))
    n = min(x.num_rows, y.num_rows)
    differ = np.flatnonzero(x["behaviour"].to_numpy()[:n] != y["behaviour"].to_numpy()[:n])
    end = int(differ[0]) if differ.size else n
    gap = 0.0
    for name in q:
        d = np.abs(x[name].to_numpy()[:end] - y[name].to_numpy()[:end])
        gap = max(gap, float(np.nanmax(d, initial=0.0)))
    return (float(x["time"].to_numpy()[end]) if differ.size else float("inf")), gap


@dataclass
class Precisions:
    """What the learner's precision changed over one condition's seeds."""

    memory: dict[int, int]
    """Bytes of one robot's learner at each precision (float_bits -> bytes)."""
    first_other_choice: dict[int, float]
    """Seed -> simulated seconds until the narrow run first chose another behaviour (inf:
    never)."""
    q_difference: dict[int, float]
    """Seed -> the largest |Q| difference before that."""
    metrics: dict[int, dict[str, list[float]]]
    """float_bits -> primary metric -> settled value per seed."""


def measure(
    condition: str, seeds: int, duration: float, out: str, backend: str = "process",
    workers: int = 0,
) -> Precisions:  # fmt: skip
    """Sweep the condition's seeds at every precision (resuming `out`) and compare them."""
    bits = sorted(FLOAT_DTYPES, reverse=True)
    spec = SweepConfig(
        out=out,
        grid=(condition, "mind.learner.float_bits=" + ",".join(map(str, bits))),
        set=(f"duration={duration}", "arrays=numpy", "figures=false"),
        seeds=seeds,
        backend=backend,
        workers=workers,
        report=False,
        progress=False,
    )
    root = sweep(spec)
    trials: dict[int, dict[int, dict]] = {b: {} for b in bits}
    for item in load_results(root):
        if "error" in item:
            raise SystemExit(f"{item['condition']} seed {item['seed']}: {item['error']}")
        b = next(b for b in bits if f"float_bits={b}" in item["condition"])
        trials[b][int(item["seed"])] = item
    wide, narrow = bits
    result = Precisions({b: memory_per_robot(b) for b in bits}, {}, {}, {})
    for seed in sorted(trials[wide]):
        folders_ = (root / trials[b][seed]["folder"] for b in (wide, narrow))
        at, gap = first_difference(*folders_)
        result.first_other_choice[seed], result.q_difference[seed] = at, gap
    fraction = ReportConfig().settled_fraction
    for b in bits:
        result.metrics[b] = {
            metric: [settled(trials[b][s]["summary"], metric, fraction) for s in sorted(trials[b])]
            for metric in METRICS
        }
    return result


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--condition", default="mind.controller.selection=learned")
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--duration", type=float, default=7200.0, help="simulated s a trial")
    parser.add_argument("--out", default="sweeps/precision")
    parser.add_argument("--workers", type=int, default=0, help="0: one per core")
    args = parser.parse_args(argv)
    result = measure(args.condition, args.seeds, args.duration, args.out, workers=args.workers)
    wide, narrow = sorted(result.memory, reverse=True)
    print(f"{args.condition}, {args.seeds} seeds x {args.duration:g} s; C physics, numpy")
    for b, size in result.memory.items():
        print(f"learner of one robot in float{b}: {size / 1e6:.3f} MB")
    print(f"{'seed':>4} | {'first other choice, s':>21} | {'largest Q difference before':>27}")
    for seed, at in result.first_other_choice.items():
        print(f"{seed:>4} | {at:21.1f} | {result.q_difference[seed]:27.2e}")
    print_equivalence(f"float{wide}", result.metrics[wide], f"float{narrow}",
                      result.metrics[narrow])  # fmt: skip


if __name__ == "__main__":
    main()
