"""The emotion model on a scripted scenario of the real task, plotted for docs/emotions.md.

The robot cruises in the open (happy), is driven into a wall (pain, fear), left
still (restlessness, anger), starved (energy set low: sadness), then fed at a
lamp (bump, turn its back, eat: happiness again). Sensations, hormones and
emotion intensities come from emorl's own Sensations and EmotionModel fed with
the task's observations.

Usage: python tools/emotions_scenario.py [--out docs/figures/emotions_scenario.png]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from emorl.experiments.run import body_ranges  # noqa: E402
from emorl.mind.emotions import EMOTIONS, EmotionConfig, EmotionModel  # noqa: E402
from emorl.mind.sensations import SENSATIONS, SensationConfig, Sensations  # noqa: E402
from emorl.world.task import make_environment  # noqa: E402

STARVED_ENERGY = 0.12
"""Energy the scenario sets to fast-forward a starvation (minutes of draining)."""


def scenario(seed: int = 0) -> dict[str, np.ndarray]:
    """Run the script; returns per-step time, phase, sensations, hormones, intensities."""
    env = make_environment(seed=seed)
    env.reset()
    rules, physics = env.task.rules, env.physics
    sensations = Sensations([SensationConfig()], body_ranges(rules), rules.dt)
    emotions = EmotionModel([EmotionConfig()], rules.dt)
    full = rules.full_speed
    trace: dict[str, list] = {k: [] for k in ("time", "phase", "s", "h", "e")}

    def steps(phase: str, seconds: float, command) -> None:
        for _ in range(round(seconds / rules.dt)):
            env.step(command)
            felt = sensations.update(rules.observation)
            state = emotions.step(felt)
            trace["time"].append(len(trace["time"]) * rules.dt)
            trace["phase"].append(phase)
            trace["s"].append(felt[0])
            trace["h"].append(state.hormones[0])
            trace["e"].append(state.intensities[0])

    def place(x: float, y: float, heading: float) -> None:
        physics.place_robot(x, y, heading)
        rules._touching = rules.layout.touching(physics.rows)

    place(-0.12, -0.25, 0.0)  # bottom-left room, heading east to wall_b
    steps("cruise", 3.0, np.array([full, full]) * 0.6)
    steps("crash", 2.0, np.array([full, full]))
    steps("still", 25.0, np.zeros(2))
    sensations.reset_restlessness(np.array([True]))  # a behaviour change
    rules.energy[:] = STARVED_ENERGY
    steps("starved", 10.0, np.array([-0.3, 0.3]) * full)
    lamp = physics.arena.lamp_positions()[1, :2]
    place(lamp[0], lamp[1] + 0.1, -np.pi / 2)
    steps("bump", 2.0, np.array([full, full]) * 0.6)
    steps("turn", 1.0, np.array([-1.0, 1.0]) * full)
    steps("eat", 3.0, np.array([full, full]) * 0.1)
    steps("fed", 10.0, np.array([full, full]) * 0.3)
    return {k: np.asarray(v) for k, v in trace.items()}


def plot(trace: dict[str, np.ndarray], out: Path) -> None:
    t = trace["time"]
    fig, axes = plt.subplots(3, 1, figsize=(11, 8), sharex=True)
    for i, name in enumerate(SENSATIONS):
        axes[0].plot(t, trace["s"][:, i], label=name, lw=1)
        axes[1].plot(t, trace["h"][:, i], label=name, lw=1)
    for i, name in enumerate(EMOTIONS):
        axes[2].plot(t, trace["e"][:, i], label=name, lw=1.2)
    axes[2].axhline(EmotionConfig().selection_threshold, color="grey", ls="--", lw=0.8)
    labels = (
        "sensation (0-1)",
        "hormone (signed)",
        "emotion intensity (0-1)\ndashed: selection threshold",
    )
    for ax, label in zip(axes, labels, strict=True):
        ax.set_ylabel(label, fontsize=9)
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    phases = trace["phase"]
    starts = [0] + [i for i in range(1, len(phases)) if phases[i] != phases[i - 1]]
    ends = starts[1:] + [len(phases)]
    for ax in axes:
        for s in starts[1:]:
            ax.axvline(t[s], color="black", lw=0.4, alpha=0.5)
    for k, (s, e) in enumerate(zip(starts, ends, strict=True)):
        middle = (t[s] + t[e - 1]) / 2
        axes[0].annotate(
            phases[s],
            (middle, 1.0),
            xycoords=("data", "axes fraction"),
            xytext=(0, 2 + 9 * (k % 2)),
            textcoords="offset points",
            ha="center",
            fontsize=8,
        )
    axes[0].set_title("the emotion model on a scripted run of the real task", fontsize=10, pad=22)
    axes[2].set_xlabel("simulated time (s)")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/figures/emotions_scenario.png"))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    trace = scenario(args.seed)
    plot(trace, args.out)
    for phase in dict.fromkeys(trace["phase"]):
        mask = trace["phase"] == phase
        peak = trace["e"][mask].max(axis=0)
        felt = trace["s"][mask].max(axis=0)
        print(
            f"{phase:8} peak "
            + " ".join(f"{n}={v:.2f}" for n, v in zip(EMOTIONS, peak, strict=True))
            + " | max "
            + " ".join(f"{n[:5]}={v:.2f}" for n, v in zip(SENSATIONS, felt, strict=True))
        )
    print(f"figure: {args.out}")


if __name__ == "__main__":
    main()
