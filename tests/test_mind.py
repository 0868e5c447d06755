"""The rules and the mind on torch tensors (the GPU backend's path): beside the same physics
they sense, feel, decide, learn and drive as on numpy, to rounding."""

from __future__ import annotations

import numpy as np
import pytest

from emorl.arrays import to_numpy
from emorl.experiments import records
from emorl.experiments.config import RunConfig, replace
from emorl.experiments.run import assemble, rollout_row
from emorl.experiments.sweep import SweepConfig, folder_name, sweep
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


def on_host(value):
    """A tensor as numpy; any other value as it is."""
    return to_numpy(value) if hasattr(value, "__dlpack__") else value


def test_the_rules_and_the_mind_on_torch_give_what_they_give_on_numpy():
    """The task's rules and the minds on torch tensors (`assemble(xp=...)`), beside the C
    physics: stepped with the numpy batch's commands, every step's observations and every
    mind's feelings, decisions, learning and commands are the numpy batch's, to rounding."""
    import array_api_compat.torch as xp

    configs = [replace(RunConfig(), {"duration": 60.0, **c}) for c in CONDITIONS]
    arena = load_arena()
    substeps = configs[0].task.substeps(arena.model.opt.timestep)
    robots, rules, obs, mind = assemble(arena, configs, substeps)
    world, device_rules, device_obs, device_mind = assemble(
        arena, configs, substeps, xp=xp, device="cpu"
    )
    assert isinstance(device_mind.learner.w1, torch.Tensor)
    assert isinstance(device_rules.food.energy, torch.Tensor)
    decisions = 0
    for k in range(STEPS):
        for key, value in obs.items():
            got = device_obs[key]
            assert isinstance(got, torch.Tensor), key
            np.testing.assert_allclose(got.numpy(), value, atol=1e-9, err_msg=f"{key}, step {k}")
        command, step = mind.act(obs)
        device_command, got = device_mind.act(device_obs)
        for name in ("choice", "decision", "dominant"):
            expected, actual = getattr(step, name), getattr(got, name).numpy()
            np.testing.assert_array_equal(actual, expected, err_msg=f"{name} at step {k}")
        for name in ("sensations", "feelings", "hormones", "reward", "q", "td_error"):
            expected, actual = getattr(step, name), getattr(got, name).numpy()
            np.testing.assert_allclose(actual, expected, atol=1e-9, err_msg=f"{name}, step {k}")
        np.testing.assert_allclose(device_command.numpy(), command, atol=1e-9)
        row = rollout_row(k, rules, robots.rows, obs, command, step)
        device_row = rollout_row(k, device_rules, world.rows, device_obs, device_command, got)
        for key, value in row.items():  # the recorded rows: the same numbers and dtypes
            actual, expected = np.asarray(on_host(device_row[key])), np.asarray(value)
            assert actual.dtype == expected.dtype, (key, actual.dtype, expected.dtype)
            np.testing.assert_allclose(actual, expected, atol=1e-9, err_msg=f"{key}, step {k}")
        decisions += int(step.decision.sum())
        clipped = rules.clip(command)
        robots.step(clipped)
        world.step(device_rules.clip(torch.as_tensor(clipped)))  # the same physics
        obs, device_obs = rules.after_step(robots), device_rules.after_step(world)
    assert decisions > 5 * len(CONDITIONS)  # the minds decided and learned
    for name in ("collisions", "bumps", "eaten"):
        total = getattr(rules.counters, name)
        assert total.sum() > 0, name  # the rules' rarer branches ran: bumps, a meal
        np.testing.assert_allclose(getattr(device_rules.counters, name).numpy(), total)
    for name, value in device_mind.learner.state_dict().items():
        np.testing.assert_allclose(value, mind.learner.state_dict()[name], rtol=0, atol=1e-9)


def test_a_sweep_on_torch_records_its_chosen_seeds_as_numpy_does(tmp_path):
    """A batch on torch that keeps only some of its trials' rollouts (`--record-seeds`)
    takes their rows on the device and writes what numpy writes: over two seconds, the
    recorded trial's rows and every trial's learning curve, to rounding."""
    out = {}
    for arrays in ("numpy", "torch"):
        spec = SweepConfig(
            out=str(tmp_path / arrays),
            grid=("mind.controller.selection=learned",),
            set=("duration=2", "curve_window=0.5", f"arrays={arrays}", "figures=false"),
            seeds=3,
            record_seeds=(1,),
            backend="serial",
            report=False,
            progress=False,
        )
        out[arrays] = sweep(spec) / "trials" / folder_name("selection=learned")
    for seed in range(3):
        folders = {arrays: root / f"seed-{seed}" for arrays, root in out.items()}
        assert (folders["torch"] / "rollout.parquet").exists() == (seed == 1)
        for arrays, folder in folders.items():
            assert records.read_json(folder / "metadata.json")["arrays"].startswith(arrays)
        curves = {
            a: records.read_json(f / "summary.json")["learning_curve"] for a, f in folders.items()
        }
        assert len(curves["torch"]) == len(curves["numpy"]) == 4
        for got, expected in zip(curves["torch"], curves["numpy"], strict=True):
            for key, value in expected.items():
                assert got[key] == pytest.approx(value, rel=1e-9, abs=1e-12), (seed, key)
    rows = {
        arrays: records.load_rollout(root / "seed-1").to_pydict() for arrays, root in out.items()
    }
    assert rows["torch"].keys() == rows["numpy"].keys()
    for column, expected in rows["numpy"].items():
        if isinstance(expected[0], float):
            np.testing.assert_allclose(rows["torch"][column], expected, atol=1e-9, err_msg=column)
        else:
            assert rows["torch"][column] == expected, column
