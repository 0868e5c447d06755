"""The 3D replay: the run's own MJCF drawn in viser, posed from the recorded rows.

Geometry comes from mjviser's MJCF-to-trimesh conversion (`mjviser.conversions`), so
what you see is what MuJoCo simulated: edit the XML and the replay follows. The scene
graph on top is ours, because a replay needs what mjviser's live scene does not give:
a named robot frame posed from x, y, heading (there is no full qpos on disk), lamps
that go dark and light again, IR rays, a trail and the odour discs. Nothing is
re-simulated; every frame is set from one rollout row.
"""

from __future__ import annotations

import dataclasses
from typing import TypeVar

import mujoco
import numpy as np
import trimesh
import viser
import viser.transforms as vtf
from mjviser.conversions import create_primitive_mesh, get_body_name, is_fixed_body, merge_geoms

from emorl.experiments.folders import MODEL_FILE
from emorl.experiments.records import RunFolderError
from emorl.viewer.data import Replay
from emorl.viewer.style import EMOTION_RGB, FALLBACK_RGB, Rgb, SceneStyle
from emorl.world.khepera import VISIBLE_GROUPS

ROBOT_PATH = "/robot"
"""Scene name of the robot's root body frame; its position and wxyz are the replayed pose."""
LAMP_NAME = "lamp{index}"
IR_SITE_NAME = "ir{index}"
IR_TABLE_DISTANCE = "ir_table_distance"
IR_TABLE_COUNTS = "ir_table_counts"
_RGB_MAX = 255.0
_Node = TypeVar("_Node", bound=viser.SceneNodeHandle)


def heading_wxyz(heading: float | np.ndarray) -> np.ndarray:
    """Quaternion (w, x, y, z) of a yaw about +z; the inverse of the recorder's 2 atan2(z, w)."""
    half = np.asarray(heading, dtype=np.float64) / 2.0
    zeros = np.zeros_like(half)
    return np.stack([np.cos(half), zeros, zeros, np.sin(half)], axis=-1)


def _numeric(model: mujoco.MjModel, name: str) -> np.ndarray:
    try:
        return np.asarray(model.numeric(name).data, dtype=np.float64)
    except KeyError:
        raise RunFolderError(
            f"{MODEL_FILE} has no <numeric name={name!r}>; the IR rays need it, re-run"
        ) from None


def _name_id(model: mujoco.MjModel, kind: mujoco.mjtObj, name: str, why: str) -> int:
    index = mujoco.mj_name2id(model, kind, name)
    if index < 0:
        what = kind.name.removeprefix("mjOBJ_").lower()
        raise RunFolderError(f"{MODEL_FILE} has no {what} {name!r} ({why}); re-run")
    return index


def _recoloured(mesh: trimesh.Trimesh, rgb: tuple[int, int, int]) -> trimesh.Trimesh:
    mesh = mesh.copy()
    rgba = np.array([*rgb, int(_RGB_MAX)], dtype=np.uint8)
    mesh.visual = trimesh.visual.ColorVisuals(vertex_colors=np.tile(rgba, (len(mesh.vertices), 1)))
    return mesh


def _floor_rgb(model: mujoco.MjModel, geom: int | np.integer) -> tuple[int, int, int]:
    """The plane's colour: its texture's mean if it has one (a checker), else its rgba."""
    matid = int(model.geom_matid[geom])
    rgba = model.mat_rgba[matid] if matid >= 0 else model.geom_rgba[geom]
    if matid >= 0:
        texid = int(model.mat_texid[matid, int(mujoco.mjtTextureRole.mjTEXROLE_RGB)])
        if texid >= 0:
            adr, channels = int(model.tex_adr[texid]), int(model.tex_nchannel[texid])
            size = int(model.tex_width[texid] * model.tex_height[texid]) * channels
            texels = model.tex_data[adr : adr + size].reshape(-1, channels)[:, :3]
            return tuple(int(v) for v in texels.mean(axis=0) * rgba[:3])
    return tuple(int(v * _RGB_MAX) for v in rgba[:3])


def ir_colours(counts: np.ndarray, full: float, stops: tuple[Rgb, ...]) -> np.ndarray:
    """uint8 RGB per reading, interpolated through `stops` from 0 to `full` counts."""
    levels = np.linspace(0.0, 1.0, len(stops))
    value = np.clip(np.asarray(counts, dtype=np.float64) / full, 0.0, 1.0)
    table = np.asarray(stops, dtype=np.float64)
    channels = [np.interp(value, levels, table[:, c]) for c in range(3)]
    return np.stack(channels, axis=-1).astype(np.uint8)


def free_body(model: mujoco.MjModel) -> int:
    """The robot: the body with the model's free joint."""
    free = np.flatnonzero(model.jnt_type == mujoco.mjtJoint.mjJNT_FREE)
    if len(free) == 0:
        raise RunFolderError(f"{MODEL_FILE} has no free-jointed body to replay as the robot")
    return int(model.jnt_bodyid[free[0]])


def visible_geoms(model: mujoco.MjModel, bodies: set[int]) -> dict[int, list[int]]:
    """Drawn geoms per body: visible groups, not transparent, not planes (drawn apart)."""
    out: dict[int, list[int]] = {}
    for geom in range(model.ngeom):
        body = int(model.geom_bodyid[geom])
        visible = (
            int(model.geom_group[geom]) in VISIBLE_GROUPS
            and model.geom_rgba[geom, 3] > 0
            and model.geom_type[geom] != mujoco.mjtGeom.mjGEOM_PLANE
        )
        if body in bodies and visible:
            out.setdefault(body, []).append(geom)
    return out


def arena_half_width(model: mujoco.MjModel) -> float:
    """Half the floor's width (m): the scale the cameras are placed by."""
    planes = np.flatnonzero(model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE)
    sizes = [float(model.geom_size[g][:2].max()) for g in planes]
    return max(sizes) if sizes and max(sizes) > 0 else float(model.stat.extent)


def lamp_bodies(model: mujoco.MjModel, count: int) -> list[int]:
    """Bodies lamp0 .. lamp{count-1}, each with something to draw."""
    bodies = [
        _name_id(model, mujoco.mjtObj.mjOBJ_BODY, LAMP_NAME.format(index=i), "a lamp")
        for i in range(count)
    ]
    drawn = visible_geoms(model, set(bodies))
    for body in bodies:
        if body not in drawn:
            name = get_body_name(model, body)
            raise RunFolderError(f"{MODEL_FILE}: lamp body {name!r} has no visible geom")
    return bodies


def ir_sites(model: mujoco.MjModel, count: int) -> list[int]:
    """Sites ir0 .. ir{count-1}, which must all sit on one body of the robot."""
    sites = [
        _name_id(model, mujoco.mjtObj.mjOBJ_SITE, IR_SITE_NAME.format(index=k), "an IR sensor")
        for k in range(count)
    ]
    bodies = {int(model.site_bodyid[site]) for site in sites}
    robot = free_body(model)
    if len(bodies) != 1 or model.body_rootid[bodies.pop()] != model.body_rootid[robot]:
        raise RunFolderError(f"{MODEL_FILE}: the IR sites must all sit on one robot body")
    return sites


def check_model(replay: Replay) -> None:
    """Everything the scene takes from the MJCF, checked before any server starts."""
    model = replay.model
    free_body(model)
    lamp_bodies(model, replay.lamp_lit.shape[1])
    ir_sites(model, replay.ir.shape[1])
    _numeric(model, IR_TABLE_DISTANCE)
    _numeric(model, IR_TABLE_COUNTS)


@dataclasses.dataclass
class _Spinner:
    """A wheel frame and the recorded angle of its hinge at every frame."""

    handle: viser.FrameHandle
    body_pos: np.ndarray
    body_quat: np.ndarray
    joint_pos: np.ndarray
    axis: np.ndarray
    angles: np.ndarray


CAMERA_MODES = ("arena", "follow", "top-down")
"""The camera's modes: free over the whole arena (the mouse moves it), riding behind the
robot, or straight down."""


class ReplayScene:
    """Builds the scene for one run and poses it at any frame with `show(frame)`: on one
    page (a viser client) or on a server's shared scene (an export's recording)."""

    def __init__(
        self,
        server: viser.ViserServer | viser.ClientHandle,
        replay: Replay,
        style: SceneStyle | None = None,
    ):
        self.server = server
        self.style = style or SceneStyle()
        self.replay = replay
        self.model = replay.model
        self.trail_seconds = self.style.trail_seconds
        self.data = mujoco.MjData(self.model)
        mujoco.mj_kinematics(self.model, self.data)
        self.robot_body = free_body(self.model)
        self.robot_z = float(self.model.body_pos[self.robot_body][2])
        self.arena_half = self._arena_half_width()
        self._nodes: list[viser.SceneNodeHandle] = []
        self._last_lit: np.ndarray | None = None
        self._last_release: np.ndarray | None = None
        with server.atomic():
            self._add_static()
            self.robot = self._add_robot()
            self._add_lamps()
            self._add_ir_rays()
            self.trail = self._track(
                server.scene.add_line_segments(
                    "/trail",
                    np.zeros((1, 2, 3)),
                    FALLBACK_RGB,
                    thickness=self.style.trail_thickness,
                )
            )
            self.label = self._track(
                server.scene.add_label(
                    f"{ROBOT_PATH}/state",
                    "",
                    position=(0.0, 0.0, self.style.label_height),
                    anchor="bottom-center",
                )
            )
        self.set_replay(replay)

    # ---------------------------------------------------------------- building

    def _track(self, handle: _Node) -> _Node:
        """Remember a node so `remove` can take the whole scene down."""
        self._nodes.append(handle)
        return handle

    def _arena_half_width(self) -> float:
        return arena_half_width(self.model)

    def _add_static(self) -> None:
        """Floor planes, walls and other fixed geometry.

        A plane becomes mjviser's thin box, opaque in the texture's mean colour, with a
        grid of lines just above it: an opaque floor is drawn before the translucent
        odour discs, so they blend over it instead of hiding it.
        """
        style, model, scene = self.style, self.model, self.server.scene
        for geom in np.flatnonzero(model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE):
            half = model.geom_size[geom][:2]
            half = np.where(half > 0, half, self.arena_half)
            rotation = self.data.geom_xmat[geom].reshape(3, 3)
            wxyz = vtf.SO3.from_matrix(rotation).wxyz
            floor = _recoloured(create_primitive_mesh(model, int(geom)), _floor_rgb(model, geom))
            self._track(
                scene.add_mesh_trimesh(
                    f"/arena/floor{geom}", floor, position=self.data.geom_xpos[geom], wxyz=wxyz
                )
            )
            self._track(
                scene.add_grid(
                    f"/arena/floor{geom}_grid",
                    width=2 * float(half[0]),
                    height=2 * float(half[1]),
                    cell_size=style.floor_cell,
                    section_size=style.floor_cell,
                    cell_color=style.floor_line_rgb,
                    section_color=style.floor_line_rgb,
                    plane_opacity=0.0,
                    shadow_opacity=0.0,
                    position=self.data.geom_xpos[geom] + style.floor_line_lift * rotation[:, 2],
                    wxyz=wxyz,
                )
            )
        lamps = set(lamp_bodies(model, self.replay.lamp_lit.shape[1]))
        fixed = {b for b in range(model.nbody) if is_fixed_body(model, b) and b not in lamps}
        for body, geoms in visible_geoms(model, fixed).items():
            self._track(
                scene.add_mesh_trimesh(
                    f"/arena/{get_body_name(model, body)}",
                    merge_geoms(model, geoms),
                    position=self.data.xpos[body],
                    wxyz=self.data.xquat[body],
                )
            )

    def _body_paths(self) -> dict[int, str]:
        """Scene paths mirroring the robot's body tree: /robot, /robot/left_wheel ..."""
        paths = {self.robot_body: ROBOT_PATH}
        for body in range(self.robot_body + 1, self.model.nbody):
            parent = int(self.model.body_parentid[body])
            if parent in paths:
                paths[body] = f"{paths[parent]}/{get_body_name(self.model, body)}"
        return paths

    def _add_robot(self) -> viser.FrameHandle:
        model, scene = self.model, self.server.scene
        self.body_paths = self._body_paths()
        frames: dict[int, viser.FrameHandle] = {}
        for body, path in self.body_paths.items():
            root = body == self.robot_body
            frames[body] = self._track(
                scene.add_frame(
                    path,
                    show_axes=False,
                    position=(0.0, 0.0, self.robot_z) if root else model.body_pos[body],
                    wxyz=(1.0, 0.0, 0.0, 0.0) if root else model.body_quat[body],
                )
            )
        for body, geoms in visible_geoms(model, set(self.body_paths)).items():
            self._track(
                scene.add_mesh_trimesh(f"{self.body_paths[body]}/geoms", merge_geoms(model, geoms))
            )
        self._body_frames = frames
        radius, height, z = self._body_cylinder()
        shell = self.style.mood_shell_scale
        self.mood = self._track(
            scene.add_cylinder(
                f"{ROBOT_PATH}/mood",
                radius=radius * shell,
                height=height * shell,
                color=EMOTION_RGB["neutral"],
                opacity=self.style.mood_opacity,
                position=(0.0, 0.0, z),
                cast_shadow=False,
            )
        )
        self._last_mood: str | None = None
        self._last_ir: np.ndarray | None = None
        self._last_trail: tuple | None = None
        self._last_label: str | None = None
        return frames[self.robot_body]

    def _body_cylinder(self) -> tuple[float, float, float]:
        """Radius, height and centre height (in the robot's frame) of the robot's widest
        cylinder: the body the dominant emotion's colour wraps."""
        model = self.model
        cylinders = [
            g for g in range(model.ngeom)
            if model.geom_bodyid[g] == self.robot_body
            and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CYLINDER
        ]  # fmt: skip
        if not cylinders:
            return 0.03, 0.03, 0.0
        widest = max(cylinders, key=lambda g: model.geom_size[g][0])
        radius, half = model.geom_size[widest][:2]
        return float(radius), float(2.0 * half), float(model.geom_pos[widest][2])

    def _spinners(self) -> list[_Spinner]:
        """Wheels: the hinge each actuator drives spins at the recorded wheel speed.

        Wheel speeds are recorded in actuator units (the Khepera's); the actuator's gear
        turns them into joint rad/s, so the MJCF alone fixes the conversion.
        """
        model, replay = self.model, self.replay
        out = []
        for actuator in range(min(model.nu, replay.wheel.shape[1])):
            joint = int(model.actuator_trnid[actuator, 0])
            if model.actuator_trntype[actuator] != mujoco.mjtTrn.mjTRN_JOINT or joint < 0:
                continue
            body = int(model.jnt_bodyid[joint])
            if body not in self._body_frames or body == self.robot_body:
                continue
            rate = replay.wheel[:, actuator] / model.actuator_gear[actuator, 0]
            angles = np.concatenate([[0.0], np.cumsum(rate[:-1] * replay.dt)])
            out.append(
                _Spinner(
                    self._body_frames[body],
                    model.body_pos[body].copy(),
                    model.body_quat[body].copy(),
                    model.jnt_pos[joint].copy(),
                    model.jnt_axis[joint].copy(),
                    angles,
                )
            )
        return out

    def _add_lamps(self) -> None:
        """Each lamp twice, lit (model colours, glow) and dark, toggled by the recorded state."""
        style, model, scene = self.style, self.model, self.server.scene
        self.lamp_lit_nodes, self.lamp_dark_nodes, self.odour_nodes = [], [], []
        self.lamp_meshes: list[tuple[viser.SceneNodeHandle, viser.SceneNodeHandle]] = []
        """Per lamp, its lit and its dark mesh: what a click on the lamp lands on."""
        odour_radius = float(self.replay.config["task"]["odour_radius"])
        bodies = lamp_bodies(model, self.replay.lamp_lit.shape[1])
        geoms = visible_geoms(model, set(bodies))
        for i, body in enumerate(bodies):
            path = f"/lamps/{get_body_name(model, body)}"
            self._track(
                scene.add_frame(
                    path, show_axes=False, position=self.data.xpos[body], wxyz=self.data.xquat[body]
                )
            )
            mesh = merge_geoms(model, geoms[body])
            lit = self._track(scene.add_frame(f"{path}/lit", show_axes=False))
            lit_mesh = self._track(scene.add_mesh_trimesh(f"{path}/lit/mesh", mesh))
            radius = float(mesh.extents[:2].max()) / 2.0
            self._track(
                scene.add_icosphere(
                    f"{path}/lit/halo",
                    radius=radius * style.halo_scale,
                    color=tuple(int(v) for v in mesh.visual.vertex_colors[0][:3]),
                    opacity=style.halo_opacity,
                    position=mesh.centroid,
                    cast_shadow=False,
                    receive_shadow=False,
                )
            )
            dark = self._track(
                scene.add_mesh_trimesh(
                    f"{path}/dark", _recoloured(mesh, style.lamp_dark_rgb), visible=False
                )
            )
            odour = self._track(
                scene.add_cylinder(
                    f"/odour/lamp{i}",
                    radius=odour_radius,
                    height=style.odour_thickness,
                    color=style.odour_rgb,
                    opacity=style.odour_opacity,
                    position=(*self.data.xpos[body][:2], style.odour_thickness),
                    cast_shadow=False,
                    receive_shadow=False,
                    visible=False,
                )
            )
            self.lamp_lit_nodes.append(lit)
            self.lamp_dark_nodes.append(dark)
            self.lamp_meshes.append((lit_mesh, dark))
            self.odour_nodes.append(odour)

    def _add_ir_rays(self) -> None:
        """One segment per IR sensor, from its site along the site's z axis, IR-range long."""
        model = self.model
        distances = _numeric(model, IR_TABLE_DISTANCE)
        self.ir_range = float(distances[-1])
        self.ir_full = float(_numeric(model, IR_TABLE_COUNTS).max())
        sites = ir_sites(model, self.replay.ir.shape[1])
        body = int(model.site_bodyid[sites[0]])
        starts = model.site_pos[sites]
        axes = np.array([vtf.SO3(model.site_quat[s]).as_matrix()[:, 2] for s in sites])
        points = np.stack([starts, starts + self.ir_range * axes], axis=1)
        self.ir_rays = self._track(
            self.server.scene.add_line_segments(
                f"{self.body_paths[body]}/ir_rays",
                points,
                self.style.ir_stops[0],
                thickness=self.style.ir_thickness,
            )
        )

    # ---------------------------------------------------------------- replaying

    def set_replay(self, replay: Replay) -> None:
        """Swap in new rows of the same run (live reload) or another run with this model."""
        self.replay = replay
        self.spinners = self._spinners()
        trail_rgb = np.array(
            [EMOTION_RGB.get(name, FALLBACK_RGB) for name in EMOTION_RGB], dtype=np.uint8
        )
        codes = {name: i for i, name in enumerate(EMOTION_RGB)}
        fallback = np.array(FALLBACK_RGB, dtype=np.uint8)
        index = np.array([codes.get(name, -1) for name in replay.dominant])
        self._trail_rgb = np.where(index[:, None] >= 0, trail_rgb[index], fallback)
        self._last_lit = None
        self._last_release = None
        self._last_ir = self._last_trail = self._last_label = None

    def pose(self, frame: int) -> tuple[np.ndarray, np.ndarray]:
        """The robot frame's position and wxyz that `show(frame)` sets."""
        x, y, heading = (self.replay.columns[c][frame] for c in ("x", "y", "heading"))
        return np.array([x, y, self.robot_z]), heading_wxyz(heading)

    def _trail_stride(self) -> int:
        steps = int(round(self.trail_seconds / self.replay.dt))
        return max(1, int(np.ceil(steps / self.style.trail_max_points)))

    def _trail_points(self, frame: int) -> tuple[np.ndarray, np.ndarray]:
        """The trail up to the last of its fixed samples at or before `frame` (every
        `_trail_stride` steps): neighbouring frames share it, so it is sent only when it
        gains a sample."""
        replay, style = self.replay, self.style
        stride = self._trail_stride()
        last = frame // stride * stride
        start = max(0, last - int(round(self.trail_seconds / replay.dt)))
        index = np.arange(last, start - 1, -stride)[::-1]
        if len(index) < 2:
            index = np.array([last, last])
        xyz = np.stack(
            [
                replay.columns["x"][index],
                replay.columns["y"][index],
                np.full(len(index), style.trail_height),
            ],
            axis=1,
        )
        points = np.stack([xyz[:-1], xyz[1:]], axis=1)
        rgb = self._trail_rgb[index]
        colours = np.stack([rgb[:-1], rgb[1:]], axis=1)
        return points, colours

    def show(self, frame: int) -> None:
        """Pose everything at one recorded control step."""
        replay = self.replay
        frame = int(np.clip(frame, 0, replay.n - 1))
        position, wxyz = self.pose(frame)
        lit = replay.lamp_lit[frame]
        release = replay.lamp_window[frame] > 0
        trail = (frame // self._trail_stride(), self.trail_seconds, id(replay))
        rgb = ir_colours(replay.ir[frame], self.ir_full, self.style.ir_stops)
        label = f"{replay.dominant[frame]} · {replay.behaviour[frame]}"
        with self.server.atomic():  # what did not change since the last frame is not sent
            self.robot.position = position
            self.robot.wxyz = wxyz
            for spinner in self.spinners:
                turn = vtf.SO3.exp(spinner.axis * spinner.angles[frame])
                body = vtf.SO3(spinner.body_quat)
                offset = spinner.joint_pos - turn.apply(spinner.joint_pos)
                spinner.handle.wxyz = (body @ turn).wxyz
                spinner.handle.position = spinner.body_pos + body.apply(offset)
            if self._last_ir is None or not np.array_equal(rgb, self._last_ir):
                self.ir_rays.colors = np.repeat(rgb[:, None, :], 2, axis=1)
                self._last_ir = rgb
            if self._last_lit is None or not np.array_equal(lit, self._last_lit):
                for i, on in enumerate(lit):
                    self.lamp_lit_nodes[i].visible = bool(on)
                    self.lamp_dark_nodes[i].visible = not on
                self._last_lit = lit.copy()
            if self._last_release is None or not np.array_equal(release, self._last_release):
                for i, on in enumerate(release):
                    self.odour_nodes[i].visible = bool(on)
                self._last_release = release.copy()
            if trail != self._last_trail:
                self.trail.points, self.trail.colors = self._trail_points(frame)
                self._last_trail = trail
            if label != self._last_label:
                self.label.text = label
                self._last_label = label
            mood = str(replay.dominant[frame])
            if mood != self._last_mood:  # the body wears the dominant emotion's colour
                self.mood.color = EMOTION_RGB.get(mood, FALLBACK_RGB)
                self._last_mood = mood

    def initial_camera(self) -> tuple[np.ndarray, np.ndarray]:
        """Camera position and look-at: the whole arena, from the south, looking down."""
        style = self.style
        elevation = np.deg2rad(style.camera_elevation_deg)
        distance = style.camera_distance * self.arena_half
        position = np.array([0.0, -np.cos(elevation), np.sin(elevation)]) * distance
        return position, np.zeros(3)

    def camera(self, mode: str, frame: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Camera position, look-at and up direction of a mode of CAMERA_MODES at a frame:
        'arena' (the whole arena, as at the start), 'top-down' (straight down, north up)
        or 'follow' (behind and above the robot, looking at it)."""
        style = self.style
        if mode == "top-down":
            height = style.top_down_distance * self.arena_half
            return np.array([0.0, 0.0, height]), np.zeros(3), np.array([0.0, 1.0, 0.0])
        if mode == "follow":
            position, wxyz = self.pose(frame)
            heading = vtf.SO3(wxyz).as_matrix()[:, 0]  # the robot's forward axis
            back = -heading[:2] / max(np.linalg.norm(heading[:2]), 1e-9)
            elevation = np.deg2rad(style.follow_elevation_deg)
            offset = np.array([*back * np.cos(elevation), np.sin(elevation)])
            return position + offset * style.follow_distance, position, np.array([0.0, 0.0, 1.0])
        position, look_at = self.initial_camera()
        return position, look_at, np.array([0.0, 0.0, 1.0])

    def remove(self) -> None:
        """Take every node of this scene out of the server (before building another run's)."""
        with self.server.atomic():
            for handle in reversed(self._nodes):
                handle.remove()
        self._nodes.clear()
