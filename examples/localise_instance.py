"""Fetch the object a goal image shows, with no policy training: grasp2vec's localisation and the grasp critic.

``LocalisingGrasper(Grasp2Vec.pretrained())`` with its defaults (the embedding ``mixloc32k_64``, the critic planner,
the keep threshold 0.70, up to 5 grasps): each attempt finds the goal with the heatmap ``phi_o(g) . phi_spatial(s)``,
grasps the candidate on its blob that most likely holds, and keeps the grasp when the outcome's embedding is close
to the goal's, else drops it back and tries again. On novel objects it fetched 83 % of goals within 5 grasps
(docs/localisation.md). Writes the first trial's heatmap beside its scene and goal as a PNG.

Usage: ``python examples/localise_instance.py --trials 20 --split test``
"""

from __future__ import annotations

import argparse
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import gymnasium as gym
import numpy as np

import g2v_envs  # noqa: F401  (registers the ids)
from g2v_sb3 import Grasp2Vec, LocalisingGrasper


@dataclass(frozen=True)
class Args:
    """Example settings."""

    trials: int = 20
    """bins (one goal each)"""
    split: str = "test"
    """train (seen objects) or test (novel)"""
    n_objects: int = 5
    """objects per bin"""
    out: str = "out/localise_instance.png"
    """the first trial's scene, goal and heatmap"""
    seed: int = 0


def picture(scene: np.ndarray, goal: np.ndarray, heat: np.ndarray) -> np.ndarray:
    """Scene, goal and heatmap side by side, 4x, BGR."""
    h = (255 * (heat - heat.min()) / max(float(np.ptp(heat)), 1e-9)).astype(np.uint8)
    tiles = [scene[..., ::-1], goal[..., ::-1], cv2.applyColorMap(h, cv2.COLORMAP_JET)]
    return cv2.resize(np.concatenate(tiles, axis=1), None, fx=4, fy=4, interpolation=cv2.INTER_NEAREST)


def main(args: Args) -> dict[str, float]:
    """Run the trials, print and return the success rates."""
    env = gym.make("g2v/KukaInstanceGrasp-v0", control="pose", depth=True, object_split=args.split,
                   n_objects=args.n_objects)
    grasper = LocalisingGrasper(Grasp2Vec.pretrained())
    first = within = grasps = 0
    for k in range(args.trials):
        obs, info = env.reset(seed=args.seed + k)
        goal = obs["desired_goal"]
        trial = grasper.run(env, obs, info)
        first += int(trial.success_within(1))
        within += int(trial.success)
        grasps += trial.n_attempts
        if k == 0:
            Path(args.out).parent.mkdir(parents=True, exist_ok=True)
            a = trial.attempts[0]
            cv2.imwrite(args.out, picture(a.scene, goal, a.heatmap))
    env.close()
    n = max(args.trials, 1)
    print(f"{args.trials} trials ({args.split}): goal fetched {100 * within / n:.1f} % within "
          f"{grasper.max_attempts} grasps, {100 * first / n:.1f} % at the first; {grasps / n:.2f} grasps a trial; "
          f"picture {args.out}")
    return {"success": within / n, "first": first / n, "grasps_per_trial": grasps / n}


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
