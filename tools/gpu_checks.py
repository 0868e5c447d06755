"""The measurements that need a GPU, in one run: MuJoCo Warp's throughput, whether a robot's
full loop on the GPU is the same alone and in a batch, and the two backends' equivalence.

    python tools/gpu_checks.py [--worlds 1024 4096 16384 65536] [--short 1 --long 3]
                               [--batch 256] [--seeds 20] [--duration 7200] [--out sweeps/gpu]

1. `tools/bench.py --physics warp` at --worlds: robot control-steps and physics steps per
   second, deterministic mode on and off, the full loop on torch and on numpy, memory.
2. Batch invariance: one seed's trial of the paper's learner run alone and as one robot of
   a batch of --batch seeds, the physics on warp and the rules and the mind in torch on its
   device (`arrays=torch`); prints whether the two rollouts are the same bit for bit, or
   the first step and column where they part. On a GPU every element runs the same code,
   so they should be; on a CPU torch's vectorised loops need not round alike
   (docs/engine.md), so there this is only a check that it runs.
3. `tools/backends.py`: one condition's --seeds on the C physics and on warp, each primary
   metric tested for equivalence at the claims' margins.

Each part prints as it ends, so a run stopped at the device's time limit keeps the parts
before. docs/performance.md and docs/engine.md say where the figures go.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
from backends import main as backends_main  # tools/backends.py, beside this script
from bench import main as bench_main  # tools/bench.py, beside this script

from emorl.experiments import folders
from emorl.experiments.sweep import SweepConfig, folder_name, sweep

CONDITION = "mind.controller.selection=learned"
"""The paper's learner: the condition every part runs."""


def trial_rollout(out: Path, first_seed: int, seeds: int, seed: int, duration: float) -> Path:
    """The rollout of `seed`'s trial, run in one warp batch of `seeds` seeds from first_seed
    with the rules and the mind in torch on warp's device."""
    spec = SweepConfig(
        out=str(out),
        grid=(CONDITION,),
        set=(f"duration={duration}", "arrays=torch", "figures=false"),
        seeds=seeds,
        first_seed=first_seed,
        physics="warp",
        record_seeds=(seed,),
        backend="serial",
        report=False,
        progress=False,
    )
    root = sweep(spec)
    return root / "trials" / folder_name(CONDITION.split(".")[-1]) / f"seed-{seed}"


def compare_bits(a: Path, b: Path) -> str:
    """'the same bit for bit', or where two rollouts first part (step and column)."""
    x, y = (pq.read_table(f / folders.ROLLOUT_FILE) for f in (a, b))
    if x.num_rows != y.num_rows:
        return f"{x.num_rows} rows against {y.num_rows}"
    first = None
    for name in x.column_names:
        u, v = x[name].to_numpy(), y[name].to_numpy()
        same = (u == v) | (np.isnan(u) & np.isnan(v)) if u.dtype.kind == "f" else u == v
        differ = np.flatnonzero(~same)
        if differ.size and (first is None or differ[0] < first[0]):
            first = (int(differ[0]), name)
    if first is None:
        return "the same bit for bit"
    return f"part at step {first[0]}, first in column {first[1]!r}"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worlds", type=int, nargs="*", default=[1024, 4096, 16384, 65536])
    parser.add_argument("--short", type=float, default=1.0, help="simulated s, short bench run")
    parser.add_argument("--long", type=float, default=3.0, help="simulated s, long bench run")
    parser.add_argument("--repeats", type=int, default=1, help="bench repeats (best of)")
    parser.add_argument("--batch", type=int, default=256, help="seeds of the invariance batch")
    parser.add_argument("--invariance-duration", type=float, default=60.0, help="simulated s")
    parser.add_argument("--seeds", type=int, default=20, help="seeds of the equivalence test")
    parser.add_argument("--duration", type=float, default=7200.0, help="simulated s a trial")
    parser.add_argument("--out", default="sweeps/gpu")
    parser.add_argument("--skip", nargs="*", default=[], choices=["bench", "batch", "backends"])
    args = parser.parse_args(argv)
    out = Path(args.out)
    if "bench" not in args.skip:
        print("1. throughput (tools/bench.py --physics warp)", flush=True)
        timing = ["--short", str(args.short), "--long", str(args.long), "--repeats",
                  str(args.repeats)]  # fmt: skip
        bench_main(["--physics", "warp", "--worlds", *map(str, args.worlds), *timing])
    if "batch" not in args.skip:
        seed = args.batch // 2  # a robot in the middle of the batch
        print(f"2. batch invariance: seed {seed} alone and in a batch of {args.batch}", flush=True)
        alone = trial_rollout(out / "alone", seed, 1, seed, args.invariance_duration)
        batch = trial_rollout(out / "batch", 0, args.batch, seed, args.invariance_duration)
        print(f"   {args.invariance_duration:g} s: {compare_bits(alone, batch)}", flush=True)
    if "backends" not in args.skip:
        print(f"3. the backends' equivalence (tools/backends.py), {args.seeds} seeds", flush=True)
        backends_main(["--condition", CONDITION, "--seeds", str(args.seeds), "--duration",
                       str(args.duration), "--out", str(out / "backends")])  # fmt: skip


if __name__ == "__main__":
    main()
