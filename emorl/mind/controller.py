"""The adaptive controller: body readings -> sensations -> emotions -> behaviour -> wheels.

One `Mind.act(obs)` per control step, seeing only what the robot senses. The
experimental factors of the paper (SPEC 5.5) are fields of `ControllerConfig`:
where the reward comes from, what the learner perceives, what triggers a new
decision, and whether it chooses among behaviours or among primitive actions.
Baselines (random, a fixed behaviour, a hand-written arbiter) share the loop.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Literal

import numpy as np

from emorl.mind.behaviours import BEHAVIOURS, BehaviourConfig, Behaviours
from emorl.mind.emotions import NEUTRAL, EmotionConfig, EmotionModel
from emorl.mind.learner import LearnerConfig, QLearner
from emorl.mind.sensations import SENSATIONS, BodyRanges, SensationConfig, Sensations

HUNGER, PAIN, RESTLESSNESS, EATING, SMELL = (
    SENSATIONS.index(name) for name in ("hunger", "pain", "restlessness", "eating", "smell")
)

Reward = Literal["emotion", "sensation"]
Perception = Literal["feelings", "sensations"]
Trigger = Literal["emotion", "interval", "step"]
Control = Literal["behaviours", "actions"]
Selection = Literal["learned", "random", "fixed", "arbiter"]


@dataclasses.dataclass(frozen=True)
class ControllerConfig:
    """The experimental factors and the decision rules (SPEC 5.5)."""

    reward: Reward = "emotion"
    """'emotion': signed intensity of the dominant emotion (the paper's rule);
    'sensation': a monolithic reward from the sensations (weights below)."""
    perception: Perception = "feelings"
    """Learner inputs: 'feelings' (distorted by hormones) or raw 'sensations'."""
    trigger: Trigger = "emotion"
    """When to re-evaluate: 'emotion' (dominant emotion changed or its intensity moved),
    'interval' (every `interval` seconds) or 'step' (every control step)."""
    control: Control = "behaviours"
    """'behaviours': choose among the three behaviours; 'actions': choose a primitive
    motor action every step (the earlier paper's action-level regime)."""
    selection: Selection = "learned"
    """'learned' (Q-learning + Boltzmann), or a baseline: 'random' (uniform at each
    trigger), 'fixed' (`fixed_behaviour` always) or 'arbiter' (hand-written rules)."""
    fixed_behaviour: Literal["avoid", "seek", "wall"] = "wall"
    """The behaviour the 'fixed' baseline runs."""
    intensity_change: float = 0.15
    """Emotion trigger: re-evaluate when the dominant emotion's intensity has moved this
    much since the behaviour started (SPEC: about 0.15)."""
    min_duration: float = 0.5
    """Emotion trigger: a behaviour runs at least this long (s), so noise cannot flicker."""
    max_duration: float = 10.0
    """Emotion and step triggers: a behaviour is re-evaluated after this long (s) anyway."""
    interval: float = 2.0
    """Interval trigger: seconds between decisions (about the emotion trigger's mean)."""
    actions: tuple[tuple[float, float], ...] = ((1.0, 1.0), (-0.5, 0.5), (0.5, -0.5))
    """Primitive actions of the action-level controller, (left, right) as fractions of
    full speed: forward, turn left, turn right."""
    reward_eating: float = 1.0
    """Sensation reward: weight of eating (the only positive term)."""
    reward_pain: float = 1.0
    """Sensation reward: weight of pain."""
    reward_restlessness: float = 0.5
    """Sensation reward: weight of restlessness."""
    reward_hunger: float = 0.5
    """Sensation reward: weight of hunger beyond `hunger_free`."""
    hunger_free: float = 0.5
    """Sensation reward: hunger below this costs nothing."""
    arbiter_hunger: float = 0.3
    """Arbiter: seek light only when hunger is above this."""
    arbiter_near: float = 0.25
    """Arbiter: avoid when the proximity sensation is above this (about 40 mm)."""

    def __post_init__(self):
        choices = {
            "reward": Reward,
            "perception": Perception,
            "trigger": Trigger,
            "control": Control,
            "selection": Selection,
            "fixed_behaviour": Literal["avoid", "seek", "wall"],
        }
        for name, kind in choices.items():
            allowed = kind.__args__
            if getattr(self, name) not in allowed:
                raise ValueError(
                    f"controller.{name} = {getattr(self, name)!r}: choose one of {allowed}"
                )
        for name in ("intensity_change", "min_duration", "max_duration", "interval"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"controller.{name} = {value!r}: must be a finite number > 0")
        if not self.actions:
            raise ValueError("controller.actions is empty: give at least one (left, right) pair")


@dataclasses.dataclass(frozen=True)
class MindConfig:
    """Everything the robot's mind is made of, nested by concern."""

    sensations: SensationConfig = SensationConfig()
    emotions: EmotionConfig = EmotionConfig()
    behaviours: BehaviourConfig = BehaviourConfig()
    learner: LearnerConfig = LearnerConfig()
    controller: ControllerConfig = ControllerConfig()


@dataclasses.dataclass
class MindStep:
    """What the mind did on one control step (the rollout records it)."""

    sensations: np.ndarray
    feelings: np.ndarray
    hormones: np.ndarray
    intensities: np.ndarray
    dominant: int
    reward: float
    """This step's reward signal (emotion or sensation)."""
    choice: int
    """Behaviour (or primitive action) in force."""
    decision: bool
    """A new choice was made this step (the previous one was evaluated)."""
    q: np.ndarray
    """Q values at the latest decision (NaN for baselines)."""
    td_error: float
    """TD error of the latest learning update (NaN when none this step)."""


class Mind:
    """The controller of the paper, plugged into the task's observations."""

    def __init__(
        self,
        cfg: MindConfig,
        ranges: BodyRanges,
        sensor_angles: np.ndarray,
        dt: float,
        seed: int,
    ):
        self.cfg = cfg
        c = cfg.controller
        self.dt = dt
        self.sensations = Sensations(cfg.sensations, ranges, dt)
        self.emotions = EmotionModel(cfg.emotions, dt)
        self.behaviours = Behaviours(
            cfg.behaviours,
            sensor_angles,
            ranges.full_speed,
            ranges.ir_max,
            ranges.light_dark,
            ranges.light_bright,
        )
        self.actions = np.array(c.actions, dtype=np.float64) * ranges.full_speed
        self.choices = BEHAVIOURS if c.control == "behaviours" else tuple(
            f"action{i}" for i in range(len(c.actions))
        )  # fmt: skip
        self.trigger = "step" if c.control == "actions" else c.trigger
        self.rng = np.random.default_rng(seed)
        self.learner = None
        if c.selection == "learned":
            self.learner = QLearner(len(SENSATIONS), len(self.choices), cfg.learner, seed)
        self.min_steps = max(1, round(c.min_duration / dt))
        self.max_steps = max(1, round(c.max_duration / dt))
        self.interval_steps = max(1, round(c.interval / dt))
        self.reset()

    def reset(self) -> None:
        self.sensations.reset()
        self.emotions.reset()
        self.choice = -1
        self.start_state = np.zeros(len(SENSATIONS))
        self.start_dominant = NEUTRAL
        self.start_intensity = 0.0
        self.steps_in_choice = 0
        self.reward_sum = 0.0
        self.q = np.full(len(self.choices), np.nan)

    def sensation_reward(self, s: np.ndarray) -> float:
        """A monolithic reward from the raw sensations, clipped to [-1, 1]."""
        c = self.cfg.controller
        value = (
            c.reward_eating * s[EATING]
            - c.reward_pain * s[PAIN]
            - c.reward_restlessness * s[RESTLESSNESS]
            - c.reward_hunger * max(0.0, s[HUNGER] - c.hunger_free)
        )
        return float(np.clip(value, -1.0, 1.0))

    def _triggered(self, dominant: int, intensity: float) -> bool:
        if self.choice < 0:
            return True
        n = self.steps_in_choice
        if self.trigger == "step":
            return True
        if self.trigger == "interval":
            return n >= self.interval_steps
        if n < self.min_steps:
            return False
        if n >= self.max_steps or dominant != self.start_dominant:
            return True
        return abs(intensity - self.start_intensity) > self.cfg.controller.intensity_change

    def _arbiter(self, s: np.ndarray, obs: Mapping[str, np.ndarray]) -> int:
        """Hand-written coordination: the reference a learner should approach.

        Seek a lit lamp when hungry; once a bump has released food (odour), avoid,
        which turns the robot away from the lamp, then drive on (wall following sees
        no wall and goes straight) so the lamp ends up behind, where the robot eats;
        avoid other near obstacles; otherwise follow walls to find the next lamp.
        """
        c = self.cfg.controller
        if s[SMELL] > 0.0:
            near = self.behaviours.obstacle_seen(obs["ir"])
            return BEHAVIOURS.index("avoid" if near else "wall")
        if s[HUNGER] > c.arbiter_hunger and self.behaviours.light_seen(obs["light"]):
            return BEHAVIOURS.index("seek")
        if obs["ir"].max() / self.behaviours.ir_max > c.arbiter_near:
            return BEHAVIOURS.index("avoid")
        return BEHAVIOURS.index("wall")

    def act(self, obs: Mapping[str, np.ndarray]) -> tuple[np.ndarray, MindStep]:
        """One control step: feel, maybe decide (and learn), then act."""
        c = self.cfg.controller
        sensations = self.sensations.update(obs)
        state = self.emotions.step(sensations)
        reward = state.reward if c.reward == "emotion" else self.sensation_reward(sensations)
        perceived = state.feelings if c.perception == "feelings" else sensations
        dominant = state.dominant
        intensity = float(state.intensities[dominant]) if dominant != NEUTRAL else 0.0

        decision, td_error = False, float("nan")
        if c.selection == "arbiter":
            choice = self._arbiter(sensations, obs)
            decision = choice != self.choice
        elif self._triggered(dominant, intensity):
            decision = True
            if self.learner is not None:
                if self.choice >= 0:
                    mean_reward = self.reward_sum / max(1, self.steps_in_choice)
                    td_error = self.learner.learn(
                        self.start_state,
                        self.choice,
                        mean_reward,
                        perceived,
                        self.rng,
                        self.steps_in_choice * self.dt,
                    )
                self.q = self.learner.values(perceived)
                choice = self.learner.select(self.q, self.rng)
            elif c.selection == "random":
                choice = int(self.rng.integers(len(self.choices)))
            else:
                choice = BEHAVIOURS.index(c.fixed_behaviour)
        else:
            choice = self.choice

        if decision:
            if choice != self.choice:
                self.sensations.reset_restlessness()
            self.choice = choice
            self.start_state = perceived.copy()
            self.start_dominant, self.start_intensity = dominant, intensity
            self.steps_in_choice, self.reward_sum = 0, 0.0
        self.steps_in_choice += 1
        self.reward_sum += reward

        if c.control == "behaviours":
            command = self.behaviours.act(choice, obs)
        else:
            command = self.actions[choice]
        step = MindStep(
            sensations=sensations,
            feelings=state.feelings,
            hormones=state.hormones,
            intensities=state.intensities,
            dominant=dominant,
            reward=reward,
            choice=choice,
            decision=decision,
            q=self.q,
            td_error=td_error,
        )
        return command, step
