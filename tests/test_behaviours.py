"""The three behaviours do what they say, on the real task."""

import numpy as np

from emorl.mind.behaviours import AVOID, SEEK, WALL, BehaviourConfig, Behaviours
from emorl.world.task import make_environment


def setup(seed: int = 0):
    env = make_environment(seed=seed)
    env.reset()
    rules = env.task.rules
    behaviours = Behaviours(
        [BehaviourConfig()],
        rules.sensor_angles,
        rules.full_speed,
        rules.ir.max_counts,
        rules.light.dark,
        rules.light.bright,
    )
    return env, behaviours


def batch(obs: dict) -> dict:
    """What the behaviours read of one robot's dm_env observation, as a batch of one."""
    return {"ir": obs["ir"][None], "light": obs["light"][None]}


def drive(env, behaviours, behaviour, seconds, place=None):
    """Run one behaviour; returns the observations and the collisions it caused."""
    rules = env.task.rules
    if place is not None:
        env.physics.place_robot(*place)
        rules._touching = rules.layout.touching(env.physics.rows)
    obs = env.step(np.zeros(2)).observation
    start = int(rules.counters.collisions[0])
    trace = []
    for _ in range(round(seconds / rules.dt)):
        command = behaviours.act(np.array([behaviour]), batch(obs))[0]
        obs = env.step(command).observation
        trace.append((env.physics.pose(), obs))
    return trace, int(rules.counters.collisions[0]) - start


def lamp_xy(env, i):
    return env.physics.arena.lamp_positions()[i, :2]


def test_seek_light_reaches_a_visible_lamp():
    for seed, offset in enumerate((0.0, 0.6, -0.6)):
        env, b = setup(seed)
        lx, ly = lamp_xy(env, 1)
        # 0.2 m north of the lamp, heading roughly toward it (up to 35 degrees off).
        trace, _ = drive(env, b, SEEK, 8.0, place=(lx, ly + 0.2, -np.pi / 2 + offset))
        closest = min(np.hypot(p[0] - lx, p[1] - ly) for p, _ in trace)
        assert closest < 0.017 + 0.0275 + 0.005, f"seek got no closer than {closest:.3f} m"
        assert env.task.rules.counters.bumps[0] >= 1


def test_seek_light_stays_still_in_the_dark():
    env, b = setup()
    dark = np.full((1, 8), env.task.rules.light.dark)
    still = b.act(np.array([SEEK]), {"light": dark, "ir": np.zeros((1, 8))})
    assert np.array_equal(still, np.zeros((1, 2)))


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
    still = b.act(np.array([AVOID]), {"ir": np.full((1, 8), 3.0), "light": np.zeros((1, 8))})
    assert np.array_equal(still, np.zeros((1, 2)))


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
    full = np.full((1, 2), env.task.rules.full_speed)
    assert np.array_equal(b.act(np.array([WALL]), {"ir": np.zeros((1, 8))}), full)


def test_each_robot_runs_its_own_behaviour_with_its_own_gains():
    """Robots of one batch, each in its own behaviour and config, get the commands they get
    alone."""
    env, _ = setup()
    rules = env.task.rules
    configs = [BehaviourConfig(), BehaviourConfig(seek_turn=2.0, wall_speed=0.5),
               BehaviourConfig(avoid_speed=0.2)]  # fmt: skip
    facts = (rules.sensor_angles, rules.full_speed, rules.ir.max_counts, rules.light.dark,
             rules.light.bright)  # fmt: skip
    together = Behaviours(configs, *facts)
    alone = [Behaviours([cfg], *facts) for cfg in configs]
    rng = np.random.default_rng(3)
    for _ in range(200):
        obs = {"ir": rng.uniform(0, 1023, (3, 8)) * (rng.random((3, 1)) < 0.7),
               "light": rng.uniform(50, 500, (3, 8))}  # fmt: skip
        chosen = rng.integers(0, 3, 3)
        commands = together.act(chosen, obs)
        for k, behaviours in enumerate(alone):
            one = {key: value[k : k + 1] for key, value in obs.items()}
            assert np.array_equal(commands[k], behaviours.act(chosen[k : k + 1], one)[0])


def test_the_cone_the_corner_turn_and_the_search_speed_are_config():
    """The numbers the behaviours were written with are fields: changing one changes the
    commands the way its docstring says."""
    env, _ = setup()
    rules = env.task.rules
    facts = (rules.sensor_angles, rules.full_speed, rules.ir.max_counts, rules.light.dark,
             rules.light.bright)  # fmt: skip
    full = rules.full_speed
    wall = Behaviours([BehaviourConfig(wall_search_speed=0.25)], *facts)
    searching = wall.act(np.array([WALL]), {"ir": np.zeros((1, 8))})
    assert np.allclose(searching, [[0.25 * full, 0.25 * full]])
    # A wall straight ahead of the front sensors: a corner, turned on the spot.
    front = np.zeros((1, 8))
    front[0, wall.front] = 900.0
    for turn in (0.8, 0.3):
        at_corner = Behaviours([BehaviourConfig(wall_corner_turn=turn)], *facts)
        left, right = at_corner.act(np.array([WALL]), {"ir": front})[0]
        assert np.isclose(left, -right) and np.isclose(abs(left), turn * full)
    # An obstacle off to one side: ahead in a wide cone (turn on the spot), behind in a
    # narrow one (drive away from it).
    side = np.zeros((1, 8))
    side[0, wall.left[np.argmax(wall.sin[wall.left])]] = 900.0
    for cone, moves in ((np.pi / 2 + 0.2, False), (0.1, True)):
        avoid = Behaviours([BehaviourConfig(avoid_ahead=cone)], *facts)
        left, right = avoid.act(np.array([AVOID]), {"ir": side})[0]
        assert (left + right > 1e-9) == moves, (cone, left, right)
