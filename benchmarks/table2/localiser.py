"""grasp2vec's localisation alone, scored as Table 2 scores a learned row: no reinforcement learning at all.

Table 2's rows learn, from their own grasps, which proposal to pick for a goal. What does the frozen embedding
give without any of that? :class:`~g2v_sb3.instance.localise.LocalisingGrasper` (the goal's heatmap over
``phi_spatial`` of the scene; with ``planner="critic"``, the grasp critic's candidate under the heatmap's peak that
most likely holds) makes **one grasp a trial**, with no check and no retry, on exactly Table 2's evaluation trials
(:func:`g2v_sb3.instance.algorithm1.evaluation.evaluate`: the same bins, goals and composite goals as every row of
the preset, 300 trials a cell). The report (:mod:`benchmarks.ablation_report`) pairs rows with it trial by trial
(``localiser_<physics>_<embedding>``): a learned row is worth its training where it beats this.

Writes the trials to ``table2_localiser/<physics>_<embedding>/trials_<cell>.json`` (each cell as it ends: a rerun
reads the finished ones back) and a summary to ``table2_localiser.json``, in the folder of the preset's table.
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor
from types import SimpleNamespace
from typing import Any

import numpy as np

from benchmarks import common
from benchmarks.table2 import BadArgument
from benchmarks.table2.pairing import held_share

#: Table 2's cells: (name, env split, composite goals).
CELLS = (("seen", "train", False), ("unseen", "test", False), ("composite_seen", "train", True),
         ("composite_unseen", "test", True))


class LocaliserPolicy:
    """A :class:`~g2v_sb3.instance.localise.LocalisingGrasper`'s first grasp as Table 2's evaluation calls a
    policy (``grasp``; ``unit_embedding`` and ``critic.conditioning == "embedding"`` for composite goals, which
    command the mean of the goals' unit embeddings, as row 8 is commanded).
    """

    def __init__(self, grasper: Any) -> None:
        self.grasper = grasper
        self.critic = SimpleNamespace(conditioning="embedding")

    def unit_embedding(self, images: np.ndarray) -> np.ndarray:
        """``[B, D]`` unit ``phi_o`` of ``[B, H, W, 3]`` images."""
        return np.stack([self.grasper.goal_embedding(im) for im in np.asarray(images)])

    def grasp(self, env: Any, observation: dict[str, np.ndarray], info: dict[str, Any],
              goal_vector: np.ndarray | None = None, deterministic: bool = True) -> np.ndarray:
        """The pose action of the grasper's plan for the goal image (or ``goal_vector``) in this scene."""
        base = env.unwrapped
        goal = self.grasper.goal_embedding(observation["desired_goal"]) if goal_vector is None else goal_vector
        plan, _ = self.grasper.plan(observation["observation"], info.get("scene_depth"), info["scene_calibration"],
                                    np.asarray(goal, np.float64), workspace=base.pose_workspace)
        return np.asarray(base.pose_action(plan.x, plan.y, plan.yaw))


def cell_trials(job: tuple[dict[str, Any], str, str, bool, int, str, float]) -> list[dict[str, Any]]:
    """One cell's trials: ``(loop config dict, cell name, split, composite, trials, planner, hold power)`` (one
    picklable argument, for a process pool).
    """
    import torch

    from g2v_sb3.instance.algorithm1.config import EVALUATION_SEED, EVALUATION_WORKER, LoopConfig, make_env
    from g2v_sb3.instance.algorithm1.evaluation import evaluate
    from g2v_sb3.instance.localise import LocalisingGrasper
    from g2v_sb3.representation.embedding import Grasp2Vec

    config, _name, split, composite, n_trials, planner, hold_power = job
    torch.set_num_threads(1)
    cfg = LoopConfig.from_dict(config)
    grasper = LocalisingGrasper(Grasp2Vec.pretrained(name=cfg.embedding), planner=planner, hold_power=hold_power)
    env = make_env(split, cfg)
    try:
        return evaluate(LocaliserPolicy(grasper), env, n_trials, EVALUATION_SEED,  # type: ignore[arg-type]
                        EVALUATION_WORKER, cfg.goals_per_eval_bin, composite)
    finally:
        env.close()


def summary(trials: list[dict[str, Any]]) -> dict[str, Any]:
    """Success with its standard error (as the rows report it), and the share of trials whose grasp held something."""
    from g2v_sb3.instance.algorithm1.evaluation import success_rate

    p, se = success_rate(trials)
    return {"success": p, "se": se, "n": len(trials), "held": held_share(trials)}


def folder_name(physics: str, embedding: str, planner: str, hold_power: float) -> str:
    """The trials' folder under ``table2_localiser/`` (the comparisons' name without ``localiser_``)."""
    extra = "" if planner == "critic" else f"_{planner}"
    extra += "" if hold_power == 1.0 else f"_hp{hold_power:g}"
    return f"{physics}_{embedding}{extra}"


def check(args: argparse.Namespace) -> None:
    """Refuse a preset, cells, trials or workers the evaluation cannot run with (naming what was expected); turns
    ``args.cells`` into a list.

    Raises:
        BadArgument: a bad value.
    """
    from benchmarks.ablation import check_preset

    try:
        check_preset(args.preset)
    except ValueError as e:
        raise BadArgument(f"--preset: {e}") from None
    names = [c[0] for c in CELLS]
    if isinstance(args.cells, str):
        args.cells = [c.strip() for c in args.cells.split(",") if c.strip()]
    if not args.cells or any(c not in names for c in args.cells):
        raise BadArgument(f"--cells {','.join(args.cells)!r}: expected a comma-separated list of {names}")
    if args.trials is not None and args.trials < 1:
        raise BadArgument(f"--trials {args.trials}: expected at least 1")
    if args.workers < 1:
        raise BadArgument(f"--workers {args.workers}: expected at least 1")


def localiser(args: argparse.Namespace) -> dict[str, Any]:
    """Evaluate the missing cells, print and write the summary (``args.out``); returns it."""
    from benchmarks.ablation import preset_config

    check(args)
    config = preset_config(args.preset, "8u", args.seed)  # every row of a preset is evaluated on the same bins
    n_trials = args.trials or config.eval_trials
    results = args.out.parent
    folder = results / "table2_localiser" / folder_name(config.physics, str(config.embedding), args.planner,
                                                       args.hold_power)
    folder.mkdir(parents=True, exist_ok=True)
    cells = {name: (split, composite) for name, split, composite in CELLS if name in args.cells}
    done: dict[str, list[dict[str, Any]]] = {}
    for name in cells:
        if (cached := common.kept_trials(folder / f"trials_{name}.json", n_trials)) is not None:
            done[name] = cached
    todo = [n for n in cells if n not in done]
    t0 = time.perf_counter()
    jobs = [(config.to_dict(), n, *cells[n], n_trials, args.planner, args.hold_power) for n in todo]
    with ProcessPoolExecutor(max_workers=min(args.workers, max(len(jobs), 1))) as pool:
        for name, trials in zip(todo, pool.map(cell_trials, jobs), strict=True):
            (folder / f"trials_{name}.json").write_text(json.dumps(trials))  # each cell kept as it ends
            done[name] = trials
    entry: dict[str, Any] = {"preset": args.preset, "physics": config.physics, "embedding": config.embedding,
                             "planner": args.planner, "hold_power": args.hold_power, "trials": n_trials,
                             "folder": folder.relative_to(results).as_posix(), "wall_s": time.perf_counter() - t0,
                             "evaluated": todo, **{n: summary(done[n]) for n in cells}}
    for n in cells:
        s = entry[n]
        print(f"LocalisingGrasper ({args.planner}), one grasp, {n}: {100 * s['success']:.1f} +- {100 * s['se']:.1f} %"
              f" (held something {100 * s['held']:.1f} %, {s['n']} trials)")
    entry.update(common.provenance())
    common.replace_run(args.out, entry, lambda r: r["folder"])
    return entry


__all__ = ["CELLS", "LocaliserPolicy", "cell_trials", "check", "folder_name", "localiser", "summary"]
