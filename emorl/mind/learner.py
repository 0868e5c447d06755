"""Associative memory and behaviour selection: Lin (1992) style Q-learning over behaviours.

The paper's adaptive controller has two modules (Gadanho & Hallam 1998, "The Adaptive
Controller"):

- Associative memory: one feed-forward network per behaviour maps the robot's feelings to the
  expected value of that behaviour, trained by back-propagation toward
  util(x, a) = R + gamma * eval(y), with eval(y) = max_b Q_b(y) and gamma = 0.9.
- Behaviour selection: a stochastic choice from the Boltzmann-Gibbs distribution over the values.

Learning never stops: there is no learning phase and no performing phase, so there is no
exploration schedule either. The per-behaviour networks are stored stacked (W1 has shape
(A, H, I)) so that evaluating all of them at a decision is one small batched forward pass, while
each update still back-propagates through, and changes, only the chosen behaviour's network.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

DTYPE = torch.float64
"""Float64 costs nothing at this size and makes float32 rounding no source of run-to-run drift."""

PARAM_NAMES = ("w1", "b1", "w2", "b2")
"""Names of the stacked parameter tensors, in the order used by state_dict()."""


@dataclass(frozen=True)
class LearnerConfig:
    """Hyper-parameters of the Q-learning associative memory and the Boltzmann selector."""

    hidden_units: int = 10
    """Hidden units in each behaviour's network (tanh: zero-centred, so plain SGD learns
    faster than with a logistic unit). The paper only says its networks are small; about 10
    (SPEC 5.4) is enough for a smooth value surface over 8 feelings and cheap to evaluate."""

    learning_rate: float = 0.1
    """Plain SGD step size, one experience at a time, as in Lin (1992) back-propagation. Not
    given in the paper. With 8 inputs in [0, 1] and rewards in [-1, 1] (|Q| up to 10), 0.1
    was measured to be the fastest stable choice: on the 3-state test problem it fits Q* in
    a few thousand updates, 0.3 diverged for 2 of 3 seeds, and 0.01 was still off by ~1
    after 4000 updates."""

    discount: float = 0.9
    """Discount factor gamma in util(x, a) = R + gamma * max_b Q_b(y). Sourced: the paper sets
    it to the constant 0.9."""

    discount_seconds: float = 0.0
    """0: the discount applies once per decision, as the paper says. > 0: semi-Markov
    (Lin 1993's rule for multi-step actions): a behaviour that ran d seconds is discounted
    by discount ** (d / discount_seconds), and its mean reward weighted by (1 - that) /
    (1 - discount), so a behaviour of exactly discount_seconds gets the paper's backup,
    longer ones count for more, and Q keeps the scale reward / (1 - discount). Not the
    paper's method: a way to set the learner's horizon in simulated time."""

    temperature: float = 0.3
    """Boltzmann-Gibbs temperature, in units of Q. Not given in the paper. Q values reach a
    few units (rewards in [-1, 1] summed with discount 0.9), and at 0.1 the learner settled
    on one behaviour within minutes and stopped exploring (9-12 deaths an hour, worse than
    random); 0.3 keeps a 0.3 lead at e : 1 odds, so it still tries the others."""

    updates_per_decision: int = 1
    """SGD steps taken on each experience (same target each step). One step per experience
    is Lin's on-line regime; more squeezes more out of rare behaviour-level decisions."""

    init_scale: float = 1.0
    """Initial weights are uniform in +-init_scale / sqrt(fan_in) (torch's nn.Linear default
    at 1.0), so initial Q values are small and roughly equal and early selection is near
    uniform."""

    initial_value: float = 0.0
    """Added to every network's output bias at the start: the value an untried behaviour
    starts from. Rewards lie in [-1, 1], so returns lie within +-1 / (1 - discount). At 0
    (the paper gives no value) a behaviour that the first decisions happen not to try can
    be left behind for good: the tried ones rise toward the happy returns (~+10), and at
    temperature 0.3 one ~10 below is never chosen again (seen in 4 of 20 half-hour runs
    with discount_seconds=10: they never sought light and starved like wall following).
    The largest return, 1 / (1 - discount), makes each behaviour tried until its value is
    learned."""

    replay_size: int = 2000
    """Experiences kept for replay (the most recent ones). Lin (1992), whose Q-learning the
    paper follows, replays past experiences: a robot makes only a few hundred decisions an
    hour, far too few for a network to learn from each once. 0 turns replay off."""

    replay_rate: float = 2.0
    """Past experiences replayed per simulated second (one SGD step each, drawn uniformly
    from the buffer with the run's rng). Tied to simulated time, not to decisions, so every
    condition (a decision each step or every few seconds) gets the same replay and the
    same compute: about 10 replays per behaviour-level decision."""

    torch_threads: int = 1
    """Threads torch may use (set once, process wide, when a learner is built). One thread
    per run, because these networks are far too small to gain from more and parallel sweeps
    then scale with cores; 0 leaves torch's default."""

    def __post_init__(self) -> None:
        _check_int("hidden_units", self.hidden_units, minimum=1)
        _check_positive("learning_rate", self.learning_rate)
        if not (math.isfinite(self.discount) and 0.0 <= self.discount < 1.0):
            raise ValueError(f"discount must be in [0, 1), got {self.discount!r}")
        if not (math.isfinite(self.discount_seconds) and self.discount_seconds >= 0.0):
            raise ValueError(
                f"discount_seconds must be a finite number >= 0, got {self.discount_seconds!r}"
            )
        _check_positive("temperature", self.temperature)
        _check_int("updates_per_decision", self.updates_per_decision, minimum=1)
        _check_positive("init_scale", self.init_scale)
        if not math.isfinite(self.initial_value):
            raise ValueError(f"initial_value must be a finite number, got {self.initial_value!r}")
        _check_int("replay_size", self.replay_size, minimum=0)
        if not (math.isfinite(self.replay_rate) and self.replay_rate >= 0.0):
            raise ValueError(f"replay_rate must be a finite number >= 0, got {self.replay_rate!r}")
        _check_int("torch_threads", self.torch_threads, minimum=0)


def _check_int(name: str, value: int, minimum: int) -> None:
    """Raise a one-line ValueError unless value is an int >= minimum."""
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")


def _check_positive(name: str, value: float) -> None:
    """Raise a one-line ValueError unless value is a finite number > 0."""
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


def boltzmann_probabilities(q: np.ndarray, temperature: float) -> np.ndarray:
    """Boltzmann-Gibbs probabilities exp(q / T) / sum exp(q / T), shifted by max(q) so that
    large values or small temperatures cannot overflow."""
    z = (np.asarray(q, dtype=np.float64) - np.max(q)) / temperature
    p = np.exp(z)
    return p / p.sum()


class QLearner:
    """One small feed-forward Q network per behaviour, learned by Q-learning with back-prop."""

    def __init__(self, n_inputs: int, n_actions: int, cfg: LearnerConfig, seed: int) -> None:
        _check_int("n_inputs", n_inputs, minimum=1)
        _check_int("n_actions", n_actions, minimum=1)
        self.n_inputs = n_inputs
        self.n_actions = n_actions
        self.cfg = cfg
        if cfg.torch_threads > 0:
            torch.set_num_threads(cfg.torch_threads)

        # All initial weights come from this generator, so a seed fixes the learner bit for bit.
        gen = torch.Generator().manual_seed(seed)
        hidden = cfg.hidden_units

        def uniform(shape: tuple[int, ...], fan_in: int) -> torch.Tensor:
            bound = cfg.init_scale / math.sqrt(fan_in)
            u = torch.rand(shape, generator=gen, dtype=DTYPE)
            return (2.0 * u - 1.0) * bound

        # Network a is (w1[a], b1[a], w2[a], b2[a]): inputs -> tanh hidden -> one linear output.
        self.w1 = uniform((n_actions, hidden, n_inputs), fan_in=n_inputs)
        self.b1 = uniform((n_actions, hidden), fan_in=n_inputs)
        self.w2 = uniform((n_actions, hidden), fan_in=hidden)
        self.b2 = uniform((n_actions,), fan_in=hidden) + cfg.initial_value
        # Network a's parameters as autograd leaves that share storage with the stacked tensors:
        # back-propagation through them, and SGD steps on them, reach network a and no other,
        # while values() runs on the stacked tensors without any autograd bookkeeping.
        self._nets = [
            [getattr(self, name)[a].detach().requires_grad_() for name in PARAM_NAMES]
            for a in range(n_actions)
        ]
        # The replay buffer: a ring of the most recent experiences (x, action, reward, y).
        size = cfg.replay_size
        self._replay_x = np.zeros((size, n_inputs))
        self._replay_y = np.zeros((size, n_inputs))
        self._replay_a = np.zeros(size, dtype=np.int64)
        self._replay_r = np.zeros(size)
        self._replay_s = np.zeros(size)
        self._replay_n = 0
        self._replay_due = 0.0

    def _as_input(self, x: np.ndarray) -> torch.Tensor:
        """Convert one state vector to a torch tensor, refusing the wrong shape."""
        t = torch.as_tensor(np.asarray(x, dtype=np.float64))
        if t.shape != (self.n_inputs,):
            raise ValueError(f"state must have shape ({self.n_inputs},), got {tuple(t.shape)}")
        return t

    def _q_all(self, x: torch.Tensor) -> torch.Tensor:
        """Q of every behaviour at x: all the per-behaviour networks in one batched pass."""
        h = torch.tanh(self.w1 @ x + self.b1)  # (A, H)
        return (h * self.w2).sum(dim=-1) + self.b2  # (A,)

    def values(self, x: np.ndarray) -> np.ndarray:
        """Q value of every behaviour for state x, as float64 numpy (used at each decision)."""
        with torch.no_grad():
            return self._q_all(self._as_input(x)).numpy()

    def select(self, q: np.ndarray, rng: np.random.Generator) -> int:
        """Sample a behaviour from the Boltzmann-Gibbs distribution over q, using the run's rng
        so that all randomness of a run comes from seeded generators."""
        cdf = np.cumsum(boltzmann_probabilities(q, self.cfg.temperature))
        index = int(np.searchsorted(cdf, rng.random() * cdf[-1], side="right"))
        return min(index, len(cdf) - 1)

    def learn(
        self,
        x: np.ndarray,
        action: int,
        reward: float,
        y: np.ndarray,
        rng: np.random.Generator,
        seconds: float,
    ) -> float:
        """Learn from a new experience that took `seconds`, then replay remembered ones.

        Replays accrue at `replay_rate` per simulated second. Returns the new experience's
        TD error before the update.
        """
        td_error = self.update(x, action, reward, y, seconds)
        size = self.cfg.replay_size
        if size == 0:
            return td_error
        slot = self._replay_n % size
        self._replay_x[slot], self._replay_y[slot] = x, y
        self._replay_a[slot], self._replay_r[slot] = action, reward
        self._replay_s[slot] = seconds
        self._replay_n += 1
        stored = min(self._replay_n, size)
        self._replay_due += self.cfg.replay_rate * seconds
        count = int(self._replay_due)
        self._replay_due -= count
        for i in rng.integers(stored, size=count):
            self.update(
                self._replay_x[i], int(self._replay_a[i]), float(self._replay_r[i]),
                self._replay_y[i], float(self._replay_s[i]),
            )  # fmt: skip
        return td_error

    def backup(self, reward: float, next_value: float, seconds: float) -> float:
        """The target util(x, a) of an experience: R + gamma * eval(y) per decision, or
        its semi-Markov form when `discount_seconds` is set (see LearnerConfig)."""
        gamma, tau = self.cfg.discount, self.cfg.discount_seconds
        if tau == 0.0:
            return reward + gamma * next_value
        g = gamma ** (seconds / tau)
        return reward * (1.0 - g) / (1.0 - gamma) + g * next_value

    def update(
        self, x: np.ndarray, action: int, reward: float, y: np.ndarray, seconds: float = 0.0
    ) -> float:
        """One Q-learning backup on the experience (x, action, reward, y) that took `seconds`.

        The target (`backup`) is fixed before learning; then network `action` alone takes
        `updates_per_decision` SGD steps on 0.5 * (Q_a(x) - target)^2. Returns the TD error
        target - Q_a(x) before the update.
        """
        if not 0 <= action < self.n_actions:
            raise ValueError(f"action must be in [0, {self.n_actions}), got {action!r}")
        if not math.isfinite(reward):
            raise ValueError(f"reward must be finite, got {reward!r}")
        if self.cfg.discount_seconds > 0.0 and not (math.isfinite(seconds) and seconds > 0.0):
            raise ValueError(
                f"seconds = {seconds!r}: with discount_seconds set, pass the experience's "
                f"duration (finite, > 0)"
            )
        xt = self._as_input(x)
        with torch.no_grad():
            target = self.backup(reward, self._q_all(self._as_input(y)).max(), seconds)

        net = self._nets[action]
        w1, b1, w2, b2 = net
        td_error = 0.0
        for step in range(self.cfg.updates_per_decision):
            q = torch.dot(torch.tanh(torch.addmv(b1, w1, xt)), w2) + b2
            error = q.detach() - target
            if step == 0:
                td_error = -float(error)
            # d/dtheta of 0.5 * (q - target)^2 is (q - target) * dq/dtheta: back-propagating q
            # with the error as its output gradient gives exactly the loss gradient, cheaper.
            grads = torch.autograd.grad(q, net, grad_outputs=error)
            with torch.no_grad():
                for p, g in zip(net, grads, strict=True):
                    p.add_(g, alpha=-self.cfg.learning_rate)
        return td_error

    def state_dict(self) -> dict[str, torch.Tensor]:
        """Copies of the stacked parameters, for saving a learner (torch.save-able)."""
        return {name: getattr(self, name).detach().clone() for name in PARAM_NAMES}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        """Restore parameters saved by state_dict(); shapes must match this learner."""
        for name in PARAM_NAMES:
            current = getattr(self, name)
            if name not in state:
                raise ValueError(f"state_dict is missing {name!r}")
            value = torch.as_tensor(state[name], dtype=DTYPE)
            if value.shape != current.shape:
                raise ValueError(
                    f"state_dict {name!r} has shape {tuple(value.shape)}, "
                    f"expected {tuple(current.shape)}"
                )
            with torch.no_grad():
                current.copy_(value)
