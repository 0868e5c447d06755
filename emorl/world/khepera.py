"""The Khepera in its arena: the MJCF, what emorl reads of it, and a dm_control Physics.

`load_arena(path)` compiles an arena MJCF, adds the contact sensors emorl reads, and checks
that the model has every part emorl needs (a one-line error names the file and the part).
The `Arena` it returns holds the compiled model and the world's static facts: the lamps,
the sensor tables of `<custom>`, the lamps' shadows, and ray queries against the walls.

Every reading of a robot is a MuJoCo sensor, so one robot's state is one row of
`sensordata`. `Layout` names the parts of that row (`ir_ranges`, `pose`, `touching`, ...)
for any number of rows at once; no code outside this module indexes raw MuJoCo arrays.
`KheperaPhysics` is the dm_control Physics of one robot, with the same named readings.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import hashlib
import re
from pathlib import Path
from typing import Any

import mujoco as mj
import numpy as np
from dm_control import mujoco

from emorl.arrays import namespace

ASSETS = Path(__file__).resolve().parent.parent / "assets"
if not ASSETS.is_dir():  # a source checkout keeps the assets beside the package
    ASSETS = Path(__file__).resolve().parents[2] / "assets"
ARENA_XML = ASSETS / "arena.xml"

WALL_GROUP, LAMP_GROUP, VISUAL_GROUP, COLLISION_GROUP = 0, 1, 2, 3
"""Geom groups of the MJCF: walls and floor, lamps, the robot's visual and collision geoms."""
OCCLUDER_GROUPS = (WALL_GROUP, LAMP_GROUP)
"""Geom groups a ray to or from a lamp can hit: the robot never shades its own sensors."""
VISIBLE_GROUPS = (WALL_GROUP, LAMP_GROUP, VISUAL_GROUP)
"""Geom groups the viewer draws (what MuJoCo's own viewer shows by default)."""

N_IR = 8
RAY_INFIX = "_ray"
"""The rays of sensor irN are sites and rangefinders irN_ray0, irN_ray1, ... (`instrument`
adds them, one per angle of the MJCF's `ir_ray_angles`)."""
RAY_DATA = (
    mj.mjtRayDataField.mjRAYDATA_DIST,
    mj.mjtRayDataField.mjRAYDATA_DIR,
    mj.mjtRayDataField.mjRAYDATA_NORMAL,
)
"""What each ray's rangefinder reports, in this order: the distance (1), the ray's world
direction (3) and the hit's surface normal (3, zero where it hits nothing)."""
RAY_CLASS = "ray"
"""The MJCF defaults class of the ray sites (how a viewer draws them)."""
HOME_KEY = "home"
"""The keyframe of the robot at rest: poses are this keyframe moved and turned."""
TOUCH_PREFIX = "touch_"
"""Name prefix of the contact sensors `instrument` adds: touch_<wall or lamp geom>."""

REQUIRED_NUMERICS = (
    "ir_table_distance",
    "ir_table_counts",
    "ir_ray_angles",
    "ir_ray_weights",
    "ir_noise",
    "ir_noise_floor",
    "light_table_irradiance",
    "light_table_counts",
    "light_field_of_view",
    "light_noise",
    "light_simulator",
    "light_shadow_grid",
    "light_shadow_rays",
)

_BAD_STATES = (
    mj.mjtWarning.mjWARN_BADQPOS,
    mj.mjtWarning.mjWARN_BADQVEL,
    mj.mjtWarning.mjWARN_BADQACC,
)
"""MuJoCo warnings after which it resets the state (a NaN or huge position, velocity or
acceleration): the physics of that robot blew up."""
BAD_STATE = slice(int(_BAD_STATES[0]), int(_BAD_STATES[-1]) + 1)
"""The same warnings as a slice of `MjData.warning.number` (they are consecutive)."""
assert [int(w) for w in _BAD_STATES] == list(range(BAD_STATE.start, BAD_STATE.stop))


class ModelError(ValueError):
    """The MJCF file is missing, malformed, or lacks a part emorl needs."""


# --------------------------------------------------------------------------- reading rows


@dataclasses.dataclass(frozen=True)
class Layout:
    """Where each reading sits in a `sensordata` row, and the body facts that go with it.

    Every accessor takes rows of shape (B, nsensordata), from B robots, in any array
    namespace, and returns a (B, ...) array.
    """

    ir: np.ndarray
    """(8, K) addresses of the rays' distances, sensor by sensor, ray by ray."""
    ir_directions: np.ndarray
    """(8, K, 3) addresses of the rays' world directions."""
    ir_normals: np.ndarray
    """(8, K, 3) addresses of the surface normals the rays hit (zero where none)."""
    ir_ray_cos: np.ndarray
    """(K,) cosine of each ray's angle from its sensor's axis (`ir_ray_angles`)."""
    bumper: int
    """Address of the bumper's touch sensor."""
    wheels: np.ndarray
    """(2,) addresses of the left and right wheel speed sensors (rad/s)."""
    wheel_gear: np.ndarray
    """(2,) actuator gears: wheel rad/s times gear = Khepera speed units."""
    wheel_actuators: np.ndarray
    """(2,) the left and right wheel servos."""
    wheel_geoms: np.ndarray
    """(2,) the left and right tyres (collision geoms)."""
    body_pos: np.ndarray
    """(3,) addresses of the robot frame's world position."""
    body_quat: np.ndarray
    """(4,) addresses of the robot frame's world orientation (w, x, y, z)."""
    light_pos: np.ndarray
    """(24,) addresses of the light sensors' world positions, sensor by sensor."""
    light_axis: np.ndarray
    """(24,) addresses of the light sensors' world axes, sensor by sensor."""
    touch: np.ndarray
    """(G,) addresses of the contact sensors, chassis against each obstacle."""
    obstacle_geoms: np.ndarray
    """(G,) geom ids of the walls and lamps, in the order of `touch`."""
    lamp_obstacles: np.ndarray
    """(L,) index into `obstacle_geoms` of each lamp's geom."""
    lamp_geoms: np.ndarray
    """(L,) the solid cylinder of each lamp, lamp0, lamp1, ..."""
    lamp_lights: np.ndarray
    """(L,) the light of each lamp (position, intensity, attenuation)."""
    lamp_bodies: np.ndarray
    root_qpos: int
    """qpos address of the robot's free joint."""
    robot_body: int
    chassis_geom: int
    floor_geom: int
    home_key: int
    wheel_radius: float
    axle: float
    """Distance between the wheels' contact points (m)."""

    @property
    def n_lamps(self) -> int:
        return len(self.lamp_geoms)

    def ir_ranges(self, rows: Any) -> Any:
        """(B, 8, K) each IR ray's distance to what it hits (m), -1 where it hits nothing."""
        xp = namespace(rows)
        return xp.reshape(xp.take(rows, xp.asarray(self.ir.ravel()), axis=1), (-1, *self.ir.shape))

    def ir_incidence(self, rows: Any) -> Any:
        """(B, 8, K) each ray's Lambertian factor: the cosine of its incidence on the surface
        it hits, over the cosine it would have on a wall facing the sensor head on (so a
        head-on wall gives 1 on every ray), at most 1; 0 where it hits nothing."""
        xp = namespace(rows)
        shape = (-1, *self.ir_normals.shape)
        normals = xp.reshape(xp.take(rows, xp.asarray(self.ir_normals.ravel()), axis=1), shape)
        rays = xp.reshape(xp.take(rows, xp.asarray(self.ir_directions.ravel()), axis=1), shape)
        cosine = -(
            rays[..., 0] * normals[..., 0]
            + rays[..., 1] * normals[..., 1]
            + rays[..., 2] * normals[..., 2]
        )
        return xp.clip(cosine / self.ir_ray_cos, 0.0, 1.0)

    def bumper_force(self, rows: Any) -> Any:
        """(B,) total contact normal force on the chassis rim (N)."""
        return rows[:, self.bumper]

    def wheel_rates(self, rows: Any) -> Any:
        """(B, 2) wheel speeds, left and right, in rad/s (what the encoders count)."""
        xp = namespace(rows)
        return xp.take(rows, xp.asarray(self.wheels), axis=1)

    def wheel_speeds(self, rows: Any) -> Any:
        """(B, 2) wheel speeds in Khepera units (8 mm/s)."""
        xp = namespace(rows)
        return self.wheel_rates(rows) * xp.asarray(self.wheel_gear)

    def position(self, rows: Any) -> Any:
        """(B, 3) world position of the robot's frame (m)."""
        xp = namespace(rows)
        return xp.take(rows, xp.asarray(self.body_pos), axis=1)

    def heading(self, rows: Any) -> Any:
        """(B,) heading of the robot in the world (rad): the yaw of its orientation."""
        xp = namespace(rows)
        w, z = rows[:, self.body_quat[0]], rows[:, self.body_quat[3]]
        return 2.0 * xp.atan2(z, w)

    def sensor_frames(self, rows: Any) -> tuple[Any, Any]:
        """World positions (B, 8, 3) and unit axes (B, 8, 3) of the eight sensors."""
        xp = namespace(rows)
        positions = xp.take(rows, xp.asarray(self.light_pos), axis=1)
        axes = xp.take(rows, xp.asarray(self.light_axis), axis=1)
        return xp.reshape(positions, (-1, N_IR, 3)), xp.reshape(axes, (-1, N_IR, 3))

    def touching(self, rows: Any) -> Any:
        """(B, G) whether the chassis touches each wall and lamp (`obstacle_geoms` order)."""
        xp = namespace(rows)
        return xp.take(rows, xp.asarray(self.touch), axis=1) > 0.0


def _require(model: mj.MjModel, kind: mj.mjtObj, name: str, what: str, source: str) -> int:
    index = mj.mj_name2id(model, kind, name)
    if index < 0:
        raise ModelError(f"{source}: missing {what} '{name}' (see docs/khepera.md for the parts)")
    return index


def _sensor_adr(model: mj.MjModel, name: str, kind: mj.mjtSensor, source: str) -> np.ndarray:
    sid = _require(model, mj.mjtObj.mjOBJ_SENSOR, name, "sensor", source)
    if model.sensor_type[sid] != kind:
        raise ModelError(f"{source}: sensor '{name}' must be a {kind.name[7:].lower()} sensor")
    return model.sensor_adr[sid] + np.arange(model.sensor_dim[sid])


def build_layout(model: mj.MjModel, source: str) -> Layout:
    """Resolve every part emorl needs, or stop with one line naming the missing one."""
    obj, sens = mj.mjtObj, mj.mjtSensor
    for name in REQUIRED_NUMERICS:
        _require(model, obj.mjOBJ_NUMERIC, name, "<custom><numeric>", source)
    n_rays = len(model.numeric("ir_ray_angles").data)
    rays = np.array([
        [_sensor_adr(model, f"ir{i}{RAY_INFIX}{k}", sens.mjSENS_RANGEFINDER, source)
         for k in range(n_rays)]
        for i in range(N_IR)
    ])  # fmt: skip
    light_pos = [
        _sensor_adr(model, f"light{i}_pos", sens.mjSENS_FRAMEPOS, source) for i in range(N_IR)
    ]
    light_axis = [
        _sensor_adr(model, f"light{i}_axis", sens.mjSENS_FRAMEZAXIS, source) for i in range(N_IR)
    ]
    wheels, gears, actuators, tyres = [], [], [], []
    for side in ("left", "right"):
        wheels.append(_sensor_adr(model, f"{side}_wheel", sens.mjSENS_JOINTVEL, source)[0])
        act = _require(model, obj.mjOBJ_ACTUATOR, side, "wheel actuator", source)
        actuators.append(act)
        gears.append(model.actuator_gear[act, 0])
        tyres.append(_require(model, obj.mjOBJ_GEOM, f"{side}_wheel", "geom", source))
    lamps = [f"lamp{i}" for i in range(lamp_count(model))]
    if not lamps:
        raise ModelError(f"{source}: missing body 'lamp0' (the world needs at least one lamp)")
    lamp_bodies = [_require(model, obj.mjOBJ_BODY, name, "lamp body", source) for name in lamps]
    lamp_geoms = [_require(model, obj.mjOBJ_GEOM, name, "lamp geom", source) for name in lamps]
    lamp_lights = [_require(model, obj.mjOBJ_LIGHT, name, "lamp light", source) for name in lamps]
    obstacles = obstacle_geoms(model)
    touch = [
        _sensor_adr(model, TOUCH_PREFIX + model.geom(g).name, sens.mjSENS_CONTACT, source)[0]
        for g in obstacles
    ]
    root = _require(model, obj.mjOBJ_JOINT, "root", "free joint", source)
    left = _require(model, obj.mjOBJ_BODY, "left_wheel", "body", source)
    right = _require(model, obj.mjOBJ_BODY, "right_wheel", "body", source)
    wheel_geom = _require(model, obj.mjOBJ_GEOM, "left_wheel", "geom", source)
    return Layout(
        ir=rays[..., 0],
        ir_directions=rays[..., 1:4],
        ir_normals=rays[..., 4:7],
        ir_ray_cos=np.cos(np.radians(np.array(model.numeric("ir_ray_angles").data))),
        bumper=int(_sensor_adr(model, "bumper", sens.mjSENS_TOUCH, source)[0]),
        wheels=np.array(wheels),
        wheel_gear=np.array(gears),
        wheel_actuators=np.array(actuators),
        wheel_geoms=np.array(tyres),
        body_pos=_sensor_adr(model, "body_pos", sens.mjSENS_FRAMEPOS, source),
        body_quat=_sensor_adr(model, "body_quat", sens.mjSENS_FRAMEQUAT, source),
        light_pos=np.concatenate(light_pos),
        light_axis=np.concatenate(light_axis),
        touch=np.array(touch),
        obstacle_geoms=obstacles,
        lamp_obstacles=np.searchsorted(obstacles, lamp_geoms),
        lamp_geoms=np.array(lamp_geoms),
        lamp_lights=np.array(lamp_lights),
        lamp_bodies=np.array(lamp_bodies),
        root_qpos=int(model.jnt_qposadr[root]),
        robot_body=_require(model, obj.mjOBJ_BODY, "khepera", "body", source),
        chassis_geom=_require(model, obj.mjOBJ_GEOM, "chassis", "geom", source),
        floor_geom=_require(model, obj.mjOBJ_GEOM, "floor", "geom", source),
        home_key=_require(model, obj.mjOBJ_KEY, HOME_KEY, "keyframe", source),
        wheel_radius=float(model.geom_size[wheel_geom, 0]),
        axle=float(model.body_pos[left, 1] - model.body_pos[right, 1]),
    )


def lamp_count(model: mj.MjModel) -> int:
    """How many lamps (bodies lamp0, lamp1, ...) a model has."""
    n = 0
    while mj.mj_name2id(model, mj.mjtObj.mjOBJ_BODY, f"lamp{n}") >= 0:
        n += 1
    return n


def obstacle_geoms(model: mj.MjModel) -> np.ndarray:
    """The walls and lamps: geoms of the occluder groups other than the floor, sorted."""
    floor = mj.mj_name2id(model, mj.mjtObj.mjOBJ_GEOM, "floor")
    groups = np.isin(model.geom_group, OCCLUDER_GROUPS)
    return np.flatnonzero(groups & (np.arange(model.ngeom) != floor))


# --------------------------------------------------------------------------- loading


def instrument(spec: mj.MjSpec, source: str) -> None:
    """Add what the scene file need not list: the IR rays and the contact sensors.

    Each IR sensor site irN gets one ray site and rangefinder per angle of `ir_ray_angles`
    (irN_ray0, ...: the site turned about the body's vertical), reporting the distance and
    the normal of what it hits. Each wall and lamp gets a contact sensor (touch_<geom>: the
    chassis touches it), so adding a wall to the MJCF adds its sensor.
    """
    model = spec.compile()
    for name in ("chassis", "floor"):  # what the sensors and the obstacles are defined by
        _require(model, mj.mjtObj.mjOBJ_GEOM, name, "geom", source)
    _require(model, mj.mjtObj.mjOBJ_NUMERIC, "ir_ray_angles", "<custom><numeric>", source)
    angles = np.radians(np.array(model.numeric("ir_ray_angles").data, dtype=np.float64))
    data_bits = sum(1 << int(field) for field in RAY_DATA)
    ray_class = spec.find_default(RAY_CLASS)  # how the rays look, if the model says
    for i in range(N_IR):
        site = _require(model, mj.mjtObj.mjOBJ_SITE, f"ir{i}", "IR sensor site", source)
        body = spec.body(model.body(model.site_bodyid[site]).name)
        for k, angle in enumerate(angles):
            turn = np.array([np.cos(angle / 2.0), 0.0, 0.0, np.sin(angle / 2.0)])
            quat = np.zeros(4)
            mj.mju_mulQuat(quat, turn, model.site_quat[site])
            name = f"ir{i}{RAY_INFIX}{k}"
            body.add_site(ray_class, name=name, pos=model.site_pos[site], quat=quat)
            sensor = spec.add_sensor(
                name=name, type=mj.mjtSensor.mjSENS_RANGEFINDER, objtype=mj.mjtObj.mjOBJ_SITE,
                objname=name,
            )  # fmt: skip
            sensor.intprm[0] = data_bits
    for geom in obstacle_geoms(model):
        name = model.geom(geom).name
        if not name:
            raise ModelError(f"{source}: geom {geom} (a wall or lamp) needs a name")
        sensor = spec.add_sensor(
            name=TOUCH_PREFIX + name,
            type=mj.mjtSensor.mjSENS_CONTACT,
            objtype=mj.mjtObj.mjOBJ_GEOM,
            objname="chassis",
            reftype=mj.mjtObj.mjOBJ_GEOM,
            refname=name,
        )
        sensor.intprm[0] = 1  # data: "found", the number of such contacts
        sensor.intprm[2] = 1  # num: one slot, the count


def _one_line(error: BaseException) -> str:
    return " ".join(line.strip() for line in str(error).splitlines() if line.strip())


_NOT_A_NUMBER = re.compile(r'(\w+)\s*=\s*"[^"]*?\b(nan|[+-]?inf(inity)?)\b', re.IGNORECASE)
_INCLUDE = re.compile(r'<include\s+file\s*=\s*"([^"]+)"')


def _check_text(path: Path, source: Path) -> None:
    """Refuse NaN or infinite numbers in an MJCF file or the files it includes: MuJoCo reads
    mass="nan" as no mass given (it takes the density's), so the compiled model cannot
    tell."""
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as err:
        raise ModelError(f"{source}: cannot read {path.name}: {_one_line(err)}") from None
    found = _NOT_A_NUMBER.search(text)
    if found:
        line = text.count("\n", 0, found.start()) + 1
        raise ModelError(
            f"{source}: {path.name} line {line}: {found.group(1)} is {found.group(2)}: give a"
            " finite number"
        )
    for name in _INCLUDE.findall(text):
        included = path.parent / name
        if included.is_file():
            _check_text(included, source)


def _require_file(path: Path) -> None:
    if path.is_dir():
        raise ModelError(f"{path}: is a folder (pass the path of an arena MJCF file)")
    if not path.is_file():
        raise ModelError(f"{path}: file not found (pass the path of an arena MJCF file)")


def compile_arena(path: Path) -> tuple[mj.MjModel, str]:
    """The instrumented model of an arena file and its flattened MJCF."""
    _require_file(path)
    _check_text(path, path)
    try:
        spec = mj.MjSpec.from_file(str(path))
        instrument(spec, str(path))
        model = spec.compile()
    except ModelError:
        raise
    except Exception as err:  # mujoco reports XML and compile errors as ValueError
        reason = _one_line(err) or type(err).__name__
        raise ModelError(
            f"{path}: malformed MJCF: {reason}; fix the file, or pass an arena MJCF such as"
            " the bundled assets/arena.xml"
        ) from None
    return model, spec.to_xml()


@dataclasses.dataclass(frozen=True)
class Shadows:
    """Each lamp's visibility over the floor, in the plane of the light sensors.

    Cast once per model with MuJoCo's ray casts, from points over each lamp's disc to every
    point of a square grid, against the walls and lamps (the robot never shades itself); the
    light proxy interpolates between grid points. 1 where the whole lamp is in view, 0 in
    its full shadow, between in the penumbra.
    """

    visible: np.ndarray
    """(L, nx, ny) visibility of each lamp at each grid point."""
    origin: tuple[float, float]
    """World x, y (m) of grid point (0, 0)."""
    spacing: float
    """Distance (m) between grid points (`light_shadow_grid` in the MJCF)."""
    height: float
    """Height (m) of the plane: the light sensors' height at rest."""


@dataclasses.dataclass(frozen=True, eq=False)
class Arena:
    """A compiled arena and its static facts, shared by every robot that lives in it."""

    source: str
    model: mj.MjModel
    """The instrumented model: every sensor on."""
    xml: str
    """The instrumented model as one flattened MJCF (what a run folder keeps)."""
    layout: Layout
    scene: mj.MjData
    """A data at the home pose, for rays against the walls and lamps (static geoms)."""
    shadows: Shadows

    @property
    def n_lamps(self) -> int:
        return self.layout.n_lamps

    def numeric(self, name: str) -> np.ndarray:
        """A `<custom><numeric>` field of the MJCF, as a float array."""
        return np.array(self.model.numeric(name).data, dtype=np.float64)

    def scalar(self, name: str) -> float:
        return float(self.numeric(name)[0])

    @property
    def control_range(self) -> tuple[np.ndarray, np.ndarray]:
        """(2,) low and (2,) high limits of the wheel commands (Khepera units)."""
        low, high = self.model.actuator_ctrlrange[:2].T
        return low.copy(), high.copy()

    @property
    def full_speed(self) -> float:
        """The largest wheel command the actuators accept (Khepera units)."""
        return float(np.min(np.abs(self.model.actuator_ctrlrange[:2])))

    @property
    def robot_radius(self) -> float:
        """Radius (m) of the chassis' collision cylinder."""
        return float(self.model.geom_size[self.layout.chassis_geom, 0])

    @property
    def floor_half_size(self) -> float:
        """Half the side of the floor plane: random poses are drawn inside it."""
        return float(self.model.geom_size[self.layout.floor_geom, 0])

    @property
    def home(self) -> np.ndarray:
        """qpos of the `home` keyframe: the robot at rest at the origin."""
        return self.model.key_qpos[self.layout.home_key].copy()

    @property
    def rest_height(self) -> float:
        """Height (m) of the robot's frame at rest."""
        return float(self.home[self.layout.root_qpos + 2])

    def lamp_positions(self) -> np.ndarray:
        """(L, 3) world positions of the lamps' lights."""
        return self.scene.light_xpos[self.layout.lamp_lights].copy()

    def lamp_intensity(self) -> np.ndarray:
        """(L,) intensity of each lamp's light (mean of its diffuse colour)."""
        return self.model.light_diffuse[self.layout.lamp_lights].mean(axis=1).astype(np.float64)

    def lamp_attenuation(self) -> np.ndarray:
        """(L, 3) constant, linear and quadratic attenuation of each lamp's light."""
        return self.model.light_attenuation[self.layout.lamp_lights].astype(np.float64)

    def lamp_radius(self, lamp: int) -> float:
        return float(self.model.geom_size[self.layout.lamp_geoms[lamp], 0])

    def clearance(self, point: np.ndarray, directions: np.ndarray) -> np.ndarray:
        """Distance from a point to the nearest wall or lamp along each direction (-1: none)."""
        n = len(directions)
        geomid = np.zeros(n, dtype=np.int32)
        dist = np.zeros(n)
        mj.mj_multiRay(
            self.model, self.scene, np.asarray(point, dtype=np.float64),
            np.ascontiguousarray(directions, dtype=np.float64).ravel(), occluder_mask(), True,
            -1, geomid, dist, None, n, mj.mjMAXVAL,
        )  # fmt: skip
        dist[geomid < 0] = -1.0
        return dist

    def sha256(self) -> str:
        """SHA-256 of the compiled model (MJB bytes), to tie a rollout to its exact world."""
        buffer = np.zeros(mj.mj_sizeModel(self.model), dtype=np.uint8)
        mj.mj_saveModel(self.model, None, buffer)
        return hashlib.sha256(buffer.tobytes()).hexdigest()


def occluder_mask() -> np.ndarray:
    """The geomgroup mask of MuJoCo's ray functions for `OCCLUDER_GROUPS`."""
    mask = np.zeros(mj.mjNGROUP, dtype=np.uint8)
    mask[list(OCCLUDER_GROUPS)] = 1
    return mask


def lamp_disc(count: int) -> np.ndarray:
    """(count, 2) points spread evenly over a unit disc (a sunflower spiral): where the
    occlusion rays of an area source start."""
    j = np.arange(count) + 0.5
    radius, angle = np.sqrt(j / count), j * np.pi * (3.0 - np.sqrt(5.0))
    return np.stack([radius * np.cos(angle), radius * np.sin(angle)], axis=1)


def cast_shadows(model: mj.MjModel, scene: mj.MjData, layout: Layout) -> Shadows:
    """Cast each lamp's shadows onto a grid over the floor (see `Shadows`).

    A lamp is an area source: `light_shadow_rays` rays start from points spread over the
    lamp's disc (its cylinder's radius, at its light's height), skip the lamp's own body and
    end at the grid point. A point's visibility is the share of them that no wall or other
    lamp stops, so a wall's end casts a penumbra. One mj_multiRay per source point casts
    all the rays that start there.
    """
    spacing = float(model.numeric("light_shadow_grid").data[0])
    disc = lamp_disc(int(model.numeric("light_shadow_rays").data[0]))
    mj.mj_forward(model, scene)
    sites = [model.sensor_objid[mj.mj_name2id(model, mj.mjtObj.mjOBJ_SENSOR, f"light{i}_pos")]
             for i in range(N_IR)]  # fmt: skip
    height = float(np.mean(scene.site_xpos[sites, 2]))
    half = float(model.geom_size[layout.floor_geom, 0])
    n = int(np.ceil(2.0 * half / spacing)) + 1
    axis = -half + spacing * np.arange(n)
    x, y = np.meshgrid(axis, axis, indexing="ij")
    points = np.stack([x.ravel(), y.ravel(), np.full(x.size, height)], axis=1)
    visible = np.zeros((layout.n_lamps, n * n))
    mask = occluder_mask()
    geomid = np.zeros(len(points), dtype=np.int32)
    hit = np.zeros(len(points))
    for lamp, (light, body, geom) in enumerate(
        zip(layout.lamp_lights, layout.lamp_bodies, layout.lamp_geoms, strict=True)
    ):
        radius = float(model.geom_size[geom, 0])
        for dx, dy in disc * radius:
            source = scene.light_xpos[light] + np.array([dx, dy, 0.0])
            offset = points - source
            distance = np.sqrt(np.sum(offset * offset, axis=1))
            directions = offset / np.maximum(distance, 1e-12)[:, None]
            mj.mj_multiRay(
                model, scene, source, directions.ravel(), mask, True, int(body), geomid, hit,
                None, len(points), mj.mjMAXVAL,
            )  # fmt: skip
            visible[lamp] += (geomid < 0) | (hit >= distance)
    visible /= len(disc)
    return Shadows(visible.reshape(layout.n_lamps, n, n), (-half, -half), spacing, height)


NON_NEGATIVE_NUMERICS = ("ir_noise", "ir_noise_floor", "light_noise", "ir_ray_weights")
"""`<custom>` numerics that are noise levels or weights: finite and >= 0."""
INCREASING_NUMERICS = ("ir_table_distance", "light_table_irradiance")
"""Table abscissas: strictly increasing, or interpolation reads garbage."""
TABLES = (
    ("ir_table_distance", "ir_table_counts"),
    ("light_table_irradiance", "light_table_counts"),
)
"""`<custom>` tables as (abscissas, values): as many values as abscissas, at least two."""


def _check_numbers(model: mj.MjModel, source: str) -> None:
    """Refuse a model whose numbers no simulation can run on, one line naming the number."""
    if not (np.isfinite(model.opt.timestep) and model.opt.timestep > 0.0):
        raise ModelError(f"{source}: option timestep = {model.opt.timestep}: must be > 0 s")
    for field in ("body_mass", "body_inertia", "geom_size", "geom_friction", "actuator_gainprm"):
        values = getattr(model, field)
        bad = np.flatnonzero(~np.isfinite(values).all(axis=-1) | (values < 0.0).any(axis=-1))
        if bad.size:
            kind = field.split("_")[0]
            name = mj.mj_id2name(model, getattr(mj.mjtObj, f"mjOBJ_{kind.upper()}"), int(bad[0]))
            raise ModelError(
                f"{source}: {kind} '{name}' has {field[len(kind) + 1 :]} {values[bad[0]].tolist()}:"
                " must be finite and >= 0"
            )
    for name in REQUIRED_NUMERICS:
        data = np.array(model.numeric(name).data, dtype=np.float64)
        if not np.all(np.isfinite(data)):
            raise ModelError(f"{source}: <numeric> '{name}' = {data.tolist()}: must be finite")
        if name in NON_NEGATIVE_NUMERICS and np.any(data < 0.0):
            raise ModelError(f"{source}: <numeric> '{name}' = {data.tolist()}: must be >= 0")
        if name in INCREASING_NUMERICS and np.any(np.diff(data) <= 0.0):
            raise ModelError(
                f"{source}: <numeric> '{name}' = {data.tolist()}: must be strictly increasing"
            )
    for xs, ys in TABLES:
        n, m = model.numeric(xs).data.size, model.numeric(ys).data.size
        if n != m or n < 2:
            raise ModelError(
                f"{source}: <numeric> '{xs}' has {n} numbers and '{ys}' {m}: a table needs as"
                " many values as abscissas, at least 2"
            )
    shadow = model.numeric("light_shadow_rays").data[0], model.numeric("light_shadow_grid").data[0]
    if shadow[0] < 1 or shadow[0] != int(shadow[0]) or shadow[1] <= 0.0:
        raise ModelError(
            f"{source}: light_shadow_rays {shadow[0]} and light_shadow_grid {shadow[1]}: need a"
            " whole number of rays >= 1 and a grid spacing > 0 m"
        )
    angles, weights = (model.numeric(name).data for name in ("ir_ray_angles", "ir_ray_weights"))
    if len(angles) != len(weights) or abs(float(np.sum(weights)) - 1.0) > 1e-3:
        raise ModelError(
            f"{source}: ir_ray_weights must give one weight per angle of ir_ray_angles"
            f" ({len(angles)}), summing to 1"
        )


def _check_rays(model: mj.MjModel, scene: mj.MjData, layout: Layout, source: str) -> None:
    """Refuse IR rays that hit the robot itself (a wheel): they would read an obstacle."""
    mask = np.zeros(mj.mjNGROUP, dtype=np.uint8)
    mask[[VISUAL_GROUP, COLLISION_GROUP]] = 1
    geomid = np.zeros(1, dtype=np.int32)
    for i in range(N_IR):
        for k in range(layout.ir.shape[1]):
            site = mj.mj_name2id(model, mj.mjtObj.mjOBJ_SITE, f"ir{i}{RAY_INFIX}{k}")
            direction = scene.site_xmat[site].reshape(3, 3)[:, 2].copy()
            mj.mj_ray(
                model, scene, scene.site_xpos[site], direction, mask, 0, layout.robot_body, geomid
            )
            if geomid[0] >= 0:
                raise ModelError(
                    f"{source}: IR ray ir{i}{RAY_INFIX}{k} hits the robot's own geom"
                    f" '{model.geom(geomid[0]).name}': narrow ir_ray_angles"
                )


@functools.lru_cache(maxsize=8)
def _load(path: str, mtime_ns: int, size: int) -> Arena:
    model, xml = compile_arena(Path(path))
    layout = build_layout(model, path)
    _check_numbers(model, path)
    scene = mj.MjData(model)
    mj.mj_resetDataKeyframe(model, scene, layout.home_key)
    mj.mj_forward(model, scene)
    _check_rays(model, scene, layout, path)
    shadows = cast_shadows(model, scene, layout)
    return Arena(path, model, xml, layout, scene, shadows)


def load_arena(path: str | Path | None = None) -> Arena:
    """Compile an arena MJCF (default: the bundled one), checked; cached per file version."""
    path = Path(path) if path else ARENA_XML
    _require_file(path)
    stat = path.stat()
    return _load(str(path), stat.st_mtime_ns, stat.st_size)


# --------------------------------------------------------------------------- placing a robot


def place(
    model: mj.MjModel, layout: Layout, data: mj.MjData, x: float, y: float, heading: float
) -> None:
    """Put one robot at rest at a pose: the home keyframe moved to (x, y), turned to heading."""
    mj.mj_resetDataKeyframe(model, data, layout.home_key)
    adr = layout.root_qpos
    data.qpos[adr : adr + 2] = x, y
    data.qpos[adr + 3 : adr + 7] = np.cos(heading / 2.0), 0.0, 0.0, np.sin(heading / 2.0)
    mj.mj_forward(model, data)


def lamps_active(model: mj.MjModel, layout: Layout) -> np.ndarray:
    """(L,) whether each lamp's MJCF light is on: the lamp state the light proxy reads."""
    return model.light_active[layout.lamp_lights].astype(bool)


def set_lamps_active(model: mj.MjModel, layout: Layout, active: np.ndarray) -> None:
    """Switch each lamp's MJCF light on or off (a lamp that empties goes dark)."""
    model.light_active[layout.lamp_lights] = active


def bad_state(data: mj.MjData) -> str | None:
    """The MuJoCo warning that reset this data's state, if one did (else None)."""
    counts = data.warning.number
    for warning in _BAD_STATES:
        if counts[warning]:
            return warning.name
    return None


EXPLICIT_DAMPING_LIMIT = 2.0
"""Euler integrates damping explicitly: a velocity servo or joint damping d on inertia m
is stable only while d * timestep / m stays below 2."""

MASS_RATIO_LIMIT = 1e6
"""Bodies this many times lighter than the heaviest make the solver's system ill-scaled."""


def likely_cause(model: mj.MjModel) -> str:
    """What in the MJCF most likely made the physics blow up, in words a user can act on."""
    euler = model.opt.integrator == mj.mjtIntegrator.mjINT_EULER
    dt = model.opt.timestep
    if euler:
        for i in range(model.nu):
            kv = -model.actuator_biasprm[i, 2]
            if model.actuator_trntype[i] != mj.mjtTrn.mjTRN_JOINT or kv <= 0:
                continue
            dof = model.jnt_dofadr[model.actuator_trnid[i, 0]]
            inertia = model.dof_M0[dof] + model.dof_armature[dof]
            ratio = kv * model.actuator_gear[i, 0] ** 2 * dt / inertia
            if ratio > EXPLICIT_DAMPING_LIMIT:
                name = mj.mj_id2name(model, mj.mjtObj.mjOBJ_ACTUATOR, i) or f"#{i}"
                return (
                    f"actuator {name!r}: kv x gear^2 x timestep / inertia = {ratio:.3g} with the"
                    f" Euler integrator (stable below {EXPLICIT_DAMPING_LIMIT:g}); lower kv, use"
                    ' integrator="implicitfast" or a smaller timestep'
                )
        for dof in range(model.nv):
            ratio = model.dof_damping[dof] * dt / (model.dof_M0[dof] + model.dof_armature[dof])
            if ratio > EXPLICIT_DAMPING_LIMIT:
                return (
                    f"joint damping of dof {dof}: damping x timestep / inertia = {ratio:.3g} with"
                    f" the Euler integrator (stable below {EXPLICIT_DAMPING_LIMIT:g}); lower the"
                    ' damping, use integrator="implicitfast" or a smaller timestep'
                )
    masses = model.body_mass[1:]
    if masses.size and masses.min() * MASS_RATIO_LIMIT < masses.max():
        light = int(np.argmin(masses)) + 1
        name = mj.mj_id2name(model, mj.mjtObj.mjOBJ_BODY, light) or f"#{light}"
        return (
            f"body {name!r} weighs {masses.min():.3g} kg, over {MASS_RATIO_LIMIT:.0e} times"
            " lighter than the heaviest; give it a realistic mass"
        )
    return f"check the MJCF's timestep ({dt:g} s), masses, gains and solver"


# --------------------------------------------------------------------------- dm_control


class NamedReadings:
    """One robot's readings by name, from `rows` (1, nsensordata) and `arena`: what the
    dm_control physics and the fidelity rig's robot of either backend both offer."""

    arena: Arena
    rows: np.ndarray

    def ir_ranges(self) -> np.ndarray:
        """(8, K) IR ray distances in metres, -1 where a ray hits nothing."""
        return self.arena.layout.ir_ranges(self.rows)[0]

    def ir_incidence(self) -> np.ndarray:
        """(8, K) cosine of each IR ray's incidence on what it hits (0 where nothing)."""
        return self.arena.layout.ir_incidence(self.rows)[0]

    def wheel_speeds(self) -> np.ndarray:
        """(2,) measured wheel speeds, left and right, in Khepera units (8 mm/s)."""
        return self.arena.layout.wheel_speeds(self.rows)[0]

    def pose(self) -> np.ndarray:
        """(3,) x, y (m) and heading (rad) of the robot in the world."""
        layout = self.arena.layout
        return np.append(layout.position(self.rows)[0, :2], layout.heading(self.rows)[0])

    def sensor_frames(self) -> tuple[np.ndarray, np.ndarray]:
        """World positions (8, 3) and unit axes (8, 3) of the eight sensors."""
        positions, axes = self.arena.layout.sensor_frames(self.rows)
        return positions[0], axes[0]


class KheperaPhysics(NamedReadings, mujoco.Physics):
    """dm_control's Physics of one robot in an arena, with the arena's named readings."""

    arena: Arena

    @classmethod
    def of(cls, arena: Arena) -> KheperaPhysics:
        """A physics with its own copy of the arena's model (its lamps switch on and off)."""
        physics = cls.from_model(mujoco.wrapper.MjModel(copy.copy(arena.model)))
        physics.arena = arena
        return physics

    @property
    def rows(self) -> np.ndarray:
        """(1, nsensordata) this robot's readings, as the batched rules take them."""
        return self.data.ptr.sensordata[None]

    def place_robot(self, x: float, y: float, heading: float) -> None:
        """Put the robot at rest at a pose on the floor."""
        place(self.model.ptr, self.arena.layout, self.data.ptr, x, y, heading)

    @property
    def lit(self) -> np.ndarray:
        """(1, L) whether each lamp's light is on, as the batched rules take it."""
        return lamps_active(self.model.ptr, self.arena.layout)[None]

    def set_lamps(self, lit: np.ndarray) -> None:
        """Switch the lamps' lights to (1, L) lit."""
        set_lamps_active(self.model.ptr, self.arena.layout, np.asarray(lit)[0])


def load_physics(path: str | Path | None = None) -> KheperaPhysics:
    """The dm_control Physics of one robot in an arena MJCF (default: the bundled one)."""
    return KheperaPhysics.of(load_arena(path))
