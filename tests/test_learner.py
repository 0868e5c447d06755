"""Tests of the Q-learning associative memory and the Boltzmann-Gibbs behaviour selector.

Most tests train one robot's learner (`One`: a batch of one, read back as one robot); the
last ones check that the robots of a batch learn as they would alone, and that the same
code trains on torch tensors.
"""

import dataclasses

import numpy as np
import pytest
import torch

from emorl.mind.learner import (
    PARAM_NAMES,
    LearnerConfig,
    QLearner,
    boltzmann_probabilities,
    learner_random,
)

# A small deterministic MDP: 3 states seen through 8 feature values in [0, 1] (like feelings),
# 3 actions. NEXT[s, a] is the state reached, REWARD[s, a] the reward; within each state the
# optimal values differ by at least 0.3, so their order is well defined.
N_STATES, N_ACTIONS, N_FEATURES = 3, 3, 8
NEXT = np.array([[1, 2, 0], [2, 0, 1], [0, 1, 2]])
REWARD = np.array([[0.0, -0.5, 1.0], [1.0, 0.0, -1.0], [-0.5, 0.5, 0.0]])
FEATURES = np.random.default_rng(123).uniform(0.0, 1.0, size=(N_STATES, N_FEATURES))


class One:
    """The learner of one robot: every call a batch of one."""

    def __init__(self, n_inputs, n_actions, cfg, seed, xp=None):
        extra = {} if xp is None else {"xp": xp}
        self.batch = QLearner([cfg], n_inputs, n_actions, learner_random([seed]), **extra)
        self.w1 = self.batch.w1
        self.xp = self.batch.xp

    def _on(self, *arrays):
        """numpy arguments as arrays of the learner's namespace."""
        return [self.xp.asarray(np.asarray(a)) for a in arrays]

    def values(self, x):
        return np.asarray(self.batch.values(*self._on([0], np.asarray(x)[None])))[0]

    def _experience(self, x, action, reward, y, seconds):
        return self._on([0], np.asarray(x)[None], [action], [reward], np.asarray(y)[None],
                        [seconds])  # fmt: skip

    def update(self, x, action, reward, y, seconds=0.0):
        return float(self.batch.update(*self._experience(x, action, reward, y, seconds))[0])

    def learn(self, x, action, reward, y, seconds):
        return float(self.batch.learn(*self._experience(x, action, reward, y, seconds))[0])

    def backup(self, reward, next_value, seconds):
        args = self._on([reward], [next_value], [seconds])
        return float(self.batch.backup(*self._on([0]), *args)[0])

    def select(self, q, rng):
        args = self._on([0], np.asarray(q)[None], rng.random(1))
        return int(self.batch.select(*args)[0])

    def state_dict(self):
        return {name: value[0] for name, value in self.batch.state_dict().items()}

    def load_state_dict(self, state):
        self.batch.load_state_dict({name: value[None] for name, value in state.items()})


def optimal_q(discount: float) -> np.ndarray:
    """Q* of the MDP above by value iteration (contraction: 1000 sweeps is exact to 1e-12)."""
    q = np.zeros((N_STATES, N_ACTIONS))
    for _ in range(1000):
        q = REWARD + discount * q.max(axis=1)[NEXT]
    return q


def train(learner: QLearner, n_updates: int, seed: int) -> None:
    """Q-learning from uniformly random state-action pairs (Q-learning is off-policy)."""
    rng = np.random.default_rng(seed)
    for _ in range(n_updates):
        s, a = rng.integers(N_STATES), rng.integers(N_ACTIONS)
        learner.update(FEATURES[s], int(a), float(REWARD[s, a]), FEATURES[NEXT[s, a]])


@pytest.mark.parametrize("float_bits", [64, 32])
def test_q_values_converge_to_value_iteration(float_bits):
    cfg = LearnerConfig(float_bits=float_bits)
    learner = One(N_FEATURES, N_ACTIONS, cfg, seed=0)
    train(learner, n_updates=4000, seed=1)

    q_star = optimal_q(cfg.discount)
    q_hat = np.stack([learner.values(FEATURES[s]) for s in range(N_STATES)])
    np.testing.assert_array_equal(np.argsort(q_hat, axis=1), np.argsort(q_star, axis=1))
    np.testing.assert_allclose(q_hat, q_star, atol=0.1)


DURATION = np.array([[1.0, 4.0, 2.0], [8.0, 1.0, 3.0], [2.0, 6.0, 1.0]])
"""Seconds each (state, action) of the MDP above takes, for the semi-Markov discount."""


def test_semi_markov_q_values_converge_to_their_value_iteration():
    cfg = LearnerConfig(discount_seconds=3.0)
    learner = One(N_FEATURES, N_ACTIONS, cfg, seed=0)
    rng = np.random.default_rng(1)
    for _ in range(4000):
        s, a = rng.integers(N_STATES), rng.integers(N_ACTIONS)
        learner.update(
            FEATURES[s], int(a), float(REWARD[s, a]), FEATURES[NEXT[s, a]], DURATION[s, a]
        )
    g = cfg.discount ** (DURATION / cfg.discount_seconds)
    q_star = np.zeros((N_STATES, N_ACTIONS))
    for _ in range(2000):
        q_star = REWARD * (1.0 - g) / (1.0 - cfg.discount) + g * q_star.max(axis=1)[NEXT]
    q_hat = np.stack([learner.values(FEATURES[s]) for s in range(N_STATES)])
    np.testing.assert_array_equal(np.argsort(q_hat, axis=1), np.argsort(q_star, axis=1))
    np.testing.assert_allclose(q_hat, q_star, atol=0.15)
    # Durations matter: the per-decision values of the same MDP are ordered differently.
    assert not np.array_equal(np.argsort(q_star, axis=1), np.argsort(optimal_q(0.9), axis=1))


def test_semi_markov_backup_is_the_papers_for_one_time_unit_and_scales_with_time():
    paper = One(N_FEATURES, N_ACTIONS, LearnerConfig(), seed=0)
    timed = One(N_FEATURES, N_ACTIONS, LearnerConfig(discount_seconds=4.0), seed=0)
    assert paper.backup(0.5, 2.0, seconds=123.0) == 0.5 + 0.9 * 2.0  # per decision
    assert timed.backup(0.5, 2.0, seconds=4.0) == pytest.approx(0.5 + 0.9 * 2.0, abs=1e-12)
    # Twice as long: discounted twice, and the reward counts for both time units.
    assert timed.backup(0.5, 2.0, seconds=8.0) == pytest.approx(
        0.5 * (1.0 + 0.9) + 0.9**2 * 2.0, abs=1e-12
    )
    # A constant reward r is worth r / (1 - gamma) whatever the durations.
    assert timed.backup(0.3, 3.0, seconds=1.7) == pytest.approx(3.0, abs=1e-12)


def test_a_timed_learner_refuses_an_experience_without_its_duration():
    timed = One(N_FEATURES, N_ACTIONS, LearnerConfig(discount_seconds=4.0), seed=0)
    before = timed.state_dict()
    for seconds in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="duration"):
            timed.update(FEATURES[0], 0, 0.5, FEATURES[1], seconds)
    for name, value in timed.state_dict().items():
        assert np.array_equal(value, before[name]), name  # nothing was learned


def test_replay_backs_up_each_experience_with_its_own_duration():
    cfg = LearnerConfig(discount_seconds=4.0, replay_rate=1.0)
    replayed = One(N_FEATURES, N_ACTIONS, cfg, seed=0)
    by_hand = One(N_FEATURES, N_ACTIONS, cfg, seed=0)
    x, y = FEATURES[0], FEATURES[1]
    # One experience of 8 s: learned once, then replayed 8 times (1 replay per second).
    replayed.learn(x, 2, 0.5, y, seconds=8.0)
    for _ in range(9):
        by_hand.update(x, 2, 0.5, y, seconds=8.0)
    for name, value in replayed.state_dict().items():
        assert np.array_equal(value, by_hand.state_dict()[name]), name


def test_untried_behaviours_keep_their_initial_value():
    """With values starting at the largest return, a behaviour never chosen stays worth
    trying, whatever the tried ones turn out to be worth."""
    learner = One(N_FEATURES, N_ACTIONS, LearnerConfig(initial_value=10.0), seed=0)
    start = np.stack([learner.values(FEATURES[s]) for s in range(N_STATES)])
    assert np.all(np.abs(start - 10.0) < 2.0), start
    for _ in range(300):
        learner.update(FEATURES[0], 0, 0.5, FEATURES[0])  # only behaviour 0 is ever tried
    now = learner.values(FEATURES[0])
    # Its value is its backup: 0.5 + 0.9 * the best next value, an untried one's.
    assert now[0] == pytest.approx(0.5 + 0.9 * now[1:].max(), abs=0.1)
    np.testing.assert_array_equal(now[1:], start[0, 1:])


def test_td_error_is_target_minus_prediction_and_shrinks():
    cfg = LearnerConfig(updates_per_decision=3)
    learner = One(N_FEATURES, N_ACTIONS, cfg, seed=0)
    x, y, a, r = FEATURES[0], FEATURES[1], 2, 0.7
    target = r + cfg.discount * learner.values(y).max()
    prediction = learner.values(x)[a]
    td = learner.update(x, a, r, y)
    assert td == pytest.approx(target - prediction, abs=1e-12)
    # The target is fixed before learning, so the error left against it must be smaller.
    assert abs(target - learner.values(x)[a]) < abs(td)


def test_update_is_one_sgd_step_on_the_squared_td_error():
    cfg = LearnerConfig()
    learner = One(N_FEATURES, N_ACTIONS, cfg, seed=3)
    x, y, a, r = FEATURES[2], FEATURES[0], 1, -0.4
    before = learner.state_dict()

    # Independent reference: torch's autograd on the explicit loss 0.5 * (Q_a(x) - target)^2.
    w1, b1, w2, b2 = (
        torch.tensor(before[k][a], requires_grad=True) for k in ("w1", "b1", "w2", "b2")
    )
    xt = torch.from_numpy(x)
    target = r + cfg.discount * learner.values(y).max()
    q = torch.tanh(w1 @ xt + b1) @ w2 + b2
    (0.5 * (q - target) ** 2).backward()

    learner.update(x, a, r, y)
    after = learner.state_dict()
    for name, p in zip(("w1", "b1", "w2", "b2"), (w1, b1, w2, b2), strict=True):
        expected = (p.detach() - cfg.learning_rate * p.grad).numpy()
        np.testing.assert_allclose(after[name][a], expected, rtol=0.0, atol=1e-12)


def test_only_the_chosen_network_changes():
    learner = One(N_FEATURES, N_ACTIONS, LearnerConfig(), seed=0)
    before = learner.state_dict()
    learner.update(FEATURES[0], 1, 1.0, FEATURES[1])
    after = learner.state_dict()
    for name in before:
        assert not np.array_equal(before[name][1], after[name][1]), name
        for other in (0, 2):
            assert np.array_equal(before[name][other], after[name][other]), (name, other)


def test_same_seed_is_bit_identical_and_different_seed_differs():
    cfg = LearnerConfig()
    a = One(N_FEATURES, N_ACTIONS, cfg, seed=7)
    b = One(N_FEATURES, N_ACTIONS, cfg, seed=7)
    c = One(N_FEATURES, N_ACTIONS, cfg, seed=8)
    assert not np.array_equal(a.state_dict()["w1"], c.state_dict()["w1"])

    train(a, n_updates=200, seed=5)
    train(b, n_updates=200, seed=5)
    for name, value in a.state_dict().items():
        assert np.array_equal(value, b.state_dict()[name]), name
    for s in range(N_STATES):
        np.testing.assert_array_equal(a.values(FEATURES[s]), b.values(FEATURES[s]))


def test_state_dict_round_trip():
    cfg = LearnerConfig()
    trained = One(N_FEATURES, N_ACTIONS, cfg, seed=0)
    train(trained, n_updates=100, seed=2)
    fresh = One(N_FEATURES, N_ACTIONS, cfg, seed=1)
    fresh.load_state_dict(trained.state_dict())
    np.testing.assert_array_equal(fresh.values(FEATURES[0]), trained.values(FEATURES[0]))
    # Updates after loading must reach the loaded networks (the per-network views stay tied).
    train(trained, n_updates=10, seed=3)
    train(fresh, n_updates=10, seed=3)
    np.testing.assert_array_equal(fresh.values(FEATURES[1]), trained.values(FEATURES[1]))

    wrong = One(N_FEATURES + 1, N_ACTIONS, cfg, seed=0).state_dict()
    with pytest.raises(ValueError, match="w1"):
        fresh.load_state_dict(wrong)


def test_torch_threads_is_applied_to_a_learner_on_torch():
    import array_api_compat.torch as xp

    previous = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        One(N_FEATURES, N_ACTIONS, LearnerConfig(torch_threads=1), seed=0, xp=xp)
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(previous)


def test_boltzmann_frequencies_match_softmax():
    learner = One(N_FEATURES, N_ACTIONS, LearnerConfig(temperature=0.1), seed=0)
    q = np.array([0.0, 0.1, 0.25])
    p = np.exp(q / 0.1) / np.exp(q / 0.1).sum()
    rng = np.random.default_rng(0)
    n = 20_000
    counts = np.bincount([learner.select(q, rng) for _ in range(n)], minlength=len(q))
    chi2 = float((((counts - n * p) ** 2) / (n * p)).sum())
    assert chi2 < 13.8  # chi-square, 2 degrees of freedom, p = 0.001


def test_lower_temperature_is_greedier():
    q = np.array([0.0, 0.1, 0.25])
    hot = One(N_FEATURES, N_ACTIONS, LearnerConfig(temperature=0.2), seed=0)
    cold = One(N_FEATURES, N_ACTIONS, LearnerConfig(temperature=0.02), seed=0)
    rng = np.random.default_rng(1)
    hot_best = np.mean([hot.select(q, rng) == 2 for _ in range(2000)])
    cold_best = np.mean([cold.select(q, rng) == 2 for _ in range(2000)])
    assert cold_best > 0.99
    assert cold_best > hot_best + 0.2


def test_boltzmann_is_stable_for_extreme_values():
    p = boltzmann_probabilities(np.array([1e4, -1e4, 1e4 - 1.0]), temperature=0.01)
    assert np.all(np.isfinite(p))
    np.testing.assert_allclose(p, [1.0, 0.0, 0.0], atol=1e-12)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("hidden_units", 0),
        ("hidden_units", 2.5),
        ("learning_rate", 0.0),
        ("learning_rate", float("nan")),
        ("discount", 1.0),
        ("discount", -0.1),
        ("discount_seconds", -1.0),
        ("discount_seconds", float("inf")),
        ("temperature", 0.0),
        ("temperature", float("inf")),
        ("updates_per_decision", 0),
        ("init_scale", -1.0),
        ("initial_value", float("nan")),
        ("torch_threads", -1),
        ("float_bits", 16),
        ("float_bits", 32.0),
    ],
)
def test_invalid_config_names_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        dataclasses.replace(LearnerConfig(), **{field: value})


def test_invalid_inputs_are_refused():
    learner = One(N_FEATURES, N_ACTIONS, LearnerConfig(), seed=0)
    with pytest.raises(ValueError, match="shape"):
        learner.values(np.zeros(N_FEATURES + 1))
    with pytest.raises(ValueError, match="action"):
        learner.update(FEATURES[0], N_ACTIONS, 0.0, FEATURES[1])
    with pytest.raises(ValueError, match="reward"):
        learner.update(FEATURES[0], 0, float("nan"), FEATURES[1])
    with pytest.raises(ValueError, match="n_actions"):
        One(N_FEATURES, 0, LearnerConfig(), seed=0)


# Batches


@pytest.mark.parametrize("float_bits", [64, 32])
def test_robots_of_a_batch_learn_as_they_would_alone(float_bits):
    """Robots with different learning rates, discounts and replay rates, deciding at
    different steps, each end with the weights they reach alone, bit for bit."""
    configs = [
        LearnerConfig(float_bits=float_bits),
        LearnerConfig(learning_rate=0.05, replay_rate=5.0, float_bits=float_bits),
        LearnerConfig(discount_seconds=10.0, initial_value=10.0, float_bits=float_bits),
    ]
    seeds = [3, 4, 5]
    together = QLearner(configs, N_FEATURES, N_ACTIONS, learner_random(seeds))
    alone = [
        One(N_FEATURES, N_ACTIONS, cfg, seed) for cfg, seed in zip(configs, seeds, strict=True)
    ]
    rng = np.random.default_rng(4)
    for _ in range(100):
        deciding = np.flatnonzero(rng.random(3) < 0.6)
        if not deciding.size:
            continue
        s, a = (
            rng.integers(N_STATES, size=len(deciding)),
            rng.integers(N_ACTIONS, size=len(deciding)),
        )
        seconds = rng.uniform(0.5, 5.0, len(deciding))
        td = together.learn(deciding, FEATURES[s], a, REWARD[s, a], FEATURES[NEXT[s, a]], seconds)
        for k, b in enumerate(deciding):
            one = alone[b].learn(FEATURES[s[k]], int(a[k]), float(REWARD[s[k], a[k]]),
                                 FEATURES[NEXT[s[k], a[k]]], float(seconds[k]))  # fmt: skip
            assert td[k] == one
    for b, one in enumerate(alone):
        for name, value in one.state_dict().items():
            assert np.array_equal(together.state_dict()[name][b], value), (b, name)


@pytest.mark.parametrize(("float_bits", "atol"), [(64, 1e-9), (32, 1e-5)])
def test_the_same_learner_trains_on_torch_tensors(float_bits, atol):
    """The networks are written against the array API: on torch they learn the same values
    (to rounding: torch's tanh and numpy's may differ in the last bit)."""
    import array_api_compat.torch as xp

    cfg = LearnerConfig(float_bits=float_bits)
    on_numpy = One(N_FEATURES, N_ACTIONS, cfg, seed=0)
    on_torch = One(N_FEATURES, N_ACTIONS, cfg, seed=0, xp=xp)
    assert isinstance(on_torch.w1, torch.Tensor)
    assert on_torch.w1.dtype == getattr(torch, f"float{float_bits}")
    train(on_numpy, n_updates=500, seed=1)
    train(on_torch, n_updates=500, seed=1)
    for s in range(N_STATES):
        np.testing.assert_allclose(on_torch.values(FEATURES[s]), on_numpy.values(FEATURES[s]),
                                   rtol=0.0, atol=atol)  # fmt: skip


# Precision


def test_a_float32_learner_holds_half_the_memory_and_learns_float64s_values():
    """float32 networks and replay memory: half the bytes, the same initial weights to
    float32's rounding, the same replay draws, and values that stay within 1e-4 of
    float64's through 2000 experiences with their replays (the values handed out are
    float64 whatever the precision)."""
    configs = {bits: LearnerConfig(float_bits=bits) for bits in (64, 32)}
    learners = {
        bits: QLearner([cfg] * 2, N_FEATURES, N_ACTIONS, learner_random([7, 8]))
        for bits, cfg in configs.items()
    }
    wide, narrow = learners[64], learners[32]
    arrays = {
        bits: {k: v for k, v in vars(learner).items() if isinstance(v, np.ndarray)}
        for bits, learner in learners.items()
    }
    for name in ("w1", "b1", "w2", "b2", "_replay_x", "_replay_y", "_replay_r", "_replay_s"):
        assert arrays[32][name].dtype == np.float32, name
        assert arrays[32][name].nbytes * 2 == arrays[64][name].nbytes, name
    for name in PARAM_NAMES:
        assert np.array_equal(arrays[32][name], arrays[64][name].astype(np.float32)), name
    size = {bits: sum(v.nbytes for v in a.values()) for bits, a in arrays.items()}
    assert size[32] < 0.55 * size[64]

    rng = np.random.default_rng(9)
    robots = np.arange(2)
    for _ in range(2000):
        s, a = rng.integers(N_STATES, size=2), rng.integers(N_ACTIONS, size=2)
        seconds = rng.uniform(0.5, 5.0, 2)
        experience = (robots, FEATURES[s], a, REWARD[s, a], FEATURES[NEXT[s, a]], seconds)
        td = {bits: learner.learn(*experience) for bits, learner in learners.items()}
        assert td[32].dtype == np.float64
        np.testing.assert_allclose(td[32], td[64], rtol=0.0, atol=1e-4)
    assert np.array_equal(narrow._replay_n, wide._replay_n)
    assert np.array_equal(narrow._replay_due, wide._replay_due)
    for s in range(N_STATES):
        x = np.stack([FEATURES[s]] * 2)
        q = {bits: learner.values(robots, x) for bits, learner in learners.items()}
        assert q[32].dtype == np.float64
        np.testing.assert_allclose(q[32], q[64], rtol=0.0, atol=1e-4)
        assert not np.array_equal(q[32], q[64])  # float32 really ran
