"""`emorl run`: one headless run of the task under the mind, written to a run folder.

The loop is the paper's: the mind sees the task's observations (what the
robot senses) and answers with wheel commands through the dm_control
environment's step. Each control step becomes one rollout row; the folder
also gets the resolved config, metadata tying it to its exact model, a
summary of the metrics and figures.
"""

from __future__ import annotations

import datetime
import importlib.metadata
import platform
import time
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from tqdm import tqdm

import emorl
from emorl.experiments import kernels, records
from emorl.experiments.config import RunConfig, to_dict
from emorl.experiments.summary import Tally, summarize
from emorl.mind.behaviours import BEHAVIOURS
from emorl.mind.controller import Mind, MindStep
from emorl.mind.emotions import EMOTIONS, NEUTRAL
from emorl.mind.sensations import SENSATIONS, BodyRanges
from emorl.world.khepera import ARENA_XML, model_hash
from emorl.world.task import Foraging, make_environment

NEUTRAL_NAME = "neutral"
TIMING_FILE = "timing.json"
"""Wall-clock figures, kept out of summary.json so that summaries are reproducible."""
MODEL_FILE = "model.xml"
"""The run's own MJCF, flattened: the viewer rebuilds the scene from it."""
PROGRESS_EVERY = 250
"""Control steps between progress-bar refreshes (5 s simulated): cheap and still lively."""


def flat_mjcf(config: RunConfig) -> str:
    """The run's world as one self-contained MJCF (includes resolved), for replay."""
    return mujoco.MjSpec.from_file(str(config.task.model or ARENA_XML)).to_xml()


def default_folder(seed: int) -> Path:
    stamp = datetime.datetime.now(datetime.UTC).strftime("%Y%m%d-%H%M%S")
    return Path("runs") / f"run-{seed}-{stamp}"


def body_ranges(task: Foraging) -> BodyRanges:
    """What the mind must know of the body, read from the task's compiled model."""
    return BodyRanges(
        ir_max=task.ir_max,
        light_dark=task.light_dark,
        light_bright=task.light_bright,
        max_eating_rate=task.config.eating_rate,
        full_speed=task.full_speed,
    )


def metadata(config: RunConfig, physics) -> dict[str, Any]:
    return {
        "emorl": emorl.__version__,
        "mujoco": mujoco.__version__,
        "dm_control": importlib.metadata.version("dm-control"),
        "torch": importlib.metadata.version("torch"),
        "numpy": np.__version__,
        "python": platform.python_version(),
        "numeric_kernels": kernels.fingerprint(),
        "numeric_kernels_about": kernels.describe(),
        "model_sha256": model_hash(physics),
        "seed": config.seed,
        "control_timestep": config.task.control_timestep,
        "physics_timestep": float(physics.model.opt.timestep),
        "behaviours": list(BEHAVIOURS),
        "emotions": list(EMOTIONS),
        "sensations": list(SENSATIONS),
    }


def _columns(keys: tuple[str, ...], values: np.ndarray):
    """(column, value) pairs of a vector, one column per element.

    A float64 vector goes through `tolist()`: Python floats are the same numbers and
    make the same float64 columns as numpy scalars, and are several times faster to make.
    """
    if values.dtype == np.float64:
        values = values.tolist()
    return zip(keys, values, strict=True)


def _same_bytes(a: Any, b: Any) -> bool:
    """Whether two row values store alike: numbers as float64 bits, arrays as bytes."""
    if isinstance(a, str) or isinstance(b, str):
        return a == b
    a, b = np.asarray(a), np.asarray(b)
    if a.ndim == 0 and b.ndim == 0:
        return np.float64(a).tobytes() == np.float64(b).tobytes()
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def _agrees(row: dict[str, Any], order: records.RowOrder, values: tuple) -> bool:
    """Whether `values` holds `row`'s values in the writer's `order`, kind by kind."""
    kinds = (order.scalars, order.arrays, order.strings)
    if tuple(map(len, values)) != tuple(map(len, kinds)):
        return False
    return all(
        _same_bytes(row[key], value)
        for keys, items in zip(kinds, values, strict=True)
        for key, value in zip(keys, items, strict=True)
    )


class Recorder:
    """Turns one control step into one rollout row (named, flat columns).

    `write` sends the first row as the dict `row` makes, which fixes the columns, and
    every later one as its values in the writer's order (`append_values`): the same row,
    without a dict of 56 keys built and looked up again on every control step.
    """

    def __init__(self, mind: Mind, task: Foraging):
        self.choices = mind.choices
        self.emotion_names = (*EMOTIONS, NEUTRAL_NAME)
        self.n_lamps = len(task.food.lit)
        # Column names of the mind's vectors, made once instead of on every row.
        self._sensation_keys = tuple(f"sensation_{name}" for name in SENSATIONS)
        self._feeling_keys = tuple(f"feeling_{name}" for name in SENSATIONS)
        self._hormone_keys = tuple(f"hormone_{name}" for name in SENSATIONS)
        self._emotion_keys = tuple(f"emotion_{name}" for name in EMOTIONS)
        self._q_keys = tuple(f"q_{name}" for name in self.choices)
        self._by_values: bool | None = None  # None until the first row fixed the columns

    def write(
        self, writer: records.RolloutWriter, step: int, time_s: float, env, obs, command, m
    ) -> None:
        """Append this step's row to `writer`: `row`'s columns and values."""
        if self._by_values:
            writer.append_values(*self.values(step, time_s, env, obs, command, m))
            return
        row = self.row(step, time_s, env, obs, command, m)
        writer.append(row)
        if self._by_values is None:  # check `values` against `row` once, or keep to dicts
            order = writer.order
            values = self.values(step, time_s, env, obs, command, m)
            self._by_values = order is not None and _agrees(row, order, values)

    def values(self, step: int, time_s: float, env, obs, command, m) -> tuple[tuple, tuple, tuple]:
        """`row`'s values as (scalars, arrays, strings), each in the order of its keys.

        Vectors enter as `tolist()`: Python numbers pack into a column of the vector's own
        dtype to the same bytes as its numpy scalars.
        """
        task = env.task
        x, y, heading = env.physics.pose_floats()
        food, counters = task.food, task.counters
        scalars = (
            step,
            time_s,
            x,
            y,
            heading,
            obs["energy"][0],
            obs["eating"][0],
            obs["odour"][0],
            obs["contact_force"][0],
            bool(obs["bump"][0] > 0),
            counters.deaths,
            counters.collisions,
            counters.eaten,
            *m.sensations.tolist(),
            *m.feelings.tolist(),
            *m.hormones.tolist(),
            *m.intensities.tolist(),
            m.decision,
            m.reward,
            m.td_error,
            *m.q.tolist(),
        )
        arrays = (
            command,
            obs["wheel_speeds"],
            obs["ir"],
            obs["light"],
            food.lit,
            food.energy,
            food.window * task.dt,
        )
        strings = (self.emotion_names[m.dominant], self.choices[m.choice])
        return scalars, arrays, strings

    def row(self, step: int, time_s: float, env, obs, command, m: MindStep) -> dict[str, Any]:
        task = env.task
        x, y, heading = env.physics.pose_floats()  # Python floats: float64 columns, faster
        food, counters = task.food, task.counters
        row: dict[str, Any] = {
            "step": step,
            "time": time_s,
            "x": x,
            "y": y,
            "heading": heading,
            "command": command,
            "wheel": obs["wheel_speeds"],
            "ir": obs["ir"],
            "light": obs["light"],
            "energy": obs["energy"][0],
            "eating": obs["eating"][0],
            "odour": obs["odour"][0],
            "contact_force": obs["contact_force"][0],
            "bump": bool(obs["bump"][0] > 0),
            "lamp_lit": food.lit,
            "lamp_energy": food.energy,
            "lamp_window": food.window * task.dt,
            "deaths": counters.deaths,
            "collisions": counters.collisions,
            "eaten": counters.eaten,
        }
        row.update(_columns(self._sensation_keys, m.sensations))
        row.update(_columns(self._feeling_keys, m.feelings))
        row.update(_columns(self._hormone_keys, m.hormones))
        row.update(_columns(self._emotion_keys, m.intensities))
        row["dominant"] = self.emotion_names[m.dominant]
        row["behaviour"] = self.choices[m.choice]
        row["decision"] = m.decision
        row["reward"] = m.reward
        row["td_error"] = m.td_error
        row.update(_columns(self._q_keys, m.q))
        return row


def run(config: RunConfig, on_start=None) -> Path:
    """Run one experiment to completion; returns the run folder.

    `on_start(folder)` is called once the folder exists (the live viewer uses it).
    """
    folder = Path(config.out) if config.out else default_folder(config.seed)
    env = make_environment(config.task, seed=config.seed)  # a bad model stops us here
    records.create_run_folder(folder, overwrite=config.overwrite)
    records.write_json(folder / records.CONFIG_FILE, to_dict(config))
    writer = records.RolloutWriter(folder, chunk_rows=config.chunk_rows)
    try:
        records.write_json(folder / records.METADATA_FILE, metadata(config, env.physics))
        (folder / MODEL_FILE).write_text(flat_mjcf(config))
        if on_start is not None:
            on_start(folder)
        tally, wall = simulate(env, config, writer if config.record else None)
    except BaseException as err:
        writer.close(finished=False, error=f"{type(err).__name__}: {err}")
        raise
    writer.close(finished=True)
    records.write_json(folder / records.SUMMARY_FILE, summarize(tally, env.task, config))
    steps = tally.steps
    records.write_json(
        folder / TIMING_FILE,
        {"wall_seconds": wall, "steps": steps, "steps_per_second": steps / max(wall, 1e-9)},
    )
    if config.figures:
        from emorl.experiments.figures import draw  # matplotlib only when drawing

        draw(folder / records.FIGURES_DIR, tally, config)
    return folder


def simulate(env, config: RunConfig, writer: records.RolloutWriter | None) -> tuple[Tally, float]:
    """The control loop: the mind acts through the environment's step, for the whole run."""
    timestep = env.reset()
    task = env.task
    mind = Mind(config.mind, body_ranges(task), task.sensor_angles, task.dt, seed=config.seed)
    recorder = Recorder(mind, task)
    n_steps = int(round(config.length / task.dt))
    tally = Tally(mind.choices, task.dt, config.curve_window)
    bar = tqdm(total=n_steps, unit="step", disable=not config.progress, mininterval=0.5)
    obs = timestep.observation
    started = time.perf_counter()
    for step in range(n_steps):
        command, m = mind.act(obs)
        if writer is not None:
            recorder.write(writer, step, step * task.dt, env, obs, command, m)
        tally.add(obs, m, task.counters)
        obs = env.step(command).observation
        if (step + 1) % PROGRESS_EVERY == 0:
            bar.update(PROGRESS_EVERY)
            dominant = EMOTIONS[m.dominant] if m.dominant != NEUTRAL else NEUTRAL_NAME
            bar.set_postfix_str(
                f"t={(step + 1) * task.dt:.0f}s energy={obs['energy'][0]:.2f} "
                f"deaths={task.counters.deaths} {dominant}",
                refresh=False,
            )
    bar.update(n_steps - bar.n)
    bar.close()
    return tally, time.perf_counter() - started
