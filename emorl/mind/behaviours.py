"""The three hand-designed behaviours of the paper, on the raw sensor readings.

Each behaviour maps the robot's IR and light counts to wheel commands. They are
deliberately simple and imperfect (SPEC 5.3): avoidance stays still when
nothing is near, seeking stays still when no light is seen, and wall
following can crash. The learner's job is to coordinate them.

Sensor geometry (the heading of each sensor in the robot frame) comes from the
MJCF, so moving a sensor in `khepera.xml` moves it here too.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import numpy as np

BEHAVIOURS = ("avoid", "seek", "wall")
"""Avoid obstacles, seek light, follow walls: the order of the learner's outputs."""


@dataclasses.dataclass(frozen=True)
class BehaviourConfig:
    """Gains and thresholds of the three behaviours (our calibration)."""

    obstacle_counts: float = 80.0
    """IR counts above which an obstacle is 'detected' (about 45 mm): well above the
    0..6 noise floor so that empty space reads as nothing."""
    avoid_speed: float = 0.5
    """Fraction of full speed used to move away from an obstacle behind: unhurried, so a
    robot that has just bumped a lamp stays in its light (and eats) for a while."""
    avoid_turn: float = 1.0
    """Turn rate (fraction of full speed) when turning away from an obstacle ahead, and
    the steering gain (per radian) when moving away from one behind."""
    light_level: float = 0.1
    """Light level (0 dark .. 1 brightest) above which a lamp counts as seen: twice the
    +-5 % light noise at dark, so noise alone never looks like a lamp."""
    seek_speed: float = 1.0
    """Fraction of full speed when the light is straight ahead."""
    seek_turn: float = 1.2
    """Turn gain (fraction of full speed per radian of bearing) toward the light."""
    seek_slowest: float = 0.15
    """Fraction of `seek_speed` left when the IR says the lamp is touching: the robot
    slows as it closes in, so a seek ends in a gentle bump (a hard hit hurts, and the fear
    would hide the reward of the food the bump releases)."""
    wall_counts: float = 400.0
    """IR counts of the side sensor to hold while following a wall (about 37 mm)."""
    wall_gain: float = 0.002
    """Turn per count of error from `wall_counts` (fraction of full speed)."""
    wall_front_counts: float = 300.0
    """Front IR counts at which wall following turns away on the spot (a corner)."""
    wall_speed: float = 0.8
    """Fraction of full speed while following a wall."""

    def __post_init__(self):
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f"behaviours.{field.name} = {value!r}: must be finite and >= 0")


class Behaviours:
    """The behaviours as functions of one observation, returning (left, right) commands."""

    def __init__(
        self,
        cfg: BehaviourConfig,
        sensor_angles: np.ndarray,
        full_speed: float,
        ir_max: float,
        light_dark: float,
        light_bright: float,
    ):
        self.cfg = cfg
        self.angles = np.asarray(sensor_angles, dtype=np.float64)
        self.cos, self.sin = np.cos(self.angles), np.sin(self.angles)
        self.full = full_speed
        self.ir_max = ir_max
        self.dark, self.bright = light_dark, light_bright
        left = self.sin > 1e-6
        right = self.sin < -1e-6
        front = self.cos > np.abs(self.sin)
        self.left, self.right, self.front = left, right, front
        self.n = len(BEHAVIOURS)

    def light_level(self, light: np.ndarray) -> np.ndarray:
        """Light counts as levels, 0 dark .. 1 brightest.

        min(max()) is np.clip's result for these finite counts, at half its cost.
        """
        level = (self.dark - light) / (self.dark - self.bright)
        return np.minimum(np.maximum(level, 0.0), 1.0)

    def light_seen(self, light: np.ndarray) -> bool:
        """A lit lamp is in view of some sensor."""
        return max(self.light_level(light).tolist()) >= self.cfg.light_level

    def obstacle_seen(self, ir: np.ndarray) -> bool:
        """Something is within IR range."""
        return max(ir.tolist()) >= self.cfg.obstacle_counts  # max of 8 floats: cheaper in Python

    def act(self, behaviour: int, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        """Wheel commands of one behaviour for the current observation."""
        if behaviour == 0:
            return self.avoid(obs["ir"])
        if behaviour == 1:
            return self.seek(obs["light"], obs["ir"])
        return self.wall(obs["ir"])

    def _drive(self, forward: float, turn: float) -> np.ndarray:
        """(left, right) from forward and turn, both as fractions of full speed."""
        scale = max(1.0, abs(forward) + abs(turn))
        return np.array([forward - turn, forward + turn]) * (self.full / scale)

    def avoid(self, ir: np.ndarray) -> np.ndarray:
        """Turn away from the nearest obstacle and move away; still if none is sensed.

        With the obstacle in front the robot turns on the spot toward the freer side;
        once it is behind, the robot drives away from it, still steering away.
        """
        cfg = self.cfg
        if not self.obstacle_seen(ir):
            return np.zeros(2)
        weight = ir / self.ir_max
        bearing = np.arctan2(weight @ self.sin, weight @ self.cos)  # where the obstacles are
        if abs(bearing) < np.pi / 2:
            return self._drive(0.0, -np.copysign(cfg.avoid_turn, bearing))
        away = np.arctan2(-np.sin(bearing), -np.cos(bearing))
        return self._drive(cfg.avoid_speed, cfg.avoid_turn * away)

    def seek(self, light: np.ndarray, ir: np.ndarray) -> np.ndarray:
        """Steer toward the brightest light, slowing near it; still if no light is seen."""
        cfg = self.cfg
        level = self.light_level(light)
        if max(level.tolist()) < cfg.light_level:
            return np.zeros(2)
        bearing = np.arctan2(level @ self.sin, level @ self.cos)
        closing = max(cfg.seek_slowest, 1.0 - max(ir.tolist()) / self.ir_max)
        forward = cfg.seek_speed * closing * max(0.0, np.cos(bearing))
        return self._drive(forward, cfg.seek_turn * bearing)

    def wall(self, ir: np.ndarray) -> np.ndarray:
        """Full speed ahead until a wall is found, then keep it at a set distance."""
        cfg = self.cfg
        if not self.obstacle_seen(ir):
            return np.array([self.full, self.full])
        left, right = ir[self.left].max(), ir[self.right].max()
        side = 1.0 if left >= right else -1.0  # follow the wall on the nearer side
        if ir[self.front].max() > cfg.wall_front_counts:
            return self._drive(0.0, -side * cfg.wall_speed)  # corner: turn away on the spot
        error = (left if side > 0 else right) - cfg.wall_counts
        return self._drive(cfg.wall_speed, -side * cfg.wall_gain * error)
