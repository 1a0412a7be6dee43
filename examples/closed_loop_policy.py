"""Closed-loop grasping from RGB with the shipped QT-Opt policy, as any SB3 model acts.

``QTOpt.pretrained("bin-continuous")`` steers the gripper a step at a time (``control="continuous"``, automatic
descent, 32 px scenes) on ``g2v/KukaBinGrasp-v0`` through ``predict(obs, deterministic=True)``, and it is paired here
with uniform random actions on the same bins. ``QTOpt.pretrained_env`` makes the env it was trained in.

Usage: ``python examples/closed_loop_policy.py --episodes 30 --split test``
"""

from __future__ import annotations

import argparse
from dataclasses import asdict, dataclass

from g2v_sb3.qtopt import QTOpt


@dataclass(frozen=True)
class Args:
    """Example settings."""

    episodes: int = 30
    """bins (one episode each)"""
    split: str = "test"
    """train (seen objects) or test (novel)"""
    seed: int = 40_000
    """the first bin's seed"""


def main(args: Args) -> dict[str, float]:
    """Run both policies on the same bins; print and return their success rates."""
    model = QTOpt.pretrained("bin-continuous")
    env = QTOpt.pretrained_env("bin-continuous", object_split=args.split)
    env.action_space.seed(0)
    rates = {}
    for name in ("qtopt", "random"):
        wins, steps = 0, 0
        for k in range(args.episodes):
            obs, _ = env.reset(seed=args.seed + k)
            done, reward = False, 0.0
            while not done:
                action = model.predict(obs, deterministic=True)[0] if name == "qtopt" else env.action_space.sample()
                obs, reward, terminated, truncated, _ = env.step(action)
                done, steps = terminated or truncated, steps + 1
            wins += int(reward > 0)
        rates[name] = wins / args.episodes
        print(f"{name:>6}: {100 * rates[name]:.1f} % of {args.episodes} bins ({args.split}), "
              f"{steps / args.episodes:.1f} steps an episode")
    env.close()
    return rates


def parse_args(argv: list[str] | None = None) -> Args:
    """Command-line arguments as :class:`Args`."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    for name, default in asdict(Args()).items():
        parser.add_argument("--" + name.replace("_", "-"), type=type(default), default=default)
    ns = parser.parse_args(argv)
    if ns.split not in ("train", "test"):
        parser.error(f"--split {ns.split!r}: expected train or test")
    if ns.episodes < 1:
        parser.error(f"--episodes {ns.episodes}: expected at least 1")
    return Args(**vars(ns))


if __name__ == "__main__":
    main(parse_args())
