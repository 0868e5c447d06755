"""`emorl run`: runs of the task under the mind, B at a time, each written to its run folder.

The loop is the paper's: each mind sees its robot's observations (what the robot senses)
and answers with wheel commands, and the physics of every robot advances one control step.
`run_batch` advances B independent trials in lockstep in one process; `run` is the batch of
one that `emorl run` makes. Each control step becomes one rollout row of each trial; each
folder also gets the resolved config, metadata tying it to its exact model, a summary of
the metrics and, optionally, figures.

A trial whose physics blows up (a MuJoCo warning, NaN) or whose learner's values stop being
finite is closed as failed with its error; the rest of its batch goes on, unaffected.
"""

from __future__ import annotations

import dataclasses
import datetime
import importlib.metadata
import platform
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from tqdm import tqdm

import emorl
from emorl.arrays import NUMPY, move, to_numpy
from emorl.experiments import folders, kernels, records
from emorl.experiments.config import RunConfig, to_dict
from emorl.experiments.summary import Tally, summarize
from emorl.mind.behaviours import BEHAVIOURS
from emorl.mind.controller import LEARNED, Mind, MindStep, choice_names
from emorl.mind.emotions import EMOTIONS, MOODS
from emorl.mind.sensations import SENSATIONS, BodyRanges
from emorl.world.khepera import Arena, load_arena
from emorl.world.robots import Robots, arrays_for, make_robots
from emorl.world.task import Foraging, world_random
from emorl.world.variation import draw_body

PROGRESS_EVERY = 250
"""Control steps between progress reports (5 s simulated): cheap and still lively."""

SHARED_FIELDS = (
    "physics",
    "arrays",
    "duration",
    "quick",
    "quick_duration",
    "chunk_rows",
    "curve_window",
    "task.model",
    "task.control_timestep",
    "task.light_model",
    "task.spawn_rays",
    "mind.sensations.stillness_window",
    "mind.learner.hidden_units",
    "mind.learner.replay_size",
    "mind.learner.updates_per_decision",
    "mind.learner.torch_threads",
    "mind.learner.float_bits",
)
"""The fields the trials of a batch must share: they set its length, its world, or the
shape or precision of its arrays. Every other field is a per-robot number or choice, so trials of
different conditions can share a batch."""


def batch_key(config: RunConfig) -> tuple:
    """Trials with equal keys can run in one batch (`SHARED_FIELDS`, and as many choices)."""
    values = []
    for path in SHARED_FIELDS:
        value: Any = config
        for name in path.split("."):
            value = getattr(value, name)
        values.append(value)
    controller = config.mind.controller
    return (*values, len(choice_names(controller.control, controller.actions)))


class TrialFailed(RuntimeError):
    """A trial stopped before its end (its physics blew up, its learner diverged); the
    message is one line, and the run folder says the same."""


def default_folder(seed: int) -> Path:
    stamp = datetime.datetime.now(datetime.UTC).strftime("%Y%m%d-%H%M%S")
    return Path("runs") / f"run-{seed}-{stamp}"


def metadata(
    config: RunConfig, arena: Arena, batch: int, position: int, arrays: str
) -> dict[str, Any]:
    """What made a run's numbers: versions, the machine's numeric kernels, the model, the
    backends (`arrays`: what `arrays_about` says of the batch's), the batch and the body."""
    return {
        "emorl": emorl.__version__,
        "mujoco": mujoco.__version__,
        "dm_control": importlib.metadata.version("dm-control"),
        "numpy": np.__version__,
        "python": platform.python_version(),
        "numeric_kernels": kernels.fingerprint(),
        "numeric_kernels_about": kernels.describe(),
        "model_sha256": arena.sha256(),
        "seed": config.seed,
        "control_timestep": config.task.control_timestep,
        "physics_timestep": float(arena.model.opt.timestep),
        "physics": physics_about(config.physics),
        "arrays": arrays,
        "behaviours": list(BEHAVIOURS),
        "emotions": list(EMOTIONS),
        "sensations": list(SENSATIONS),
        "batch_size": batch,
        "batch_position": position,
        "body": dataclasses.asdict(draw_body(config.task.randomise, config.seed)),
        "body_about": "factors on the MJCF's masses, tyre friction, servo gain and each IR and"
        " light sensor's gain (all 1 unless task.randomise.enabled)",
    }


def physics_about(physics: str) -> str:
    """The physics backend and its version, as a run's metadata records it."""
    if physics == "warp":
        return f"mujoco-warp {importlib.metadata.version('mujoco-warp')}"
    return f"mujoco {mujoco.__version__}"


def arrays_about(xp: Any, device: Any) -> str:
    """The array library the rules and the minds run on, and its device, as a run's
    metadata records it: `arrays = "auto"` resolves by machine, and torch's runs round
    otherwise than numpy's."""
    if xp is NUMPY:
        return f"numpy {np.__version__}"
    import torch

    return f"torch {torch.__version__} on {device}"


def body_ranges(rules: Foraging) -> list[BodyRanges]:
    """What each mind must know of its body, read from the task's compiled model and rules."""
    return [
        BodyRanges(
            ir_max=rules.ir.max_counts,
            light_dark=rules.light.dark,
            light_bright=rules.light.bright,
            max_eating_rate=float(rate),
            full_speed=rules.full_speed,
        )
        for rate in to_numpy(rules.eating_rate)
    ]


def assemble(
    arena: Arena,
    configs: Sequence[RunConfig],
    substeps: int,
    threads: int = 1,
    xp: Any = NUMPY,
    device: Any = None,
) -> tuple[Robots, Foraging, dict[str, Any], Mind]:
    """The world, the rules (reset: the first observations) and the minds of B trials,
    each from its own seed's streams, as every run builds them; with `xp` (torch) the
    rules and the minds run on that namespace's `device`, where warp keeps its rows (the C
    physics' are copied there each step: `OnDevice`)."""
    seeds = [c.seed for c in configs]
    bodies = [draw_body(c.task.randomise, c.seed) for c in configs]
    physics = configs[0].physics  # a shared field
    robots = make_robots(physics, arena, len(configs), substeps, threads, bodies, xp, device)
    rules = Foraging(arena, [c.task for c in configs], world_random(seeds), bodies=bodies)
    obs = rules.to(xp, device).reset(robots)
    mind = Mind([c.mind for c in configs], body_ranges(rules), rules.sensor_angles, rules.dt, seeds)
    return robots, rules, obs, mind.to(xp, device)


def rollout_row(
    step: int, rules: Foraging, rows: np.ndarray, obs: dict, command: np.ndarray, m: MindStep
) -> dict[str, Any]:
    """One rollout row of every run: the state before this control step's physics."""
    food, counters, layout, xp = rules.food, rules.counters, rules.layout, rules.xp
    position = layout.position(rows)
    return {
        "step": step,
        "time": step * rules.dt,
        "x": position[:, 0],
        "y": position[:, 1],
        "heading": layout.heading(rows),
        "command": command,
        "wheel": obs["wheel_speeds"],
        "ir": obs["ir"],
        "light": obs["light"],
        "energy": obs["energy"],
        "eating": obs["eating"],
        "odour": obs["odour"],
        "contact_force": obs["contact_force"],
        "bump": obs["bump"] > 0.0,
        "lamp_lit": obs["lamps_lit"] > 0.0,
        "lamp_energy": food.energy,
        "lamp_window": xp.astype(food.window, xp.float64) * rules.dt,
        "deaths": counters.deaths,
        "collisions": counters.collisions,
        "eaten": counters.eaten,
        "sensation": m.sensations,
        "feeling": m.feelings,
        "hormone": m.hormones,
        "emotion": m.intensities,
        "dominant": m.dominant % len(MOODS),
        "behaviour": m.choice,
        "decision": m.decision,
        "reward": m.reward,
        "td_error": m.td_error,
        "q": m.q,
    }


def run(config: RunConfig, on_start: Callable[[Path], None] | None = None) -> Path:
    """One run to completion (a batch of one); returns the run folder, or raises its error.

    `on_start(folder)` is called once the folder exists (the live viewer uses it).
    """
    folder = Path(config.out) if config.out else default_folder(config.seed)
    (error,) = run_batch([config], [folder], on_start=on_start, progress=config.progress)
    if error is not None:
        raise TrialFailed(f"{folder}: {error}")
    return folder


def run_batch(
    configs: Sequence[RunConfig],
    trial_folders: Sequence[Path],
    threads: int = 1,
    on_start: Callable[[Path], None] | None = None,
    progress: bool | Callable[[int], None] = False,
) -> list[str | None]:
    """Run B trials in lockstep, each into its own folder; returns each one's error or None.

    A bad config or model stops the whole batch before any folder is touched. `progress`
    shows a bar of robot-steps, or is called with each new count of robot-steps.
    """
    configs, trial_folders = list(configs), [Path(f) for f in trial_folders]
    keys = {batch_key(c) for c in configs}
    if len(keys) != 1:
        raise ValueError("a batch mixes trials that differ in a shared field (SHARED_FIELDS)")
    first = configs[0]
    arena = load_arena(first.task.model or None)  # a bad model stops us here
    substeps = first.task.substeps(arena.model.opt.timestep)
    # Overwrites write beside the old runs and replace them only once finished.
    written = [
        records.prepare_run_folder(folder, overwrite=config.overwrite)
        for config, folder in zip(configs, trial_folders, strict=True)
    ]
    arrays = arrays_about(*arrays_for(first.physics, first.arrays))
    for b, (config, folder) in enumerate(zip(configs, written, strict=True)):
        records.write_json(folder / folders.CONFIG_FILE, to_dict(config))
        about = metadata(config, arena, len(configs), b, arrays)
        records.write_json(folder / folders.METADATA_FILE, about)
        (folder / folders.MODEL_FILE).write_text(arena.xml)
    if on_start is not None:
        for folder in written:
            on_start(folder)
    batch = None
    try:
        batch = Batch(arena, configs, written, substeps, threads)
        wall = batch.simulate(progress)
        errors = batch.finish(wall)
    except BaseException as err:  # the whole batch failed: every open trial says why
        message = f"{type(err).__name__}: {' '.join(str(err).split())}"
        recorded = set()
        if batch is not None and batch.writer is not None:
            batch.writer.close_all(finished=False, error=message)
            recorded = set(batch.recorded)
        for b, folder in enumerate(written):
            if b not in recorded and not records.run_is_finished(folder):
                records.write_status(folder, folders.STATE_FAILED, error=message)
        for new, folder in zip(written, trial_folders, strict=True):
            if records.run_is_finished(new):  # finished before the failure: keep it
                records.commit_run_folder(new, folder)
            else:
                records.discard_run_folder(new, folder)
        raise
    finally:
        if batch is not None:
            batch.robots.close()
    for new, folder, error in zip(written, trial_folders, errors, strict=True):
        if error is None:
            records.commit_run_folder(new, folder)
        else:
            records.discard_run_folder(new, folder)
    return errors


def _on_host(value: Any) -> Any:
    return to_numpy(value) if hasattr(value, "__dlpack__") else value


def _rows_of(value: Any, trials: Any) -> Any:
    """The recorded trials' part of one rollout value: (B, ...) arrays of any namespace,
    or one value for all."""
    return value[trials] if getattr(value, "ndim", 0) else value


class Batch:
    """The world, the rules, the minds, the tally and the recorder of B trials."""

    def __init__(
        self,
        arena: Arena,
        configs: list[RunConfig],
        trial_folders: list[Path],
        substeps: int,
        threads: int,
    ):
        self.configs, self.folders = configs, trial_folders
        first = configs[0]
        self.xp, device = arrays_for(first.physics, first.arrays)
        self.robots, self.rules, self.obs, self.mind = assemble(
            arena, configs, substeps, threads, self.xp, device
        )
        self.learned = to_numpy(self.mind.selection) == LEARNED
        self.tally = Tally(self.mind.choices, self.rules.dt, first.curve_window, self.xp, device)
        self.writer = None
        self.recorded = [b for b, c in enumerate(configs) if c.record]
        """The trials that keep a rollout (the writer's runs, in this order)."""
        self._slot = {b: k for k, b in enumerate(self.recorded)}
        self._recorded_index = self.xp.asarray(self.recorded, dtype=self.xp.int64, device=device)
        """`recorded` as an index on the batch's device: its rows are taken there."""
        if self.recorded:
            schemas = [
                records.rollout_schema(self.mind.choices[b], arena.n_lamps) for b in self.recorded
            ]
            kept = [trial_folders[b] for b in self.recorded]
            self.writer = records.RolloutWriter(kept, schemas, first.chunk_rows)
        self.steps = int(round(first.length / self.rules.dt))
        self.errors: list[str | None] = [None] * len(configs)
        """Why each trial stopped early (None while it runs)."""
        self.running = np.ones(len(configs), dtype=bool)
        self._running = self.xp.ones(len(configs), dtype=self.xp.bool, device=device)
        """`running` where the commands are."""
        self.interrupted: float | None = None
        """Simulated seconds at which the user stopped the batch (Ctrl-C), if they did."""

    def simulate(self, progress: bool | Callable[[int], None]) -> float:
        """The control loop for the whole run length; returns the wall-clock seconds."""
        n = len(self.configs)
        bar = None
        if progress is True:
            bar = tqdm(total=self.steps * n, unit="robot-step", mininterval=0.5, unit_scale=True)
        started = time.perf_counter()
        # A trial that fails goes on being computed beside the others, on its last readings,
        # and its numbers may overflow: that is reported once, as its error, not as warnings.
        with np.errstate(all="ignore"):
            try:
                for step in range(self.steps):
                    m = self.step(step)
                    if not self.running.any():
                        break
                    self._progress(step, bar, progress, m)
            except KeyboardInterrupt:  # Ctrl-C: stop here, keep what was simulated
                self.interrupted = self.tally.steps * self.rules.dt
        if bar is not None:
            bar.update(self.steps * n - bar.n)
            bar.close()
        elif callable(progress):
            progress((self.steps % PROGRESS_EVERY) * n)
        return time.perf_counter() - started

    def step(self, step: int) -> MindStep:
        """One control step of every trial: the minds act, the rows are recorded, the
        physics and the task's rules advance."""
        rules, robots, obs = self.rules, self.robots, self.obs
        command, m = self.mind.act(obs)
        if self.writer is not None:
            row = rollout_row(step, rules, robots.rows, obs, command, m)
            if len(self.recorded) < len(self.configs):
                row = {key: _rows_of(value, self._recorded_index) for key, value in row.items()}
            if self.xp is not NUMPY:  # the recorded trials' rows only come to the host
                row = {key: _on_host(value) for key, value in row.items()}
            self.writer.append(row)
        self.tally.add(obs, m, rules.counters)
        if not self.running.all():  # a failed trial's robot stands still
            command = self.xp.where(self._running[:, None], command, 0.0)
        self.command = rules.clip(command)
        robots.step(self.command)
        self.obs = rules.after_step(robots)
        self._check(m)
        return m

    def _progress(self, step: int, bar, progress, m: MindStep) -> None:
        if (step + 1) % PROGRESS_EVERY:
            return
        n = len(self.configs)
        if bar is not None:
            bar.update(PROGRESS_EVERY * n)
            bar.set_postfix_str(self._postfix(step + 1, self.obs, m), refresh=False)
        elif callable(progress):
            progress(PROGRESS_EVERY * n)

    def _postfix(self, steps: int, obs: dict, m: MindStep) -> str:
        t = steps * self.rules.dt
        if len(self.configs) > 1:
            return f"t={t:.0f}s deaths={int(self.rules.counters.deaths.sum())}"
        mood = MOODS[int(m.dominant[0])]
        return (
            f"t={t:.0f}s energy={obs['energy'][0]:.2f} "
            f"deaths={int(self.rules.counters.deaths[0])} {mood}"
        )

    def _check(self, m: MindStep) -> None:
        """Close the trials that failed this step: physics blown up, learner values not finite."""
        xp = self.xp
        failing = self.running & ~self.robots.alive
        if m.decision.any():  # Q values change only when a learner decides
            finite = to_numpy(xp.all(xp.isfinite(m.q), axis=1))
            failing |= self.running & self.learned & ~finite
        for b in np.flatnonzero(failing):  # rare: most steps nothing fails
            error = self.robots.failed[b]
            if error is None:  # the learner's values
                seconds = self.tally.steps * self.rules.dt
                error = (
                    f"the learner's Q values stopped being finite at t = {seconds:.2f} s:"
                    " lower mind.learner.learning_rate"
                )
                self.robots.stop(b, error)  # its physics stops too
            self.errors[b], self.running[b] = error, False
            self._running[int(b)] = False
            if b in self._slot:
                self.writer.close(self._slot[b], finished=False, error=error)
            else:
                records.write_status(self.folders[b], folders.STATE_FAILED, error=error)

    def finish(self, wall: float) -> list[str | None]:
        """Close the finished trials: merged rollout, summary, timing, figures, and only
        then the mark "finished" (a trial killed before it is rerun by a resume)."""
        n = len(self.configs)
        if self.xp is not NUMPY:  # the sums come to the host once, for the summaries
            self.tally.to_host()
            move(self.rules.counters, NUMPY)
        for b in np.flatnonzero(self.running):
            folder, config = self.folders[b], self.configs[b]
            rows = 0
            if b in self._slot:
                self.writer.close(self._slot[b], finished=True, mark=False)
                rows = int(self.writer.rows[self._slot[b]])
            records.write_json(
                folder / folders.SUMMARY_FILE, summarize(self.tally, self.rules.counters, int(b))
            )
            robot_steps = self.tally.steps * n
            records.write_json(
                folder / folders.TIMING_FILE,
                {
                    "wall_seconds": wall,
                    "steps": self.tally.steps,
                    "batch_size": n,
                    "robot_steps_per_second": robot_steps / max(wall, 1e-9),
                },
            )
            if self.interrupted is not None:  # a partial run: kept, but not finished
                self.errors[b] = (
                    f"interrupted at t = {self.interrupted:.1f} s: the rollout so far and a"
                    " partial summary are kept; run it again to finish"
                )
                records.write_status(folder, folders.STATE_FAILED, rows, self.errors[b])
                continue
            if config.figures:
                from emorl.experiments.figures import render  # matplotlib only when drawing

                render(folder, rows)
            records.write_status(folder, folders.STATE_FINISHED, rows=rows)
        return self.errors
