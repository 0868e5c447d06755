"""Associative memory and behaviour selection: Lin (1992) style Q-learning over behaviours.

The paper's adaptive controller has two modules (Gadanho & Hallam 1998, "The Adaptive
Controller"):

- Associative memory: one feed-forward network per behaviour maps the robot's feelings to the
  expected value of that behaviour, trained by back-propagation toward
  util(x, a) = R + gamma * eval(y), with eval(y) = max_b Q_b(y) and gamma = 0.9.
- Behaviour selection: a stochastic choice from the Boltzmann-Gibbs distribution over the values.

Learning never stops: there is no learning phase and no performing phase, so there is no
exploration schedule either.

`QLearner` holds B independent learners, one per robot of a batch: every robot's networks are
stacked (W1 has shape (B, A, H, I)), and the robots that decide at a control step are
evaluated and trained together, in one batched forward and backward pass. Each update
changes only the chosen behaviour's network of each robot.

The networks are written against the array API standard, with their gradient by hand (a
tanh layer and a linear output: four lines), so the same code trains on numpy arrays on
the CPU and on torch tensors on a GPU. On the CPU numpy is the faster of the two at these
sizes (a layer of one robot's networks costs 3 us in numpy, 8 us in torch). The layers are
elementwise products summed over the last axis, never matmul, bmm or einsum: those pick
kernels by shape, so a robot's numbers would change with the batch it is in.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from emorl.arrays import (
    NUMPY,
    Array,
    Random,
    move,
    namespace,
    per_robot,
    seed_streams,
    shared,
    to_numpy,
)

PARAM_NAMES = ("w1", "b1", "w2", "b2")
"""Names of the stacked parameter arrays, in the order used by state_dict()."""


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

    float_bits: int = 64
    """Precision of the networks, the replay memory and the learner's arithmetic: 64
    (float64) or 32 (float32). float32 halves the learner's memory (the replay memory of
    2000 experiences is 0.30 MB a robot in float64) and the memory traffic of its every
    operation, which is what bounds a large batch on a GPU; its numbers then differ from
    float64's past their seventh digit, so its runs are their own, not float64's
    (docs/engine.md says what that changes). Shared by a batch."""

    torch_threads: int = 1
    """Threads torch may use when the learner runs on torch tensors (set once, process
    wide). One thread per process, because these networks are far too small to gain from
    more and parallel sweeps then scale with cores; 0 leaves torch's default."""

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
        if isinstance(self.float_bits, bool) or not (
            isinstance(self.float_bits, int) and self.float_bits in FLOAT_DTYPES
        ):
            raise ValueError(f"float_bits must be 32 or 64, got {self.float_bits!r}")
        _check_int("torch_threads", self.torch_threads, minimum=0)
        if self.torch_threads > MAX_TORCH_THREADS:
            raise ValueError(
                f"torch_threads must be at most {MAX_TORCH_THREADS}, got {self.torch_threads!r}"
            )


FLOAT_DTYPES = {32: np.float32, 64: np.float64}
"""The learner's float dtype for each `float_bits`."""

WORKING_COPIES = 4
"""Copies of the weights alive at once while they are drawn and while they learn: the
uniform draws, the weights, their gradients and the temporaries of an update."""

MAX_TORCH_THREADS = 1024
"""Most threads the learner may ask of torch; far more than any CPU has cores (torch
crashes on absurd counts instead of refusing them)."""


def physical_memory() -> int:
    """Bytes of this machine's memory (0 where the platform does not say)."""
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, ValueError, OSError):
        return 0


def _check_memory(field: str, value: int, need: float, robots: int) -> None:
    """Refuse, in one line, a size whose arrays could never fit: allocating them would
    otherwise page for minutes before the machine gives up."""
    have = physical_memory()
    if have and need > have:
        raise MemoryError(
            f"{field} = {value}: the learner of {robots} robot(s) would need about"
            f" {need / 1e9:.0f} GB, more than this machine's {have / 1e9:.0f} GB; give less"
        )


def _check_int(name: str, value: int, minimum: int) -> None:
    """Raise a one-line ValueError unless value is an int >= minimum."""
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")


def _check_positive(name: str, value: float) -> None:
    """Raise a one-line ValueError unless value is a finite number > 0."""
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


def boltzmann_probabilities(q: Array, temperature) -> Array:
    """Boltzmann-Gibbs probabilities exp(q / T) / sum exp(q / T) over the last axis, shifted by
    max(q) so that large values or small temperatures cannot overflow."""
    xp = namespace(q) if hasattr(q, "shape") else NUMPY
    if xp is NUMPY:
        q = np.asarray(q, dtype=np.float64)
        z = (q - np.max(q, axis=-1, keepdims=True)) / np.asarray(temperature)[..., None]
        p = np.exp(z)
        return p / np.sum(p, axis=-1, keepdims=True)
    z = (q - xp.max(q, axis=-1, keepdims=True)) / temperature[..., None]
    p = xp.exp(z)
    return p / xp.sum(p, axis=-1, keepdims=True)


def forward(xp: Any, w1: Any, b1: Any, w2: Any, b2: Any, x: Any) -> tuple[Any, Any]:
    """The networks of k robots at their inputs x (k, I): (Q, hidden activations).

    Networks stacked (k, A, H, I) give Q of every behaviour (k, A); one each (k, H, I) gives
    (k,). Each is inputs -> tanh hidden layer -> one linear output.
    """
    x = xp.reshape(x, (x.shape[0], *([1] * (w1.ndim - 2)), x.shape[-1]))
    hidden = xp.tanh(xp.sum(w1 * x, axis=-1) + b1)
    return xp.sum(hidden * w2, axis=-1) + b2, hidden


class QLearner:
    """One small feed-forward Q network per behaviour for each of B robots (module docstring).

    Robot b learns with `configs[b]`; the fields that set array shapes (hidden units, replay
    size, updates per decision) are shared by the batch. Random numbers come from `random`,
    the robots' learner streams: the initial weights, then the replay draws. `xp` is the
    array namespace the learner runs on (numpy's, or torch's through array-api-compat, which
    `to` also gives); its arguments and results are arrays of that namespace.
    """

    def __init__(
        self,
        configs: Sequence[LearnerConfig],
        n_inputs: int,
        n_actions: int,
        random: Random,
        xp: Any = NUMPY,
    ) -> None:
        _check_int("n_inputs", n_inputs, minimum=1)
        _check_int("n_actions", n_actions, minimum=1)
        n = len(configs)
        self.n_inputs, self.n_actions, self.random = n_inputs, n_actions, random
        self.xp: Any = NUMPY
        self.device: Any = None
        hidden = shared(configs, "hidden_units")
        self.replay_size = shared(configs, "replay_size")
        self.updates_per_decision = shared(configs, "updates_per_decision")
        threads = shared(configs, "torch_threads")
        if threads > 0 and xp is not NUMPY and "torch" in xp.__name__:
            import torch

            torch.set_num_threads(threads)
        dtype = FLOAT_DTYPES[shared(configs, "float_bits")]
        self._float_name = np.dtype(dtype).name
        for name in ("learning_rate", "discount", "discount_seconds", "temperature"):
            setattr(self, name, per_robot(configs, name, dtype))
        # float64 at every precision: the replays due accrue exactly, so a float32 learner
        # draws the same replays from its stream as a float64 one.
        self.replay_rate = per_robot(configs, "replay_rate")

        # Initial weights uniform in +-init_scale / sqrt(fan_in), each robot from its stream.
        params = n * n_actions * (hidden * (n_inputs + 2) + 1)
        float_bytes = np.dtype(dtype).itemsize
        _check_memory("mind.learner.hidden_units", hidden, params * WORKING_COPIES * float_bytes, n)
        replay = n * max(self.replay_size, 1) * (2 * n_inputs + 3)
        _check_memory("mind.learner.replay_size", self.replay_size, replay * float_bytes, n)
        shapes = {
            "w1": ((n_actions, hidden, n_inputs), n_inputs),
            "b1": ((n_actions, hidden), n_inputs),
            "w2": ((n_actions, hidden), hidden),
            "b2": ((n_actions,), hidden),
        }
        sizes = [math.prod(shape) for shape, _ in shapes.values()]
        draws = np.split(random.uniform(sum(sizes)), np.cumsum(sizes)[:-1], axis=1)
        scale = per_robot(configs, "init_scale")
        for (name, (shape, fan_in)), u in zip(shapes.items(), draws, strict=True):
            bound = (scale / math.sqrt(fan_in)).reshape(-1, *([1] * len(shape)))
            value = (2.0 * u.reshape(n, *shape) - 1.0) * bound
            if name == "b2":
                value = value + per_robot(configs, "initial_value")[:, None]
            setattr(self, name, np.ascontiguousarray(value, dtype=dtype))

        # The replay buffers: per robot, a ring of its most recent experiences.
        size = max(self.replay_size, 1)
        self._replay_x = np.zeros((n, size, n_inputs), dtype=dtype)
        self._replay_y = np.zeros((n, size, n_inputs), dtype=dtype)
        self._replay_a = np.zeros((n, size), dtype=np.int64)
        self._replay_r = np.zeros((n, size), dtype=dtype)
        self._replay_s = np.zeros((n, size), dtype=dtype)
        self._replay_n = np.zeros(n, dtype=np.int64)
        self._replay_due = np.zeros(n)
        self.to(xp)

    def to(self, xp: Any, device: Any = None) -> QLearner:
        """Run on another array namespace's device (torch): the networks, the replay memory
        and the streams move there."""
        move(self, xp, device)
        self.random.to(xp, device)
        self.xp, self.device = xp, device
        return self

    def __len__(self) -> int:
        return len(self.learning_rate)

    @property
    def float(self) -> Any:
        """The dtype of the networks and the replay memory, in this learner's namespace
        (`LearnerConfig.float_bits`)."""
        return getattr(self.xp, self._float_name)

    def _as_float64(self, x: Any) -> Any:
        """x as float64: what the learner hands out, whatever its own precision."""
        return self.xp.astype(x, self.xp.float64, copy=False)

    def _params(self, robots: Array, action: Array | None = None) -> list[Any]:
        """The networks of `robots`: every behaviour's, or the one `action` each."""
        index = robots if action is None else (robots, action)
        return [getattr(self, name)[index] for name in PARAM_NAMES]

    def values(self, robots: Array, x: Array) -> Array:
        """(k, A) Q value of every behaviour of each robot in `robots` (k,) at its state x."""
        x = self._as_input(x, robots.shape[0])
        q, _ = forward(self.xp, *self._params(robots), x)
        return self._as_float64(q)

    def select(self, robots: Array, q: Array, u: Array) -> Array:
        """(k,) a behaviour for each robot, drawn from the Boltzmann-Gibbs distribution over
        its q (k, A) with one uniform number u (k,) from the robot's own stream."""
        xp = self.xp
        cdf = xp.cumulative_sum(boltzmann_probabilities(q, self.temperature[robots]), axis=-1)
        index = xp.sum(cdf <= (u * cdf[:, -1])[:, None], axis=-1)
        return xp.minimum(index, self.n_actions - 1)

    def learn(
        self,
        robots: Array,
        x: Array,
        action: Array,
        reward: Array,
        y: Array,
        seconds: Array,
    ) -> Array:
        """Each robot in `robots` learns from its new experience (x, action, reward, y) that
        took `seconds`, then replays remembered ones; returns the new experiences' TD errors.

        Replays accrue at `replay_rate` per simulated second. A robot's replays run in order,
        each on the weights the last one left; the k-th replays of all robots run together.
        """
        xp = self.xp
        robots = xp.asarray(robots, dtype=xp.int64, device=self.device)
        td_error = self.update(robots, x, action, reward, y, seconds)
        if self.replay_size == 0:
            return td_error
        k = robots.shape[0]
        x, y = self._as_input(x, k), self._as_input(y, k)
        reward = xp.asarray(reward, dtype=self.float, device=self.device)
        seconds = xp.asarray(seconds, dtype=xp.float64, device=self.device)
        slot = self._replay_n[robots] % self.replay_size
        self._replay_x[robots, slot], self._replay_y[robots, slot] = x, y
        self._replay_a[robots, slot], self._replay_r[robots, slot] = action, reward
        self._replay_s[robots, slot] = xp.astype(seconds, self.float)
        self._replay_n[robots] += 1
        stored = xp.minimum(self._replay_n[robots], self.replay_size)
        self._replay_due[robots] += self.replay_rate[robots] * seconds
        count = xp.astype(xp.floor(self._replay_due[robots]), xp.int64)
        self._replay_due[robots] -= count
        # Each robot's replays: `count` uniform draws from its own stream, one per replay.
        u = self.random.uniform_each(count, robots)
        picks = xp.astype(xp.minimum(xp.floor(u * stored[:, None]), stored[:, None] - 1), xp.int64)
        for k in range(int(xp.max(count)) if count.shape[0] else 0):
            now = xp.nonzero(count > k)[0]
            who = robots[now]
            i = picks[now, k]
            self._step(
                who, self._replay_x[who, i], self._replay_a[who, i], self._replay_r[who, i],
                self._replay_y[who, i], self._replay_s[who, i],
            )  # fmt: skip
        return td_error

    def backup(self, robots: Array, reward: Array, next_value: Array, seconds: Array) -> Array:
        """The targets util(x, a): R + gamma * eval(y) per decision, or the semi-Markov form
        where `discount_seconds` is set (see LearnerConfig)."""
        xp = self.xp
        gamma, tau = self.discount[robots], self.discount_seconds[robots]
        reward = xp.asarray(reward, dtype=self.float, device=self.device)
        seconds = xp.asarray(seconds, dtype=self.float, device=self.device)
        g = gamma ** (seconds / xp.where(tau > 0.0, tau, 1.0))
        timed = reward * (1.0 - g) / (1.0 - gamma) + g * next_value
        return xp.where(tau > 0.0, timed, reward + gamma * next_value)

    def update(
        self,
        robots: Array,
        x: Array,
        action: Array,
        reward: Array,
        y: Array,
        seconds: Array,
    ) -> Array:
        """One Q-learning backup for each robot in `robots` on its experience (x, action,
        reward, y) that took `seconds`; returns the TD errors target - Q_a(x) before it.

        The targets (`backup`) are fixed before learning; then each robot's network `action`
        alone takes `updates_per_decision` SGD steps on 0.5 * (Q_a(x) - target)^2.
        """
        xp, device = self.xp, self.device
        robots = xp.asarray(robots, dtype=xp.int64, device=device)
        k = robots.shape[0]
        action = xp.asarray(action, dtype=xp.int64, device=device)
        reward = xp.asarray(reward, dtype=xp.float64, device=device)
        seconds = xp.asarray(seconds, dtype=xp.float64, device=device)
        seconds = xp.asarray(xp.broadcast_to(seconds, (k,)), copy=True)
        if xp.any((action < 0) | (action >= self.n_actions)):
            raise ValueError(f"action must be in [0, {self.n_actions}), got {action!r}")
        if not xp.all(xp.isfinite(reward)):
            raise ValueError(f"reward must be finite, got {reward!r}")
        timed = self.discount_seconds[robots] > 0.0
        if xp.any(timed & ~(xp.isfinite(seconds) & (seconds > 0.0))):
            raise ValueError(
                f"seconds = {seconds!r}: with discount_seconds set, pass the experience's "
                f"duration (finite, > 0)"
            )
        x, y = self._as_input(x, k), self._as_input(y, k)  # checked once, then used
        return self._as_float64(self._step(robots, x, action, reward, y, seconds))

    def _step(self, robots, x, action, reward, y, seconds) -> Array:
        """`update` on experiences already checked (new ones, or replayed ones)."""
        xp = self.xp
        x, y = self._as_input(x, robots.shape[0]), self._as_input(y, robots.shape[0])
        q_next, _ = forward(xp, *self._params(robots), y)
        target = self.backup(robots, reward, xp.max(q_next, axis=-1), seconds)
        w1, b1, w2, b2 = self._params(robots, action)
        rate = self.learning_rate[robots]
        td_error = None
        for _ in range(self.updates_per_decision):
            q, hidden = forward(xp, w1, b1, w2, b2, x)
            error = q - target
            if td_error is None:
                td_error = -error
            # The gradient of 0.5 * (q - target)^2, layer by layer, scaled by the step size.
            step = rate * error
            grad_hidden = step[:, None] * w2 * (1.0 - hidden * hidden)
            w1 = w1 - grad_hidden[:, :, None] * x[:, None, :]
            b1 = b1 - grad_hidden
            w2 = w2 - step[:, None] * hidden
            b2 = b2 - step
        for name, value in zip(PARAM_NAMES, (w1, b1, w2, b2), strict=True):
            getattr(self, name)[robots, action] = value
        return td_error

    def _as_input(self, x: Array, k: int) -> Array:
        """k state vectors, refusing the wrong shape."""
        x = self.xp.asarray(x, dtype=self.float, device=self.device)
        if tuple(x.shape) != (k, self.n_inputs):
            shape = tuple(x.shape)
            raise ValueError(f"states must have shape ({k}, {self.n_inputs}), got {shape}")
        return x

    def state_dict(self) -> dict[str, np.ndarray]:
        """Copies of the stacked parameters (B, ...), for saving a learner."""
        return {name: to_numpy(getattr(self, name)) for name in PARAM_NAMES}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore parameters saved by state_dict(); shapes must match this learner."""
        for name in PARAM_NAMES:
            current = getattr(self, name)
            if name not in state:
                raise ValueError(f"state_dict is missing {name!r}")
            value = np.asarray(state[name], dtype=self._float_name)
            if value.shape != tuple(current.shape):
                raise ValueError(
                    f"state_dict {name!r} has shape {value.shape}, expected {tuple(current.shape)}"
                )
            setattr(self, name, self.xp.asarray(value.copy(), device=self.device))


def learner_random(seeds: Sequence[int]) -> Random:
    """The learner streams of the given trial seeds (initial weights, replay draws)."""
    return Random([seed_streams(s)["learner"] for s in seeds])
