"""B robots, each in its own copy of the arena, stepped in lockstep in C.

Each robot is an independent trial with its own `MjData`; they share the arena's compiled
model, which MuJoCo only reads while stepping. A control step is `n` physics steps with the
sensors evaluated once, on the last: the sensor stage is off (`quiet`, a copy of the model
with `mjDSBL_SENSOR`) until the final mj_step2 and mj_step1, which compute the touch and
the position and velocity readings of the new state. That is the sequence of dm_control's
own step (mj_step2, n - 1 mj_steps, mj_step1), so a robot's state and readings are those
dm_control would give; the rangefinders, a third of a step's cost, are cast once instead of
`n` times.

MuJoCo releases the GIL while it steps, so with `threads` > 1 the robots are split into
fixed chunks stepped by a pool of threads. After a step, `rows` holds every robot's
`sensordata`: the batched rules read nothing else.
"""

from __future__ import annotations

import copy
import os
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor

import mujoco as mj
import numpy as np

from emorl.world.khepera import BAD_STATE, Arena, bad_state, place

_SENSOR_STAGE = int(mj.mjtDisableBit.mjDSBL_SENSOR)
_RK4 = int(mj.mjtIntegrator.mjINT_RK4)


def cores() -> int:
    """The cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()


class Robots:
    """B robots in one arena: stepping, placing, and every robot's readings as rows."""

    def __init__(self, arena: Arena, n: int, substeps: int, threads: int = 1):
        if n < 1:
            raise ValueError(f"a batch needs at least one robot, got {n}")
        self.arena = arena
        self.model = arena.model
        self.quiet = copy.copy(arena.model)
        self.quiet.opt.disableflags |= _SENSOR_STAGE
        self.substeps = substeps
        self.datas = [mj.MjData(self.model) for _ in range(n)]
        # Views made once per robot: each access through an MjData attribute makes a new one.
        self._ctrl = [data.ctrl[:2] for data in self.datas]
        self._sensordata = [data.sensordata for data in self.datas]
        self._warnings = [data.warning.number[BAD_STATE] for data in self.datas]
        self.rows = np.zeros((n, self.model.nsensordata))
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
            place(self.arena, self.datas[robot], x, y, heading)
            self.rows[robot] = self._sensordata[robot]

    def step(self, commands: np.ndarray) -> None:
        """One control step of every running robot under (B, 2) wheel commands."""
        self._commands = commands
        if self._pool is None:
            self._step_chunk(self._chunks[0])
        else:
            for _ in self._pool.map(self._step_chunk, self._chunks):
                pass

    def _step_chunk(self, robots: Sequence[int]) -> None:
        model, quiet, n = self.model, self.quiet, self.substeps
        split = n > 1 and model.opt.integrator != _RK4
        for b in robots:
            if self.failed[b] is not None:
                continue
            data = self.datas[b]
            self._ctrl[b][:] = self._commands[b]
            if split:  # dm_control's step, the sensors evaluated only by the last half-steps
                mj.mj_step2(quiet, data)
                if n > 2:
                    mj.mj_step(quiet, data, n - 2)
                mj.mj_step1(quiet, data)
                mj.mj_step2(model, data)
            else:
                mj.mj_step(model, data, n)
            mj.mj_step1(model, data)
            if any(self._warnings[b].tolist()):  # MuJoCo reset a state it could not step
                self.stop(
                    b,
                    f"the physics blew up at t = {data.time:.3f} s ({bad_state(data)}):"
                    " check the MJCF's timestep, masses and solver",
                )
            self.rows[b] = self._sensordata[b]
