"""Sensations: the eight body readings, each in [0, 1], that feelings and emotions are made of.

Gadanho & Hallam (1998) give the robot eight feelings (Hunger, Pain, Restlessness, Temperature,
Eating, Smell, Warmth, Proximity); each is a body sensation plus a hormone (emorl.mind.emotions).
This module turns one control step's observation into the eight sensations (SPEC 5.1). Three of
them have memory, so `Sensations` is stateful:

- Pain follows the contact force up at once and decays afterwards, so a bump hurts for a while.
- Restlessness grows while the robot has stayed in one place and falls when it moves; the mind
  resets it when the selected behaviour changes (the paper's rule).
- Temperature is a slow lag of motor usage, so it says "has been using its motors a lot".

Every rate is per simulated second and every memory uses the exact exponential or linear step
for the control period, so changing `dt` changes nothing else.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields

import numpy as np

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
    """Turns each control step's observation into the eight sensations, in SENSATIONS order.

    Observation keys (numpy arrays): "energy" (1,) in [0, 1]; "contact_force" (1,) N on the
    robot body; "wheel_commands" (2,) in Khepera units; "eating" (1,) energy/s; "odour" (1,) in
    [0, 1]; "light" (8,) ambient counts; "ir" (8,) proximity counts; "odometry" (3,) x, y (m),
    yaw (rad) from the wheel encoders.
    """

    def __init__(self, cfg: SensationConfig, ranges: BodyRanges, dt: float) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be a finite number of seconds > 0, got {dt!r}")
        self.cfg = cfg
        self.ranges = ranges
        self.dt = dt
        # Exact per-step factors of the continuous-time rules, so dt changes nothing else.
        self._pain_keep = math.exp(-dt / cfg.pain_decay_time)
        self._temperature_alpha = -math.expm1(-dt / cfg.temperature_time_constant)
        self._restless_up = cfg.restlessness_growth_rate * dt
        self._restless_down = cfg.restlessness_fall_rate * dt
        self._light_span = ranges.light_dark - ranges.light_bright
        # Ring buffer of the odometry positions (as x + iy) over the stillness window, newest
        # included, and scratch space for their distances to the current position.
        self._positions = np.zeros(max(1, round(cfg.stillness_window / dt)) + 1, dtype=complex)
        self._offsets = np.zeros_like(self._positions)
        self._distances = np.zeros(len(self._positions))
        self._zeros = np.zeros(len(SENSATIONS))
        self._ones = np.ones(len(SENSATIONS))
        self.reset()

    def reset(self) -> None:
        """Forget all memory: no pain, no restlessness, cold motors, no position history."""
        self._pain = 0.0
        self._restlessness = 0.0
        self._temperature = 0.0
        self._head = 0
        self._filled = 0

    def reset_restlessness(self) -> None:
        """Called when the selected behaviour changes: the paper resets restlessness then."""
        self._restlessness = 0.0

    def _is_still(self, position: complex) -> bool:
        """True when every position over the last window lies within the stillness radius."""
        positions = self._positions
        positions[self._head] = position
        self._head = (self._head + 1) % len(positions)
        self._filled = min(self._filled + 1, len(positions))
        if self._filled < len(positions):
            return False  # Less than a whole window of history: no evidence of stillness yet.
        # The oldest position (next to be overwritten) settles the common, moving case cheaply.
        if abs(position - positions.item(self._head)) >= self.cfg.stillness_distance:
            return False
        np.subtract(positions, position, out=self._offsets)
        np.abs(self._offsets, out=self._distances)
        return self._distances.item(self._distances.argmax()) < self.cfg.stillness_distance

    def update(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        """Advance the memoryful sensations by one step; return all eight (a fresh array)."""
        cfg, ranges = self.cfg, self.ranges

        force = max(0.0, obs["contact_force"].item(0))
        pain_now = -math.expm1(-force / cfg.pain_force_scale)
        self._pain = max(pain_now, self._pain * self._pain_keep)

        odometry = obs["odometry"]
        if self._is_still(complex(odometry.item(0), odometry.item(1))):
            self._restlessness = min(1.0, self._restlessness + self._restless_up)
        else:
            self._restlessness = max(0.0, self._restlessness - self._restless_down)

        left, right = obs["wheel_commands"].tolist()
        usage = min(1.0, 0.5 * (abs(left) + abs(right)) / ranges.full_speed)
        self._temperature += self._temperature_alpha * (usage - self._temperature)

        brightest = min(obs["light"].tolist())
        s = np.array(
            (
                1.0 - obs["energy"].item(0),
                self._pain,
                self._restlessness,
                self._temperature,
                obs["eating"].item(0) / ranges.max_eating_rate,
                obs["odour"].item(0),
                (ranges.light_dark - brightest) / self._light_span,
                max(obs["ir"].tolist()) / ranges.ir_max,
            )
        )
        np.maximum(s, self._zeros, out=s)
        np.minimum(s, self._ones, out=s)
        return s
