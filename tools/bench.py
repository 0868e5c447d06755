"""Throughput and memory of the batched engine, against the physics it needs.

    python tools/bench.py [--batches 1 8 32 128] [--short 20] [--long 60] [--repeats 3]
                          [--threads 1] [--no-memory] [--no-sweep] [--rollout]
                          [--paper [--paper-code PATH]]
    python tools/bench.py --physics warp [--worlds 1024 4096 16384 65536] [--device cuda:0]

Every time is by CPU clock (`time.process_time`: all threads of this process, not the time it
waits for a core) per robot-step, in steady state: the difference between a long and a short
run of the same batch, so that what a run pays once (models, shadows, spawning, folders)
cancels. Each figure is the best of `--repeats` rounds, taken in turn.

  limit    plain MuJoCo on the bundled arena, the sensors evaluated once per control step:
           a second copy of the loop's robots, from the same poses, stepped under the same
           wheel commands right after each loop step. Its states are the loop's, bit for
           bit, so it is exactly the physics the loop needs, timed in the same instants:
           the cost of the same work varies by up to 2x over seconds on a shared machine,
           and pairing each step with its limit keeps that out of the ratio.
  loop     the full loop of `emorl run` (task rules, sensing, sensations, emotions,
           behaviours, learner, tally) at each batch size B, with recording (rollouts
           written, closed and merged inside the timing) and without.
  random   for reference, random wheel commands held for a control step (the limit of the
           earlier benchmark, on trajectories with fewer contacts than the loop's).
  rollout  with --rollout: `mujoco.rollout` with a persistent thread pool stepping the same
           batch (the other way to step B robots in C): two calls per control step, quiet
           for n - 1 substeps and with sensors for the last.

Then, unless switched off: peak memory of one default `emorl run` and of a batch of 128, the
memory each robot adds, and the throughput of a sweep on one core and on two (simulated
robot-hours per wall-hour). With --paper: the paper preset at its trial length, trials per
hour of wall time (run it on the code before a change with --paper-code to compare).

With --physics warp: the MuJoCo Warp backend instead, at --worlds robots in one warp data
(default 1k, 4k, 16k and 64k): robot control-steps and physics steps per second of its
physics alone (its rows left on the device), with MuJoCo Warp's deterministic mode on and
off, and of the full loop with the rules and the mind in torch on warp's device and in numpy
on the host (the rows copied there every step); on a GPU the device's memory (the high
marks of warp's pool and of torch's allocations: the rules and the minds), on a CPU this
process's peak. Times are wall-clock here (the device does the work; each timed run ends by
waiting for the device), steady state as above.

docs/performance.md explains the method and records the figures.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import importlib.metadata
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import mujoco as mj
import numpy as np

from emorl.experiments import records
from emorl.experiments.config import RunConfig
from emorl.experiments.run import Batch
from emorl.world.khepera import load_arena
from emorl.world.robots import PHYSICS, Robots
from emorl.world.task import Foraging, world_random

TARGET_LOOP = 0.8
"""Loop at B >= 32 without recording: at least this fraction of the limit per robot-step."""
TARGET_RECORDED = 0.65
"""The same with recording."""
TARGET_MEMORY_RUN_MB = 500.0
TARGET_MEMORY_BATCH_MB = 2000.0
TARGET_SWEEP = 1.8
"""Sweep throughput on 2 cores over 1."""
MEMORY_BATCH = 128
SWEEP_TRIALS = (2, 32)
"""Conditions x seeds of the sweep throughput measurement, in batches of SWEEP_BATCH: two
batches whether one worker or two run them, so both do the same work."""
SWEEP_BATCH = 32
SWEEP_SECONDS = 300.0


def configs(n: int, seconds: float, record: bool) -> list[RunConfig]:
    base = RunConfig(quick=True, quick_duration=seconds, record=record, figures=False,
                     progress=False)  # fmt: skip
    return [RunConfig(**{**base.__dict__, "seed": seed}) for seed in range(n)]


def paired(n: int, seconds: float, record: bool, threads: int) -> tuple[float, float]:
    """CPU seconds of the full loop of a batch (its steps and its end: summaries, rollouts
    merged), and of its limit: the same physics stepped on a copy of its robots."""
    arena = load_arena()
    with tempfile.TemporaryDirectory() as tmp:
        folders = [Path(tmp) / str(b) for b in range(n)]
        for folder in folders:
            records.create_run_folder(folder)
        runs = configs(n, seconds, record)
        batch = Batch(arena, runs, folders, runs[0].task.substeps(arena.model.opt.timestep),
                      threads)  # fmt: skip
        physics = spawned(n, threads)
        loop_cpu = limit_cpu = 0.0
        with np.errstate(all="ignore"):
            for step in range(batch.steps):
                started = time.process_time()
                batch.step(step)
                between = time.process_time()
                physics.step(batch.command)
                limit_cpu += time.process_time() - between
                loop_cpu += between - started
        started = time.process_time()
        batch.finish(0.0)
        loop_cpu += time.process_time() - started
        assert np.array_equal(physics.rows, batch.robots.rows), "the limit left the loop's path"
        batch.robots.close()
        physics.close()
    return loop_cpu, limit_cpu


def spawned(n: int, threads: int) -> Robots:
    """Fresh robots at the poses the loop's batch starts from (the same seeds' spawns)."""
    arena = load_arena()
    runs = configs(n, 1.0, False)
    robots = Robots(arena, n, runs[0].task.substeps(arena.model.opt.timestep), threads)
    Foraging(arena, [c.task for c in runs], world_random(range(n))).reset(robots)
    return robots


def random_driving(n: int, steps: int, threads: int) -> float:
    robots = spawned(n, threads)
    low, high = robots.arena.control_range
    commands = np.random.default_rng(0).uniform(low, high, (steps, n, 2))
    started = time.process_time()
    for command in commands:
        robots.step(command)
    elapsed = time.process_time() - started
    robots.close()
    return elapsed


def with_rollout(n: int, steps: int, threads: int) -> float:
    """CPU seconds of `mujoco.rollout` stepping n robots (state in, state and sensors out)."""
    from mujoco import rollout

    arena = load_arena()
    model, quiet = arena.model, copy.copy(arena.model)
    quiet.opt.disableflags |= mj.mjtDisableBit.mjDSBL_SENSOR
    substeps = RunConfig().task.substeps(model.opt.timestep)
    robots = spawned(n, 1)
    spec = mj.mjtState.mjSTATE_FULLPHYSICS
    state = np.zeros((n, mj.mj_stateSize(model, spec)))
    for b, data in enumerate(robots.datas):
        mj.mj_getState(model, data, state[b], spec)
    low, high = arena.control_range
    commands = np.random.default_rng(0).uniform(low, high, (steps, n, 1, 2))
    datas = [mj.MjData(model) for _ in range(max(1, threads))]
    pool = rollout.Rollout(nthread=threads)
    started = time.process_time()
    for command in commands:
        state, _ = pool.rollout([quiet] * n, datas, state, command, nstep=substeps - 1)
        state, _ = pool.rollout([model] * n, datas, state[:, -1], command, nstep=1)
        state = state[:, -1]
    elapsed = time.process_time() - started
    pool.close()
    return elapsed


def steady(measure, short: float, long: float, robot_steps) -> float:
    """us per robot-step from the difference of a long and a short run."""
    return (measure(long) - measure(short)) / (robot_steps(long) - robot_steps(short)) * 1e6


def peak_memory_mb(code: str) -> float:
    """Max RSS (MB) of a fresh Python process running `code`."""
    probe = code + "\nimport resource; print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)"
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    return int(done.stdout.strip().splitlines()[-1]) / 1024.0


def batch_memory(n: int, seconds: float) -> float:
    code = (
        "import tempfile; from pathlib import Path\n"
        "from emorl.experiments.run import run_batch\n"
        f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r})\n"
        "from bench import configs\n"
        "with tempfile.TemporaryDirectory() as tmp:\n"
        f"    run_batch(configs({n}, {seconds}, True), [Path(tmp) / str(b) for b in range({n})])\n"
    )
    return peak_memory_mb(code)


def sweep_throughput(workers: int, threads: int) -> float:
    """Simulated robot-hours per wall-hour of a sweep on `workers` worker processes."""
    conditions, seeds = SWEEP_TRIALS
    with tempfile.TemporaryDirectory() as tmp:
        command = [
            sys.executable, "-m", "emorl.cli", "sweep", "--out", f"{tmp}/sweep",
            "--grid", "mind.controller.selection=learned,random", "--seeds", str(seeds),
            "--set", f"duration={SWEEP_SECONDS}", "--workers", str(workers),
            "--threads", str(threads), "--batch-size", str(SWEEP_BATCH), "--no-report",
            "--no-progress",
        ]  # fmt: skip
        started = time.perf_counter()
        subprocess.run(command, check=True, capture_output=True)
        wall = time.perf_counter() - started
    return conditions * seeds * SWEEP_SECONDS / wall


def paper_trials_per_hour(code: str | None) -> tuple[float, int]:
    """Trials per wall-hour of `emorl sweep --preset paper`, with this code or another
    checkout's (its `emorl` package put first on the path)."""
    env = dict(os.environ)
    if code:
        env["PYTHONPATH"] = os.pathsep.join([code, env.get("PYTHONPATH", "")])
    with tempfile.TemporaryDirectory() as tmp:
        command = [sys.executable, "-m", "emorl.cli", "sweep", "--preset", "paper",
                   "--out", f"{tmp}/paper", "--no-progress"]  # fmt: skip
        started = time.perf_counter()
        subprocess.run(command, check=True, capture_output=True, env=env)
        wall = time.perf_counter() - started
        trials = len(json.loads(Path(f"{tmp}/paper/sweep.json").read_text())["trials"])
    return trials / wall * 3600.0, trials


KHEPERAX = 0.89e6
"""Robot control-steps per second of Kheperax (kinematic, no contacts) on one GPU: the target."""


def warp_steps(n: int, steps: int, deterministic: bool, device: str) -> float:
    """Wall seconds of `steps` control steps of n warp robots under random held commands."""
    from emorl.world.warp_robots import WarpRobots

    arena = load_arena()
    substeps = RunConfig().task.substeps(arena.model.opt.timestep)
    import torch

    robots = WarpRobots(arena, n, substeps, device=device, deterministic=deterministic,
                        on_device=True)  # fmt: skip
    import array_api_compat.torch as xp

    rules = Foraging(arena, [RunConfig().task] * n, world_random(range(n)))
    rules.to(xp, robots.torch_device).reset(robots)  # the start poses
    low, high = arena.control_range
    rng = np.random.default_rng(0)
    commands = torch.as_tensor(rng.uniform(low, high, (steps, n, 2)), device=robots.torch_device)
    robots.step(commands[0])  # the placements reach the device
    _finish(robots.torch_device)
    started = time.perf_counter()
    for command in commands:
        robots.step(command)
    _finish(robots.torch_device)
    return time.perf_counter() - started


def _finish(device) -> None:
    """Wait until the device has done what it was given."""
    import torch

    if torch.device(device).type == "cuda":
        torch.cuda.synchronize(device)


def warp_loop(n: int, seconds: float, arrays: str, device: str) -> float:
    """Wall seconds of the full loop of `emorl run` over n warp robots on warp `device` for
    `seconds`, the rules and the mind on `arrays` (torch on that device, or numpy on the
    host)."""
    from emorl.world.warp_robots import import_warp

    wp, _ = import_warp()
    with wp.ScopedDevice(device):  # the batch takes warp's default device
        return _warp_loop(n, seconds, arrays)


def _warp_loop(n: int, seconds: float, arrays: str) -> float:
    arena = load_arena()
    with tempfile.TemporaryDirectory() as tmp:
        folders = [Path(tmp) / str(b) for b in range(n)]
        for folder in folders:
            records.create_run_folder(folder)
        runs = [
            dataclasses.replace(c, physics="warp", arrays=arrays)
            for c in configs(n, seconds, False)
        ]
        substeps = runs[0].task.substeps(arena.model.opt.timestep)
        batch = Batch(arena, runs, folders, substeps, 1)
        started = time.perf_counter()
        with np.errstate(all="ignore"):
            for step in range(batch.steps):
                batch.step(step)
        _finish(getattr(batch.robots, "torch_device", "cpu"))
        return time.perf_counter() - started


def warp_main(args: argparse.Namespace) -> None:
    import resource

    from emorl.world.warp_robots import import_warp, warp_device

    wp, _ = import_warp()
    device = warp_device(args.device)
    dt = RunConfig().task.control_timestep
    substeps = RunConfig().task.substeps(load_arena().model.opt.timestep)
    short, long = round(args.short / dt), round(args.long / dt)
    print(f"MuJoCo Warp {importlib.metadata.version('mujoco-warp')} on {device}"
          f" ({wp.get_device(device).name}); wall-clock, steady state ({args.long:g} s -"
          f" {args.short:g} s runs), best of {args.repeats}")  # fmt: skip
    print(f"{'worlds':>7} | {'robot control-steps/s':>21} | {'physics steps/s':>15} |"
          f" {'non-deterministic':>17} | {'loop, torch':>11} | {'loop, numpy':>11} |"
          f" {'memory MB':>9}")  # fmt: skip
    warp_steps(min(args.worlds), 2, True, device)  # kernels compiled or loaded once
    for n in args.worlds:
        per_second = {}
        for deterministic in (True, False):
            best = min(
                warp_steps(n, long, deterministic, device)
                - warp_steps(n, short, deterministic, device)
                for _ in range(args.repeats)
            )
            per_second[deterministic] = n * (long - short) / best
        loop_rate = {}
        for arrays in ("torch", "numpy"):
            loop = min(
                warp_loop(n, args.long, arrays, device) - warp_loop(n, args.short, arrays, device)
                for _ in range(args.repeats)
            )
            loop_rate[arrays] = n * (long - short) / loop
        memory = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
        if wp.get_device(device).is_cuda:  # warp's pool and torch's (the minds), high marks
            import torch

            torch_mb = torch.cuda.max_memory_allocated(wp.device_to_torch(device)) / 2**20
            memory = wp.get_mempool_used_mem_high(device) / 2**20 + torch_mb
        print(f"{n:>7} | {per_second[True]:>21,.0f} | {per_second[True] * substeps:>15,.0f} |"
              f" {per_second[False]:>17,.0f} | {loop_rate['torch']:>11,.0f} |"
              f" {loop_rate['numpy']:>11,.0f} | {memory:>9,.0f}")  # fmt: skip
    print(f"target: more robot control-steps/s of the full loop than Kheperax's {KHEPERAX:,.0f}"
          " on one H100-class GPU")  # fmt: skip


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batches", type=int, nargs="*", default=[1, 8, 32, 128])
    parser.add_argument("--short", type=float, default=20.0, help="simulated s, short run")
    parser.add_argument("--long", type=float, default=60.0, help="simulated s, long run")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=1, help="physics threads per batch")
    parser.add_argument("--no-memory", action="store_true")
    parser.add_argument("--no-sweep", action="store_true")
    parser.add_argument("--rollout", action="store_true", help="also time mujoco.rollout")
    parser.add_argument("--paper", action="store_true", help="time the paper preset")
    parser.add_argument("--paper-code", default="", help="checkout whose code --paper times")
    parser.add_argument("--memory-duration", type=float, default=RunConfig().duration)
    parser.add_argument("--batch-memory-duration", type=float, default=600.0)
    parser.add_argument("--physics", choices=PHYSICS, default="mujoco")
    parser.add_argument("--worlds", type=int, nargs="*", default=[1024, 4096, 16384, 65536],
                        help="warp: robots in one warp data")  # fmt: skip
    parser.add_argument("--device", default="", help="warp device; empty: warp's preferred")
    args = parser.parse_args(argv)
    if args.physics == "warp":
        warp_main(args)
        return
    dt = RunConfig().task.control_timestep
    print(f"CPU-clock us per robot-step, steady state ({args.long:g} s - {args.short:g} s runs),"
          f" best of {args.repeats}; {args.threads} physics thread(s)")  # fmt: skip
    print(f"{'B':>4} | {'limit':>7} | {'random':>7} | {'loop':>7} | {'ratio':>5} | "
          f"{'loop+rec':>8} | {'ratio':>5}")  # fmt: skip
    ratios = {}
    for n in args.batches:
        paired(n, 2.0, True, args.threads)  # what a process pays once (imports, first tables)
        rounds = []
        robot_steps = n * round((args.long - args.short) / dt)
        for _ in range(args.repeats):
            runs = {}
            for seconds in (args.short, args.long):
                loop_cpu, limit_cpu = paired(n, seconds, False, args.threads)
                recorded_cpu, recorded_limit = paired(n, seconds, True, args.threads)
                random_cpu = random_driving(n, round(seconds / dt), args.threads)
                runs[seconds] = np.array(
                    [limit_cpu, random_cpu, loop_cpu, recorded_limit, recorded_cpu]
                )
            rounds.append((runs[args.long] - runs[args.short]) / robot_steps * 1e6)
        # The fastest round of each, and the ratio within each round (paired, same instants).
        limit, random, plain, _, recorded = np.min(rounds, axis=0)
        ratio = max(r[0] / r[2] for r in rounds)
        ratio_recorded = max(r[3] / r[4] for r in rounds)
        ratios[n] = (ratio, ratio_recorded)
        print(f"{n:>4} | {limit:7.1f} | {random:7.1f} | {plain:7.1f} | {ratio:5.2f} | "
              f"{recorded:8.1f} | {ratio_recorded:5.2f}")  # fmt: skip
    large = [n for n in ratios if n >= 32]
    if large:
        plain = min(ratios[n][0] for n in large)
        recorded = min(ratios[n][1] for n in large)
        print(f"B >= 32: loop {plain:.2f} of the limit (target >= {TARGET_LOOP}), recorded "
              f"{recorded:.2f} (target >= {TARGET_RECORDED})")  # fmt: skip
    if args.rollout:
        for n in (32, 128):
            steps = round(args.long / dt)
            cpu = with_rollout(n, steps, max(1, args.threads)) - with_rollout(
                n, round(args.short / dt), max(1, args.threads)
            )
            per = cpu / (n * (steps - round(args.short / dt))) * 1e6
            print(f"mujoco.rollout, B={n}: {per:.1f} us per robot-step")
    if not args.no_memory:
        run_mb = peak_memory_mb(
            "import tempfile, sys; from emorl.cli import main\n"
            "with tempfile.TemporaryDirectory() as tmp:\n"
            f"    main(['run', '--duration', '{args.memory_duration}', '--no-progress',"
            " '--out', tmp + '/run'])\n"
        )
        one = batch_memory(1, args.batch_memory_duration)
        many = batch_memory(MEMORY_BATCH, args.batch_memory_duration)
        print(
            f"memory: one default emorl run ({args.memory_duration:g} s, figures) "
            f"{run_mb:.0f} MB (target < {TARGET_MEMORY_RUN_MB:g}); batch of {MEMORY_BATCH} "
            f"({args.batch_memory_duration:g} s) {many:.0f} MB (target < "
            f"{TARGET_MEMORY_BATCH_MB:g}); {(many - one) / (MEMORY_BATCH - 1):.1f} MB a robot"
        )
    if not args.no_sweep:
        one = sweep_throughput(1, 1)
        two = sweep_throughput(2, 1)
        threaded = sweep_throughput(1, 2)
        print(f"sweep ({SWEEP_TRIALS[0]} x {SWEEP_TRIALS[1]} trials of {SWEEP_SECONDS:g} s): "
              f"{one:.0f} robot-h per wall-h on 1 core, {two:.0f} on 2 workers "
              f"({two / one:.2f}x, target >= {TARGET_SWEEP}), {threaded:.0f} on 1 worker "
              f"x 2 threads ({threaded / one:.2f}x)")  # fmt: skip
    if args.paper:
        rate, trials = paper_trials_per_hour(args.paper_code or None)
        print(f"paper preset: {trials} trials at {rate:.0f} trials per wall-hour")


if __name__ == "__main__":
    main()
