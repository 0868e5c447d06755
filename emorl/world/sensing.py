"""The Khepera's senses: IR proximity counts and ambient light counts, for B robots at once.

Both read their tables, apertures and noise levels from the compiled MJCF (`<custom>`), so
a user recalibrates a sensor by editing `assets/khepera.xml`. MuJoCo has no light sensor:
light is an emitted-light proxy computed from the lamps' MJCF lights (attenuation, the
sensor's field of view, and the lamps' soft shadows cast by the walls), or, for comparison,
the Khepera Simulator's own formula. Noise comes in as uniform numbers in [0, 1) drawn by
the caller from each robot's own stream, so the models themselves are plain functions of
their inputs.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np

from emorl.arrays import bilinear, interp, namespace
from emorl.world.khepera import Arena

LightModelName = Literal["proxy", "khepera-simulator"]
LIGHT_MODELS: tuple[str, ...] = LightModelName.__args__


def symmetric(noise: Any, u: Any) -> Any:
    """Uniform noise in [-noise, noise) from uniform numbers u in [0, 1)."""
    return noise * (2.0 * u - 1.0)


def light_level(counts: Any, dark: float, bright: float) -> Any:
    """Light counts as a level: 0 in the dark .. 1 at the brightest (lower counts are brighter)."""
    xp = namespace(counts)
    return xp.clip((dark - counts) / (dark - bright), 0.0, 1.0)


def motor_usage(commands: Any, full_speed: float) -> Any:
    """(B,) how hard each robot's motors run: its two wheel commands' mean magnitude as a
    fraction of full speed. It drains the robot's energy (the task) and warms it (its
    temperature sensation)."""
    xp = namespace(commands)
    return xp.sum(xp.abs(commands), axis=-1) / 2.0 / full_speed


class InfraRed:
    """IR rays -> Khepera IR counts (0..1023, more = nearer).

    Each sensor casts a fan of rays (`ir_ray_angles`). A ray that hits something at
    distance d, at angle a from the sensor's axis, reads the head-on table at d cos(a), the
    distance along the axis, times its Lambertian factor (`Layout.ir_incidence`: the cosine
    of its incidence relative to a head-on wall's); the sensor reads the weighted sum of its
    rays. A flat wall head on reads the table on every ray, so the sensor reads the table; a
    wall at incidence phi reads about cos(phi) of that, mostly through the centre ray; an
    object off the axis is seen by the side rays that reach it.
    """

    def __init__(self, arena: Arena):
        self.distance = arena.numeric("ir_table_distance")
        self.counts = arena.numeric("ir_table_counts")
        self.along_axis = np.cos(np.radians(arena.numeric("ir_ray_angles")))
        """(K,) cosine of each ray's angle from its sensor's axis."""
        self.weights = arena.numeric("ir_ray_weights")
        self.noise = arena.scalar("ir_noise")
        self.floor = arena.scalar("ir_noise_floor")
        """Readings below floor + 1 count are replaced by uniform noise 0 .. floor."""
        self.max_counts = float(self.counts.max())
        self.range = float(self.distance[-1])

    def clean(self, ranges: Any, incidence: Any) -> Any:
        """(B, 8) noise-free counts from (B, 8, K) ray distances and incidence cosines."""
        xp = namespace(ranges)
        ranges = xp.where(ranges < 0.0, self.range, ranges)  # no hit: out of range
        counts = interp(ranges * self.along_axis, self.distance, self.counts) * incidence
        return xp.sum(counts * self.weights, axis=-1)

    def read(self, ranges: Any, incidence: Any, u_gain: Any, u_floor: Any, gain: Any = None) -> Any:
        """Counts as the robot reads them: +-noise, and uniform floor noise near zero.

        `gain` (B, 8) scales each sensor (a randomised body's sensors differ)."""
        xp = namespace(ranges)
        clean = self.clean(ranges, incidence)
        if gain is not None:
            clean = clean * gain
        counts = clean * (1.0 + symmetric(self.noise, u_gain))
        floor_noise = xp.floor(u_floor * (self.floor + 1.0))
        counts = xp.where(counts < self.floor + 1.0, floor_noise, xp.round(counts))
        return xp.clip(counts, 0.0, self.max_counts)


class Light:
    """Ambient light counts of the eight sensors (about 500 dark .. 50 brightest).

    Each lit lamp lowers a sensor's reading from dark by a drop: its on-axis drop at that
    distance times the field of view's factor, cos(1.5 theta) within 60 deg of the axis
    (`light_field_of_view`), times the share of the lamp in view (its shadows). On axis the
    proxy's drop is dark minus the table's counts at the lamp's irradiance (intensity /
    attenuation, from the MJCF light); the Khepera Simulator's is linear in distance.
    `contributions()` gives each lamp's drop at each sensor, so the task can tell which lamp
    lights the rear sensors (eating needs the back to that lamp).
    """

    def __init__(self, arena: Arena, mode: LightModelName = "proxy"):
        if mode not in LIGHT_MODELS:
            raise ValueError(f"light model {mode!r} unknown; use one of {', '.join(LIGHT_MODELS)}")
        self.mode = mode
        self.table_irradiance = arena.numeric("light_table_irradiance")
        self.table_counts = arena.numeric("light_table_counts")
        self.noise = arena.scalar("light_noise")
        half_angle, self.angle_factor = arena.numeric("light_field_of_view")
        self.cos_half_angle = float(np.cos(np.radians(half_angle)))
        sim = arena.numeric("light_simulator")
        self.sim_range, self.sim_depth = float(sim[0]), float(sim[1])
        if mode == "proxy":
            self.dark, self.bright = float(self.table_counts[0]), float(self.table_counts[-1])
        else:
            self.dark, self.bright = float(sim[2]), float(sim[3])
        self.lamps = arena.lamp_positions()
        """(L, 3) where each lamp's light is."""
        intensity, attenuation = arena.lamp_intensity(), arena.lamp_attenuation()
        self.intensity = intensity[:, None]
        """(L, 1) each lamp's intensity, for (lamps, sensors) arrays."""
        self.a0, self.a1, self.a2 = (attenuation[:, k, None] for k in range(3))
        """(L, 1) each lamp's constant, linear and quadratic attenuation."""
        self.shadows = arena.shadows

    def contributions(self, positions: Any, axes: Any, lit: Any) -> Any:
        """(B, L, 8) each lit lamp's drop in counts at each sensor (see the class).

        positions, axes: (B, 8, 3) the sensors' world frames; lit: (B, L).
        """
        xp = namespace(positions)
        # Sensor -> lamp, component by component: (B, L, 8) each.
        dx, dy, dz = (self.lamps[None, :, k, None] - positions[:, None, :, k] for k in range(3))
        distance = xp.sqrt(dx * dx + dy * dy + dz * dz)
        ax, ay, az = (axes[:, None, :, k] for k in range(3))
        cosine = xp.clip((ax * dx + ay * dy + az * dz) / distance, -1.0, 1.0)
        in_view = lit[:, :, None] & (cosine > self.cos_half_angle)
        angle_factor = xp.cos(self.angle_factor * xp.acos(cosine))
        if self.mode == "khepera-simulator":
            near = xp.clip(self.sim_range - distance, 0.0, None)
            return xp.where(in_view, angle_factor * near / self.sim_range * self.sim_depth, 0.0)
        shadows = self.shadows
        visible = bilinear(
            shadows.visible, shadows.origin, shadows.spacing, positions[..., 0], positions[..., 1]
        )
        visible = xp.permute_dims(visible, (1, 0, 2))  # (L, B, 8) -> (B, L, 8)
        irradiance = self.intensity / (self.a0 + (self.a1 + self.a2 * distance) * distance)
        drop = self.dark - interp(irradiance, self.table_irradiance, self.table_counts)
        return xp.where(in_view, drop * angle_factor * visible, 0.0)

    def counts(self, signal: Any) -> Any:
        """Noise-free counts from the drops summed over lamps (per sensor)."""
        xp = namespace(signal)
        return xp.clip(self.dark - signal, self.bright, self.dark)

    def level(self, counts: Any) -> Any:
        """Counts as levels, 0 dark .. 1 brightest."""
        return light_level(counts, self.dark, self.bright)

    def read(self, signal: Any, u_gain: Any) -> Any:
        """Counts as the robot reads them, with multiplicative noise."""
        xp = namespace(signal)
        noisy = self.counts(signal) * (1.0 + symmetric(self.noise, u_gain))
        return xp.clip(xp.round(noisy), self.bright, self.dark)
