"""The envs' two physics, paired bin by bin: the first grasp's hold and its time, ``"fast"`` against ``"reference"``.

The envs needed a pose grasp ~1.75x faster, and the grasp is ~88 % physics (``benchmarks/studies/profile_grasp.py``,
``benchmarks/studies/substep_cost.py``). ``physics="fast"`` (:data:`g2v_envs.core.PHYSICS`, the envs' default since
2026-12-23) closes in 40 substeps, not 60, and solves with 10 iterations a substep, not 20. The script's first
candidate also lifted in 100 substeps, not 150, and descended at 1.0 mm a substep, not 0.7: both saved substeps by
not finishing the motion (the arm short of its lift, the fingers closing ~13 mm above the commanded pose), which the
first grasp's hold rate here did not show (``--lift 100 --descend 0.001`` measure that candidate again; the
descent and lift are checked in ``tests/test_physics.py``);
``"reference"`` is the physics of every figure before. For each seeded bin of each split (``g2v/KukaBinGrasp-v0``,
pose control, 6 objects) both grasp the highest object with the privileged scripted grasp, in alternating order;
the script reports how often each first grasp held something (the simulation's truth: an object rose with the
lift), the paired difference with its standard error, the share of bins with the same outcome, how often the
gripper's own signal (``grasp_success``, what the self-supervised learners see) agrees with that truth, and the
milliseconds of the grasp step. Writes ``benchmarks/studies/results/physics_candidate.json``.

    python benchmarks/studies/physics_candidate.py [--bins 500 --seed 50000]
"""

from __future__ import annotations

import sys
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

if __package__ in (None, ""):  # run as `python benchmarks/studies/<name>.py`: the checkout's root on the path
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import g2v_envs  # noqa: F401  (registers the ids)
from benchmarks.common import STUDIES_RESULTS, results_path, write_results
from benchmarks.studies.flags import parse_script_args
from g2v_envs.core import PHYSICS, GraspTiming
from g2v_envs.scripted import scripted_pose_action

RESULTS = results_path("physics_candidate", STUDIES_RESULTS)


@dataclass
class Args:
    """Benchmark settings."""

    bins: int = 500
    """seeded bins a split"""
    seed: int = 50000
    """first bin seed (a range no physics setting was chosen on)"""
    lift: int | None = None
    """substeps of the fast physics' lift (None: its own, 150)"""
    descend: float | None = None
    """the fast physics' descent, metres a substep (None: its own, 0.0007)"""
    out: Path = RESULTS
    """where the JSON goes"""


def _timing(args: Args) -> GraspTiming:
    timing = PHYSICS["fast"].timing
    if args.lift is not None:
        timing = replace(timing, lift=args.lift)
    if args.descend is not None:
        timing = replace(timing, descend_per_substep=args.descend)
    return timing


def make(split: str, candidate: bool, args: Args) -> gym.Env:
    """A pose env of ``split``: ``physics="fast"`` (its lift and descent as ``args`` ask) with ``candidate``, else
    ``"reference"``.
    """
    env = gym.make("g2v/KukaBinGrasp-v0", control="pose", n_objects=6, image_size=64, object_split=split,
                   physics="fast" if candidate else "reference", disable_env_checker=True)
    if candidate:
        world = env.unwrapped.world  # type: ignore[attr-defined]
        world.timing = _timing(args)
    return env


def measure(split: str, args: Args) -> dict[str, Any]:
    """Both physics on the same bins of ``split``."""
    envs = {False: make(split, False, args), True: make(split, True, args)}
    held: dict[bool, list[bool]] = {False: [], True: []}
    agree: dict[bool, list[bool]] = {False: [], True: []}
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
                agree[candidate].append(bool(info["grasp_success"]) == bool(info["held_objects"]))
    finally:
        for env in envs.values():
            env.close()
    d = np.array(held[True], float) - np.array(held[False], float)
    return {"bins": args.bins, "held_reference": float(np.mean(held[False])),
            "held_fast": float(np.mean(held[True])),
            "difference": float(d.mean()), "difference_se": float(d.std(ddof=1) / np.sqrt(len(d))),
            "same_outcome": float(np.mean([a == b for a, b in zip(lifted[False], lifted[True], strict=True)])),
            "ms_grasp_reference": 1e3 * seconds[False] / args.bins, "ms_grasp_fast": 1e3 * seconds[True] / args.bins,
            "speedup": seconds[False] / seconds[True], "signal_agrees_reference": float(np.mean(agree[False])),
            "signal_agrees_fast": float(np.mean(agree[True]))}


def main(args: Args) -> dict[str, Any]:
    """Measure both splits, print and write."""
    splits = {}
    for name, split in (("seen", "train"), ("unseen", "test")):
        r = splits[name] = measure(split, args)
        print(f"{name}: first grasp held {100 * r['held_reference']:.1f} % with reference physics, "
              f"{100 * r['held_fast']:.1f} % with fast physics ({100 * r['difference']:+.1f} +- "
              f"{100 * r['difference_se']:.1f} paired, same outcome in "
              f"{100 * r['same_outcome']:.0f} %); grasp step {r['ms_grasp_reference']:.0f} -> "
              f"{r['ms_grasp_fast']:.0f} ms ({r['speedup']:.2f}x); the gripper's signal is the truth in "
              f"{100 * r['signal_agrees_reference']:.1f} / {100 * r['signal_agrees_fast']:.1f} %", flush=True)
    settings = {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(args).items()}
    timing = _timing(args)
    result = {"candidate": {"physics": "fast", "timing": asdict(timing),
                            "solver_iterations": PHYSICS["fast"].solver_iterations}, "today": "reference",
              "splits": splits, "settings": settings}
    write_results("physics_candidate", result, out=args.out)
    return result


if __name__ == "__main__":
    main(parse_script_args(Args, "physics_candidate", __doc__))
