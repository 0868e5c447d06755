"""The Khepera's senses: IR proximity counts and ambient light counts.

Both read their tables and noise levels from the compiled MJCF (`<custom>`),
so a user recalibrates a sensor by editing `assets/khepera.xml`. MuJoCo has no
light sensor: light is an emitted-light proxy computed from the lamps' MJCF
lights (cosine law, attenuation, occlusion by walls), or, for comparison, the
Khepera Simulator's own formula.
"""

from __future__ import annotations

from typing import Literal

import mujoco as mj
import numpy as np

from emorl.world.khepera import OCCLUDER_GROUPS, KheperaPhysics

LightModelName = Literal["proxy", "khepera-simulator"]


_UINT32_MAX = 0xFFFF_FFFF


def randint(rng: np.random.RandomState, high: int, size: int) -> list[int]:
    """`rng.randint(0, high, size)` as a list: the same numbers from the same draws.

    `RandomState.randint` spends ~10 us a call on handling its arguments, for eight
    numbers on every step. Its stream is frozen (NumPy's legacy guarantee): for a range
    `0 .. high - 1` below 2**32 - 1 it draws 32-bit words of the MT19937 and keeps each
    word masked to the range's bit width that falls in the range, rejecting the others.
    This draws those words from the same bit generator (`random_raw` of an MT19937
    gives exactly its 32-bit words), in order and never one too many, so the state
    after it is the one `randint` leaves. Anything else goes to `randint` itself.
    """
    span = high - 1
    bit_generator = getattr(rng, "_bit_generator", None)
    if type(bit_generator) is not np.random.MT19937 or not 0 <= span < _UINT32_MAX:
        return rng.randint(0, high, size).tolist()
    if span == 0:
        return [0] * size  # one value possible: randint draws nothing
    mask = (1 << span.bit_length()) - 1
    values: list[int] = []
    while len(values) < size:
        for word in bit_generator.random_raw(size - len(values)).tolist():
            if (word := word & mask) <= span:
                values.append(word)
    return values


def _clip(values: np.ndarray, low: float, high: float) -> np.ndarray:
    """np.clip for readings on every step: the same numbers, without its wrapper's cost."""
    return np.minimum(np.maximum(values, low), high)


class InfraRed:
    """Rangefinder distances -> Khepera IR counts (0..1023, more = nearer)."""

    def __init__(self, physics: KheperaPhysics):
        self.distance = physics.numeric("ir_table_distance")
        self.counts = physics.numeric("ir_table_counts")
        self.weights = physics.numeric("ir_ray_weights")
        self.noise = float(physics.numeric("ir_noise")[0])
        self.floor = float(physics.numeric("ir_noise_floor")[0])
        self.max_counts = float(self.counts.max())
        self._floor_high = int(self.floor) + 1
        """Floor noise is drawn from 0 .. floor counts."""
        self.range = float(self.distance[-1])

    def clean(self, ranges: np.ndarray) -> np.ndarray:
        """Noise-free counts of each sensor from its (8, rays) ray distances."""
        ranges = np.where(ranges < 0.0, self.range, ranges)  # a Python float: cheaper
        per_ray = np.interp(ranges, self.distance, self.counts)
        return per_ray @ self.weights

    def read(self, ranges: np.ndarray, rng: np.random.RandomState) -> np.ndarray:
        """Counts as the robot reads them: +-noise, and floor noise near zero."""
        counts = self.clean(ranges) * (1.0 + rng.uniform(-self.noise, self.noise, len(ranges)))
        low = counts < self.floor + 1.0
        floor_noise = randint(rng, self._floor_high, len(ranges))
        counts = np.where(low, floor_noise, np.rint(counts))
        return _clip(counts, 0.0, self.max_counts)


class Light:
    """Ambient light counts of the eight sensors (about 500 dark .. 50 brightest).

    `irradiance()` gives each lamp's contribution to each sensor, so the task can
    tell which lamp lights the rear sensors (eating needs the back to that lamp).
    """

    def __init__(self, physics: KheperaPhysics, mode: LightModelName = "proxy"):
        if mode not in ("proxy", "khepera-simulator"):
            raise ValueError(f"light model {mode!r} unknown; use 'proxy' or 'khepera-simulator'")
        self.mode = mode
        self.physics = physics
        self.table_irradiance = physics.numeric("light_table_irradiance")
        self.table_counts = physics.numeric("light_table_counts")
        self.noise = float(physics.numeric("light_noise")[0])
        sim = physics.numeric("light_simulator")
        self.sim_range, half_angle, self.sim_factor, self.sim_depth = sim[:4]
        self.sim_cos_limit = np.cos(np.radians(half_angle))
        self.dark, self.bright = float(sim[4]), float(sim[5])
        if mode == "proxy":
            self.dark = float(self.table_counts[0])
            self.bright = float(self.table_counts[-1])
        self._group = np.zeros(mj.mjNGROUP, dtype=np.uint8)
        self._group[list(OCCLUDER_GROUPS)] = 1
        self._geomid = np.zeros(1, dtype=np.int32)
        self.n_lamps = len(physics.layout.lamp_geoms)
        self.lamp_geoms = physics.layout.lamp_geoms.tolist()
        self.intensity = physics.lamp_intensity()
        self.attenuation = physics.lamp_attenuation()
        self.n_sensors = len(physics.layout.sensor_site)
        # Each lamp's intensity and attenuation terms as Python floats (the float32 MJCF
        # values, exactly): the proxy computes a lamp's irradiance only where it is seen.
        self._lamp_terms = [
            (float(i), *map(float, a))
            for i, a in zip(self.intensity.tolist(), self.attenuation.tolist(), strict=True)
        ]

    def contributions(self, lit: np.ndarray) -> np.ndarray:
        """(L, 8) each lit lamp's share of each sensor's signal, before the table.

        In proxy mode this is irradiance; in khepera-simulator mode it is the
        count drop the Khepera Simulator's formula subtracts from `dark`. All
        lamps and sensors are computed at once; in proxy mode one `mj_ray` per
        lit lamp and sensor facing it then says whether a wall or another lamp
        is in the way.
        """
        p = self.physics
        positions, axes = p.sensor_frames()
        offset = p.lamp_positions()[:, None, :] - positions  # (L, 8, 3) sensor -> lamp
        distance = np.sqrt(np.add.reduce(offset * offset, axis=2))  # np.linalg.norm's own sum
        direction = offset / distance[:, :, None]
        cosine = np.einsum("sj,lsj->ls", axes, direction)
        if self.mode == "khepera-simulator":
            seen = lit[:, None] & (distance < self.sim_range) & (cosine > self.sim_cos_limit)
            theta = np.arccos(np.clip(cosine, -1.0, 1.0))
            drop = np.cos(self.sim_factor * theta) * (self.sim_range - distance)
            return np.where(seen, drop / self.sim_range * self.sim_depth, 0.0)
        # The irradiance of a lamp seen by a sensor, intensity * cosine / attenuation, one
        # entry at a time in Python floats: the same correctly rounded operations, in the
        # same order, as on whole arrays, for the dozen entries a step needs.
        out = np.zeros((self.n_lamps, self.n_sensors))
        model, data, group, geomid = p.mj_model, p.mj_data, self._group, self._geomid
        rows = zip(lit.tolist(), cosine.tolist(), distance.tolist(), self._lamp_terms, strict=True)
        for lamp, (is_lit, cosines, distances, terms) in enumerate(rows):
            if not is_lit:
                continue
            intensity, a0, a1, a2 = terms
            geom, directions = self.lamp_geoms[lamp], direction[lamp]
            for s, c in enumerate(cosines):
                if not c > 0.0:  # the sensor faces away from the lamp (or NaN)
                    continue
                # Visible when the first wall or lamp along the ray is the lamp itself.
                mj.mj_ray(model, data, positions[s], directions[s], group, 1, -1, geomid)
                if geomid.item() == geom:
                    d = distances[s]
                    out[lamp, s] = intensity * c / (a0 + (a1 + a2 * d) * d)
        return out

    def counts(self, signal: np.ndarray) -> np.ndarray:
        """Noise-free counts from a summed signal (per sensor)."""
        if self.mode == "khepera-simulator":
            return np.maximum(self.dark - signal, self.bright)
        return np.interp(signal, self.table_irradiance, self.table_counts)

    def level(self, counts: np.ndarray) -> np.ndarray:
        """Counts normalised to 0 (dark) .. 1 (brightest)."""
        return np.clip((self.dark - counts) / (self.dark - self.bright), 0.0, 1.0)

    def read(self, signal: np.ndarray, rng: np.random.RandomState) -> np.ndarray:
        """Counts as the robot reads them, with multiplicative noise."""
        noisy = self.counts(signal) * (1.0 + rng.uniform(-self.noise, self.noise, len(signal)))
        return _clip(np.rint(noisy), self.bright, self.dark)
