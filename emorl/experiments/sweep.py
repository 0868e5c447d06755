"""`emorl sweep`: conditions x seeds, run in parallel, resumable, then reported.

One pure function, `run_trial`, runs one trial from its description and
returns its summary; the serial, process-pool and Ray backends all call it,
so a trial's result never depends on where it ran. A sweep folder holds
`sweep.json` (the spec and the trial list) and one run folder per trial
under `trials/`. Rerunning the same sweep skips finished trials and reruns
unfinished ones; a trial that fails is recorded with its error and the sweep
goes on.
"""

from __future__ import annotations

import dataclasses
import itertools
import os
import tempfile
import traceback
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Literal

from emorl.experiments import records
from emorl.experiments.config import RunConfig, field_paths, replace
from emorl.experiments.presets import PRESETS

SWEEP_FILE = "sweep.json"
TRIALS_DIR = "trials"

Backend = Literal["process", "serial", "ray"]


@dataclasses.dataclass(frozen=True)
class SweepConfig:
    """A grid of conditions times seeds, and where and how to run it."""

    out: str = "sweeps/sweep"
    """Sweep folder; rerunning with the same folder resumes it."""
    preset: str = ""
    """A named set of conditions (e.g. 'paper', the paper's experiment set); empty: use grid."""
    grid: tuple[str, ...] = ()
    """Conditions as FIELD=V1,V2 items (any run option), crossed with each other,
    e.g. mind.controller.reward=emotion,sensation."""
    set: tuple[str, ...] = ()
    """FIELD=VALUE settings applied to every trial, over the preset's own values
    (e.g. duration=3600 for longer paper trials)."""
    seeds: int = 10
    """Seeds per condition (0..seeds-1)."""
    backend: Backend = "process"
    """'process' (local processes), 'serial' (one after another, in this process) or 'ray'."""
    workers: int = 0
    """Parallel trials; 0 means one per core."""
    ray_address: str = ""
    """Ray cluster address; empty starts a local Ray for this sweep."""
    report: bool = True
    """Write the report when the sweep ends."""
    progress: bool = True
    """Show a progress bar over trials."""


@dataclasses.dataclass(frozen=True)
class Trial:
    """One run of a sweep: a condition, a seed and the folder it writes."""

    condition: str
    seed: int
    folder: str
    changes: dict[str, Any]
    """Dotted config fields this trial sets (condition, sweep-wide settings, seed, out)."""


def _parse_item(item: str, what: str) -> tuple[str, str]:
    name, sep, value = item.partition("=")
    if not sep or not name or not value:
        raise ValueError(f"{what} {item!r}: write it as FIELD=VALUE (e.g. seed=3)")
    return name.strip(), value.strip()


def _typed(path: str, text: str) -> Any:
    """A value from a sweep item, typed by the field it sets (checked at once)."""
    from emorl.experiments.config import _from_text

    paths = field_paths(RunConfig)
    if path not in paths:
        leaf = path.rsplit(".", 1)[-1]
        close = [p for p in paths if p.rsplit(".", 1)[-1] == leaf]
        hint = f"; did you mean {close[0]}" if close else ""
        raise ValueError(f"unknown config field {path!r}{hint} (emorl run --help lists them)")
    return _from_text(path, paths[path], [text])


def conditions(spec: SweepConfig) -> dict[str, dict[str, Any]]:
    """Condition name -> the config fields it sets, from the preset or the grid."""
    if spec.preset:
        if spec.preset not in PRESETS:
            raise ValueError(f"unknown preset {spec.preset!r}; choose one of {', '.join(PRESETS)}")
        return {name: dict(changes) for name, changes in PRESETS[spec.preset].items()}
    if not spec.grid:
        raise ValueError("empty grid: give --grid FIELD=V1,V2 (or --preset paper)")
    axes = []
    for item in spec.grid:
        path, values = _parse_item(item, "grid item")
        options = [v for v in values.split(",") if v]
        if not options:
            raise ValueError(f"grid item {item!r} has no values")
        axes.append([(path, _typed(path, v), v) for v in options])
    out = {}
    for combo in itertools.product(*axes):
        name = ",".join(f"{path.rsplit('.', 1)[-1]}={text}" for path, _, text in combo)
        out[name] = {path: value for path, value, _ in combo}
    return out


def plan(spec: SweepConfig) -> list[Trial]:
    """Every trial of a sweep, checked before any of them starts."""
    if spec.seeds < 1:
        raise ValueError(f"seeds = {spec.seeds}: need at least 1 seed per condition")
    fixed = {}
    for item in spec.set:
        path, text = _parse_item(item, "setting")
        fixed[path] = _typed(path, text)
    trials = []
    root = Path(spec.out)
    for name, changes in conditions(spec).items():
        safe = "".join(c if c.isalnum() or c in "-_=.," else "_" for c in name)
        for seed in range(spec.seeds):
            folder = root / TRIALS_DIR / safe / f"seed-{seed}"
            trial_changes = {
                **changes,
                **fixed,
                "seed": seed,
                "out": str(folder),
                "overwrite": True,
                "progress": False,
            }
            replace(RunConfig(), trial_changes)  # a bad value stops the sweep before it starts
            trials.append(Trial(name, seed, str(folder), trial_changes))
    return trials


def run_trial(trial: Trial) -> dict[str, Any]:
    """Run one trial (pure: its result depends only on its description).

    Returns {"condition", "seed", "folder", "summary"} or, when the trial failed,
    "error" instead of "summary"; a failure never escapes, so sweeps go on.
    """
    from emorl.experiments.run import run

    result: dict[str, Any] = {
        "condition": trial.condition,
        "seed": trial.seed,
        "folder": trial.folder,
    }
    try:
        folder = run(replace(RunConfig(), trial.changes))
        result["summary"] = records.read_json(folder / records.SUMMARY_FILE)
    except Exception as err:  # recorded with the trial, the sweep goes on
        result["error"] = f"{type(err).__name__}: {err}"
        result["traceback"] = traceback.format_exc(limit=5)
        folder = Path(trial.folder)  # leave the error where the report will look for it
        rows = 0
        if (folder / records.STATUS_FILE).exists():
            rows = records.read_status(folder).get("rows", 0)
        folder.mkdir(parents=True, exist_ok=True)
        records.write_status(folder, records.STATE_FAILED, rows, result["error"])
    return result


def finished_result(trial: Trial) -> dict[str, Any] | None:
    """The result of a trial that already finished, or None if it must (re)run."""
    folder = Path(trial.folder)
    try:
        if not records.run_is_finished(folder):
            return None
        summary = records.read_json(folder / records.SUMMARY_FILE)
        config = records.read_json(folder / records.CONFIG_FILE)
    except records.RunFolderError:
        return None
    expected = records.json_bytes(dataclasses.asdict(replace(RunConfig(), trial.changes)))
    if records.json_bytes(config) != expected:
        return None  # the sweep changed since this trial ran
    return {"condition": trial.condition, "seed": trial.seed, "folder": trial.folder,
            "summary": summary}  # fmt: skip


def _serial(trials: list[Trial]) -> Iterator[dict[str, Any]]:
    for trial in trials:
        yield run_trial(trial)


def _processes(trials: list[Trial], workers: int) -> Iterator[dict[str, Any]]:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    context = multiprocessing.get_context("spawn")  # fresh interpreters: no inherited state
    with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
        futures = [pool.submit(run_trial, t) for t in trials]
        for future in as_completed(futures):
            yield future.result()


def _ray(trials: list[Trial], workers: int, address: str) -> Iterator[dict[str, Any]]:
    try:
        import ray
    except ImportError:
        raise ValueError("the ray backend needs Ray: pip install 'emorl[ray]'") from None
    started_here = not ray.is_initialized()
    if started_here:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    try:
        remote = ray.remote(num_cpus=1)(run_trial)
        pending = [remote.remote(t) for t in trials]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            yield ray.get(done[0])
    finally:
        if started_here:
            ray.shutdown()


def sweep(spec: SweepConfig) -> Path:
    """Run (or resume) a sweep and, unless told not to, write its report."""
    from tqdm import tqdm

    trials = plan(spec)
    root = Path(spec.out)
    root.mkdir(parents=True, exist_ok=True)
    records.write_json(
        root / SWEEP_FILE,
        {
            "spec": dataclasses.asdict(spec),
            "conditions": conditions(spec),
            "trials": [
                {"condition": t.condition, "seed": t.seed,
                 "folder": str(Path(t.folder).relative_to(root))}
                for t in trials
            ],
        },
    )  # fmt: skip
    results = {}
    todo = []
    for trial in trials:
        done = finished_result(trial)
        if done is None:
            todo.append(trial)
        else:
            results[(trial.condition, trial.seed)] = done
    workers = spec.workers or os.cpu_count() or 1
    bar = tqdm(total=len(trials), initial=len(results), unit="trial", disable=not spec.progress)
    if spec.backend == "serial":
        stream = _serial(todo)
    elif spec.backend == "process":
        stream = _processes(todo, workers) if todo else iter(())
    else:
        stream = _ray(todo, workers, spec.ray_address) if todo else iter(())
    failures = 0
    for result in stream:
        results[(result["condition"], result["seed"])] = result
        failures += "error" in result
        bar.set_postfix_str(f"failed={failures}", refresh=False)
        bar.update(1)
    bar.close()
    if spec.report:
        from emorl.experiments.report import report

        report(root)
    return root


def load_results(root: Path) -> list[dict[str, Any]]:
    """Every trial of a sweep folder with its summary or its error (for the report)."""
    data = records.read_json(root / SWEEP_FILE)
    out = []
    for entry in data["trials"]:
        folder = root / entry["folder"]
        item = dict(entry)
        try:
            status = records.read_status(folder)
        except records.RunFolderError:
            item["error"] = "not run yet"
            out.append(item)
            continue
        if status.get("state") == records.STATE_FINISHED:
            item["summary"] = records.read_json(folder / records.SUMMARY_FILE)
        else:
            item["error"] = status.get("error") or f"trial {status.get('state')}"
        out.append(item)
    return out


def results(spec: SweepConfig) -> list[dict[str, Any]]:
    """Run a sweep and return its trials' results (`load_results`).

    An empty `spec.out` sweeps into a temporary folder, removed once the results are read:
    for scripts that want the numbers, not the runs.
    """
    if spec.out:
        return load_results(sweep(spec))
    with tempfile.TemporaryDirectory() as scratch:
        return load_results(sweep(dataclasses.replace(spec, out=scratch)))
