"""DQN on the paper's setting: choose among the three behaviours, rewarded by the emotions.

A CleanRL-style single file: read it top to bottom. The environment is emorl's
behaviour level (`emorl/ForagingBehaviours-v0`): one step runs the chosen behaviour until
the emotion trigger fires, and its reward is the mean emotion reward over the behaviour,
as the paper's own learner (QCON) is given. Steps last different times, so the discount
can be per decision (the paper's gamma = 0.9) or per simulated second.

    python examples/dqn.py --seed 1 --total-seconds 3600 --out dqn-1.json
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import gymnasium
import numpy as np
import torch
import tyro
from torch import nn

import emorl.envs  # noqa: F401  (registers the emorl/ ids)
from emorl.envs import EnvConfig


@dataclasses.dataclass
class Args:
    seed: int = 1
    """Seeds the world, the mind's body and noise, the network and the exploration."""
    total_seconds: float = 3600.0
    """Simulated seconds of experience (one robot)."""
    learning_rate: float = 1e-3
    """Adam's step size."""
    buffer_size: int = 10_000
    """Transitions kept for replay (a few hours of decisions)."""
    gamma: float = 0.9
    """Discount per decision (the paper's 0.9), or per `discount_seconds` of time."""
    discount_seconds: float = 0.0
    """> 0: discount a step of d seconds by gamma ** (d / discount_seconds)."""
    target_network_frequency: int = 200
    """Decisions between copies of the online network into the target network."""
    batch_size: int = 64
    """Transitions per gradient step."""
    start_e: float = 1.0
    """Exploration rate (epsilon-greedy) at the start."""
    end_e: float = 0.05
    """Exploration rate at the end of the decay."""
    exploration_fraction: float = 0.5
    """Fraction of `total_seconds` over which epsilon decays."""
    learning_starts: int = 200
    """Decisions of pure exploration before learning starts."""
    hidden: int = 64
    """Units in each of the network's two hidden layers."""
    env: EnvConfig = EnvConfig(level="behaviours", reward="emotion", time_limit=0.0)
    """The environment (behaviour level, emotion reward, an episode per life), with the
    same task and mind options as `emorl run`."""
    out: str = ""
    """Write the results (deaths, rewards, decisions) to this JSON file."""


class QNetwork(nn.Module):
    def __init__(self, n_inputs: int, n_actions: int, hidden: int):
        super().__init__()
        self.network = nn.Sequential(
            nn.Linear(n_inputs, hidden), nn.ReLU(),
            nn.Linear(hidden, hidden), nn.ReLU(),
            nn.Linear(hidden, n_actions),
        )  # fmt: skip

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.network(x)


def linear_schedule(start: float, end: float, duration: float, t: float) -> float:
    return max(end, start + (end - start) * t / duration)


def _per_step_mean(rewards: list[tuple[float, float]]) -> float:
    """The mean reward per control step: each behaviour's mean weighted by its duration."""
    total = sum(d for _, d in rewards)
    return sum(r * d for r, d in rewards) / total if total else 0.0


def main(args: Args) -> dict:
    rng = np.random.default_rng(args.seed)
    torch.manual_seed(args.seed)
    torch.set_num_threads(1)
    config = dataclasses.replace(args.env, run=dataclasses.replace(args.env.run, seed=args.seed))
    env = gymnasium.make("emorl/ForagingBehaviours-v0", config=config)
    n_inputs, n_actions = env.observation_space.shape[0], env.action_space.n

    q_network = QNetwork(n_inputs, n_actions, args.hidden)
    optimizer = torch.optim.Adam(q_network.parameters(), lr=args.learning_rate)
    target_network = QNetwork(n_inputs, n_actions, args.hidden)
    target_network.load_state_dict(q_network.state_dict())

    # The replay buffer: (obs, action, reward, next_obs, discount) in a ring.
    size = args.buffer_size
    buffer_obs = np.zeros((size, n_inputs), np.float32)
    buffer_next = np.zeros((size, n_inputs), np.float32)
    buffer_action = np.zeros(size, np.int64)
    buffer_reward = np.zeros(size, np.float32)
    buffer_discount = np.zeros(size, np.float32)
    stored = 0

    obs, _ = env.reset(seed=args.seed)
    clock, decisions, updates, deaths, rewards = 0.0, 0, 0, [], []
    started = time.time()
    while clock < args.total_seconds:
        epsilon = linear_schedule(
            args.start_e, args.end_e, args.exploration_fraction * args.total_seconds, clock
        )
        if rng.random() < epsilon:
            action = env.action_space.sample()
        else:
            with torch.no_grad():
                action = int(q_network(torch.as_tensor(obs, dtype=torch.float32)).argmax())
        next_obs, reward, terminated, truncated, info = env.step(action)
        clock += info["duration"]
        decisions += 1
        rewards.append((clock, reward, info["duration"]))
        if terminated:
            deaths.append(clock)

        # Discount by decision, or by the simulated time the behaviour took; none past a death.
        steps = info["duration"] / args.discount_seconds if args.discount_seconds > 0 else 1.0
        slot = stored % size
        buffer_obs[slot], buffer_next[slot], buffer_action[slot] = obs, next_obs, action
        buffer_reward[slot] = reward
        buffer_discount[slot] = 0.0 if terminated else args.gamma**steps
        stored += 1
        obs = env.reset()[0] if terminated or truncated else next_obs

        if decisions > args.learning_starts:
            batch = rng.integers(0, min(stored, size), args.batch_size)
            with torch.no_grad():
                target_max = target_network(torch.as_tensor(buffer_next[batch])).max(dim=1).values
                target = (
                    torch.as_tensor(buffer_reward[batch])
                    + torch.as_tensor(buffer_discount[batch]) * target_max
                )
            value = q_network(torch.as_tensor(buffer_obs[batch]))
            value = value.gather(1, torch.as_tensor(buffer_action[batch])[:, None]).squeeze(1)
            loss = nn.functional.mse_loss(value, target)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            updates += 1
            if decisions % args.target_network_frequency == 0:
                target_network.load_state_dict(q_network.state_dict())

    half = args.total_seconds / 2.0
    late = [t for t in deaths if t >= half]
    results = {
        "seed": args.seed,
        "simulated_seconds": clock,
        "decisions": decisions,
        "updates": updates,
        "deaths": len(deaths),
        "deaths_per_hour_last_half": len(late) / ((clock - half) / 3600.0),
        "mean_reward_last_half": _per_step_mean([(r, d) for t, r, d in rewards if t >= half]),
        "wall_seconds": time.time() - started,
    }
    print(json.dumps(results))
    if args.out:
        Path(args.out).write_text(json.dumps(results, indent=1))
    env.close()
    return results


if __name__ == "__main__":
    main(tyro.cli(Args))
