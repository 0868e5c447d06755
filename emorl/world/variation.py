"""Domain randomisation: each trial's own body, drawn once from its seed.

Off by default. When on, a trial's robot differs from the MJCF's within the stated ranges:
its masses (and inertias), its tyres' friction and its wheel servos' gain, in the trial's
own `MjModel`, and a gain on each IR and light sensor, in the task's sensing. The draws come
from the trial's own `body` stream (`emorl.arrays.STREAMS`), so the same seed gives the same
body, alone or in any batch, and turning randomisation on changes no other random number.
What was drawn is recorded in the run's `metadata.json`.
"""

from __future__ import annotations

import dataclasses

import mujoco as mj
import numpy as np

from emorl.arrays import Random, seed_streams
from emorl.world.khepera import N_IR, Layout


@dataclasses.dataclass(frozen=True)
class Randomisation:
    """Which of the body's numbers vary from trial to trial, and how far.

    Each range r is relative: a number is multiplied by a factor drawn uniformly from
    [1 - r, 1 + r], once per trial (per sensor for the sensor gains).
    """

    enabled: bool = False
    """Draw a body per trial; off, every trial has the MJCF's body and exact sensors."""
    mass: float = 0.10
    """Range of the robot's masses and inertias (all parts by one factor): +-10 %, about
    the spread between a Khepera I (70 g) and a loaded one."""
    wheel_friction: float = 0.20
    """Range of the tyres' sliding friction: +-20 %, worn or clean rubber, dusty floors."""
    servo_gain: float = 0.20
    """Range of the wheel servos' velocity gain (`kv`): +-20 %, motor to motor."""
    ir_gain: float = 0.10
    """Range of each IR sensor's gain: +-10 %, sensor to sensor (real Khepera sensors
    differ by colour and surface as much)."""
    light_gain: float = 0.10
    """Range of each light sensor's gain on a lamp's drop below dark: +-10 %."""

    def __post_init__(self):
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if field.type != "bool" and not (np.isfinite(value) and 0.0 <= value < 1.0):
                raise ValueError(
                    f"task.randomise.{field.name} = {value!r}: must be a range in [0, 1)"
                )


@dataclasses.dataclass(frozen=True)
class Body:
    """One trial's factors on the MJCF's numbers (all 1 without randomisation)."""

    mass: float = 1.0
    wheel_friction: float = 1.0
    servo_gain: float = 1.0
    ir_gain: tuple[float, ...] = (1.0,) * N_IR
    light_gain: tuple[float, ...] = (1.0,) * N_IR

    @property
    def exact(self) -> bool:
        """True for the MJCF's own body."""
        return self == Body()


def draw_body(config: Randomisation, seed: int) -> Body:
    """The body of the trial with this seed (the MJCF's own when randomisation is off)."""
    if not config.enabled:
        return Body()
    u = Random([seed_streams(seed)["body"]]).uniform(3 + 2 * N_IR)[0]
    factor = lambda r, x: 1.0 + r * (2.0 * x - 1.0)  # noqa: E731
    return Body(
        mass=float(factor(config.mass, u[0])),
        wheel_friction=float(factor(config.wheel_friction, u[1])),
        servo_gain=float(factor(config.servo_gain, u[2])),
        ir_gain=tuple(float(factor(config.ir_gain, x)) for x in u[3 : 3 + N_IR]),
        light_gain=tuple(float(factor(config.light_gain, x)) for x in u[3 + N_IR :]),
    )


def apply_body(body: Body, model: mj.MjModel, base: mj.MjModel, layout: Layout) -> None:
    """Give a robot's own model its body: the base model's numbers times the factors.

    Set from `base` each time, so applying a body twice is applying it once.
    """
    robot = np.flatnonzero(model.body_rootid == model.body_rootid[layout.robot_body])
    model.body_mass[robot] = base.body_mass[robot] * body.mass
    model.body_inertia[robot] = base.body_inertia[robot] * body.mass
    wheels = list(layout.wheel_geoms)
    model.geom_friction[wheels, 0] = base.geom_friction[wheels, 0] * body.wheel_friction
    actuators = list(layout.wheel_actuators)
    model.actuator_gainprm[actuators, 0] = base.actuator_gainprm[actuators, 0] * body.servo_gain
    model.actuator_biasprm[actuators, 2] = base.actuator_biasprm[actuators, 2] * body.servo_gain
