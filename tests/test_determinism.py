"""The same seed gives the same rollout, byte for byte, before and after any optimisation.

A fixed short run (`emorl run --quick --quick-duration 20 --seed 7`, figures
off; see `PINNED_ARGS` in tools/pin_rollout.py) must write a rollout.parquet
whose SHA-256 is the one stored in tests/data/rollout.sha256.

If this test fails, something changed what a run does. An optimisation must
never do that: find the change that moved a number (an operation reordered, a
random draw added or skipped, a different numpy call) and undo it. Only a
deliberate behaviour change (new default numbers in TaskConfig, the mind or
the MJCF, a new rollout column, a bug fix) may regenerate the pin, with
`python tools/pin_rollout.py`, saying so in the commit. The digest also
depends on the libraries and on the numeric kernels they pick for the CPU (the
file names those it was made with): on a machine whose kernels round differently
(`emorl.experiments.kernels`) the pinned test is skipped, saying so, and the
same-seed-twice test still runs; after upgrading MuJoCo, numpy or torch, rerun
the tool on the code before your change first, to tell an upgrade from a
regression.
"""

import sys
from pathlib import Path

import pytest

from emorl.experiments import kernels

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))

from pin_rollout import PIN_FILE, pinned_rollout_digest, read_pin, versions  # noqa: E402


def test_pinned_run_gives_the_pinned_rollout(tmp_path):
    pin, here = read_pin(), kernels.fingerprint()
    if here != pin.kernels:
        pytest.skip(
            f"pinned on numeric kernels {pin.kernels}, this machine's are {here} "
            f"({kernels.describe()}): they round differently, so the pinned digest does not "
            f"apply here (the same-seed-twice test still runs)"
        )
    digest = pinned_rollout_digest(tmp_path / "run")
    assert digest == pin.rollout, (
        f"rollout of the pinned run changed: {digest} != {pin.rollout} in {PIN_FILE}. "
        f"An optimisation must not change it; a deliberate behaviour change regenerates it "
        f"with tools/pin_rollout.py (now: {versions()}; the file names what it was made with)"
    )


def test_the_same_seed_twice_gives_the_same_rollout(tmp_path):
    assert pinned_rollout_digest(tmp_path / "one") == pinned_rollout_digest(tmp_path / "two")
