"""Grasp the object a goal image shows with the shipped policy: one grasp, no training.

``InstanceGraspPolicy.pretrained()`` (``blob_hold``): of the grasp critic's candidates, the one that maximises
``P(hold) * H^0.5`` (``grasp_critic_fast_64``'s hold probability, grasp2vec's heatmap blob of the goal), row 8u's
learned critic breaking ties. One grasp a trial: it read 71.3 / 62.0 % on Table 2's evaluation trials (seen / novel
objects); ``InstanceGraspPolicy.pretrained("row8_fast")``, learned by Algorithm 1 without labels, read 66.0 / 54.3.
Here each trial's goal is the outcome image of a scripted grasp of the same bin (the env's own goals), so the figure
differs a little.

Usage: ``python examples/shipped_policy.py --trials 20 --split test``
"""

from __future__ import annotations

import argparse
from dataclasses import asdict, dataclass

import gymnasium as gym

import g2v_envs  # noqa: F401  (registers the ids)
from g2v_sb3 import InstanceGraspPolicy


@dataclass(frozen=True)
class Args:
    """Example settings."""

    trials: int = 20
    """bins (one goal and one grasp each)"""
    split: str = "test"
    """train (seen objects) or test (novel)"""
    n_objects: int = 5
    """objects per bin"""
    seed: int = 0


def main(args: Args) -> dict[str, float]:
    """Run the trials, print and return the rates."""
    policy = InstanceGraspPolicy.pretrained()
    env = gym.make("g2v/KukaInstanceGrasp-v0", control="pose", depth=True, object_split=args.split,
                   n_objects=args.n_objects)
    wins = holds = 0
    for k in range(args.trials):
        obs, info = env.reset(seed=args.seed + k)
        obs, _, _, _, info = env.step(policy.grasp(env, obs, info))
        wins += int(info["is_success"])
        holds += int(info["grasp_success"])
    env.close()
    n = max(args.trials, 1)
    print(f"{args.trials} trials ({args.split}), policy {policy.meta.get('pretrained')}: goal object lifted "
          f"{100 * wins / n:.1f} %, something held {100 * holds / n:.1f} %")
    return {"success": wins / n, "held": holds / n}


def parse_args(argv: list[str] | None = None) -> Args:
    """Command-line arguments as :class:`Args`."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    for name, default in asdict(Args()).items():
        parser.add_argument("--" + name.replace("_", "-"), type=type(default), default=default)
    ns = parser.parse_args(argv)
    if ns.split not in ("train", "test"):
        parser.error(f"--split {ns.split!r}: expected train or test")
    if ns.trials < 1:
        parser.error(f"--trials {ns.trials}: expected at least 1")
    return Args(**vars(ns))


if __name__ == "__main__":
    main(parse_args())
