"""The three hand-designed behaviours of the paper, on the raw sensor readings.

Each behaviour maps the robot's IR and light counts to wheel commands. They are
deliberately simple and imperfect (SPEC 5.3): avoidance stays still when
nothing is near, seeking stays still when no light is seen, and wall
following can crash. The learner's job is to coordinate them.

Sensor geometry (the heading of each sensor in the robot frame) comes from the
MJCF, so moving a sensor in `khepera.xml` moves it here too. `Behaviours` runs B robots at
once, each with its own config and its own behaviour in force.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any, Literal

import numpy as np

from emorl.arrays import move, namespace, per_robot
from emorl.world.sensing import light_level

BEHAVIOURS = ("avoid", "seek", "wall")
"""Avoid obstacles, seek light, follow walls: the order of the learner's outputs. A behaviour
is named by its string everywhere and numbered by its place here."""
BehaviourName = Literal[BEHAVIOURS]
AVOID, SEEK, WALL = (BEHAVIOURS.index(name) for name in BEHAVIOURS)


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
    avoid_ahead: float = np.pi / 2
    """Half-angle (rad) of the cone, about the heading, in which an obstacle counts as
    ahead: avoidance turns on the spot from it; outside, it drives away from it."""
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
    wall_corner_turn: float = 0.8
    """Turn rate (fraction of full speed) on the spot at a corner, away from the wall."""
    wall_search_speed: float = 1.0
    """Fraction of full speed straight ahead while no wall is sensed, to find one."""

    def __post_init__(self):
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f"behaviours.{field.name} = {value!r}: must be finite and >= 0")


class Behaviours:
    """The behaviours of B robots as functions of their observations: (B, 2) wheel commands."""

    def __init__(
        self,
        configs: Sequence[BehaviourConfig],
        sensor_angles: np.ndarray,
        full_speed: float,
        ir_max: float,
        light_dark: float,
        light_bright: float,
    ):
        for field in dataclasses.fields(BehaviourConfig):
            setattr(self, field.name, per_robot(configs, field.name))
        angles = np.asarray(sensor_angles, dtype=np.float64)
        self.cos, self.sin = np.cos(angles), np.sin(angles)
        self.left = np.flatnonzero(self.sin > 1e-6)
        self.right = np.flatnonzero(self.sin < -1e-6)
        self.front = np.flatnonzero(self.cos > np.abs(self.sin))
        self.full, self.ir_max = full_speed, ir_max
        self.dark, self.bright = light_dark, light_bright
        self.device: Any = None

    def to(self, xp: Any, device: Any = None) -> Behaviours:
        """Run on another array namespace's device (torch): the parameters move there."""
        move(self, xp, device)
        self.device = device
        return self

    def light_seen(self, light: Any) -> Any:
        """(B,) a lit lamp is in view of some sensor."""
        xp = namespace(light)
        return xp.max(light_level(light, self.dark, self.bright), axis=-1) >= self.light_level

    def obstacle_seen(self, ir: Any) -> Any:
        """(B,) something is within IR range."""
        xp = namespace(ir)
        return xp.max(ir, axis=-1) >= self.obstacle_counts

    def act(self, behaviour: Any, obs: Mapping[str, Any]) -> Any:
        """(B, 2) wheel commands of each robot's behaviour (B,) for its observation.

        Each behaviour gives a forward speed and a turn rate, as fractions of full speed;
        only the behaviours some robot runs are evaluated.
        """
        xp = namespace(obs["ir"])
        forward = turn = xp.zeros(behaviour.shape[0], dtype=xp.float64, device=self.device)
        for index, name in enumerate(BEHAVIOURS):
            robots = behaviour == index
            if xp.any(robots):
                go, steer = getattr(self, name)(obs)
                forward, turn = xp.where(robots, go, forward), xp.where(robots, steer, turn)
        return self.drive(forward, turn)

    def drive(self, forward: Any, turn: Any) -> Any:
        """(B, 2) left, right wheel commands from forward and turn, fractions of full speed:
        scaled down together where their sum would exceed full speed."""
        xp = namespace(forward)
        scale = xp.maximum(xp.abs(forward) + xp.abs(turn), 1.0)
        return xp.stack([forward - turn, forward + turn], axis=-1) * (self.full / scale)[:, None]

    def _bearing(self, weight: Any) -> Any:
        """(B,) direction (rad, robot frame) of the sensors' readings, weighted."""
        xp = namespace(weight)
        return xp.atan2(xp.sum(weight * self.sin, axis=-1), xp.sum(weight * self.cos, axis=-1))

    def avoid(self, obs: Mapping[str, Any]) -> tuple[Any, Any]:
        """Turn away from the nearest obstacle and move away; still if none is sensed.

        With the obstacle in front the robot turns on the spot toward the freer side; once
        it is behind, the robot drives away from it, still steering away.
        """
        xp, ir = namespace(obs["ir"]), obs["ir"]
        bearing = self._bearing(ir / self.ir_max)  # where the obstacles are
        ahead = xp.abs(bearing) < self.avoid_ahead
        away = xp.atan2(-xp.sin(bearing), -xp.cos(bearing))
        seen = self.obstacle_seen(ir)
        forward = xp.where(seen & ~ahead, self.avoid_speed, 0.0)
        turn = xp.where(ahead, -xp.copysign(self.avoid_turn, bearing), self.avoid_turn * away)
        return forward, xp.where(seen, turn, 0.0)

    def seek(self, obs: Mapping[str, Any]) -> tuple[Any, Any]:
        """Steer toward the brightest light, slowing near it; still if no light is seen."""
        xp, light, ir = namespace(obs["ir"]), obs["light"], obs["ir"]
        bearing = self._bearing(light_level(light, self.dark, self.bright))
        closing = xp.maximum(1.0 - xp.max(ir, axis=-1) / self.ir_max, self.seek_slowest)
        forward = self.seek_speed * closing * xp.clip(xp.cos(bearing), 0.0, None)
        seen = self.light_seen(light)
        return xp.where(seen, forward, 0.0), xp.where(seen, self.seek_turn * bearing, 0.0)

    def wall(self, obs: Mapping[str, Any]) -> tuple[Any, Any]:
        """Straight ahead until a wall is found, then keep it at a set distance."""
        xp, ir = namespace(obs["ir"]), obs["ir"]
        left = xp.max(xp.take(ir, self.left, axis=1), axis=1)
        right = xp.max(xp.take(ir, self.right, axis=1), axis=1)
        corner = xp.max(xp.take(ir, self.front, axis=1), axis=1) > self.wall_front_counts
        side = xp.where(left >= right, 1.0, -1.0)  # follow the wall on the nearer side
        error = xp.where(side > 0.0, left, right) - self.wall_counts
        # At a corner, turn away on the spot; along a wall, steer to hold the distance.
        turn = xp.where(corner, -side * self.wall_corner_turn, -side * self.wall_gain * error)
        seen = self.obstacle_seen(ir)
        forward = xp.where(seen, xp.where(corner, 0.0, self.wall_speed), self.wall_search_speed)
        return forward, xp.where(seen, turn, 0.0)
