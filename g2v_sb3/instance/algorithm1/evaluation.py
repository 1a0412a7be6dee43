"""Algorithm 1's evaluation: greedy instance-grasping trials on seeded bins, goals made as training makes them.

Early stopping as the paper reports it: the loop scores the critic on fresh bins of seen objects every
``validate_every`` chunks, and the best checkpoint is evaluated on both splits (goals from the bin's indiscriminate
phase, kept only if they show one object, so that success is defined).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from g2v_envs.goals import outcome_goals as goal_set
from g2v_envs.info import lifted_objects
from g2v_envs.protocol import bin_seed
from g2v_sb3.instance.algorithm1.collector import indiscriminate_action
from g2v_sb3.instance.algorithm1.config import EVALUATION_SEED, EVALUATION_WORKER, LoopConfig, make_env
from g2v_sb3.instance.critic import InstanceGraspPolicy


def outcome_goals(env: gym.Env, info: dict[str, Any], rng: np.random.Generator, n_goals: int,
                  max_tries: int) -> tuple[list[np.ndarray], list[int]]:
    """Evaluation goals made as training makes them: indiscriminate grasps of the bin
    (:func:`~g2v_sb3.instance.algorithm1.collector.indiscriminate_action`, drawing from ``rng``), keeping the outcome
    images that show one object (each of another object; the identity is the evaluation's, never a learner's), by
    :func:`g2v_envs.goals.outcome_goals`. Leaves the env after a grasp (objects are dropped back at the next reset).
    """
    def grasper(scene: dict[str, Any] | None, _found: Sequence[int]) -> np.ndarray:
        if scene is None:  # only the first grasp's info comes from the caller
            raise ValueError("info=None: the indiscriminate grasper reads the depth image of the reset's info")
        return indiscriminate_action(env, scene, rng)

    return goal_set(env, grasper, n_goals, max_tries, info)


def evaluate(policy: InstanceGraspPolicy, env: gym.Env, n_trials: int, seed: int, worker: int,
             goals_per_bin: int = 3, composite: bool = False, max_goal_tries: int = 8,
             progress: Callable[[int], None] | None = None) -> list[dict[str, Any]]:
    """Greedy instance-grasping trials: per bin, goals from its indiscriminate grasps (:func:`outcome_goals`),
    then one policy grasp per goal (``composite``: per pair of goals, commanded with the mean of their unit
    embeddings, a success if either rose).

    Returns:
        One record per trial: ``bin_seed``, ``goals`` (object ids), ``held``, ``success``.
    """
    trials: list[dict[str, Any]] = []
    b = 0
    while len(trials) < n_trials:
        seed_b = bin_seed(seed, worker, b)
        b += 1
        _, info = env.reset(seed=seed_b)
        rng = np.random.default_rng(np.random.SeedSequence(seed_b, spawn_key=(5,)))
        images, ids = outcome_goals(env, info, rng, goals_per_bin, max_goal_tries)
        commands = [[i, i + 1] for i in range(len(ids) - 1)] if composite else [[i] for i in range(len(ids))]
        for members in commands:
            if len(trials) >= n_trials:
                break
            # The env is not told the goal's identity (an object can roll out of the tray when it is dropped
            # back, and the env refuses an absent goal); a trial whose goal left the bin is not counted.
            obs, info = env.reset(options={"goal_image": images[members[0]], "goal_object": -1})
            if not set(ids[i] for i in members) <= set(info["object_ids"]):
                continue
            goal_vector = None
            if composite and policy.critic.conditioning == "embedding":
                goal_vector = policy.unit_embedding(np.stack([images[i] for i in members])).mean(0)
            action = policy.grasp(env, obs, info, goal_vector=goal_vector, deterministic=True)
            _, _, _, _, step_info = env.step(action)
            held = lifted_objects(step_info) if step_info["grasp_success"] else []
            goal_ids = [ids[i] for i in members]
            trials.append({"bin_seed": seed_b, "goals": goal_ids, "held": held,
                           "success": bool(set(held) & set(goal_ids))})
            if progress is not None:
                progress(len(trials))
    return trials


def success_rate(trials: Sequence[dict[str, Any]]) -> tuple[float, float]:
    """(success rate, its standard error)."""
    s = np.array([t["success"] for t in trials], dtype=np.float64)
    if s.size == 0:
        return float("nan"), float("nan")
    p = float(s.mean())
    return p, float(np.sqrt(max(p * (1 - p), 1e-12) / s.size))


def evaluate_file(args: tuple[str, dict[str, Any], str, int, bool]) -> list[dict[str, Any]]:
    """:func:`evaluate` of a saved policy on the evaluation bins: ``(policy file, config dict, split, trials,
    composite)`` (one picklable argument, for a process pool).
    """
    path, config, split, n_trials, composite = args
    torch.set_num_threads(1)
    cfg = LoopConfig.from_dict(config)
    env = make_env(split, cfg)
    try:
        return evaluate(InstanceGraspPolicy.load(path), env, n_trials, EVALUATION_SEED, EVALUATION_WORKER,
                        cfg.goals_per_eval_bin, composite)
    finally:
        env.close()


__all__ = ["evaluate", "evaluate_file", "outcome_goals", "success_rate"]
