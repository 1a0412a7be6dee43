"""Train QT-Opt on goal-conditioned (instance) grasping with pose control and grasp2vec's goal relabeling.

The env is ``g2v/KukaInstanceGrasp-v0`` with ``control="pose"`` (one top-down grasp per episode). The critic is
``Q(s, a, g)`` with the goal entering as the frozen grasp2vec outcome embedding ``phi_o(g)`` (``--goal embedding``,
as in the paper) or through the critic's own goal-image CNN (``--goal image``). The replay buffer is
``g2v_sb3.reward.relabel.GoalRelabelingReplayBuffer`` (posthoc labels, embedding-similarity rewards, auxiliary goals);
no object identity reaches the learner. Evaluation reports the oracle instance success and the grasp success.

Usage: ``python examples/qtopt_instance.py --timesteps 3000 --schemes pl,es``
"""

from __future__ import annotations

import argparse
import time
from dataclasses import asdict, dataclass

import gymnasium as gym
import torch
from stable_baselines3.common.env_util import make_vec_env

import g2v_envs  # noqa: F401  (registers the ids)
from g2v_sb3.qtopt import QTOpt
from g2v_sb3.representation.cache import CachedEncoder
from g2v_sb3.representation.embedding import Grasp2Vec
from g2v_sb3.reward.relabel import GoalRelabelingReplayBuffer


@dataclass(frozen=True)
class Args:
    """Example settings."""

    timesteps: int = 3_000
    """environment steps (one grasp each) of training"""
    schemes: str = "pl,es"
    """comma-separated relabeling schemes: pl, es, aux"""
    goal: str = "embedding"
    """how the goal enters Q: embedding (frozen phi_o) or image (the critic's own CNN)"""
    image_size: int = 64
    """scene and goal image side (pixels)"""
    n_objects: int = 5
    """objects per bin"""
    buffer_size: int = 10_000
    """replay buffer transitions"""
    learning_starts: int = 300
    """random grasps before the first update"""
    eval_episodes: int = 50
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


def evaluate(model: QTOpt, args: Args) -> tuple[float, float]:
    """Oracle instance success and grasp success of the greedy policy over fresh, seeded episodes."""
    env = gym.make("g2v/KukaInstanceGrasp-v0", control="pose", image_size=args.image_size, n_objects=args.n_objects)
    wins = grasps = 0
    obs, _ = env.reset(seed=10_000 + args.seed)
    for _ in range(args.eval_episodes):
        action, _ = model.predict(obs, deterministic=True)
        _, _, _, _, info = env.step(action)
        wins += int(info["is_success"])
        grasps += int(info["grasp_success"])
        obs, _ = env.reset()
    env.close()
    return wins / max(args.eval_episodes, 1), grasps / max(args.eval_episodes, 1)


def main(args: Args) -> dict[str, float]:
    """Train, evaluate, print and return the figures."""
    torch.set_num_threads(1)
    schemes = tuple(s for s in args.schemes.split(",") if s)
    print(f"run qtopt-instance-{'+'.join(schemes)}-{args.goal}-seed{args.seed}")
    print("args " + " ".join(f"{k}={v}" for k, v in asdict(args).items()))
    env = make_vec_env("g2v/KukaInstanceGrasp-v0", n_envs=1, seed=args.seed,
                       env_kwargs={"control": "pose", "image_size": args.image_size, "n_objects": args.n_objects})
    embedder = load_embedder(args.seed)
    # the critics read phi_o(g) of every replayed goal: CachedEncoder runs each distinct goal image through it once
    policy_kwargs = {"embedder": CachedEncoder(embedder)} if args.goal == "embedding" else {
        "goal_conditioning": "image"}
    model = QTOpt("MultiInputPolicy", env, buffer_size=args.buffer_size, learning_starts=args.learning_starts,
                  exploration_fraction=0.4, replay_buffer_class=GoalRelabelingReplayBuffer,
                  replay_buffer_kwargs={"schemes": schemes, "model": embedder, "seed": args.seed},
                  policy_kwargs=policy_kwargs, seed=args.seed, device="cpu")
    start = time.perf_counter()
    model.learn(args.timesteps)
    elapsed = time.perf_counter() - start
    print(f"trained {args.timesteps} steps in {elapsed:.1f} s ({args.timesteps / elapsed:.1f} steps/s, "
          f"{model._n_updates} gradient steps)")
    success, grasp = evaluate(model, args)
    print(f"eval episodes {args.eval_episodes} instance_success {success:.2f} grasp_success {grasp:.2f}")
    env.close()
    return {"instance_success": success, "grasp_success": grasp, "steps_per_s": args.timesteps / elapsed}


def parse_args(argv: list[str] | None = None) -> Args:
    """Command-line arguments as :class:`Args`."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    for name, default in asdict(Args()).items():
        parser.add_argument("--" + name.replace("_", "-"), type=type(default), default=default)
    parser.add_argument("--tiny", action="store_true", help="a smoke-test budget (overrides the sizes above)")
    ns = vars(parser.parse_args(argv))
    if ns.pop("tiny"):
        ns.update(timesteps=12, learning_starts=6, buffer_size=64, eval_episodes=1, image_size=48, n_objects=3)
    if ns["goal"] not in ("embedding", "image"):
        parser.error(f"--goal {ns['goal']!r}: expected embedding or image")
    return Args(**ns)


if __name__ == "__main__":
    main(parse_args())
