"""A candidate faster physics for a pose grasp, paired bin by bin with today's: the first grasp's hold and its time.

Issue 28 needs a pose grasp ~1.75x faster, and the grasp is ~88 % physics (``benchmarks/profile_grasp.py``,
``benchmarks/substep_cost.py``). The candidate changes the world's grasp budget (``GraspWorld.timing``: close in 40
substeps not 60, lift 10 cm in 100 not 150, descend at 1.0 mm a substep not 0.7) and the solver (10 iterations a
substep while grasping, not 20). For each seeded bin of each split (``g2v/KukaBinGrasp-v0``, pose control, 6
objects) both worlds grasp the highest object with the privileged scripted grasp, in alternating order; the script
reports how often each first grasp held something (the simulation's truth: an object rose with the lift), the
paired difference with its standard error, the share of bins with the same outcome, and the milliseconds of the
grasp step. Writes ``benchmarks/results/physics_candidate.json``. Nothing in the envs changes: this measures.

    python benchmarks/physics_candidate.py [--bins 300 --seed 50000]
"""

from __future__ import annotations

import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

if __package__ in (None, ""):  # run as `python benchmarks/<name>.py`: `benchmarks` is the checkout's, not installed
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import g2v_envs  # noqa: F401  (registers the ids)
from benchmarks.common import parse_script_args, results_path, write_results
from g2v_envs.core import GraspTiming
from g2v_envs.scripted import scripted_pose_action

RESULTS = results_path("physics_candidate")
#: The candidate: the grasp budget and the solver iterations while grasping.
CANDIDATE_TIMING = GraspTiming(close=40, lift=100, descend_per_substep=0.001)
CANDIDATE_SOLVER_ITERATIONS = 10


@dataclass
class Args:
    """Benchmark settings."""

    bins: int = 300
    """seeded bins a split"""
    seed: int = 50000
    """first bin seed (a range no physics setting was chosen on)"""
    out: Path = RESULTS
    """where the JSON goes"""


def make(split: str, candidate: bool) -> gym.Env:
    """A pose env of ``split``; with ``candidate``, its world set to the candidate physics."""
    env = gym.make("g2v/KukaBinGrasp-v0", control="pose", n_objects=6, image_size=64, object_split=split,
                   disable_env_checker=True)
    if candidate:
        world = env.unwrapped.world  # type: ignore[attr-defined]
        world.timing = CANDIDATE_TIMING
        world.sim.n_solver_iterations = CANDIDATE_SOLVER_ITERATIONS  # kept across the world's rebuilds
        world.sim.set_solver_iterations()
    return env


def measure(split: str, args: Args) -> dict[str, Any]:
    """Both physics on the same bins of ``split``."""
    envs = {False: make(split, False), True: make(split, True)}
    held: dict[bool, list[bool]] = {False: [], True: []}
    lifted: dict[bool, list[tuple[int, ...]]] = {False: [], True: []}
    seconds = {False: 0.0, True: 0.0}
    try:
        for k in range(args.bins):
            for candidate in ((False, True) if k % 2 == 0 else (True, False)):
                env = envs[candidate]
                env.reset(seed=args.seed + k)
                action = scripted_pose_action(env)
                t0 = time.perf_counter()
                info = env.step(action)[4]
                seconds[candidate] += time.perf_counter() - t0
                lifted[candidate].append(tuple(int(o) for o in info["held_objects"]))
                held[candidate].append(bool(info["held_objects"]))
    finally:
        for env in envs.values():
            env.close()
    d = np.array(held[True], float) - np.array(held[False], float)
    return {"bins": args.bins, "held_today": float(np.mean(held[False])), "held_candidate": float(np.mean(held[True])),
            "difference": float(d.mean()), "difference_se": float(d.std(ddof=1) / np.sqrt(len(d))),
            "same_outcome": float(np.mean([a == b for a, b in zip(lifted[False], lifted[True], strict=True)])),
            "ms_grasp_today": 1e3 * seconds[False] / args.bins, "ms_grasp_candidate": 1e3 * seconds[True] / args.bins,
            "speedup": seconds[False] / seconds[True]}


def main(args: Args) -> dict[str, Any]:
    """Measure both splits, print and write."""
    splits = {}
    for name, split in (("seen", "train"), ("unseen", "test")):
        r = splits[name] = measure(split, args)
        print(f"{name}: first grasp held {100 * r['held_today']:.1f} % today, {100 * r['held_candidate']:.1f} % with "
              f"the candidate ({100 * r['difference']:+.1f} +- {100 * r['difference_se']:.1f} paired, same outcome in "
              f"{100 * r['same_outcome']:.0f} %); grasp step {r['ms_grasp_today']:.0f} -> "
              f"{r['ms_grasp_candidate']:.0f} ms ({r['speedup']:.2f}x)", flush=True)
    settings = {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(args).items()}
    result = {"candidate": {"timing": asdict(CANDIDATE_TIMING), "solver_iterations": CANDIDATE_SOLVER_ITERATIONS},
              "splits": splits, "settings": settings}
    write_results("physics_candidate", result, out=args.out)
    return result


if __name__ == "__main__":
    main(parse_script_args(Args, "physics_candidate", __doc__))
