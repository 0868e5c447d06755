"""Do the two physics backends give the same science? One condition swept on each, compared.

    python tools/backends.py [--condition mind.controller.selection=learned] [--seeds 20]
                             [--duration 7200] [--out sweeps/backends]

Sweeps the condition's seeds on the C backend (`--physics mujoco`) and on MuJoCo Warp
(`--physics warp`, one batch), then tests each primary metric of the claims' protocol for
equivalence (TOST) at the protocol's own margins (`report.ReportConfig`: a quarter of the
arbiter - random gap), on the same settled window as the report. Trajectories differ (float32,
another collision pipeline), so the seeds' numbers are two samples of one distribution if
the backends agree. Both sweeps are resumable (rerun with the same --out).

On a GPU this is the check that warp may stand in for C in a claim; on warp's CPU device,
at a few seeds and short trials, it only shows that the comparison runs.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from emorl.experiments import stats
from emorl.experiments.report import ReportConfig, settled
from emorl.experiments.results import load_results
from emorl.experiments.sweep import SweepConfig, sweep

METRICS = {
    "eaten_per_hour": "eaten_margin",
    "hungry_fraction": "hungry_margin",
    "deaths_per_hour": "deaths_margin",
}
"""The protocol's primary metrics and the ReportConfig margin each is judged at."""


def swept(physics: str, args: argparse.Namespace) -> dict[str, list[float]]:
    """Each metric's settled value per seed of the condition on one backend."""
    spec = SweepConfig(
        out=str(Path(args.out) / physics),
        grid=(args.condition,),
        set=(f"duration={args.duration}", "record=false", "figures=false"),
        seeds=args.seeds,
        physics=physics,
        report=False,
        progress=False,
    )
    root = sweep(spec)
    fraction = ReportConfig().settled_fraction
    values: dict[str, list[float]] = {metric: [] for metric in METRICS}
    for item in load_results(root):
        if "error" in item:
            raise SystemExit(f"{physics}: seed {item['seed']} failed: {item['error']}")
        for metric in METRICS:
            values[metric].append(settled(item["summary"], metric, fraction))
    return values


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--condition", default="mind.controller.selection=learned")
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--duration", type=float, default=7200.0, help="simulated s a trial")
    parser.add_argument("--out", default="sweeps/backends")
    args = parser.parse_args(argv)
    c, warp = swept("mujoco", args), swept("warp", args)
    print(f"{args.condition}, {args.seeds} seeds x {args.duration:g} s")
    print_equivalence("C", c, "warp", warp)


def print_equivalence(
    name_a: str, a: dict[str, list[float]], name_b: str, b: dict[str, list[float]]
) -> None:
    """Each primary metric of two samples of seeds (`METRICS`: metric -> settled values),
    b - a tested for equivalence (TOST) at the protocol's margins, as a table."""
    config = ReportConfig()
    print(f"last {config.settled_fraction:.0%} of each trial; TOST at the protocol's margins")
    print(f"{'metric':>16} | {name_a + ' mean':>10} | {name_b + ' mean':>10} | {'margin':>6} | "
          f"{'difference, 95 % CI':>22} | {'TOST p':>7} | equivalent")  # fmt: skip
    for metric, margin_name in METRICS.items():
        margin = getattr(config, margin_name)
        test = stats.equivalence(b[metric], a[metric], margin)
        ci = stats.difference_ci(b[metric], a[metric])
        mean_a, mean_b = (sum(v) / len(v) for v in (a[metric], b[metric]))
        print(f"{metric:>16} | {mean_a:10.3f} | {mean_b:10.3f} | {margin:6.3f} | "
              f"{ci.difference:+8.3f} [{ci.low:+.3f}, {ci.high:+.3f}] | {test.p_value:7.3g} |"
              f" {'yes' if test.significant(config.alpha) else 'no'}")  # fmt: skip


if __name__ == "__main__":
    main()
