"""The Khepera in its arena: loading the MJCF and a `Physics` with named accessors.

Tasks and tools read the robot through the methods of `KheperaPhysics`
(`ir_ranges()`, `wheel_speeds()`, `pose()`, ...) so that no code outside this
module indexes raw `data` arrays. The indices are resolved once per model, by
name, in `Layout`, which is also where a model lacking a required part is
refused with a one-line error naming the file and the part.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import mujoco as mj
import numpy as np
from dm_control import mujoco

ASSETS = Path(__file__).resolve().parent.parent / "assets"
if not ASSETS.is_dir():  # a source checkout keeps the assets beside the package
    ASSETS = Path(__file__).resolve().parents[2] / "assets"
ARENA_XML = ASSETS / "arena.xml"

N_IR = 8
RAY_SUFFIXES = ("", "_left", "_right")
"""Each IR sensor is a centre ray plus two side rays (its aperture)."""

ROBOT_GROUP = 2
OCCLUDER_GROUPS = (0, 1)
"""Geom groups a light ray can hit: walls and floor (0) and lamps (1), never the robot (2)."""

_SENSOR_STAGE = int(mj.mjtDisableBit.mjDSBL_SENSOR)
"""The disable flag of MuJoCo's sensor stage (see `KheperaPhysics.step`)."""
_RK4 = int(mj.mjtIntegrator.mjINT_RK4)
_XMAT_SIZE = 9
"""A frame's rotation in `site_xmat`: 3 x 3, row-major."""
_Z_AXIS_COLUMN = np.array([2, 5, 8])
"""Flat indices of a rotation's third column (the frame's z axis) within its 9 numbers."""

REQUIRED_NUMERICS = (
    "ir_table_distance",
    "ir_table_counts",
    "ir_ray_weights",
    "ir_noise",
    "ir_noise_floor",
    "light_table_irradiance",
    "light_table_counts",
    "light_noise",
    "light_simulator",
)


class ModelError(ValueError):
    """The MJCF file is missing, malformed, or lacks a part emorl needs."""


@dataclasses.dataclass(frozen=True)
class Layout:
    """Indices of the parts emorl uses, resolved by name once per compiled model."""

    ir_adr: np.ndarray
    """(8, 3) sensordata addresses of the rangefinders: centre, left and right ray."""
    sensor_site: np.ndarray
    """(8,) site ids of the IR/light sensors (their z axis is the sensor axis)."""
    sensor_axis_index: np.ndarray
    """(3, 8) flat indices into `site_xmat` of the sensors' z axes, x, y and z rows."""
    bumper_adr: int
    """sensordata address of the bumper's touch sensor."""
    wheel_qvel: np.ndarray
    """(2,) qvel addresses of the left and right wheel hinges."""
    wheel_gear: np.ndarray
    """(2,) actuator gears: wheel rad/s times gear = Khepera speed units."""
    root_qpos: int
    """qpos address of the robot's free joint."""
    root_qvel: int
    """qvel address of the robot's free joint."""
    robot_body: int
    """Body id of the chassis."""
    chassis_geom: int
    robot_geoms: np.ndarray
    """Geoms of the robot's bodies (chassis, casters, wheels)."""
    obstacle_geoms: np.ndarray
    """Walls and lamps: contacts of the chassis with these are collisions."""
    is_obstacle: np.ndarray
    """(ngeom,) True for the geoms in `obstacle_geoms` (a lookup table by geom id)."""
    lamp_geoms: np.ndarray
    """(L,) the solid cylinder of each lamp, lamp0, lamp1, ..."""
    lamp_lights: np.ndarray
    """(L,) the light of each lamp (position, intensity, attenuation)."""
    lamp_bodies: np.ndarray
    floor_geom: int
    wheel_radius: float
    axle: float
    """Distance between the wheels' contact points (m)."""


def _require(model: mj.MjModel, kind: mj.mjtObj, name: str, what: str, source: str) -> int:
    index = mj.mj_name2id(model, kind, name)
    if index < 0:
        raise ModelError(f"{source}: missing {what} '{name}' (see docs/khepera.md for the parts)")
    return index


def build_layout(model: mj.MjModel, source: str) -> Layout:
    """Resolve every part emorl needs, or stop with one line naming the missing one."""
    obj = mj.mjtObj
    for name in REQUIRED_NUMERICS:
        _require(model, obj.mjOBJ_NUMERIC, name, "<custom><numeric>", source)
    ir_adr = np.zeros((N_IR, len(RAY_SUFFIXES)), dtype=np.int64)
    sensor_site = np.zeros(N_IR, dtype=np.int64)
    for i in range(N_IR):
        sensor_site[i] = _require(model, obj.mjOBJ_SITE, f"ir{i}", "site", source)
        for j, suffix in enumerate(RAY_SUFFIXES):
            name = f"ir{i}{suffix}"
            _require(model, obj.mjOBJ_SITE, name, "site", source)
            sid = _require(model, obj.mjOBJ_SENSOR, name, "rangefinder sensor", source)
            if model.sensor_type[sid] != mj.mjtSensor.mjSENS_RANGEFINDER:
                raise ModelError(f"{source}: sensor '{name}' must be a rangefinder")
            ir_adr[i, j] = model.sensor_adr[sid]
    bumper = _require(model, obj.mjOBJ_SENSOR, "bumper", "touch sensor", source)
    wheel_qvel, wheel_gear = [], []
    for side in ("left", "right"):
        joint = _require(model, obj.mjOBJ_JOINT, f"{side}_wheel", "wheel joint", source)
        act = _require(model, obj.mjOBJ_ACTUATOR, side, "wheel actuator", source)
        wheel_qvel.append(model.jnt_dofadr[joint])
        wheel_gear.append(model.actuator_gear[act, 0])
    root = _require(model, obj.mjOBJ_JOINT, "root", "free joint", source)
    robot_body = _require(model, obj.mjOBJ_BODY, "khepera", "body", source)
    chassis = _require(model, obj.mjOBJ_GEOM, "chassis", "geom", source)
    floor = _require(model, obj.mjOBJ_GEOM, "floor", "geom", source)
    left = _require(model, obj.mjOBJ_BODY, "left_wheel", "body", source)
    right = _require(model, obj.mjOBJ_BODY, "right_wheel", "body", source)
    wheel_geom = _require(model, obj.mjOBJ_GEOM, "left_wheel", "geom", source)

    lamp_geoms, lamp_lights, lamp_bodies = [], [], []
    while (body := mj.mj_name2id(model, obj.mjOBJ_BODY, f"lamp{len(lamp_geoms)}")) >= 0:
        name = f"lamp{len(lamp_geoms)}"
        lamp_bodies.append(body)
        lamp_geoms.append(_require(model, obj.mjOBJ_GEOM, name, "lamp geom", source))
        lamp_lights.append(_require(model, obj.mjOBJ_LIGHT, name, "lamp light", source))
    if not lamp_geoms:
        raise ModelError(f"{source}: missing body 'lamp0' (the world needs at least one lamp)")

    robot_bodies = {robot_body, left, right}
    robot_geoms = np.flatnonzero(np.isin(model.geom_bodyid, list(robot_bodies)))
    others = np.setdiff1d(np.arange(model.ngeom), np.append(robot_geoms, floor))
    return Layout(
        ir_adr=ir_adr,
        sensor_site=sensor_site,
        sensor_axis_index=sensor_site[None, :] * _XMAT_SIZE + _Z_AXIS_COLUMN[:, None],
        bumper_adr=int(model.sensor_adr[bumper]),
        wheel_qvel=np.array(wheel_qvel),
        wheel_gear=np.array(wheel_gear),
        root_qpos=int(model.jnt_qposadr[root]),
        root_qvel=int(model.jnt_dofadr[root]),
        robot_body=robot_body,
        chassis_geom=chassis,
        robot_geoms=robot_geoms,
        obstacle_geoms=others,
        is_obstacle=np.isin(np.arange(model.ngeom), others),
        lamp_geoms=np.array(lamp_geoms),
        lamp_lights=np.array(lamp_lights),
        lamp_bodies=np.array(lamp_bodies),
        floor_geom=floor,
        wheel_radius=float(model.geom_size[wheel_geom, 0]),
        axle=float(model.body_pos[left, 1] - model.body_pos[right, 1]),
    )


@dataclasses.dataclass(frozen=True)
class StateViews:
    """numpy views of the `mjData` arrays read on every step, made once per `mjData`.

    Each access through dm_control's `physics.data` wrapper makes a new view (~1 us);
    these are the same memory, so they always show the current state.
    """

    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    sensordata: np.ndarray
    site_xpos: np.ndarray
    site_xmat: np.ndarray
    light_xpos: np.ndarray
    warnings: np.ndarray
    """(mjNWARNING,) MuJoCo's warning counters (dm_control's invalid-state check)."""


def state_views(data: mj.MjData) -> StateViews:
    """The views of one `mjData`; they stay valid as long as it lives."""
    return StateViews(
        qpos=data.qpos,
        qvel=data.qvel,
        ctrl=data.ctrl,
        sensordata=data.sensordata,
        site_xpos=data.site_xpos,
        site_xmat=data.site_xmat,
        light_xpos=data.light_xpos,
        warnings=data.warning.number,
    )


class KheperaPhysics(mujoco.Physics):
    """The arena's physics with named accessors for the robot and the lamps."""

    _layout: Layout | None = None
    source: str = "arena.xml"
    views: StateViews
    mj_model: mj.MjModel
    """The raw MuJoCo model and data (`model.ptr`, `data.ptr`), without two wrappers."""
    mj_data: mj.MjData

    def _reload_from_data(self, data) -> None:
        """dm_control's hook for a new `mjData` (construction, reload): remake the views."""
        super()._reload_from_data(data)
        self.mj_model, self.mj_data = self.model.ptr, self.data.ptr
        self.views = state_views(self.mj_data)

    @property
    def layout(self) -> Layout:
        if self._layout is None:
            self._layout = build_layout(self.model.ptr, self.source)
        return self._layout

    def numeric(self, name: str) -> np.ndarray:
        """A `<custom><numeric>` field of the MJCF, as a float array."""
        return np.array(self.model.ptr.numeric(name).data, dtype=np.float64)

    def step(self, nstep: int = 1) -> None:
        """Advance `nstep` physics steps, evaluating the sensors once, for the state read.

        dm_control's step (`legacy_step`) is mj_step2, then mj_step `nstep - 1` times, then
        mj_step1, so that `data` is in sync with the new state; MuJoCo evaluates every
        sensor inside each of those calls, but the task reads `sensordata` only after the
        last one. Sensors never feed back into the dynamics, so the same calls run here with
        the sensor stage switched off, except where a reading the task sees is made: the
        acceleration-stage sensors (the bumper's touch) in the last mj_step2, and the
        position and velocity ones (the rangefinders, joint speeds) in the final mj_step1.
        The last mj_step is split into its two halves, mj_step1 + mj_step2, to allow that.
        qpos, qvel, warmstarts and every reading stay bit for bit those of dm_control's
        step (tests/test_determinism.py pins a rollout); the rangefinders, a third of
        mj_step's cost, are cast once per control step instead of `nstep` times.
        """
        model, data = self.mj_model, self.mj_data
        option = model.opt
        if not self.legacy_step or option.integrator == _RK4 or nstep < 2:
            super().step(nstep)  # dm_control's own stepping for the cases not handled here
            return
        flags = option.disableflags
        warnings = self.views.warnings
        before = warnings.tolist()
        try:
            option.disableflags = flags | _SENSOR_STAGE
            mj.mj_step2(model, data)
            if nstep > 2:
                mj.mj_step(model, data, nstep - 2)
            mj.mj_step1(model, data)
        finally:
            option.disableflags = flags
        mj.mj_step2(model, data)
        mj.mj_step1(model, data)
        if warnings.tolist() != before:  # rare: let dm_control judge, as its step would
            self._check_new_warnings(before)

    def set_control(self, control: np.ndarray) -> None:
        """dm_control's `set_control` (copy into `ctrl`), through the cached view."""
        np.copyto(self.views.ctrl, control)

    def _check_new_warnings(self, before: list[int]) -> None:
        """dm_control's invalid-state check (`check_invalid_state`) over a step already made.

        Comparing two lists costs a fraction of that check's numpy calls, so `step` does it
        and comes here only when a warning count moved: the counts from before the step are
        put back for the check's entry and the current ones restored inside it, so it
        raises (or logs) exactly as around dm_control's own step.
        """
        warnings = self.views.warnings
        after = warnings.copy()
        warnings[:] = before
        with self.check_invalid_state():
            warnings[:] = after

    # The robot -----------------------------------------------------------------

    def ir_ranges(self) -> np.ndarray:
        """(8, 3) rangefinder distances in metres, -1 where a ray hits nothing."""
        return self.views.sensordata[self.layout.ir_adr]

    def bumper_force(self) -> float:
        """Total contact normal force on the chassis rim (N)."""
        return self.views.sensordata.item(self.layout.bumper_adr)

    def wheel_speeds(self) -> np.ndarray:
        """(2,) measured wheel speeds, left and right, in Khepera units (8 mm/s)."""
        lay = self.layout
        return self.views.qvel[lay.wheel_qvel] * lay.wheel_gear

    def wheel_commands(self) -> np.ndarray:
        """(2,) the wheel commands in force, in Khepera units."""
        return self.data.ctrl[:2].copy()

    def full_speed(self) -> float:
        """The largest wheel command the actuators accept (Khepera units)."""
        return float(np.min(np.abs(self.model.actuator_ctrlrange[:2])))

    def pose(self) -> np.ndarray:
        """(3,) x, y (m) and heading (rad) of the robot in the world."""
        return np.array(self.pose_floats())

    def pose_floats(self) -> tuple[float, float, float]:
        """`pose()` as Python floats, for callers that want the numbers, not an array."""
        adr = self.layout.root_qpos
        x, y, _, w, _, _, z = self.views.qpos[adr : adr + 7].tolist()
        return x, y, float(2.0 * np.arctan2(z, w))

    def position(self) -> np.ndarray:
        """(2,) x, y (m) of the robot in the world: `pose()` without the heading."""
        adr = self.layout.root_qpos
        return self.views.qpos[adr : adr + 2].copy()

    def height(self) -> float:
        """Height of the robot's frame above the floor (m); one wheel radius at rest."""
        return float(self.data.qpos[self.layout.root_qpos + 2])

    def sensor_frames(self) -> tuple[np.ndarray, np.ndarray]:
        """World positions (8, 3) and unit axes (8, 3) of the eight sensors."""
        lay, views = self.layout, self.views
        # Each site's z axis is the third column of its row-major 3 x 3 world rotation. Keep
        # the layout: `site_xmat[sites][:, [2, 5, 8]]` makes a column-major (8, 3) array, and
        # a reduction over it (the light proxy's einsum) sums in an order that depends on
        # that layout, so a C-ordered copy of the same numbers changes the last bit of the
        # light readings. `take` of the (3, 8) flat indices, transposed, is that very array
        # (same numbers, same strides) in one call instead of two fancy indexings.
        axes = views.site_xmat.take(lay.sensor_axis_index).T
        return views.site_xpos.take(lay.sensor_site, axis=0), axes

    def sensor_angles(self) -> np.ndarray:
        """(8,) heading of each sensor's axis in the robot frame (rad, 0 = forward)."""
        _, axes = self.sensor_frames()
        local = axes @ self.data.xmat[self.layout.robot_body].reshape(3, 3)
        return np.arctan2(local[:, 1], local[:, 0])

    def rear_sensors(self) -> np.ndarray:
        """Indices of the sensors that face more backwards than sideways (they eat)."""
        _, axes = self.sensor_frames()
        body = self.data.xmat[self.layout.robot_body].reshape(3, 3)
        local = axes @ body
        return np.flatnonzero(local[:, 0] < -np.abs(local[:, 1]))

    def place_robot(self, x: float, y: float, heading: float) -> None:
        """Put the robot at rest at a pose on the floor and recompute derived quantities."""
        lay = self.layout
        adr = lay.root_qpos
        self.data.qpos[adr : adr + 2] = x, y
        self.data.qpos[adr + 2] = self.model.body_pos[lay.robot_body, 2]
        self.data.qpos[adr + 3 : adr + 7] = np.cos(heading / 2), 0.0, 0.0, np.sin(heading / 2)
        self.data.qvel[:] = 0.0
        self.data.ctrl[:] = 0.0
        self.forward()

    def touching(self) -> np.ndarray:
        """Sorted ids of the walls and lamps the robot's body touches now."""
        lay = self.layout
        data = self.mj_data
        if data.ncon == 0:
            return np.empty(0, dtype=np.int64)
        geom = data.contact.geom  # (ncon, 2): the bindings give the active contacts only
        chassis = lay.chassis_geom
        # A handful of contacts, usually only wheels and casters on the floor: Python ints
        # cost less than the numpy masks and fancy indexing of so few.
        partners = {b if a == chassis else a for a, b in geom.tolist() if chassis in (a, b)}
        if not partners:
            return np.empty(0, dtype=geom.dtype)
        return np.array(sorted(g for g in partners if lay.is_obstacle[g]), dtype=geom.dtype)

    def clearance(self, point: np.ndarray, directions: np.ndarray) -> np.ndarray:
        """Distance from a point to the nearest wall or lamp along each direction (-1: none)."""
        group = np.zeros(6, dtype=np.uint8)
        group[list(OCCLUDER_GROUPS)] = 1
        n = len(directions)
        geomid = np.zeros(n, dtype=np.int32)
        dist = np.zeros(n)
        mj.mj_multiRay(
            self.model.ptr, self.data.ptr, point, directions.ravel(), group, 1, -1,
            geomid, dist, None, n, mj.mjMAXVAL,
        )  # fmt: skip
        dist[geomid < 0] = -1.0
        return dist

    # The lamps -----------------------------------------------------------------

    def lamp_positions(self) -> np.ndarray:
        """(L, 3) world positions of the lamps' lights."""
        return self.views.light_xpos.take(self.layout.lamp_lights, axis=0)

    def lamp_intensity(self) -> np.ndarray:
        """(L,) intensity of each lamp's light (mean of its diffuse colour)."""
        return self.model.light_diffuse[self.layout.lamp_lights].mean(axis=1)

    def lamp_attenuation(self) -> np.ndarray:
        """(L, 3) constant, linear and quadratic attenuation of each lamp's light."""
        return self.model.light_attenuation[self.layout.lamp_lights]

    def floor_half_size(self) -> float:
        """Half the side of the floor plane: random poses are drawn inside it."""
        return float(self.model.geom_size[self.layout.floor_geom, 0])


def load_physics(path: str | Path | None = None) -> KheperaPhysics:
    """Compile an arena MJCF (default: the bundled one) and check it has every part."""
    path = Path(path) if path else ARENA_XML
    if not path.is_file():
        raise ModelError(f"{path}: file not found (pass the path of an arena MJCF file)")
    try:
        physics = KheperaPhysics.from_xml_path(str(path))
    except Exception as err:  # mujoco reports XML and compile errors as ValueError
        # One line, but all of it: the first line alone can lack the part or the line number.
        reason = " ".join(line.strip() for line in str(err).splitlines() if line.strip())
        raise ModelError(f"{path}: malformed MJCF: {reason or type(err).__name__}") from None
    physics.source = str(path)
    physics.layout  # noqa: B018 - resolve and validate now, not on first use
    return physics


def model_hash(physics: mujoco.Physics) -> str:
    """SHA-256 of the compiled model (MJB bytes), to tie a rollout to its exact world."""
    import hashlib

    size = mj.mj_sizeModel(physics.model.ptr)
    buffer = np.zeros(size, dtype=np.uint8)
    mj.mj_saveModel(physics.model.ptr, None, buffer)
    return hashlib.sha256(buffer.tobytes()).hexdigest()
