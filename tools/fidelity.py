"""Print the Khepera fidelity table: simulated vs reference, and fail if any check fails.

    python tools/fidelity.py [--seed N] [--model path/to/arena.xml]

The checks, references and tolerances live in `emorl.world.fidelity` (the tests
assert the same table); this script only runs them and prints the result.
"""

from __future__ import annotations

import argparse
import sys

from emorl.world import fidelity
from emorl.world.task import TaskConfig


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0, help="seed of the task and the noise")
    parser.add_argument("--model", default="", help="arena MJCF (default: the bundled one)")
    args = parser.parse_args(argv)

    rig = fidelity.Rig(TaskConfig(model=args.model), seed=args.seed)
    results = fidelity.run(rig=rig)
    print(fidelity.format_table(results))

    print("\nsources:")
    for source in dict.fromkeys(r.check.source for r in results):
        print(f"  - {source}")
    print(f"\nsim wheel separation {rig.arena.layout.axle * 1000:.1f} mm", end="")
    print(f" (reference axle {fidelity.REFERENCE_AXLE * 1000:.0f} mm)")
    print("light approach on axis (proxy, clean): distance mm -> counts")
    for distance, counts in rig.light_approach():
        print(f"  {distance * 1000:6.1f} -> {counts:5.1f}")

    failed = [r.check.name for r in results if not r.passed]
    print(f"\n{len(results) - len(failed)}/{len(results)} checks pass")
    for name in failed:
        print(f"FAILED: {name}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
