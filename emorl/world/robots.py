"""B robots, each in its own copy of the arena, stepped in lockstep in C.

Each robot is an independent trial with its own `MjData` and its own copy of the arena's
`MjModel`: a lamp's on/off state is its MJCF light's `active` flag, a model field, and so is
every physical number a trial may randomise. A control step is `n` physics steps with the
sensors evaluated once, on the last: the sensor stage is off (`mjDSBL_SENSOR` in the robot's
model) until the final mj_step2 and mj_step1, which compute the touch and the position and
velocity readings of the new state. That is the sequence of dm_control's
own step (mj_step2, n - 1 mj_steps, mj_step1), so a robot's state and readings are those
dm_control would give; the rangefinders, a third of a step's cost, are cast once instead of
`n` times.

MuJoCo releases the GIL while it steps, so with `threads` > 1 the robots are split into
fixed chunks stepped by a pool of threads. After a step, `rows` holds every robot's
`sensordata`: the batched rules read nothing else.
"""

from __future__ import annotations

import copy
import logging
import os
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Literal

import mujoco as mj
import numpy as np

from emorl.arrays import to_numpy
from emorl.world.khepera import (
    BAD_STATE,
    Arena,
    bad_state,
    lamps_active,
    likely_cause,
    place,
    set_lamps_active,
)
from emorl.world.variation import Body, apply_body

PhysicsName = Literal["mujoco", "warp"]
PHYSICS: tuple[str, ...] = PhysicsName.__args__
"""The physics backends: MuJoCo in C on the CPU (`Robots`), or MuJoCo Warp, every robot in
one warp data on a GPU or warp's CPU device (`emorl.world.warp_robots.WarpRobots`)."""

ArraysName = Literal["auto", "numpy", "torch"]
ARRAYS: tuple[str, ...] = ArraysName.__args__
"""Where the task's rules and the minds run: numpy on the host, or torch on the physics'
device; auto picks torch beside warp on a GPU and numpy otherwise (`arrays_for`)."""

_SENSOR_STAGE = int(mj.mjtDisableBit.mjDSBL_SENSOR)
_RK4 = int(mj.mjtIntegrator.mjINT_RK4)


def cores() -> int:
    """The cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()


BAD_STATE_MESSAGE = "Nan, Inf or huge value in Q"
"""How MuJoCo's bad-state warnings (QPOS, QVEL, QACC) begin."""


class _ReportedByRobots(logging.Filter):
    """dm_control logs every MuJoCo warning through absl; a bad state is reported by
    `Robots` itself, as the failed trial's one line naming its likely cause, so absl's line
    would only repeat it without the cause."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not record.getMessage().startswith(BAD_STATE_MESSAGE)


logging.getLogger("absl").addFilter(_ReportedByRobots())


class Robots:
    """B robots in one arena: stepping, placing, and every robot's readings as rows."""

    def __init__(
        self,
        arena: Arena,
        n: int,
        substeps: int,
        threads: int = 1,
        bodies: Sequence[Body] | None = None,
    ):
        if n < 1:
            raise ValueError(f"a batch needs at least one robot, got {n}")
        self.arena = arena
        self.models = [copy.copy(arena.model) for _ in range(n)]
        """Each robot's own model: its lamps' lights, its physical numbers."""
        for model, body in zip(self.models, bodies or (), strict=False):
            if not body.exact:
                apply_body(body, model, arena.model, arena.layout)
        self.substeps = substeps
        self.datas = [mj.MjData(model) for model in self.models]
        # Views made once per robot: each access through an MjData attribute makes a new one.
        self._opts = [model.opt for model in self.models]
        self._ctrl = [data.ctrl[:2] for data in self.datas]
        self._sensordata = [data.sensordata for data in self.datas]
        self._warnings = [data.warning.number[BAD_STATE] for data in self.datas]
        self.rows = np.zeros((n, arena.model.nsensordata))
        """(B, nsensordata) each robot's readings after the last step or placement."""
        self.failed: list[str | None] = [None] * n
        """Why each robot's physics stopped (None while it runs)."""
        self.alive = np.ones(n, dtype=bool)
        """(B,) whether each robot's physics still runs."""
        self.threads = max(1, min(threads or cores(), n))
        bounds = np.linspace(0, n, self.threads + 1).round().astype(int)
        self._chunks = [range(a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
        self._pool = ThreadPoolExecutor(self.threads) if self.threads > 1 else None
        self._commands = np.zeros((n, 2))
        self.lit = np.array([lamps_active(model, arena.layout) for model in self.models])
        """(B, L) whether each robot's lamps are on: their MJCF lights' `active` flags."""

    def __len__(self) -> int:
        return len(self.datas)

    def stop(self, robot: int, reason: str) -> None:
        """Stop one robot's physics for good: it stays where it is, its readings frozen."""
        self.failed[robot], self.alive[robot] = reason, False

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def place(self, robot: int, x: float, y: float, heading: float) -> None:
        """Put one robot at rest at a pose and read its sensors there (a robot whose physics
        failed stays where it failed)."""
        if self.failed[robot] is None:
            place(self.models[robot], self.arena.layout, self.datas[robot], x, y, heading)
            self.rows[robot] = self._sensordata[robot]

    def sense(self) -> None:
        """Read every running robot's sensors again at its present state (a check of the
        sensors themselves; a step already leaves them read)."""
        for b in np.flatnonzero(self.alive):
            mj.mj_forward(self.models[b], self.datas[b])
            self.rows[b] = self._sensordata[b]

    def set_lamps(self, lit: np.ndarray) -> None:
        """Switch each robot's lamps to (B, L) lit, in their models' lights."""
        lit = np.asarray(lit, dtype=bool)
        for robot in np.flatnonzero(np.any(lit != self.lit, axis=1)):
            set_lamps_active(self.models[robot], self.arena.layout, lit[robot])
        self.lit = lit.copy()

    def step(self, commands: np.ndarray) -> None:
        """One control step of every running robot under (B, 2) wheel commands."""
        self._commands = commands
        if self._pool is None:
            self._step_chunk(self._chunks[0])
        else:
            for _ in self._pool.map(self._step_chunk, self._chunks):
                pass

    def _step_chunk(self, robots: Sequence[int]) -> None:
        n = self.substeps
        for b in robots:
            if self.failed[b] is not None:
                continue
            model, data, opt = self.models[b], self.datas[b], self._opts[b]
            self._ctrl[b][:] = self._commands[b]
            if n > 1 and opt.integrator != _RK4:
                # dm_control's step, the sensors evaluated only by the last half-steps
                flags = opt.disableflags
                opt.disableflags = flags | _SENSOR_STAGE
                mj.mj_step2(model, data)
                if n > 2:
                    mj.mj_step(model, data, n - 2)
                mj.mj_step1(model, data)
                opt.disableflags = flags
                mj.mj_step2(model, data)
            else:
                mj.mj_step(model, data, n)
            mj.mj_step1(model, data)
            if any(self._warnings[b].tolist()):  # MuJoCo reset a state it could not step
                self.stop(
                    b,
                    f"the physics blew up at t = {data.time:.3f} s ({bad_state(data)}):"
                    f" {likely_cause(self.models[b])}",
                )
            self.rows[b] = self._sensordata[b]


class OnDevice:
    """A host `World` (`Robots`) whose readings the rules read as arrays of another
    namespace on a device: the rules and the mind in torch beside the C physics, which is
    how their device path is checked on a CPU. Every step copies the rows there and the
    commands back; a GPU physics gives its rows on the device itself."""

    def __init__(self, world: Robots, xp: Any, device: Any = None):
        self.world, self.xp, self.device = world, xp, device
        self.rows = self._there(world.rows)
        self.lit = self._there(world.lit)

    def _there(self, value: np.ndarray) -> Any:
        return self.xp.asarray(np.array(value), device=self.device)

    def __len__(self) -> int:
        return len(self.world)

    def __getattr__(self, name: str) -> Any:  # failed, alive, stop, close, models ...
        return getattr(self.world, name)

    def sense(self) -> None:
        self.world.sense()
        self.rows = self._there(self.world.rows)

    def place(self, robot: int, x: float, y: float, heading: float) -> None:
        self.world.place(robot, x, y, heading)
        self.rows[robot] = self._there(self.world.rows[robot])

    def set_lamps(self, lit: Any) -> None:
        self.world.set_lamps(to_numpy(lit))
        self.lit = self._there(self.world.lit)

    def step(self, commands: Any) -> None:
        self.world.step(to_numpy(commands))
        self.rows = self._there(self.world.rows)


def arrays_for(physics: PhysicsName, arrays: ArraysName = "auto") -> tuple[Any, Any]:
    """The array namespace and device the rules and the minds run on beside `physics`.

    auto: torch on the GPU beside warp there (the rows never leave it); numpy on a CPU,
    where it costs less per operation than torch and rounds every robot the same wherever
    it sits in the batch (torch's vectorised CPU loops need not).
    """
    if arrays not in ARRAYS:
        raise ValueError(f"arrays = {arrays!r}: use one of {', '.join(ARRAYS)}")
    device = "cpu"
    if physics == "warp" and arrays != "numpy":
        from emorl.world.warp_robots import import_warp, warp_device

        wp, _ = import_warp()
        device = str(wp.device_to_torch(warp_device()))
    if arrays == "numpy" or (arrays == "auto" and device == "cpu"):
        from emorl.arrays import NUMPY

        return NUMPY, None
    import array_api_compat.torch as xp

    return xp, device


def make_robots(
    physics: PhysicsName,
    arena: Arena,
    n: int,
    substeps: int,
    threads: int = 1,
    bodies: Sequence[Body] | None = None,
    xp: Any = None,
    device: Any = None,
):
    """B robots on the named physics backend (the warp one imported only when asked for),
    giving their rows as numpy arrays, or as arrays of `xp` on `device` (warp's own, or the C
    backend's rows copied there: `OnDevice`)."""
    from emorl.arrays import NUMPY

    on_device = xp is not None and xp is not NUMPY
    if physics == "mujoco":
        robots = Robots(arena, n, substeps, threads, bodies)
        return OnDevice(robots, xp, device) if on_device else robots
    if physics == "warp":
        from emorl.world.warp_robots import WarpRobots

        return WarpRobots(arena, n, substeps, threads, bodies, on_device=on_device)
    raise ValueError(f"physics = {physics!r}: use one of {', '.join(PHYSICS)}")
