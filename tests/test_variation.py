"""Domain randomisation: each trial's own body, seeded, recorded, and off by default."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from emorl.experiments import folders
from emorl.experiments.config import RunConfig, replace
from emorl.experiments.run import run_batch
from emorl.world.khepera import load_arena
from emorl.world.robots import Robots
from emorl.world.task import TaskConfig, make_environment
from emorl.world.variation import Body, Randomisation, apply_body, draw_body

ON = Randomisation(enabled=True)
SECONDS = 10.0
"""Simulated seconds of the runs compared here."""
WALL_GAP = 0.025
"""m between the robot's rim and the wall in the sensor-gain check (in IR range)."""
FRONT = (2, 3)
"""The sensors that face the wall there."""
ROUNDING = 0.01
"""Counts are rounded to whole numbers and the bodies sink by different microns."""


def test_off_by_default_the_body_is_the_mjcf_s():
    assert not TaskConfig().randomise.enabled
    assert draw_body(Randomisation(), seed=3) == Body()
    assert Body().exact


def test_the_same_seed_draws_the_same_body_within_the_stated_ranges():
    bodies = [draw_body(ON, seed) for seed in range(20)]
    assert draw_body(ON, 5) == bodies[5]
    assert len({b.mass for b in bodies}) == len(bodies)  # seeds differ
    for body in bodies:
        for field in dataclasses.fields(Randomisation):
            if field.name == "enabled":
                continue
            factors = np.atleast_1d(getattr(body, field.name))
            assert np.all(np.abs(factors - 1.0) <= getattr(ON, field.name)), field.name


def test_a_body_is_applied_to_the_robot_s_own_model_only_once():
    arena = load_arena()
    robots = Robots(arena, 2, substeps=10, bodies=[draw_body(ON, 1), Body()])
    varied, exact = robots.models
    body = draw_body(ON, 1)
    chassis = arena.layout.robot_body
    assert varied.body_mass[chassis] == pytest.approx(arena.model.body_mass[chassis] * body.mass)
    apply_body(body, varied, arena.model, arena.layout)  # again: the same, not compounded
    assert varied.body_mass[chassis] == pytest.approx(arena.model.body_mass[chassis] * body.mass)
    wheel = arena.layout.wheel_actuators[0]
    assert varied.actuator_gainprm[wheel, 0] == pytest.approx(
        arena.model.actuator_gainprm[wheel, 0] * body.servo_gain
    )
    np.testing.assert_array_equal(exact.body_mass, arena.model.body_mass)
    np.testing.assert_array_equal(exact.geom_friction, arena.model.geom_friction)


def test_bad_ranges_are_refused_in_one_line():
    with pytest.raises(ValueError, match=r"task.randomise.mass = 1.5: must be a range in \[0, 1\)"):
        Randomisation(mass=1.5)


def test_the_sensor_gains_scale_the_readings():
    """Facing a wall at rest, a randomised robot's front sensors read their gain times what
    the exact robot reads (the same seed: the same pose and noise draws)."""
    readings = []
    for config in (TaskConfig(), TaskConfig(randomise=ON)):
        env = make_environment(config, 4)
        env.reset()
        radius = env.physics.arena.model.geom_size[env.physics.arena.layout.chassis_geom, 0]
        env.physics.place_robot(-0.2, -0.5 + radius + WALL_GAP, -np.pi / 2)  # the south wall
        readings.append(env.step([0.0, 0.0]).observation["ir"][list(FRONT)])
    exact, varied = readings
    assert np.all(exact > 100.0), exact  # the wall is in range
    gains = np.array(draw_body(ON, 4).ir_gain)[list(FRONT)]
    np.testing.assert_allclose(varied, exact * gains, rtol=ROUNDING)


def test_a_randomised_trial_is_recorded_and_the_same_alone_and_in_a_batch(tmp_path):
    base = {"quick": True, "quick_duration": SECONDS, "figures": False, "progress": False}
    varied = replace(RunConfig(), {**base, "seed": 9, "task.randomise.enabled": True})
    exact = replace(RunConfig(), {**base, "seed": 9})
    alone, first, second = tmp_path / "alone", tmp_path / "b0", tmp_path / "b1"
    assert run_batch([varied], [alone]) == [None]
    assert run_batch([exact, varied], [first, second]) == [None, None]
    rollout = folders.ROLLOUT_FILE
    assert (alone / rollout).read_bytes() == (second / rollout).read_bytes()
    assert (first / rollout).read_bytes() != (second / rollout).read_bytes()
    meta = json.loads((alone / folders.METADATA_FILE).read_text())
    assert meta["body"] == json.loads(json.dumps(dataclasses.asdict(draw_body(ON, 9))))
    assert json.loads((first / folders.METADATA_FILE).read_text())["body"]["mass"] == 1.0
