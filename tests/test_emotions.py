"""The emotion model alone: each rule of SPEC 5.2 (and the paper) as its own test.

The robot is faked: synthetic observations go through Sensations, or synthetic sensations go
straight into EmotionModel. No physics. Most tests drive one robot (a batch of one, through
`One`); the last ones check that robots of one batch, with different configs, each get
what they would get alone.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math

import numpy as np
import pytest

from emorl.mind.emotions import (
    EMOTIONS,
    NEUTRAL,
    POSITIVE,
    EmotionConfig,
    EmotionModel,
    EmotionState,
)
from emorl.mind.sensations import SENSATIONS, BodyRanges, SensationConfig, Sensations

DT = 0.02
RANGES = BodyRanges(
    ir_max=1023.0, light_dark=500.0, light_bright=50.0, max_eating_rate=0.08, full_speed=10.0
)
METRES_PER_S_PER_UNIT = 0.008  # Khepera: one wheel command unit is 8 mm/s.
CRUISE_SPEED = 5.0  # Half of full speed.
HAPPINESS, SADNESS, FEAR, ANGER = (
    EMOTIONS.index(e) for e in ("happiness", "sadness", "fear", "anger")
)
PAIN = SENSATIONS.index("pain")

# Sensations of a robot for which nothing is wrong: fed (energy 0.8), cruising at half speed in
# open, dim space, not eating.
CRUISING = np.array([0.2, 0.0, 0.0, 0.5, 0.0, 0.0, 0.1, 0.05])


def _obs(
    *,
    x: float,
    energy: float = 0.8,
    speed: float = CRUISE_SPEED,
    force: float = 0.0,
    eating: float = 0.0,
    odour: float = 0.0,
    light: float = 450.0,
    ir: float = 50.0,
) -> dict[str, np.ndarray]:
    """One step's observation of a robot driving straight along x (a batch of one)."""
    return {
        "energy": np.array([energy]),
        "contact_force": np.array([force]),
        "wheel_commands": np.array([[speed, speed]]),
        "eating": np.array([eating]),
        "odour": np.array([odour]),
        "light": np.full((1, 8), light),
        "ir": np.full((1, 8), ir),
        "odometry": np.array([[x, 0.0, 0.0]]),
    }


class OneSensations(Sensations):
    """Sensations of one robot: a batch of one, read back as one robot's vector."""

    def __init__(self, cfg: SensationConfig, ranges: BodyRanges, dt: float):
        super().__init__([cfg], [ranges], dt)

    def update(self, obs):
        return super().update(obs)[0]

    def reset_restlessness(self, robots=True):
        super().reset_restlessness(np.array([robots]))


class OneEmotions(EmotionModel):
    """The emotion model of one robot: a batch of one, read back as one robot's state."""

    def __init__(self, cfg: EmotionConfig, dt: float):
        super().__init__([cfg], dt)

    def step(self, sensations):
        state = super().step(np.asarray(sensations)[None])
        return EmotionState(
            state.feelings[0], state.hormones[0], state.intensities[0],
            int(state.dominant[0]), float(state.reward[0]), float(state.dominant_intensity[0]),
        )  # fmt: skip


def _mind(dt: float = DT, cfg: EmotionConfig | None = None) -> tuple[Sensations, EmotionModel]:
    return OneSensations(SensationConfig(), RANGES, dt), OneEmotions(cfg or EmotionConfig(), dt)


def _run(
    sensations: Sensations,
    model: EmotionModel,
    seconds: float,
    x: float = 0.0,
    dt: float = DT,
    **settings: float,
) -> tuple[list[EmotionState], float]:
    """Drive the fake robot for some seconds; return the emotion states and the final x."""
    states = []
    for _ in range(round(seconds / dt)):
        x += settings.get("speed", CRUISE_SPEED) * METRES_PER_S_PER_UNIT * dt
        states.append(model.step(sensations.update(_obs(x=x, **settings))))
    return states, x


def _settled_intensity(emotion: int, seconds: float = 20.0, **settings) -> float:
    states, _ = _run(*_mind(), seconds, **settings)
    return float(states[-1].intensities[emotion])


def _feed(model: EmotionModel, sensations: np.ndarray, steps: int) -> list[EmotionState]:
    return [model.step(sensations) for _ in range(steps)]


def _pain_pulse(cfg: EmotionConfig, after_s: float = 20.0) -> list[EmotionState]:
    """States from the step of a one-step pain pulse on, given to a settled, cruising robot."""
    model = OneEmotions(cfg, DT)
    before = _feed(model, CRUISING, round(10.0 / DT))
    assert before[-1].dominant == HAPPINESS  # The pulse lands on a happy robot.
    pulse = CRUISING.copy()
    pulse[PAIN] = 1.0
    return [model.step(pulse), *_feed(model, CRUISING, round(after_s / DT))]


def _runs(states: list[EmotionState]) -> list[tuple[int, int]]:
    """(emotion, number of steps) for each stretch of one dominant emotion."""
    return [(d, len(list(group))) for d, group in itertools.groupby(s.dominant for s in states)]


# Happiness


def test_nothing_wrong_makes_happy():
    states, _ = _run(*_mind(), 10.0, energy=0.8, speed=CRUISE_SPEED)
    last = states[-round(5.0 / DT) :]
    assert all(s.dominant == HAPPINESS for s in last)
    assert all(s.reward == s.intensities[HAPPINESS] > 0.5 for s in last)


def test_happier_when_using_motors_a_lot():
    slow = _settled_intensity(HAPPINESS, speed=3.0)
    fast = _settled_intensity(HAPPINESS, speed=10.0)
    assert slow > 0.5
    assert fast > slow + 0.1


def test_happier_when_eating():
    fasting = _settled_intensity(HAPPINESS, speed=3.0)
    eating = _settled_intensity(HAPPINESS, speed=3.0, eating=0.04)
    assert fasting > 0.5
    assert eating > fasting + 0.1


# Sadness


@pytest.mark.parametrize("speed", [2.0, 5.0, 10.0])
def test_very_low_energy_and_not_eating_makes_sad(speed):
    states, _ = _run(*_mind(), 5.0, energy=0.1, speed=speed)
    last = states[-round(2.0 / DT) :]
    assert all(s.dominant == SADNESS for s in last)
    assert all(s.reward == -s.intensities[SADNESS] < -0.5 for s in last)


def test_eating_at_low_energy_is_not_sad():
    states, _ = _run(*_mind(), 5.0, energy=0.1, speed=2.0, eating=0.06)
    assert all(s.dominant != SADNESS for s in states)


# Fear


def test_bump_makes_fear_that_fades_near_the_wall():
    sensations, model = _mind()
    _, x = _run(sensations, model, 5.0)
    bump, x = _run(sensations, model, 0.1, x, speed=0.0, force=0.5, ir=1000.0)
    along, _ = _run(sensations, model, 15.0, x, speed=5.0, ir=700.0)  # Follows the wall it hit.
    states = bump + along
    afraid = states[: round(0.5 / DT)]
    assert all(s.dominant == FEAR and s.reward == -s.intensities[FEAR] for s in afraid)
    assert all(s.dominant != FEAR for s in states[round(10.0 / DT) :])


def test_pain_pulse_fear_outlives_its_cause():
    runs = _runs(_pain_pulse(EmotionConfig()))
    emotion, steps = runs[0]
    assert emotion == FEAR
    assert steps * DT >= 0.5  # Well beyond the one step of pain...
    assert steps * DT <= 10.0  # ...but it relaxes,
    assert runs[-1][0] == HAPPINESS  # and the robot is happy again.


def test_without_hormones_pain_pulse_ends_at_once():
    states = _pain_pulse(EmotionConfig(hormone_gain=0.0))
    assert states[0].dominant == FEAR
    assert all(s.dominant != FEAR for s in states[1:])


def test_hormones_keep_opposite_emotions_from_jumping():
    """The paper: grounded in feelings, the robot avoids sudden changes from one extreme
    emotion to a completely different one."""

    def fear_before_happiness(cfg):
        states = _pain_pulse(cfg)
        switch = next(k for k, s in enumerate(states) if s.dominant == HAPPINESS)
        assert all(s.dominant == FEAR for s in states[:switch])
        return switch, states[switch - 1].intensities[FEAR]

    steps, fear = fear_before_happiness(EmotionConfig())
    assert steps * DT >= 0.5
    assert fear < 0.6  # Fear has faded to near threshold before happiness takes over.
    steps_off, fear_off = fear_before_happiness(EmotionConfig(hormone_gain=0.0))
    assert steps_off == 1 and fear_off == 1.0  # Without hormones: full fear, then happiness.


# Anger


@pytest.mark.parametrize("energy", [0.8, 0.5])
def test_staying_still_makes_angry_until_behaviour_changes(energy):
    sensations, model = _mind()
    _, x = _run(sensations, model, 5.0, energy=energy)
    still, x = _run(sensations, model, 20.0, x, speed=0.0, energy=energy)
    assert all(s.dominant != ANGER for s in still[: round(2.0 / DT)])  # Not angry at once.
    assert all(s.dominant == ANGER for s in still[-round(2.0 / DT) :])
    assert still[-1].reward == -still[-1].intensities[ANGER]
    sensations.reset_restlessness()  # The selected behaviour changed.
    after, _ = _run(sensations, model, 3.0, x, speed=0.0, energy=energy)
    assert all(s.dominant != ANGER for s in after)


def test_moving_away_ends_anger():
    sensations, model = _mind()
    still, x = _run(sensations, model, 20.0, speed=0.0)
    assert still[-1].dominant == ANGER
    moving, _ = _run(sensations, model, 3.0, x, speed=5.0)
    assert all(s.dominant != ANGER for s in moving[-round(1.0 / DT) :])


# The equations


def test_without_hormones_feelings_equal_sensations():
    model = OneEmotions(EmotionConfig(hormone_gain=0.0), DT)
    rng = np.random.default_rng(0)
    for s in rng.uniform(0.0, 1.0, size=(500, len(SENSATIONS))):
        state = model.step(s)
        assert np.array_equal(state.feelings, s)
        assert not state.hormones.any()


def test_state_follows_the_equations():
    cfg = EmotionConfig()
    model = OneEmotions(cfg, DT)
    deps, biases = np.array(cfg.dependencies), np.array(cfg.biases)
    rng = np.random.default_rng(1)
    # Slowly varying random sensations, so that every emotion gets its turn.
    walk = np.clip(np.cumsum(rng.normal(0.0, 0.03, size=(3000, len(SENSATIONS))), axis=0), 0, 1)
    seen = set()
    for s in walk:
        state = model.step(s)
        assert np.array_equal(state.feelings, np.clip(s + state.hormones, 0.0, 1.0))
        assert np.allclose(state.intensities, np.clip(biases + deps @ state.feelings, 0.0, 1.0))
        strongest = int(np.argmax(state.intensities))
        peak = state.intensities[strongest]
        if peak > cfg.selection_threshold:
            assert state.dominant == strongest
            assert state.reward == (peak if POSITIVE[strongest] else -peak)
        else:
            assert (state.dominant, state.reward) == (NEUTRAL, 0.0)
        seen.add(state.dominant)
    assert len(seen) >= 3


def test_changing_dt_changes_nothing():
    def scenario(dt):
        sensations, model = _mind(dt)
        segments = [
            dict(seconds=5.0),
            dict(seconds=0.2, speed=0.0, force=0.5, ir=1000.0),
            dict(seconds=8.0, speed=-5.0),
            dict(seconds=15.0, speed=0.0, energy=0.5),
            dict(seconds=5.0, speed=10.0, energy=0.15),
        ]
        states, x = [], 0.0
        for segment in segments:
            new, x = _run(sensations, model, dt=dt, x=x, **segment)
            states += new
        return states

    fine, coarse = scenario(0.01), scenario(0.02)
    fine = fine[1::2]  # The 0.01 s states at the times of the 0.02 s ones.
    assert len(fine) == len(coarse)
    gap = np.array(
        [np.abs(a.intensities - b.intensities).max() for a, b in zip(fine, coarse, strict=True)]
    )
    agree = np.mean([a.dominant == b.dominant for a, b in zip(fine, coarse, strict=True)])
    assert len({s.dominant for s in coarse}) >= 4  # The scenario visits most emotions.
    assert np.median(gap) < 0.01
    assert agree > 0.98


# Config checks, table, files


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        (dict(dependencies=((0.0,) * 8,) * 3), "dependencies"),
        (dict(dependencies=((0.0,) * 7,) * 4), "dependencies"),
        (dict(dependencies=((math.nan,) + (0.0,) * 7,) * 4), "dependencies"),
        (dict(biases=(0.5, 0.0, 0.0)), "biases"),
        (dict(biases=(math.inf, 0.0, 0.0, 0.0)), "biases"),
        (dict(activation_threshold=1.5), "activation_threshold"),
        (dict(selection_threshold=-0.1), "selection_threshold"),
        (dict(hormone_gain=-0.3), "hormone_gain"),
        (dict(hormone_gain=math.nan), "hormone_gain"),
        (dict(hormone_rise_time=-0.1), "hormone_rise_time"),
        (dict(hormone_fall_time=0.0), "hormone_fall_time"),
    ],
)
def test_invalid_emotion_config_raises(changes, field):
    with pytest.raises(ValueError, match=field) as err:
        EmotionConfig(**changes)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize(
    "field",
    [f.name for f in dataclasses.fields(SensationConfig)],
)
@pytest.mark.parametrize("value", [-1.0, 0.0, math.nan, math.inf])
def test_invalid_sensation_config_raises(field, value):
    with pytest.raises(ValueError, match=field):
        SensationConfig(**{field: value})


def test_invalid_body_ranges_and_dt_raise():
    good = dataclasses.asdict(RANGES)
    with pytest.raises(ValueError, match="light_bright"):
        BodyRanges(**{**good, "light_bright": 600.0})
    with pytest.raises(ValueError, match="ir_max"):
        BodyRanges(**{**good, "ir_max": 0.0})
    with pytest.raises(ValueError, match="full_speed"):
        BodyRanges(**{**good, "full_speed": math.nan})
    with pytest.raises(ValueError, match="dt"):
        EmotionModel([EmotionConfig()], -0.02)
    with pytest.raises(ValueError, match="dt"):
        Sensations([SensationConfig()], [RANGES], 0.0)


def test_table_shows_every_emotion_and_feeling():
    table = EmotionConfig().to_table()
    header, *rows = table.splitlines()
    assert header.split() == [*SENSATIONS, "bias"]
    assert [r.split()[0] for r in rows] == list(EMOTIONS)
    fear = rows[FEAR].split()[1:]
    assert fear[PAIN] == "+1.70" and fear[-1] == "-0.20"


def test_save_load_round_trip(tmp_path):
    deps = [list(r) for r in EmotionConfig().dependencies]
    deps[ANGER][SENSATIONS.index("restlessness")] = 0.9
    cfg = EmotionConfig(dependencies=tuple(map(tuple, deps)), hormone_gain=0.25)
    path = tmp_path / "emotions.json"
    cfg.save(path)
    assert EmotionConfig.load(path) == cfg
    # A user edits one named cell by hand.
    data = json.loads(path.read_text())
    data["dependencies"]["fear"]["proximity"] = 0.5
    path.write_text(json.dumps(data))
    edited = EmotionConfig.load(path)
    assert edited.dependencies[FEAR][SENSATIONS.index("proximity")] == 0.5
    # Fields left out keep their defaults.
    path.write_text('{"hormone_fall_time": 2.0}')
    assert EmotionConfig.load(path) == EmotionConfig(hormone_fall_time=2.0)


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        ('{"hormone_gain": 0.3,', "not valid JSON"),
        ("[0.3, 4.0]", "JSON object"),
        ('{"hormone_gian": 0.3}', "hormone_gian"),
        ('{"hormone_gain": "high"}', "hormone_gain"),
        ('{"hormone_rise_time": -1}', "hormone_rise_time"),
        ('{"biases": {"happiness": 0.5}}', "biases"),
        ('{"dependencies": {"happiness": {}, "sadness": {}, "fear": {}, "anger": {}}}', "happi"),
        ('{"activation_threshold": NaN}', "activation_threshold"),
    ],
)
def test_malformed_file_gives_one_line_error(tmp_path, text, problem):
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(ValueError) as err:
        EmotionConfig.load(path)
    message = str(err.value)
    assert str(path) in message and problem in message and "\n" not in message


# Sensations


def test_sensations_map_body_ranges():
    sensations = OneSensations(SensationConfig(), RANGES, DT)
    s = sensations.update(
        _obs(x=0.0, energy=0.25, speed=0.0, eating=0.04, odour=0.3, light=275.0, ir=511.5)
    )
    assert s.dtype == np.float64 and s.shape == (len(SENSATIONS),)
    expected = dict(hunger=0.75, eating=0.5, smell=0.3, warmth=0.5, proximity=0.5)
    for name, value in expected.items():
        assert s[SENSATIONS.index(name)] == pytest.approx(value)
    s = sensations.update(_obs(x=0.0, energy=1.2, eating=0.2, light=20.0, ir=1023.0))
    assert np.all((s >= 0.0) & (s <= 1.0))
    assert s[SENSATIONS.index("warmth")] == 1.0 and s[SENSATIONS.index("hunger")] == 0.0


def test_pain_saturates_with_force_and_decays_with_its_time_constant():
    cfg = SensationConfig()
    sensations = OneSensations(cfg, RANGES, DT)
    peak = sensations.update(_obs(x=0.0, force=0.5))[PAIN]
    assert peak == pytest.approx(1.0 - math.exp(-0.5 / cfg.pain_force_scale))
    assert 0.99 < sensations.update(_obs(x=0.0, force=50.0))[PAIN] <= 1.0
    sensations.reset()
    sensations.update(_obs(x=0.0, force=0.5))
    for _ in range(round(cfg.pain_decay_time / DT)):
        pain = sensations.update(_obs(x=0.0))[PAIN]
    assert pain == pytest.approx(peak * math.exp(-1.0))


def test_restlessness_needs_a_whole_still_window():
    cfg = SensationConfig()
    sensations = OneSensations(cfg, RANGES, DT)
    restless = SENSATIONS.index("restlessness")
    # Wiggling 4 mm back and forth is staying in place.
    wiggle = [0.004 * (k % 2) for k in range(round(7.0 / DT))]
    values = [sensations.update(_obs(x=x, speed=2.0))[restless] for x in wiggle]
    window = round(cfg.stillness_window / DT)
    assert max(values[:window]) == 0.0
    assert values[-1] == pytest.approx(cfg.restlessness_growth_rate * 5.0, abs=0.01)
    # Leaving the stillness radius makes it fall.
    moved = sensations.update(_obs(x=0.011, speed=2.0))[restless]
    assert moved < values[-1]


def test_temperature_lags_motor_usage():
    cfg = SensationConfig()
    sensations = OneSensations(cfg, RANGES, DT)
    temperature = SENSATIONS.index("temperature")
    for k in range(round(cfg.temperature_time_constant / DT)):
        value = sensations.update(_obs(x=0.1 * k, speed=-10.0))[temperature]
    assert value == pytest.approx(1.0 - math.exp(-1.0))


# Batches


def test_each_robot_of_a_batch_follows_its_own_config():
    """Robots with different tables, thresholds and hormones share one EmotionModel step;
    each gets, bit for bit, the states it gets alone."""
    configs = [
        EmotionConfig(),
        EmotionConfig(hormone_gain=0.0),
        EmotionConfig(selection_threshold=0.7, hormone_fall_time=1.0),
        EmotionConfig(biases=(0.3, -0.2, -0.2, -0.1)),
    ]
    rng = np.random.default_rng(2)
    walk = np.clip(np.cumsum(rng.normal(0.0, 0.05, size=(400, 4, len(SENSATIONS))), 0), 0, 1)
    batch = EmotionModel(configs, DT)
    alone = [OneEmotions(cfg, DT) for cfg in configs]
    for s in walk:
        together = batch.step(s)
        for b, model in enumerate(alone):
            single = model.step(s[b])
            assert np.array_equal(together.feelings[b], single.feelings)
            assert np.array_equal(together.intensities[b], single.intensities)
            assert together.dominant[b] == single.dominant and together.reward[b] == single.reward


def test_each_robot_of_a_batch_senses_with_its_own_config():
    configs = [SensationConfig(), SensationConfig(pain_decay_time=0.1, stillness_distance=0.02)]
    batch = Sensations(configs, [RANGES, RANGES], DT)
    alone = [OneSensations(cfg, RANGES, DT) for cfg in configs]
    for k in range(round(6.0 / DT)):
        single = [_obs(x=0.003 * (k % 5), force=0.4 * (k % 97 == 0)) for _ in configs]
        joined = {key: np.concatenate([o[key] for o in single]) for key in single[0]}
        together = batch.update(joined)
        for b, sensations in enumerate(alone):
            assert np.array_equal(together[b], sensations.update(single[b]))
