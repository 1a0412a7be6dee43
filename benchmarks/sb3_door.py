"""The SB3 front door at instance grasping, measured as Table 2 measures Algorithm 1.

What the mission promises outside code: ``QTOpt`` (an SB3 off-policy algorithm) with
``GoalRelabelingReplayBuffer`` (posthoc labels and grasp2vec's embedding-similarity rewards) on the pose instance env
``g2v/KukaInstanceGrasp-v0``: nothing of Algorithm 1's loop. By default it is the README's call,
``instance_qtopt(make_instance_env())`` (:mod:`g2v_sb3.instance.sb3`: Algorithm 1's critic reading grasp2vec's frozen
scene map and ``phi_o(g)``, the grasp critic's candidates in each observation), trained for 3,076 grasps (as many as
a row of the older ``cpu3k`` table collects). The flags build the other configurations (QT-Opt's own ``QNetwork``:
``--critic qnetwork --scene own``; the goal read by the critic's own CNN: ``--goal image``), through the same
``QTOpt`` call. It then evaluates the greedy policy (``model.predict(obs, deterministic=True)``) on Table 2's
evaluation: the same bins and goals, 300 trials a split, paired trial by trial with a cached row's trials (today's row
8u, ``cpu10k``, by default; its physics and embedding are the door's). Writes ``benchmarks/results/sb3_door.json``.

Usage:
    python benchmarks/sb3_door.py                      # instance_qtopt, 3,076 grasps, beside row 8u
    python benchmarks/sb3_door.py --critic qnetwork --scene own --gradient-steps 1 --batch-size 32 --lr 3e-4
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
#: The cached row the door pairs with by default: today's row 8u (its physics and embedding are the defaults).
DEFAULT_ROW = RESULTS / "ablation_cpu10k" / "row_8u"
SPLITS = {"seen": "train", "unseen": "test"}
#: The physics and embedding of the runs made before the door recorded them (their trials' names omit them).
LEGACY = ("reference", "paper44_64")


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


def recommended(args: argparse.Namespace) -> bool:
    """Whether the flags ask for what :func:`~g2v_sb3.instance.sb3.instance_qtopt` builds (then it builds it)."""
    return (args.goal, args.proposals, args.scene, args.critic) == ("embedding", "critic", "grasp2vec", "goal_match")


def _custom(args: argparse.Namespace, paired: Any, schemes: tuple[str, ...]) -> tuple[Any, Any, Any]:
    """QTOpt with the flags' critic, scene input, goal reading and proposals (what ``instance_qtopt`` fixes)."""
    import torch
    from stable_baselines3.common.env_util import make_vec_env

    from g2v_sb3.instance.proposals import PROPOSALS_KEY, GraspProposals
    from g2v_sb3.qtopt import QTOpt
    from g2v_sb3.representation.embedding import Grasp2Vec
    from g2v_sb3.reward.relabel import GoalRelabelingReplayBuffer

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
    model = QTOpt("MultiInputPolicy", env, buffer_size=args.grasps + 10, learning_starts=args.learning_starts,
                  gradient_steps=args.gradient_steps, batch_size=args.batch_size, learning_rate=args.lr,
                  exploration_fraction=0.5, exploration_final_eps=0.2,
                  replay_buffer_class=GoalRelabelingReplayBuffer,
                  replay_buffer_kwargs={"schemes": schemes, "model": embedder, "seed": args.seed},
                  policy_kwargs=policy_kwargs, seed=args.seed, device="cpu")
    return model, env, embedder


def train(args: argparse.Namespace) -> tuple[Any, dict[str, Any]]:
    """QTOpt + GoalRelabelingReplayBuffer for ``args.grasps`` grasps, as outside code builds them."""
    import torch

    import g2v_envs  # noqa: F401  (registers the ids)
    from g2v_sb3.representation.embedding import Grasp2Vec

    torch.set_num_threads(1)
    paired = row_config(args.row)  # the row's physics and embedding, so the pairing compares like with like
    schemes = tuple(s for s in args.schemes.split(",") if s)
    if recommended(args):  # the README's call, as outside code makes it
        from g2v_sb3.instance.sb3 import instance_qtopt, make_instance_env

        env = make_instance_env(seed=args.seed, physics=paired.physics)
        model = instance_qtopt(env, Grasp2Vec.pretrained(name=paired.embedding), buffer_size=args.grasps + 10,
                               schemes=schemes, learning_starts=args.learning_starts,
                               gradient_steps=args.gradient_steps, batch_size=args.batch_size,
                               learning_rate=args.lr, cache=args.cache, seed=args.seed)
        embedder = model.policy_kwargs["embedder"]  # the CachedEncoder it made
    else:
        model, env, embedder = _custom(args, paired, schemes)
    t0 = time.perf_counter()
    model.learn(args.grasps)
    wall = time.perf_counter() - t0
    env.close()
    cache = {"cache": bool(args.cache)}
    if args.cache:
        cache.update(cache_hits=sum(embedder.hits.values()), cache_misses=sum(embedder.misses.values()))
    return model, {**cache, "call": "instance_qtopt" if recommended(args) else "QTOpt", "grasps": args.grasps,
                   "updates": int(model._n_updates), "train_s": wall,
                   "grasps_per_s": args.grasps / wall, "schemes": list(schemes), "goal": args.goal,
                   "proposals": args.proposals, "scene": args.scene, "critic": args.critic,
                   "batch_size": args.batch_size, "lr": args.lr}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Train, evaluate, pair, print and write."""
    if __package__ in (None, ""):
        sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from benchmarks import common
    from benchmarks.table2.pairing import paired, paired_line, row_trials
    from g2v_sb3.instance.algorithm1.config import EVALUATION_SEED, EVALUATION_WORKER, make_env
    from g2v_sb3.instance.algorithm1.evaluation import evaluate

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], parents=[common.parent_parser(seed=0)])
    p.add_argument("--grasps", type=int, default=3076, help="env steps (one grasp each) of training")
    p.add_argument("--goal", default="embedding", choices=("embedding", "image"))
    p.add_argument("--schemes", default="pl,es")
    p.add_argument("--proposals", default="critic", choices=("critic", "depth", "none"),
                   help="the grasp proposals in the observation (GraspProposals: the grasp critic's ranked candidates, "
                        "or the depth planner's), which QTOpt chooses among and explores with; none: the CEM over "
                        "the whole action box and uniform exploration")
    p.add_argument("--scene", default="grasp2vec", choices=("own", "grasp2vec"),
                   help="the critics' scene input: their own CNN, or grasp2vec's frozen spatial map (as row 8's)")
    p.add_argument("--critic", default="goal_match", choices=("qnetwork", "goal_match"),
                   help="the critics: QT-Opt's QNetwork (the goal added to the scene's features), or Algorithm 1's "
                        "GoalGraspCritic (the goal matched against each cell of grasp2vec's scene map; --scene "
                        "grasp2vec) through QTOptPolicy's q_net_class")
    p.add_argument("--learning-starts", type=int, default=300)
    p.add_argument("--gradient-steps", type=int, default=3, help="gradient steps a grasp (instance_qtopt's: 3)")
    p.add_argument("--batch-size", type=int, default=64, help="tuples a gradient step (instance_qtopt's; QTOpt's: 32)")
    p.add_argument("--lr", type=float, default=1e-3, help="Adam's learning rate (instance_qtopt's; QTOpt's: 3e-4)")
    p.add_argument("--trials", type=int, default=300, help="evaluation trials a split")
    p.add_argument("--row", type=Path, default=DEFAULT_ROW,
                   help="the cached row to pair with (default: benchmarks/results/ablation_cpu10k/row_8u)")
    p.add_argument("--cache", action=argparse.BooleanOptionalAction, default=True,
                   help="wrap the frozen grasp2vec model in CachedEncoder (each distinct image through a tower once); "
                        "--no-cache runs the towers on every batch, as before")
    p.add_argument("--out", type=Path, default=None, help="the JSON (default: sb3_door.json in --results)")
    args = p.parse_args(argv)
    args.out = args.out or common.results_path("sb3_door", args.results)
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
    entry.update(row=common.repo_relative(args.row), physics=config.physics, embedding=config.embedding,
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
            "" if args.batch_size == 32 else f"_b{args.batch_size}") + (
            "" if args.lr == 3e-4 else f"_lr{args.lr:g}") + (
            "" if (config.physics, config.embedding) == LEGACY else f"_{config.physics}_{config.embedding}")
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
                                                           r.get("batch_size", 32), r.get("lr", 3e-4),
                                                           r.get("physics", LEGACY[0]), r.get("embedding", LEGACY[1])))


if __name__ == "__main__":
    main()
