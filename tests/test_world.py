"""The body, the world and the task: fidelity, stability, food rules, determinism, bad input.

Fidelity targets come from `emorl.world.fidelity.table()`, the same table the tool
prints, so the tests and the printed figures cannot disagree.
"""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import mujoco as mj
import numpy as np
import pytest

from emorl.world import fidelity
from emorl.world.khepera import ARENA_XML, KheperaPhysics, ModelError, load_arena, load_physics
from emorl.world.robots import Robots
from emorl.world.sensing import Light
from emorl.world.task import TaskConfig, make_environment

CONFIG = TaskConfig()
STEPS_PER_SECOND = round(1.0 / CONFIG.control_timestep)

STABLE_MINUTES = 10.0
"""Simulated minutes of random driving the stability test covers (SPEC 2)."""
COMMAND_HOLD = 0.5
"""Seconds each random wheel command is held."""
HEIGHT_TOLERANCE = 1e-3
"""m the robot's frame may move off one wheel radius above the floor (soft contacts)."""
WALL_SLACK = 2e-3
"""m a body may press into a wall (soft contacts) and still count as inside the arena."""
LAMP_GAP = 2e-3
"""m between the robot's rim and a lamp when parked by it without touching."""
REFILL_DISTANCE = 0.06
"""m from a lamp's centre at which the front sensor watches it go dark and relight."""
FLOAT_TOLERANCE = 1e-12
"""Energy bookkeeping is plain float arithmetic: it must match to rounding."""


def _rows(*manoeuvres: str) -> list[fidelity.Check]:
    return [c for c in fidelity.table() if c.manoeuvre in manoeuvres]


@pytest.fixture(scope="module")
def rig() -> fidelity.Rig:
    return fidelity.Rig(CONFIG, seed=0)


def _assert_passes(rig: fidelity.Rig, check: fidelity.Check) -> None:
    result = fidelity.measure(check, rig)
    assert result.passed, (
        f"{check.name}: simulated {fidelity.format_value(result.values)}, "
        f"allowed {result.low:g}..{result.high:g} ({check.source})"
    )


# --- Fidelity ---------------------------------------------------------------------------


@pytest.mark.parametrize("check", fidelity.table(), ids=lambda c: c.name)
def test_fidelity_row_is_within_its_reference(rig, check):
    """Every row of the one fidelity table: motion, IR and light curves, penumbra, stall and
    wall push, each against its source and tolerance (emorl fidelity prints the same)."""
    _assert_passes(rig, check)


def test_fidelity_table_covers_every_target():
    manoeuvres = {c.manoeuvre for c in fidelity.table()}
    assert manoeuvres == set(fidelity.MANOEUVRES)
    assert len(_rows("straight")) == len(_rows("spin")) == 2 * len(fidelity.COMMANDS)
    assert len(_rows("ir_bearing")) == 360 // fidelity.IR_BEARING_STEP


def test_every_curve_is_drawn_from_table_rows():
    """The figures come from the table: each curve has rows, each row's curve exists."""
    keys = [curve.key for curve in fidelity.CURVES]
    assert len(set(keys)) == len(keys)
    named = {c.curve for c in fidelity.table()} - {""}
    assert named == set(keys)
    names = [c.name for c in fidelity.table()]
    assert len(set(names)) == len(names)


def test_a_derived_reference_is_measured_on_the_same_rig(rig):
    """Incidence and off-axis rows hold the reading to the simulated head-on one."""
    check = next(c for c in fidelity.table() if c.basis is not None and c.scale < 1.0)
    manoeuvre, argument = check.basis
    basis = fidelity.MANOEUVRES[manoeuvre](rig, argument)[0]
    result = fidelity.measure(check, rig)
    centre = check.target + check.scale * basis
    width = max(check.relative * abs(centre), check.absolute)
    assert result.target == pytest.approx(centre)
    assert (result.low, result.high) == pytest.approx((centre - width, centre + width))
    assert result.passed == all(centre - width <= v <= centre + width for v in result.values)


# --- Stability --------------------------------------------------------------------------


def _arena_inside(model: mj.MjModel) -> float:
    """Half the arena's inner side (m), from the outer walls in the MJCF."""
    east, north = model.geom("wall_east"), model.geom("wall_north")
    return float(min(east.pos[0] - east.size[0], north.pos[1] - north.size[1]))


ROBOTS = 3
"""Robots driven at once in the stability test, each from its own random pose."""


def test_ten_minutes_of_random_driving_are_stable():
    arena = load_arena()
    model, lay = arena.model, arena.layout
    robots = Robots(arena, ROBOTS, CONFIG.substeps(model.opt.timestep))
    rng = np.random.RandomState(1)
    for b, (x, y) in enumerate([(-0.2, -0.3), (0.3, 0.0), (-0.1, 0.3)]):
        robots.place(b, x, y, rng.uniform(-np.pi, np.pi))
    hold = round(COMMAND_HOLD / CONFIG.control_timestep)
    inside = _arena_inside(model) + WALL_SLACK
    centre_limit = inside - float(model.geom_size[lay.chassis_geom, 0])
    robot_bodies = np.flatnonzero(model.body_rootid == lay.robot_body)
    low, high = arena.control_range
    heights, centre, reach, touched = [], 0.0, 0.0, 0
    for _ in range(round(STABLE_MINUTES * 60.0 / COMMAND_HOLD)):
        command = rng.uniform(low, high, (ROBOTS, 2))
        for _ in range(hold):
            robots.step(command)
            position = lay.position(robots.rows)
            heights.append(position[:, 2])
            centre = max(centre, float(np.abs(position[:, :2]).max()))
            for data in robots.datas:
                reach = max(reach, float(np.abs(data.xpos[robot_bodies, :2]).max()))
            touched += int(lay.touching(robots.rows).sum())
    assert robots.failed == [None] * ROBOTS
    for data in robots.datas:
        assert np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))
        warnings = [int(data.warning[i].number) for i in range(len(data.warning))]
        assert not any(warnings), f"MuJoCo warnings: {warnings}"
    heights = np.array(heights)
    assert np.all(np.abs(heights - lay.wheel_radius) < HEIGHT_TOLERANCE), (
        f"height {heights.min():.5f}..{heights.max():.5f} m, wheel radius {lay.wheel_radius}"
    )
    assert centre < centre_limit, f"robot centre reached {centre:.4f} m of {centre_limit:.4f}"
    assert reach < inside, f"a robot body reached {reach:.4f} m, walls at {inside:.4f} m"
    assert touched > 0, "the run never met a wall: it did not test collisions"


# --- Food and energy --------------------------------------------------------------------


def _env(seed: int = 0):
    env = make_environment(CONFIG, seed)
    env.reset()
    return env


def _park(physics: KheperaPhysics, lamp: int, facing: bool, gap: float = LAMP_GAP) -> None:
    """Put the robot east of a lamp, its rim `gap` away, facing the lamp or with its back to it."""
    arena = physics.arena
    radius = arena.model.geom_size[arena.layout.chassis_geom, 0]
    x, y = arena.lamp_positions()[lamp, :2]
    physics.place_robot(x + radius + arena.lamp_radius(lamp) + gap, y, np.pi if facing else 0.0)


def _rear_level(env, lamp: int) -> float:
    """The rear light level the food rule uses (clean counts, brightest rear sensor)."""
    rules = env.task.rules
    light = Light(env.physics.arena, CONFIG.light_model)
    positions, axes = env.physics.sensor_frames()
    contributions = light.contributions(positions[None], axes[None], env.physics.lit)
    return float(light.level(light.counts(contributions[0, lamp, rules.rear])).max())


def _bump(env, lamp: int) -> None:
    """Drive gently into a lamp until the task registers the bump, then stop."""
    _park(env.physics, lamp, facing=True)
    for _ in range(STEPS_PER_SECOND):
        if env.step([2.0, 2.0]).observation["bump"][0]:
            break
    assert env.task.rules.food.window[0, lamp] > 0, "driving into the lamp opened no window"


def _idle_drain() -> float:
    return CONFIG.drain_idle * CONFIG.control_timestep


def test_no_energy_with_back_to_lamp_without_a_bump():
    env = _env()
    _park(env.physics, 0, facing=False)
    assert _rear_level(env, 0) > CONFIG.eating_threshold, "parked too far to eat: no test"
    env.task.rules.energy[:] = 0.9
    for _ in range(STEPS_PER_SECOND):
        before = float(env.task.rules.energy[0])
        obs = env.step([0.0, 0.0]).observation
        assert obs["eating"][0] == 0.0
        assert before - obs["energy"][0] == pytest.approx(_idle_drain(), abs=FLOAT_TOLERANCE)
    assert env.task.rules.counters.bumps[0] == 0


def test_no_energy_facing_the_lamp_after_a_bump():
    env = _env()
    _bump(env, 0)
    env.task.rules.energy[:] = 0.5
    assert _rear_level(env, 0) < CONFIG.eating_threshold
    while env.task.rules.food.window[0, 0] > 0:
        before = float(env.task.rules.energy[0])
        obs = env.step([0.0, 0.0]).observation
        assert obs["eating"][0] == 0.0
        assert obs["energy"][0] < before


def test_eats_with_back_to_lamp_during_the_window_only():
    env = _env()
    _bump(env, 0)
    _park(env.physics, 0, facing=False)
    env.task.rules.energy[:] = 0.5
    dt, eaten_total = CONFIG.control_timestep, 0.0
    lamp_before = float(env.task.rules.food.energy[0, 0])
    while env.task.rules.food.window[0, 0] > 0:
        before = float(env.task.rules.energy[0])
        obs = env.step([0.0, 0.0]).observation
        level = _rear_level(env, 0)
        assert level > CONFIG.eating_threshold
        expected = CONFIG.eating_rate * level * dt
        assert obs["eating"][0] * dt == pytest.approx(expected, rel=1e-9)
        assert obs["energy"][0] - before == pytest.approx(
            expected - _idle_drain(), abs=FLOAT_TOLERANCE
        )
        eaten_total += expected
    assert eaten_total > 0.0
    assert lamp_before - env.task.rules.food.energy[0, 0] == pytest.approx(eaten_total, rel=1e-9)
    for _ in range(STEPS_PER_SECOND):  # window closed: nothing more to eat
        assert env.step([0.0, 0.0]).observation["eating"][0] == 0.0


def test_empty_lamp_goes_dark_and_relights_after_refill_time():
    env = _env()
    physics, rules = env.physics, env.task.rules
    front = fidelity.LIGHT_SENSOR
    target = physics.arena.lamp_positions()[0]
    lit_reading = fidelity.LIGHT_DARK - fidelity.OCCLUSION_LIT_MARGIN
    dark_reading = fidelity.LIGHT_DARK - fidelity.LIGHT_TOLERANCE

    fidelity.place_sensor(physics, front, target, REFILL_DISTANCE, fidelity.LIGHT_BEARING)
    obs = env.step([0.0, 0.0]).observation
    assert obs["lamps_lit"][0] == 1.0 and obs["light"][front] < lit_reading
    rules.food.energy[0, 0] = 0.0
    obs = env.step([0.0, 0.0]).observation
    assert obs["lamps_lit"][0] == 0.0 and obs["light"][front] >= dark_reading
    for _ in range(round(CONFIG.refill_time / CONFIG.control_timestep) - 1):
        rules.energy[:] = 1.0
        obs = env.step([0.0, 0.0]).observation
    assert obs["lamps_lit"][0] == 0.0 and obs["light"][front] >= dark_reading
    obs = env.step([0.0, 0.0]).observation
    assert obs["lamps_lit"][0] == 1.0 and obs["light"][front] < lit_reading
    assert rules.food.energy[0, 0] == CONFIG.lamp_capacity


def test_a_lamp_s_state_is_its_mjcf_light_s_active_flag():
    """An emptied lamp switches its own light off (in that robot's model only), and a lamp
    whose light the MJCF turns off is dark and gives no food."""
    env = _env()
    physics, rules = env.physics, env.task.rules
    light = physics.arena.layout.lamp_lights[0]
    assert physics.model.light_active[light]
    rules.food.energy[0, 0] = 0.0
    env.step([0.0, 0.0])
    assert not physics.model.light_active[light]
    assert physics.arena.model.light_active[light]  # the shared arena model is untouched
    robots = Robots(physics.arena, 2, CONFIG.substeps(physics.arena.model.opt.timestep))
    robots.set_lamps(np.array([[False, True, True], [True, True, True]]))
    assert [bool(m.light_active[light]) for m in robots.models] == [False, True]


def test_a_lamp_the_mjcf_switches_off_is_dark_and_never_feeds(tmp_path):
    for asset in ARENA_XML.parent.glob("*.xml"):
        shutil.copy(asset, tmp_path)
    arena_file = tmp_path / ARENA_XML.name
    text = arena_file.read_text()
    assert '<light name="lamp0"/>' in text, "the edit changed nothing: no test"
    arena_file.write_text(
        text.replace('<light name="lamp0"/>', '<light name="lamp0" active="false"/>')
    )
    env = make_environment(TaskConfig(model=str(arena_file)), seed=0)
    env.reset()
    front = fidelity.LIGHT_SENSOR
    target = env.physics.arena.lamp_positions()[0]
    fidelity.place_sensor(env.physics, front, target, REFILL_DISTANCE, fidelity.LIGHT_BEARING)
    obs = env.step([0.0, 0.0]).observation
    assert obs["lamps_lit"][0] == 0.0
    assert obs["light"][front] >= fidelity.LIGHT_DARK - fidelity.LIGHT_TOLERANCE
    _park(env.physics, 0, facing=True)
    bumped = any(env.step([2.0, 2.0]).observation["bump"][0] for _ in range(STEPS_PER_SECOND))
    assert bumped and env.task.rules.food.window[0, 0] == 0  # touched, but no food released


def test_full_speed_drains_more_than_idle_by_the_configured_amount():
    env = _env()
    env.physics.place_robot(*fidelity.OPEN_FLOOR, 0.0)
    env.task.rules.energy[:] = 0.5
    dt = CONFIG.control_timestep

    def drain(action) -> float:
        before = float(env.task.rules.energy[0])
        return before - env.step(action).observation["energy"][0]

    idle = drain([0.0, 0.0])
    assert idle == pytest.approx(_idle_drain(), abs=FLOAT_TOLERANCE)
    for action, usage in (([10.0, 10.0], 1.0), ([-10.0, 10.0], 1.0), ([5.0, 5.0], 0.5)):
        extra = drain(action) - idle
        assert extra == pytest.approx(CONFIG.drain_speed * usage * dt, abs=FLOAT_TOLERANCE)


# --- Determinism ------------------------------------------------------------------------


def _trajectory(seed: int, steps: int = 300) -> tuple[list[np.ndarray], list[dict]]:
    env = _env(seed)
    actions = np.random.RandomState(0).uniform(-10.0, 10.0, size=(steps, 2))
    qpos, observations = [env.physics.data.qpos.copy()], []
    for action in actions:
        observations.append(env.step(action).observation)
        qpos.append(env.physics.data.qpos.copy())
    return qpos, observations


def test_same_seed_same_trajectory_bit_for_bit():
    (qpos_a, obs_a), (qpos_b, obs_b) = _trajectory(7), _trajectory(7)
    assert all(np.array_equal(a, b) for a, b in zip(qpos_a, qpos_b, strict=True))
    for a, b in zip(obs_a, obs_b, strict=True):
        assert a.keys() == b.keys()
        assert all(np.array_equal(a[k], b[k]) for k in a)
    qpos_c, obs_c = _trajectory(8)
    assert not np.array_equal(qpos_a[0], qpos_c[0])
    assert not all(np.array_equal(a["ir"], c["ir"]) for a, c in zip(obs_a, obs_c, strict=True))


# --- Bad input --------------------------------------------------------------------------


def _one_line_naming(err: pytest.ExceptionInfo, path: Path, part: str) -> None:
    message = str(err.value)
    assert "\n" not in message and str(path) in message and part in message, message


def test_missing_mjcf_file_is_a_model_error(tmp_path):
    path = tmp_path / "nowhere.xml"
    with pytest.raises(ModelError) as err:
        load_physics(path)
    _one_line_naming(err, path, "not found")


def test_malformed_mjcf_is_a_model_error(tmp_path):
    path = tmp_path / "broken.xml"
    path.write_text("<mujoco><worldbody><body name='a'>\n<geom type='sphere'\n")
    with pytest.raises(ModelError) as err:
        load_physics(path)
    _one_line_naming(err, path, "malformed")


@pytest.mark.parametrize(
    ("removed", "part"),
    [
        (
            ('<site name="ir3"', '<framepos name="light3_pos"', '<framezaxis name="light3_axis"'),
            "IR sensor site 'ir3'",
        ),
        (('<site name="ir3"',), "'ir3'"),  # its frame sensors now name nothing: compile error
        (('<framepos name="light5_pos"',), "sensor 'light5_pos'"),
        (('<velocity name="left"',), "wheel actuator 'left'"),
        (('<numeric name="ir_noise"',), "numeric> 'ir_noise'"),
        (('<numeric name="ir_ray_angles"',), "numeric> 'ir_ray_angles'"),
    ],
    ids=["site", "site only", "sensor", "actuator", "numeric", "ray angles"],
)
def test_model_lacking_a_part_is_a_model_error(tmp_path, removed, part):
    for asset in ARENA_XML.parent.glob("*.xml"):
        shutil.copy(asset, tmp_path)
    robot = tmp_path / "khepera.xml"
    lines = robot.read_text().splitlines(keepends=True)
    kept = [line for line in lines if not any(line.strip().startswith(r) for r in removed)]
    assert len(lines) - len(kept) == len(removed), "the edit removed nothing: no test"
    robot.write_text("".join(kept))
    path = tmp_path / ARENA_XML.name
    with pytest.raises(ModelError) as err:
        load_physics(path)
    _one_line_naming(err, path, part)


@pytest.mark.parametrize(
    ("edit", "problem"),
    [
        (('data="-50 -25 0 25 50"', 'data="-70 -35 0 35 70"'), "hits the robot's own geom"),
        (('data="0.025 0.015 0.92', 'data="0.5 0.015 0.92'), "summing to 1"),
    ],
    ids=["rays hit a wheel", "weights"],
)
def test_bad_ir_aperture_is_a_model_error(tmp_path, edit, problem):
    for asset in ARENA_XML.parent.glob("*.xml"):
        shutil.copy(asset, tmp_path)
    robot = tmp_path / "khepera.xml"
    text = robot.read_text()
    assert edit[0] in text, "the edit changed nothing: no test"
    robot.write_text(text.replace(*edit))
    path = tmp_path / ARENA_XML.name
    with pytest.raises(ModelError) as err:
        load_physics(path)
    _one_line_naming(err, path, problem)


@pytest.mark.parametrize(
    ("file", "edit", "problem"),
    [
        ("khepera.xml", ('mass="0.058"', 'mass="nan"'), "mass is nan: give a finite number"),
        ("khepera.xml", ('<numeric name="ir_noise" data="0.10"/>',
                         '<numeric name="ir_noise" data="-0.1"/>'), "[-0.1]: must be >= 0"),
        ("khepera.xml", ('data="0.0 0.020 0.030', 'data="0.0 0.030 0.020'), "strictly increasing"),
        ("khepera.xml", ('<numeric name="light_shadow_rays" data="7"/>',
                         '<numeric name="light_shadow_rays" data="0"/>'), "light_shadow_rays"),
        ("arena.xml", ('timestep="0.002"', 'timestep="-0.002"'), "must be > 0 s"),
        ("khepera.xml", ('data="1023 1023 770 280 40 0"', 'data="1023 1023 770"'),
         "'ir_table_distance' has 6 numbers and 'ir_table_counts' 3"),
    ],
    ids=["nan mass", "negative noise", "unsorted table", "no shadow rays", "negative timestep",
         "table lengths differ"],
)  # fmt: skip
def test_broken_numbers_are_refused_at_load(tmp_path, file, edit, problem):
    for asset in ARENA_XML.parent.glob("*.xml"):
        shutil.copy(asset, tmp_path)
    target = tmp_path / file
    text = target.read_text()
    assert edit[0] in text, "the edit changed nothing: no test"
    target.write_text(text.replace(*edit, 1))
    path = tmp_path / ARENA_XML.name
    with pytest.raises(ModelError) as err:
        load_physics(path)
    _one_line_naming(err, path, problem)


def test_out_of_range_action_is_clipped_to_ctrlrange():
    env = _env()
    env.step([50.0, -50.0])
    low, high = env.physics.model.actuator_ctrlrange[:2].T
    np.testing.assert_array_equal(env.physics.data.ctrl[:2], [high[0], low[1]])


def test_nan_action_raises_instead_of_propagating():
    env = _env()
    with pytest.raises(ValueError, match="finite"):
        env.step([np.nan, 0.0])
    assert np.all(np.isfinite(env.physics.data.ctrl))
    assert np.all(np.isfinite(env.physics.data.qpos))


def test_a_robot_whose_physics_blows_up_stops_alone():
    arena = load_arena()
    substeps = CONFIG.substeps(arena.model.opt.timestep)
    robots, alone = Robots(arena, 3, substeps), Robots(arena, 1, substeps)
    for b in range(3):
        robots.place(b, -0.2, -0.3, 0.5)
    alone.place(0, -0.2, -0.3, 0.5)
    robots.datas[1].qvel[:] = np.nan  # a state no simulation can continue from
    command = np.array([[3.0, 4.0]])
    for _ in range(20):
        robots.step(np.repeat(command, 3, axis=0))
        alone.step(command)
    assert robots.failed[0] is None and robots.failed[2] is None
    assert "blew up" in robots.failed[1] and "timestep" in robots.failed[1]
    np.testing.assert_array_equal(robots.rows[0], alone.rows[0])
    np.testing.assert_array_equal(robots.rows[2], alone.rows[0])


@pytest.mark.parametrize("lamp_pain", [True, False])
def test_touching_a_lamp_hurts_only_where_the_task_says(lamp_pain):
    """The reward-and-survival study's knob: pushing into a lamp (no wall near) gives the
    bumper's force to the mind, or, with lamp_pain off, none."""
    env = make_environment(dataclasses.replace(CONFIG, lamp_pain=lamp_pain), 0)
    env.reset()
    _park(env.physics, 0, facing=True)
    forces, touching_lamp = [], False
    for _ in range(STEPS_PER_SECOND):
        forces.append(env.step([3.0, 3.0]).observation["contact_force"][0])
        touching = env.task.rules.layout.touching(env.physics.rows)[0]
        touching_lamp |= bool(touching[env.task.rules.layout.lamp_obstacles].any())
    assert touching_lamp, "the robot never reached the lamp: no test"
    assert (max(forces) > 0.0) == lamp_pain, forces


def test_a_death_reward_arrives_on_the_step_the_robot_dies(tmp_path):
    import pyarrow.parquet as pq

    from emorl.experiments.config import RunConfig, replace
    from emorl.experiments.run import run

    base = {"quick": True, "quick_duration": 6.0, "progress": False, "figures": False,
            "task.drain_idle": 0.5, "task.drain_speed": 0.5,
            "mind.controller.selection": "fixed"}  # fmt: skip
    tables = []
    for death_reward in (0.0, -1.0):
        changes = {**base, "mind.controller.death_reward": death_reward,
                   "out": str(tmp_path / f"r{death_reward}")}  # fmt: skip
        folder = run(replace(RunConfig(), changes))
        tables.append(pq.read_table(folder / "rollout.parquet", columns=["deaths", "reward"]))
    deaths = np.asarray(tables[0].column("deaths"))
    first = int(np.flatnonzero(np.diff(deaths) > 0)[0]) + 1  # the row after the death
    rewards = [np.asarray(t.column("reward")) for t in tables]
    np.testing.assert_array_equal(rewards[0][:first], rewards[1][:first])
    assert rewards[1][first] == pytest.approx(rewards[0][first] - 1.0)
