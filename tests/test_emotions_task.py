"""The emotion rules of SPEC 5.2 where the body is involved, on the real task.

Driven by the scripted scenario of tools/emotions_scenario.py (the same run
that makes the figure in docs/emotions.md).
"""

import sys
from pathlib import Path

import numpy as np
import pytest

from emorl.mind.emotions import EMOTIONS

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
from emotions_scenario import scenario  # noqa: E402

HAPPINESS, SADNESS, FEAR, ANGER = range(len(EMOTIONS))


@pytest.fixture(scope="module")
def trace():
    return scenario(seed=0)


def dominant(trace, phase, which="last"):
    mask = np.flatnonzero(trace["phase"] == phase)
    e = trace["e"][mask[-1] if which == "last" else mask]
    return e


def test_nothing_wrong_makes_the_robot_happy(trace):
    e = dominant(trace, "cruise")
    assert e.argmax() == HAPPINESS and e[HAPPINESS] > 0.5


def test_a_bump_into_a_wall_makes_it_fearful(trace):
    crash = np.flatnonzero(trace["phase"] == "crash")
    pain = trace["s"][crash, 1]
    assert pain.max() > 0.5, "driving into the wall caused no pain"
    hit = crash[np.argmax(pain > 0.5)]
    e = trace["e"][hit + 1]
    assert e.argmax() == FEAR and e[FEAR] > 0.5


def test_staying_still_makes_it_angry_until_the_behaviour_changes(trace):
    e = dominant(trace, "still")
    assert e.argmax() == ANGER and e[ANGER] > 0.5
    first_after = dominant(trace, "starved", "all")[5]
    assert first_after[ANGER] < 0.5, "anger outlived the restlessness reset"


def test_very_low_energy_and_not_eating_makes_it_sad(trace):
    e = dominant(trace, "starved")
    assert e.argmax() == SADNESS and e[SADNESS] > 0.5


def test_the_lamp_feeds_the_robot_only_with_its_back_to_it(trace):
    eating = trace["s"][:, 4]
    assert eating[trace["phase"] == "bump"].max() == 0.0  # facing the lamp: no food
    assert eating[np.isin(trace["phase"], ["turn", "eat"])].max() > 0.5
