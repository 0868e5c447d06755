"""Fidelity of the simulated Khepera: standard manoeuvres against published figures.

The tool `tools/fidelity.py` prints these checks and `tests/test_world.py` asserts
them; both read the one table below, so a reference value or a tolerance cannot
differ between what we report and what we test. Motion is measured by driving the
real task (`make_environment`); the senses by placing the robot statically and
reading the task's own sensor models (`InfraRed`, `Light`).

Sources are those of docs/khepera.md (Khepera reference data) and the design, section 2.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import numpy as np
from dm_control.rl import control

from emorl.world.khepera import KheperaPhysics
from emorl.world.sensing import InfraRed, Light, LightModelName
from emorl.world.task import TaskConfig, make_environment

# --- The reference table: every reference value, tolerance and manoeuvre parameter ---------

DRIVE = "Khepera II driver code citing the K-Team manual: 1 unit = 8 mm/s"
KIKS = "KiKS axle 53 mm (Webots 52, Khepera Simulator 50)"
KSIM_IR = "Khepera Simulator IR model, flat wall head on"
KSIM_LIGHT = "Khepera Simulator light formula (cos(1.5 theta), linear over 250 mm)"
SENSOR = "Khepera I light sensor: ~500 dark, ~50 brightest; tolerance = its +-5 % noise"
OURS = "our check: the occlusion test is meaningful only if the lamp is bright there"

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
LIGHT_FAR = 0.7
"""A lamp across the arena (m): it still glows faintly, but reads close to dark."""
LIGHT_FAR_TOLERANCE = 50.0
"""Counts a lamp across the arena may read below dark: 10 % of the dark reading."""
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

OPEN_FLOOR = (-0.2, -0.3)
"""A point of the arena (m) with room all round for the runs: the lamp-less south-west room."""
ROOM_RAYS = 16
"""Directions in which OPEN_FLOOR is checked for room before a run."""
WALL_BEARING = -np.pi / 2
"""Direction (rad) from OPEN_FLOOR to the flat wall used for the IR curve (the south wall)."""


@dataclasses.dataclass(frozen=True)
class Check:
    """One row of the fidelity table: what to measure and what it must come to."""

    name: str
    manoeuvre: str
    """Key into MANOEUVRES; `argument` is passed to it."""
    argument: float
    reference: str
    low: float
    high: float
    tolerance: str
    source: str

    def passes(self, values: Sequence[float]) -> bool:
        return all(self.low <= v <= self.high for v in values)


def _near(
    name: str,
    manoeuvre: str,
    argument: float,
    reference: float,
    source: str,
    relative: float = 0.0,
    absolute: float = 0.0,
    reference_text: str | None = None,
) -> Check:
    """A check that passes within `relative` (fraction) or `absolute`, whichever is wider."""
    width = max(relative * abs(reference), absolute)
    tolerance = " or ".join(
        ([f"{relative:.0%}"] if relative else []) + ([f"{absolute:g}"] if absolute else [])
    )
    return Check(
        name, manoeuvre, argument, reference_text or f"{reference:g}",
        reference - width, reference + width, tolerance or "exact", source,
    )  # fmt: skip


def _mm(distance: float) -> str:
    return f"{distance * MM_PER_M:.0f} mm"


def table() -> tuple[Check, ...]:
    """Every fidelity check, in the order the tool prints them."""
    rows: list[Check] = []
    for u in COMMANDS:
        for v in (u, -u):
            speed = SPEED_UNIT * v * MM_PER_M
            name = f"straight speed u={v:+d} (mm/s)"
            rows.append(_near(name, "straight", v, speed, DRIVE, SPEED_TOLERANCE))
    for u in COMMANDS:
        for v in (u, -u):
            rate = 2.0 * SPEED_UNIT * v / REFERENCE_AXLE
            name = f"spin yaw rate u=+-{u} {'ccw' if v > 0 else 'cw'} (rad/s)"
            rows.append(
                _near(name, "spin", v, rate, f"{DRIVE}; {KIKS}", SPIN_TOLERANCE,
                      reference_text=f"{rate:.3f}")
            )  # fmt: skip
    for kind, manoeuvre in (("clean", "ir_clean"), ("noisy mean", "ir_noisy")):
        for distance, counts in IR_CURVE:
            name = f"IR s2/s3 {kind} at {_mm(distance)}"
            rows.append(_near(name, manoeuvre, distance, counts, KSIM_IR, IR_RELATIVE, IR_ABSOLUTE))
        distance, low, high = IR_BEYOND
        name = f"IR s2/s3 {kind} at {_mm(distance)}"
        rows.append(Check(name, manoeuvre, distance, f"{low}..{high}", low, high, "range", KSIM_IR))
    for name, manoeuvre, distance, counts in (
        (f"light dark (lamp off) at {_mm(LIGHT_DARK_DISTANCE)}", "light_dark",
         LIGHT_DARK_DISTANCE, LIGHT_DARK),
        ("light touching the lamp, clean", "light_touch_clean", 0.0, LIGHT_BRIGHT),
        ("light touching the lamp, noisy mean", "light_touch_noisy", 0.0, LIGHT_BRIGHT),
        ("light lamp behind a wall, clean", "light_occluded_clean", 0.0, LIGHT_DARK),
        ("light lamp behind a wall, noisy mean", "light_occluded_noisy", 0.0, LIGHT_DARK),
    ):  # fmt: skip
        rows.append(_near(name, manoeuvre, distance, counts, SENSOR, absolute=LIGHT_TOLERANCE))
    name = f"light far ({_mm(LIGHT_FAR)}), clean"
    rows.append(
        _near(name, "light_clean", LIGHT_FAR, LIGHT_DARK, SENSOR, absolute=LIGHT_FAR_TOLERANCE)
    )
    name = "light approach: brighter steps closer (count violations)"
    rows.append(_near(name, "light_monotone", 0.0, 0.0, SENSOR))
    lit = LIGHT_DARK - OCCLUSION_LIT_MARGIN
    name = f"light same distance as occluded, open floor ({_mm(OCCLUSION_DISTANCE)})"
    rows.append(
        Check(name, "light_clean", OCCLUSION_DISTANCE, f"<= {lit:g}", 0.0, lit, "bound", OURS)
    )
    for distance, counts in LIGHT_SIM_CURVE:
        name = f"light khepera-simulator mode at {_mm(distance)}"
        rows.append(
            _near(name, "light_simulator", distance, counts, KSIM_LIGHT,
                  absolute=LIGHT_SIM_TOLERANCE)
        )  # fmt: skip
    return tuple(rows)


# --- Placement: put a sensor where a check needs it ------------------------------------


def sensor_in_body(physics: KheperaPhysics, sensor: int) -> tuple[np.ndarray, np.ndarray]:
    """Position (2,) and unit axis (2,) of a sensor in the robot's frame, in the plane."""
    positions, axes = physics.sensor_frames()
    body = physics.arena.layout.robot_body
    rotation = physics.data.xmat[body].reshape(3, 3)
    local = (positions[sensor] - physics.data.xpos[body]) @ rotation
    axis = axes[sensor] @ rotation
    return local[:2], axis[:2] / np.linalg.norm(axis[:2])


def place_sensor(
    physics: KheperaPhysics, sensor: int, target: np.ndarray, distance: float, bearing: float
) -> None:
    """Put the robot at rest so a sensor looks along `bearing` (rad) at `target`, `distance` off."""
    position, axis = sensor_in_body(physics, sensor)
    heading = bearing - np.arctan2(axis[1], axis[0])
    c, s = np.cos(heading), np.sin(heading)
    look = np.array([np.cos(bearing), np.sin(bearing)])
    offset = np.array([c * position[0] - s * position[1], s * position[0] + c * position[1]])
    x, y = np.asarray(target[:2]) - distance * look - offset
    physics.place_robot(float(x), float(y), float(heading))


# --- The rig: the real task, and the robot put where a manoeuvre needs it ---------------


class Rig:
    """The task's environment, with the robot placements the manoeuvres need."""

    def __init__(self, config: TaskConfig | None = None, seed: int = 0):
        self.env: control.Environment = make_environment(config or TaskConfig(), seed)
        self.env.reset()
        self.physics: KheperaPhysics = self.env.physics
        self.arena = self.physics.arena
        self.ir = InfraRed(self.arena)
        self.rng = np.random.default_rng(seed)
        self._light: dict[str, Light] = {}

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
        reach = abs(max(left, right, key=abs)) * SPEED_UNIT * duration + self.robot_radius()
        self._require_room(np.array([*OPEN_FLOOR, self.sensor_height()]), reach)
        p.place_robot(*OPEN_FLOOR, 0.0)
        self.env.task.rules.energy[:] = 1.0  # a run must not end in a starvation respawn
        dt = self.env.control_timestep()
        poses = []
        for step in range(int(round(duration / dt))):
            self.env.step([left, right])
            if step + 1 >= int(round(TRANSIENT / dt)):
                poses.append(p.pose())
        poses = np.array(poses)
        poses[:, 2] = np.unwrap(poses[:, 2])
        return poses

    def straight_speed(self, u: float) -> float:
        """Signed forward speed (mm/s) at command u on both wheels."""
        poses = self.drive(u, u)
        start, end = poses[0], poses[-1]
        forward = np.array([np.cos(start[2]), np.sin(start[2])])
        elapsed = (len(poses) - 1) * self.env.control_timestep()
        return float((end[:2] - start[:2]) @ forward / elapsed * MM_PER_M)

    def yaw_rate(self, u: float) -> float:
        """Yaw rate (rad/s, counter-clockwise positive) at -u left, +u right."""
        poses = self.drive(-u, u)
        elapsed = (len(poses) - 1) * self.env.control_timestep()
        return float((poses[-1, 2] - poses[0, 2]) / elapsed)

    # Placement ----------------------------------------------------------------

    def robot_radius(self) -> float:
        return float(self.arena.model.geom_size[self.arena.layout.chassis_geom, 0])

    def sensor_height(self) -> float:
        """Height of the sensors above the floor with the robot at rest (m)."""
        return float(self.physics.sensor_frames()[0][LIGHT_SENSOR, 2])

    def sensor_in_body(self, sensor: int) -> tuple[np.ndarray, np.ndarray]:
        return sensor_in_body(self.physics, sensor)

    def place_sensor(self, sensor: int, target: np.ndarray, distance: float, bearing: float):
        place_sensor(self.physics, sensor, target, distance, bearing)

    def rim_gap(self, sensor: int) -> float:
        """Distance from a sensor to the robot's rim along its axis (m)."""
        position, axis = self.sensor_in_body(sensor)
        along = position @ axis
        return float(-along + np.sqrt(along**2 - position @ position + self.robot_radius() ** 2))

    def _require_room(self, point: np.ndarray, reach: float) -> None:
        angles = np.linspace(0.0, 2.0 * np.pi, ROOM_RAYS, endpoint=False)
        directions = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=1)
        clearance = self.arena.clearance(point, directions)
        if np.any((clearance >= 0.0) & (clearance < reach)):
            raise RuntimeError(
                f"fidelity: less than {reach:.3f} m of free floor around {point[:2]}; the arena"
                " changed, move OPEN_FLOOR in emorl/world/fidelity.py"
            )

    # Senses -------------------------------------------------------------------

    def ir_facing_wall(self, distance: float) -> tuple[np.ndarray, np.ndarray]:
        """Clean and mean noisy counts of the front sensors `distance` from a flat wall."""
        p = self.physics
        start = np.array([*OPEN_FLOOR, self.sensor_height()])
        look = np.array([np.cos(WALL_BEARING), np.sin(WALL_BEARING), 0.0])
        wall = start + self.arena.clearance(start, look[None])[0] * look
        self.place_sensor(FRONT_SENSORS[0], wall, distance, WALL_BEARING)
        ranges = np.broadcast_to(p.ir_ranges(), (NOISY_SAMPLES, *p.ir_ranges().shape))
        noisy = np.mean(self.ir.read(ranges, self.noise(), self.noise()), axis=0)
        front = list(FRONT_SENSORS)
        return self.ir.clean(ranges[:1])[0, front], noisy[front]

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
        light = self.light(mode)
        mask = np.zeros((1, self.arena.n_lamps), dtype=bool)
        mask[0, lamp] = lit
        positions, axes = self.physics.sensor_frames()
        signal = light.contributions(positions[None], axes[None], mask).sum(axis=1)
        noisy = np.mean(light.read(np.repeat(signal, NOISY_SAMPLES, axis=0), self.noise()), axis=0)
        return float(light.counts(signal)[0, LIGHT_SENSOR]), float(noisy[LIGHT_SENSOR])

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
            raise RuntimeError(
                "fidelity: no wall between the sensor and the lamp; the arena changed, move"
                " OCCLUSION_* in emorl/world/fidelity.py"
            )
        return reading

    def light_approach(self, distances: Sequence[float] | None = None) -> np.ndarray:
        """(n, 2) distance (m) and clean counts from touching the lamp to far away."""
        if distances is None:
            distances = (self.touching_distance(), *LIGHT_APPROACH)
        return np.array([(d, self.light_on_axis(d)[0]) for d in distances])


# --- Manoeuvres: each turns a check's argument into its simulated values -------------------


def _monotone_violations(rig: Rig, _: float) -> tuple[float, ...]:
    counts = rig.light_approach()[:, 1]
    return (float(np.sum(np.diff(counts) < 0.0)),)


MANOEUVRES: dict[str, Callable[[Rig, float], tuple[float, ...]]] = {
    "straight": lambda rig, u: (rig.straight_speed(u),),
    "spin": lambda rig, u: (rig.yaw_rate(u),),
    "ir_clean": lambda rig, d: tuple(rig.ir_facing_wall(d)[0]),
    "ir_noisy": lambda rig, d: tuple(rig.ir_facing_wall(d)[1]),
    "light_dark": lambda rig, d: (rig.light_on_axis(d, lit=False)[0],),
    "light_clean": lambda rig, d: (rig.light_on_axis(d)[0],),
    "light_touch_clean": lambda rig, _: (rig.light_on_axis(rig.touching_distance())[0],),
    "light_touch_noisy": lambda rig, _: (rig.light_on_axis(rig.touching_distance())[1],),
    "light_occluded_clean": lambda rig, _: (rig.light_occluded()[0],),
    "light_occluded_noisy": lambda rig, _: (rig.light_occluded()[1],),
    "light_monotone": _monotone_violations,
    "light_simulator": lambda rig, d: (
        rig.light_on_axis(max(d, LIGHT_SIM_ZERO), mode="khepera-simulator")[0],
    ),
}


@dataclasses.dataclass(frozen=True)
class Result:
    check: Check
    values: tuple[float, ...]

    @property
    def passed(self) -> bool:
        return self.check.passes(self.values)


def measure(check: Check, rig: Rig) -> Result:
    """Run one check's manoeuvre on the rig."""
    return Result(check, MANOEUVRES[check.manoeuvre](rig, check.argument))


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
            r.check.reference,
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
