"""Score grasps with the grasp2vec reward from a plain Gymnasium loop, as third-party RL code would.

A stand-in policy grasps a random object of the bin (with the privileged scripted grasper), so some grasps hold
the goal object and some another one. Each step's reward is the embedding similarity of the goal image and the
outcome image (0 when nothing was held); the env's own oracle reward stays in ``info["oracle_reward"]``. At the
end every outcome is scored against every goal seen, in one batched ``compute_reward`` call (what a hindsight
relabeler does), to compare the similarity of same-object and different-object pairs.

Usage: ``python examples/reward_wrapper.py --episodes 20``
"""

from __future__ import annotations

import argparse
from dataclasses import asdict, dataclass

import gymnasium as gym
import numpy as np
import torch

import g2v_envs  # noqa: F401  (registers the ids)
from g2v_envs.scripted import scripted_pose_action
from g2v_sb3.representation.embedding import Grasp2Vec
from g2v_sb3.reward.rewards import Grasp2VecReward


@dataclass(frozen=True)
class Args:
    """Example settings."""

    episodes: int = 20
    """one-grasp episodes"""
    split: str = "train"
    """object split: train (seen) or test (unseen)"""
    n_objects: int = 4
    """objects per bin"""
    seed: int = 0


def load_embedder(seed: int) -> Grasp2Vec:
    """The shipped grasp2vec weights, or an untrained model (with a warning) where none are shipped yet."""
    try:
        return Grasp2Vec.pretrained()
    except FileNotFoundError as e:
        print(f"warning: {e}; using an untrained Grasp2Vec, so the similarities are arbitrary")
        torch.manual_seed(seed)
        return Grasp2Vec().eval()


def main(args: Args) -> dict[str, float]:
    """Run the loop; print one line per episode and a summary; return the summary."""
    torch.set_num_threads(1)
    rng = np.random.default_rng(args.seed)
    base = gym.make("g2v/KukaInstanceGrasp-v0", control="pose", object_split=args.split, n_objects=args.n_objects)
    env = Grasp2VecReward(base, load_embedder(args.seed))
    goals, outcomes, goal_ids, held_ids = [], [], [], []
    obs, info = env.reset(seed=args.seed)
    for episode in range(args.episodes):
        target = int(rng.choice(info["object_ids"]))
        obs, reward, terminated, truncated, info = env.step(scripted_pose_action(env, target))
        print(f"episode {episode:3d} grasp_success {int(info['grasp_success'])} oracle {info['oracle_reward']:.0f} "
              f"reward {float(reward):.3f}")
        if info["grasp_success"]:
            goals.append(obs["desired_goal"])
            outcomes.append(obs["achieved_goal"])
            goal_ids.append(info["goal_object"])
            held_ids.append(info["grasped_object"])
        obs, info = env.reset()

    summary: dict[str, float] = {"holds": float(len(outcomes))}
    if outcomes:
        n = len(outcomes)
        # every (outcome, goal) pair, as one batch: [n outcomes, n goals]
        achieved = np.repeat(np.stack(outcomes)[:, None], n, axis=1)
        desired = np.repeat(np.stack(goals)[None], n, axis=0)
        scores = np.asarray(env.compute_reward(achieved, desired, [{"grasp_success": True}] * (n * n)))
        same = np.asarray(held_ids)[:, None] == np.asarray(goal_ids)[None, :]
        summary["same_object"] = float(scores[same].mean()) if same.any() else float("nan")
        summary["other_object"] = float(scores[~same].mean()) if (~same).any() else float("nan")
    cache = env.cache_info()
    summary.update(cache_hits=float(cache.hits), cache_misses=float(cache.misses))
    print("summary " + " ".join(f"{k}={v:.3f}" for k, v in summary.items()))
    env.close()
    return summary


def parse_args(argv: list[str] | None = None) -> Args:
    """Command-line arguments as :class:`Args`."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    for name, default in asdict(Args()).items():
        parser.add_argument("--" + name.replace("_", "-"), type=type(default), default=default)
    return Args(**vars(parser.parse_args(argv)))


if __name__ == "__main__":
    main(parse_args())
