"""Train QT-Opt on goal-conditioned (instance) grasping through Stable-Baselines3, with grasp2vec's relabeling.

The env is ``g2v/KukaInstanceGrasp-v0`` with ``control="pose"`` (one top-down grasp an episode), depth, and the
grasp critic's ranked candidates in each observation (``make_instance_env``). The algorithm is ``QTOpt`` with
``GoalRelabelingReplayBuffer`` (posthoc labels and embedding-similarity rewards; no object identity reaches the
learner), configured as the measured one (``instance_qtopt``: Algorithm 1's critic, the goal ``phi_o(g)`` matched
against grasp2vec's frozen scene map; 48.3 / 41.7 % at 3,076 grasps on Table 2's trials). ``--plain`` trains QT-Opt's
own ``QNetwork`` on the bare pose env instead (13.7 / 16.3 % there, under the defaults of 2026-12-20). Evaluation
reports the oracle instance success and the grasp success of the greedy policy on novel objects.

Usage: ``python examples/qtopt_instance.py --timesteps 3076 --schemes pl,es``
"""

from __future__ import annotations

import argparse
import time
from dataclasses import asdict, dataclass
from typing import Any

import torch
from stable_baselines3.common.env_util import make_vec_env

import g2v_envs  # noqa: F401  (registers the ids)
from g2v_sb3 import GoalRelabelingReplayBuffer, Grasp2Vec, QTOpt
from g2v_sb3.instance import instance_qtopt, make_instance_env


@dataclass(frozen=True)
class Args:
    """Example settings."""

    timesteps: int = 3_076
    """environment steps (one grasp each) of training"""
    schemes: str = "pl,es"
    """comma-separated relabeling schemes: pl, es, aux"""
    n_objects: int = 5
    """objects per bin"""
    buffer_size: int = 10_000
    """replay buffer transitions"""
    learning_starts: int = 300
    """random grasps before the first update"""
    eval_episodes: int = 50
    """greedy evaluation episodes after training (novel objects)"""
    plain: bool = False
    """QT-Opt's own QNetwork on the bare pose env (no proposals, no Algorithm 1 critic)"""
    seed: int = 0


def make_env(args: Args, split: str, seed: int) -> Any:
    """The training or evaluation VecEnv of the configuration."""
    if args.plain:
        return make_vec_env("g2v/KukaInstanceGrasp-v0", n_envs=1, seed=seed,
                            env_kwargs={"control": "pose", "n_objects": args.n_objects, "object_split": split})
    return make_instance_env(object_split=split, seed=seed, n_objects=args.n_objects)


def make_agent(args: Args, env: Any) -> QTOpt:
    """``instance_qtopt`` (default), or the plain QTOpt of ``--plain``."""
    schemes = tuple(s for s in args.schemes.split(",") if s)
    if not args.plain:
        return instance_qtopt(env, buffer_size=args.buffer_size, schemes=schemes,
                              learning_starts=args.learning_starts, seed=args.seed)
    model = Grasp2Vec.pretrained()
    return QTOpt("MultiInputPolicy", env, buffer_size=args.buffer_size, learning_starts=args.learning_starts,
                 exploration_fraction=0.4, replay_buffer_class=GoalRelabelingReplayBuffer,
                 replay_buffer_kwargs={"schemes": schemes, "model": model, "seed": args.seed},
                 policy_kwargs={"embedder": model}, seed=args.seed, device="cpu")


def evaluate(agent: QTOpt, args: Args) -> tuple[float, float]:
    """Oracle instance success and grasp success of the greedy policy over fresh, seeded episodes."""
    env = make_env(args, "test", 10_000 + args.seed)
    wins = grasps = 0
    obs = env.reset()
    for _ in range(args.eval_episodes):
        action, _ = agent.predict(obs, deterministic=True)
        obs, _, _, infos = env.step(action)  # the VecEnv resets itself after each grasp
        wins += int(infos[0]["is_success"])
        grasps += int(infos[0]["grasp_success"])
    env.close()
    return wins / max(args.eval_episodes, 1), grasps / max(args.eval_episodes, 1)


def main(args: Args) -> dict[str, float]:
    """Train, evaluate, print and return the figures."""
    torch.set_num_threads(1)
    print(f"run qtopt-instance-{args.schemes.replace(',', '+')}-{'plain' if args.plain else 'goal_match'}"
          f"-seed{args.seed}")
    print("args " + " ".join(f"{k}={v}" for k, v in asdict(args).items()))
    env = make_env(args, "train", args.seed)
    agent = make_agent(args, env)
    start = time.perf_counter()
    agent.learn(args.timesteps)
    elapsed = time.perf_counter() - start
    print(f"trained {args.timesteps} steps in {elapsed:.1f} s ({args.timesteps / elapsed:.1f} steps/s, "
          f"{agent._n_updates} gradient steps)")
    success, grasp = evaluate(agent, args)
    print(f"eval episodes {args.eval_episodes} instance_success {success:.2f} grasp_success {grasp:.2f}")
    env.close()
    return {"instance_success": success, "grasp_success": grasp, "steps_per_s": args.timesteps / elapsed}


def parse_args(argv: list[str] | None = None) -> Args:
    """Command-line arguments as :class:`Args`."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    for name, default in asdict(Args()).items():
        if isinstance(default, bool):
            parser.add_argument("--" + name.replace("_", "-"), action="store_true")
        else:
            parser.add_argument("--" + name.replace("_", "-"), type=type(default), default=default)
    parser.add_argument("--tiny", action="store_true", help="a smoke-test budget (overrides the sizes above)")
    ns = vars(parser.parse_args(argv))
    if ns.pop("tiny"):
        ns.update(timesteps=12, learning_starts=6, buffer_size=64, eval_episodes=1, n_objects=3)
    return Args(**ns)


if __name__ == "__main__":
    main(parse_args())
