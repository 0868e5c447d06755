"""The B = 1 row of tools/bench.py for emorl as it was before the batched engine.

    git worktree add /tmp/before cb1b001
    PYTHONPATH=/tmp/before python tools/bench_before.py [--short 20] [--long 60] [--repeats 3]

That checkout's `emorl run` loop (its Mind, Recorder, RolloutWriter, Tally and dm_control
environment) timed by the method of tools/bench.py: by CPU clock, every control step paired
with the same physics stepped right after it on a copy of the robot (that code's own
sequence: the sensor stage off until the last half-steps), the steady state taken from the
difference of a long and a short run, best of `--repeats`. It prints the limit, the loop
without and with recording, and their ratios, as tools/bench.py does for B = 1.
"""

from __future__ import annotations

import argparse
import copy
import tempfile
import time
from pathlib import Path

import mujoco as mj
import numpy as np

from emorl.experiments import records, run
from emorl.experiments.config import RunConfig
from emorl.mind.controller import Mind
from emorl.world.task import make_environment

_SENSORS_OFF = int(mj.mjtDisableBit.mjDSBL_SENSOR)


def paired(seconds: float, record: bool) -> tuple[float, float]:
    """CPU seconds of that code's loop for one run, and of the same physics on a copy."""
    config = RunConfig(quick=True, quick_duration=seconds, record=record, figures=False)
    env = make_environment(config.task, seed=config.seed)
    timestep = env.reset()
    task, physics = env.task, env.physics
    mind = Mind(config.mind, run.body_ranges(task), task.sensor_angles, task.dt, config.seed)
    model = physics.model.ptr
    quiet = copy.copy(model)
    quiet.opt.disableflags |= _SENSORS_OFF
    replica = mj.MjData(model)
    mj.mj_copyData(replica, model, physics.data.ptr)
    n = round(task.dt / model.opt.timestep)
    with tempfile.TemporaryDirectory() as tmp:
        folder = records.create_run_folder(Path(tmp) / "run")
        writer = records.RolloutWriter(folder, chunk_rows=config.chunk_rows) if record else None
        recorder = run.Recorder(mind, task)
        tally = run.Tally(mind.choices, task.dt, config.curve_window)
        obs = timestep.observation
        loop_cpu = limit_cpu = 0.0
        for step in range(round(seconds / task.dt)):
            started = time.process_time()
            command, m = mind.act(obs)
            if writer is not None:
                recorder.write(writer, step, step * task.dt, env, obs, command, m)
            tally.add(obs, m, task.counters)
            obs = env.step(command).observation
            between = time.process_time()
            replica.ctrl[:] = physics.data.ptr.ctrl
            mj.mj_step2(quiet, replica)
            mj.mj_step(quiet, replica, n - 2)
            mj.mj_step1(quiet, replica)
            mj.mj_step2(model, replica)
            mj.mj_step1(model, replica)
            limit_cpu += time.process_time() - between
            loop_cpu += between - started
        started = time.process_time()
        if writer is not None:
            writer.close(finished=True)
        loop_cpu += time.process_time() - started
        same = np.array_equal(replica.qpos, physics.data.ptr.qpos)
        assert same, "the copy left the loop's path (a respawn?): shorten the runs"
    return loop_cpu, limit_cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--short", type=float, default=20.0)
    parser.add_argument("--long", type=float, default=60.0)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    steps = round((args.long - args.short) / RunConfig().task.control_timestep)
    paired(2.0, True)  # one-off costs first (torch's autograd engine starts at the first update)
    rounds = []
    for _ in range(args.repeats):
        runs = {}
        for seconds in (args.short, args.long):
            loop_cpu, limit_cpu = paired(seconds, False)
            recorded_cpu, recorded_limit = paired(seconds, True)
            runs[seconds] = np.array([limit_cpu, loop_cpu, recorded_limit, recorded_cpu])
        rounds.append((runs[args.long] - runs[args.short]) / steps * 1e6)
    limit, plain, _, recorded = np.min(rounds, axis=0)
    ratio = max(r[0] / r[1] for r in rounds)
    ratio_recorded = max(r[2] / r[3] for r in rounds)
    print(f"before, B = 1: limit {limit:.1f} us, loop {plain:.1f} us ({ratio:.2f} of the limit),"
          f" recorded {recorded:.1f} us ({ratio_recorded:.2f})")  # fmt: skip


if __name__ == "__main__":
    main()
