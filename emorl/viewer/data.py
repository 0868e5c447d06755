"""What the viewer replays: a run folder's rollout, config and MJCF, or a sweep of them.

Everything is read through `emorl.experiments.records`, and checked here, before any
server starts: a broken folder must fail with one line, not with a half-working page.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pyarrow as pa

from emorl.experiments import folders, records
from emorl.experiments.folders import MODEL_FILE, SWEEP_FILE
from emorl.experiments.records import RunFolderError
from emorl.experiments.results import trial_folder
from emorl.mind.controller import choice_names
from emorl.world.khepera import lamp_count

EVENT_KINDS = ("decision", "death", "collision", "emotion")
"""What the timeline can jump to: a learning decision, a death (deaths increments), a
collision onset (bump) and a change of the dominant emotion."""
EVENT_LABELS = {
    "decision": "decision",
    "death": "death",
    "collision": "collision",
    "emotion": "emotion change",
}
"""How the timeline names each kind of event."""

TASK_NUMBERS = ("control_timestep", "odour_radius")
"""Config fields the replay needs: seconds per row and the odour disc's radius (m)."""


@dataclasses.dataclass(frozen=True, eq=False)
class Replay:
    """One run's recorded state, as numpy arrays indexed by control step."""

    folder: Path
    config: dict[str, Any]
    status: dict[str, Any]
    model: mujoco.MjModel
    model_xml: str
    columns: dict[str, np.ndarray]
    """Every numeric and bool column as float64 (bools as 0/1)."""
    ir: np.ndarray
    wheel: np.ndarray
    lamp_lit: np.ndarray
    lamp_window: np.ndarray
    dominant: np.ndarray
    behaviour: np.ndarray
    events: dict[str, np.ndarray]
    """Sorted frame indices of each kind in EVENT_KINDS."""

    @property
    def n(self) -> int:
        return len(self.time)

    @property
    def time(self) -> np.ndarray:
        return self.columns["time"]

    @property
    def dt(self) -> float:
        """Seconds per control step (task.control_timestep, checked by load_replay)."""
        return float(self.config["task"]["control_timestep"])

    @property
    def running(self) -> bool:
        """Still being written: marked running, and its process alive."""
        return self.status["state"] == folders.STATE_RUNNING and records.writer_alive(self.status)

    def names(self, prefix: str) -> list[str]:
        """Names after `prefix_` in column order: names('emotion') -> ['happiness', ...]."""
        start = f"{prefix}_"
        return [key[len(start) :] for key in self.columns if key.startswith(start)]


def run_choices(config: dict[str, Any]) -> tuple[str, ...]:
    """What the run's robot chose among, from its config.json."""
    controller = config.get("mind", {}).get("controller", {})
    return choice_names(controller.get("control", "behaviours"), controller.get("actions", ()))


def _events(columns: dict[str, np.ndarray], dominant: np.ndarray) -> dict[str, np.ndarray]:
    deaths = columns["deaths"]
    changed = np.flatnonzero(dominant[1:] != dominant[:-1]) + 1
    return {
        "decision": np.flatnonzero(columns["decision"] > 0),
        "death": np.flatnonzero(np.diff(deaths, prepend=deaths[:1]) > 0),
        "collision": np.flatnonzero(columns["bump"] > 0),
        "emotion": changed,
    }


def load_model(folder: Path) -> tuple[mujoco.MjModel, str]:
    """Compile the run's own MJCF; a missing or malformed file is a one-line error."""
    path = Path(folder) / MODEL_FILE
    try:
        xml = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise RunFolderError(
            f"{path} does not exist; the viewer rebuilds the scene from it, re-run to write it"
        ) from None
    except (OSError, UnicodeDecodeError) as error:
        raise RunFolderError(f"{path} cannot be read ({error})") from error
    try:
        model = mujoco.MjModel.from_xml_string(xml)
    except ValueError as error:
        detail = " ".join(str(error).split())
        raise RunFolderError(f"{path} is not valid MJCF ({detail}); restore or re-run") from error
    return model, xml


def load_replay(folder: Path, model: tuple[mujoco.MjModel, str] | None = None) -> Replay:
    """Read and check one run folder; `model` reuses an already compiled MJCF (live reloads)."""
    folder = Path(folder)
    status = records.read_status(folder)
    config = records.read_json(folder / folders.CONFIG_FILE)
    for name in TASK_NUMBERS:
        records.config_number(config, f"task.{name}", folder / folders.CONFIG_FILE)
    mj_model, xml = model if model is not None else load_model(folder)
    table = records.load_rollout(folder)
    where = folder / (
        folders.ROLLOUT_FILE if status["state"] == folders.STATE_FINISHED else folders.PARTS_DIR
    )
    if table.num_rows == 0:
        raise RunFolderError(f"{where} has no rows; wait for the run or re-run it")
    schema = records.rollout_schema(run_choices(config), lamp_count(mj_model))
    problem = records.schema_problem(table.schema, schema)
    if problem:
        raise RunFolderError(
            f"{where} {problem}; it was not written by this version of emorl run, re-run it"
        )
    columns: dict[str, np.ndarray] = {}
    for name, column in zip(table.column_names, table.columns, strict=True):
        if pa.types.is_string(column.type):
            continue
        if pa.types.is_integer(column.type) or pa.types.is_floating(column.type):
            columns[name] = column.to_numpy().astype(np.float64)
        elif pa.types.is_boolean(column.type):
            columns[name] = column.to_numpy(zero_copy_only=False).astype(np.float64)
    dominant = np.asarray(table.column("dominant").to_pylist(), dtype=object)
    behaviour = np.asarray(table.column("behaviour").to_pylist(), dtype=object)
    return Replay(
        folder=folder,
        config=config,
        status=status,
        model=mj_model,
        model_xml=xml,
        columns=columns,
        ir=records.column_block(table, "ir").astype(np.float64),
        wheel=records.column_block(table, "wheel").astype(np.float64),
        lamp_lit=records.column_block(table, "lamp_lit").astype(bool),
        lamp_window=records.column_block(table, "lamp_window").astype(np.float64),
        dominant=dominant,
        behaviour=behaviour,
        events=_events(columns, dominant),
    )


def next_event(replay: Replay, kind: str, frame: int, forward: bool = True) -> int | None:
    """The frame of the next (or previous) event of `kind` after `frame`, or None."""
    frames = replay.events[kind]
    if forward:
        index = int(np.searchsorted(frames, frame, side="right"))
        return int(frames[index]) if index < len(frames) else None
    index = int(np.searchsorted(frames, frame, side="left")) - 1
    return int(frames[index]) if index >= 0 else None


# --------------------------------------------------------------------------- sweeps


@dataclasses.dataclass(frozen=True)
class Trial:
    """One run of a sweep (or the single run of a run folder)."""

    condition: str
    seed: int
    folder: Path


@dataclasses.dataclass(frozen=True)
class Target:
    """What `emorl view PATH` opened: one run folder, or a sweep's trials."""

    path: Path
    trials: tuple[Trial, ...]
    is_sweep: bool

    @property
    def conditions(self) -> list[str]:
        return list(dict.fromkeys(trial.condition for trial in self.trials))

    def seeds(self, condition: str) -> list[int]:
        return [trial.seed for trial in self.trials if trial.condition == condition]

    def trial(self, condition: str, seed: int) -> Trial:
        for trial in self.trials:
            if trial.condition == condition and trial.seed == seed:
                return trial
        raise RunFolderError(f"{self.path}: no trial with condition {condition!r}, seed {seed}")


def _read_sweep(path: Path) -> Target:
    sweep_file = path / SWEEP_FILE
    sweep = records.read_json(sweep_file)
    entries = sweep.get("trials")
    if not isinstance(entries, list) or not entries:
        raise RunFolderError(f"{sweep_file} has no trials list; restore it or re-run the sweep")
    trials = []
    for i, entry in enumerate(entries):
        ok = (
            isinstance(entry, dict)
            and isinstance(entry.get("condition"), str)
            and isinstance(entry.get("seed"), int)
            and not isinstance(entry.get("seed"), bool)
            and isinstance(entry.get("folder"), str)
        )
        if not ok:
            raise RunFolderError(
                f"{sweep_file}: trials[{i}] needs a condition (str), seed (int) and folder"
                " (str); restore it or re-run the sweep"
            )
        trials.append(Trial(entry["condition"], entry["seed"], trial_folder(path, entry)))
    return Target(path, tuple(trials), is_sweep=True)


def open_target(path: Path) -> Target:
    """Tell a sweep folder (sweep.json) from a run folder (status.json), or fail in one line."""
    path = Path(path)
    if not path.exists():
        raise RunFolderError(f"{path} does not exist; point at a run folder or a sweep folder")
    if not path.is_dir():
        raise RunFolderError(f"{path} is not a folder; point at a run folder or a sweep folder")
    if (path / SWEEP_FILE).is_file():
        return _read_sweep(path)
    if not (path / folders.STATUS_FILE).is_file():
        raise RunFolderError(
            f"{path} is neither a run folder (no {folders.STATUS_FILE}) nor a sweep folder"
            f" (no {SWEEP_FILE}); point at a folder written by emorl run or emorl sweep"
        )
    seed = 0
    metadata = path / folders.METADATA_FILE
    if metadata.is_file():
        value = records.read_json(metadata).get("seed", 0)
        seed = value if isinstance(value, int) else 0
    return Target(path, (Trial(path.name or str(path), seed, path),), is_sweep=False)


def first_replay(target: Target) -> tuple[Trial, Replay]:
    """The first trial that loads; if none does, the first trial's error."""
    first_error: RunFolderError | None = None
    for trial in target.trials:
        try:
            return trial, load_replay(trial.folder)
        except RunFolderError as error:
            if not target.is_sweep:
                raise
            first_error = first_error or error
    raise RunFolderError(f"no trial of sweep {target.path} can be shown yet ({first_error})")
