"""The foraging task of Gadanho and Hallam as a dm_control task.

The robot lives on energy it takes from food lamps: bump a lit lamp to open a
short release window (with an odour), then turn its back to the lamp and eat
through the rear light sensors. Lamps empty, go dark and relight after a while,
so no single lamp can keep the robot alive. Starving is counted as a death,
after which the robot is put back at full energy at a random free pose: the
task never ends, and learning never stops.

All rates are per simulated second; the world's numbers live in the MJCF and
the food rules in `TaskConfig`.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
from dm_control.rl import control
from dm_env import specs

from emorl.world.khepera import KheperaPhysics, load_physics
from emorl.world.sensing import InfraRed, Light, LightModelName


@dataclasses.dataclass(frozen=True)
class TaskConfig:
    """The food and energy rules of the task (SPEC section 4, our calibration)."""

    model: str = ""
    """Arena MJCF file; empty means the bundled assets/arena.xml."""
    control_timestep: float = 0.02
    """Seconds between controller actions (the physics substeps in between)."""
    light_model: LightModelName = "proxy"
    """'proxy' (cosine law, attenuation, occlusion) or 'khepera-simulator' (its formula)."""
    drain_idle: float = 0.001
    """Energy spent per second standing still: 1000 s from full to empty. SPEC's 0.004
    starved even the hand-written arbiter (4 deaths in 10 min while it emptied every lamp
    it found), so both drain terms were cut by 4 (docs/khepera.md, calibration)."""
    drain_speed: float = 0.004
    """Extra energy per second at full demanded speed (it costs more to demand more):
    full speed empties a full robot in 200 s."""
    release_window: float = 4.0
    """Seconds a bump keeps a lamp releasing food (and odour)."""
    eating_rate: float = 0.08
    """Energy per second eaten with the rear sensors fully lit by a releasing lamp."""
    eating_threshold: float = 0.5
    """Rear light level (0 dark .. 1 brightest) below which nothing is eaten."""
    lamp_capacity: float = 0.35
    """Energy a full lamp holds: about one window and a bit, so lamps must be shared."""
    refill_time: float = 60.0
    """Seconds an emptied lamp stays dark before it refills and relights."""
    odour_radius: float = 0.3
    """Distance (m) at which a releasing lamp's odour fades to nothing."""
    spawn_clearance: float = 0.06
    """Free distance (m) around a random pose: the robot's radius plus a margin."""
    spawn_rays: int = 16
    """Directions checked for clearance when drawing a random pose."""

    def __post_init__(self):
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, float) and not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f"task.{field.name} = {value!r}: must be a finite number >= 0")
        if self.control_timestep <= 0.0:
            raise ValueError("task.control_timestep must be > 0 (seconds per control step)")
        if self.light_model not in ("proxy", "khepera-simulator"):
            raise ValueError(
                f"task.light_model = {self.light_model!r}: use 'proxy' or 'khepera-simulator'"
            )


@dataclasses.dataclass
class FoodState:
    """What the lamps hold and do, one entry per lamp."""

    energy: np.ndarray
    lit: np.ndarray
    window: np.ndarray
    """Control steps left of the release window (0 = closed)."""
    refill: np.ndarray
    """Control steps left before an emptied lamp relights (0 = not refilling)."""


@dataclasses.dataclass
class Counters:
    """Running totals since the start of the run."""

    deaths: int = 0
    collisions: int = 0
    bumps: int = 0
    eaten: float = 0.0


class Foraging(control.Task):
    """Collect energy from food lamps; see the module docstring for the rules."""

    def __init__(self, config: TaskConfig = TaskConfig(), random=None):
        # Seeded like dm_control's suite tasks (a RandomState, or a seed for one), without
        # importing dm_control.suite: its domains cost ~25 MB and 0.4 s at start-up.
        if not isinstance(random, np.random.RandomState):
            random = np.random.RandomState(random)
        self._random = random
        self.config = config
        self._ir: InfraRed | None = None
        self._light: Light | None = None

    @property
    def random(self) -> np.random.RandomState:
        """The task's random state: sensor noise and random poses."""
        return self._random

    # dm_control hooks -----------------------------------------------------------

    def initialize_episode(self, physics: KheperaPhysics) -> None:
        cfg = self.config
        self._ir = InfraRed(physics)
        self._light = Light(physics, cfg.light_model)
        self.dt = cfg.control_timestep
        self.full_speed = physics.full_speed()
        n = len(physics.layout.lamp_geoms)
        self.food = FoodState(
            energy=np.full(n, cfg.lamp_capacity),
            lit=np.ones(n, dtype=bool),
            window=np.zeros(n, dtype=np.int64),
            refill=np.zeros(n, dtype=np.int64),
        )
        self.counters = Counters()
        self.energy = 1.0
        self.odometry = np.zeros(3)
        self.command = np.zeros(2)
        self._touching = np.empty(0, dtype=np.int64)
        self._lamp_geoms = physics.layout.lamp_geoms
        self._wheel_qvel = physics.layout.wheel_qvel.tolist()
        self._ctrl_low, self._ctrl_high = physics.model.actuator_ctrlrange[:2].T.tolist()
        self.place_at_random(physics)
        self._rear = physics.rear_sensors()
        self.sensor_angles = physics.sensor_angles()
        """Heading of each sensor in the robot frame: the body facts a mind needs."""
        self.ir_max = self._ir.max_counts
        self.light_dark, self.light_bright = self._light.dark, self._light.bright
        self._sense(physics, self._light.contributions(self.food.lit), bump=False, eating=0.0)

    def action_spec(self, physics: KheperaPhysics) -> specs.BoundedArray:
        low, high = physics.model.actuator_ctrlrange[:2].T
        return specs.BoundedArray((2,), np.float64, low, high, name="wheel_commands")

    def before_step(self, action, physics: KheperaPhysics) -> None:
        action = np.asarray(action, dtype=np.float64).reshape(-1)
        if action.shape != (2,) or not all(map(math.isfinite, action.tolist())):
            raise ValueError(f"action {action!r}: need two finite wheel commands (left, right)")
        # np.minimum(np.maximum(action, low), high) on two Python floats: for finite
        # numbers (checked above) the same results, signed zeros included, for less than
        # the cost of two ufunc calls.
        (left, right), (low_left, low_right), (high_left, high_right) = (
            action.tolist(),
            self._ctrl_low,
            self._ctrl_high,
        )
        left = left if left >= low_left else low_left
        right = right if right >= low_right else low_right
        left = left if left <= high_left else high_left
        right = right if right <= high_right else high_right
        self.command = np.array([left, right])
        physics.set_control(self.command)

    def after_step(self, physics: KheperaPhysics) -> None:
        cfg, food, dt = self.config, self.food, self.dt
        self._integrate_odometry(physics)
        onsets = self._contact_onsets(physics)
        contributions = self._light.contributions(food.lit)
        eaten = self._eat(contributions)

        left, right = self.command.tolist()
        usage = (abs(left) + abs(right)) / 2.0 / self.full_speed  # mean |command| / full
        drain = (cfg.drain_idle + cfg.drain_speed * usage) * dt
        self.energy = float(min(1.0, max(0.0, self.energy + eaten - drain)))

        changed = self._tick_lamps()
        if self.energy <= 0.0:
            self.counters.deaths += 1
            self.energy = 1.0
            self.place_at_random(physics)
            self._touching = physics.touching()
            changed = True
        if changed:  # the robot moved or a lamp went dark or relit: the light changed
            contributions = self._light.contributions(food.lit)
        self._sense(physics, contributions, bump=len(onsets) > 0, eating=float(eaten) / dt)

    def get_observation(self, physics: KheperaPhysics) -> dict[str, np.ndarray]:
        return self._observation

    def get_reward(self, physics: KheperaPhysics) -> float:
        """Energy eaten this step: a plain reward for users of the bare task.

        emorl's learners take their reward from the mind (emotions or sensations).
        """
        return self._observation["eating"][0] * self.dt

    def get_termination(self, physics: KheperaPhysics):
        return None  # the task never ends: deaths are counted, not terminal

    # The pieces ----------------------------------------------------------------

    def _steps(self, seconds: float) -> int:
        return int(round(seconds / self.dt))

    def _contact_onsets(self, physics: KheperaPhysics) -> np.ndarray:
        """Walls and lamps touched now but not on the last step; a lit lamp bumped opens
        its release window (if it still holds energy)."""
        food = self.food
        touching = physics.touching()
        onsets = touching[:0]
        # Most steps touch nothing, or what they touched on the last step: nothing starts.
        if touching.size and touching.tolist() != self._touching.tolist():
            onsets = np.setdiff1d(touching, self._touching, assume_unique=True)
        self._touching = touching
        self.counters.collisions += len(onsets)
        if onsets.size:
            bumped = np.isin(self._lamp_geoms, onsets) & food.lit & (food.energy > 0.0)
            food.window[bumped] = self._steps(self.config.release_window)
            self.counters.bumps += int(bumped.sum())
        return onsets

    def _eat(self, contributions: np.ndarray) -> float:
        """Energy eaten this step, taken from the releasing lamps that light the rear."""
        cfg, food = self.config, self.food
        releasing = food.window > 0
        if not np.count_nonzero(releasing):
            return 0.0
        rear = self._light.level(self._light.counts(contributions[:, self._rear]))
        rear_level = rear.max(axis=1) if rear.size else np.zeros(len(food.lit))
        rate = np.where(releasing & (rear_level > cfg.eating_threshold), rear_level, 0.0)
        rate *= cfg.eating_rate
        eaten = np.minimum(rate * self.dt, food.energy)
        eaten *= min(1.0, (1.0 - self.energy) / eaten.sum()) if eaten.sum() > 0 else 1.0
        food.energy -= eaten
        self.counters.eaten += float(eaten.sum())
        return eaten.sum()

    def _tick_lamps(self) -> bool:
        """Advance the lamps' clocks one step; True when a lamp went dark or relit.

        Clocks count whole control steps so that 4 s and 60 s are exact at any dt.
        """
        cfg, food = self.config, self.food
        if np.count_nonzero(food.window):
            food.window = np.maximum(food.window - 1, 0)
        relit = False
        if np.count_nonzero(food.refill):
            refilling = food.refill > 0
            food.refill[refilling] -= 1
            done = refilling & (food.refill == 0)
            food.energy[done] = cfg.lamp_capacity
            food.lit[done] = True
            relit = bool(np.count_nonzero(done))
        emptied = food.lit & (food.energy <= 0.0)
        if not np.count_nonzero(emptied):
            return relit
        food.lit[emptied] = False
        food.window[emptied] = 0
        food.refill[emptied] = self._steps(cfg.refill_time)
        return True

    def _integrate_odometry(self, physics: KheperaPhysics) -> None:
        """Dead reckoning from the wheel encoders, as the robot itself could do."""
        lay = physics.layout
        qvel = physics.views.qvel.tolist()
        left, right = (qvel[i] * lay.wheel_radius for i in self._wheel_qvel)
        forward, turn = (left + right) / 2.0, (right - left) / lay.axle
        x, y, heading = self.odometry.tolist()
        # np.cos and np.sin as before (libm's may round differently); the arithmetic on
        # Python floats is the same float64 operations as on numpy scalars, and cheaper.
        cos, sin, dt = float(np.cos(heading)), float(np.sin(heading)), self.dt
        self.odometry = np.array(
            [x + forward * cos * dt, y + forward * sin * dt, heading + turn * dt]
        )

    def _sense(
        self, physics: KheperaPhysics, contributions: np.ndarray, bump: bool, eating: float
    ) -> None:
        """Everything the robot can perceive after a step."""
        food = self.food
        signal = contributions.sum(axis=0)
        odour = 0.0  # no lamp releasing, no odour
        if np.count_nonzero(food.window):
            x, y = physics.position()
            lamps = physics.lamp_positions()[:, :2]
            distance = np.hypot(lamps[:, 0] - x, lamps[:, 1] - y)
            smell = np.where(food.window > 0, 1.0 - distance / self.config.odour_radius, 0.0)
            odour = max(0.0, float(smell.max(initial=0.0)))
        self._observation = {
            "ir": self._ir.read(physics.ir_ranges(), self.random),
            "light": self._light.read(signal, self.random),
            "wheel_speeds": physics.wheel_speeds(),
            "wheel_commands": self.command.copy(),
            "energy": np.array([self.energy]),
            "eating": np.array([eating]),
            "odour": np.array([odour]),
            "bump": np.array([1.0 if bump else 0.0]),
            "contact_force": np.array([physics.bumper_force()]),
            "lamps_lit": food.lit.astype(np.float64),
            "odometry": self.odometry.copy(),
        }

    def place_at_random(self, physics: KheperaPhysics) -> None:
        """Put the robot at rest at a random pose clear of walls and lamps."""
        cfg = self.config
        half = physics.floor_half_size()
        angles = np.linspace(0.0, 2.0 * np.pi, cfg.spawn_rays, endpoint=False)
        directions = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=1)
        height = physics.model.body_pos[physics.layout.robot_body, 2]
        for _ in range(10_000):
            x, y = self.random.uniform(-half, half, 2)
            clearance = physics.clearance(np.array([x, y, height]), directions)
            # Inside the arena every direction meets a wall; outside, some see nothing.
            if np.all(clearance > cfg.spawn_clearance):
                physics.place_robot(x, y, self.random.uniform(-np.pi, np.pi))
                return
        raise RuntimeError("no free pose found in the arena: check the walls in the MJCF")


def make_environment(
    config: TaskConfig = TaskConfig(), seed: int = 0, physics: KheperaPhysics | None = None
) -> control.Environment:
    """The foraging task as a dm_control environment that never ends."""
    physics = physics or load_physics(Path(config.model) if config.model else None)
    task = Foraging(config, random=np.random.RandomState(seed))
    n_sub = config.control_timestep / physics.model.opt.timestep
    if abs(n_sub - round(n_sub)) > 1e-9:
        raise ValueError(
            f"task.control_timestep = {config.control_timestep}: must be a whole multiple of "
            f"the MJCF timestep {physics.model.opt.timestep}"
        )
    return control.Environment(
        physics,
        task,
        time_limit=float("inf"),
        control_timestep=config.control_timestep,
        n_sub_steps=None,
    )
