"""`emorl sweep`: conditions x seeds, packed into batches, run in parallel, resumable.

A sweep's trials are planned first (`plan`), then packed into batches: trials that share
the fields a batch must share (`run.SHARED_FIELDS`: length, world, array shapes) go in one
batch, whatever their condition, up to `batch_size` robots; each batch runs in one process
(`run_batch`) on the serial, process-pool or Ray backend. A trial's result never depends on
where it ran, nor on its batch (tests/test_determinism.py). A sweep folder holds
`sweep.json` (the spec and the trial list) and one run folder per trial under `trials/`.
Rerunning the same sweep skips finished trials and reruns unfinished ones, in new batches;
a trial that fails is recorded with its error and the sweep goes on.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import itertools
import math
import os
import signal
import tempfile
import threading
import time
import traceback
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, Literal

from emorl.experiments import folders, records
from emorl.experiments.config import RunConfig, field_paths, from_dict, replace, to_dict
from emorl.experiments.presets import PRESETS
from emorl.experiments.results import load_results
from emorl.options import parse_value
from emorl.world.robots import PhysicsName, cores

Backend = Literal["process", "serial", "ray"]

DEFAULT_BATCH_SIZE = 64
"""Robots per batch: the loop's overhead per robot-step falls with the batch, to within a few
per cent of its value at 128 robots by 64 (docs/performance.md), at about 2.3 MB a robot;
sweeps smaller than workers x 64 trials are split so every worker has work."""
WARP_BATCH_SIZE = 16384
"""Robots per batch on warp: one warp data of that many worlds fills a GPU (at about 2.3 MB
of host memory a robot for the rules and the mind, 38 GB)."""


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
    """Seeds per condition (first_seed .. first_seed + seeds - 1)."""
    first_seed: int = 0
    """The first seed of each condition. A sweep too long for one machine runs in parts
    by seed range (`--first-seed 5 --seeds 5`, ...), and `emorl report` merges the parts'
    data files into one report: a trial is the same whatever else its batch holds."""
    backend: Backend = "process"
    """'process' (local processes), 'serial' (one after another, in this process) or 'ray'."""
    workers: int = 0
    """Batches run in parallel; 0 means one per core."""
    batch_size: int = 0
    """Most trials (robots) one process advances in lockstep; 0: 64 on the C physics, up to
    16384 (a condition's seeds in one warp data) on warp. Not part of any trial's identity:
    a resumed sweep may pack its trials differently."""
    threads: int = 1
    """Physics threads per batch (MuJoCo steps its robots on them); with one worker per
    core, one thread each uses every core."""
    physics: PhysicsName = "mujoco"
    """Every trial's physics backend, 'mujoco' or 'warp' (a condition's own `physics`
    wins)."""
    done: tuple[str, ...] = ()
    """Report data files (`emorl report SWEEP --data FILE`) of earlier parts of this sweep:
    the trials they hold finished are not run again, nor listed in this folder, so a sweep
    stopped on one machine is continued on another and the parts' data merged by `emorl
    report`."""
    record_seeds: tuple[int, ...] = ()
    """Seeds whose rollouts and figures are kept; empty: every trial as its condition says.
    1000 full rollouts are gigabytes: keep a few."""
    figures: bool = False
    """Draw each trial's figures as it ends (about 2 s each); `emorl figures SWEEP` draws
    them afterwards."""
    ray_address: str = ""
    """Ray cluster address (the cluster's own exposure is its owner's choice: see
    docs/experiments.md); empty needs `ray_local`."""
    ray_local: bool = False
    """Start a local Ray for this sweep. Ray (2.61) opens its GCS, raylet and worker ports
    on every network interface, with no authentication, even when told to use 127.0.0.1:
    anyone who can reach this machine could run code in that Ray while the sweep runs. Only
    on a trusted network; the process backend runs the same trials with no network."""
    report: bool = True
    """Write the report when the sweep ends."""
    overwrite: bool = False
    """Sweep into a folder that holds a sweep of other conditions or settings, rerunning
    its trials (without it, such a folder is refused; the same sweep resumes)."""
    progress: bool = True
    """Show a progress bar over robot-steps."""

    def __post_init__(self):
        if not 1 <= self.seeds <= MAX_TRIALS:
            raise ValueError(f"seeds = {self.seeds}: give 1 to {MAX_TRIALS} seeds per condition")
        if self.workers < 0:
            raise ValueError(f"workers = {self.workers}: give a count >= 1, or 0 for one per core")
        if self.batch_size < 0:
            raise ValueError(
                f"batch_size = {self.batch_size}: need at least 1 trial per batch, or 0 for"
                " the backend's default"
            )
        if self.first_seed < 0:
            raise ValueError(f"first_seed = {self.first_seed}: must be an integer >= 0")
        outside = [seed for seed in self.record_seeds if seed not in self.seed_range]
        if outside:
            last = self.seed_range[-1]
            raise ValueError(
                f"record_seeds: seed {outside[0]} is not one of this sweep's seeds"
                f" {self.first_seed} .. {last}; give seeds in that range"
            )
        if self.threads < 1:
            raise ValueError(f"threads = {self.threads}: need at least 1 physics thread")
        if self.backend != "ray" and (self.ray_address or self.ray_local):
            option = "--ray-address" if self.ray_address else "--ray-local"
            raise ValueError(f"{option} is for --backend ray; add it, or leave {option} out")
        if self.backend == "ray" and not self.ray_address and not self.ray_local:
            raise ValueError(
                "--backend ray without --ray-address would start a local Ray, which listens on"
                " every network interface with no authentication: pass --ray-local to accept"
                " that on a trusted network, or use --backend process"
            )

    @property
    def seed_range(self) -> range:
        """Each condition's seeds."""
        return range(self.first_seed, self.first_seed + self.seeds)

    @property
    def robots_per_batch(self) -> int:
        """`batch_size`, or the physics backend's default for 0."""
        if self.batch_size:
            return self.batch_size
        return WARP_BATCH_SIZE if self.physics == "warp" else DEFAULT_BATCH_SIZE

    @property
    def parallel(self) -> int:
        """Batches run at once: `workers`, or one per core (one for warp: one device)."""
        if self.workers:
            return self.workers
        return 1 if self.physics == "warp" else cores()


@dataclasses.dataclass(frozen=True)
class Trial:
    """One run of a sweep: a condition, a seed and the folder it writes."""

    condition: str
    seed: int
    folder: str
    changes: dict[str, Any]
    """Dotted config fields this trial sets (condition, sweep-wide settings, seed, out)."""

    @property
    def config(self) -> RunConfig:
        return replace(RunConfig(), self.changes)


MAX_TRIALS = 1_000_000
"""Most trials one sweep may plan: each is a folder, and a million folders is already more
than a file system lists comfortably (a sweep of more would take its planning for a hang)."""

LOOPBACK = "127.0.0.1"
"""Where a local Ray is asked to listen (it still opens some ports on every interface)."""

SWEEP_OWNED = {
    "seed": "the sweep gives each condition --seeds seeds from --first-seed on",
    "out": "the sweep puts each trial in its own folder under --out",
    "overwrite": "the sweep decides which trials to rerun (unfinished ones)",
    "progress": "the sweep shows one progress bar for all its trials",
}
"""Run fields a sweep sets itself for every trial, and why a --set or --grid of them is
refused instead of silently ignored."""


def _parse_item(item: str, what: str) -> tuple[str, str]:
    name, sep, value = item.partition("=")
    if not sep or not name or not value:
        raise ValueError(f"{what} {item!r}: write it as FIELD=VALUE (e.g. duration=600)")
    name = name.strip()
    if name in SWEEP_OWNED:
        raise ValueError(f"{what} {item!r}: {name} cannot be set in a sweep ({SWEEP_OWNED[name]})")
    return name, value.strip()


def _once(paths: list[str], what: str) -> None:
    """Refuse a field given twice: the second would silently win (or mislabel a condition)."""
    twice = sorted({p for p in paths if paths.count(p) > 1})
    if twice:
        raise ValueError(f"{what}: {twice[0]} is given twice; give each field once")


def folder_name(condition: str) -> str:
    """A condition's folder name: its name where that is a safe file name, else the safe
    characters plus a hash of the name, so two conditions never share a folder."""
    safe = "".join(c if c.isalnum() or c in "-_=.," else "_" for c in condition)
    if safe == condition:
        return safe
    return f"{safe}-{hashlib.sha256(condition.encode()).hexdigest()[:CONDITION_HASH_CHARS]}"


CONDITION_HASH_CHARS = 8
"""Hex digits of the hash that tells apart conditions whose names needed escaping."""


def _typed(path: str, text: str, item: str) -> Any:
    """A value from a sweep item, typed and checked as `emorl run --FIELD VALUE` would be."""
    paths = field_paths(RunConfig)
    if path not in paths:
        leaf = path.rsplit(".", 1)[-1]
        close = [p for p in paths if p.rsplit(".", 1)[-1] == leaf]
        hint = f"; did you mean {close[0]}" if close else ""
        raise ValueError(f"unknown config field {path!r}{hint} (emorl run --help lists them)")
    try:
        return parse_value(RunConfig, RunConfig(), path, text)
    except ValueError as error:
        raise ValueError(f"{item!r}: {error}") from None


def conditions(spec: SweepConfig) -> dict[str, dict[str, Any]]:
    """Condition name -> the config fields it sets, from the preset or the grid."""
    if spec.preset:
        if spec.grid:
            raise ValueError(
                f"--preset {spec.preset} and --grid are alternatives: give one (--set changes"
                " a preset's trials)"
            )
        if spec.preset not in PRESETS:
            raise ValueError(f"unknown preset {spec.preset!r}; choose one of {', '.join(PRESETS)}")
        return {name: dict(changes) for name, changes in PRESETS[spec.preset].items()}
    if not spec.grid:
        raise ValueError("empty grid: give --grid FIELD=V1,V2 (or --preset paper)")
    axes = []
    items = [(item, *_parse_item(item, "grid item")) for item in spec.grid]
    _once([path for _, path, _ in items], "--grid")
    for item, path, values in items:
        options = values.split(",")
        if not all(options):
            raise ValueError(f"grid item {item!r} has an empty value; separate values by one comma")
        axes.append([(path, _typed(path, v, f"{path}={v}"), v) for v in options])
    out = {}
    for combo in itertools.product(*axes):
        name = ",".join(f"{path.rsplit('.', 1)[-1]}={text}" for path, _, text in combo)
        out[name] = {path: value for path, value, _ in combo}
    return out


def plan(spec: SweepConfig) -> list[Trial]:
    """Every trial of a sweep, checked before any of them starts."""
    fixed = {}
    settings = [_parse_item(item, "setting") for item in spec.set]
    _once([path for path, _ in settings], "--set")
    for path, text in settings:
        fixed[path] = _typed(path, text, f"{path}={text}")
    trials = []
    root = Path(spec.out)
    grid = conditions(spec)
    if len(grid) * spec.seeds > MAX_TRIALS:
        raise ValueError(
            f"{len(grid)} conditions x {spec.seeds} seeds is more than {MAX_TRIALS} trials;"
            " give fewer seeds or conditions"
        )
    for name, changes in grid.items():
        both = sorted(set(changes) & set(fixed)) if not spec.preset else []
        if both:  # a grid axis and a --set of one field; a preset's own values yield to --set
            raise ValueError(
                f"{both[0]} is both a condition's field and a --set; give it in one of them"
            )
        safe = folder_name(name)
        for seed in spec.seed_range:
            folder = root / folders.TRIALS_DIR / safe / f"seed-{seed}"
            kept = not spec.record_seeds or seed in spec.record_seeds
            trial_changes = {
                "figures": spec.figures,
                "physics": spec.physics,
                **changes,
                **fixed,
                "seed": seed,
                "out": str(folder),
                "overwrite": True,
                "progress": False,
                **({} if kept else {"record": False, "figures": False}),
            }
            replace(RunConfig(), trial_changes)  # a bad value stops the sweep before it starts
            trials.append(Trial(name, seed, str(folder), trial_changes))
    return trials


def _failure(trial: Trial, error: str, trace: str = "") -> dict[str, Any]:
    """A failed trial's result, its error also left where the report will look for it."""
    folder = Path(trial.folder)
    rows = 0
    if (folder / folders.STATUS_FILE).exists():
        try:
            status = records.read_status(folder)
        except records.RunFolderError:
            status = {}
        if status.get("state") == folders.STATE_FAILED and status.get("error"):
            error = status["error"]  # the trial's own reason, written as it failed
        rows = status.get("rows", 0)
    folder.mkdir(parents=True, exist_ok=True)
    records.write_status(folder, folders.STATE_FAILED, rows, error)
    result = {"condition": trial.condition, "seed": trial.seed, "folder": trial.folder}
    return {**result, "error": error, "traceback": trace}


def run_trials(
    trials: list[Trial], threads: int = 1, progress: Callable[[int], None] | None = None
) -> list[dict[str, Any]]:
    """Run one batch of trials (pure: each result depends only on its trial's description).

    Returns, per trial, {"condition", "seed", "folder", "summary"} or, when the trial
    failed, "error" instead of "summary"; a failure never escapes, so sweeps go on.
    """
    import multiprocessing

    from emorl.experiments.run import run_batch

    if multiprocessing.parent_process() is not None:  # a worker process of the sweep
        if _STOPPED.is_set():  # told to stop: the batches queued behind it do not start
            return [_stopped(t) for t in trials]
        signal.signal(signal.SIGINT, _stop_worker)
    try:
        errors = run_batch(
            [t.config for t in trials], [Path(t.folder) for t in trials], threads,
            progress=progress or False,
        )  # fmt: skip
    except Exception as err:  # the whole batch failed: every trial is recorded with why
        message = f"{type(err).__name__}: {' '.join(str(err).split())}"
        trace = traceback.format_exc(limit=5)
        return [_failure(t, message, trace) for t in trials]
    out = []
    for trial, error in zip(trials, errors, strict=True):
        if error is not None:
            out.append(_failure(trial, error))
            continue
        summary = records.read_json(Path(trial.folder) / folders.SUMMARY_FILE)
        out.append({"condition": trial.condition, "seed": trial.seed, "folder": trial.folder,
                    "summary": summary})  # fmt: skip
    return out


_STOPPED = threading.Event()
"""Set in a worker process once it was told to stop (Ctrl-C, or the sweep's SIGTERM)."""


def _stop_worker(signum, frame) -> None:
    """A worker's SIGINT: stop the running batch as Ctrl-C does (its trials keep their rows
    and say where they stopped), and start no other. Installed by the worker itself: a
    sweep started as a background job inherits SIGINT ignored."""
    if _STOPPED.is_set():  # Ctrl-C's SIGINT, then the sweep's: this one is the echo, and
        signal.signal(signal.SIGINT, signal.SIG_DFL)  # another (a second Ctrl-C) kills
        return
    _STOPPED.set()
    raise KeyboardInterrupt


def _stopped(trial: Trial) -> dict[str, Any]:
    """A trial of a batch that never started because the sweep was stopped (its folder is
    left as it was: a rerun runs it)."""
    return {"condition": trial.condition, "seed": trial.seed, "folder": trial.folder,
            "error": "not run: the sweep was stopped before its batch started"}  # fmt: skip


def run_trial(trial: Trial) -> dict[str, Any]:
    """One trial alone: a batch of one."""
    return run_trials([trial])[0]


WHERE_NOT_WHAT = ("out", "overwrite", "progress")
"""Run fields that say where and how a trial is written, not what it computes: a sweep
named by another path, or moved, still recognises its finished trials."""


def identity(config: dict[str, Any]) -> bytes:
    """What a trial computes: its resolved config without `WHERE_NOT_WHAT`."""
    return records.json_bytes({k: v for k, v in config.items() if k not in WHERE_NOT_WHAT})


def _protect(root: Path, spec: SweepConfig, grid: dict[str, dict[str, Any]]) -> None:
    """Refuse to sweep into a folder that is not this sweep's: a run folder, another
    folder with contents, or a sweep of other conditions or settings (whose finished trials
    it would replace), unless `overwrite`."""
    if root.exists() and not root.is_dir():
        raise ValueError(f"{root} exists and is not a folder; pick another --out")
    if not root.is_dir() or not any(root.iterdir()):
        return
    if (root / folders.STATUS_FILE).exists():
        raise ValueError(f"{root} is a run folder, not a sweep folder; pick another --out")
    if not (root / folders.SWEEP_FILE).is_file():
        if {p.name for p in root.iterdir()} == {folders.TRIALS_DIR}:
            return  # a sweep's own trials, its sweep.json lost: resume recognises them
        raise ValueError(f"{root} is not empty and holds no sweep.json; pick another --out")
    if spec.overwrite:
        return
    try:
        before = records.read_json(root / folders.SWEEP_FILE)
        same = records.json_bytes(before["conditions"]) == records.json_bytes(grid) and list(
            before["spec"]["set"]
        ) == list(spec.set)
    except (records.RunFolderError, KeyError, TypeError):
        same = False
    if not same:
        raise ValueError(
            f"{root} holds a sweep of other conditions or settings; pass --overwrite to"
            " replace it (its finished trials will be rerun), or pick another --out"
        )


def finished_result(trial: Trial) -> dict[str, Any] | None:
    """The result of a trial that already finished, or None if it must (re)run."""
    folder = Path(trial.folder)
    try:
        if not records.run_is_finished(folder):
            return None
        summary = records.read_json(folder / folders.SUMMARY_FILE)
        config = records.read_json(folder / folders.CONFIG_FILE)
    except records.RunFolderError:
        return None
    try:  # read as a config: a field added since the trial ran reads as its default
        config = to_dict(from_dict(config))
    except (ValueError, TypeError):
        return None
    if identity(config) != identity(dataclasses.asdict(trial.config)):
        return None  # the sweep changed since this trial ran
    return {"condition": trial.condition, "seed": trial.seed, "folder": trial.folder,
            "summary": summary}  # fmt: skip


def finished_elsewhere(data_files: tuple[str, ...], trials: list[Trial]) -> set[tuple[str, int]]:
    """The (condition, seed) of every finished trial in report data files (`--done`),
    refusing a file whose trials ran for another length than this sweep's (a data file
    keeps each trial's summary, not its config, so the length is what can be checked)."""
    from emorl.experiments.report import ReportConfig, read_data

    planned = {(t.condition, t.seed): t.config for t in trials}
    held = set()
    for name in data_files:
        path = Path(name)
        if not path.is_file():
            raise ValueError(f"--done {name}: no such file; give a file written by emorl"
                             " report --data")  # fmt: skip
        for item in read_data(path, ReportConfig()).trials:
            if "summary" not in item:
                continue
            key = (item["condition"], int(item["seed"]))
            config = planned.get(key)
            ran = item["summary"].get("simulated_seconds")
            if (config is not None and isinstance(ran, int | float)
                    and abs(ran - config.length) > config.task.control_timestep):  # fmt: skip
                raise ValueError(
                    f"--done {name}: {key[0]} seed {key[1]} ran {ran:g} s, this sweep's trials"
                    f" run {config.length:g} s; give the data of this sweep's settings"
                )
            held.add(key)
    return held


def batches(trials: list[Trial], size: int, workers: int) -> list[list[Trial]]:
    """Pack trials into batches: those that can share one (`run.batch_key`), in plan order,
    split evenly into batches of at most `size`, and into at least `workers` batches where
    there are enough trials, so that every worker has work."""
    from emorl.experiments.run import batch_key

    groups: dict[tuple, list[Trial]] = {}
    for trial in trials:
        groups.setdefault(batch_key(trial.config), []).append(trial)
    total = len(trials)
    out = []
    for group in groups.values():
        share = math.ceil(workers * len(group) / total) if total else 1
        n = min(len(group), max(math.ceil(len(group) / size), share))
        bounds = [round(i * len(group) / n) for i in range(n + 1)]
        out += [group[a:b] for a, b in itertools.pairwise(bounds)]
    return out


def _steps(batch: list[Trial]) -> int:
    """Robot-steps a batch takes (its progress total)."""
    config = batch[0].config
    return len(batch) * int(round(config.length / config.task.control_timestep))


def _serial(work: list[list[Trial]], threads: int, progress) -> Iterator[list[dict[str, Any]]]:
    for batch in work:
        yield run_trials(batch, threads, progress)


def _processes(work, threads: int, workers: int, progress) -> Iterator[list[dict[str, Any]]]:
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    context = multiprocessing.get_context("spawn")  # fresh interpreters: no inherited state
    with context.Manager() as manager, ProcessPoolExecutor(workers, mp_context=context) as pool:
        queue = manager.Queue()
        pending = {pool.submit(run_trials, batch, threads, queue.put) for batch in work}
        restore = _stop_workers_on_signal(pool)
        try:
            while pending:
                done, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
                while not queue.empty():
                    progress(queue.get())
                for future in done:
                    yield future.result()
        except BaseException:  # stopped: the batches not started yet never start
            for future in pending:
                future.cancel()
            raise
        finally:
            restore()


def _stop_workers_on_signal(pool) -> Callable[[], None]:
    """A sweep told to stop, by `kill` (SIGTERM) or by a SIGINT that reached it alone (not
    its process group, as a terminal's Ctrl-C does), stops as after Ctrl-C: its workers get
    SIGINT, so each running trial keeps its rows and says where it stopped, and the sweep
    ends. Without this the workers, in their own processes, ran on to their batches' end
    after the sweep had said it was interrupted. A SIGINT the sweep was started ignoring
    (a script's background job) stays ignored. Returns what puts the handlers back, unless
    a signal came: then a second one still kills at once while the workers wind up."""
    if threading.current_thread() is not threading.main_thread():
        return lambda: None  # signal handlers belong to the main thread
    wanted = [signal.SIGTERM]
    if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
        wanted.append(signal.SIGINT)
    stopped = threading.Event()

    def stop(signum, frame):
        stopped.set()
        for each in wanted:  # a second signal kills at once
            signal.signal(each, signal.SIG_DFL)
        for process in list(pool._processes.values()):  # the pool's workers (no public API)
            with contextlib.suppress(ProcessLookupError):
                os.kill(process.pid, signal.SIGINT)
        raise KeyboardInterrupt

    previous = {each: signal.signal(each, stop) for each in wanted}

    def restore() -> None:
        if stopped.is_set():
            return
        for each, handler in previous.items():
            if handler is not None:  # None: a handler installed outside Python
                signal.signal(each, handler)

    return restore


def _ray(work, threads: int, workers: int, address: str, progress):
    try:
        import ray
        from ray.util.queue import Queue
    except ImportError:
        raise ValueError("the ray backend needs Ray: pip install 'emorl[ray]'") from None
    started_here = not ray.is_initialized()
    if started_here:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:  # ray_local: bind what Ray lets us bind to loopback (see SweepConfig.ray_local)
            ray.init(
                num_cpus=workers * threads, include_dashboard=False, log_to_driver=False,
                _node_ip_address=LOOPBACK,
            )  # fmt: skip
    try:
        queue = Queue()
        remote = ray.remote(num_cpus=threads)(run_trials)
        pending = [remote.remote(batch, threads, queue.put) for batch in work]
        while pending:
            done, pending = ray.wait(pending, num_returns=1, timeout=0.5)
            while not queue.empty():
                progress(queue.get())
            for ref in done:
                yield ray.get(ref)
    finally:
        if started_here:
            ray.shutdown()


def sweep(spec: SweepConfig) -> Path:
    """Run (or resume) a sweep and, unless told not to, write its report."""
    from tqdm import tqdm

    trials = plan(spec)
    if spec.done:
        held = finished_elsewhere(spec.done, trials)
        trials = [t for t in trials if (t.condition, t.seed) not in held]
    root = Path(spec.out)
    grid = conditions(spec)
    _protect(root, spec, grid)
    root.mkdir(parents=True, exist_ok=True)
    records.write_json(
        root / folders.SWEEP_FILE,
        {
            "spec": dataclasses.asdict(spec),
            "conditions": grid,
            "trials": [
                {"condition": t.condition, "seed": t.seed,
                 "folder": str(Path(t.folder).relative_to(root))}
                for t in trials
            ],
        },
    )  # fmt: skip
    todo = [trial for trial in trials if finished_result(trial) is None]
    workers = spec.parallel
    work = batches(todo, spec.robots_per_batch, workers)
    bar = tqdm(total=sum(map(_steps, work)), unit="robot-step", unit_scale=True,
               disable=not spec.progress, mininterval=0.5)  # fmt: skip
    if spec.backend == "serial" or not work:
        stream = _serial(work, spec.threads, bar.update)
    elif spec.backend == "process":
        stream = _processes(work, spec.threads, min(workers, len(work)), bar.update)
    else:
        stream = _ray(work, spec.threads, workers, spec.ray_address, bar.update)
    failures = 0
    started = time.perf_counter()
    for batch in stream:
        failures += sum("error" in result for result in batch)
        bar.set_postfix_str(f"failed={failures}", refresh=False)
    bar.update(bar.total - bar.n)
    bar.close()
    elapsed = time.perf_counter() - started
    if spec.report:
        from emorl.experiments.report import report

        report(root)
    if spec.progress and work:
        print(f"{len(todo)} trials in {len(work)} batches, {elapsed:.0f} s")
    if todo and failures == len(todo):
        from emorl.experiments.run import TrialFailed

        raise TrialFailed(
            f"every trial of the sweep failed ({failures}); see {root / folders.TRIALS_DIR}/*/"
            f"*/{folders.STATUS_FILE} for why"
        )
    return root


def results(spec: SweepConfig) -> list[dict[str, Any]]:
    """Run a sweep and return its trials' results (`load_results`).

    An empty `spec.out` sweeps into a temporary folder, removed once the results are read:
    for scripts that want the numbers, not the runs.
    """
    if spec.out:
        return load_results(sweep(spec))
    with tempfile.TemporaryDirectory() as scratch:
        return load_results(sweep(dataclasses.replace(spec, out=scratch)))
