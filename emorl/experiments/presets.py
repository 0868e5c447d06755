"""Named sets of sweep conditions: the paper's experiment set among them.

Each condition is the set of config fields it changes from the defaults (the
default mind is the paper's: emotion reward, feelings as perception,
emotion-triggered transitions between the three behaviours, learned).
"""

from __future__ import annotations

from typing import Any

PAPER_DURATION = 900.0
"""Simulated seconds per trial of the paper preset: 15 minutes, what 120 trials allow on
2 cores in about an hour. docs/experiments.md shows what the learning curves do in that
time; the report judges the claims on the second half of each run."""
PAPER_CURVE_WINDOW = 150.0
"""Learning-curve window of the preset's trials: six points per trial."""

_fixed = {"mind.controller.selection": "fixed"}

PAPER: dict[str, dict[str, Any]] = {
    "emotion": {},
    "sensation-reward": {"mind.controller.reward": "sensation"},
    "raw-perception": {"mind.controller.perception": "sensations"},
    "interval-trigger": {"mind.controller.trigger": "interval"},
    "every-step": {"mind.controller.trigger": "step"},
    "actions": {"mind.controller.control": "actions"},
    "no-hormones": {"mind.emotions.hormone_gain": 0.0},
    "random": {"mind.controller.selection": "random"},
    "avoid-only": {**_fixed, "mind.controller.fixed_behaviour": "avoid"},
    "seek-only": {**_fixed, "mind.controller.fixed_behaviour": "seek"},
    "wall-only": {**_fixed, "mind.controller.fixed_behaviour": "wall"},
    "arbiter": {"mind.controller.selection": "arbiter"},
}
"""The conditions the six claims of SPEC section 6 need, and the baselines."""

CALIBRATION = ("arbiter", "random", "avoid-only", "seek-only", "wall-only", "emotion")
"""The conditions that judge the task's calibration (SPEC section 4) and the learner."""

LEARNING_DURATION = 1800.0
"""Simulated seconds per trial of the learning preset: the learner's lead over random
selection shows after the first tank of energy, which lasts about 15 minutes."""

TIMED_DISCOUNT: dict[str, Any] = {
    "mind.learner.discount_seconds": 10.0,
    "mind.learner.initial_value": 10.0,
}
"""The timed-discount learner, the second learner every claim is judged under: the paper's
discount of 0.9 per 10 simulated seconds instead of per decision, and every behaviour's
value starting at the largest return, 1 / (1 - 0.9) = 10 (`LearnerConfig.initial_value`
says why). Both numbers follow `LearnerConfig.discount`'s default; set them again if it
changes."""

LEARNING: dict[str, dict[str, Any]] = {
    "emotion": PAPER["emotion"],
    "timed-discount": TIMED_DISCOUNT,
    "random": PAPER["random"],
}
"""SPEC 6, claim 1, with two learners against random selection. 'emotion' is the default
mind, as in the paper preset (0.9 per decision, values starting near 0). 'timed-discount'
discounts 0.9 per 10 simulated seconds, so the learner's horizon (about 100 s) reaches
the time a fed robot takes to starve, and starts every behaviour's value at the largest
return (1 / (1 - 0.9)), so a behaviour no early decision happened to try is still tried
(docs/experiments.md, "A learner that beats random selection")."""

PILOT_DURATION = 14400.0
"""Simulated seconds per pilot trial: four hours, long enough to see whether the learning
curves have settled and to measure each metric's spread between seeds."""
PILOT_CURVE_WINDOW = 600.0
"""Learning-curve window of the pilot: 24 points per trial."""

PILOT: dict[str, dict[str, Any]] = {
    "emotion": PAPER["emotion"],
    "timed-discount": TIMED_DISCOUNT,
    "actions": PAPER["actions"],
    "random": PAPER["random"],
    "arbiter": PAPER["arbiter"],
}
"""The pilot behind the claims' protocol: both learners, the action-level controller, and
the two references (random selection, the hand-written arbiter) whose gap sets the
margins (docs/experiments.md, "Protocol")."""

CLAIMS_DURATION = 7200.0
"""Simulated seconds per trial of the claims preset: two hours, judged on the last (the
protocol in docs/experiments.md, chosen from the pilot's 4-hour curves)."""
CLAIMS_CURVE_WINDOW = 300.0
"""Learning-curve window of the claims preset: 24 points per trial."""
LEARNERS: dict[str, dict[str, Any]] = {
    "paper": PAPER["emotion"],
    "timed": TIMED_DISCOUNT,
}
"""The two learners every claim is judged under: the paper's QCON (0.9 per decision) and
the timed-discount learner (0.9 per 10 s, values starting high)."""
INTERVALS = (1.0, 2.0, 4.0, 8.0)
"""Seconds between decisions of the interval triggers claim 5 compares against."""
MATCHED_INTERVAL = {"paper": 3.66, "timed": 2.74}
"""Each learner's mean time between emotion-triggered decisions over the pilot's last
half (982 and 1313 decisions an hour): the interval trigger that makes as many decisions."""


REFERENCES = ("random", "arbiter", "avoid-only", "seek-only", "wall-only")
"""The claims preset's references: no learning, so every claim's learner is measured
against them (random selection, the hand-written arbiter, each behaviour alone)."""


def _claims() -> dict[str, dict[str, Any]]:
    """Per learner, the conditions of the six claims; then the references."""
    out: dict[str, dict[str, Any]] = {}
    for learner, base in LEARNERS.items():
        out[learner] = dict(base)
        for name in ("sensation-reward", "raw-perception", "every-step", "actions",
                     "no-hormones"):  # fmt: skip
            out[f"{learner}-{name}"] = {**base, **PAPER[name]}
        timed = {"mind.controller.trigger": "interval"}
        for seconds in INTERVALS:
            out[f"{learner}-interval-{seconds:g}s"] = {
                **base,
                **timed,
                "mind.controller.interval": seconds,
            }
        out[f"{learner}-interval-matched"] = {
            **base,
            **timed,
            "mind.controller.interval": MATCHED_INTERVAL[learner],
        }
    for name in REFERENCES:
        out[name] = PAPER[name]
    for name in out:  # only the learners' own trials keep a rollout: claim 6 replays them
        if name not in LEARNERS:
            out[name] = {"record": False, **out[name]}
    return out


CLAIMS = _claims()
"""The claims preset: each claim's conditions under both learners, and the references."""

SENSITIVITY_DURATION = 3600.0
"""Simulated seconds per trial of the reward-and-survival study: one hour, half the
protocol's length, so that the study fits about an hour on 2 cores at 10 seeds."""
HUNGER_WEIGHTS = (0.5, 1.0, 2.0)
"""Factors on the emotion table's hunger column (how much hunger drives each emotion)."""
DEATH_REWARDS = (0.0, -0.5, -1.0)
"""Rewards on the step of a death (0: none, the paper's setting)."""
KNOBS = {
    "hunger": ("hunger weight (x the table's)", HUNGER_WEIGHTS, 1.0),
    "death": ("reward at death", DEATH_REWARDS, 0.0),
    "lamp-pain": ("touching a lamp hurts (1) or not (0)", (1.0, 0.0), 1.0),
}
"""The study's knobs: (axis label, values, the default's value)."""


def _knob(name: str, value: float) -> dict[str, Any]:
    """The config fields one knob at one value sets."""
    if name == "hunger":
        from emorl.mind.emotions import EmotionConfig
        from emorl.mind.sensations import SENSATIONS

        column = SENSATIONS.index("hunger")
        table = [list(row) for row in EmotionConfig().dependencies]
        for row in table:
            row[column] *= value
        return {"mind.emotions.dependencies": table}
    if name == "death":
        return {"mind.controller.death_reward": value}
    return {"task.lamp_pain": bool(value)}


def knob_condition(learner: str, name: str, value: float) -> str:
    """A condition's name in the study: the learner, and the knob at a value off its default."""
    return learner if value == KNOBS[name][2] else f"{learner}-{name}={value:g}"


def _sensitivity() -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {"random": dict(PAPER["random"])}
    for learner, base in LEARNERS.items():
        for name, (_, values, default) in KNOBS.items():
            for value in values:
                out[knob_condition(learner, name, value)] = (
                    dict(base) if value == default else {**base, **_knob(name, value)}
                )
    return out


SENSITIVITY = _sensitivity()
"""Claim 1 under each knob of the reward and of survival, for both learners, against
random selection (which no reward moves)."""

PRESETS: dict[str, dict[str, dict[str, Any]]] = {
    "calibration": {name: PAPER[name] for name in CALIBRATION},
    "paper": {
        name: {"duration": PAPER_DURATION, "curve_window": PAPER_CURVE_WINDOW, **c}
        for name, c in PAPER.items()
    },
    "learning": {name: {"duration": LEARNING_DURATION, **c} for name, c in LEARNING.items()},
    "claims": {
        name: {"duration": CLAIMS_DURATION, "curve_window": CLAIMS_CURVE_WINDOW, **c}
        for name, c in CLAIMS.items()
    },
    "sensitivity": {
        name: {"duration": SENSITIVITY_DURATION, "record": False, **c}
        for name, c in SENSITIVITY.items()
    },
    "pilot": {
        name: {"duration": PILOT_DURATION, "curve_window": PILOT_CURVE_WINDOW, **c}
        for name, c in PILOT.items()
    },
}
