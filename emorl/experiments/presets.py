"""Named sets of sweep conditions: the paper's experiment set among them.

Each condition is the set of config fields it changes from the defaults (the
default mind is the paper's: emotion reward, feelings as perception,
emotion-triggered transitions between the three behaviours, learned).
"""

from __future__ import annotations

from typing import Any

PAPER_DURATION = 1800.0
"""Simulated seconds per trial of the paper preset. The learner's curve of deaths per
hour flattens after about 15 minutes (docs/experiments.md), so 30 minutes leaves a
settled second half, which is what the report's claims are judged on."""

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

PRESETS: dict[str, dict[str, dict[str, Any]]] = {
    "paper": {name: {"duration": PAPER_DURATION, **c} for name, c in PAPER.items()},
}
