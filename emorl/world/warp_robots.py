"""B robots in one MuJoCo Warp data: the GPU physics backend (`physics = "warp"`).

MuJoCo Warp runs MuJoCo's solvers in warp kernels, every robot's world in one `Data` of
`nworld` = B: the same arena, the same MJCF, the rangefinders cast by warp's ray kernels.
`WarpRobots` is the `World` the rules read, like the C backend's `Robots`: after a step,
`rows` holds every robot's `sensordata`.

A control step is the C backend's sequence in warp: `n - 1` physics steps with the sensor
stage off, one with it on (its forward pass computes the touch and contact readings), then
the position and velocity stages of the new state and their sensors, so a row describes the
same instants as the C backend's. Warp computes in float32, with its own collision pipeline
and contact order: a trajectory agrees with the C backend's within the fidelity tolerances,
not bit for bit (docs/engine.md). With `deterministic` (the default) MuJoCo Warp orders its
contacts and constraint rows and reduces its atomics the same way on every run, so a run is
reproducible on one device; on warp's CPU device it is so anyway.

Placing a robot (a reset, a respawn after a death) is computed in C on the robot's own model,
which gives its rows at once; the pose reaches the warp data before the next step, every
placement of a step in one transfer.

The commands go in and the states are checked for blow-ups through torch views of warp's
arrays (`wp.to_torch`, no copies of the arrays). With `on_device` the readings stay there
too: `rows`, `lit` and the commands are torch tensors on warp's device, which the rules and
the mind read and write in torch (`Foraging.to`, `Mind.to`), and a control step copies
nothing off the device. Without it (numpy rules and mind on the host, the default on warp's
CPU device) each step copies the (B, nsensordata) readings to the host.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import Any

import mujoco as mj
import numpy as np
import torch

from emorl.arrays import Array
from emorl.world.khepera import Arena, lamps_active, likely_cause, place
from emorl.world.variation import Body, apply_body

INSTALL_HINT = 'physics = "warp" needs MuJoCo Warp: pip install -e ".[gpu]"'

BATCHED_BODY_FIELDS = (
    "body_mass",
    "body_inertia",
    "geom_friction",
    "actuator_gainprm",
    "actuator_biasprm",
)
"""The model fields a randomised body changes (`variation.apply_body`): one row per robot
in the warp model where some robot's body is randomised."""

CONTACTS_PER_ROBOT = 32
"""Contacts allocated per world: two tyres and a caster on the floor and a chassis against
at most a corner's walls need a dozen."""
CONSTRAINTS_PER_ROBOT = 192
"""Constraint rows allocated per world: each pyramidal contact of condim 3 takes 4, the
wheels' limits and friction loss a few more."""


def import_warp():
    """warp and mujoco_warp, or a one-line error saying how to install them."""
    try:
        import warp

        warp.config.quiet = True  # no banner
        warp.config.log_level = warp.LOG_WARNING  # no line per compiled module
        import mujoco_warp
    except ImportError as err:
        raise RuntimeError(f"{INSTALL_HINT} ({err})") from None
    warp.init()
    return warp, mujoco_warp


def warp_device(name: str = "") -> str:
    """The warp device to run on: `name`, or warp's default one (the first GPU if there is
    one, or the device of an enclosing `wp.ScopedDevice`)."""
    wp, _ = import_warp()
    if not name:
        return str(wp.get_device())
    try:
        return str(wp.get_device(name))
    except Exception as err:
        devices = ", ".join(str(d) for d in wp.get_devices())
        raise ValueError(f"warp device {name!r}: {err}; use one of {devices}") from None


class WarpRobots:
    """B robots in one MuJoCo Warp data: stepping, placing, and every robot's rows."""

    def __init__(
        self,
        arena: Arena,
        n: int,
        substeps: int,
        threads: int = 1,
        bodies: Sequence[Body] | None = None,
        device: str = "",
        deterministic: bool = True,
        on_device: bool = False,
    ):
        if n < 1:
            raise ValueError(f"a batch needs at least one robot, got {n}")
        wp, mjw = import_warp()
        self.wp, self.mjw = wp, mjw
        self.device = warp_device(device)
        self.arena, self.substeps = arena, substeps
        del threads  # warp spreads a step over the device's own threads
        model = arena.model
        layout = arena.layout
        self.bodies = list(bodies) if bodies is not None else [Body()] * n
        randomised = [b for b, body in enumerate(self.bodies) if not body.exact]
        self._scratch = mj.MjData(model)
        """Where placements are computed in C (on a copy of the model for a varied body)."""
        self._body_model = copy.copy(model) if randomised else None
        with wp.ScopedDevice(self.device):
            sizes = {name: n for name in BATCHED_BODY_FIELDS} if randomised else None
            self.model = mjw.put_model(model, batch_sizes=sizes)
            if deterministic:
                self.model.opt.deterministic = int(mjw.DeterminismType.ALL)
            mj.mj_resetDataKeyframe(model, self._scratch, layout.home_key)
            mj.mj_forward(model, self._scratch)
            self.data = mjw.put_data(
                model,
                self._scratch,
                nworld=n,
                nconmax=CONTACTS_PER_ROBOT,
                njmax=CONSTRAINTS_PER_ROBOT,
            )
        if randomised:
            self._set_bodies(randomised)
        self._sensor_off = int(mjw.DisableBit.SENSOR)
        # Torch views of warp's arrays (no copies): the commands go in, the state is checked
        # in place on the device.
        self._ctrl, self._qpos, self._qvel = (
            wp.to_torch(a) for a in (self.data.ctrl, self.data.qpos, self.data.qvel)
        )
        self.on_device = on_device
        self.torch_device = self._qpos.device
        """Where the rows, the lamps and the commands live with `on_device`."""
        self._sensordata = wp.to_torch(self.data.sensordata)
        self.rows = self._here(np.repeat(self._scratch.sensordata[None], n, axis=0))
        """(B, nsensordata) each robot's readings after the last step or placement."""
        self.failed: list[str | None] = [None] * n
        self.alive = np.ones(n, dtype=bool)
        self._alive = torch.ones(n, dtype=torch.bool, device=self.torch_device)
        """`alive` on the device, for masking there."""
        self.lit = self._here(np.repeat(lamps_active(model, layout)[None], n, axis=0))
        """(B, L) whether each robot's lamps are on (the light proxy reads it; warp draws
        no light, so nothing in the warp model changes)."""
        self._pending: dict[int, np.ndarray] = {}
        """Robots placed since the last step, and their new qpos."""
        self._key = layout.home_key

    def __len__(self) -> int:
        return len(self.alive)

    def _here(self, value: np.ndarray) -> Any:
        """A host array where the rows live: itself, or a torch tensor on warp's device."""
        if not self.on_device:
            return value
        return torch.as_tensor(np.ascontiguousarray(value), device=self.torch_device)

    def _readings(self) -> Any:
        """Every world's sensordata as float64 rows where they live (one copy out, or a
        conversion on the device)."""
        if self.on_device:
            return self._sensordata.to(torch.float64)
        return self.data.sensordata.numpy().astype(np.float64)

    def _where_alive(self, rows: Any) -> Any:
        """The new rows of running worlds; a stopped world keeps its last ones."""
        if self.on_device:
            return torch.where(self._alive[:, None], rows, self.rows)
        return np.where(self.alive[:, None], rows, self.rows)

    def _set_bodies(self, robots: list[int]) -> None:
        """Each randomised robot's rows of the batched body fields, from its body."""
        base, layout = self.arena.model, self.arena.layout
        scratch = copy.copy(base)
        values = {name: getattr(self.model, name).numpy() for name in BATCHED_BODY_FIELDS}
        for b in robots:
            apply_body(self.bodies[b], scratch, base, layout)
            for name in BATCHED_BODY_FIELDS:
                values[name][b] = getattr(scratch, name)
        for name, value in values.items():
            getattr(self.model, name).assign(value)

    def stop(self, robot: int, reason: str) -> None:
        """Stop one robot for good: its readings freeze and its wheels get no command (its
        world is still stepped with the others, apart from them)."""
        self.failed[robot], self.alive[robot] = reason, False
        self._alive[robot] = False

    def close(self) -> None:
        self._pending.clear()

    def place(self, robot: int, x: float, y: float, heading: float) -> None:
        """Put one robot at rest at a pose and read its sensors there (computed in C on its
        own body; the warp data gets the pose before the next step)."""
        if self.failed[robot] is not None:
            return
        model = self.arena.model
        if self._body_model is not None and not self.bodies[robot].exact:
            model = self._body_model
            apply_body(self.bodies[robot], model, self.arena.model, self.arena.layout)
        place(model, self.arena.layout, self._scratch, x, y, heading)
        self.rows[robot] = self._here(self._scratch.sensordata)
        self._pending[robot] = self._scratch.qpos.copy()

    def sense(self) -> None:
        """Read every running robot's sensors in warp at its present state, placements
        applied: warp's own ray casts, where `place` gave rows computed in C."""
        self._apply_placements()
        with self.wp.ScopedDevice(self.device):
            self.mjw.forward(self.model, self.data)
            rows = self._readings()
        self.rows = self._where_alive(rows)

    def set_lamps(self, lit: Any) -> None:
        """Switch each world's lamps to (B, L) lit (the light proxy reads `lit`)."""
        if self.on_device:
            self.lit = torch.as_tensor(lit, dtype=torch.bool, device=self.torch_device).clone()
        else:
            self.lit = np.asarray(lit, dtype=bool).copy()

    def _apply_placements(self) -> None:
        """Reset the placed robots' worlds to the home keyframe at their new poses."""
        if not self._pending:
            return
        wp, mjw = self.wp, self.mjw
        robots = np.fromiter(self._pending, dtype=np.int64)
        mask = np.zeros(len(self), dtype=bool)
        mask[robots] = True
        with wp.ScopedDevice(self.device):
            mjw.reset_data_keyframe(self.model, self.data, self._keyframes(mask))
            on = {"device": self._qpos.device}
            poses = torch.as_tensor(np.array([self._pending[b] for b in robots]), **on)
            self._qpos[torch.as_tensor(robots, **on)] = poses.to(self._qpos.dtype)
        self._pending.clear()

    def _keyframes(self, mask: np.ndarray):
        """Per-world keyframe index: home for the masked worlds, -1 (left alone) elsewhere."""
        keys = np.where(mask, self._key, -1).astype(np.int32)
        return self.wp.array(keys, dtype=self.wp.int32, device=self.device)

    def step(self, commands: Array) -> None:
        """One control step of every robot under (B, 2) wheel commands."""
        wp, mjw, m, d = self.wp, self.mjw, self.model, self.data
        self._apply_placements()
        with wp.ScopedDevice(self.device):
            commands = torch.as_tensor(commands, dtype=self._ctrl.dtype, device=self.torch_device)
            self._ctrl[:, :2] = torch.where(self._alive[:, None], commands, 0.0)
            flags = m.opt.disableflags
            m.opt.disableflags = flags | self._sensor_off
            for _ in range(self.substeps - 1):
                mjw.step(m, d)
            m.opt.disableflags = flags
            mjw.step(m, d)  # its forward pass: the touch and contact readings
            mjw.fwd_position(m, d)
            mjw.sensor_pos(m, d)
            mjw.fwd_velocity(m, d)
            mjw.sensor_vel(m, d)
            rows = self._readings()
            bad = self._alive & ~(self._finite(self._qpos) & self._finite(self._qvel))
        for b in torch.nonzero(bad).flatten().tolist() if bool(bad.any()) else ():
            seconds = float(d.time.numpy()[b])
            self.stop(
                int(b),
                f"the physics blew up at t = {seconds:.3f} s (a NaN or huge state in MuJoCo"
                f" Warp): {likely_cause(self.arena.model)}",
            )
        self.rows = self._where_alive(rows)

    @staticmethod
    def _finite(state: Any) -> Any:
        """(B,) whether each world's state is finite and within MuJoCo's `mjMAXVAL` (beyond it, a
        blown-up state), on the device."""
        return torch.all(torch.isfinite(state) & (torch.abs(state) < mj.mjMAXVAL), dim=1)
