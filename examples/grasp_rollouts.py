"""Roll out random and scripted grasps on the registered envs, as third-party RL code would see them.

Usage: ``python examples/grasp_rollouts.py --episodes 20``
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

import g2v_envs  # noqa: F401  (registers the ids)
from g2v_envs.scripted import scripted_pose_action


@dataclass(frozen=True)
class Args:
    """Example settings."""

    episodes: int = 20
    """episodes per (env, policy)"""
    split: str = "train"
    """object split: train (seen) or test (unseen)"""
    seed: int = 0


def rollout(env_id: str, policy: str, args: Args) -> float:
    """Success rate (``info["is_success"]``) of one policy over ``args.episodes`` one-step pose episodes."""
    env = gym.make(env_id, control="pose", object_split=args.split)
    env.action_space.seed(args.seed)
    env.reset(seed=args.seed)
    wins = 0
    for _ in range(args.episodes):
        action = scripted_pose_action(env) if policy == "scripted" else env.action_space.sample()
        _, _, terminated, truncated, info = env.step(action)
        assert terminated or truncated
        wins += int(info["is_success"])
        env.reset()
    env.close()
    return wins / args.episodes


def main(args: Args) -> dict[str, float]:
    """Print and return the success rate of each (env, policy) pair."""
    rates = {}
    for env_id in g2v_envs.ENV_IDS:
        for policy in ("random", "scripted"):
            rates[f"{env_id} {policy}"] = rate = rollout(env_id, policy, args)
            print(f"{env_id:26s} {policy:8s} success {rate:.2f}")
    return rates


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--episodes", type=int, default=Args.episodes)
    parser.add_argument("--split", choices=("train", "test"), default=Args.split)
    parser.add_argument("--seed", type=int, default=Args.seed)
    a = parser.parse_args()
    print(np.round(list(main(Args(a.episodes, a.split, a.seed)).values()), 2))
