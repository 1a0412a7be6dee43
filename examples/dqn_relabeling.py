"""Train stock SB3 DQN on goal-conditioned grasping with grasp2vec's goal-relabeling replay buffer.

The env is ``g2v/KukaInstanceGrasp-v0`` with the anchor's discrete closed-loop control; the buffer relabels with
the paper's schemes (posthoc labels, embedding-similarity rewards, auxiliary goals). No object identity reaches
the learner unless ``--oracle`` is given (the upper-bound baseline). Evaluation reports the oracle success rate.

Usage: ``python examples/dqn_relabeling.py --timesteps 20000 --schemes pl,es``
"""

from __future__ import annotations

import argparse
import time
from collections import Counter
from dataclasses import asdict, dataclass

import gymnasium as gym
import torch
from stable_baselines3 import DQN
from stable_baselines3.common.env_util import make_vec_env

import g2v_envs  # noqa: F401  (registers the ids)
from g2v_sb3.representation.embedding import Grasp2Vec
from g2v_sb3.reward.relabel import GoalRelabelingReplayBuffer, Label


@dataclass(frozen=True)
class Args:
    """Example settings."""

    timesteps: int = 20_000
    """environment steps of training"""
    schemes: str = "pl,es"
    """comma-separated relabeling schemes: pl, es, aux (empty with --oracle: the oracle baseline)"""
    aux_reward: str = "es"
    """reward of auxiliary goals: es (embedding similarity) or zero (the paper's Aux(0))"""
    oracle: bool = False
    """score goals by the simulation's identities (upper bound)"""
    image_size: int = 64
    """scene image side (pixels; at least 36 for SB3's CNN)"""
    outcome_size: int = 64
    """goal and outcome image side (the shipped embedding's: 64)"""
    n_objects: int = 5
    """objects per bin"""
    buffer_size: int = 20_000
    """replay buffer transitions"""
    learning_starts: int = 1_000
    """steps before the first update (more than one episode)"""
    eval_episodes: int = 20
    """greedy evaluation episodes after training"""
    seed: int = 0


def load_embedder(seed: int) -> Grasp2Vec:
    """The shipped grasp2vec weights, or an untrained model (with a warning) where none are shipped yet."""
    try:
        return Grasp2Vec.pretrained()
    except FileNotFoundError as e:
        print(f"warning: {e}; using an untrained Grasp2Vec, so embedding rewards are arbitrary")
        torch.manual_seed(seed)
        return Grasp2Vec().eval()


def evaluate(model: DQN, args: Args) -> tuple[float, float]:
    """Oracle success and grasp success of the greedy policy over ``args.eval_episodes`` fresh episodes."""
    env = gym.make("g2v/KukaInstanceGrasp-v0", control="discrete", image_size=args.image_size,
                   outcome_size=args.outcome_size, n_objects=args.n_objects)
    wins = grasps = 0
    for episode in range(args.eval_episodes):
        obs, _ = env.reset(seed=10_000 + args.seed * 1_000 + episode)
        done = False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        wins += int(info["is_success"])
        grasps += int(info["grasp_success"])
    env.close()
    return wins / max(args.eval_episodes, 1), grasps / max(args.eval_episodes, 1)


def main(args: Args) -> dict[str, float]:
    """Train, evaluate, print and return the figures."""
    torch.set_num_threads(1)
    schemes = tuple(s for s in args.schemes.split(",") if s)
    run = f"dqn-{'+'.join(schemes) or 'none'}{'-oracle' if args.oracle else ''}-seed{args.seed}"
    print(f"run {run}")
    print("args " + " ".join(f"{k}={v}" for k, v in asdict(args).items()))
    env = make_vec_env("g2v/KukaInstanceGrasp-v0", n_envs=1, seed=args.seed,
                       env_kwargs={"control": "discrete", "image_size": args.image_size,
                                   "outcome_size": args.outcome_size, "n_objects": args.n_objects})
    buffer_kwargs = {"schemes": schemes, "aux_reward": args.aux_reward, "oracle": args.oracle, "seed": args.seed,
                     "model": None if args.oracle else load_embedder(args.seed)}
    model = DQN("MultiInputPolicy", env, buffer_size=args.buffer_size, learning_starts=args.learning_starts,
                batch_size=32, train_freq=4, target_update_interval=500, exploration_fraction=0.3,
                replay_buffer_class=GoalRelabelingReplayBuffer, replay_buffer_kwargs=buffer_kwargs,
                seed=args.seed, device="cpu")
    start = time.perf_counter()
    model.learn(args.timesteps)
    elapsed = time.perf_counter() - start
    print(f"trained {args.timesteps} steps in {elapsed:.1f} s ({args.timesteps / elapsed:.1f} steps/s)")

    buffer = model.replay_buffer
    assert isinstance(buffer, GoalRelabelingReplayBuffer)  # noqa: S101 - built from replay_buffer_class
    n_stored = buffer.size() * buffer.n_envs
    per_transition = buffer.nbytes() / max(n_stored, 1)
    labels = Counter(Label(int(k)).name.lower() for k in buffer.sample_labeled(256).labels)
    print(f"buffer {n_stored} transitions, {per_transition:.0f} bytes/transition, sampled labels "
          + " ".join(f"{k}={labels.get(k, 0)}" for k in ("commanded", "posthoc", "auxiliary")))
    success, grasp = evaluate(model, args)
    print(f"eval episodes {args.eval_episodes} instance_success {success:.2f} grasp_success {grasp:.2f}")
    env.close()
    return {"instance_success": success, "grasp_success": grasp, "bytes_per_transition": per_transition,
            "steps_per_s": args.timesteps / elapsed}


def parse_args(argv: list[str] | None = None) -> Args:
    """Command-line arguments as :class:`Args`."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    for name, default in asdict(Args()).items():
        flag = "--" + name.replace("_", "-")
        if isinstance(default, bool):
            parser.add_argument(flag, action="store_true")
        else:
            parser.add_argument(flag, type=type(default), default=default)
    parser.add_argument("--tiny", action="store_true", help="a smoke-test budget (overrides the sizes above)")
    ns = vars(parser.parse_args(argv))
    if ns.pop("tiny"):
        ns.update(timesteps=48, learning_starts=16, buffer_size=256, eval_episodes=1, image_size=48, n_objects=3)
    return Args(**ns)


if __name__ == "__main__":
    main(parse_args())
