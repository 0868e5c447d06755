"""Fidelity of the simulated Khepera: standard manoeuvres against published figures, as curves.

`emorl fidelity` (and `tools/fidelity.py`, which calls it) prints these checks and draws one
figure per curve; `tests/test_world.py` asserts them. All read the one table below, so a
reference value or a tolerance cannot differ between what we report, draw and test. Motion is
measured by driving the real task (the rules of `Foraging` on one robot of either physics
backend, `--physics mujoco` or `warp`); the senses by placing the robot statically and
reading the task's own sensor models: IR only through `Rig.ir_counts`
(`InfraRed`), light only through `Rig.light_counts` (`Light`), so a change of a sensor's
inputs changes one method here.

Sources are those of docs/reference/khepera.md (Khepera reference data) and the design,
section 2; rows marked "ours" state a property we require of the model.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import mujoco as mj
import numpy as np

from emorl.world.khepera import Arena, NamedReadings, load_arena
from emorl.world.robots import PhysicsName, make_robots
from emorl.world.sensing import InfraRed, Light, LightModelName
from emorl.world.task import Foraging, TaskConfig, world_random

# --- The reference table: every reference value, tolerance and manoeuvre parameter ---------

DRIVE = "Khepera II driver code citing the K-Team manual: 1 unit = 8 mm/s"
KIKS = "KiKS axle 53 mm (Webots 52, Khepera Simulator 50)"
KSIM_IR = "Khepera Simulator IR model, flat wall head on"
KSIM_LIGHT = "Khepera Simulator light formula (cos(1.5 theta), linear over 250 mm)"
SENSOR = "Khepera I light sensor: ~500 dark, ~50 brightest; tolerance = its +-5 % noise"
OURS = "our check: the occlusion test is meaningful only if the lamp is bright there"
OURS_BEARING = (
    "ours: no blind sectors (the Khepera Simulator robot sees an obstacle in any direction"
    " at 10 mm)"
)
LAMBERT = "the model's stated oblique-incidence fall-off: Lambertian, cos phi"
K2_LIGHT = "Khepera II light sensor with a 50 W lamp (measured table)"
KSIM_ANGLE = "Khepera Simulator angular model: cos(1.5 theta), cut at 60 deg"
AREA_SOURCE = "ours: a lamp is an area source (34 mm), so a wall end casts a penumbra"
ENCODER = (
    "ours: a stalled wheel's encoder must not creep (encoders count wheel turns; a wheel"
    " pressed against a wall with the body stopped hardly turns)"
)
WALL = "ours: a wall stops the robot without tunnelling or tipping it"

MM_PER_M = 1000.0
"""The table prints distances and speeds in mm, as the sources give them."""

SPEED_UNIT = 0.008
"""m/s of wheel rim speed per command unit (DRIVE)."""
REFERENCE_AXLE = 0.053
"""m between the wheels (KIKS); the sim's own separation is read from the MJCF."""
COMMANDS = (1, 2, 5, 10)
"""Wheel commands of the straight runs and spins, each run forwards and backwards (SPEC 2)."""
SPEED_TOLERANCE = 0.05
SPIN_TOLERANCE = 0.10
TRANSIENT = 0.5
"""Seconds ignored after the command starts (SPEC 2)."""
WINDOW = 1.0
"""Seconds over which speed and yaw rate are averaged after the transient (our choice)."""

FRONT_SENSORS = (2, 3)
"""Khepera sensor numbers that look straight ahead (reference sensor poses)."""
IR_CURVE = ((0.010, 1023), (0.020, 1023), (0.030, 770), (0.040, 280), (0.050, 40))
"""Distance (m) from the sensor to a flat wall, head on -> counts (KSIM_IR)."""
IR_BEYOND = (0.060, 0, 6)
"""At and past this distance (m) the reading is only the noise floor, 0..6 (KSIM_IR)."""
IR_RELATIVE, IR_ABSOLUTE = 0.10, 30.0
"""IR tolerance: within 10 % or 30 counts, whichever is wider (SPEC 2)."""
NOISY_SAMPLES = 400
"""Noisy readings averaged per pose: the mean of +-10 % uniform noise settles to <1 %."""

IR_BEARING_LAMP = 0
"""The lamp whose cylinder is the obstacle of the bearing scan."""
IR_BEARING_GAP = 0.010
"""m between the robot's rim and the lamp's surface in the bearing scan (OURS_BEARING)."""
IR_BEARING_STEP = 5
"""Degrees between the bearings of the scan, 0 .. 360 (robot frame, ccw from ahead)."""
IR_SEEN = 20.0
"""Counts an obstacle must raise the best sensor to: about 3x the noise floor of 6."""

IR_INCIDENCE_SENSOR = FRONT_SENSORS[0]
"""The sensor turned against the flat wall in the incidence scan (s2)."""
IR_INCIDENCE_DISTANCES = (0.020, 0.030, 0.040)
"""m from the sensor to the wall along its axis."""
IR_INCIDENCE_ANGLES = (0, 15, 30, 45, 60)
"""Degrees between the wall's normal and the sensor's axis."""
IR_INCIDENCE_RELATIVE, IR_INCIDENCE_ABSOLUTE = 0.15, 30.0
"""Tolerance on head-on x cos phi: 15 % or 30 counts, whichever is wider (LAMBERT)."""

LIGHT_50W = (
    (0.075, 75.0),
    (0.100, 100.0),
    (0.200, 250.0),
    (0.400, 375.0),
    (0.550, 400.0),
    (0.750, 425.0),
    (0.900, 450.0),
)
"""Sensor-to-lamp-centre distance (m) on axis -> counts (K2_LIGHT)."""
LIGHT_50W_RELATIVE, LIGHT_50W_ABSOLUTE = 0.15, 30.0
"""Tolerance on the 50 W table: 15 % or 30 counts, whichever is wider (a different lamp and
robot generation: the curve's shape, not its exact counts)."""
RAY_OFFSET = 1e-4
"""m outside a lamp's cylinder where rays from the lamp start (not to hit the lamp itself)."""
SIGHT_DIRECTIONS = 720
"""Directions from each lamp searched for the longest clear line (0.5 deg apart)."""

LIGHT_ANGLE_DISTANCES = (0.100, 0.200)
"""m from the light sensor to the lamp's centre in the angle scans."""
LIGHT_ANGLES = (0, 15, 30, 45, 55, 65, 80)
"""Degrees between the light sensor's axis and the direction of the lamp."""
LIGHT_ANGLE_FACTOR, LIGHT_ANGLE_CUT = 1.5, 60.0
"""The angular model: the on-axis drop times cos(1.5 theta), none past 60 deg (KSIM_ANGLE)."""
LIGHT_ANGLE_TOLERANCE = 50.0
"""Counts: 10 % of the dark reading."""

PENUMBRA_LAMP = 0
"""The lamp whose shadow edge is scanned."""
PENUMBRA_WALL = "wall_a"
"""The wall (a box geom) whose free end casts the edge; its corners come from the model."""
PENUMBRA_BEHIND = 0.12
"""m past the wall end, along the lamp-to-edge line, where the edge is scanned."""
PENUMBRA_HALF_SPAN, PENUMBRA_STEP = 0.025, 0.0005
"""m scanned either side of the edge line, and between scan points."""
PENUMBRA_LEVELS = (0.1, 0.9)
"""The edge's width is measured between these levels of lit (1) vs shaded (0)."""
PENUMBRA_WIDTH = (5.0, 15.0)
"""mm: the width a 34 mm lamp's penumbra has 100-150 mm behind a wall end (AREA_SOURCE)."""

STALL_COMMANDS = (2, 5, 10)
"""Wheel commands pushed against the wall in the stall runs."""
STALL_CREEP = 0.05
"""A stalled wheel may read at most this fraction of its command (ENCODER)."""
STALL_GAP = 0.001
"""m between the rim and the wall when a stall or push run starts."""
PUSH_COMMAND = 5
"""Wheel command of the wall push; the reversal is its negative."""
PUSH_TIME = 1.0
"""Seconds of pushing before the reversal."""
PUSH_DEPTH = 1.0
"""mm the rim may go past the wall's face while pushing (WALL)."""
PUSH_TILT = 5.0
"""Degrees the robot may tilt while pushing (WALL)."""

LIGHT_SENSOR = 2
"""The sensor whose axis points at the lamp in the on-axis light checks."""
LIGHT_LAMP = 0
"""The lamp approached; the others are switched off so only it lights the sensor."""
LIGHT_BEARING = np.pi
"""World direction (rad) the light sensor looks along when it faces the lamp on axis."""
LIGHT_DARK, LIGHT_BRIGHT, LIGHT_TOLERANCE = 500.0, 50.0, 25.0
"""Counts in the dark, touching a lamp, and the tolerance on both (SENSOR)."""
LIGHT_DARK_DISTANCE = 0.1
"""m from a switched-off lamp at which the dark reading is checked (bright if it were lit)."""
LIGHT_APPROACH = (0.03, 0.05, 0.075, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.7)
"""Sensor-to-lamp-centre distances (m) of the approach, besides touching."""
LIGHT_SIM_CURVE = (
    (0.0, 50.0),
    (0.05, 140.0),
    (0.10, 230.0),
    (0.15, 320.0),
    (0.20, 410.0),
    (0.25, 500.0),
    (0.30, 500.0),
)
"""Sensor-to-lamp distance (m) on axis -> counts of the Khepera Simulator formula."""
LIGHT_SIM_ZERO = 0.001
"""Where the 0 mm point is measured: at 0 the lamp has no bearing. The formula moves 1.8
counts per mm, inside LIGHT_SIM_TOLERANCE."""
LIGHT_SIM_TOLERANCE = 2.0
"""Counts: the formula is implemented exactly; this covers LIGHT_SIM_ZERO and rounding."""
OCCLUSION_LAMP, OCCLUSION_BEARING, OCCLUSION_DISTANCE = 0, np.pi / 2, 0.22
"""Lamp, look direction (rad) and distance (m) with an inner wall between sensor and lamp."""
OCCLUSION_LIT_MARGIN = 4.0 * LIGHT_TOLERANCE
"""Counts below dark the same distance must read on open floor for the occlusion to count."""
PENUMBRA_CONTRAST = 2.0 * LIGHT_TOLERANCE
"""Counts the shaded side of the scan must read above the lit side for the edge
to be measured: twice the light tolerance (the lamp reads faint that far away)."""

OPEN_FLOOR = (-0.2, -0.3)
"""A point of the arena (m) with room all round for the runs: the lamp-less south-west room."""
ROOM_RAYS = 16
"""Directions in which OPEN_FLOOR is checked for room before a run."""
WALL_BEARING = -np.pi / 2
"""Direction (rad) from OPEN_FLOOR to the flat wall used for the IR curve (the south wall)."""


class ArenaError(ValueError):
    """The arena lacks the room or the part a manoeuvre needs (one line: what to move)."""


def _mm(distance: float) -> str:
    return f"{distance * MM_PER_M:.0f} mm"


@dataclasses.dataclass(frozen=True)
class Curve:
    """A question the table answers with a curve: one figure, drawn from its rows.

    Rows of a curve name it (`Check.curve`); `Check.panel` splits a figure into small
    multiples (one per distance, say). Where `y_label` is empty, each panel's name is its
    y label (a figure whose panels measure different things).
    """

    key: str
    """The figure's file name, without .png."""
    title: str
    x_label: str
    y_label: str
    values: tuple[str, ...] = ("simulated",)
    """What each of a row's simulated values is (s2 and s3, left and right wheel)."""
    trace_label: tuple[str, str] = ("", "")
    """x and y labels of the extra panel of a measured trace (see `TRACES`), if any."""


CURVES = (
    Curve("straight", "Straight runs: speed against command",
          "wheel command u (8 mm/s units)", "forward speed (mm/s)"),
    Curve("spin", "Spins (left -u, right +u): yaw rate against command",
          "wheel command u (8 mm/s units)", "yaw rate (rad/s)"),
    Curve("ir_head_on", "IR facing a flat wall head on (s2, s3)",
          "distance to wall (mm)", "IR counts", ("s2", "s3")),
    Curve("ir_bearing", f"IR by bearing: a lamp {_mm(IR_BEARING_GAP)} off the rim, best of 8",
          "bearing of the lamp (deg, ccw from ahead)", "IR counts (clean)"),
    Curve("ir_incidence", f"IR by incidence: s{IR_INCIDENCE_SENSOR} turned against a flat wall",
          "angle between wall normal and sensor axis (deg)",
          f"IR counts of s{IR_INCIDENCE_SENSOR} (clean)"),
    Curve("light_on_axis", "Light on axis against the Khepera II 50 W table",
          "distance sensor to lamp centre (mm)", "light counts (clean, lower = brighter)"),
    Curve("light_angle", "Light by angle: the lamp off the sensor's axis",
          "bearing of the lamp off the sensor axis (deg)",
          "light counts (clean, lower = brighter)"),
    Curve("light_simulator", "Light, khepera-simulator mode, on axis",
          "distance sensor to lamp centre (mm)", "light counts (clean, lower = brighter)"),
    Curve("penumbra", "Penumbra: the shadow edge of a wall end",
          "distance behind the wall end (mm)", "10-90 % width of the edge (mm)",
          trace_label=("across the edge line (mm)", "light counts (clean)")),
    Curve("stall", "Stalled against a wall: the wheel-speed reading",
          "wheel command u (8 mm/s units)", "wheel speed reading (command units)",
          ("left", "right")),
    Curve("wall", "Pushing into a wall, then backing off",
          "wheel command u (8 mm/s units)", ""),
)  # fmt: skip
"""The curves, in the order of the figures; every row with a `curve` names one of these."""


@dataclasses.dataclass(frozen=True)
class Check:
    """One row of the fidelity table: what to measure and what it must come to.

    Most rows have fixed bounds `low`..`high`. A row with a `basis` has a reference derived
    from another simulated reading (head-on counts, say): `target + scale * basis value`,
    within `relative` (fraction) or `absolute`, whichever is wider; see `bounds`.
    """

    name: str
    manoeuvre: str
    """Key into MANOEUVRES; `argument` is passed to it."""
    argument: Any
    reference: str
    low: float
    high: float
    tolerance: str
    source: str
    curve: str = ""
    """Key of the Curve this row is a point of ("": the table only)."""
    x: float = math.nan
    """Where the row sits on its curve's x axis, in the axis' units."""
    panel: str = ""
    """The small multiple of the curve's figure this row is drawn in."""
    target: float = math.nan
    """The reference value, where there is one (not for a range or a bound)."""
    basis: tuple[str, Any] | None = None
    """(manoeuvre, argument) whose first simulated value the reference scales."""
    scale: float = 0.0
    relative: float = 0.0
    absolute: float = 0.0

    def bounds(self, basis: float | None = None) -> tuple[float, float, float]:
        """Reference value, low and high bound; a derived row needs its basis value."""
        if self.basis is None:
            return self.target, self.low, self.high
        if basis is None:
            raise ValueError(f"{self.name}: the reference needs the simulated {self.basis}")
        centre = self.target + self.scale * basis
        width = max(self.relative * abs(centre), self.absolute)
        return centre, centre - width, centre + width

    def passes(self, values: Sequence[float], basis: float | None = None) -> bool:
        _, low, high = self.bounds(basis)
        return all(low <= v <= high for v in values)


def _tolerance_text(relative: float, absolute: float) -> str:
    parts = ([f"{relative:.0%}"] if relative else []) + ([f"{absolute:g}"] if absolute else [])
    return " or ".join(parts) or "exact"


def _near(
    name: str,
    manoeuvre: str,
    argument: Any,
    reference: float,
    source: str,
    relative: float = 0.0,
    absolute: float = 0.0,
    reference_text: str | None = None,
    **drawn: Any,
) -> Check:
    """A check that passes within `relative` (fraction) or `absolute`, whichever is wider."""
    width = max(relative * abs(reference), absolute)
    return Check(
        name, manoeuvre, argument, reference_text or f"{reference:g}",
        reference - width, reference + width, _tolerance_text(relative, absolute), source,
        target=reference, **drawn,
    )  # fmt: skip


def _derived(
    name: str,
    manoeuvre: str,
    argument: Any,
    basis: tuple[str, Any],
    offset: float,
    scale: float,
    text: str,
    source: str,
    relative: float = 0.0,
    absolute: float = 0.0,
    **drawn: Any,
) -> Check:
    """A check whose reference is offset + scale x another simulated reading (`basis`)."""
    return Check(
        name, manoeuvre, argument, text, math.nan, math.nan,
        _tolerance_text(relative, absolute), source, target=offset, basis=basis, scale=scale,
        relative=relative, absolute=absolute, **drawn,
    )  # fmt: skip


def _motion_rows() -> list[Check]:
    rows: list[Check] = []
    for u in COMMANDS:
        for v in (u, -u):
            speed = SPEED_UNIT * v * MM_PER_M
            name = f"straight speed u={v:+d} (mm/s)"
            rows.append(_near(name, "straight", v, speed, DRIVE, SPEED_TOLERANCE,
                              curve="straight", x=v))  # fmt: skip
    for u in COMMANDS:
        for v in (u, -u):
            rate = 2.0 * SPEED_UNIT * v / REFERENCE_AXLE
            name = f"spin yaw rate u=+-{u} {'ccw' if v > 0 else 'cw'} (rad/s)"
            rows.append(
                _near(name, "spin", v, rate, f"{DRIVE}; {KIKS}", SPIN_TOLERANCE,
                      reference_text=f"{rate:.3f}", curve="spin", x=v)
            )  # fmt: skip
    return rows


def _ir_rows() -> list[Check]:
    rows: list[Check] = []
    for kind, manoeuvre in (("clean", "ir_clean"), ("noisy mean", "ir_noisy")):
        drawn = {"curve": "ir_head_on", "panel": kind}
        for distance, counts in IR_CURVE:
            name = f"IR s2/s3 {kind} at {_mm(distance)}"
            rows.append(_near(name, manoeuvre, distance, counts, KSIM_IR, IR_RELATIVE,
                              IR_ABSOLUTE, x=distance * MM_PER_M, **drawn))  # fmt: skip
        distance, low, high = IR_BEYOND
        name = f"IR s2/s3 {kind} at {_mm(distance)}"
        rows.append(Check(name, manoeuvre, distance, f"{low}..{high}", low, high, "range",
                          KSIM_IR, x=distance * MM_PER_M, **drawn))  # fmt: skip
    for degrees in range(0, 360, IR_BEARING_STEP):
        name = f"IR by bearing {degrees:3d} deg, best of 8 (clean)"
        rows.append(Check(name, "ir_bearing", math.radians(degrees), f">= {IR_SEEN:g}",
                          IR_SEEN, math.inf, "bound", OURS_BEARING, curve="ir_bearing",
                          x=degrees))  # fmt: skip
    for distance in IR_INCIDENCE_DISTANCES:
        head_on = ("ir_incidence", (distance, 0.0))
        for degrees in IR_INCIDENCE_ANGLES:
            name = (
                f"IR s{IR_INCIDENCE_SENSOR} at {_mm(distance)} along its axis, wall at"
                f" {degrees} deg (clean)"
            )
            angle = math.radians(degrees)
            rows.append(
                _derived(name, "ir_incidence", (distance, angle), head_on, 0.0, math.cos(angle),
                         f"head-on x cos {degrees}", LAMBERT, IR_INCIDENCE_RELATIVE,
                         IR_INCIDENCE_ABSOLUTE, curve="ir_incidence", x=degrees,
                         panel=f"D = {_mm(distance)}")
            )  # fmt: skip
    return rows


def _light_rows() -> list[Check]:
    rows: list[Check] = []
    for name, manoeuvre, distance, counts in (
        (f"light dark (lamp off) at {_mm(LIGHT_DARK_DISTANCE)}", "light_dark",
         LIGHT_DARK_DISTANCE, LIGHT_DARK),
        ("light touching the lamp, clean", "light_touch_clean", 0.0, LIGHT_BRIGHT),
        ("light touching the lamp, noisy mean", "light_touch_noisy", 0.0, LIGHT_BRIGHT),
        ("light lamp behind a wall, clean", "light_occluded_clean", 0.0, LIGHT_DARK),
        ("light lamp behind a wall, noisy mean", "light_occluded_noisy", 0.0, LIGHT_DARK),
    ):  # fmt: skip
        rows.append(_near(name, manoeuvre, distance, counts, SENSOR, absolute=LIGHT_TOLERANCE))
    name = "light approach: brighter steps closer (count violations)"
    rows.append(_near(name, "light_monotone", 0.0, 0.0, SENSOR))
    lit = LIGHT_DARK - OCCLUSION_LIT_MARGIN
    name = f"light same distance as occluded, open floor ({_mm(OCCLUSION_DISTANCE)})"
    rows.append(
        Check(name, "light_clean", OCCLUSION_DISTANCE, f"<= {lit:g}", 0.0, lit, "bound", OURS)
    )
    for distance, counts in LIGHT_50W:
        name = f"light on axis at {_mm(distance)} (50 W table), clean"
        rows.append(_near(name, "light_50w", distance, counts, K2_LIGHT, LIGHT_50W_RELATIVE,
                          LIGHT_50W_ABSOLUTE, curve="light_on_axis",
                          x=distance * MM_PER_M))  # fmt: skip
    for distance in LIGHT_ANGLE_DISTANCES:
        on_axis = ("light_angle", (distance, 0.0))
        drawn = {"curve": "light_angle", "panel": f"d = {_mm(distance)}"}
        for degrees in LIGHT_ANGLES:
            name = f"light at {_mm(distance)}, lamp {degrees} deg off axis, clean"
            argument = (distance, math.radians(degrees))
            if degrees < LIGHT_ANGLE_CUT:
                share = math.cos(LIGHT_ANGLE_FACTOR * math.radians(degrees))
                text = f"dark - (dark - on axis) cos({LIGHT_ANGLE_FACTOR:g} x {degrees})"
                rows.append(
                    _derived(name, "light_angle", argument, on_axis, LIGHT_DARK * (1.0 - share),
                             share, text, KSIM_ANGLE, absolute=LIGHT_ANGLE_TOLERANCE,
                             x=degrees, **drawn)
                )  # fmt: skip
            else:
                rows.append(_near(name, "light_angle", argument, LIGHT_DARK, KSIM_ANGLE,
                                  absolute=LIGHT_ANGLE_TOLERANCE, x=degrees, **drawn))  # fmt: skip
    for distance, counts in LIGHT_SIM_CURVE:
        name = f"light khepera-simulator mode at {_mm(distance)}"
        rows.append(
            _near(name, "light_simulator", distance, counts, KSIM_LIGHT,
                  absolute=LIGHT_SIM_TOLERANCE, curve="light_simulator", x=distance * MM_PER_M)
        )  # fmt: skip
    low, high = PENUMBRA_WIDTH
    name = f"penumbra {_mm(PENUMBRA_BEHIND)} behind a wall end, 10-90 % width (mm)"
    rows.append(Check(name, "penumbra", PENUMBRA_BEHIND, f"{low:g}..{high:g}", low, high,
                      "range", AREA_SOURCE, curve="penumbra",
                      x=PENUMBRA_BEHIND * MM_PER_M))  # fmt: skip
    return rows


def _wall_rows() -> list[Check]:
    rows: list[Check] = []
    for u in STALL_COMMANDS:
        bound = STALL_CREEP * u
        name = f"stall against a wall at u={u}: wheel speed reading (units)"
        rows.append(Check(name, "stall", u, f"|v| < {bound:g}", -bound, bound, "bound",
                          ENCODER, curve="stall", x=u))  # fmt: skip
    u = PUSH_COMMAND
    name = f"wall push at u={u} for {PUSH_TIME:g} s: rim past the wall face (mm)"
    rows.append(Check(name, "wall_depth", u, f"< {PUSH_DEPTH:g}", 0.0, PUSH_DEPTH, "range",
                      WALL, curve="wall", x=u, panel="rim past the wall face (mm)"))  # fmt: skip
    name = f"wall push at u={u} for {PUSH_TIME:g} s: tilt (deg)"
    rows.append(Check(name, "wall_tilt", u, f"< {PUSH_TILT:g}", 0.0, PUSH_TILT, "range", WALL,
                      curve="wall", x=u, panel="tilt (deg)"))  # fmt: skip
    speed = -SPEED_UNIT * u * MM_PER_M
    name = f"backing off the wall at u={-u}: speed (mm/s)"
    rows.append(_near(name, "wall_reverse", -u, speed, DRIVE, SPEED_TOLERANCE, curve="wall",
                      x=-u, panel="speed along heading (mm/s)"))  # fmt: skip
    return rows


def table() -> tuple[Check, ...]:
    """Every fidelity check, in the order the tool prints them."""
    return tuple(_motion_rows() + _ir_rows() + _light_rows() + _wall_rows())


# --- Placement: put a sensor where a check needs it ------------------------------------


def body_frame(physics: NamedReadings) -> tuple[np.ndarray, np.ndarray]:
    """The robot frame's world position (3,) and rotation matrix (3, 3), from its readings."""
    layout = physics.arena.layout
    rotation = np.zeros(9)
    mj.mju_quat2Mat(rotation, np.asarray(physics.rows[0, layout.body_quat], dtype=np.float64))
    return np.asarray(layout.position(physics.rows)[0]), rotation.reshape(3, 3)


def sensor_in_body(physics: NamedReadings, sensor: int) -> tuple[np.ndarray, np.ndarray]:
    """Position (2,) and unit axis (2,) of a sensor in the robot's frame, in the plane."""
    positions, axes = physics.sensor_frames()
    centre, rotation = body_frame(physics)
    local = (positions[sensor] - centre) @ rotation
    axis = axes[sensor] @ rotation
    return local[:2], axis[:2] / np.linalg.norm(axis[:2])


def place_sensor(
    physics: NamedReadings,
    sensor: int,
    target: np.ndarray,
    distance: float,
    bearing: float,
    off_axis: float = 0.0,
) -> None:
    """Put the robot at rest so a sensor looks along `bearing` (rad) at `target`, `distance` off.

    With `off_axis` (rad) the sensor stays where it is but turns that far counter-clockwise,
    so the target lies that far off its axis.
    """
    position, axis = sensor_in_body(physics, sensor)
    heading = bearing + off_axis - np.arctan2(axis[1], axis[0])
    c, s = np.cos(heading), np.sin(heading)
    look = np.array([np.cos(bearing), np.sin(bearing)])
    offset = np.array([c * position[0] - s * position[1], s * position[0] + c * position[1]])
    x, y = np.asarray(target[:2]) - distance * look - offset
    physics.place_robot(float(x), float(y), float(heading))


def _unit(vector: np.ndarray) -> np.ndarray:
    return vector / np.linalg.norm(vector)


def _crossing(offsets: np.ndarray, level: np.ndarray, at: float) -> float:
    """Where `level` (rising along `offsets`) first reaches `at`, linearly interpolated."""
    k = int(np.argmax(level >= at))
    if k == 0:
        return float(offsets[0])
    t = (at - level[k - 1]) / (level[k] - level[k - 1])
    return float(offsets[k - 1] + t * (offsets[k] - offsets[k - 1]))


@dataclasses.dataclass(frozen=True)
class WallRun:
    """One phase of a run against the wall: per control step, after each step."""

    wheel_speeds: np.ndarray
    """(n, 2) the task's wheel-speed reading (command units)."""
    poses: np.ndarray
    """(n, 3) x, y (m) and heading (rad)."""
    depth: np.ndarray
    """(n,) how far the rim is past the wall's face (m; negative: a gap)."""
    tilt: np.ndarray
    """(n,) angle (rad) between the robot's vertical and the world's."""


# --- The rig: the real task, and the robot put where a manoeuvre needs it ---------------


class Robot(NamedReadings):
    """One robot of a physics backend under the task's rules, with the named readings of
    `KheperaPhysics`: what the manoeuvres drive and read, on either backend."""

    def __init__(self, config: TaskConfig, seed: int, physics: PhysicsName = "mujoco"):
        self.arena: Arena = load_arena(config.model or None)
        self.dt = config.control_timestep
        substeps = config.substeps(self.arena.model.opt.timestep)
        self.world = make_robots(physics, self.arena, 1, substeps)
        self.rules = Foraging(self.arena, [config], world_random([seed]))
        self.observation = self.rules.reset(self.world)

    @property
    def rows(self) -> np.ndarray:
        """(1, nsensordata) the robot's readings."""
        return self.world.rows

    def step(self, left: float, right: float) -> dict[str, Any]:
        """One control step at wheel commands (left, right); the task's observations."""
        self.world.step(self.rules.clip(np.array([[left, right]], dtype=np.float64)))
        self.observation = self.rules.after_step(self.world)
        return self.observation

    def place_robot(self, x: float, y: float, heading: float) -> None:
        """Put the robot at rest at a pose, its readings those of the backend's own sensors."""
        self.world.place(0, x, y, heading)
        self.world.sense()


class Rig:
    """One robot under the task's rules, with the placements the manoeuvres need."""

    def __init__(
        self, config: TaskConfig | None = None, seed: int = 0, physics: PhysicsName = "mujoco"
    ):
        self.physics = Robot(config or TaskConfig(), seed, physics)
        self.arena = self.physics.arena
        self.dt = self.physics.dt
        self.ir = InfraRed(self.arena)
        self.rng = np.random.default_rng(seed)
        self._light: dict[str, Light] = {}
        self._once: dict[str, Any] = {}

    def once(self, key: str, compute: Callable[[], Any]) -> Any:
        """A manoeuvre that several rows read (a whole scan, a run): computed on first use."""
        if key not in self._once:
            self._once[key] = compute()
        return self._once[key]

    def light(self, mode: LightModelName = "proxy") -> Light:
        if mode not in self._light:
            self._light[mode] = Light(self.arena, mode)
        return self._light[mode]

    def noise(self) -> np.ndarray:
        """(NOISY_SAMPLES, 8) uniform numbers in [0, 1): one row per noisy reading."""
        return self.rng.random((NOISY_SAMPLES, 8))

    # Motion -------------------------------------------------------------------

    def drive(self, left: float, right: float) -> np.ndarray:
        """From rest at OPEN_FLOOR: (steps, 3) poses after the transient, heading unwrapped."""
        p = self.physics
        duration = TRANSIENT + WINDOW
        reach = abs(max(left, right, key=abs)) * SPEED_UNIT * duration + self.arena.robot_radius
        self._require_room(np.array([*OPEN_FLOOR, self.sensor_height()]), reach)
        p.place_robot(*OPEN_FLOOR, 0.0)
        p.rules.energy[:] = 1.0  # a run must not end in a starvation respawn
        dt = self.dt
        poses = []
        for step in range(int(round(duration / dt))):
            p.step(left, right)
            if step + 1 >= int(round(TRANSIENT / dt)):
                poses.append(p.pose())
        poses = np.array(poses)
        poses[:, 2] = np.unwrap(poses[:, 2])
        return poses

    def _speed(self, poses: np.ndarray) -> float:
        """Signed speed (mm/s) along the first pose's heading, from the first to the last."""
        start, end = poses[0], poses[-1]
        forward = np.array([np.cos(start[2]), np.sin(start[2])])
        elapsed = (len(poses) - 1) * self.dt
        return float((end[:2] - start[:2]) @ forward / elapsed * MM_PER_M)

    def straight_speed(self, u: float) -> float:
        """Signed forward speed (mm/s) at command u on both wheels."""
        return self._speed(self.drive(u, u))

    def yaw_rate(self, u: float) -> float:
        """Yaw rate (rad/s, counter-clockwise positive) at -u left, +u right."""
        poses = self.drive(-u, u)
        elapsed = (len(poses) - 1) * self.dt
        return float((poses[-1, 2] - poses[0, 2]) / elapsed)

    def against_wall(self, phases: Sequence[tuple[float, float]]) -> list[WallRun]:
        """From rest facing the flat wall, the rim STALL_GAP off it: each (command, seconds)
        phase driven on both wheels in turn, recorded step by step."""
        p = self.physics
        wall, look = self._wall_point(), np.array([np.cos(WALL_BEARING), np.sin(WALL_BEARING)])
        radius = self.arena.robot_radius
        x, y = wall[:2] - (radius + STALL_GAP) * look
        p.place_robot(float(x), float(y), WALL_BEARING)
        p.rules.energy[:] = 1.0
        dt = self.dt
        runs = []
        for command, seconds in phases:
            speeds, poses, depth, tilt = [], [], [], []
            for _ in range(int(round(seconds / dt))):
                observation = p.step(command, command)
                speeds.append(np.array(observation["wheel_speeds"][0], dtype=np.float64))
                poses.append(p.pose())
                centre, rotation = body_frame(p)
                depth.append(radius - (wall[:2] - centre[:2]) @ look)
                vertical = rotation[2, 2]
                tilt.append(np.arccos(np.clip(vertical, -1.0, 1.0)))
            runs.append(WallRun(np.array(speeds), np.array(poses), np.array(depth),
                                np.array(tilt)))  # fmt: skip
        return runs

    def stall_reading(self, u: float) -> tuple[float, float]:
        """Mean wheel-speed reading, left and right, pressed head on against the wall at u."""
        (run,) = self.against_wall([(u, TRANSIENT + WINDOW)])
        skip = int(round(TRANSIENT / self.dt))
        left, right = np.mean(run.wheel_speeds[skip:], axis=0)
        return float(left), float(right)

    def wall_push(self) -> dict[str, float]:
        """Push into the wall at PUSH_COMMAND, then back off: depth (mm), tilt (deg) while
        pushing, and the speed (mm/s, along the heading) after the reversal's transient."""

        def push() -> dict[str, float]:
            pushing, backing = self.against_wall(
                [(PUSH_COMMAND, PUSH_TIME), (-PUSH_COMMAND, TRANSIENT + WINDOW)]
            )
            skip = int(round(TRANSIENT / self.dt))
            return {
                "depth": float(np.max(pushing.depth) * MM_PER_M),
                "tilt": float(np.degrees(np.max(pushing.tilt))),
                "speed": self._speed(backing.poses[skip - 1 :]),
            }

        return self.once("wall_push", push)

    # Placement ----------------------------------------------------------------

    def sensor_height(self) -> float:
        """Height of the sensors above the floor with the robot at rest (m)."""
        return float(self.physics.sensor_frames()[0][LIGHT_SENSOR, 2])

    def sensor_in_body(self, sensor: int) -> tuple[np.ndarray, np.ndarray]:
        return sensor_in_body(self.physics, sensor)

    def place_sensor(
        self, sensor: int, target: np.ndarray, distance: float, bearing: float,
        off_axis: float = 0.0,
    ) -> None:  # fmt: skip
        place_sensor(self.physics, sensor, target, distance, bearing, off_axis)

    def rim_gap(self, sensor: int) -> float:
        """Distance from a sensor to the robot's rim along its axis (m)."""
        position, axis = self.sensor_in_body(sensor)
        along = position @ axis
        return float(-along + np.sqrt(along**2 - position @ position + self.arena.robot_radius**2))

    def _room(self, point: np.ndarray) -> np.ndarray:
        """Distance to the nearest wall or lamp in ROOM_RAYS directions (-1: nothing)."""
        angles = np.linspace(0.0, 2.0 * np.pi, ROOM_RAYS, endpoint=False)
        directions = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=1)
        return self.arena.clearance(point, directions)

    def _require_room(self, point: np.ndarray, reach: float) -> None:
        clearance = self._room(point)
        if np.any((clearance >= 0.0) & (clearance < reach)):
            raise ArenaError(
                f"fidelity: less than {reach:.3f} m of free floor around {point[:2]}; the arena"
                " changed, move OPEN_FLOOR in emorl/world/fidelity.py"
            )

    def _wall_point(self) -> np.ndarray:
        """Where the ray from OPEN_FLOOR along WALL_BEARING meets the flat wall (sensor height)."""
        start = np.array([*OPEN_FLOOR, self.sensor_height()])
        look = np.array([np.cos(WALL_BEARING), np.sin(WALL_BEARING), 0.0])
        return start + self.arena.clearance(start, look[None])[0] * look

    def lamp_sight(self, lamp: int, angles: np.ndarray) -> np.ndarray:
        """Free distance (m) from a lamp's centre, in the plane of its light, along each
        direction (rad): to the first wall or other lamp, infinite if none."""
        centre, radius = self.arena.lamp_positions()[lamp], self.arena.lamp_radius(lamp)
        directions = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=1)
        margin = radius + RAY_OFFSET
        free = np.array([self.arena.clearance(centre + margin * d, d[None])[0] for d in directions])
        return np.where(free < 0.0, np.inf, free + margin)

    # Senses -------------------------------------------------------------------

    def ir_counts(self, noisy: bool = False) -> np.ndarray:
        """(8,) IR counts at the robot's pose: clean, or the mean of NOISY_SAMPLES noisy ones.

        The one place the checks turn the physics' IR readings into counts.
        """
        ranges, incidence = self.physics.ir_ranges()[None], self.physics.ir_incidence()[None]
        if not noisy:
            return self.ir.clean(ranges, incidence)[0]
        many = lambda a: np.broadcast_to(a, (NOISY_SAMPLES, *a.shape[1:]))  # noqa: E731
        return np.mean(self.ir.read(many(ranges), many(incidence), self.noise(), self.noise()), 0)

    def ir_facing_wall(self, distance: float) -> tuple[np.ndarray, np.ndarray]:
        """Clean and mean noisy counts of the front sensors `distance` from a flat wall."""
        self.place_sensor(FRONT_SENSORS[0], self._wall_point(), distance, WALL_BEARING)
        front = list(FRONT_SENSORS)
        return self.ir_counts()[front], self.ir_counts(noisy=True)[front]

    def ir_by_bearing(self, bearing: float) -> float:
        """Best clean count of the 8 sensors with IR_BEARING_LAMP at `bearing` (rad, robot
        frame), its surface IR_BEARING_GAP from the rim."""
        lamp = IR_BEARING_LAMP
        radius = self.arena.robot_radius
        apart = radius + IR_BEARING_GAP + self.arena.lamp_radius(lamp)

        def room() -> None:  # nothing but the lamp in IR range of any bearing's pose
            angles = np.linspace(0.0, 2.0 * np.pi, ROOM_RAYS, endpoint=False)
            reach = apart + 2.0 * radius + self.ir.range
            if np.any(self.lamp_sight(lamp, angles) < reach):
                raise ArenaError(
                    f"fidelity: less than {reach:.3f} m of free floor around lamp {lamp}; move"
                    " IR_BEARING_LAMP in emorl/world/fidelity.py"
                )

        self.once("ir_bearing_room", room)
        centre = self.arena.lamp_positions()[lamp][:2]
        x, y = centre - apart * np.array([np.cos(bearing), np.sin(bearing)])
        self.physics.place_robot(float(x), float(y), 0.0)
        return float(np.max(self.ir_counts()))

    def ir_incidence(self, distance: float, angle: float) -> float:
        """Clean counts of IR_INCIDENCE_SENSOR `distance` (m) from the flat wall along its
        axis, the axis `angle` (rad) off the wall's normal."""
        sensor = IR_INCIDENCE_SENSOR
        self.place_sensor(sensor, self._wall_point(), distance, WALL_BEARING + angle)
        return float(self.ir_counts()[sensor])

    def light_counts(
        self,
        lamp: int = LIGHT_LAMP,
        mode: LightModelName = "proxy",
        lit: bool = True,
        noisy: bool = False,
    ) -> float:
        """Counts of LIGHT_SENSOR at the robot's pose with only `lamp` on (if `lit`): clean,
        or the mean of NOISY_SAMPLES noisy readings. The one place the checks read light."""
        light = self.light(mode)
        mask = np.zeros((1, self.arena.n_lamps), dtype=bool)
        mask[0, lamp] = lit
        positions, axes = self.physics.sensor_frames()
        signal = light.contributions(positions[None], axes[None], mask).sum(axis=1)
        if not noisy:
            return float(light.counts(signal)[0, LIGHT_SENSOR])
        noisy_counts = light.read(np.repeat(signal, NOISY_SAMPLES, axis=0), self.noise())
        return float(np.mean(noisy_counts, axis=0)[LIGHT_SENSOR])

    def light_on_axis(
        self,
        distance: float,
        mode: LightModelName = "proxy",
        lamp: int = LIGHT_LAMP,
        bearing: float = LIGHT_BEARING,
        lit: bool = True,
    ) -> tuple[float, float]:
        """Clean and mean noisy counts of LIGHT_SENSOR looking at one lamp `distance` away."""
        target = self.arena.lamp_positions()[lamp]
        self.place_sensor(LIGHT_SENSOR, target, distance, bearing)
        return self.light_counts(lamp, mode, lit), self.light_counts(lamp, mode, lit, noisy=True)

    def light_off_axis(self, distance: float, angle: float) -> float:
        """Clean counts of LIGHT_SENSOR `distance` from LIGHT_LAMP, the lamp `angle` (rad)
        off its axis."""
        target = self.arena.lamp_positions()[LIGHT_LAMP]
        self.place_sensor(LIGHT_SENSOR, target, distance, LIGHT_BEARING, off_axis=angle)
        return self.light_counts(LIGHT_LAMP)

    def long_sight(self) -> tuple[int, float]:
        """The lamp and the look direction (rad) of the on-axis 50 W curve: the middle of the
        widest fan of directions in which the robot fits whole at the farthest distance."""

        def search() -> tuple[int, float]:
            position, axis = self.sensor_in_body(LIGHT_SENSOR)
            need = max(d for d, _ in LIGHT_50W) + position @ axis + self.arena.robot_radius
            angles = np.linspace(0.0, 2.0 * np.pi, SIGHT_DIRECTIONS, endpoint=False)
            best = (0, 0, 0.0)  # fan width, lamp, direction
            for lamp in range(self.arena.n_lamps):
                clear = self.lamp_sight(lamp, angles) >= need
                if clear.all():
                    return lamp, 0.0
                start = int(np.argmin(clear))  # the fans, read from a blocked direction on
                run = 0
                for k in range(1, SIGHT_DIRECTIONS + 1):
                    if clear[(start + k) % SIGHT_DIRECTIONS]:
                        run += 1
                        if run > best[0]:
                            middle = angles[(start + k - run // 2) % SIGHT_DIRECTIONS]
                            best = (run, lamp, float(middle))
                    else:
                        run = 0
            if best[0] == 0:
                raise ArenaError(
                    f"fidelity: no lamp has {need:.3f} m of clear floor in any direction for"
                    " the on-axis light curve (LIGHT_50W in emorl/world/fidelity.py)"
                )
            _, lamp, direction = best
            return lamp, direction + np.pi  # the sensor looks back at the lamp

        return self.once("long_sight", search)

    def light_far_axis(self, distance: float) -> float:
        """Clean counts of LIGHT_SENSOR on the axis of the `long_sight` lamp, `distance` off."""
        lamp, bearing = self.long_sight()
        self.place_sensor(LIGHT_SENSOR, self.arena.lamp_positions()[lamp], distance, bearing)
        return self.light_counts(lamp)

    def touching_distance(self, lamp: int = LIGHT_LAMP) -> float:
        """Sensor-to-lamp-centre distance (m) when the rim touches the lamp on the axis."""
        return self.arena.lamp_radius(lamp) + self.rim_gap(LIGHT_SENSOR)

    def light_occluded(self) -> tuple[float, float]:
        """Counts looking at a lamp through an inner wall at OCCLUSION_DISTANCE."""
        lamp = OCCLUSION_LAMP
        reading = self.light_on_axis(OCCLUSION_DISTANCE, lamp=lamp, bearing=OCCLUSION_BEARING)
        position, axis = self.physics.sensor_frames()
        free = self.arena.clearance(position[LIGHT_SENSOR], axis[LIGHT_SENSOR][None])[0]
        if not 0.0 <= free < OCCLUSION_DISTANCE - self.arena.lamp_radius(lamp):
            raise ArenaError(
                "fidelity: no wall between the sensor and the lamp; the arena changed, move"
                " OCCLUSION_* in emorl/world/fidelity.py"
            )
        return reading

    def light_approach(self, distances: Sequence[float] | None = None) -> np.ndarray:
        """(n, 2) distance (m) and clean counts from touching the lamp to far away."""
        if distances is None:
            distances = (self.touching_distance(), *LIGHT_APPROACH)
        return np.array([(d, self.light_on_axis(d)[0]) for d in distances])

    def wall_end(self) -> tuple[np.ndarray, np.ndarray]:
        """The free end corner (2,) of PENUMBRA_WALL that bounds PENUMBRA_LAMP's shadow, and
        the unit direction (2,) from the lamp past it: the edge line."""
        model, scene = self.arena.model, self.arena.scene
        geom = mj.mj_name2id(model, mj.mjtObj.mjOBJ_GEOM, PENUMBRA_WALL)
        if geom < 0 or model.geom_type[geom] != mj.mjtGeom.mjGEOM_BOX:
            raise ArenaError(
                f"fidelity: the arena has no box geom '{PENUMBRA_WALL}' for the penumbra; set"
                " PENUMBRA_WALL in emorl/world/fidelity.py"
            )
        half = model.geom_size[geom, :2]
        rotation = scene.geom_xmat[geom].reshape(3, 3)[:2, :2]
        signs = np.array([(1, 1), (1, -1), (-1, 1), (-1, -1)])
        corners = scene.geom_xpos[geom][:2] + (signs * half) @ rotation.T
        lamp = self.arena.lamp_positions()[PENUMBRA_LAMP][:2]
        ahead = _unit(scene.geom_xpos[geom][:2] - lamp)
        offsets = corners - lamp
        angles = np.arctan2(ahead[0] * offsets[:, 1] - ahead[1] * offsets[:, 0], offsets @ ahead)
        height = self.sensor_height()
        for corner in corners[[np.argmin(angles), np.argmax(angles)]]:
            edge = _unit(corner - lamp)
            room = self._room(np.array([*(corner + PENUMBRA_BEHIND * edge), height]))
            if np.all(room >= PENUMBRA_HALF_SPAN):  # enclosed, and the scan on open floor
                return corner, edge
        raise ArenaError(
            f"fidelity: neither end of '{PENUMBRA_WALL}' has open floor {_mm(PENUMBRA_BEHIND)}"
            " behind it from the lamp; set PENUMBRA_* in emorl/world/fidelity.py"
        )

    def penumbra_scan(self) -> tuple[np.ndarray, np.ndarray]:
        """(n,) offsets (m) across the edge line, from the shaded side, and (n,) clean counts
        of LIGHT_SENSOR looking at PENUMBRA_LAMP from each, PENUMBRA_BEHIND past the end."""

        def scan() -> tuple[np.ndarray, np.ndarray]:
            corner, edge = self.wall_end()
            lamp = self.arena.lamp_positions()[PENUMBRA_LAMP]
            across = np.array([-edge[1], edge[0]])
            steps = int(round(PENUMBRA_HALF_SPAN / PENUMBRA_STEP))
            offsets = PENUMBRA_STEP * np.arange(-steps, steps + 1)
            counts = []
            for offset in offsets:
                point = corner + PENUMBRA_BEHIND * edge + offset * across
                look = lamp[:2] - point
                bearing = float(np.arctan2(look[1], look[0]))
                self.place_sensor(LIGHT_SENSOR, lamp, float(np.linalg.norm(look)), bearing)
                counts.append(self.light_counts(PENUMBRA_LAMP))
            counts = np.array(counts)
            if counts[0] < counts[-1]:  # lit first: turn the scan to start in the shade
                offsets, counts = -offsets[::-1], counts[::-1]
            return offsets, counts

        return self.once("penumbra_scan", scan)

    def penumbra_width(self) -> float:
        """Width (mm) of the shadow edge between PENUMBRA_LEVELS of shaded .. lit."""
        offsets, counts = self.penumbra_scan()
        shaded, lit = counts[0], counts[-1]
        if shaded - lit < PENUMBRA_CONTRAST:
            raise ArenaError(
                f"fidelity: the penumbra scan of lamp {PENUMBRA_LAMP} by '{PENUMBRA_WALL}' shows"
                f" no shadow edge ({shaded:.0f} vs {lit:.0f} counts); set PENUMBRA_*"
            )
        level = (shaded - counts) / (shaded - lit)
        low, high = (_crossing(offsets, level, at) for at in PENUMBRA_LEVELS)
        return abs(high - low) * MM_PER_M


# --- Manoeuvres: each turns a check's argument into its simulated values -------------------


def _monotone_violations(rig: Rig, _: float) -> tuple[float, ...]:
    counts = rig.light_approach()[:, 1]
    return (float(np.sum(np.diff(counts) < 0.0)),)


MANOEUVRES: dict[str, Callable[[Rig, Any], tuple[float, ...]]] = {
    "straight": lambda rig, u: (rig.straight_speed(u),),
    "spin": lambda rig, u: (rig.yaw_rate(u),),
    "ir_clean": lambda rig, d: tuple(rig.ir_facing_wall(d)[0]),
    "ir_noisy": lambda rig, d: tuple(rig.ir_facing_wall(d)[1]),
    "ir_bearing": lambda rig, bearing: (rig.ir_by_bearing(bearing),),
    "ir_incidence": lambda rig, arg: (rig.ir_incidence(*arg),),
    "light_dark": lambda rig, d: (rig.light_on_axis(d, lit=False)[0],),
    "light_clean": lambda rig, d: (rig.light_on_axis(d)[0],),
    "light_touch_clean": lambda rig, _: (rig.light_on_axis(rig.touching_distance())[0],),
    "light_touch_noisy": lambda rig, _: (rig.light_on_axis(rig.touching_distance())[1],),
    "light_occluded_clean": lambda rig, _: (rig.light_occluded()[0],),
    "light_occluded_noisy": lambda rig, _: (rig.light_occluded()[1],),
    "light_monotone": _monotone_violations,
    "light_50w": lambda rig, d: (rig.light_far_axis(d),),
    "light_angle": lambda rig, arg: (rig.light_off_axis(*arg),),
    "light_simulator": lambda rig, d: (
        rig.light_on_axis(max(d, LIGHT_SIM_ZERO), mode="khepera-simulator")[0],
    ),
    "penumbra": lambda rig, _: (rig.penumbra_width(),),
    "stall": lambda rig, u: rig.stall_reading(u),
    "wall_depth": lambda rig, _: (rig.wall_push()["depth"],),
    "wall_tilt": lambda rig, _: (rig.wall_push()["tilt"],),
    "wall_reverse": lambda rig, _: (rig.wall_push()["speed"],),
}

TRACES: dict[str, Callable[[Rig], tuple[np.ndarray, np.ndarray]]] = {
    "penumbra": lambda rig: (rig.penumbra_scan()[0] * MM_PER_M, rig.penumbra_scan()[1]),
}
"""Manoeuvres whose figure also shows what they measured on the way (x, y in the curve's
`trace_label` units): the penumbra's scan across the edge."""


@dataclasses.dataclass(frozen=True)
class Result:
    """A check's simulated values and the bounds they were held to (derived rows resolved)."""

    check: Check
    values: tuple[float, ...]
    target: float
    low: float
    high: float
    trace: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def passed(self) -> bool:
        return all(self.low <= v <= self.high for v in self.values)

    @property
    def reference(self) -> str:
        """The reference as printed: a derived one with its value at this run."""
        if self.check.basis is None:
            return self.check.reference
        return f"{self.target:.1f} = {self.check.reference}"


def measure(check: Check, rig: Rig) -> Result:
    """Run one check's manoeuvre on the rig (and, for a derived reference, its basis)."""
    values = MANOEUVRES[check.manoeuvre](rig, check.argument)
    basis = None
    if check.basis is not None:
        manoeuvre, argument = check.basis
        basis = MANOEUVRES[manoeuvre](rig, argument)[0]
    target, low, high = check.bounds(basis)
    trace = TRACES[check.manoeuvre](rig) if check.manoeuvre in TRACES else None
    return Result(check, tuple(float(v) for v in values), target, low, high, trace)


def run(checks: Sequence[Check] | None = None, rig: Rig | None = None) -> list[Result]:
    """Measure every check (default: the whole table) on one rig."""
    rig = rig or Rig()
    return [measure(check, rig) for check in (table() if checks is None else checks)]


def format_value(values: Sequence[float]) -> str:
    return " / ".join(f"{v:.4g}" if abs(v) < 10 else f"{v:.1f}" for v in values)


def format_table(results: Sequence[Result]) -> str:
    """A plain-text table: check | simulated | reference | tolerance | pass."""
    header = ("check", "simulated", "reference", "tolerance", "pass")
    rows = [
        (
            r.check.name,
            format_value(r.values),
            r.reference,
            r.check.tolerance,
            "yes" if r.passed else "NO",
        )
        for r in results
    ]
    widths = [max(len(row[i]) for row in (header, *rows)) for i in range(len(header))]
    lines = [
        " | ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True))
        for row in (header, tuple("-" * w for w in widths), *rows)
    ]
    return "\n".join(line.rstrip() for line in lines)


# --- Figures: one per curve, drawn from the same results the table prints ---------------

FIGURE_PANEL_SIZE = (4.6, 3.4)
"""Inches of one panel of a figure."""
FIGURE_MIN_WIDTH = 6.4
"""Inches: a figure of one panel is this wide, so that its title and labels fit."""
BAND_ALPHA = 0.25
"""Opacity of the shaded tolerance band."""
AXIS_PAD = 0.05
"""Share of the data's range added above and below; an open band is drawn to the edge."""
MARKERS = ("o", "s")
"""Markers of a row's first and second simulated value."""


def _limits(results: Sequence[Result]) -> tuple[float, float]:
    """y limits that show every value and every finite bound, padded."""
    numbers = [v for r in results for v in (*r.values, r.target, r.low, r.high)]
    finite = [v for v in numbers if math.isfinite(v)]
    low, high = min(finite), max(finite)
    pad = AXIS_PAD * (high - low) or AXIS_PAD * max(abs(high), 1.0)
    return low - pad, high + pad


def _draw_panel(ax: Any, curve: Curve, rows: Sequence[Result]) -> None:
    bottom, top = _limits(rows)
    xs = np.array([r.check.x for r in rows])
    lows = np.clip([r.low for r in rows], bottom, top)
    highs = np.clip([r.high for r in rows], bottom, top)
    if len(rows) > 1:
        ax.fill_between(xs, lows, highs, alpha=BAND_ALPHA, color="tab:green", label="tolerance")
    else:
        ax.axhspan(lows[0], highs[0], alpha=BAND_ALPHA, color="tab:green", label="tolerance")
        ax.set_xticks(xs)  # one point: its x is a label, not a scale
    targets = np.array([r.target for r in rows])
    if np.isfinite(targets).any():
        ax.plot(xs, targets, "k--x", lw=0.8, label="reference")
    for k in range(len(rows[0].values)):
        ys = np.array([r.values[k] for r in rows])
        name = curve.values[k] if k < len(curve.values) else f"value {k + 1}"
        ax.plot(xs, ys, marker=MARKERS[k % len(MARKERS)], ms=4, lw=1.0, label=name)
    missed = [(r.check.x, v) for r in rows if not r.passed for v in r.values]
    if missed:
        mx, my = zip(*missed, strict=True)
        ax.scatter(mx, my, s=70, facecolors="none", edgecolors="red", label="misses", zorder=3)
    ax.set_ylim(bottom, top)
    ax.grid(True, alpha=0.3)


def draw(results: Sequence[Result], out: Path) -> list[Path]:
    """One PNG per curve with rows among `results`, written into `out`; their paths."""
    import matplotlib

    matplotlib.use("Agg")  # headless: figures go to files, never to a screen
    import matplotlib.pyplot as plt

    from emorl.experiments.figures import save

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for curve in CURVES:
        rows = [r for r in results if r.check.curve == curve.key]
        if not rows:
            continue
        panels = list(dict.fromkeys(r.check.panel for r in rows))
        traces = [r.trace for r in rows if r.trace is not None]
        n = len(panels) + len(traces)
        width, height = FIGURE_PANEL_SIZE
        size = (max(width * n, FIGURE_MIN_WIDTH), height)
        fig, axes = plt.subplots(1, n, figsize=size, squeeze=False)
        for ax, panel in zip(axes[0], panels, strict=False):
            _draw_panel(ax, curve, [r for r in rows if r.check.panel == panel])
            ax.set_xlabel(curve.x_label)
            ax.set_ylabel(curve.y_label or panel)
            if panel and curve.y_label:
                ax.set_title(panel, fontsize="medium")
        for ax, (x, y) in zip(axes[0, len(panels) :], traces, strict=True):
            ax.plot(x, y, lw=1.0, color="tab:blue")
            ax.set_xlabel(curve.trace_label[0])
            ax.set_ylabel(curve.trace_label[1])
            ax.set_title("the scan", fontsize="medium")
            ax.grid(True, alpha=0.3)
        axes[0, 0].legend(fontsize="small")
        fig.suptitle(curve.title, fontsize="medium")
        paths.append(save(fig, out / f"{curve.key}.png"))
    return paths


# --- The command ---------------------------------------------------------------------------

DEFAULT_OUT = "fidelity"
"""Folder (in the current one) the figures go to unless --out names another."""


@dataclasses.dataclass(frozen=True)
class FidelityOptions:
    """The simulated Khepera against reference curves: prints the table, draws one figure
    per curve, exits 1 if any row misses."""

    model: str = ""
    """Arena MJCF to check; empty: the bundled one."""
    seed: int = 0
    """Seed of the task and of the sensor noise."""
    out: Path = Path(DEFAULT_OUT)
    """Folder for the figures."""
    physics: PhysicsName = "mujoco"
    """Physics backend to check: 'mujoco' (C) or 'warp' (MuJoCo Warp, the same tolerances)."""


def main(options: FidelityOptions) -> int:
    """`emorl fidelity`: print the table and its sources, draw the curves; 1 if a row misses.

    Bad input (a missing or malformed model, --out naming a file) raises ValueError with one
    line, which `emorl.cli.main` prints.
    """
    out = Path(options.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: exists and is not a folder; name a folder for the figures")
    if options.seed < 0:
        raise ValueError(f"--seed {options.seed}: must be an integer >= 0")

    rig = Rig(TaskConfig(model=options.model), seed=options.seed, physics=options.physics)
    results = run(rig=rig)
    print(format_table(results))

    print("\nsources:")
    for source in dict.fromkeys(r.check.source for r in results):
        print(f"  - {source}")
    print(f"\nsim wheel separation {rig.arena.layout.axle * MM_PER_M:.1f} mm", end="")
    print(f" (reference axle {REFERENCE_AXLE * MM_PER_M:.0f} mm)")
    print("light approach on axis (proxy, clean): distance mm -> counts")
    for distance, counts in rig.light_approach():
        print(f"  {distance * MM_PER_M:6.1f} -> {counts:5.1f}")

    paths = draw(results, out)
    print(f"\n{len(paths)} figures in {out}/")
    failed = [r.check.name for r in results if not r.passed]
    print(f"{len(results) - len(failed)}/{len(results)} checks pass")
    for name in failed:
        print(f"FAILED: {name}", file=sys.stderr)
    return 1 if failed else 0
