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
import hashlib
import platform
import sys
import tempfile
from pathlib import Path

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
    from emorl.experiments import records

    main(["run", *PINNED_ARGS, "--out", str(out)])
    return hashlib.sha256((Path(out) / records.ROLLOUT_FILE).read_bytes()).hexdigest()


def versions() -> str:
    """The libraries and platform the digest was made with (a rollout depends on them)."""
    import mujoco
    import numpy
    import torch

    return (
        f"mujoco {mujoco.__version__}, numpy {numpy.__version__}, torch {torch.__version__}, "
        f"python {platform.python_version()}, {platform.system()} {platform.machine()}"
    )


def read_pin(path: Path = PIN_FILE) -> str:
    """The pinned digest: the file's one line that is not a # comment."""
    lines = [line.strip() for line in path.read_text().splitlines()]
    digests = [line for line in lines if line and not line.startswith("#")]
    if len(digests) != 1:
        raise ValueError(f"{path}: expected one digest line, found {len(digests)}")
    return digests[0]


def write_pin(digest: str, path: Path = PIN_FILE) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(
        f"# SHA-256 of rollout.parquet from: emorl run {' '.join(PINNED_ARGS)}\n"
        f"# made with {versions()}\n"
        "# regenerate with tools/pin_rollout.py, only for a deliberate behaviour change\n"
        f"{digest}\n"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare, do not write")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        digest = pinned_rollout_digest(Path(tmp) / "run")
    if args.check:
        pinned = read_pin()
        print(f"pinned  {pinned}\nnow     {digest}\n{'same' if pinned == digest else 'DIFFERENT'}")
        return 0 if pinned == digest else 1
    write_pin(digest)
    print(f"wrote {PIN_FILE.relative_to(ROOT)}: {digest}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
