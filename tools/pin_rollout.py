"""Regenerate tests/data/rollout.sha256, the pinned rollout of tests/test_determinism.py.

    python tools/pin_rollout.py          # run the pinned command, write its digest
    python tools/pin_rollout.py --check  # only say whether the digest still matches

Run it only when a change is *meant* to change what a run does (new default
numbers in TaskConfig, the mind or the MJCF, a new rollout column, a fixed
bug), and say so in the commit. Never run it to make an optimisation pass: an
optimisation must leave the rollout of a seed identical, byte for byte.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import platform
import sys
import tempfile
from pathlib import Path

from emorl.experiments import kernels

ROOT = Path(__file__).resolve().parents[1]
PIN_FILE = ROOT / "tests" / "data" / "rollout.sha256"
PINNED_ARGS = (
    "--quick",
    "--quick-duration",
    "20",
    "--seed",
    "7",
    "--no-figures",
    "--no-progress",
)
"""The pinned run: `emorl run` with these options (20 simulated seconds, 1000 rows)."""


def pinned_rollout_digest(out: Path) -> str:
    """Run the pinned command into `out` (a new folder) and return its rollout's SHA-256."""
    from emorl.cli import main
    from emorl.experiments import folders

    main(["run", *PINNED_ARGS, "--out", str(out)])
    return hashlib.sha256((Path(out) / folders.ROLLOUT_FILE).read_bytes()).hexdigest()


def versions() -> str:
    """The libraries and platform the digest was made with (a rollout depends on them)."""
    import mujoco
    import numpy

    return (
        f"mujoco {mujoco.__version__}, numpy {numpy.__version__}, "
        f"python {platform.python_version()}, {platform.system()} {platform.machine()}"
    )


@dataclasses.dataclass(frozen=True)
class Pin:
    """What the pin file holds: the rollout's digest and the kernels it was made with."""

    rollout: str
    """SHA-256 of the pinned run's rollout.parquet."""
    kernels: str
    """`kernels.fingerprint()` of the machine that made it: the digest holds where it matches."""


def read_pin(path: Path = PIN_FILE) -> Pin:
    """The pin: the file's `kernels` and `rollout` lines (lines starting # are comments)."""
    fields = {}
    for line in path.read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            key, _, value = line.partition(" ")
            fields[key] = value.strip()
    if set(fields) != {"kernels", "rollout"}:
        raise ValueError(f"{path}: needs a 'kernels' and a 'rollout' line (tools/pin_rollout.py)")
    return Pin(**fields)


def write_pin(digest: str, path: Path = PIN_FILE) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(
        f"# SHA-256 of rollout.parquet from: emorl run {' '.join(PINNED_ARGS)}\n"
        f"# made with {versions()}\n"
        f"# numeric kernels: {kernels.describe()}\n"
        "# regenerate with tools/pin_rollout.py, only for a deliberate behaviour change\n"
        f"kernels {kernels.fingerprint()}\n"
        f"rollout {digest}\n"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare, do not write")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        digest = pinned_rollout_digest(Path(tmp) / "run")
    if args.check:
        pin, here = read_pin(), kernels.fingerprint()
        print(f"pinned  {pin.rollout}\nnow     {digest}")
        if here != pin.kernels:
            print(f"numeric kernels differ (pinned {pin.kernels}, here {here}): this machine")
            print("rounds differently, so the pinned digest does not apply to it")
            return 1
        print("same" if pin.rollout == digest else "DIFFERENT")
        return 0 if pin.rollout == digest else 1
    write_pin(digest)
    print(f"wrote {PIN_FILE.relative_to(ROOT)}: {digest}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
