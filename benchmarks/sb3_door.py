"""The SB3 front door at instance grasping, measured as Table 2 measures Algorithm 1.

What the mission promises outside code: ``QTOpt`` (an SB3 off-policy algorithm) with
``GoalRelabelingReplayBuffer`` (posthoc labels and grasp2vec's embedding-similarity rewards) on the pose instance env
``g2v/KukaInstanceGrasp-v0``, as ``examples/qtopt_instance.py`` builds it: nothing of Algorithm 1's loop. This
trains it for as many grasps as a cpu-preset row of Table 2 collects (3,076), the goal read by the frozen
``phi_o(g)`` (row 8's conditioning) or by the critic's own CNN (``--goal image``: rows 2-7's), then evaluates its
greedy policy (``model.predict(obs, deterministic=True)``) on Table 2's evaluation: the same bins and goals (made from
the bin's own indiscriminate grasps), 300 trials a split, paired trial by trial with a cached row's trials
(row 8's by default; the row is re-evaluated where its cached trials are an earlier version's bins). Writes
``benchmarks/results/sb3_door.json``.

Usage:
    python benchmarks/sb3_door.py [--grasps 3076] [--goal embedding] [--schemes pl,es] [--proposals critic]
        [--scene grasp2vec --critic goal_match]   # Algorithm 1's critic through QTOptPolicy(q_net_class=...)
    python benchmarks/sb3_door.py --grasps 40 --trials 6 --learning-starts 20 --out /tmp/door.json   # a smoke run
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
SPLITS = {"seen": "train", "unseen": "test"}


class SB3Grasper:
    """An SB3 model in the shape Algorithm 1's :func:`~g2v_sb3.instance.algorithm1.evaluation.evaluate` calls: its
    greedy action for the env's observation, nothing else (no proposals, no depth).
    """

    def __init__(self, model: Any, conditioning: str, proposals: str = "none", n_proposals: int = 16) -> None:
        self.model = model
        self.critic = SimpleNamespace(conditioning=conditioning)
        self.proposals, self.n_proposals = proposals, n_proposals

    def grasp(self, env: Any, obs: dict[str, np.ndarray], info: dict[str, Any], goal_vector: Any = None,
              deterministic: bool = True) -> np.ndarray:
        """The model's action for ``obs``, with the proposals of :class:`GraspProposals` added where it was trained
        with them (the same function of the scene's ``info``).
        """
        if goal_vector is not None:
            raise ValueError("goal_vector: the SB3 door reads one goal image (no composite goals)")
        if self.proposals != "none":
            from g2v_sb3.instance.proposals import PROPOSALS_KEY, pose_proposals

            obs = {**obs, PROPOSALS_KEY: pose_proposals(env, info, self.n_proposals, self.proposals)}
        action, _ = self.model.predict(obs, deterministic=deterministic)
        return np.asarray(action)


def row_config(folder: Path) -> Any:
    """The :class:`~g2v_sb3.instance.algorithm1.LoopConfig` of the cached row in ``folder`` (its physics and its
    grasp2vec weights are the ones the door trains and is evaluated with, so that the pairing compares like with
    like).
    """
    from g2v_sb3.instance.algorithm1 import LoopConfig

    config = json.loads((folder / "result.json").read_text())["config"]
    config.pop("row", None)  # rows cached before runs named their settings
    return LoopConfig.from_dict(config)


def train(args: argparse.Namespace) -> tuple[Any, dict[str, Any]]:
    """QTOpt + GoalRelabelingReplayBuffer for ``args.grasps`` grasps, as outside code builds them."""
    import torch
    from stable_baselines3.common.env_util import make_vec_env

    import g2v_envs  # noqa: F401  (registers the ids)
    from g2v_sb3.instance.proposals import PROPOSALS_KEY, GraspProposals
    from g2v_sb3.qtopt import QTOpt
    from g2v_sb3.representation.embedding import Grasp2Vec
    from g2v_sb3.reward.relabel import GoalRelabelingReplayBuffer

    torch.set_num_threads(1)
    paired = row_config(args.row)  # the row's physics and embedding, so the pairing compares like with like
    embedder: Any = Grasp2Vec.pretrained(name=paired.embedding)
    if args.cache:  # each distinct scene and goal image through the frozen towers once, not once a batch
        from g2v_sb3.representation.cache import CachedEncoder

        embedder = CachedEncoder(embedder)
    with_proposals = args.proposals != "none"
    env = make_vec_env("g2v/KukaInstanceGrasp-v0", n_envs=1, seed=args.seed,
                       env_kwargs={"control": "pose", "image_size": 64, "n_objects": 5, "object_split": "train",
                                   "depth": with_proposals, "physics": paired.physics},
                       wrapper_class=GraspProposals if with_proposals else None,
                       wrapper_kwargs={"n": 16, "source": args.proposals, "seed": args.seed}
                       if with_proposals else None)
    policy_kwargs: dict[str, Any] = {"embedder": embedder} if args.goal == "embedding" else {
        "goal_conditioning": "image"}
    if with_proposals:
        policy_kwargs["proposals_key"] = PROPOSALS_KEY
    if args.scene == "grasp2vec":  # the critics read grasp2vec's frozen spatial scene map (row 8's scene input)
        policy_kwargs["scene_encoder"] = embedder
    if args.critic == "goal_match":  # Algorithm 1's critic: the goal vector dotted with each cell of the scene map
        from g2v_sb3.instance.critic import GoalGraspCritic

        with torch.no_grad():
            scene = env.observation_space["observation"]  # type: ignore[index]
            d, grid = embedder.scene_spatial(np.zeros((1, *scene.shape), np.uint8)).shape[1:3]
        policy_kwargs["q_net_class"] = GoalGraspCritic
        policy_kwargs["q_net_kwargs"] = {"conditioning": args.goal, "scene": "grasp2vec", "feature_dim": int(d),
                                         "grid": int(grid), "goal_encoder": "pooled"}
    schemes = tuple(s for s in args.schemes.split(",") if s)
    model = QTOpt("MultiInputPolicy", env, buffer_size=args.grasps + 10, learning_starts=args.learning_starts,
                  gradient_steps=args.gradient_steps, batch_size=args.batch_size, learning_rate=args.lr,
                  exploration_fraction=0.5, exploration_final_eps=0.2,
                  replay_buffer_class=GoalRelabelingReplayBuffer,
                  replay_buffer_kwargs={"schemes": schemes, "model": embedder, "seed": args.seed},
                  policy_kwargs=policy_kwargs, seed=args.seed, device="cpu")
    t0 = time.perf_counter()
    model.learn(args.grasps)
    wall = time.perf_counter() - t0
    env.close()
    cache = {"cache": bool(args.cache)}
    if args.cache:
        cache.update(cache_hits=sum(embedder.hits.values()), cache_misses=sum(embedder.misses.values()))
    return model, {**cache, "grasps": args.grasps, "updates": int(model._n_updates), "train_s": wall,
                   "grasps_per_s": args.grasps / wall, "schemes": list(schemes), "goal": args.goal,
                   "proposals": args.proposals, "scene": args.scene, "critic": args.critic,
                   "batch_size": args.batch_size, "lr": args.lr}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Train, evaluate, pair, print and write."""
    if __package__ in (None, ""):
        sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from benchmarks import common
    from benchmarks.proposer_swap import paired, paired_line, row_trials
    from g2v_sb3.instance.algorithm1.config import EVALUATION_SEED, EVALUATION_WORKER, make_env
    from g2v_sb3.instance.algorithm1.evaluation import evaluate

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--grasps", type=int, default=3076, help="env steps (one grasp each) of training")
    p.add_argument("--goal", default="embedding", choices=("embedding", "image"))
    p.add_argument("--schemes", default="pl,es")
    p.add_argument("--proposals", default="critic", choices=("critic", "depth", "none"),
                   help="the grasp proposals in the observation (GraspProposals: the grasp critic's ranked candidates, "
                        "or the depth planner's), which QTOpt chooses among and explores with; none: the CEM over "
                        "the whole action box and uniform exploration")
    p.add_argument("--scene", default="own", choices=("own", "grasp2vec"),
                   help="the critics' scene input: their own CNN, or grasp2vec's frozen spatial map (as row 8's)")
    p.add_argument("--critic", default="qnetwork", choices=("qnetwork", "goal_match"),
                   help="the critics: QT-Opt's QNetwork (the goal added to the scene's features), or Algorithm 1's "
                        "GoalGraspCritic (the goal matched against each cell of grasp2vec's scene map; --scene "
                        "grasp2vec) through QTOptPolicy's q_net_class")
    p.add_argument("--learning-starts", type=int, default=300)
    p.add_argument("--gradient-steps", type=int, default=1, help="gradient steps a grasp (row 8: 3)")
    p.add_argument("--batch-size", type=int, default=32, help="tuples a gradient step (QTOpt's default; row 8: 64)")
    p.add_argument("--lr", type=float, default=3e-4, help="Adam's learning rate (QTOpt's default; row 8: 1e-3)")
    p.add_argument("--trials", type=int, default=300, help="evaluation trials a split")
    p.add_argument("--row", type=Path, default=RESULTS / "ablation_cpu" / "row_8", help="the cached row to pair with")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--cache", action=argparse.BooleanOptionalAction, default=True,
                   help="wrap the frozen grasp2vec model in CachedEncoder (each distinct image through a tower once); "
                        "--no-cache runs the towers on every batch, as before")
    p.add_argument("--out", type=Path, default=RESULTS / "sb3_door.json")
    args = p.parse_args(argv)
    if args.batch_size < 1 or not args.lr > 0:
        p.error(f"--batch-size {args.batch_size}, --lr {args.lr}: expected >= 1 and > 0")
    if args.critic == "goal_match" and args.scene != "grasp2vec":
        p.error(f"--critic goal_match with --scene {args.scene}: expected --scene grasp2vec (the critic matches the "
                "goal against grasp2vec's scene map)")
    if args.grasps < 1 or args.trials < 1 or not 0 <= args.learning_starts < args.grasps:
        p.error(f"--grasps {args.grasps}, --trials {args.trials}, --learning-starts {args.learning_starts}: "
                "expected >= 1, >= 1 and in [0, grasps)")
    model, entry = train(args)
    print(f"trained {entry['grasps']} grasps, {entry['updates']} updates in {entry['train_s']:.0f} s "
          f"({entry['grasps_per_s']:.2f} grasps/s)", flush=True)
    row = json.loads((args.row / "result.json").read_text())
    row["config"].pop("row", None)  # rows cached before runs named their settings
    config = row_config(args.row)
    grasper = SB3Grasper(model, "embedding" if args.goal == "embedding" else "image", args.proposals)
    root = Path(__file__).resolve().parents[1]
    where = args.row.resolve()
    entry.update(row=str(where.relative_to(root)) if where.is_relative_to(root) else str(where),
                 gradient_steps=args.gradient_steps, seed=args.seed, date=time.strftime("%Y-%m-%d"))
    for name, split in SPLITS.items():
        t0 = time.perf_counter()
        env = make_env(split, config)
        try:
            trials = evaluate(grasper, env, args.trials, EVALUATION_SEED, EVALUATION_WORKER,  # type: ignore[arg-type]
                              config.goals_per_eval_bin)
        finally:
            env.close()
        kept = args.out.parent / args.out.stem
        kept.mkdir(parents=True, exist_ok=True)
        tag = f"{args.goal}_{'+'.join(entry['schemes'])}_{args.grasps}" + (
            "" if args.proposals == "none" else f"_{args.proposals}") + ("" if args.scene == "own" else "_g2vscene") + (
            "" if args.critic == "qnetwork" else f"_{args.critic}") + (
            "" if args.gradient_steps == 1 else f"_x{args.gradient_steps}") + (
            "" if args.batch_size == 32 else f"_b{args.batch_size}") + ("" if args.lr == 3e-4 else f"_lr{args.lr:g}")
        (kept / f"trials_{tag}_{name}.json").write_text(
            json.dumps(trials))
        own, source = row_trials(args.row, row["config"], name, trials)
        entry[name] = {**paired(trials, own), "row_trials": source, "wall_s": time.perf_counter() - t0}
        print(f"SB3 door ({args.goal}, {args.schemes}, proposals {args.proposals}, scene {args.scene}, critic "
              f"{args.critic}), {name}: "
              f"{paired_line(entry[name])}", flush=True)
    return common.replace_run(args.out, entry, lambda r: (r["goal"], r["schemes"], r["grasps"],
                                                           r.get("proposals", "none"), r.get("scene", "own"),
                                                           r.get("critic", "qnetwork"), r.get("gradient_steps", 1),
                                                           r.get("batch_size", 32), r.get("lr", 3e-4)))


if __name__ == "__main__":
    main()
