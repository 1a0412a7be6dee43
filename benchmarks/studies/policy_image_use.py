"""Does a learned pose-control grasping policy read the scene, or grasp at one place whatever the bin shows?

Trains QT-Opt on ``g2v/KukaBinGrasp-v0`` with one-step pose control (the learning-curve benchmark's settings),
then, on the same evaluation bins, compares:

- the greedy policy;
- one fixed action, the mean of the policy's greedy actions over those bins (a policy that ignores the image);
- uniform random actions.

It also reports how far the greedy action moves across bins (its standard deviation per action dimension, in the
[-1, 1] action units). A policy that reads the scene moves its grasp with the objects and beats its own mean
action; one that learned only where objects usually lie does not.

Usage::

    python benchmarks/studies/policy_image_use.py --steps 1000 --episodes 60     # the default critic
    python benchmarks/studies/policy_image_use.py --steps 3000 --episodes 150 --readout spatial \
        --scene-features grasp2vec --exploration-fraction 0.5 --final-eps 0.3 \
        --out benchmarks/studies/results/policy_image_use_g2v_spatial.json

Writes ``benchmarks/studies/results/policy_image_use.json`` (or ``--out``).
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

if __package__ in (None, ""):  # run as `python benchmarks/studies/<name>.py`: the checkout's root on the path
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import g2v_envs  # noqa: F401  (registers the ids)
from benchmarks.common import STUDIES_RESULTS, results_path, write_results
from benchmarks.studies.flags import parent_parser
from g2v_sb3 import Grasp2Vec, QTOpt
from g2v_sb3.qtopt.networks import ACTION_READOUTS

RESULTS = STUDIES_RESULTS
#: ``--scene-features grasp2vec``'s towers: those of the committed results (the default embedding then).
EMBEDDING = "paper44_64"
EVAL_SEED = 10_000


def rollout(env: gym.Env, act: Any, n: int) -> tuple[float, np.ndarray]:
    """Success rate and ``[n, d]`` actions of ``act(obs)`` on ``n`` one-step episodes from the evaluation seed."""
    obs, _ = env.reset(seed=EVAL_SEED)
    wins, actions = 0.0, []
    for _ in range(n):
        action = np.asarray(act(obs), dtype=np.float32)
        actions.append(action)
        _, reward, *_ = env.step(action)
        wins += float(reward)
        obs, _ = env.reset()
    return wins / n, np.array(actions)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Train, compare the three policies, print and write JSON."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], parents=[parent_parser(seed=0)])
    p.add_argument("--steps", type=int, default=1000, help="env steps (grasps) of QT-Opt training")
    p.add_argument("--episodes", type=int, default=60, help="evaluation bins")
    p.add_argument("--learning-starts", type=int, default=None, help="default: min(300, steps // 4)")
    p.add_argument("--exploration-fraction", type=float, default=0.4)
    p.add_argument("--final-eps", type=float, default=0.1, help="epsilon after the exploration fraction")
    p.add_argument("--readout", choices=ACTION_READOUTS, default="dense",
                   help="the critics' action readout (QTOptPolicy's action_readout)")
    p.add_argument("--scene-features", choices=("own", "grasp2vec"), default="own",
                   help="the critics' own image tower, or the shipped grasp2vec scene tower's frozen phi_spatial")
    p.add_argument("--out", type=Path, default=None, help="the JSON (default: policy_image_use.json in --results)")
    args = p.parse_args(argv)
    args.out = args.out or results_path("policy_image_use", args.results)
    if args.steps < 100 or args.episodes < 2:
        p.error(f"--steps={args.steps}, --episodes={args.episodes}: expected at least 100 steps and 2 episodes")
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    env = gym.make("g2v/KukaBinGrasp-v0", control="pose")
    policy_kwargs: dict[str, Any] = {"action_readout": args.readout}
    if args.scene_features == "grasp2vec":
        policy_kwargs["scene_encoder"] = Grasp2Vec.pretrained(name=EMBEDDING)
    learning_starts = min(300, args.steps // 4) if args.learning_starts is None else args.learning_starts
    model = QTOpt("CnnPolicy", env, buffer_size=max(args.steps, 100), learning_starts=learning_starts,
                  exploration_fraction=args.exploration_fraction, exploration_final_eps=args.final_eps,
                  seed=args.seed, policy_kwargs=policy_kwargs)
    model.learn(args.steps)
    train_s = time.perf_counter() - t0
    eval_env = gym.make("g2v/KukaBinGrasp-v0", control="pose")
    greedy, actions = rollout(eval_env, lambda o: model.predict(o, deterministic=True)[0], args.episodes)
    mean_action = actions.mean(0)
    fixed, _ = rollout(eval_env, lambda o: mean_action, args.episodes)
    rng = np.random.default_rng(args.seed)
    space = eval_env.action_space
    random, _ = rollout(eval_env, lambda o: rng.uniform(space.low, space.high), args.episodes)
    result = {
        "settings": {"steps": args.steps, "episodes": args.episodes, "seed": args.seed, "readout": args.readout,
                     "scene_features": args.scene_features,
                     "learning_starts": learning_starts, "exploration_fraction": args.exploration_fraction,
                     "final_eps": args.final_eps},
        "success": {"greedy": greedy, "fixed_mean_action": fixed, "random": random},
        "greedy_action_mean": mean_action.round(4).tolist(),
        "greedy_action_std_across_bins": actions.std(0).round(4).tolist(),
        "action_dims": ["x", "y", "yaw"],
        "train_wall_s": train_s,
        "wall_s": time.perf_counter() - t0,
        "machine": {"platform": platform.platform(), "python": platform.python_version(),
                    "torch": torch.__version__},
    }
    print(f"QT-Opt ({args.readout} readout, {args.scene_features} scene features) pose after {args.steps} grasps, "
          f"{args.episodes} evaluation bins: "
          f"greedy {greedy:.3f}, "
          f"its mean action for every bin {fixed:.3f}, random {random:.3f}; greedy action std across bins "
          f"(x, y, yaw) {np.round(actions.std(0), 3).tolist()}")
    write_results("policy_image_use", result, out=args.out)
    return result


if __name__ == "__main__":
    main()
