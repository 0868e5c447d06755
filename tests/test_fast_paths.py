"""The step's fast paths give what the slower calls they replace give, bit for bit.

Each shortcut of the per-step code (docs/performance.md) is checked here against the
call it stands for, on many inputs: the same numbers, the same random state after it,
the same rollout bytes, the same errors.
"""

from __future__ import annotations

import mujoco as mj
import numpy as np
import pyarrow.parquet as pq
import pytest

from emorl.experiments.config import RunConfig
from emorl.experiments.records import (
    ROLLOUT_FILE,
    RolloutSchemaError,
    RolloutWriter,
    create_run_folder,
)
from emorl.experiments.run import Recorder, body_ranges
from emorl.mind.controller import Mind
from emorl.world.sensing import randint
from emorl.world.task import TaskConfig, make_environment

SEEDS = 200
SIZE = 8
HIGHS = (1, 2, 3, 7, 8, 9, 51, 64, 65, 1000, 2**31, 2**32 - 1)
"""Ranges 0 .. high - 1 of every kind: one value, powers of two and their neighbours."""
POSES = 600


@pytest.mark.parametrize("high", HIGHS)
def test_randint_draws_what_randomstate_randint_draws(high):
    for seed in range(SEEDS):
        fast, slow = np.random.RandomState(seed), np.random.RandomState(seed)
        for _ in range(3):
            assert randint(fast, high, SIZE) == slow.randint(0, high, SIZE).tolist()
        # The same state after it: every later draw agrees.
        assert fast.random_sample() == slow.random_sample()


def test_randint_without_mt19937_falls_back_to_randint():
    fast = np.random.RandomState(np.random.PCG64(3))
    slow = np.random.RandomState(np.random.PCG64(3))
    assert randint(fast, 51, SIZE) == slow.randint(0, 51, SIZE).tolist()
    assert randint(fast, 2**33, SIZE) == slow.randint(0, 2**33, SIZE).tolist()


def _row(step: int) -> dict:
    rng = np.random.default_rng(step)
    return {
        "step": step,
        "time": step * 0.02,
        "ir": rng.uniform(size=8),
        "energy": float(rng.uniform()),
        "hunger": np.float32(rng.uniform()),
        "dominant": ("fear", "anger")[step % 2],
        "decision": step % 5 == 0,
        "lamps": np.array([step % 2 == 0, True, False]),
        "q": rng.normal(size=3).astype(np.float32),
    }


def _values(writer: RolloutWriter, row: dict) -> tuple[list, list, list]:
    order = writer.order
    return (
        [row[k] for k in order.scalars],
        [row[k] for k in order.arrays],
        [row[k] for k in order.strings],
    )


def test_append_values_writes_the_bytes_append_writes(tmp_path):
    n, chunk = 23, 10
    by_dict = RolloutWriter(create_run_folder(tmp_path / "dict"), chunk_rows=chunk)
    by_values = RolloutWriter(create_run_folder(tmp_path / "values"), chunk_rows=chunk)
    assert by_values.order is None
    for step in range(n):
        by_dict.append(_row(step))
        if step == 0:
            by_values.append(_row(step))
        else:
            by_values.append_values(*_values(by_values, _row(step)))
    assert by_values.order.strings == ("dominant",)
    assert by_values.order.arrays == ("ir", "lamps", "q")
    by_dict.close()
    by_values.close()
    a, b = tmp_path / "dict" / ROLLOUT_FILE, tmp_path / "values" / ROLLOUT_FILE
    assert a.read_bytes() == b.read_bytes()
    assert pq.read_table(b).num_rows == n


def test_append_values_rejects_what_append_rejects(tmp_path):
    writer = RolloutWriter(create_run_folder(tmp_path / "run"), chunk_rows=10)
    with pytest.raises(RolloutSchemaError, match="append the first row"):
        writer.append_values([], [], [])
    writer.append(_row(0))
    scalars, arrays, strings = _values(writer, _row(1))
    with pytest.raises(RolloutSchemaError, match="scalars"):
        writer.append_values(scalars[:-1], arrays, strings)
    wrong = list(arrays)
    wrong[0] = wrong[0].astype(np.float32)
    with pytest.raises(RolloutSchemaError, match="'ir'"):
        writer.append_values(scalars, wrong, strings)
    with pytest.raises(RolloutSchemaError, match="'dominant'"):
        writer.append_values(scalars, arrays, [3])
    with pytest.raises(RolloutSchemaError, match="'step'"):
        writer.append_values(["x", *scalars[1:]], arrays, strings)
    writer.append_values(scalars, arrays, strings)  # still usable
    assert writer.rows == 2
    writer.close()


def _array_proxy(light, lit: np.ndarray) -> np.ndarray:
    """The light proxy as it was computed on whole (lamps, sensors) arrays."""
    p = light.physics
    positions, axes = p.sensor_frames()
    offset = p.lamp_positions()[:, None, :] - positions
    distance = np.sqrt(np.add.reduce(offset * offset, axis=2))
    direction = offset / distance[:, :, None]
    cosine = np.einsum("sj,lsj->ls", axes, direction)
    shape = cosine.shape
    intensity = np.broadcast_to(light.intensity[:, None], shape).copy()
    a0, a1, a2 = (np.broadcast_to(a[:, None], shape).copy() for a in light.attenuation.T)
    irradiance = intensity * cosine / (a0 + (a1 + a2 * distance) * distance)
    out = np.zeros(shape)
    geomid = np.zeros(1, dtype=np.int32)
    for lamp, s in zip(*(cosine > 0.0).nonzero(), strict=True):
        if lit[lamp]:
            mj.mj_ray(p.mj_model, p.mj_data, positions[s], direction[lamp, s], light._group, 1,
                      -1, geomid)  # fmt: skip
            if geomid.item() == light.lamp_geoms[lamp]:
                out[lamp, s] = irradiance[lamp, s]
    return out


def test_light_proxy_is_the_array_formula_bit_for_bit():
    env = make_environment(TaskConfig(), seed=2)
    env.reset()
    task, light = env.task, env.task._light
    seen = 0
    for i in range(POSES):
        task.place_at_random(env.physics)  # anywhere in the arena, facing anywhere
        lit = np.array([True, i % 3 != 0, True])  # some lamps dark now and then
        proxy = light.contributions(lit)
        assert proxy.tobytes() == _array_proxy(light, lit).tobytes()
        seen += np.count_nonzero(proxy)
    assert seen > POSES  # lamps were in sight, and hidden, at many of the poses


def test_recorder_writes_by_values_the_rows_it_makes(tmp_path):
    config = RunConfig()
    env = make_environment(config.task, seed=3)
    obs = env.reset().observation
    task = env.task
    mind = Mind(config.mind, body_ranges(task), task.sensor_angles, task.dt, seed=3)
    recorder = Recorder(mind, task)
    by_values = RolloutWriter(create_run_folder(tmp_path / "values"), chunk_rows=16)
    by_dict = RolloutWriter(create_run_folder(tmp_path / "dict"), chunk_rows=16)
    for step in range(40):
        command, m = mind.act(obs)
        recorder.write(by_values, step, step * task.dt, env, obs, command, m)
        by_dict.append(recorder.row(step, step * task.dt, env, obs, command, m))
        obs = env.step(command).observation
    assert recorder._by_values  # the fast path was taken
    by_values.close()
    by_dict.close()
    a, b = tmp_path / "values" / ROLLOUT_FILE, tmp_path / "dict" / ROLLOUT_FILE
    assert a.read_bytes() == b.read_bytes()
