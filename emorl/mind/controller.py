"""The adaptive controller: body readings -> sensations -> emotions -> behaviour -> wheels.

One `Mind.act(obs)` per control step, for B robots at once, each seeing only what it senses.
The experimental factors of the paper (SPEC 5.5) are fields of `ControllerConfig`: where the
reward comes from, what the learner perceives, what triggers a new decision, and whether it
chooses among behaviours or among primitive actions. Baselines (random, a fixed behaviour, a
hand-written arbiter) share the loop. Every robot follows its own config, so one batch can
hold several conditions; each factor becomes a per-robot mask or number here.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any, Literal

import numpy as np

from emorl.arrays import NUMPY, Array, Random, move, per_robot, seed_streams, shared
from emorl.mind.behaviours import (
    AVOID,
    BEHAVIOURS,
    SEEK,
    WALL,
    BehaviourConfig,
    BehaviourName,
    Behaviours,
)
from emorl.mind.emotions import NEUTRAL, EmotionConfig, EmotionModel, EmotionState
from emorl.mind.learner import LearnerConfig, QLearner, learner_random
from emorl.mind.sensations import SENSATIONS, BodyRanges, SensationConfig, Sensations

HUNGER, PAIN, RESTLESSNESS, EATING, SMELL = (
    SENSATIONS.index(name) for name in ("hunger", "pain", "restlessness", "eating", "smell")
)

Reward = Literal["emotion", "sensation"]
Perception = Literal["feelings", "sensations"]
Trigger = Literal["emotion", "interval", "step"]
Control = Literal["behaviours", "actions"]
Selection = Literal["learned", "random", "fixed", "arbiter"]
TRIGGERS: tuple[str, ...] = Trigger.__args__
SELECTIONS: tuple[str, ...] = Selection.__args__
EMOTION, INTERVAL, STEP = (TRIGGERS.index(name) for name in TRIGGERS)
LEARNED, RANDOM, FIXED, ARBITER = (SELECTIONS.index(name) for name in SELECTIONS)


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
    fixed_behaviour: BehaviourName = "wall"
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
    death_reward: float = 0.0
    """Reward added on the step the robot dies (negative: starving costs). 0, the default:
    none, as in the paper, which never mentions death. A knob of the reward-and-survival
    study."""
    arbiter_near: float = 0.25
    """Arbiter: avoid when the proximity sensation is above this (about 40 mm)."""

    def __post_init__(self):
        choices = {
            "reward": Reward,
            "perception": Perception,
            "trigger": Trigger,
            "control": Control,
            "selection": Selection,
            "fixed_behaviour": BehaviourName,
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
        for name in ("reward_eating", "reward_pain", "reward_restlessness", "reward_hunger"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(
                    f"controller.{name} = {value!r}: must be a finite weight >= 0 (the sign"
                    " is the reward's own)"
                )
        for name in ("hunger_free", "arbiter_hunger", "arbiter_near"):
            value = getattr(self, name)
            if not (np.isfinite(value) and 0.0 <= value <= 1.0):
                raise ValueError(
                    f"controller.{name} = {value!r}: must be in [0, 1], as sensations are"
                )
        if not np.isfinite(self.death_reward):
            raise ValueError(f"controller.death_reward = {self.death_reward!r}: must be finite")
        if self.min_duration > self.max_duration:
            raise ValueError(
                f"controller.min_duration = {self.min_duration!r} exceeds controller.max_duration"
                f" = {self.max_duration!r}: a behaviour's shortest run must fit in its longest"
            )
        if not self.actions:
            raise ValueError("controller.actions is empty: give at least one (left, right) pair")
        for action in self.actions:
            if not _is_wheel_pair(action):
                raise ValueError(
                    f"controller.actions has {action!r}: each action is a (left, right) pair"
                    " of fractions of full speed in [-1, 1], e.g. '[[1, 1], [-0.5, 0.5]]'"
                )


def _is_wheel_pair(action: Any) -> bool:
    return (isinstance(action, tuple | list) and len(action) == 2
            and all(isinstance(v, int | float) and not isinstance(v, bool)
                    and math.isfinite(v) and -1.0 <= v <= 1.0 for v in action))  # fmt: skip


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
    """What the minds of B robots did on one control step (the rollout records it)."""

    sensations: Array
    """(B, 8)"""
    feelings: Array
    """(B, 8)"""
    hormones: Array
    """(B, 8)"""
    intensities: Array
    """(B, 4)"""
    dominant: Array
    """(B,) index into EMOTIONS, or NEUTRAL."""
    reward: Array
    """(B,) this step's reward signal (emotion or sensation)."""
    choice: Array
    """(B,) behaviour (or primitive action) in force."""
    decision: Array
    """(B,) a new choice was made this step (the previous one was evaluated)."""
    q: Array
    """(B, A) Q values at the latest decision (NaN for baselines)."""
    td_error: Array
    """(B,) TD error of the latest learning update (NaN when none this step)."""


@dataclasses.dataclass
class Felt:
    """What the minds of B robots feel on one control step, before any decision."""

    sensations: Array
    """(B, 8) the sensations."""
    state: EmotionState
    """Hormones, feelings, emotion intensities and the dominant emotion."""
    reward: Array
    """(B,) the reward signal each robot's controller uses (emotion or sensation)."""
    perceived: Array
    """(B, 8) what each robot's learner sees: feelings, or raw sensations."""


def choice_names(control: Control, actions: Sequence) -> tuple[str, ...]:
    """What a robot chooses among: the behaviours, or its primitive actions (a controller's
    `control` and `actions`)."""
    if control == "behaviours":
        return BEHAVIOURS
    return tuple(f"action{i}" for i in range(len(actions)))


class Mind:
    """The controller of the paper for B robots, plugged into the task's observations.

    Robot b follows `configs[b]` and draws from the streams of `seeds[b]`. The body facts
    (`ranges`, one per robot, and the sensors' headings) come from the task.
    """

    def __init__(
        self,
        configs: Sequence[MindConfig],
        ranges: Sequence[BodyRanges],
        sensor_angles: Array,
        dt: float,
        seeds: Sequence[int],
    ):
        n = len(configs)
        self.configs, self.dt = list(configs), dt
        c = [cfg.controller for cfg in configs]
        self.choices = [choice_names(x.control, x.actions) for x in c]
        """Per robot, the names of what it chooses among."""
        if len({len(names) for names in self.choices}) > 1:
            raise ValueError(
                "a batch mixes learners with different numbers of choices (behaviours and a"
                " controller.actions of another length); batch only trials that share it"
            )
        self.n_choices = len(self.choices[0])
        self.sensations = Sensations([cfg.sensations for cfg in configs], ranges, dt)
        self.emotions = EmotionModel([cfg.emotions for cfg in configs], dt)
        full_speed = shared(ranges, "full_speed")
        self.behaviours = Behaviours(
            [cfg.behaviours for cfg in configs], sensor_angles, full_speed,
            shared(ranges, "ir_max"), shared(ranges, "light_dark"), shared(ranges, "light_bright"),
        )  # fmt: skip
        self.learner = QLearner(
            [cfg.learner for cfg in configs], len(SENSATIONS), self.n_choices,
            learner_random(seeds),
        )  # fmt: skip
        self.random = Random([seed_streams(s)["mind"] for s in seeds])

        # The experimental factors, one entry per robot.
        self.emotion_reward = np.array([x.reward == "emotion" for x in c])
        self.feelings = np.array([x.perception == "feelings" for x in c])
        self.action_level = np.array([x.control == "actions" for x in c])
        trigger = np.array([TRIGGERS.index(x.trigger) for x in c])
        self.trigger = np.where(self.action_level, STEP, trigger)
        self.selection = np.array([SELECTIONS.index(x.selection) for x in c])
        self.fixed = np.array([BEHAVIOURS.index(x.fixed_behaviour) for x in c])
        self.actions = np.array(
            [
                np.array(x.actions, dtype=np.float64) * full_speed
                if len(x.actions) == self.n_choices
                else np.zeros((self.n_choices, 2))  # a behaviour-level robot never uses them
                for x in c
            ]
        )
        """(B, A, 2) the primitive actions' wheel commands."""
        steps = lambda name: np.maximum(1, np.round(per_robot(c, name) / dt)).astype(np.int64)  # noqa: E731
        self.min_steps, self.max_steps = steps("min_duration"), steps("max_duration")
        self.interval_steps = steps("interval")
        for name in ("intensity_change", "reward_eating", "reward_pain", "reward_restlessness",
                     "reward_hunger", "hunger_free", "arbiter_hunger", "arbiter_near",
                     "death_reward"):  # fmt: skip
            setattr(self, name, per_robot(c, name))
        self.n = n
        self.xp: Any = NUMPY
        self.device: Any = None
        self.reset()

    def to(self, xp: Any, device: Any = None) -> Mind:
        """Run on another array namespace's device (torch, beside a GPU physics): every
        robot's state moves there, and `act` then takes and gives arrays of `xp`. The same
        numbers to rounding (torch's `tanh` and `exp` may differ from numpy's in the last
        bit), not bit for bit."""
        move(self, xp, device)
        for part in (self.sensations, self.emotions, self.behaviours, self.learner):
            part.to(xp, device)
        self.random.to(xp, device)
        self.xp, self.device = xp, device
        return self

    def reset(self) -> None:
        n, xp, device = self.n, self.xp, self.device
        self.sensations.reset()
        self.emotions.reset()
        self.choice = xp.full(n, -1, dtype=xp.int64, device=device)
        self.start_state = xp.zeros((n, len(SENSATIONS)), dtype=xp.float64, device=device)
        self.start_dominant = xp.full(n, NEUTRAL, dtype=xp.int64, device=device)
        self.start_intensity = xp.zeros(n, dtype=xp.float64, device=device)
        self.steps_in_choice = xp.zeros(n, dtype=xp.int64, device=device)
        self.reward_sum = xp.zeros(n, dtype=xp.float64, device=device)
        self.q = xp.full((n, self.n_choices), math.nan, dtype=xp.float64, device=device)

    def sensation_reward(self, s: Array) -> Array:
        """(B,) a monolithic reward from the raw sensations, clipped to [-1, 1]."""
        value = (
            self.reward_eating * s[:, EATING]
            - self.reward_pain * s[:, PAIN]
            - self.reward_restlessness * s[:, RESTLESSNESS]
            - self.reward_hunger * self.xp.maximum(s[:, HUNGER] - self.hunger_free, 0.0)
        )
        return self.xp.clip(value, -1.0, 1.0)

    def triggered(self, dominant: Array, intensity: Array) -> Array:
        """(B,) whether each robot re-evaluates its behaviour now, by its trigger."""
        xp, n = self.xp, self.steps_in_choice
        emotion = (n >= self.min_steps) & (
            (n >= self.max_steps)
            | (dominant != self.start_dominant)
            | (xp.abs(intensity - self.start_intensity) > self.intensity_change)
        )
        interval = n >= self.interval_steps
        by_trigger = xp.where(self.trigger == EMOTION, emotion, interval | (self.trigger == STEP))
        return (self.choice < 0) | by_trigger

    def arbiter(self, s: Array, obs: Mapping[str, Array]) -> Array:
        """(B,) hand-written coordination: the reference a learner should approach.

        Seek a lit lamp when hungry; once a bump has released food (odour), avoid, which
        turns the robot away from the lamp, then drive on (wall following sees no wall and
        goes straight) so the lamp ends up behind, where the robot eats; avoid other near
        obstacles; otherwise follow walls to find the next lamp.
        """
        xp = self.xp
        near = self.behaviours.obstacle_seen(obs["ir"])
        hungry = (s[:, HUNGER] > self.arbiter_hunger) & self.behaviours.light_seen(obs["light"])
        close = xp.max(obs["ir"], axis=-1) / self.behaviours.ir_max > self.arbiter_near
        released = xp.where(near, AVOID, WALL)
        searching = xp.where(hungry, SEEK, xp.where(close, AVOID, WALL))
        return xp.where(s[:, SMELL] > 0.0, released, searching)

    def feel(self, obs: Mapping[str, Array]) -> Felt:
        """One control step of every robot's feelings: sensations, emotions, the reward."""
        xp = self.xp
        sensations = self.sensations.update(obs)
        state = self.emotions.step(sensations)
        reward = state.reward
        if not self.emotion_reward.all():
            reward = xp.where(self.emotion_reward, reward, self.sensation_reward(sensations))
        if self.death_reward.any():  # only then: adding 0 would still touch the bytes
            reward = reward + self.death_reward * obs["died"]
        perceived = state.feelings
        if not self.feelings.all():
            perceived = xp.where(self.feelings[:, None], perceived, sensations)
        return Felt(sensations, state, reward, perceived)

    def begin(self, decision: Array, choice: Array, felt: Felt) -> None:
        """The robots that decided start their choice now (its start state and fresh sums);
        then every robot counts this step and its reward toward the choice in force."""
        xp = self.xp
        if decision.any():
            self.sensations.reset_restlessness(decision & (choice != self.choice))
            self.choice = choice
            self.start_state = xp.where(decision[:, None], felt.perceived, self.start_state)
            self.start_dominant = xp.where(decision, felt.state.dominant, self.start_dominant)
            self.start_intensity = xp.where(
                decision, felt.state.dominant_intensity, self.start_intensity
            )
            self.steps_in_choice = xp.where(decision, 0, self.steps_in_choice)
            self.reward_sum = xp.where(decision, 0.0, self.reward_sum)
        self.steps_in_choice = self.steps_in_choice + 1
        self.reward_sum = self.reward_sum + felt.reward

    def command(self, choice: Array, obs: Mapping[str, Array]) -> Array:
        """(B, 2) wheel commands of each robot's choice: its behaviour, or its primitive
        action at the action level."""
        xp = self.xp
        behaviour = choice
        if self.action_level.any():
            behaviour = xp.where(self.action_level, -1, choice)
        command = self.behaviours.act(behaviour, obs)
        if self.action_level.any():
            chosen = xp.take_along_axis(self.actions, xp.maximum(choice, 0)[:, None, None], axis=1)
            command = xp.where(self.action_level[:, None], chosen[:, 0], command)
        return command

    def act(self, obs: Mapping[str, Array]) -> tuple[Array, MindStep]:
        """One control step of every robot: feel, maybe decide (and learn), then act."""
        xp = self.xp
        felt = self.feel(obs)
        sensations, state, perceived = felt.sensations, felt.state, felt.perceived
        dominant, intensity = state.dominant, state.dominant_intensity

        selection = self.selection
        decide = self.triggered(dominant, intensity) & (selection != ARBITER)
        choice = xp.asarray(self.choice, copy=True)
        td_error = xp.full(self.n, math.nan, dtype=xp.float64, device=self.device)

        fixed = decide & (selection == FIXED)
        choice[fixed] = self.fixed[fixed]
        learners = xp.nonzero(decide & (selection == LEARNED))[0]
        if learners.shape[0]:
            experienced = learners[self.choice[learners] >= 0]
            if experienced.shape[0]:  # learn from the behaviour that just ended
                steps = xp.maximum(self.steps_in_choice[experienced], 1)
                td_error[experienced] = self.learner.learn(
                    experienced,
                    self.start_state[experienced],
                    self.choice[experienced],
                    self.reward_sum[experienced] / steps,
                    perceived[experienced],
                    xp.astype(self.steps_in_choice[experienced], xp.float64) * self.dt,
                )
            self.q[learners] = self.learner.values(learners, perceived[learners])
            u = self.random.uniform(1, learners)[:, 0]
            choice[learners] = self.learner.select(learners, self.q[learners], u)
        randoms = xp.nonzero(decide & (selection == RANDOM))[0]
        if randoms.shape[0]:
            choice[randoms] = self.random.integers(self.n_choices, 1, randoms)[:, 0]
        decision = decide
        arbiters = selection == ARBITER
        if arbiters.any():
            choice = xp.where(arbiters, self.arbiter(sensations, obs), choice)
            decision = decision | (arbiters & (choice != self.choice))

        self.begin(decision, choice, felt)
        command = self.command(choice, obs)
        step = MindStep(
            sensations=sensations,
            feelings=state.feelings,
            hormones=state.hormones,
            intensities=state.intensities,
            dominant=dominant,
            reward=felt.reward,
            choice=choice,
            decision=decision,
            q=xp.asarray(self.q, copy=True),
            td_error=td_error,
        )
        return command, step
