"""Emotions and hormones: Gadanho & Hallam's (1998) recurrent model of four basic emotions.

Each emotion's intensity is a clipped linear function of the eight feelings; each feeling is
its body sensation plus a hormone; and every active emotion releases hormones that push the
feelings toward the state that causes it. Hormones rise fast and fall slowly, so an emotion
outlives its cause and the emotional state has inertia (SPEC 5.2). `EmotionModel` steps B
robots at once, each with its own table. One step, in this order:

1. feelings    f = clip(s + h, 0, 1), with the hormones h left by the previous step;
2. intensities I = clip(b + D f, 0, 1);
3. dominant    argmax I if that intensity exceeds the selection threshold, else NEUTRAL;
   reward      +I[dominant] if it is positive (Happiness), -I[dominant] if negative, 0 if neutral;
4. hormones    target = gain * sum over active e (I_e > activation threshold) of I_e * D[e, :];
               h += alpha * (target - h), with alpha from the rise time constant where
               |target| > |h| (more hormone is being produced than is there) and from the fall
               time constant otherwise (the excess clears slowly). These are the next step's h.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, fields
from numbers import Real
from os import PathLike
from typing import Any

import numpy as np

from emorl.arrays import NUMPY, Array, move, namespace, per_robot
from emorl.mind.sensations import SENSATIONS

EMOTIONS: tuple[str, ...] = ("happiness", "sadness", "fear", "anger")
"""Names of the emotions, in the order of the intensities and of the table's rows."""

POSITIVE: tuple[bool, ...] = (True, False, False, False)
"""Which emotions are positive (the paper: only Happiness); the rest are negative."""

NEUTRAL = -1
"""The dominant-emotion index when no intensity exceeds the selection threshold."""

MOODS: tuple[str, ...] = (*EMOTIONS, "neutral")
"""What the dominant emotion can be: an emotion, or neutral (index NEUTRAL = -1, the last)."""

# Rows in EMOTIONS order; columns: hunger, pain, restlessness, temperature, eating, smell,
# warmth, proximity. SPEC 5.2's table, except sadness-hunger (0.8 -> 1.2), sadness-restlessness
# (0.4 -> 0.2), fear-pain (1.0 -> 1.7) and fear-proximity (0.3 -> 0.1); EmotionConfig says why.
_DEPENDENCIES = (
    (-0.6, -0.8, -0.6, +0.4, +0.8, +0.2, +0.1, -0.1),
    (+1.2, +0.0, +0.2, -0.2, -0.8, -0.2, +0.0, +0.0),
    (+0.0, +1.7, +0.0, +0.0, +0.0, +0.0, +0.0, +0.1),
    (+0.0, +0.0, +1.0, +0.0, -0.2, +0.0, +0.0, +0.0),
)
# SPEC 5.2's biases, except sadness (-0.3 -> -0.35).
_BIASES = (+0.5, -0.35, -0.2, -0.3)


@dataclass(frozen=True)
class EmotionConfig:
    """Dependencies, biases, thresholds and hormone dynamics of the emotion model.

    The paper gives the structure and no numbers; these are our calibration (SPEC 5.2), chosen
    so the model shows the paper's rules (tests/test_emotions.py checks each one).
    """

    dependencies: tuple[tuple[float, ...], ...] = _DEPENDENCIES
    """D[e][f]: how much feeling f drives emotion e, rows in EMOTIONS order, columns in
    SENSATIONS order. The same numbers set how much of each hormone an active emotion releases,
    so each emotion pushes the feelings toward the state that causes it. Rows follow the
    paper's rules: Happiness falls with hunger, pain and restlessness and rises with motor use
    and eating; Sadness is hunger and restlessness while not eating; Fear is pain (and being
    close to things); Anger is restlessness. SPEC 5.2's numbers, recalibrated where the SPEC
    table failed a rule:
    Sadness hunger 0.8 -> 1.2, restlessness 0.4 -> 0.2 (bias -0.3 -> -0.35): the SPEC row gave
    a starving robot (energy 0.1, not eating) only 0.22-0.42, so it was never sad, and raising
    the bias alone made a robot that stays still at half energy sad instead of angry. Now
    sadness is 0.53-0.73 at energy 0.1 and dominant below about 0.2 while moving, and a still
    robot is angry down to energy 0.5 (sad at 0.4 and below: hungry and stuck).
    Fear pain 1.0 -> 1.7: fear can only outlive its cause if its own pain hormone can hold it
    above threshold alone, i.e. gain * D^2 > 0.5 - bias = 0.7; with 1.0 the hormone (at most
    0.3) never could, and fear ended the step after a pain pulse. 1.7 gives gain * D^2 = 0.87,
    below the 1.2 at which fear would hold itself on for good, so fear fades after about 1 s
    from a one-step pulse and 4-7 s from a real bump. Fear is full once pain reaches 0.7.
    Fear proximity 0.3 -> 0.1: with a hormone this strong, proximity tips the balance; at 0.3
    fear after one bump lasted 13-26 s while following a wall (IR 500-700 counts) and never
    ended while touching it; at 0.1 it lasts 4-7 s at any distance."""

    biases: tuple[float, ...] = _BIASES
    """b[e]: each emotion's intensity when every feeling is zero. Happiness +0.5 (content
    unless something is wrong), the negative emotions below zero so that each needs its cause.
    Sadness is -0.35 instead of SPEC's -0.3: see dependencies."""

    activation_threshold: float = 0.5
    """Intensity above which an emotion is active and releases hormones (SPEC 5.2). Mid-range,
    so only an emotion that clearly has a cause acts on the body."""

    selection_threshold: float = 0.5
    """Intensity the strongest emotion must exceed to be dominant, else the state is neutral
    (SPEC 5.2). Equal to the activation threshold, so the dominant emotion is always one that
    is acting on the body."""

    hormone_gain: float = 0.3
    """Scale of hormone production: target = gain * sum of I_e * D[e, :] over active emotions.
    0 switches hormones off, and then feelings equal sensations."""

    hormone_rise_time: float = 0.005
    """Time constant (s) with which a hormone follows a target larger in magnitude than itself:
    fast, for "the quick build up of a new emotional state" (the paper). SPEC 5.2 said about
    0.1 s; that builds only 18 % of the target in one 20 ms control step, so a one-step pain
    pulse could not start fear's inertia. 5 ms builds 98 % in a 20 ms step (86 % in 10 ms):
    release is, in effect, immediate at the control rate, and all inertia is in the fall."""

    hormone_fall_time: float = 4.0
    """Time constant (s) with which a hormone follows a target smaller in magnitude than
    itself: slow, "allowing for the persistence of an emotional state even when the cause
    that has given rise to it is gone" (the paper)."""

    def __post_init__(self) -> None:
        shape = (len(EMOTIONS), len(SENSATIONS))
        rows = self.dependencies
        if not (
            isinstance(rows, tuple | list)
            and len(rows) == shape[0]
            and all(isinstance(r, tuple | list) and len(r) == shape[1] for r in rows)
        ):
            raise ValueError(
                f"dependencies must be {shape[0]} rows ({', '.join(EMOTIONS)}) of {shape[1]} "
                f"numbers ({', '.join(SENSATIONS)}), got {rows!r}"
            )
        _check_finite("dependencies", [v for r in rows for v in r])
        if not (isinstance(self.biases, tuple | list) and len(self.biases) == shape[0]):
            raise ValueError(
                f"biases must be {shape[0]} numbers ({', '.join(EMOTIONS)}), got {self.biases!r}"
            )
        _check_finite("biases", self.biases)
        for name in ("activation_threshold", "selection_threshold"):
            value = getattr(self, name)
            _check_finite(name, [value])
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must be in [0, 1] (intensities are), got {value!r}")
        _check_finite("hormone_gain", [self.hormone_gain])
        if self.hormone_gain < 0.0:
            raise ValueError(
                f"hormone_gain must be >= 0 (0 = no hormones), got {self.hormone_gain!r}"
            )
        for name in ("hormone_rise_time", "hormone_fall_time"):
            value = getattr(self, name)
            _check_finite(name, [value])
            if value <= 0.0:
                raise ValueError(f"{name} must be a time constant > 0 s, got {value!r}")
        # Store plain float tuples, so tables built from lists or ints compare and save alike.
        object.__setattr__(self, "dependencies", tuple(tuple(float(v) for v in r) for r in rows))
        object.__setattr__(self, "biases", tuple(float(v) for v in self.biases))

    def to_table(self) -> str:
        """The dependencies and biases as a printable table: rows emotions, columns feelings."""
        columns = (*SENSATIONS, "bias")
        widths = [max(len(c), len("+0.00")) for c in columns]
        label = max(len(e) for e in EMOTIONS)
        lines = [" " * label + "".join(f"  {c:>{w}}" for c, w in zip(columns, widths, strict=True))]
        for name, row, bias in zip(EMOTIONS, self.dependencies, self.biases, strict=True):
            cells = (f"  {v:>+{w}.2f}" for v, w in zip((*row, bias), widths, strict=True))
            lines.append(f"{name:<{label}}" + "".join(cells))
        return "\n".join(lines)

    def save(self, path: str | PathLike[str]) -> None:
        """Write the config as JSON with named rows and columns, for a user to edit."""
        data = asdict(self)
        data["dependencies"] = {
            e: dict(zip(SENSATIONS, row, strict=True))
            for e, row in zip(EMOTIONS, self.dependencies, strict=True)
        }
        data["biases"] = dict(zip(EMOTIONS, self.biases, strict=True))
        with open(path, "w", encoding="utf-8") as f:
            json.dump(data, f, indent=2)
            f.write("\n")

    @classmethod
    def load(cls, path: str | PathLike[str]) -> EmotionConfig:
        """Read a config written by save() (fields left out keep their defaults)."""
        try:
            with open(path, encoding="utf-8") as f:
                data = json.load(f)
            return cls(**_parse(data))
        except json.JSONDecodeError as err:
            raise ValueError(f"{path}: not valid JSON: {err}") from None
        except (ValueError, TypeError) as err:
            raise ValueError(f"{path}: {err}") from None


def _check_finite(name: str, values: Iterable[object]) -> None:
    """Raise if any value is not a real finite number (bools are not numbers here)."""
    for v in values:
        if isinstance(v, bool) or not isinstance(v, Real) or not math.isfinite(v):
            raise ValueError(f"{name} must hold finite numbers, got {v!r}")


def _named(field: str, data: object, names: tuple[str, ...]) -> dict[str, object]:
    """Check that a JSON object has exactly the given keys."""
    if not isinstance(data, dict) or set(data) != set(names):
        got = sorted(data) if isinstance(data, dict) else type(data).__name__
        raise ValueError(f"{field} must be an object with keys {list(names)}, got {got}")
    return data


def _parse(data: object) -> dict[str, object]:
    """Turn save()'s JSON layout back into EmotionConfig keyword arguments."""
    if not isinstance(data, dict):
        raise ValueError(
            f"expected a JSON object of EmotionConfig fields, got {type(data).__name__}"
        )
    known = {f.name for f in fields(EmotionConfig)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ValueError(f"unknown field(s) {unknown}; known fields are {sorted(known)}")
    kwargs = dict(data)
    if "dependencies" in kwargs:
        table = _named("dependencies", kwargs["dependencies"], EMOTIONS)
        kwargs["dependencies"] = tuple(
            tuple(_named(f"dependencies.{e}", table[e], SENSATIONS)[f] for f in SENSATIONS)
            for e in EMOTIONS
        )
    if "biases" in kwargs:
        biases = _named("biases", kwargs["biases"], EMOTIONS)
        kwargs["biases"] = tuple(biases[e] for e in EMOTIONS)
    return kwargs


@dataclass
class EmotionState:
    """The emotion model's output for one step of B robots (arrays are the caller's own)."""

    feelings: Array
    """(B, 8) clip(sensation + hormone, 0, 1), in SENSATIONS order: what the robot perceives."""

    hormones: Array
    """(B, 8) the hormones that made these feelings, in SENSATIONS order."""

    intensities: Array
    """(B, 4) emotion intensities in [0, 1], in EMOTIONS order."""

    dominant: Array
    """(B,) index into EMOTIONS of the dominant emotion, or NEUTRAL."""

    reward: Array
    """(B,) signed intensity of the dominant emotion: + if positive, - if negative, 0 if
    neutral."""

    dominant_intensity: Array
    """(B,) intensity of the dominant emotion (0 if neutral)."""


class EmotionModel:
    """Steps the feelings, intensities and hormones of B robots once per control step (see the
    module docstring); robot b follows `configs[b]`."""

    def __init__(self, configs: Sequence[EmotionConfig], dt: float) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be a finite number of seconds > 0, got {dt!r}")
        self.dt = dt
        self.dependencies = np.array([c.dependencies for c in configs])  # (B, 4, 8): D
        self.biases = np.array([c.biases for c in configs])  # (B, 4): b
        gain = per_robot(configs, "hormone_gain")
        # Hormone released per unit intensity, laid out (B, 8, 4) so that the target, a sum
        # over emotions, is a sum over the last axis.
        self.release = np.ascontiguousarray(
            np.swapaxes(gain[:, None, None] * self.dependencies, 1, 2)
        )
        self.selection_threshold = per_robot(configs, "selection_threshold")
        self.activation_threshold = per_robot(configs, "activation_threshold")
        # Exact discretisation of dh/dt = (target - h) / tau: alpha = 1 - exp(-dt / tau).
        self.alpha_rise = -np.expm1(-dt / per_robot(configs, "hormone_rise_time"))
        self.alpha_fall = -np.expm1(-dt / per_robot(configs, "hormone_fall_time"))
        self.sign = np.where(POSITIVE, 1.0, -1.0)
        self.hormones = np.zeros((len(configs), len(SENSATIONS)))
        """(B, 8) the hormones left by the last step."""
        self.xp, self.device = NUMPY, None

    def to(self, xp: Any, device: Any = None) -> EmotionModel:
        """Run on another array namespace's device (torch): the state moves there."""
        move(self, xp, device)
        self.xp, self.device = xp, device
        return self

    def reset(self) -> None:
        """Clear all hormones: the next feelings equal the sensations."""
        self.hormones = self.xp.zeros_like(self.hormones)

    def step(self, sensations: Any) -> EmotionState:
        """Feel, evaluate and release hormones for one control step: sensations (B, 8)."""
        xp = namespace(sensations)
        h = self.hormones
        # 1. Feelings from this step's sensations and the hormones left by the last step.
        feelings = xp.clip(sensations + h, 0.0, 1.0)
        # 2. Intensities I = clip(b + D f, 0, 1).
        drive = xp.sum(self.dependencies * feelings[:, None, :], axis=-1)
        intensities = xp.clip(self.biases + drive, 0.0, 1.0)
        # 3. Dominant emotion and reward (argmax breaks ties toward the earlier emotion).
        strongest = xp.argmax(intensities, axis=-1)
        peak = xp.max(intensities, axis=-1)
        chosen = peak > self.selection_threshold
        dominant = xp.where(chosen, strongest, NEUTRAL)
        dominant_intensity = xp.where(chosen, peak, 0.0)
        reward = xp.where(chosen, xp.take(self.sign, strongest) * peak, 0.0)
        # 4. Hormones for the next step: only active emotions release, in proportion to D,
        #    fast where more is demanded than is there, slowly where the excess clears.
        active = intensities > self.activation_threshold[:, None]
        production = xp.where(active, intensities, 0.0)
        target = xp.sum(self.release * production[:, None, :], axis=-1)
        rising = xp.abs(target) > xp.abs(h)
        alpha = xp.where(rising, self.alpha_rise[:, None], self.alpha_fall[:, None])
        self.hormones = h + alpha * (target - h)
        return EmotionState(feelings, h, intensities, dominant, reward, dominant_intensity)
