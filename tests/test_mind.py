"""The mind on torch tensors (the GPU backend's path): fed the observations of a real batch,
it feels, decides, learns and drives as on numpy, to rounding."""

from __future__ import annotations

import numpy as np
import pytest

from emorl.experiments.config import RunConfig, replace
from emorl.experiments.run import assemble
from emorl.world.khepera import load_arena

torch = pytest.importorskip("torch")

STEPS = 1500
"""Control steps of the recorded batch (30 s): decisions, replays, bumps and a meal."""
CONDITIONS = (
    {"seed": 0},
    {"seed": 1, "mind.controller.selection": "random"},
    {"seed": 2, "mind.controller.trigger": "step"},
    {"seed": 3, "mind.controller.selection": "arbiter"},
    {"seed": 4, "mind.controller.control": "actions"},
    {"seed": 5, "mind.learner.discount_seconds": 10.0, "mind.learner.initial_value": 10.0},
    {"seed": 6, "mind.emotions.hormone_gain": 0.0, "mind.controller.reward": "sensation"},
    {"seed": 7, "mind.controller.selection": "fixed", "mind.controller.fixed_behaviour": "seek"},
)
"""One robot of each kind of mind, in one batch."""


def _on_torch(value):
    return torch.as_tensor(np.ascontiguousarray(value)) if isinstance(value, np.ndarray) else value


def test_the_mind_on_torch_feels_decides_learns_and_drives_as_on_numpy():
    import array_api_compat.torch as xp

    configs = [replace(RunConfig(), {"duration": 60.0, **c}) for c in CONDITIONS]
    arena = load_arena()
    substeps = configs[0].task.substeps(arena.model.opt.timestep)
    robots, rules, obs, mind = assemble(arena, configs, substeps)
    trace = []  # the batch's observations and what the numpy mind did with them
    for _ in range(STEPS):
        command, step = mind.act(obs)
        trace.append(({k: np.array(v) for k, v in obs.items()}, command, step))
        robots.step(rules.clip(command))
        obs = rules.after_step(robots)

    on_torch = assemble(arena, configs, substeps)[3].to(xp, "cpu")
    assert isinstance(on_torch.learner.w1, torch.Tensor)
    decisions = 0
    for k, (seen, command, step) in enumerate(trace):
        got_command, got = on_torch.act({key: _on_torch(v) for key, v in seen.items()})
        assert isinstance(got_command, torch.Tensor)
        for name in ("choice", "decision", "dominant"):
            expected, actual = getattr(step, name), getattr(got, name).numpy()
            np.testing.assert_array_equal(actual, expected, err_msg=f"{name} at step {k}")
        for name in ("sensations", "feelings", "hormones", "reward", "q", "td_error"):
            expected, actual = getattr(step, name), getattr(got, name).numpy()
            np.testing.assert_allclose(actual, expected, atol=1e-9, err_msg=f"{name}, step {k}")
        np.testing.assert_allclose(got_command.numpy(), command, rtol=0.0, atol=1e-9)
        decisions += int(step.decision.sum())
    assert decisions > 5 * len(CONDITIONS)  # the trace made the minds decide and learn
    learned = np.isfinite(np.array([s.td_error for _, _, s in trace])).sum(axis=0)
    assert learned[[0, 2, 4, 5, 6]].min() > 0  # every learner learned on it
    for name, value in on_torch.learner.state_dict().items():
        np.testing.assert_allclose(value, mind.learner.state_dict()[name], rtol=0, atol=1e-9)
