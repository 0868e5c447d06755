"""Throughput of the simulation, from bare MuJoCo physics up to the full learning loop.

    python tools/bench.py [--duration S] [--repeats N] [--seed N]
                          [--no-breakdown] [--no-memory] [--no-sweep] [--scaling]

One process measures, interleaved round by round and best of `--repeats`, so the
ratios hold on a noisy machine:

  (a) bare physics: `mujoco.rollout` of the arena model, sensors included (the limit);
  (b) the task step: `env.step` of the foraging task (sensors, light proxy, food rules);
  (c) the full loop of `emorl run`: `emorl.experiments.run.simulate` (task, sensations,
      emotions, behaviours, learner, tally) with a `RolloutWriter` into a temporary run
      folder, closed (rollout merged) within the timing;
  (d) the same loop with recording off;

and, for reference, bare `mj_step` called from Python once per physics step. Each row
gives control steps per second and simulated seconds per wall second, by the wall clock
and by the process's CPU clock (what other work on the machine disturbs least), and its
ratio to (a). Then, unless switched off:

  - the cost of each component of (c) in microseconds per control step, from a cProfile
    of one run aggregated by component, the profiler's own cost per call taken off, and
    scaled to (c)'s unprofiled time per step;
  - the peak memory (max RSS) of one default-length `emorl run --no-progress`;
  - the speed-up of a process-pool sweep of two equal trials with 2 workers over 1;
  - with --scaling, how (b) and (c) grow with the run length and the number of lamps.

docs/performance.md explains the method and records the figures.
"""

from __future__ import annotations

import argparse
import collections
import cProfile
import dataclasses
import pstats
import re
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import mujoco as mj
import numpy as np
from mujoco import rollout

from emorl.experiments import records
from emorl.experiments.config import RunConfig
from emorl.experiments.run import simulate
from emorl.mind.learner import LearnerConfig, QLearner
from emorl.world.khepera import ARENA_XML
from emorl.world.task import TaskConfig, make_environment

# The targets of the performance issue, checked in the printout.
TARGET_LOOP = 0.5
"""(c) at least half as many control steps per second as (a)."""
TARGET_RECORDING = 0.10
"""Recording adds less than 10 % to the loop's time."""
TARGET_MEMORY_MB = 500.0
"""One default-length run in less than 500 MB."""
TARGET_SWEEP = 1.8
"""Two sweep workers at least 1.8 times as fast as one (on two free cores)."""


@dataclasses.dataclass(frozen=True)
class Settings:
    """What the command line sets; every measurement gets the same."""

    duration: float = 60.0
    """Simulated seconds per measurement (3000 control steps at the default 20 ms)."""
    repeats: int = 3
    seed: int = 0
    config: RunConfig = dataclasses.field(default_factory=RunConfig)

    @property
    def task(self) -> TaskConfig:
        return self.config.task

    @property
    def run_config(self) -> RunConfig:
        """The config of (c) and (d): a quick run of `duration`, nothing on the terminal."""
        return dataclasses.replace(
            self.config,
            seed=self.seed,
            quick=True,
            quick_duration=self.duration,
            progress=False,
            figures=False,
        )


@dataclasses.dataclass(frozen=True)
class Timing:
    """Control steps done, simulated seconds covered and the clocks' readings."""

    name: str
    control_steps: int
    simulated: float
    wall: float
    cpu: float

    @property
    def rate(self) -> float:
        return self.control_steps / self.wall

    @property
    def cpu_rate(self) -> float:
        return self.control_steps / self.cpu

    @property
    def realtime(self) -> float:
        return self.simulated / self.wall


@contextmanager
def clocks() -> Iterator[list[float]]:
    """Yields a list that holds [wall, cpu] seconds once the block has run."""
    out: list[float] = []
    wall, cpu = time.perf_counter(), time.process_time()
    yield out
    out.extend((time.perf_counter() - wall, time.process_time() - cpu))


def _arena(settings: Settings) -> tuple[mj.MjModel, mj.MjData]:
    model = mj.MjModel.from_xml_path(str(settings.task.model or ARENA_XML))
    return model, mj.MjData(model)


def _substeps(settings: Settings, model: mj.MjModel) -> int:
    return int(round(settings.task.control_timestep / model.opt.timestep))


def _control_steps(settings: Settings) -> int:
    return int(round(settings.duration / settings.task.control_timestep))


def _commands(settings: Settings, model: mj.MjModel) -> np.ndarray:
    """(physics steps, nu) seeded random wheel commands, each held for one control step."""
    low, high = model.actuator_ctrlrange.T
    rng = np.random.default_rng(settings.seed)
    held = rng.uniform(low, high, size=(_control_steps(settings), model.nu))
    return np.repeat(held, _substeps(settings, model), axis=0)


def _physics_timing(name: str, settings: Settings, measured: list[float]) -> Timing:
    steps = _control_steps(settings)
    return Timing(name, steps, steps * settings.task.control_timestep, *measured)


def time_rollout(settings: Settings) -> Timing:
    """(a) `mujoco.rollout` over the task's commands: physics and sensors, no Python."""
    model, data = _arena(settings)
    controls = _commands(settings, model)[None]
    spec = mj.mjtState.mjSTATE_FULLPHYSICS
    state = np.zeros((1, mj.mj_stateSize(model, spec)))
    mj.mj_getState(model, data, state[0], spec)
    with clocks() as measured:
        rollout.rollout(model, data, state, controls, nstep=controls.shape[1])
    return _physics_timing("(a) bare physics: mujoco.rollout", settings, measured)


def time_mj_step(settings: Settings) -> Timing:
    """Bare `mj_step` called from Python once per physics step (for reference)."""
    model, data = _arena(settings)
    controls = _commands(settings, model)
    with clocks() as measured:
        for ctrl in controls:
            data.ctrl[:] = ctrl
            mj.mj_step(model, data)
    return _physics_timing("    mj_step, Python loop", settings, measured)


def time_task(settings: Settings) -> Timing:
    """(b) `env.step` of the task: physics, IR and light sensing, contacts, food."""
    env = make_environment(settings.task, settings.seed)
    env.reset()
    low, high = env.physics.model.actuator_ctrlrange[:2].T
    steps = _control_steps(settings)
    actions = np.random.default_rng(settings.seed).uniform(low, high, size=(steps, 2))
    with clocks() as measured:
        for action in actions:
            env.step(action)
    return _physics_timing("(b) task step: env.step", settings, measured)


def _full_loop(settings: Settings, record: bool) -> list[float]:
    config = dataclasses.replace(settings.run_config, record=record)
    env = make_environment(config.task, seed=config.seed)
    with tempfile.TemporaryDirectory() as tmp:
        writer = None
        if record:
            folder = records.create_run_folder(Path(tmp) / "run")
            writer = records.RolloutWriter(folder, chunk_rows=config.chunk_rows)
        with clocks() as measured:
            simulate(env, config, writer)
            if writer is not None:
                writer.close(finished=True)  # the final chunk and the merge are recording too
    return measured


def time_full_loop(settings: Settings) -> Timing:
    """(c) the loop of `emorl run` with its rollout written and merged."""
    return _physics_timing("(c) full loop of emorl run", settings, _full_loop(settings, True))


def time_full_loop_unrecorded(settings: Settings) -> Timing:
    """(d) the same loop with recording off."""
    return _physics_timing("(d) full loop, recording off", settings, _full_loop(settings, False))


MEASUREMENTS: tuple[Callable[[Settings], Timing], ...] = (
    time_rollout,
    time_task,
    time_full_loop,
    time_full_loop_unrecorded,
    time_mj_step,
)
"""Run in this order each round; the first, (a), is the baseline of the ratio columns."""


def warm_up(settings: Settings) -> float:
    """Pay the one-off costs before timing; returns torch's autograd start-up (s).

    The learner's first backward pass starts torch's autograd engine (most of a second,
    once per process); a short full loop then touches every other path once.
    """
    learner = QLearner(8, 3, LearnerConfig(), seed=0)
    with clocks() as measured:
        learner.update(np.zeros(8), 0, 0.0, np.zeros(8))
    _full_loop(dataclasses.replace(settings, duration=min(settings.duration, 5.0)), True)
    return measured[0]


def measure(settings: Settings) -> list[Timing]:
    """Each measurement's best wall and best CPU time over `repeats` interleaved rounds."""
    rounds: dict[str, list[Timing]] = {}
    for _ in range(settings.repeats):
        for function in MEASUREMENTS:
            timing = function(settings)
            rounds.setdefault(timing.name, []).append(timing)
    return [
        dataclasses.replace(runs[0], wall=min(t.wall for t in runs), cpu=min(t.cpu for t in runs))
        for runs in rounds.values()
    ]


def format_rows(header: tuple[str, ...], rows: list[tuple[str, ...]]) -> str:
    widths = [max(len(row[i]) for row in (header, *rows)) for i in range(len(header))]
    lines = [
        " | ".join(
            cell.rjust(w) if i else cell.ljust(w)
            for i, (cell, w) in enumerate(zip(row, widths, strict=True))
        )
        for row in (header, tuple("-" * w for w in widths), *rows)
    ]
    return "\n".join(lines)


def format_table(timings: list[Timing]) -> str:
    base = timings[0]
    header = (
        "measurement",
        "control steps/s",
        "sim s / wall s",
        "vs (a)",
        "CPU: steps/s",
        "vs (a)",
    )
    rows = [
        (
            t.name,
            f"{t.rate:,.0f}",
            f"{t.realtime:,.1f}",
            f"{t.rate / base.rate:.2f}",
            f"{t.cpu_rate:,.0f}",
            f"{t.cpu_rate / base.cpu_rate:.2f}",
        )
        for t in timings
    ]
    return format_rows(header, rows)


def verdicts(timings: list[Timing]) -> list[str]:
    by = {t.name[:3]: t for t in timings}
    a, c, d = by["(a)"], by["(c)"], by["(d)"]
    loop = c.rate / a.rate
    recording = d.rate / c.rate - 1.0
    return [
        f"(b)/(a) = {by['(b)'].rate / a.rate:.2f}, (c)/(a) = {loop:.2f} (target >= "
        f"{TARGET_LOOP}: {'met' if loop >= TARGET_LOOP else 'NOT met'}; by CPU clock "
        f"{c.cpu_rate / a.cpu_rate:.2f})",
        f"recording costs {recording:+.1%} of the loop's time ((d)/(c) - 1; target < "
        f"{TARGET_RECORDING:.0%}: {'met' if recording < TARGET_RECORDING else 'NOT met'}; "
        f"by CPU clock {d.cpu_rate / c.cpu_rate - 1.0:+.1%})",
    ]


# --------------------------------------------------------------------------- breakdown

COMPONENTS = (
    "physics (MuJoCo stepping)",
    "task sensing: light proxy",
    "task sensing: IR, contacts, odometry",
    "task: food, energy, actions",
    "dm_control overhead",
    "mind.sensations",
    "mind.emotions",
    "behaviours",
    "learner (torch)",
    "mind.controller",
    "recorder/writer",
    "loop and tally",
)
PHYSICS, LIGHT, SENSING, FOOD = COMPONENTS[:4]
_PHYSICS_CALLS = ("mj_step", "mj_step1", "mj_step2", "mj_forward")
_SENSING_STEPS = ("_sense", "_integrate_odometry", "_contact_onsets", "get_observation")
_OWNERS = (
    ("/emorl/mind/sensations.py", "mind.sensations"),
    ("/emorl/mind/emotions.py", "mind.emotions"),
    ("/emorl/mind/behaviours.py", "behaviours"),
    ("/emorl/mind/learner.py", "learner (torch)"),
    ("/emorl/mind/controller.py", "mind.controller"),
    ("/emorl/experiments/records.py", "recorder/writer"),
    ("/emorl/experiments/summary.py", "loop and tally"),
    ("/dm_control/", "dm_control overhead"),
    ("/dm_env/", "dm_control overhead"),
    ("/tqdm/", "loop and tally"),
)


def component(function: tuple[str, int, str]) -> str | None:
    """The component a profiled function belongs to; None: charge it to its callers.

    Library code (numpy, torch, pyarrow), C functions other than MuJoCo's stepping and
    the physics' and sensors' helpers are charged to whoever called them: the IR tables
    to the observation, the light tables to eating when `_eat` asks, `pose()` to the
    recorder, `mj_ray` to the light proxy.
    """
    path, _, name = function
    if path == "~":  # a C function, e.g. "<built-in method mujoco._functions.mj_step>"
        called = name.rsplit(".", 1)[-1].rstrip(">")
        return PHYSICS if called in _PHYSICS_CALLS else None
    path = path.replace("\\", "/")
    for fragment, owner in _OWNERS:
        if fragment in path:
            return owner
    if path.endswith("/emorl/world/khepera.py"):
        return PHYSICS if name == "step" else None
    if path.endswith("/emorl/world/sensing.py"):
        return LIGHT if name == "contributions" else None
    if path.endswith("/emorl/world/task.py"):
        return SENSING if name in _SENSING_STEPS else FOOD
    if path.endswith("/emorl/experiments/run.py"):
        recorder = ("row", "values", "write", "__init__")
        return "recorder/writer" if name in recorder else "loop and tally"
    return None


def breakdown(stats: pstats.Stats) -> tuple[dict[str, float], dict[str, float]]:
    """Seconds of own time and numbers of calls per component.

    A function of no component (numpy, torch, builtins) is charged to the components of
    its callers, in proportion to the time each caller spent in it.
    """
    table = stats.stats  # type: ignore[attr-defined]
    shares: dict[tuple, dict[str, float]] = {}

    def owners(function: tuple, seen: frozenset = frozenset()) -> dict[str, float]:
        if function in shares:
            return shares[function]
        own = component(function)
        if own is not None:
            return {own: 1.0}
        callers = table[function][4] if function in table else {}
        total = sum(edge[3] for edge in callers.values())
        mix: collections.Counter[str] = collections.Counter()
        for caller, edge in callers.items():
            if caller in seen or total <= 0.0:
                continue
            for name, share in owners(caller, seen | {function}).items():
                mix[name] += share * edge[3] / total
        result = dict(mix) or {"other": 1.0}
        shares[function] = result
        return result

    seconds: collections.Counter[str] = collections.Counter()
    calls: collections.Counter[str] = collections.Counter()
    for function, (_, n_calls, own_time, _, callers) in table.items():
        own = component(function)
        if own is not None:
            seconds[own] += own_time
            calls[own] += n_calls
            continue
        edges = callers.items() if callers else [(None, (n_calls, n_calls, own_time, own_time))]
        for caller, edge in edges:
            split = owners(caller) if caller is not None else {"other": 1.0}
            for name, share in split.items():
                seconds[name] += edge[2] * share
                calls[name] += edge[1] * share
    return dict(seconds), dict(calls)


def profile_full_loop(settings: Settings, unprofiled: float) -> dict[str, float]:
    """Share of (c)'s time per component, from one cProfile'd run of it.

    The profiler adds a roughly fixed cost to every call it records, which would inflate
    components made of many small Python and numpy calls against those that spend their
    time in C (MuJoCo). That cost per call is estimated from the profiled run's excess
    over `unprofiled` (the same run's wall time without the profiler) and taken off each
    component in proportion to its calls before the shares are made.
    """
    profiler = cProfile.Profile()
    with clocks() as measured:
        profiler.enable()
        _full_loop(settings, record=True)
        profiler.disable()
    seconds, calls = breakdown(pstats.Stats(profiler))
    per_call = max(0.0, measured[0] - unprofiled) / max(1.0, sum(calls.values()))
    corrected = {}
    for name, value in seconds.items():
        corrected[name] = max(0.0, value - calls.get(name, 0.0) * per_call)
    total = sum(corrected.values()) or 1.0
    return {name: value / total for name, value in corrected.items()}


def format_breakdown(shares: dict[str, float], per_step: float) -> str:
    names = [name for name in (*COMPONENTS, "other") if shares.get(name, 0.0) > 0.0]
    rows = [
        (name, f"{shares[name] * per_step * 1e6:,.1f}", f"{shares[name]:.1%}") for name in names
    ]
    rows.append(("total ((c), unprofiled)", f"{per_step * 1e6:,.1f}", "100%"))
    return format_rows(("component", "us / control step", "share"), rows)


# --------------------------------------------------------------------------- processes


def _emorl(*args: str) -> list[str]:
    return [sys.executable, "-m", "emorl.cli", *args]


def peak_memory_mb(duration: float | None) -> tuple[float, float]:
    """Max RSS (MB) and wall time (s) of one `emorl run --no-progress`, in a subprocess.

    RUSAGE_CHILDREN gives the largest RSS of any child waited for, so this runs before
    any other child process of the benchmark.
    """
    with tempfile.TemporaryDirectory() as tmp:
        args = ["run", "--no-progress", "--out", str(Path(tmp) / "run")]
        if duration is not None:
            args += ["--duration", f"{duration:g}"]
        start = time.perf_counter()
        subprocess.run(_emorl(*args), check=True, stdout=subprocess.DEVNULL)
        wall = time.perf_counter() - start
    kilobytes = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss  # KB on Linux
    return kilobytes / 1024.0, wall


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def sweep_wall(workers: int, duration: float) -> Timing:
    """`emorl sweep` over two trials of `duration` simulated seconds: its wall time, and
    the CPU time of all its processes (workers included)."""
    with tempfile.TemporaryDirectory() as tmp:
        args = (
            "sweep",
            "--grid", "mind.controller.selection=learned",
            "--seeds", "2",
            "--set", "quick=true", f"quick_duration={duration:g}",
            "--backend", "process",
            "--workers", str(workers),
            "--no-report",
            "--no-progress",
            "--out", str(Path(tmp) / "sweep"),
        )  # fmt: skip
        cpu, start = _children_cpu(), time.perf_counter()
        subprocess.run(_emorl(*args), check=True, stdout=subprocess.DEVNULL)
        wall = time.perf_counter() - start
    steps = 2 * int(round(duration / TaskConfig().control_timestep))
    return Timing(f"sweep, {workers} worker(s)", steps, 2 * duration, wall, _children_cpu() - cpu)


def sweep_speedup(duration: float, repeats: int) -> tuple[Timing, Timing]:
    """Best wall time of a 2-trial sweep with 1 worker and with 2, rounds interleaved."""
    best: dict[int, Timing] = {}
    for _ in range(repeats):
        for workers in (1, 2):
            timing = sweep_wall(workers, duration)
            if workers not in best or timing.wall < best[workers].wall:
                best[workers] = timing
    return best[1], best[2]


# --------------------------------------------------------------------------- scaling


def arena_with_lamps(n: int, folder: Path) -> Path:
    """The bundled arena with `n` lamps (first the bundled ones, then extra ones in free
    spots), written into `folder` beside a copy of the robot file it includes."""
    extra = ((-0.3, -0.3), (0.3, 0.0), (-0.05, 0.35), (-0.15, -0.15), (0.35, -0.1))
    text = ARENA_XML.read_text()
    bodies = re.findall(r'\s*<body name="lamp\d+".*?</body>', text, flags=re.S)
    if not 1 <= n <= len(bodies) + len(extra):
        raise ValueError(f"--lamps {n}: this benchmark places 1..{len(bodies) + len(extra)}")
    for body in bodies:
        text = text.replace(body, "")
    kept = bodies[:n]
    for i, (x, y) in enumerate(extra[: max(0, n - len(bodies))], start=len(bodies)):
        kept.append(
            f'\n    <body name="lamp{i}" pos="{x} {y} 0" childclass="lamp">'
            f'\n      <geom name="lamp{i}"/>\n      <light name="lamp{i}"/>\n    </body>'
        )
    text = text.replace("</worldbody>", "".join(kept) + "\n  </worldbody>")
    path = folder / f"arena-{n}-lamps.xml"
    path.write_text(text)
    (folder / "khepera.xml").write_text((ARENA_XML.parent / "khepera.xml").read_text())
    return path


def _best(function: Callable[[Settings], Timing], settings: Settings) -> Timing:
    return max((function(settings) for _ in range(settings.repeats)), key=lambda t: t.cpu_rate)


def scaling(settings: Settings) -> str:
    lines = ["run length (full loop (c), one run each):"]
    rows = []
    for duration in (settings.duration, 5 * settings.duration, 20 * settings.duration):
        timing = time_full_loop(dataclasses.replace(settings, duration=duration))
        rows.append((f"{duration:g} s", f"{timing.rate:,.0f}", f"{timing.cpu_rate:,.0f}"))
    lines.append(format_rows(("simulated", "control steps/s", "CPU: steps/s"), rows))
    lines.append("\nnumber of lamps (best of the repeats):")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in (1, 3, 6, 8):
            task = dataclasses.replace(settings.task, model=str(arena_with_lamps(n, Path(tmp))))
            lamp_settings = dataclasses.replace(
                settings, config=dataclasses.replace(settings.config, task=task)
            )
            step = _best(time_task, lamp_settings)
            loop = _best(time_full_loop, lamp_settings)
            rows.append((str(n), f"{step.cpu_rate:,.0f}", f"{loop.cpu_rate:,.0f}"))
    lines.append(format_rows(("lamps", "(b) CPU: steps/s", "(c) CPU: steps/s"), rows))
    return "\n".join(lines)


# --------------------------------------------------------------------------- main


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    defaults = Settings()
    parser.add_argument(
        "--duration",
        type=float,
        default=defaults.duration,
        help="simulated seconds per measurement",
    )
    parser.add_argument(
        "--repeats",
        type=int,
        default=defaults.repeats,
        help="rounds; each figure is the best round",
    )
    parser.add_argument("--seed", type=int, default=defaults.seed)
    parser.add_argument("--no-breakdown", action="store_true", help="skip the profile")
    parser.add_argument("--no-memory", action="store_true", help="skip the peak-memory run")
    parser.add_argument(
        "--memory-duration",
        type=float,
        default=None,
        help="simulated seconds of the memory run (default: emorl run's)",
    )
    parser.add_argument("--no-sweep", action="store_true", help="skip the sweep speed-up")
    parser.add_argument(
        "--sweep-duration",
        type=float,
        default=1200.0,
        help="simulated seconds of each of the sweep's two trials",
    )
    parser.add_argument("--sweep-repeats", type=int, default=2)
    parser.add_argument(
        "--scaling", action="store_true", help="also time run lengths and lamp counts"
    )
    args = parser.parse_args(argv)
    settings = Settings(args.duration, args.repeats, args.seed)

    model, _ = _arena(settings)
    print(
        f"arena: timestep {model.opt.timestep * 1000:g} ms, control step "
        f"{settings.task.control_timestep * 1000:g} ms ({_substeps(settings, model)} substeps), "
        f"{model.nsensor} sensors; mujoco {mj.__version__}; {settings.duration:g} s simulated "
        f"per measurement, best of {settings.repeats}"
    )
    startup = warm_up(settings)
    print(f"one-off: the learner's first update starts torch autograd in {startup:.2f} s\n")
    timings = measure(settings)
    print(format_table(timings))
    print("\n".join(verdicts(timings)))

    if not args.no_breakdown:
        full = next(t for t in timings if t.name.startswith("(c)"))
        print("\ncost per component of (c) (cProfile, its per-call cost taken off, scaled to (c)):")
        shares = profile_full_loop(settings, unprofiled=full.wall)
        print(format_breakdown(shares, full.wall / full.control_steps))

    if not args.no_memory:  # first child process of this benchmark: see peak_memory_mb
        mb, wall = peak_memory_mb(args.memory_duration)
        length = f"{args.memory_duration:g} s" if args.memory_duration else "default length"
        print(
            f"\npeak memory of one emorl run ({length}): {mb:,.0f} MB max RSS, {wall:,.0f} s wall "
            f"(target < {TARGET_MEMORY_MB:g} MB: {'met' if mb < TARGET_MEMORY_MB else 'NOT met'})"
        )

    if not args.no_sweep:
        one, two = sweep_speedup(args.sweep_duration, args.sweep_repeats)
        speedup = one.wall / two.wall
        print(
            f"\nsweep of 2 trials x {args.sweep_duration:g} s (process backend): 1 worker "
            f"{one.wall:.1f} s, 2 workers {two.wall:.1f} s, speed-up {speedup:.2f}x (target >= "
            f"{TARGET_SWEEP}: {'met' if speedup >= TARGET_SWEEP else 'NOT met'})\n"
            f"  CPU seconds per wall second (cores the sweep got): 1 worker "
            f"{one.cpu / one.wall:.2f}, 2 workers {two.cpu / two.wall:.2f}; CPU per trial "
            f"{one.cpu / 2:.1f} s and {two.cpu / 2:.1f} s (other work on the machine shows "
            "as 2 workers getting fewer than 2 cores)"
        )

    if args.scaling:
        print("\n" + scaling(settings))


if __name__ == "__main__":
    main()
