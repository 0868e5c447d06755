"""The three behaviours do what they say, on the real task."""

import numpy as np

from emorl.mind.behaviours import BEHAVIOURS, BehaviourConfig, Behaviours
from emorl.world.task import make_environment

AVOID, SEEK, WALL = (BEHAVIOURS.index(b) for b in ("avoid", "seek", "wall"))


def setup(seed: int = 0):
    env = make_environment(seed=seed)
    env.reset()
    task = env.task
    behaviours = Behaviours(
        BehaviourConfig(),
        task.sensor_angles,
        task.full_speed,
        task.ir_max,
        task.light_dark,
        task.light_bright,
    )
    return env, behaviours


def drive(env, behaviours, behaviour, seconds, place=None):
    """Run one behaviour; returns the observations and the collisions it caused."""
    if place is not None:
        env.physics.place_robot(*place)
        env.task._touching = env.physics.touching()
    obs = env.step(np.zeros(2)).observation
    start = env.task.counters.collisions
    trace = []
    for _ in range(round(seconds / env.task.dt)):
        obs = env.step(behaviours.act(behaviour, obs)).observation
        trace.append((env.physics.pose(), obs))
    return trace, env.task.counters.collisions - start


def lamp_xy(env, i):
    return env.physics.lamp_positions()[i, :2]


def test_seek_light_reaches_a_visible_lamp():
    for seed, offset in enumerate((0.0, 0.6, -0.6)):
        env, b = setup(seed)
        lx, ly = lamp_xy(env, 1)
        # 0.2 m north of the lamp, heading roughly toward it (up to 35 degrees off).
        trace, _ = drive(env, b, SEEK, 8.0, place=(lx, ly + 0.2, -np.pi / 2 + offset))
        closest = min(np.hypot(p[0] - lx, p[1] - ly) for p, _ in trace)
        assert closest < 0.017 + 0.0275 + 0.005, f"seek got no closer than {closest:.3f} m"
        assert env.task.counters.bumps >= 1


def test_seek_light_stays_still_in_the_dark():
    env, b = setup()
    dark = np.full(8, env.task.light_dark)
    assert np.array_equal(b.seek(dark, np.zeros(8)), np.zeros(2))


def test_avoid_backs_off_a_wall():
    env, b = setup()
    # Facing the east wall (inner face at x = 0.5) with the front 15 mm from it.
    x = 0.5 - 0.0275 - 0.015
    trace, collisions = drive(env, b, AVOID, 3.0, place=(x, -0.2, 0.1))
    first_ir = trace[0][1]["ir"].max()
    final_pose, final_obs = trace[-1]
    assert first_ir > BehaviourConfig().obstacle_counts
    assert final_pose[0] < x - 0.01, "avoid did not move away from the wall"
    assert final_obs["ir"].max() < BehaviourConfig().obstacle_counts
    assert collisions == 0


def test_avoid_stays_still_with_nothing_near():
    env, b = setup()
    assert np.array_equal(b.avoid(np.full(8, 3.0)), np.zeros(2))


def test_wall_following_keeps_a_distance_without_crashing_in_most_starts():
    cfg = BehaviourConfig()
    good = 0
    starts = [(-0.2 + 0.08 * k, -0.5 + 0.045, 0.0) for k in range(5)]  # along the south wall
    for seed, start in enumerate(starts):
        env, b = setup(seed)
        trace, collisions = drive(env, b, WALL, 10.0, place=start)
        along = abs(trace[-1][0][0] - start[0]) + abs(trace[-1][0][1] - start[1])
        near = np.mean([obs["ir"].max() > cfg.obstacle_counts for _, obs in trace])
        if collisions == 0 and near > 0.7 and along > 0.2:
            good += 1
    assert good >= 4, f"wall following held the wall in only {good} of {len(starts)} starts"


def test_wall_following_goes_full_speed_with_no_wall_in_sight():
    env, b = setup()
    assert np.array_equal(b.wall(np.zeros(8)), np.full(2, env.task.full_speed))
