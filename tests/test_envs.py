"""The RL environments: dm_env and Gymnasium conformance, the vector environment against
the single one, and the behaviour level against the built-in mind's own run."""

import dataclasses
import unittest

import dm_env
import numpy as np
import pytest
from dm_env import test_utils

from emorl.envs import BehaviourEnvironment, EnvConfig, Foragers, make
from emorl.experiments.config import RunConfig, replace
from emorl.mind.behaviours import BEHAVIOURS

gymnasium = pytest.importorskip("gymnasium", reason="the Gymnasium interface is the rl extra")

STARVING = replace(RunConfig(), {"task.drain_idle": 0.5, "task.drain_speed": 0.5})
"""A robot that dies within a second or two, so an episode ends soon."""


def _steps_to_death(env, action, limit=500):
    for n in range(limit):
        step = env.step(action)
        if step.last():
            return n + 1, step
    raise AssertionError("no death")


@pytest.mark.parametrize("level", ["actions", "behaviours"])
def test_dm_env_steps_through_reset_mid_episode_and_death(level):
    env = make(EnvConfig(level=level, run=STARVING, time_limit=0.0))
    action = np.array([3.0, 3.0]) if level == "actions" else 2
    first = env.reset()
    assert first.step_type == dm_env.StepType.FIRST and first.reward is None
    env.observation_spec().validate(first.observation)
    env.action_spec().validate(np.asarray(action, env.action_spec().dtype))
    mid = env.step(action)
    assert mid.step_type == dm_env.StepType.MID and mid.discount == 1.0
    assert np.isfinite(mid.reward) and env.duration > 0
    env.observation_spec().validate(mid.observation)
    n, last = _steps_to_death(env, action)
    assert last.step_type == dm_env.StepType.LAST and last.discount == 0.0
    again = env.step(action)  # stepping after the end starts the next episode
    assert again.step_type == dm_env.StepType.FIRST
    assert env.core.rules.energy[0] == pytest.approx(1.0, abs=0.05), "refilled for a new life"
    env.close()


def test_the_time_limit_truncates_and_continual_deaths_end_nothing():
    env = make(EnvConfig(level="actions", time_limit=0.1))
    env.reset()
    steps = [env.step([1.0, 1.0]) for _ in range(5)]
    assert [s.last() for s in steps] == [False, False, False, False, True]
    assert steps[-1].discount == 1.0, "a truncation is not a termination"
    continual = make(EnvConfig(level="actions", run=STARVING, time_limit=0.0, continual=True))
    continual.reset()
    assert not any(continual.step([3.0, 3.0]).last() for _ in range(300))
    assert continual.core.rules.counters.deaths[0] >= 1


@pytest.mark.parametrize("name", ["emorl/Foraging-v0", "emorl/ForagingBehaviours-v0"])
def test_gymnasium_check_env_passes_for_each_registered_id(name):
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make(name, time_limit=5.0)
    check_env(env.unwrapped, skip_render_check=True)
    assert len(env.unwrapped.observation_names) == env.observation_space.shape[0]
    env.close()


@pytest.mark.parametrize("level", ["actions", "behaviours"])
def test_the_vector_env_gives_each_robot_the_single_env_trajectory(level):
    config = EnvConfig(level=level, run=dataclasses.replace(STARVING, seed=3), time_limit=2.0,
                       observations=("feelings", "readings"), reward="energy")  # fmt: skip
    vector = gymnasium.make_vec("emorl/Foraging-v0" if level == "actions"
                                else "emorl/ForagingBehaviours-v0", num_envs=2,
                                vectorization_mode="vector_entry_point", config=config)  # fmt: skip
    singles = [gymnasium.make("emorl/ForagingBehaviours-v0", config=config) for _ in range(2)]
    if level == "actions":
        singles = [gymnasium.make("emorl/Foraging-v0", config=config) for _ in range(2)]
    obs, _ = vector.reset(seed=3)
    alone = [env.reset(seed=3 + i)[0] for i, env in enumerate(singles)]
    np.testing.assert_array_equal(obs, np.stack(alone))
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(120):
        actions = rng.uniform(-10, 10, (2, 2)) if level == "actions" else rng.integers(0, 3, 2)
        obs, rewards, terminated, truncated, _ = vector.step(actions)
        for i, env in enumerate(singles):
            o, r, te, tr, _ = env.step(actions[i])
            assert (te, tr) == (terminated[i], truncated[i])
            if te or tr:
                o, _ = env.reset()  # the vector env resets in the same step
                ends += 1
            np.testing.assert_array_equal(o, obs[i])
            assert r == rewards[i]
    assert ends >= 2, "the trajectories never crossed an episode's end"
    vector.close()


def test_the_behaviour_level_replays_the_built_in_mind_bit_for_bit(tmp_path):
    """Driven by the choices a built-in run made (random selection), the behaviour-level
    environment passes through the same states, and hands the learner the same mean
    reward the built-in learner is given (the rollout's reward column)."""
    import pyarrow.parquet as pq

    from emorl.experiments.run import run

    changes = {"quick": True, "quick_duration": 20.0, "progress": False, "figures": False,
               "out": str(tmp_path / "run"), "mind.controller.selection": "random"}  # fmt: skip
    config = replace(RunConfig(), changes)
    table = pq.read_table(run(config) / "rollout.parquet").to_pydict()
    decisions = np.flatnonzero(table["decision"])
    env = BehaviourEnvironment(EnvConfig(run=config, time_limit=0.0))
    env.reset()
    for start, end in zip(decisions[:-1], decisions[1:], strict=True):
        step = env.step(BEHAVIOURS.index(table["behaviour"][start]))
        assert env.duration == pytest.approx((end - start) * config.task.control_timestep)
        expected = np.mean(table["reward"][start:end])
        assert step.reward == pytest.approx(expected, rel=1e-12, abs=1e-15)
        assert env.core.obs["energy"][0] == table["energy"][end]
        position = env.core.rules.layout.position(env.core.robots.rows)[0, :2]
        assert tuple(position) == (table["x"][end], table["y"][end])
    assert len(decisions) > 5


def test_foragers_name_every_observation_element():
    core = Foragers(EnvConfig(observations=("feelings", "sensations", "emotions", "readings")),
                    [0])  # fmt: skip
    names = core.observation_names()
    assert len(names) == core.observe().shape[1] == len(set(names))
    assert names[:2] == ["feeling_hunger", "feeling_pain"] and "ir_7" in names
    core.close()


def test_bad_env_configs_are_one_line():
    with pytest.raises(ValueError, match="time_limit = -1"):
        EnvConfig(time_limit=-1.0)
    with pytest.raises(ValueError, match="at most once"):
        EnvConfig(observations=("feelings", "feelings"))
    env = BehaviourEnvironment(EnvConfig())
    env.reset()
    with pytest.raises(ValueError, match="choose a behaviour 0 .. 2"):
        env.step(7)


class _DmEnvConformance(test_utils.EnvironmentTestMixin):
    """dm_env's own conformance tests, over an action sequence that crosses a death."""

    level = "actions"
    action = np.array([3.0, 3.0])

    def make_object_under_test(self):
        return make(EnvConfig(level=self.level, run=STARVING, time_limit=0.0))

    def make_action_sequence(self):
        for _ in range(200 if self.level == "actions" else 8):
            yield self.action


class TestActionLevelConformsToDmEnv(_DmEnvConformance, unittest.TestCase):
    pass


class TestBehaviourLevelConformsToDmEnv(_DmEnvConformance, unittest.TestCase):
    level = "behaviours"
    action = 2
