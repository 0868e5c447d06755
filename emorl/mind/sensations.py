"""Sensations: the eight body readings, each in [0, 1], that feelings and emotions are made of.

Gadanho & Hallam (1998) give the robot eight feelings (Hunger, Pain, Restlessness, Temperature,
Eating, Smell, Warmth, Proximity); each is a body sensation plus a hormone (emorl.mind.emotions).
This module turns one control step's observations of B robots into their eight sensations
(SPEC 5.1), each robot with its own config. Three of them have memory, so `Sensations` is
stateful:

- Pain follows the contact force up at once and decays afterwards, so a bump hurts for a while.
- Restlessness grows while the robot has stayed in one place and falls when it moves; the mind
  resets it when the selected behaviour changes (the paper's rule).
- Temperature is a slow lag of motor usage, so it says "has been using its motors a lot".

Every rate is per simulated second and every memory uses the exact exponential or linear step
for the control period, so changing `dt` changes nothing else.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from emorl.arrays import NUMPY, Array, move, namespace, per_robot, shared
from emorl.world.sensing import light_level, motor_usage

SENSATIONS: tuple[str, ...] = (
    "hunger",
    "pain",
    "restlessness",
    "temperature",
    "eating",
    "smell",
    "warmth",
    "proximity",
)
"""Names of the sensations (and of the feelings and hormones) in the order used everywhere."""


def _check_positive(name: str, value: float, unit: str = "") -> None:
    """Raise a one-line ValueError unless value is a finite number above zero."""
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be a finite number > 0{unit}, got {value!r}")


@dataclass(frozen=True)
class SensationConfig:
    """How the body's readings become the memoryful sensations (pain, restlessness, temperature).

    The paper gives the feelings but no numbers; these are our calibration (SPEC 5.1).
    """

    pain_force_scale: float = 0.2
    """Contact force (N) at which pain reaches 1 - 1/e = 0.63; pain = 1 - exp(-force / scale),
    so it saturates at 1 for hard hits. An estimate until bump forces are measured in the task:
    a 0.07 kg Khepera stopped from 40-80 mm/s within one or two 20 ms steps pushes about
    0.1-0.3 N, so 0.2 N makes a real bump hurt (pain 0.4-0.8, enough for fear) while a graze
    of a few hundredths of a newton barely registers. The force is the task's total normal
    force on the robot body from walls and lamps, floor support excluded."""

    pain_decay_time: float = 0.5
    """Time constant (s) with which pain fades once the force is gone (SPEC: about 0.5 s):
    long enough that a bump lasting one control step is still felt for several steps, short
    enough that it is gone well before the robot could bump again."""

    restlessness_growth_rate: float = 0.1
    """Rise (per second) of restlessness while the robot is still (SPEC: about 0.1/s). From zero
    it takes about 8 s of stillness, on top of the stillness window, before anger takes over,
    which is long next to a behaviour's reaction time but short next to a lifetime."""

    restlessness_fall_rate: float = 0.5
    """Fall (per second) of restlessness while the robot moves. Five times the growth rate, so
    2 s of real movement clears even full restlessness: moving away is the cure the paper names
    ("will persist for as long as the robot does not move away")."""

    stillness_window: float = 2.0
    """Length (s) of the odometry history that decides whether the robot is still (SPEC: 2 s):
    long enough that a robot jiggling on the spot (stalled, turning in place) counts as still,
    short next to the 8 s of restlessness it then takes to become angry."""

    stillness_distance: float = 0.010
    """Radius (m) the robot must leave within the window to count as moving (SPEC: 10 mm, about
    a fifth of the body's diameter). Spinning in place does not move the odometry's x, y."""

    temperature_time_constant: float = 5.0
    """Time constant (s) of the first-order lag from motor usage to temperature (SPEC: about
    5 s), so temperature says "has been using its motors a lot lately", not "is moving now"."""

    def __post_init__(self) -> None:
        _check_positive("pain_force_scale", self.pain_force_scale, " N")
        _check_positive("pain_decay_time", self.pain_decay_time, " s")
        _check_positive("restlessness_growth_rate", self.restlessness_growth_rate, " per s")
        _check_positive("restlessness_fall_rate", self.restlessness_fall_rate, " per s")
        _check_positive("stillness_window", self.stillness_window, " s")
        _check_positive("stillness_distance", self.stillness_distance, " m")
        _check_positive("temperature_time_constant", self.temperature_time_constant, " s")


@dataclass(frozen=True)
class BodyRanges:
    """The ranges of the body's readings, given by the task from the compiled robot model.

    No defaults on purpose: they belong to the body (MJCF custom fields and the task's food
    dynamics), and a default here could silently disagree with a retuned body. For the stock
    Khepera they are ir_max=1023, light_dark=500, light_bright=50, max_eating_rate=0.08 and
    full_speed=10 (SPEC 2 and 4).
    """

    ir_max: float
    """Largest IR proximity count (1023 for the Khepera's 10-bit reading); proximity is the
    largest count divided by it."""

    light_dark: float
    """Ambient light count in the dark (about 500); warmth is 0 at this count."""

    light_bright: float
    """Ambient light count at the brightest (about 50, touching a lit lamp); warmth is 1 at
    this count. Lower counts mean brighter, so it must be below light_dark."""

    max_eating_rate: float
    """Largest eating rate (energy per second, 0.08 in SPEC 4); the eating sensation is the
    current rate divided by it."""

    full_speed: float
    """Full wheel speed in Khepera command units (10); motor usage is the mean absolute wheel
    command divided by it."""

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{f.name} must be a finite number >= 0, got {value!r}")
        for name in ("ir_max", "max_eating_rate", "full_speed"):
            _check_positive(name, getattr(self, name))
        if not self.light_bright < self.light_dark:
            raise ValueError(
                f"light_bright must be below light_dark (lower counts are brighter), got "
                f"light_bright={self.light_bright!r}, light_dark={self.light_dark!r}"
            )


class Sensations:
    """Turns each control step's observations of B robots into their sensations, (B, 8) in
    SENSATIONS order.

    Observation keys, arrays over the B robots: "energy" (B,) in [0, 1]; "contact_force" (B,)
    N on the robot body; "wheel_commands" (B, 2) in Khepera units; "eating" (B,) energy/s;
    "odour" (B,) in [0, 1]; "light" (B, 8) ambient counts; "ir" (B, 8) proximity counts;
    "odometry" (B, 3) x, y (m), yaw (rad) from the wheel encoders.
    """

    def __init__(
        self, configs: Sequence[SensationConfig], ranges: Sequence[BodyRanges], dt: float
    ) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be a finite number of seconds > 0, got {dt!r}")
        self.dt = dt
        # Exact per-step factors of the continuous-time rules, so dt changes nothing else.
        self.pain_keep = np.exp(-dt / per_robot(configs, "pain_decay_time"))
        self.pain_scale = per_robot(configs, "pain_force_scale")
        self.temperature_alpha = -np.expm1(-dt / per_robot(configs, "temperature_time_constant"))
        self.restless_up = per_robot(configs, "restlessness_growth_rate") * dt
        self.restless_down = per_robot(configs, "restlessness_fall_rate") * dt
        self.stillness_distance = per_robot(configs, "stillness_distance")
        for name in ("ir_max", "light_dark", "light_bright", "max_eating_rate", "full_speed"):
            setattr(self, name, per_robot(ranges, name))
        window = max(1, round(shared(configs, "stillness_window") / dt)) + 1
        self.history_x = np.zeros((len(configs), window))
        self.history_y = np.zeros((len(configs), window))
        """(B, W) the odometry positions over the stillness window, newest included."""
        self.xp, self.device = NUMPY, None
        self.reset()

    def to(self, xp: Any, device: Any = None) -> Sensations:
        """Run on another array namespace's device (torch): the state moves there."""
        move(self, xp, device)
        self.xp, self.device = xp, device
        return self

    def reset(self) -> None:
        """Forget all memory: no pain, no restlessness, cold motors, no position history."""
        n, xp = self.history_x.shape[0], self.xp
        zeros = lambda: xp.zeros(n, dtype=xp.float64, device=self.device)  # noqa: E731
        self.pain, self.restlessness, self.temperature = zeros(), zeros(), zeros()
        self.head, self.filled = 0, 0

    def reset_restlessness(self, robots) -> None:
        """The paper resets restlessness when the selected behaviour changes: (B,) mask."""
        self.restlessness = self.xp.where(robots, 0.0, self.restlessness)

    def is_still(self, x, y) -> Array:
        """(B,) whether every position over the last window lies within the stillness radius
        of the current one (x, y), (B,) each; False until a whole window of history exists."""
        xp = namespace(x)
        window = self.history_x.shape[1]
        self.history_x[:, self.head], self.history_y[:, self.head] = x, y
        self.head = (self.head + 1) % window
        self.filled = min(self.filled + 1, window)
        if self.filled < window:
            return xp.zeros(x.shape[0], dtype=xp.bool, device=self.device)
        dx, dy = self.history_x - x[:, None], self.history_y - y[:, None]
        farthest = xp.max(dx * dx + dy * dy, axis=1)  # squared distances: no square roots
        return farthest < self.stillness_distance * self.stillness_distance

    def update(self, obs: Mapping[str, Array]) -> Array:
        """Advance the memoryful sensations by one step; return all eight, (B, 8)."""
        xp = namespace(obs["energy"])
        force = xp.clip(obs["contact_force"], 0.0, None)
        self.pain = xp.maximum(-xp.expm1(-force / self.pain_scale), self.pain * self.pain_keep)

        still = self.is_still(obs["odometry"][:, 0], obs["odometry"][:, 1])
        self.restlessness = xp.where(
            still,
            xp.minimum(self.restlessness + self.restless_up, 1.0),
            xp.maximum(self.restlessness - self.restless_down, 0.0),
        )

        usage = xp.minimum(motor_usage(obs["wheel_commands"], self.full_speed), 1.0)
        self.temperature = self.temperature + self.temperature_alpha * (usage - self.temperature)

        brightest = xp.min(obs["light"], axis=-1)
        s = xp.stack(
            [
                1.0 - obs["energy"],
                self.pain,
                self.restlessness,
                self.temperature,
                obs["eating"] / self.max_eating_rate,
                obs["odour"],
                light_level(brightest, self.light_dark, self.light_bright),
                xp.max(obs["ir"], axis=-1) / self.ir_max,
            ],
            axis=-1,
        )
        return xp.clip(s, 0.0, 1.0)
