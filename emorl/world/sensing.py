"""The Khepera's senses: IR proximity counts and ambient light counts, for B robots at once.

Both read their tables and noise levels from the compiled MJCF (`<custom>`), so a user
recalibrates a sensor by editing `assets/khepera.xml`. MuJoCo has no light sensor: light is
an emitted-light proxy computed from the lamps' MJCF lights (cosine law, attenuation, and
the lamps' shadows cast by the walls), or, for comparison, the Khepera Simulator's own
formula. Noise comes in as uniform numbers in [0, 1) drawn by the caller from each robot's
own stream, so the models themselves are plain functions of their inputs.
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


class InfraRed:
    """Rangefinder distances -> Khepera IR counts (0..1023, more = nearer)."""

    def __init__(self, arena: Arena):
        self.distance = arena.numeric("ir_table_distance")
        self.counts = arena.numeric("ir_table_counts")
        self.weights = arena.numeric("ir_ray_weights")
        self.noise = arena.scalar("ir_noise")
        self.floor = arena.scalar("ir_noise_floor")
        """Readings below floor + 1 count are replaced by uniform noise 0 .. floor."""
        self.max_counts = float(self.counts.max())
        self.range = float(self.distance[-1])

    def clean(self, ranges: Any) -> Any:
        """(B, 8) noise-free counts of each sensor from its (B, 8, rays) ray distances."""
        xp = namespace(ranges)
        ranges = xp.where(ranges < 0.0, self.range, ranges)  # no hit: out of range
        return xp.sum(interp(ranges, self.distance, self.counts) * self.weights, axis=-1)

    def read(self, ranges: Any, u_gain: Any, u_floor: Any) -> Any:
        """Counts as the robot reads them: +-noise, and uniform floor noise near zero."""
        xp = namespace(ranges)
        counts = self.clean(ranges) * (1.0 + symmetric(self.noise, u_gain))
        floor_noise = xp.floor(u_floor * (self.floor + 1.0))
        counts = xp.where(counts < self.floor + 1.0, floor_noise, xp.round(counts))
        return xp.clip(counts, 0.0, self.max_counts)


class Light:
    """Ambient light counts of the eight sensors (about 500 dark .. 50 brightest).

    `contributions()` gives each lamp's share of each sensor's signal, so the task can tell
    which lamp lights the rear sensors (eating needs the back to that lamp).
    """

    def __init__(self, arena: Arena, mode: LightModelName = "proxy"):
        if mode not in LIGHT_MODELS:
            raise ValueError(f"light model {mode!r} unknown; use one of {', '.join(LIGHT_MODELS)}")
        self.mode = mode
        self.table_irradiance = arena.numeric("light_table_irradiance")
        self.table_counts = arena.numeric("light_table_counts")
        self.noise = arena.scalar("light_noise")
        sim = arena.numeric("light_simulator")
        self.sim_range, half_angle, self.sim_factor, self.sim_depth = (float(v) for v in sim[:4])
        self.sim_cos_limit = float(np.cos(np.radians(half_angle)))
        if mode == "proxy":
            self.dark, self.bright = float(self.table_counts[0]), float(self.table_counts[-1])
        else:
            self.dark, self.bright = float(sim[4]), float(sim[5])
        self.lamps = arena.lamp_positions()
        """(L, 3) where each lamp's light is."""
        intensity, attenuation = arena.lamp_intensity(), arena.lamp_attenuation()
        self.intensity = intensity[:, None]
        """(L, 1) each lamp's intensity, for (lamps, sensors) arrays."""
        self.a0, self.a1, self.a2 = (attenuation[:, k, None] for k in range(3))
        """(L, 1) each lamp's constant, linear and quadratic attenuation."""
        self.shadows = arena.shadows

    def contributions(self, positions: Any, axes: Any, lit: Any) -> Any:
        """(B, L, 8) each lit lamp's share of each sensor's signal, before the table.

        positions, axes: (B, 8, 3) the sensors' world frames; lit: (B, L). In proxy mode
        this is irradiance, intensity * cos(angle) * visibility / attenuation; in
        khepera-simulator mode, the count drop the Khepera Simulator subtracts from dark.
        """
        xp = namespace(positions)
        # Sensor -> lamp, component by component: (B, L, 8) each.
        dx, dy, dz = (self.lamps[None, :, k, None] - positions[:, None, :, k] for k in range(3))
        distance = xp.sqrt(dx * dx + dy * dy + dz * dz)
        ax, ay, az = (axes[:, None, :, k] for k in range(3))
        cosine = (ax * dx + ay * dy + az * dz) / distance
        lit = lit[:, :, None]
        if self.mode == "khepera-simulator":
            seen = lit & (distance < self.sim_range) & (cosine > self.sim_cos_limit)
            theta = xp.acos(xp.clip(cosine, -1.0, 1.0))
            drop = xp.cos(self.sim_factor * theta) * (self.sim_range - distance)
            return xp.where(seen, drop / self.sim_range * self.sim_depth, 0.0)
        shadows = self.shadows
        visible = bilinear(
            shadows.visible, shadows.origin, shadows.spacing, positions[..., 0], positions[..., 1]
        )
        visible = xp.permute_dims(visible, (1, 0, 2))  # (L, B, 8) -> (B, L, 8)
        attenuation = self.a0 + (self.a1 + self.a2 * distance) * distance
        irradiance = self.intensity * xp.clip(cosine, 0.0, None) * visible / attenuation
        return xp.where(lit, irradiance, 0.0)

    def counts(self, signal: Any) -> Any:
        """Noise-free counts from a signal summed over lamps (per sensor)."""
        xp = namespace(signal)
        if self.mode == "khepera-simulator":
            return xp.clip(self.dark - signal, self.bright, None)
        return interp(signal, self.table_irradiance, self.table_counts)

    def level(self, counts: Any) -> Any:
        """Counts as levels, 0 dark .. 1 brightest."""
        return light_level(counts, self.dark, self.bright)

    def read(self, signal: Any, u_gain: Any) -> Any:
        """Counts as the robot reads them, with multiplicative noise."""
        xp = namespace(signal)
        noisy = self.counts(signal) * (1.0 + symmetric(self.noise, u_gain))
        return xp.clip(xp.round(noisy), self.bright, self.dark)
