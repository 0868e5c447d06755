"""The configuration of one run, and the tools to set any field of it by name.

`RunConfig` nests the task (body and world rules) and the mind; the CLI, sweeps
and run folders all go through it, so a field added here is settable from the
command line, sweepable and recorded without further code.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from pathlib import Path
from typing import Any

from emorl.mind.controller import MindConfig
from emorl.options import field_paths
from emorl.world.robots import ARRAYS, PHYSICS, ArraysName, PhysicsName
from emorl.world.task import TaskConfig

MAX_STEPS = 2**53
"""Most control steps a run may count: step numbers stay exact in float64 columns."""


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """One headless run of the foraging task under the mind of the paper."""

    seed: int = 0
    """Seeds the world (sensor noise, random poses) and the mind (networks, selection)."""
    duration: float = 3600.0
    """Simulated seconds to run: one hour, long enough for the learner to beat random
    selection (docs/experiments.md has the learning curves behind this choice)."""
    quick: bool = False
    """A short run (`quick_duration`) for smoke tests and trying things out."""
    quick_duration: float = 60.0
    """Simulated seconds of a --quick run."""
    out: str = ""
    """Run folder to write; empty means runs/run-<seed>-<UTC time>."""
    overwrite: bool = False
    """Replace an existing run folder (only one that emorl wrote)."""
    record: bool = True
    """Write the per-step rollout (Parquet). Off: only config, summary and figures."""
    chunk_rows: int = 3000
    """Rows per rollout part on disk: a crash loses at most this many steps (one minute)."""
    figures: bool = True
    """Draw the PNG figures at the end of the run."""
    progress: bool = True
    """Show a progress bar on the terminal."""
    view: bool = False
    """Open the web viewer on this run as it writes (in its own process)."""
    curve_window: float = 300.0
    """Seconds per point of the learning curve in the summary and figures."""
    physics: PhysicsName = "mujoco"
    """'mujoco' (MuJoCo in C on the CPU) or 'warp' (MuJoCo Warp, on a GPU if there is one:
    `pip install -e ".[gpu]"`). Trajectories agree within the fidelity tolerances, not bit
    for bit (float32, another collision pipeline): docs/engine.md."""
    arrays: ArraysName = "auto"
    """Where the task's rules and the minds run: 'numpy' on the host, or 'torch' on the
    physics' device (beside warp on a GPU its rows never leave it); 'auto': torch beside warp
    on a GPU, numpy otherwise. On torch the numbers agree with numpy's to rounding, not bit
    for bit (docs/engine.md)."""
    task: TaskConfig = TaskConfig()
    mind: MindConfig = MindConfig()

    def __post_init__(self):
        step = self.task.control_timestep
        for name in ("duration", "quick_duration", "curve_window"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} = {value!r}: must be a finite number of seconds > 0")
            if value < step:
                raise ValueError(
                    f"{name} = {value!r}: shorter than one control step ({step} s); give at"
                    f" least {step}"
                )
            if value / step >= MAX_STEPS:
                raise ValueError(
                    f"{name} = {value!r}: more than {MAX_STEPS:.0e} control steps; give fewer"
                    " seconds"
                )
        if self.seed < 0:
            raise ValueError(f"seed = {self.seed}: must be an integer >= 0")
        if self.chunk_rows < 1:
            raise ValueError(f"chunk_rows = {self.chunk_rows!r}: must be >= 1")
        if self.physics not in PHYSICS:
            raise ValueError(f"physics = {self.physics!r}: use one of {', '.join(PHYSICS)}")
        if self.arrays not in ARRAYS:
            raise ValueError(f"arrays = {self.arrays!r}: use one of {', '.join(ARRAYS)}")

    @property
    def length(self) -> float:
        """Simulated seconds this run lasts."""
        return self.quick_duration if self.quick else self.duration


def to_dict(config: Any) -> dict[str, Any]:
    """A nested dict of plain JSON values (tuples become lists)."""
    return dataclasses.asdict(config)


def from_dict(tree: dict[str, Any]) -> RunConfig:
    """The RunConfig a run folder's config.json (`to_dict`) describes, every value checked."""

    def flat(node: dict[str, Any], prefix: str) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for key, value in node.items():
            out.update(
                flat(value, f"{prefix}{key}.")
                if isinstance(value, dict)
                else {f"{prefix}{key}": value}
            )
        return out

    return replace(RunConfig(), flat(tree, ""))


def _coerce(path: str, kind: Any, value: Any) -> Any:
    """Turn a value (from JSON or a command line) into the field's type, or explain why not."""
    origin = typing.get_origin(kind)
    if origin is typing.Literal:
        allowed = typing.get_args(kind)
        if value not in allowed:
            raise ValueError(f"{path} = {value!r}: choose one of {', '.join(map(str, allowed))}")
        return value
    if origin in (tuple, list):
        if not isinstance(value, list | tuple):
            raise ValueError(f"{path} = {value!r}: must be a list")
        args = typing.get_args(kind)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(path, args[0], v) for v in value)
        return tuple(_coerce(path, a, v) for a, v in zip(args, value, strict=True))
    if origin in (typing.Union, types.UnionType):
        return value
    if kind is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{path} = {value!r}: must be true or false")
        return value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{path} = {value!r}: must be an integer")
        return value
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"{path} = {value!r}: must be a number")
        return float(value)
    if kind in (str, Path):
        if not isinstance(value, str):
            raise ValueError(f"{path} = {value!r}: must be a string")
        return value
    return value


RENAMED = {
    "task.spawn_clearance": "task.spawn_margin, the gap beyond the chassis radius "
    "(the old 0.06 m from the centre is 0.0325 m)",
}
"""Fields that were renamed, with what replaces them: an old config.json names the fix."""


def replace(config: Any, changes: dict[str, Any]) -> Any:
    """A copy of a config with fields replaced by dotted path, each value checked."""
    paths = field_paths(type(config))
    for path in changes:
        if path in RENAMED:
            raise ValueError(f"config field {path!r} is gone: use {RENAMED[path]}")
        if path not in paths:
            close = [p for p in paths if p.split(".")[-1] == path.split(".")[-1]]
            hint = f"; did you mean {close[0]}" if close else ""
            raise ValueError(f"unknown config field {path!r}{hint} (emorl run --help lists them)")
    nested: dict[str, Any] = {}
    for path, value in changes.items():
        head, _, rest = path.partition(".")
        if rest:
            nested.setdefault(head, {})[rest] = value
        else:
            nested[head] = _coerce(path, paths[path], value)
    updates = {}
    for name, value in nested.items():
        if isinstance(value, dict):
            updates[name] = replace(getattr(config, name), value)
        else:
            updates[name] = value
    return dataclasses.replace(config, **updates)
