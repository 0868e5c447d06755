"""The same seed gives the same rollout, byte for byte: twice, alone or in any batch.

A fixed short run (`emorl run --quick --quick-duration 20 --seed 7`, figures off; see
`PINNED_ARGS` in tools/pin_rollout.py) must write a rollout.parquet whose SHA-256 is the one
stored in tests/data/rollout.sha256.

If the pin test fails, something changed what a run does. An optimisation must never do
that: find the change that moved a number (an operation reordered, a random draw added or
skipped, a different numpy call) and undo it. Only a deliberate behaviour change (new
default numbers in TaskConfig, the mind or the MJCF, a new rollout column, a bug fix) may
regenerate the pin, with `python tools/pin_rollout.py`, saying so in the commit. The digest
also depends on the libraries and on the numeric kernels they pick for the CPU (the file
names those it was made with): on a machine whose kernels round differently
(`emorl.experiments.kernels`) the pinned test is skipped, saying so, and the other tests
still run; after upgrading MuJoCo or numpy, rerun the tool on the code before your change
first, to tell an upgrade from a regression.

A trial's rollout and summary must also be the same whether it runs alone or inside a batch,
at any position, beside companions of other conditions: every rule and every learner step
is per robot, written with operations whose rounding does not depend on the batch.
"""

import hashlib
import sys
from pathlib import Path

import pytest

from emorl.experiments import kernels
from emorl.experiments.config import RunConfig, replace
from emorl.experiments.run import run_batch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))

from pin_rollout import PIN_FILE, pinned_rollout_digest, read_pin, versions  # noqa: E402

BATCH_SECONDS = 30.0
"""Simulated seconds of the batch test: decisions, replays and bumps happen in it."""
COMPANIONS = (
    {"seed": 1},
    {"seed": 2, "mind.controller.selection": "random"},
    {"seed": 3, "mind.controller.trigger": "step"},
    {"seed": 4, "mind.controller.selection": "arbiter"},
    {"seed": 5, "mind.controller.control": "actions"},
    {"seed": 6, "mind.learner.discount_seconds": 10.0, "mind.learner.initial_value": 10.0},
    {"seed": 8, "mind.emotions.hormone_gain": 0.0, "mind.controller.reward": "sensation"},
    {"seed": 9, "task.randomise.enabled": True},
)
"""Trials of other conditions that share the batch with the pinned one."""


def test_pinned_run_gives_the_pinned_rollout(tmp_path):
    pin, here = read_pin(), kernels.fingerprint()
    if here != pin.kernels:
        pytest.skip(
            f"pinned on numeric kernels {pin.kernels}, this machine's are {here} "
            f"({kernels.describe()}): they round differently, so the pinned digest does not "
            f"apply here (the other determinism tests still run)"
        )
    digest = pinned_rollout_digest(tmp_path / "run")
    assert digest == pin.rollout, (
        f"rollout of the pinned run changed: {digest} != {pin.rollout} in {PIN_FILE}. "
        f"An optimisation must not change it; a deliberate behaviour change regenerates it "
        f"with tools/pin_rollout.py (now: {versions()}; the file names what it was made with)"
    )


def test_the_same_seed_twice_gives_the_same_rollout(tmp_path):
    assert pinned_rollout_digest(tmp_path / "one") == pinned_rollout_digest(tmp_path / "two")


def _digests(folder: Path) -> tuple[str, str]:
    return tuple(
        hashlib.sha256((folder / name).read_bytes()).hexdigest()
        for name in ("rollout.parquet", "summary.json")
    )


@pytest.fixture(scope="module")
def batch_runs(tmp_path_factory):
    """The pinned trial alone, then in batches of 3 and 8 at the first, a middle and the
    last position; returns (size, position) -> its digests."""
    root = tmp_path_factory.mktemp("batches")
    base = {"quick": True, "quick_duration": BATCH_SECONDS, "figures": False, "progress": False}
    target = replace(RunConfig(), {**base, "seed": 7})
    companions = [replace(RunConfig(), {**base, **c}) for c in COMPANIONS]
    run_batch([target], [root / "alone"])
    out = {(1, 0): _digests(root / "alone")}
    for size in (3, 8):
        for position in sorted({0, size // 2, size - 1}):
            others = companions[: size - 1]
            configs = [*others[:position], target, *others[position:]]
            folders = [root / f"{size}-{position}-{i}" for i in range(size)]
            assert run_batch(configs, folders) == [None] * size
            out[(size, position)] = _digests(folders[position])
    return out


@pytest.mark.parametrize("size, position", [(3, 0), (3, 1), (3, 2), (8, 0), (8, 4), (8, 7)])
def test_a_trial_is_the_same_alone_and_at_any_place_in_any_batch(batch_runs, size, position):
    assert batch_runs[(size, position)] == batch_runs[(1, 0)]
