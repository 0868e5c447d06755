"""Throughput of the simulation, from bare MuJoCo up to the full task step.

    python tools/bench.py [--physics-steps N] [--task-steps N] [--seed N]

Each measurement is one function returning a `Timing`; `main` runs those in
`MEASUREMENTS` and prints one table, so timing a new layer (the mind, the full
learning loop) means writing one more function and adding it there. The ratio
column compares each row's physics throughput with the bare `mj_step` loop:
what the layers above MuJoCo cost.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from collections.abc import Callable

import mujoco as mj
import numpy as np
from mujoco import rollout

from emorl.world.khepera import ARENA_XML
from emorl.world.task import TaskConfig, make_environment


@dataclasses.dataclass(frozen=True)
class Settings:
    """What the command line sets; every measurement gets the same."""

    physics_steps: int = 20_000
    task_steps: int = 2_000
    seed: int = 0
    config: TaskConfig = dataclasses.field(default_factory=TaskConfig)


@dataclasses.dataclass(frozen=True)
class Timing:
    """Steps done and wall time taken by one measurement."""

    name: str
    physics_steps: int
    control_steps: int
    wall: float
    simulated: float
    """Simulated seconds covered."""

    @property
    def physics_rate(self) -> float:
        return self.physics_steps / self.wall

    @property
    def control_rate(self) -> float:
        return self.control_steps / self.wall

    @property
    def realtime(self) -> float:
        return self.simulated / self.wall


def _arena() -> tuple[mj.MjModel, mj.MjData]:
    model = mj.MjModel.from_xml_path(str(ARENA_XML))
    return model, mj.MjData(model)


def _commands(settings: Settings, model: mj.MjModel, steps: int) -> np.ndarray:
    """(steps, nu) seeded random wheel commands, held for a control step each."""
    low, high = model.actuator_ctrlrange.T
    substeps = _substeps(settings, model)
    rng = np.random.default_rng(settings.seed)
    held = rng.uniform(low, high, size=(-(-steps // substeps), model.nu))
    return np.repeat(held, substeps, axis=0)[:steps]


def _substeps(settings: Settings, model: mj.MjModel) -> int:
    return int(round(settings.config.control_timestep / model.opt.timestep))


def _physics_timing(
    name: str, settings: Settings, model: mj.MjModel, steps: int, wall: float
) -> Timing:
    """A physics-only run: control steps are the physics steps over the task's substeps."""
    substeps = _substeps(settings, model)
    return Timing(name, steps, steps // substeps, wall, steps * model.opt.timestep)


def time_mj_step(settings: Settings) -> Timing:
    """Bare `mj_step` called from Python once per physics step, the task's commands."""
    model, data = _arena()
    steps = settings.physics_steps
    controls = _commands(settings, model, steps)
    start = time.perf_counter()
    for ctrl in controls:
        data.ctrl[:] = ctrl
        mj.mj_step(model, data)
    return _physics_timing(
        "mj_step (python loop)", settings, model, steps, time.perf_counter() - start
    )


def time_rollout(settings: Settings) -> Timing:
    """`mujoco.rollout` over the same commands: the C-level limit of one thread."""
    model, data = _arena()
    steps = settings.physics_steps
    controls = _commands(settings, model, steps)[None]
    spec = mj.mjtState.mjSTATE_FULLPHYSICS
    state = np.zeros((1, mj.mj_stateSize(model, spec)))
    mj.mj_getState(model, data, state[0], spec)
    start = time.perf_counter()
    rollout.rollout(model, data, state, controls, nstep=steps)
    return _physics_timing(
        "mujoco.rollout (1 thread)", settings, model, steps, time.perf_counter() - start
    )


def time_task(settings: Settings) -> Timing:
    """`env.step` of `make_environment()`: physics, sensors, light proxy and food rules."""
    env = make_environment(settings.config, settings.seed)
    env.reset()
    physics = env.physics
    substeps = _substeps(settings, physics.model.ptr)
    steps = settings.task_steps
    rng = np.random.default_rng(settings.seed)
    low, high = physics.model.actuator_ctrlrange[:2].T
    actions = rng.uniform(low, high, size=(steps, 2))
    start = time.perf_counter()
    for action in actions:
        env.step(action)
    wall = time.perf_counter() - start
    dt = settings.config.control_timestep
    return Timing("task env.step", steps * substeps, steps, wall, steps * dt)


MEASUREMENTS: tuple[Callable[[Settings], Timing], ...] = (time_mj_step, time_rollout, time_task)
"""Run in this order; the first is the baseline of the ratio column."""


def format_table(timings: list[Timing]) -> str:
    header = ("measurement", "physics steps/s", "control steps/s", "sim s / wall s", "vs bare")
    base = timings[0].physics_rate
    rows = [
        (
            t.name,
            f"{t.physics_rate:,.0f}",
            f"{t.control_rate:,.0f}",
            f"{t.realtime:,.1f}",
            f"{t.physics_rate / base:.3f}",
        )
        for t in timings
    ]
    widths = [max(len(row[i]) for row in (header, *rows)) for i in range(len(header))]
    lines = [
        " | ".join(
            cell.rjust(w) if i else cell.ljust(w)
            for i, (cell, w) in enumerate(zip(row, widths, strict=True))
        )
        for row in (header, tuple("-" * w for w in widths), *rows)
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    defaults = Settings()
    parser.add_argument("--physics-steps", type=int, default=defaults.physics_steps)
    parser.add_argument("--task-steps", type=int, default=defaults.task_steps)
    parser.add_argument("--seed", type=int, default=defaults.seed)
    args = parser.parse_args(argv)
    settings = Settings(args.physics_steps, args.task_steps, args.seed)

    model, _ = _arena()
    print(
        f"timestep {model.opt.timestep * 1000:g} ms, control step "
        f"{settings.config.control_timestep * 1000:g} ms ({_substeps(settings, model)} substeps), "
        f"mujoco {mj.__version__}"
    )
    print(format_table([measure(settings) for measure in MEASUREMENTS]))


if __name__ == "__main__":
    main()
