"""How often the first grasp of a bin holds something, planner by planner, on the same seeded bins of each split.

Each bin (``g2v/KukaBinGrasp-v0``, ``control="pose"``, ``depth=True``, 6 objects) is made afresh from its seed for
every planner, so the planners grasp the same scene and their difference is paired bin by bin:

- ``scripted``: the privileged scripted grasp (the simulation's footprint centre and minor axis of the highest
  object: :func:`g2v_envs.scripted.scripted_pose_action`), the reference;
- ``blob_pixel``: today's indiscriminate planner (:func:`~g2v_sb3.instance.depth_grasp.indiscriminate_plan`: a
  random pixel of a random blob, the points within 2.5 cm of it);
- ``segments``: objects segmented from the depth image, the best-scored segment's box centre across its minor axis
  (:func:`~g2v_sb3.instance.depth_grasp.segment_grasps`), depth alone, no simulation truth;
- ``critic``: the candidates of every segment (:func:`~g2v_sb3.instance.depth_grasp.grasp_candidates`), the one
  the shipped grasp-success critic ranks first (:mod:`g2v_sb3.instance.grasp_critic`, trained on its own outcomes
  in bins of seen objects, seeds 20000 on), depth alone.

Writes ``benchmarks/results/grasp_hold.json``. Usage: ``python benchmarks/grasp_hold.py --bins 300 --seed 7000``
(the default seeds are a range the planner was not designed on: bins 1000-1079 of both splits were).
"""

from __future__ import annotations

import argparse
import functools
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

if __package__ in (None, ""):  # run as `python benchmarks/<name>.py`: `benchmarks` is the checkout's, not installed
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import g2v_envs  # noqa: F401, E402  (registers the ids)
from benchmarks.common import add_physics_flag, paired_difference, parent_parser, results_path, write_results  # noqa: E402
from g2v_envs.core import DEFAULT_PHYSICS  # noqa: E402
from g2v_envs.scripted import scripted_pose_action  # noqa: E402
from g2v_sb3.instance.depth_grasp import indiscriminate_plan, segment_grasps  # noqa: E402
from g2v_sb3.instance.grasp_critic import GraspCritic, load_critic, ranked_candidates  # noqa: E402

Planner = Callable[[gym.Env, dict[str, Any], np.random.Generator], np.ndarray]


def _scripted(env: gym.Env, info: dict[str, Any], rng: np.random.Generator) -> np.ndarray:
    return scripted_pose_action(env)


def _blob_pixel(env: gym.Env, info: dict[str, Any], rng: np.random.Generator) -> np.ndarray:
    base: Any = env.unwrapped
    plan = indiscriminate_plan(info["scene_depth"], info["scene_calibration"], rng, base.pose_workspace)
    return base.pose_action(plan.x, plan.y, plan.yaw)


def _segments(env: gym.Env, info: dict[str, Any], rng: np.random.Generator) -> np.ndarray:
    base: Any = env.unwrapped
    found = segment_grasps(info["scene_depth"], info["scene_calibration"], base.pose_workspace)
    if not found:  # nothing stands above the floor: anywhere is as good
        return rng.uniform(-1.0, 1.0, 3).astype(np.float32)
    plan = found[0].plan
    return base.pose_action(plan.x, plan.y, plan.yaw)


def _critic(env: gym.Env, info: dict[str, Any], rng: np.random.Generator) -> np.ndarray:
    base: Any = env.unwrapped
    ranked = ranked_candidates(info["scene_depth"], info["scene_calibration"], base.pose_workspace, _shipped())
    if not ranked:
        return rng.uniform(-1.0, 1.0, 3).astype(np.float32)
    plan = ranked[0][0].plan
    return base.pose_action(plan.x, plan.y, plan.yaw)


@functools.cache
def _shipped() -> GraspCritic:
    return load_critic()


PLANNERS: dict[str, Planner] = {"scripted": _scripted, "blob_pixel": _blob_pixel, "segments": _segments,
                                "critic": _critic}


def first_grasps(split: str, seeds: range, n_objects: int, image_size: int,
                 physics: str = DEFAULT_PHYSICS) -> dict[str, Any]:
    """Every planner's first grasp of every bin: held something or not, and the planner's milliseconds."""
    env = gym.make("g2v/KukaBinGrasp-v0", object_split=split, n_objects=n_objects, image_size=image_size,
                   control="pose", depth=True, physics=physics)
    held: dict[str, dict[int, float]] = {name: {} for name in PLANNERS}
    lifted: dict[str, dict[int, float]] = {name: {} for name in PLANNERS}
    plan_ms: dict[str, list[float]] = {name: [] for name in PLANNERS}
    try:
        for seed in seeds:
            for name, planner in PLANNERS.items():
                _, info = env.reset(seed=seed)
                t0 = time.perf_counter()
                action = planner(env, info, np.random.default_rng(seed))
                plan_ms[name].append(1000 * (time.perf_counter() - t0))
                info = env.step(action)[4]
                held[name][seed] = float(info["grasp_success"])
                # The simulation's truth, for the record: an object rose with the fingers (they can also read
                # "holding" when jammed open on nothing that rises).
                lifted[name][seed] = float(len(info["held_objects"]) > 0)
    finally:
        env.close()
    rates = {}
    for name, h in held.items():
        p = float(np.mean(list(h.values())))
        rates[name] = {"held": p, "se": float(np.sqrt(p * (1 - p) / len(h))), "n": len(h),
                       "lifted": float(np.mean(list(lifted[name].values()))),
                       "plan_ms": float(np.median(plan_ms[name]))}
    paired = {f"{a} - {b}": dict(zip(("mean", "se", "n"), paired_difference(held[a], held[b]), strict=True))
              for a, b in (("critic", "segments"), ("critic", "scripted"), ("segments", "blob_pixel"),
                           ("segments", "scripted"), ("blob_pixel", "scripted"))}
    return {"rates": rates, "paired": paired, "trials": {k: [v[s] for s in seeds] for k, v in held.items()}}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Measure every planner on both splits, print and write the JSON."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], parents=[parent_parser(seed=7000)])
    p.add_argument("--bins", type=int, default=300, help="bins a split (default: 300)")
    p.add_argument("--n-objects", type=int, default=6)
    p.add_argument("--image-size", type=int, default=64)
    add_physics_flag(p)
    p.add_argument("--out", type=Path, default=None, help="the JSON (default: grasp_hold.json in --results)")
    args = p.parse_args(argv)
    args.out = args.out or results_path("grasp_hold", args.results)
    if args.bins < 2:
        p.error(f"--bins={args.bins}: expected at least 2 (the paired differences need two bins)")
    seeds = range(args.seed, args.seed + args.bins)
    t0 = time.perf_counter()
    splits = {split: first_grasps(split, seeds, args.n_objects, args.image_size, args.physics)
              for split in ("train", "test")}
    result = {"settings": vars(args) | {"out": str(args.out), "results": str(args.results)},
              "target_held": 0.85, "splits": splits, "wall_s": time.perf_counter() - t0}
    for split, r in splits.items():
        line = ", ".join(f"{name} {100 * v['held']:.1f} +- {100 * v['se']:.1f} %" for name, v in r["rates"].items())
        pairs = "; ".join(f"{k} {100 * v['mean']:+.1f} +- {100 * v['se']:.1f}" for k, v in r["paired"].items()
                          if k in ("critic - segments", "segments - blob_pixel"))
        print(f"{split}: first grasp held something: {line}; {pairs} points ({args.bins} bins)")
    write_results("grasp_hold", result, out=args.out)
    return result


if __name__ == "__main__":
    main(sys.argv[1:])
