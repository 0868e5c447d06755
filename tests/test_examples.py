"""The examples run as a user would run them, at a tiny size."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("gymnasium", reason="the example DQN uses the Gymnasium interface")

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def test_the_example_dqn_learns_on_the_behaviour_level(tmp_path):
    out = tmp_path / "dqn.json"
    result = subprocess.run(
        [sys.executable, str(EXAMPLES / "dqn.py"), "--total-seconds", "40",
         "--learning-starts", "4", "--batch-size", "8", "--target-network-frequency", "5",
         "--out", str(out)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    results = json.loads(out.read_text())
    assert results["simulated_seconds"] >= 40.0
    assert results["decisions"] > 4 and results["updates"] == results["decisions"] - 4
    assert -1.0 <= results["mean_reward_last_half"] <= 1.0
