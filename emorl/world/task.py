"""The foraging task of Gadanho and Hallam, for B robots at once, and as a dm_control task.

The robot lives on energy it takes from food lamps: bump a lit lamp to open a short release
window (with an odour), then turn its back to the lamp and eat through the rear light
sensors. Lamps empty, go dark and relight after a while, so no single lamp can keep the
robot alive. Starving is counted as a death, after which the robot is put back at full
energy at a random free pose: the task never ends, and learning never stops.

`Foraging` holds the rules and the state of B robots, each an independent trial with its
own lamps, energy and random stream; it reads the robots' sensors from a `World` (the
batched `Robots`, or the one robot of a dm_control physics). `make_environment` wraps it,
for one robot, as a dm_control environment: the same rules, through dm_control's step.

All rates are per simulated second; the world's numbers live in the MJCF and the food
rules in `TaskConfig`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from dm_control.rl import control
from dm_env import specs

from emorl.arrays import (
    NUMPY,
    Array,
    Random,
    move,
    namespace,
    per_robot,
    seed_streams,
    shared,
    to_numpy,
)
from emorl.world.khepera import N_IR, Arena, KheperaPhysics, lamps_active, load_arena
from emorl.world.sensing import LIGHT_MODELS, InfraRed, Light, LightModelName, motor_usage
from emorl.world.variation import Body, Randomisation, apply_body, draw_body

SPAWN_ATTEMPTS = 10_000
"""Random poses tried before an arena is declared too full for the robot."""
NOISE_DRAWS = 3 * N_IR
"""Uniform numbers per robot per control step: each sensor's IR gain noise and floor noise,
and its light noise."""


@dataclasses.dataclass(frozen=True)
class TaskConfig:
    """The food and energy rules of the task (SPEC section 4, our calibration)."""

    model: str = ""
    """Arena MJCF file; empty means the bundled assets/arena.xml."""
    control_timestep: float = 0.02
    """Seconds between controller actions (the physics substeps in between)."""
    light_model: LightModelName = "proxy"
    """'proxy' (cosine law, attenuation, shadows) or 'khepera-simulator' (its formula)."""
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
    spawn_margin: float = 0.0325
    """Free gap (m) between the chassis (its radius from the MJCF) and the nearest wall or
    lamp, all round, at a random pose: 0.06 m from the centre for the 27.5 mm Khepera."""
    spawn_rays: int = 16
    """Directions checked for clearance when drawing a random pose."""
    randomise: Randomisation = Randomisation()
    """Domain randomisation of the body, per trial and seeded (off by default)."""
    lamp_pain: bool = True
    """Whether touching a lamp hurts. The paper needs food bumped to release it and names
    wall bumps as fear's cause. Off: the contact force felt while the chassis touches
    lamps and no wall is not passed on (the bumper sums every contact, so a wall and a
    lamp at once still hurt). A knob of the reward-and-survival study."""

    def __post_init__(self):
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, float) and not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f"task.{field.name} = {value!r}: must be a finite number >= 0")
        if self.spawn_rays < 1:
            raise ValueError(
                f"task.spawn_rays = {self.spawn_rays}: need at least 1 direction to check"
            )
        if self.control_timestep <= 0.0:
            raise ValueError("task.control_timestep must be > 0 (seconds per control step)")
        if self.eating_threshold > 1.0:
            raise ValueError(
                f"task.eating_threshold = {self.eating_threshold!r}: a light level, in [0, 1]"
                " (above 1 nothing is ever eaten)"
            )
        if self.light_model not in LIGHT_MODELS:
            raise ValueError(
                f"task.light_model = {self.light_model!r}: use one of {', '.join(LIGHT_MODELS)}"
            )

    def substeps(self, timestep: float) -> int:
        """Physics steps per control step, or a one-line error if it is not a whole number."""
        n = self.control_timestep / timestep
        if abs(n - round(n)) > 1e-9 or round(n) < 1:
            raise ValueError(
                f"task.control_timestep = {self.control_timestep}: must be a whole multiple of "
                f"the MJCF timestep {timestep}"
            )
        return round(n)


class World(Protocol):
    """What the rules need of the physics: every robot's readings, a way to move one, and
    its lamps' lights."""

    rows: Array
    """(B, nsensordata) the readings of each robot."""
    lit: Array
    """(B, L) whether each robot's lamps are on: their MJCF lights' `active` flags, which
    the light proxy reads (a lamp whose light the MJCF turns off is never lit)."""

    def place(self, robot: int, x: float, y: float, heading: float) -> None: ...

    def set_lamps(self, lit: Array) -> None: ...


@dataclasses.dataclass
class Food:
    """What the lamps hold and do: (B, L), one row per robot, one column per lamp. Whether a
    lamp is lit is its light's state, in the world."""

    energy: Array
    window: Array
    """Control steps left of the release window (0 = closed)."""
    refill: Array
    """Control steps left before an emptied lamp relights (0 = not refilling)."""


@dataclasses.dataclass
class Counters:
    """Running totals of each robot since the start of the run: (B,) each."""

    deaths: Array
    collisions: Array
    bumps: Array
    eaten: Array

    @classmethod
    def zeros(cls, n: int, xp: Any = NUMPY, device: Any = None) -> Counters:
        count = lambda: xp.zeros(n, dtype=xp.int64, device=device)  # noqa: E731
        return cls(count(), count(), count(), xp.zeros(n, dtype=xp.float64, device=device))

    def copy(self) -> Counters:
        values = (getattr(self, f.name) for f in dataclasses.fields(self))
        return Counters(*(namespace(v).asarray(v, copy=True) for v in values))


class Foraging:
    """The food and energy rules of B robots; see the module docstring."""

    def __init__(
        self,
        arena: Arena,
        configs: Sequence[TaskConfig],
        random: Random,
        xp: Any = NUMPY,
        bodies: Sequence[Body] | None = None,
    ):
        self.arena, self.configs, self.random = arena, list(configs), random
        self.xp: Any = NUMPY
        self.device: Any = None
        self.n = len(configs)
        bodies = list(bodies) if bodies is not None else [Body()] * self.n
        self.sensor_gains = None
        """Randomised bodies' sensor gains, IR (B, 8) and light (B, 1, 8) for the (B, L, 8)
        drops; None when every body is exact (nothing is multiplied)."""
        if not all(body.exact for body in bodies):
            self.sensor_gains = (
                np.array([body.ir_gain for body in bodies]),
                np.array([body.light_gain for body in bodies])[:, None, :],
            )
        self.dt = float(shared(configs, "control_timestep"))
        self.ir = InfraRed(arena)
        self.light = Light(arena, shared(configs, "light_model"))
        steps = lambda name: np.round(per_robot(configs, name) / self.dt).astype(np.int64)  # noqa: E731
        self.window_steps, self.refill_steps = steps("release_window"), steps("refill_time")
        """Clocks count whole control steps, so that 4 s and 60 s are exact at any dt."""
        for name in ("drain_idle", "drain_speed", "eating_rate", "eating_threshold",
                     "lamp_capacity", "odour_radius"):  # fmt: skip
            setattr(self, name, per_robot(configs, name))
        self.spawn_clearance = arena.robot_radius + per_robot(configs, "spawn_margin")
        """(B,) free distance (m) from a random pose's centre to any wall or lamp."""
        self.lamp_pain = np.array([c.lamp_pain for c in configs])
        angles = np.linspace(0.0, 2.0 * np.pi, shared(configs, "spawn_rays"), endpoint=False)
        self._spawn_directions = np.stack([np.cos(angles), np.sin(angles), 0.0 * angles], 1)
        self.full_speed = arena.full_speed
        self._low, self._high = arena.control_range
        layout = arena.layout
        self.layout = layout
        _, axes = layout.sensor_frames(arena.scene.sensordata[None])  # at home: heading 0
        local = axes[0]
        self.sensor_angles = np.arctan2(local[:, 1], local[:, 0])
        """(8,) heading of each sensor's axis in the robot frame (rad, 0 = forward)."""
        self.rear = np.flatnonzero(local[:, 0] < -np.abs(local[:, 1]))
        """The sensors that face more backwards than sideways: they eat."""
        self.to(xp)

    ON_HOST = ("spawn_clearance", "sensor_angles", "_spawn_directions")
    """Arrays that stay numpy on any namespace: a spawn casts MuJoCo's rays on the host, and
    the mind is built from the sensors' headings."""

    def to(self, xp: Any, device: Any = None) -> Foraging:
        """Run the rules on another array namespace's device (torch, beside a GPU physics
        whose `World` gives its rows there): the per-robot numbers, the body's layout and
        the sensors' tables and shadows move there, and the rules take and give arrays of
        `xp`. Before `reset`, from numpy only: the rules are built for one namespace."""
        if self.xp is not NUMPY:
            raise ValueError("Foraging.to: these rules already run off numpy; build new ones")
        if xp is NUMPY:
            return self
        host = {name: getattr(self, name) for name in self.ON_HOST}
        move(self, xp, device)
        vars(self).update(host)
        on = lambda a: xp.asarray(np.array(a), device=device)  # noqa: E731
        if self.sensor_gains is not None:
            self.sensor_gains = tuple(on(g) for g in self.sensor_gains)
        arrays = lambda obj: {  # noqa: E731
            f.name: on(getattr(obj, f.name))
            for f in dataclasses.fields(obj)
            if isinstance(getattr(obj, f.name), np.ndarray)
        }
        self.layout = dataclasses.replace(self.layout, **arrays(self.layout))
        move(self.ir, xp, device)
        move(self.light, xp, device)
        self.random.to(xp, device)
        self.light.shadows = dataclasses.replace(self.light.shadows, **arrays(self.light.shadows))
        self.xp, self.device = xp, device
        return self

    # ---- state -----------------------------------------------------------------------

    def _zeros(self, shape: Any, dtype: Any = None) -> Any:
        xp = self.xp
        return xp.zeros(shape, dtype=dtype or xp.float64, device=self.device)

    def reset(self, world: World) -> dict[str, Any]:
        """Full lamps, lit as the MJCF's lights say, full energy, counters at zero, every
        robot at a random pose."""
        xp, n, lamps = self.xp, self.n, self.arena.n_lamps
        lit = np.broadcast_to(lamps_active(self.arena.model, self.arena.layout), (n, lamps))
        world.set_lamps(xp.asarray(np.array(lit), device=self.device))
        self.food = Food(
            energy=self._zeros((n, lamps)) + self.lamp_capacity[:, None],
            window=self._zeros((n, lamps), xp.int64),
            refill=self._zeros((n, lamps), xp.int64),
        )
        self.counters = Counters.zeros(n, xp, self.device)
        self.energy = xp.ones(n, dtype=xp.float64, device=self.device)
        self.odometry = self._zeros((n, 3))
        """Dead reckoning from the wheel encoders, as the robot itself could do: x, y, yaw."""
        self.command = self._zeros((n, 2))
        for robot in range(n):
            self.spawn(world, robot)
        self._touching = self.layout.touching(world.rows)
        contributions = self._contributions(world)
        no = self._zeros(n, xp.bool)
        self.observation = self._sense(world, contributions, no, self._zeros(n), no)
        """(B, ...) what each robot perceives now (the latest step's observations)."""
        return self.observation

    def spawn(self, world: World, robot: int) -> None:
        """Put a robot at rest at a random pose clear of walls and lamps (on the host: the
        ray casts are MuJoCo's)."""
        arena, half = self.arena, self.arena.floor_half_size
        rows = self.xp.asarray([robot], device=self.device)
        for _ in range(SPAWN_ATTEMPTS):
            x, y = -half + 2.0 * half * to_numpy(self.random.uniform(2, rows)[0])
            clearance = arena.clearance(np.array([x, y, arena.rest_height]), self._spawn_directions)
            # Inside the arena every direction meets a wall; outside, some see nothing.
            if np.all(clearance > self.spawn_clearance[robot]):
                heading = np.pi * (2.0 * float(self.random.uniform(1, rows)[0, 0]) - 1.0)
                world.place(robot, float(x), float(y), float(heading))
                return
        raise ValueError(
            f"no pose with {self.spawn_clearance[robot]} m free all round found in "
            f"{arena.source} after {SPAWN_ATTEMPTS} tries: lower task.spawn_margin"
        )

    # ---- one control step -------------------------------------------------------------

    def clip(self, action: Any) -> Any:
        """(B, 2) wheel commands clipped to the actuators' range; refuses non-finite ones."""
        xp = self.xp
        action = xp.asarray(action, dtype=xp.float64, device=self.device)
        action = xp.reshape(action, (self.n, -1))
        if action.shape[1] != 2 or not xp.all(xp.isfinite(action)):
            raise ValueError(f"action {action!r}: need two finite wheel commands (left, right)")
        self.command = xp.clip(action, self._low, self._high)
        return self.command

    def after_step(self, world: World) -> dict[str, Any]:
        """The rules after the physics moved: odometry, bumps, eating, energy, lamps, deaths."""
        xp, rows = self.xp, world.rows
        self._integrate_odometry(rows)
        onsets = self._contact_onsets(world)
        contributions = self._contributions(world)
        eaten = self._eat(contributions)

        usage = motor_usage(self.command, self.full_speed)
        drain = (self.drain_idle + self.drain_speed * usage) * self.dt
        self.energy = xp.clip(self.energy + eaten - drain, 0.0, 1.0)

        changed = self._tick_lamps(world)
        dead = self.energy <= 0.0
        if xp.any(dead):  # rare: a death refills the robot at a random pose
            self.counters.deaths += xp.astype(dead, xp.int64)
            self.energy = xp.where(dead, 1.0, self.energy)
            for robot in np.flatnonzero(to_numpy(dead)):
                self.spawn(world, int(robot))
            self._touching = xp.where(dead[:, None], self.layout.touching(rows), self._touching)
            changed = True
        if changed:  # a robot moved or a lamp went dark or relit: the light changed
            contributions = self._contributions(world)
        self.observation = self._sense(
            world, contributions, xp.any(onsets, axis=1), eaten / self.dt, dead
        )
        return self.observation

    def _contributions(self, world: World) -> Any:
        positions, axes = self.layout.sensor_frames(world.rows)
        drops = self.light.contributions(positions, axes, self.xp.asarray(world.lit))
        return drops if self.sensor_gains is None else drops * self.sensor_gains[1]

    def _contact_onsets(self, world: World) -> Any:
        """(B, G) walls and lamps touched now but not on the last step; a lit lamp bumped
        opens its release window (if it still holds energy)."""
        xp, food = self.xp, self.food
        touching = self.layout.touching(world.rows)
        onsets = touching & ~self._touching
        self._touching = touching
        if xp.any(onsets):  # most steps start no contact
            self.counters.collisions += xp.sum(onsets, axis=1)
            bumped = xp.take(onsets, self.layout.lamp_obstacles, axis=1) & xp.asarray(world.lit)
            bumped = bumped & (food.energy > 0.0)
            food.window = xp.where(bumped, self.window_steps[:, None], food.window)
            self.counters.bumps += xp.sum(bumped, axis=1)
        return onsets

    def _eat(self, contributions: Any) -> Any:
        """(B,) energy eaten this step, taken from the releasing lamps that light the rear."""
        xp, food = self.xp, self.food
        releasing = food.window > 0
        if not xp.any(releasing):  # the common case; what follows would give exact zeros
            return self._zeros(self.n)
        rear = self.light.level(self.light.counts(xp.take(contributions, self.rear, axis=2)))
        rear_level = xp.max(rear, axis=2)  # (B, L): how brightly each lamp lights the rear
        bright = releasing & (rear_level > self.eating_threshold[:, None])
        rate = xp.where(bright, rear_level, 0.0) * self.eating_rate[:, None]
        eaten = xp.minimum(rate * self.dt, food.energy)
        total = xp.sum(eaten, axis=1)
        room = 1.0 - self.energy  # never eat past full
        some = total > 0.0
        eaten = (
            eaten * xp.where(some, xp.minimum(room / xp.where(some, total, 1.0), 1.0), 1.0)[:, None]
        )
        food.energy = food.energy - eaten
        total = xp.sum(eaten, axis=1)
        self.counters.eaten += total
        return total

    def _tick_lamps(self, world: World) -> bool:
        """Advance the lamps' clocks one step, switching the lights of lamps that empty or
        refill; True when a lamp went dark or relit.

        Each rule runs only where some lamp needs it; where none does it would change
        nothing.
        """
        xp, food = self.xp, self.food
        lit = xp.asarray(world.lit)
        changed = False
        if xp.any(food.window > 0):
            food.window = xp.clip(food.window - 1, 0, None)
        refilling = food.refill > 0
        if xp.any(refilling):
            food.refill = xp.where(refilling, food.refill - 1, food.refill)
            relit = refilling & (food.refill == 0)
            if xp.any(relit):
                food.energy = xp.where(relit, self.lamp_capacity[:, None], food.energy)
                lit = lit | relit
                changed = True
        emptied = lit & (food.energy <= 0.0)
        if xp.any(emptied):
            lit = lit & ~emptied
            food.window = xp.where(emptied, 0, food.window)
            food.refill = xp.where(emptied, self.refill_steps[:, None], food.refill)
            changed = True
        if changed:
            world.set_lamps(lit)
        return changed

    def _integrate_odometry(self, rows: Any) -> None:
        """Dead reckoning from the wheel encoders, as the robot itself could do."""
        xp, layout = self.xp, self.layout
        rim = layout.wheel_rates(rows) * layout.wheel_radius  # (B, 2) m/s
        forward = (rim[:, 0] + rim[:, 1]) / 2.0
        turn = (rim[:, 1] - rim[:, 0]) / layout.axle
        heading = self.odometry[:, 2]
        step = xp.stack([xp.cos(heading) * forward, xp.sin(heading) * forward, turn], axis=1)
        self.odometry = self.odometry + step * self.dt

    def _contact_force(self, rows: Any) -> Any:
        """(B,) the bumper's force, less what touching only lamps gives where it must not
        hurt (`TaskConfig.lamp_pain`)."""
        xp, force = self.xp, self.layout.bumper_force(rows)
        if self.lamp_pain.all():
            return force
        lamps = xp.take(self._touching, self.layout.lamp_obstacles, axis=1)
        lamp_only = xp.any(lamps, axis=1) & (
            xp.sum(self._touching, axis=1) == xp.sum(lamps, axis=1)
        )
        return xp.where(~xp.asarray(self.lamp_pain) & lamp_only, 0.0, force)

    def _sense(
        self, world: World, contributions: Any, bump: Any, eating: Any, died: Any
    ) -> dict[str, Any]:
        """Everything each robot can perceive after a step: (B, ...) arrays."""
        xp, food, layout, rows = self.xp, self.food, self.layout, world.rows
        signal = xp.sum(contributions, axis=1)
        odour = self._zeros(self.n)
        if xp.any(food.window > 0):  # only a releasing lamp smells
            offset = layout.position(rows)[:, None, :2] - xp.asarray(self.light.lamps)[None, :, :2]
            distance = xp.sqrt(xp.sum(offset * offset, axis=-1))  # (B, L) on the floor
            smell = 1.0 - distance / self.odour_radius[:, None]
            odour = xp.clip(xp.max(xp.where(food.window > 0, smell, 0.0), axis=1), 0.0, None)
        u = xp.asarray(self.random.uniform(NOISE_DRAWS))
        ir_noise, ir_floor, light_noise = u[:, :N_IR], u[:, N_IR : 2 * N_IR], u[:, 2 * N_IR :]
        ir_gain = None if self.sensor_gains is None else self.sensor_gains[0]
        ranges, incidence = layout.ir_ranges(rows), layout.ir_incidence(rows)
        return {
            "ir": self.ir.read(ranges, incidence, ir_noise, ir_floor, ir_gain),
            "light": self.light.read(signal, light_noise),
            "wheel_speeds": layout.wheel_speeds(rows),
            "wheel_commands": self.command,
            "energy": self.energy,
            "eating": eating,
            "odour": odour,
            "bump": xp.astype(bump, xp.float64),
            "contact_force": self._contact_force(rows),
            "died": xp.astype(died, xp.float64),
            "lamps_lit": xp.astype(xp.asarray(world.lit), xp.float64),
            "odometry": self.odometry,
        }


def world_random(seeds: Sequence[int]) -> Random:
    """The world streams of the given trial seeds (sensor noise, random poses)."""
    return Random([seed_streams(s)["world"] for s in seeds])


# --------------------------------------------------------------------------- dm_control


class ForagingTask(control.Task):
    """One robot's foraging task as a dm_control task: the batched rules with B = 1."""

    def __init__(self, config: TaskConfig = TaskConfig(), seed: int = 0):
        self.config, self.seed = config, seed

    @property
    def random(self):
        """dm_control asks a task for its random state; every draw here comes from the
        trial's world stream (`Foraging.random`) instead."""
        return None

    def initialize_episode(self, physics: KheperaPhysics) -> None:
        self.world = _SingleRobot(physics)
        arena = physics.arena
        body = draw_body(self.config.randomise, self.seed)
        apply_body(body, physics.model.ptr, arena.model, arena.layout)
        random = world_random([self.seed])
        self.rules = Foraging(arena, [self.config], random, bodies=[body])
        self.rules.reset(self.world)

    def action_spec(self, physics: KheperaPhysics) -> specs.BoundedArray:
        low, high = physics.arena.control_range
        return specs.BoundedArray((2,), np.float64, low, high, name="wheel_commands")

    def before_step(self, action, physics: KheperaPhysics) -> None:
        physics.set_control(self.rules.clip(action)[0])

    def after_step(self, physics: KheperaPhysics) -> None:
        self.rules.after_step(self.world)

    def get_observation(self, physics: KheperaPhysics) -> dict[str, np.ndarray]:
        return {key: np.atleast_1d(value[0]) for key, value in self.rules.observation.items()}

    def get_reward(self, physics: KheperaPhysics) -> float:
        """Energy eaten this step: a plain reward for users of the bare task.

        emorl's learners take their reward from the mind (emotions or sensations).
        """
        return float(self.rules.observation["eating"][0]) * self.rules.dt

    def get_termination(self, physics: KheperaPhysics):
        return None  # the task never ends: deaths are counted, not terminal


class _SingleRobot:
    """The `World` of one dm_control physics."""

    def __init__(self, physics: KheperaPhysics):
        self.physics = physics

    @property
    def rows(self) -> np.ndarray:
        return self.physics.rows

    @property
    def lit(self) -> np.ndarray:
        return self.physics.lit

    def place(self, robot: int, x: float, y: float, heading: float) -> None:
        self.physics.place_robot(x, y, heading)

    def set_lamps(self, lit: np.ndarray) -> None:
        self.physics.set_lamps(lit)


def make_environment(config: TaskConfig = TaskConfig(), seed: int = 0) -> control.Environment:
    """The foraging task of one robot as a dm_control environment that never ends."""
    arena = load_arena(Path(config.model) if config.model else None)
    physics = KheperaPhysics.of(arena)
    config.substeps(arena.model.opt.timestep)  # refuse a control step the physics cannot make
    return control.Environment(
        physics,
        ForagingTask(config, seed),
        time_limit=math.inf,
        control_timestep=config.control_timestep,
        n_sub_steps=None,
    )
