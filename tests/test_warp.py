"""The MuJoCo Warp backend on warp's CPU device: agreement with the C backend, determinism,
and the run and sweep commands with `--physics warp`.

Warp compiles its kernels on first use (about 40 s here) and caches them on disk, so the
first test pays for all; every test keeps to a few robots and a few seconds.
"""

import json
import sys

import numpy as np
import pytest

pytest.importorskip(
    "mujoco_warp", reason='the warp backend is an extra: pip install -e ".[gpu]" (CI has it)'
)

from emorl.arrays import to_numpy  # noqa: E402
from emorl.cli import main  # noqa: E402
from emorl.experiments import records  # noqa: E402
from emorl.experiments.sweep import SweepConfig, folder_name, sweep  # noqa: E402
from emorl.world.khepera import load_arena  # noqa: E402
from emorl.world.robots import Robots, make_robots  # noqa: E402
from emorl.world.task import Foraging, TaskConfig, world_random  # noqa: E402

POSITION_TOLERANCE = 2e-4
"""Metres two backends' robots may part over a few seconds of driving (float32 physics)."""
COMMANDS = np.array([[5.0, 5.0], [-3.0, 4.0], [10.0, 10.0]])
"""A straight run, a turn and full speed: one robot each."""


@pytest.fixture(scope="module")
def arena():
    return load_arena()


def placed(arena, physics, **where):
    """Three robots at the task's own random free poses, the same on either backend (rows
    where `where` says: xp, device)."""
    n = len(COMMANDS)
    reference = Robots(arena, n, substeps=10)
    Foraging(arena, [TaskConfig()] * n, world_random(list(range(n)))).reset(reference)
    layout = arena.layout
    poses = np.column_stack(
        [layout.position(reference.rows)[:, :2], layout.heading(reference.rows)]
    )
    robots = make_robots(physics, arena, n, substeps=10, **where)
    for b, (x, y, heading) in enumerate(poses):
        robots.place(b, float(x), float(y), float(heading))
    return robots


def drive(robots, steps):
    rows = []
    for _ in range(steps):
        robots.step(COMMANDS)
        rows.append(to_numpy(robots.rows))
    return np.array(rows)


def on_device():
    """Where warp's rows live for the rules and the mind in torch: warp's own device."""
    import array_api_compat.torch as xp

    return {"xp": xp, "device": "cpu"}


def test_warp_rows_on_the_device_are_the_rows_it_copies_out(arena):
    """With the rules and the mind in torch the rows stay on warp's device as torch
    tensors: the same numbers as the rows copied to the host, placements included."""
    import torch

    host, device = placed(arena, "warp"), placed(arena, "warp", **on_device())
    assert isinstance(device.rows, torch.Tensor) and isinstance(device.lit, torch.Tensor)
    np.testing.assert_array_equal(device.rows.numpy(), host.rows)
    np.testing.assert_array_equal(drive(device, 10), drive(host, 10))
    device.step(torch.as_tensor(COMMANDS))  # commands from torch, as the mind gives them
    host.step(COMMANDS)
    np.testing.assert_array_equal(device.rows.numpy(), host.rows)


def test_warp_robots_drive_like_the_c_backend(arena):
    c, warp = placed(arena, "mujoco"), placed(arena, "warp")
    assert np.array_equal(c.rows, warp.rows)  # a placement is computed in C on either
    layout = arena.layout
    c_rows, warp_rows = drive(c, 60), drive(warp, 60)
    parted = np.abs(layout.position(c_rows[-1]) - layout.position(warp_rows[-1]))
    assert parted.max() < POSITION_TOLERANCE
    travelled = np.linalg.norm(
        layout.position(warp_rows[-1])[:, :2] - layout.position(warp_rows[0])[:, :2], axis=1
    )
    assert travelled[2] > 0.05  # full speed for 1.2 s: the robot really moved
    wheels = np.abs(layout.wheel_speeds(c_rows[-1]) - layout.wheel_speeds(warp_rows[-1]))
    assert wheels.max() < 0.2  # Khepera units (8 mm/s)


def test_warp_rangefinders_read_the_c_distances_at_one_pose(arena):
    c, warp = placed(arena, "mujoco"), placed(arena, "warp")
    c.sense()
    warp.sense()  # warp's own ray casts, no longer the placement's C readings
    assert not np.array_equal(warp.rows, c.rows)
    layout = arena.layout
    assert np.allclose(layout.ir_ranges(warp.rows), layout.ir_ranges(c.rows), atol=1e-5)
    assert np.array_equal(layout.touching(warp.rows), layout.touching(c.rows))


def test_warp_runs_repeat_bit_for_bit_and_a_respawn_lands(arena):
    first, second = placed(arena, "warp"), placed(arena, "warp")
    a, b = drive(first, 20), drive(second, 20)
    assert np.array_equal(a, b)
    first.place(0, 0.0, 0.0, 1.0)  # a respawn between steps
    after = drive(first, 5)
    heading = arena.layout.heading(after[-1])[0]
    assert abs(heading - 1.0) < 0.05 and np.abs(after[-1, 0] - a[-1, 0]).max() > 0


@pytest.mark.parametrize("rows", ["host", "device"])
def test_a_blown_up_world_stops_alone(arena, rows):
    robots = placed(arena, "warp", **(on_device() if rows == "device" else {}))
    robots.step(COMMANDS)  # the placements reach the warp data
    robots.data.qvel.assign(np.where(np.arange(3)[:, None] == 1, np.nan, robots.data.qvel.numpy()))
    robots.step(COMMANDS)
    assert list(robots.alive) == [True, False, True]
    assert "the physics blew up" in robots.failed[1] and "MuJoCo Warp" in robots.failed[1]
    frozen = to_numpy(robots.rows[1])
    robots.step(COMMANDS)
    after = to_numpy(robots.rows)
    assert np.array_equal(after[1], frozen) and np.all(np.isfinite(after[[0, 2]]))


def test_emorl_run_with_physics_warp_writes_a_finished_run(tmp_path):
    out = tmp_path / "run"
    main(["run", "--physics", "warp", "--quick", "--quick-duration", "1", "--no-figures",
          "--no-progress", "--out", str(out)])  # fmt: skip
    assert records.run_is_finished(out)
    metadata = records.read_json(out / "metadata.json")
    assert metadata["physics"].startswith("mujoco-warp ")
    assert records.read_json(out / "config.json")["physics"] == "warp"
    assert records.read_json(out / "summary.json")["steps"] == 50


def test_emorl_run_with_the_rules_and_the_mind_in_torch_beside_warp(tmp_path):
    """`--arrays torch` (auto's choice beside warp on a GPU) runs the whole loop in torch
    on warp's device; over two seconds it does what the numpy rules and mind do, to
    rounding."""
    runs = {}
    for arrays in ("numpy", "torch"):
        out = tmp_path / arrays
        main(["run", "--physics", "warp", "--arrays", arrays, "--quick", "--quick-duration",
              "2", "--no-figures", "--no-progress", "--out", str(out)])  # fmt: skip
        assert records.run_is_finished(out)
        runs[arrays] = records.load_rollout(out).to_pydict()
    numpy_run, torch_run = runs["numpy"], runs["torch"]
    assert len(torch_run["step"]) == len(numpy_run["step"]) == 100
    for column in ("behaviour", "dominant", "decision"):
        assert torch_run[column] == numpy_run[column], column
    for column in ("x", "y", "energy", "reward"):
        np.testing.assert_allclose(torch_run[column], numpy_run[column], atol=1e-9)


def test_a_warp_sweep_runs_a_conditions_seeds_as_one_batch(tmp_path):
    spec = SweepConfig(
        out=str(tmp_path / "sweep"),
        grid=("mind.controller.selection=random",),
        set=("duration=1", "figures=false"),
        seeds=3,
        physics="warp",
        record_seeds=(2,),
        backend="serial",
        progress=False,
    )
    root = sweep(spec)
    trials = root / "trials" / folder_name("selection=random")
    for seed in range(3):
        metadata = json.loads((trials / f"seed-{seed}" / "metadata.json").read_text())
        assert metadata["batch_size"] == 3 and metadata["physics"].startswith("mujoco-warp")
        assert (trials / f"seed-{seed}" / "rollout.parquet").exists() == (seed == 2)
    assert (root / "report.md").is_file()


def test_without_the_extra_physics_warp_says_how_to_install(arena, monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco_warp", None)  # as if not installed
    with pytest.raises(RuntimeError, match=r'pip install -e "\.\[gpu\]"'):
        make_robots("warp", arena, 1, substeps=10)


def test_a_warp_robot_moves_the_same_alone_and_in_a_batch(arena):
    batch = placed(arena, "warp")
    alone = make_robots("warp", arena, 1, substeps=10)
    layout = arena.layout
    x, y, _ = layout.position(batch.rows)[2]
    alone.place(0, float(x), float(y), float(layout.heading(batch.rows)[2]))
    together = drive(batch, 20)[:, 2]
    rows = []
    for _ in range(20):
        alone.step(COMMANDS[2:])
        rows.append(alone.rows[0].copy())
    assert np.array_equal(np.array(rows), together)


FIDELITY_ROWS = (
    "straight speed u=+5",
    "spin yaw rate u=+-5 ccw",
    "IR s2/s3 clean at 30 mm",
    "IR by bearing  25 deg",
    "stall against a wall at u=10",
    "wall push at u=5 for 1 s: rim past",
    "backing off the wall",
)
"""Fidelity rows checked on warp here, one per kind of manoeuvre (the whole table takes
about 4 minutes on warp's CPU device: `emorl fidelity --physics warp`)."""


def test_warp_passes_the_fidelity_tolerances():
    from emorl.world import fidelity

    checks = [c for c in fidelity.table() if c.name.startswith(FIDELITY_ROWS)]
    assert len(checks) == len(FIDELITY_ROWS)
    results = fidelity.run(checks, fidelity.Rig(physics="warp"))
    missed = [f"{r.check.name}: {r.values}" for r in results if not r.passed]
    assert not missed
