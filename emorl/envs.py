"""The foraging task and the emotion model as standard RL environments.

For learners of one's own (a DQN, a PPO) in the place of the paper's QCON, driven by the
same body, the same feelings and the same triggers. Two levels:

- **actions**: an action is a pair of wheel commands, held for one control step (20 ms);
- **behaviours** (the paper's setting): an action is one of the three behaviours, run
  until the mind's trigger (`run.mind.controller.trigger`: an emotion change, a fixed
  interval, or every step) says to choose again. The step's reward is the mean (or sum)
  of the rewards felt over the behaviour's control steps, exactly what the built-in
  learner is given, and its duration is reported so that a learner can discount by time.

An episode is one life: a death terminates it, and the time limit truncates it. The next
episode goes on in the same world: a dead robot is refilled at a random pose (the task's
own rule), and the mind keeps its memory (hormones, the stillness window), as the paper's
robot does. `continual` keeps the paper's setting, in which a death ends nothing.

Everything is the code `emorl run` uses: `run.assemble` builds the physics (`Robots`),
the rules (`Foraging`) and the mind (`Mind.feel`, `Mind.begin`, `Mind.triggered`,
`Mind.command`); no rule, sensor or emotion is written twice here.

Interfaces: `dm_env` (`ActionEnvironment`, `BehaviourEnvironment`, or `make`), and, with
the `rl` extra, Gymnasium: `gymnasium.make("emorl/Foraging-v0")` (actions) and
`gymnasium.make("emorl/ForagingBehaviours-v0")`, and `VectorForaging`, B robots in one
process with autoreset.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any, Literal

import dm_env
import numpy as np
from dm_env import specs

from emorl.experiments.config import RunConfig
from emorl.experiments.run import assemble
from emorl.mind.behaviours import BEHAVIOURS
from emorl.mind.controller import Felt
from emorl.mind.emotions import EMOTIONS
from emorl.mind.sensations import SENSATIONS
from emorl.world.khepera import load_arena

Level = Literal["actions", "behaviours"]
RewardName = Literal["emotion", "sensation", "energy", "task"]
ObservationName = Literal["feelings", "sensations", "emotions", "readings"]

CLOCK_TOLERANCE = 1e-9
"""Seconds by which an episode's clock, a sum of 20 ms steps, may fall short of the time
limit and still have reached it (float sums of 0.02 are not exact)."""

READINGS = ("ir", "light", "wheel_speeds", "energy", "eating", "odour", "bump",
            "contact_force", "lamps_lit", "odometry")  # fmt: skip
"""The raw readings in a 'readings' observation, in order (what the robot senses)."""


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """An environment of the foraging task: its level, reward, observations and episodes,
    around the same `RunConfig` as `emorl run` (its seed, task and mind)."""

    level: Level = "behaviours"
    """'behaviours': choose one of the three behaviours, run until the trigger fires (the
    paper's setting); 'actions': wheel commands every control step."""
    reward: RewardName = "emotion"
    """'emotion': the signed intensity of the dominant emotion (the paper's reward);
    'sensation': the mind's monolithic sensation reward; 'energy': energy gained this
    step (eaten minus spent; a death costs what was left); 'task': energy eaten (the bare
    dm_control task's reward)."""
    observations: tuple[ObservationName, ...] = ("feelings",)
    """What the learner sees, concatenated in this order: 'feelings' (8, through the
    hormones), 'sensations' (8), 'emotions' (4 intensities) and 'readings' (the raw IR,
    light, wheels, energy, eating, odour, bump, contact force, lamps and odometry)."""
    time_limit: float = 600.0
    """Simulated seconds after which an episode is truncated; 0: no limit."""
    continual: bool = False
    """The paper's setting: a death refills the robot and ends nothing."""
    behaviour_reward: Literal["mean", "sum"] = "mean"
    """Behaviour level: the step's reward is the mean of the rewards felt over the
    behaviour's control steps (as the built-in learner is given), or their sum."""
    run: RunConfig = RunConfig()
    """The seed, the task (body and world) and the mind (sensations, emotions, behaviours,
    trigger), exactly as `emorl run` takes them."""

    def __post_init__(self):
        if not (math.isfinite(self.time_limit) and self.time_limit >= 0.0):
            raise ValueError(f"time_limit = {self.time_limit}: give seconds >= 0 (0: no limit)")
        if not self.observations or len(set(self.observations)) != len(self.observations):
            raise ValueError(
                f"observations = {self.observations}: name each of feelings, sensations,"
                " emotions, readings at most once, and at least one"
            )


class Foragers:
    """B robots of one environment config, one seed each, on the batched core: the
    physics, the rules and the minds of `emorl run`, stepped one control step at a time
    with commands from outside."""

    def __init__(self, config: EnvConfig, seeds: Sequence[int]):
        self.config = config
        runs = [dataclasses.replace(config.run, seed=int(s)) for s in seeds]
        arena = load_arena(config.run.task.model or None)
        substeps = config.run.task.substeps(arena.model.opt.timestep)
        self.robots, self.rules, self.obs, self.mind = assemble(arena, runs, substeps)
        self.n, self.dt = len(runs), self.rules.dt
        self.felt = self.mind.feel(self.obs)
        self.low, self.high = arena.control_range
        self.n_lamps = arena.n_lamps

    def observe(self) -> np.ndarray:
        """(B, n) what each robot's learner sees now, in `config.observations` order."""
        parts = {
            "feelings": lambda: self.felt.state.feelings,
            "sensations": lambda: self.felt.sensations,
            "emotions": lambda: self.felt.state.intensities,
            "readings": lambda: np.concatenate(
                [np.reshape(self.obs[key], (self.n, -1)) for key in READINGS], axis=1
            ),
        }
        return np.concatenate([parts[name]() for name in self.config.observations], axis=1)

    def observation_names(self) -> list[str]:
        """The name of every element of an observation, in order."""
        widths = {key: np.reshape(self.obs[key], (self.n, -1)).shape[1] for key in READINGS}
        groups = {
            "feelings": [f"feeling_{s}" for s in SENSATIONS],
            "sensations": [f"sensation_{s}" for s in SENSATIONS],
            "emotions": [f"emotion_{e}" for e in EMOTIONS],
            "readings": [
                key if widths[key] == 1 else f"{key}_{i}"
                for key in READINGS
                for i in range(widths[key])
            ],
        }
        return [name for group in self.config.observations for name in groups[group]]

    def reward(self, felt: Felt, energy_before: np.ndarray, died: np.ndarray) -> np.ndarray:
        """(B,) this control step's reward, by `config.reward`."""
        kind = self.config.reward
        if kind == "emotion":
            return felt.state.reward
        if kind == "sensation":
            return self.mind.sensation_reward(felt.sensations)
        if kind == "energy":
            return np.where(died, -energy_before, self.rules.energy - energy_before)
        return self.obs["eating"] * self.dt

    def step(self, commands: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One control step of every robot under `commands` (B, 2): the physics and the
        rules advance and the minds feel. Returns each robot's reward and whether it died."""
        energy, deaths = self.rules.energy.copy(), self.rules.counters.deaths.copy()
        self.robots.step(self.rules.clip(commands))
        self.obs = self.rules.after_step(self.robots)
        self.felt = self.mind.feel(self.obs)
        died = self.rules.counters.deaths > deaths
        return self.reward(self.felt, energy, died), died

    def new_life(self, robot: int) -> None:
        """A fresh life by hand (a reset mid-episode): refilled at a random pose, as a
        death does; the mind keeps its memory."""
        self.rules.energy[robot] = 1.0
        self.rules.spawn(self.robots, robot)

    def close(self) -> None:
        self.robots.close()


class _Episodes:
    """Episode bookkeeping of one robot: its clock, and why its last step ended."""

    def __init__(self, config: EnvConfig):
        self.config = config
        self.elapsed = 0.0
        self.over = True

    def out_of_time(self) -> bool:
        """Whether the clock has reached the time limit (never, without one)."""
        limit = self.config.time_limit
        return limit > 0.0 and self.elapsed >= limit - CLOCK_TOLERANCE

    def end(self, died: bool) -> tuple[bool, bool]:
        """(terminated, truncated) after a step that brought the clock to `elapsed`."""
        terminated = died and not self.config.continual
        truncated = not terminated and self.out_of_time()
        self.over = terminated or truncated
        return terminated, truncated


class _Environment(dm_env.Environment):
    """One robot as a dm_env environment (both levels share this)."""

    def __init__(self, config: EnvConfig = EnvConfig(), seed: int | None = None):
        self.config = config
        self.seed = config.run.seed if seed is None else seed
        self.core: Foragers | None = None
        self.episode = _Episodes(config)
        self.duration = 0.0
        """Simulated seconds the last step took."""

    def reset(self, seed: int | None = None) -> dm_env.TimeStep:
        """A new episode. The first (or one with a new `seed`) builds the world from the
        seed; later ones go on in the same world: after a death the robot was already
        refilled, after a time limit it goes on where it is, and mid-episode it is refilled
        at a random pose."""
        if self.core is None or seed is not None:
            if self.core is not None:
                self.core.close()
            self.seed = self.seed if seed is None else seed
            self.core = Foragers(self.config, [self.seed])
        elif not self.episode.over:
            self.core.new_life(0)
        self.episode = _Episodes(self.config)
        self.episode.over = False
        self.duration = 0.0
        return dm_env.restart(self._observation())

    def _observation(self) -> Any:
        return self.core.observe()[0]

    def _finish(self, reward: float, died: bool) -> dm_env.TimeStep:
        terminated, truncated = self.episode.end(died)
        obs = self._observation()
        if terminated:
            return dm_env.termination(reward, obs)
        if truncated:
            return dm_env.truncation(reward, obs)
        return dm_env.transition(reward, obs)

    def observation_spec(self) -> specs.Array:
        names = self._names()
        return specs.Array((len(names),), np.float64, name=",".join(names))

    def _names(self) -> list[str]:
        if self.core is None:
            self.core = Foragers(self.config, [self.seed])
        return self.core.observation_names()

    @property
    def observation_names(self) -> list[str]:
        """The name of every element of an observation, in order (the spec's name joins
        them with commas)."""
        return self._names()

    def close(self) -> None:
        if self.core is not None:
            self.core.close()


class ActionEnvironment(_Environment):
    """Wheel commands every control step."""

    def action_spec(self) -> specs.BoundedArray:
        core = self.core or Foragers(self.config, [self.seed])
        self.core = core
        return specs.BoundedArray((2,), np.float64, core.low, core.high, name="wheel_commands")

    def step(self, action: Any) -> dm_env.TimeStep:
        if self.episode.over:
            return self.reset()
        reward, died = self.core.step(np.reshape(np.asarray(action, np.float64), (1, 2)))
        self.duration = self.core.dt
        self.episode.elapsed += self.core.dt
        return self._finish(float(reward[0]), bool(died[0]))


class BehaviourEnvironment(_Environment):
    """One of the behaviours, run until the mind's trigger fires (the paper's setting)."""

    def action_spec(self) -> specs.DiscreteArray:
        return specs.DiscreteArray(len(BEHAVIOURS), name="behaviour")

    def step(self, action: Any) -> dm_env.TimeStep:
        if self.episode.over:
            return self.reset()
        choice = int(action)
        if not 0 <= choice < len(BEHAVIOURS):
            raise ValueError(f"action {action!r}: choose a behaviour 0 .. {len(BEHAVIOURS) - 1}")
        core, mind = self.core, self.core.mind
        chosen = np.array([choice])
        felt_reward = self.config.reward in ("emotion", "sensation")
        mind.begin(np.ones(1, bool), chosen, core.felt)  # as the built-in learner starts one
        rewards = [self._felt_reward(core.felt)] if felt_reward else []
        steps = 0
        while True:
            reward, dead = core.step(mind.command(chosen, core.obs))
            steps += 1
            self.episode.elapsed += core.dt
            if not felt_reward:  # energy rewards come from the step that moved the robot
                rewards.append(float(reward[0]))
            died = bool(dead[0])
            felt = core.felt
            if died or self.episode.out_of_time():
                break
            if mind.triggered(felt.state.dominant, felt.state.dominant_intensity)[0]:
                break  # this step's feeling belongs to the next behaviour, as in the mind
            mind.begin(np.zeros(1, bool), chosen, felt)  # this step counts toward it
            if felt_reward:
                rewards.append(self._felt_reward(felt))
        self.duration = steps * core.dt
        total = float(np.sum(rewards))
        value = total if self.config.behaviour_reward == "sum" else total / len(rewards)
        return self._finish(value, died)

    def _felt_reward(self, felt: Felt) -> float:
        """The feeling reward of a control step (emotion or sensation), as the mind sums it."""
        if self.config.reward == "emotion":
            return float(felt.state.reward[0])
        return float(self.core.mind.sensation_reward(felt.sensations)[0])


def make(config: EnvConfig = EnvConfig()) -> _Environment:
    """The dm_env environment of a config's level."""
    kind = ActionEnvironment if config.level == "actions" else BehaviourEnvironment
    return kind(config)


# --------------------------------------------------------------------------- Gymnasium

try:
    import gymnasium
    from gymnasium import spaces
    from gymnasium.vector import AutoresetMode, VectorEnv
    from gymnasium.vector.utils import batch_space
except ImportError:  # the `rl` extra is not installed: the dm_env interface still works
    gymnasium = None


def _config(config: EnvConfig | None, fields: dict[str, Any]) -> EnvConfig:
    """A config from `config` (default: EnvConfig()) with `fields` replaced (the registered
    id's level, or keyword arguments to `gymnasium.make`)."""
    return dataclasses.replace(config or EnvConfig(), **fields)


UNIT_GROUPS = ("feeling_", "sensation_", "emotion_")
"""Observation elements that lie in [0, 1]; the raw readings are unbounded."""


def _spaces(env: _Environment) -> tuple[Any, Any]:
    names = env.observation_names
    unit = np.array([name.startswith(UNIT_GROUPS) for name in names])
    low, high = np.where(unit, 0.0, -np.inf), np.where(unit, 1.0, np.inf)
    observation = spaces.Box(low, high, (len(names),), np.float64)
    if isinstance(env, ActionEnvironment):
        spec = env.action_spec()
        return observation, spaces.Box(spec.minimum, spec.maximum, (2,), np.float64)
    return observation, spaces.Discrete(len(BEHAVIOURS))


def _needs_gymnasium(*_: Any, **__: Any) -> None:
    raise ImportError("the Gymnasium interface needs gymnasium: pip install 'emorl[rl]'")


if gymnasium is None:
    GymForaging = VectorForaging = _needs_gymnasium
else:

    class GymForaging(gymnasium.Env):
        """One robot as a Gymnasium environment (`emorl/Foraging-v0`, `-Behaviours-v0`).

        Observations are a flat float64 vector (`observation_names` names each element);
        `info["duration"]` is the simulated seconds the step took.
        """

        metadata = {"render_modes": []}

        def __init__(self, config: EnvConfig | None = None, **fields: Any):
            self.config = _config(config, fields)
            self.env = make(self.config)
            self.observation_space, self.action_space = _spaces(self.env)
            self.observation_names = self.env.observation_names

        def reset(self, *, seed: int | None = None, options: dict | None = None):
            super().reset(seed=seed)
            step = self.env.reset(seed=seed)
            return step.observation.copy(), {"duration": 0.0}

        def step(self, action: Any):
            step = self.env.step(action)
            terminated = step.last() and step.discount == 0.0
            truncated = step.last() and not terminated
            info = {"duration": self.env.duration}
            return step.observation.copy(), float(step.reward), terminated, truncated, info

        def close(self) -> None:
            self.env.close()

    class VectorForaging(VectorEnv):
        """B robots in one process, one seed each (`seed + i`), with autoreset in the same
        step: an episode's last step returns the next episode's first observation (the
        world goes on; `info["final_obs"]` holds the last one) and `info["duration"]`.

        Actions: the B robots step together on the batched core, every control step.
        Behaviours: robots finish their behaviours at different control steps, so the
        environment waits per robot: each robot runs its behaviour to its own trigger, one
        robot after the other, and the vector step returns when all have. The batched core
        would need to step a masked subset of its robots to batch this level; see
        docs/environments.md.
        """

        metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.SAME_STEP}

        def __init__(self, num_envs: int = 4, config: EnvConfig | None = None, **fields: Any):
            self.config = _config(config, fields)
            self.num_envs = int(num_envs)
            if self.num_envs < 1:
                raise ValueError(f"num_envs = {num_envs}: need at least 1 robot")
            self._build(self.config.run.seed)
            single = make(self.config)
            self.single_observation_space, self.single_action_space = _spaces(single)
            single.close()
            self.observation_space = batch_space(self.single_observation_space, self.num_envs)
            self.action_space = batch_space(self.single_action_space, self.num_envs)

        def _build(self, seed: int) -> None:
            self.seeds = [seed + i for i in range(self.num_envs)]
            if self.config.level == "actions":
                self.core = Foragers(self.config, self.seeds)
                self.episodes = [_Episodes(self.config) for _ in self.seeds]
            else:
                self.envs = [BehaviourEnvironment(self.config, s) for s in self.seeds]

        def reset(self, *, seed: int | None = None, options: dict | None = None):
            self.close()
            self._build(self.config.run.seed if seed is None else seed)
            if self.config.level == "actions":
                for episode in self.episodes:
                    episode.over = False
                obs = self.core.observe()
            else:
                obs = np.stack([env.reset().observation for env in self.envs])
            return obs, {"duration": np.zeros(self.num_envs)}

        def step(self, actions: Any):
            b = self.num_envs
            terminated, truncated = np.zeros(b, bool), np.zeros(b, bool)
            if self.config.level == "actions":
                rewards, died = self.core.step(np.reshape(np.asarray(actions, np.float64), (b, 2)))
                obs = self.core.observe()
                duration = np.full(b, self.core.dt)
                for i, episode in enumerate(self.episodes):
                    episode.elapsed += self.core.dt
                    terminated[i], truncated[i] = episode.end(bool(died[i]))
                    if episode.over:  # the next episode goes on in the same world
                        self.episodes[i] = _Episodes(self.config)
                        self.episodes[i].over = False
            else:
                steps = [env.step(int(a)) for env, a in zip(self.envs, actions, strict=True)]
                rewards = np.array([s.reward for s in steps], np.float64)
                obs = np.stack([s.observation for s in steps])
                duration = np.array([env.duration for env in self.envs])
                for i, (env, s) in enumerate(zip(self.envs, steps, strict=True)):
                    if s.last():
                        terminated[i], truncated[i] = s.discount == 0.0, s.discount != 0.0
                        env.reset()  # the next episode goes on in the same world
            info: dict[str, Any] = {"duration": duration}
            ended = terminated | truncated
            if ended.any():
                info["final_obs"] = np.where(ended[:, None], obs, np.nan)
                info["_final_obs"] = ended
            return obs, np.asarray(rewards, np.float64), terminated, truncated, info

        def close_extras(self, **kwargs: Any) -> None:
            self.close()

        def close(self, **kwargs: Any) -> None:
            if getattr(self, "core", None) is not None and self.config.level == "actions":
                self.core.close()
            for env in getattr(self, "envs", []):
                env.close()

    ENVIRONMENTS = {
        "emorl/Foraging-v0": "actions",
        "emorl/ForagingBehaviours-v0": "behaviours",
    }
    """Gymnasium ids, by level: registered when this module is imported (`import
    emorl.envs`, or `gymnasium.make("emorl.envs:emorl/Foraging-v0")`)."""

    for _name, _level in ENVIRONMENTS.items():
        if _name not in gymnasium.registry:
            gymnasium.register(
                _name,
                entry_point="emorl.envs:GymForaging",
                vector_entry_point="emorl.envs:VectorForaging",
                kwargs={"level": _level},
            )
