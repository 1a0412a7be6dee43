"""The envs' two physics side by side, on one core: Algorithm 1's collector's grasps/s and the env's episodes/s.

The target for Algorithm 1's collector was 1.75x the grasps/s of the physics before (``physics="reference"``,
:data:`g2v_envs.core.PHYSICS`), on one core, measured side by side. Each round runs, for each physics in turn (the
order alternating round by round, so that the machine's drift falls on both alike):

- ``algorithm1``: one bin of :class:`~g2v_sb3.instance.algorithm1.collector.Collector` (row 8's settings at the cpu
  preset: the goal phase's indiscriminate depth grasps, then the instance phase's goal-commanded grasps chosen by
  the critic among its proposals, at the late-run exploration of 0.2; the critic freshly initialised, the frozen
  grasp2vec towers, torch on one thread), its grasps counted;
- ``pose``: a seeded pose-control episode of ``g2v/KukaBinGrasp-v0`` (5 objects, 64 px, a new bin, the scripted
  grasp);
- ``continuous``: a seeded continuous-control episode (random actions with the automatic descent, as
  ``benchmarks/throughput.py`` runs them).

Both physics see the same seeds. Prints grasps/s and episodes/s with the ratio fast / reference (and the physics
substeps each ran, the machine-independent part of the figure), writes
``benchmarks/studies/results/physics_speed.json``.

    python benchmarks/studies/physics_speed.py              # ~10 minutes
    python benchmarks/studies/physics_speed.py --rounds 4   # a quick look
"""

from __future__ import annotations

import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

if __package__ in (None, ""):  # run as `python benchmarks/studies/<name>.py`: the checkout's root on the path
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import g2v_envs  # noqa: F401  (registers the ids)
from benchmarks.ablation_rows import row
from benchmarks.common import STUDIES_RESULTS, results_path, write_results
from benchmarks.studies.flags import parse_script_args
from g2v_envs.core import PHYSICS
from g2v_envs.scripted import scripted_pose_action
from g2v_sb3.instance.algorithm1 import LoopConfig
from g2v_sb3.instance.algorithm1.collector import Collector

RESULTS = results_path("physics_speed", STUDIES_RESULTS)
NAMES = ("reference", "fast")


@dataclass
class Args:
    """Benchmark settings."""

    rounds: int = 24
    """rounds: each runs one Algorithm 1 bin and two episodes of each control under each physics"""
    episodes: int = 2
    """pose and continuous episodes a round and physics"""
    seed: int = 0
    """seeds the bins and the episodes"""
    out: Path = RESULTS
    """where the JSON goes"""


def _episode(env: gym.Env, control: str, seed: int) -> None:
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    done = False
    while not done:
        if control == "pose":
            action = scripted_pose_action(env)
        else:
            action = rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
        _, _, terminated, truncated, _ = env.step(action)
        done = terminated or truncated


def measure(args: Args) -> dict[str, Any]:
    """Every part under both physics, interleaved round by round."""
    torch.set_num_threads(1)
    bins = 2 * args.rounds  # the rounds' bins are the run's second half: exploration at its final 0.2
    collectors = {p: Collector(LoopConfig(**row("8").settings(), seed=args.seed, bins=bins, physics=p))
                  for p in NAMES}
    envs = {(p, c): gym.make("g2v/KukaBinGrasp-v0", control=c, n_objects=5, image_size=64, physics=p,
                             disable_env_checker=True) for p in NAMES for c in ("pose", "continuous")}
    seconds = {(p, part): 0.0 for p in NAMES for part in ("algorithm1", "pose", "continuous")}
    substeps = dict.fromkeys(seconds, 0)
    sims = {(p, "algorithm1"): collectors[p].env.unwrapped.world.sim for p in NAMES}  # type: ignore[attr-defined]
    sims.update({(p, c): env.unwrapped.world.sim for (p, c), env in envs.items()})  # type: ignore[attr-defined]
    grasps = dict.fromkeys(NAMES, 0)
    try:
        for k in range(args.rounds):
            for p in (NAMES if k % 2 == 0 else NAMES[::-1]):
                t0, n0 = time.perf_counter(), sims[p, "algorithm1"].substeps
                grasps[p] += len(collectors[p].collect_bin(args.rounds + k))
                seconds[p, "algorithm1"] += time.perf_counter() - t0
                substeps[p, "algorithm1"] += sims[p, "algorithm1"].substeps - n0
                for control in ("pose", "continuous"):
                    for e in range(args.episodes):
                        t0, n0 = time.perf_counter(), sims[p, control].substeps
                        _episode(envs[p, control], control, args.seed + 1000 * k + e)
                        seconds[p, control] += time.perf_counter() - t0
                        substeps[p, control] += sims[p, control].substeps - n0
    finally:
        for c in collectors.values():
            c.close()
        for env in envs.values():
            env.close()
    n_episodes = args.rounds * args.episodes
    out: dict[str, Any] = {}
    for p in NAMES:
        out[p] = {"algorithm1_grasps": grasps[p], "algorithm1_s": seconds[p, "algorithm1"],
                  "algorithm1_grasps_per_s": grasps[p] / seconds[p, "algorithm1"],
                  "algorithm1_substeps_per_grasp": substeps[p, "algorithm1"] / max(grasps[p], 1),
                  **{f"{c}_episodes_per_s": n_episodes / seconds[p, c] for c in ("pose", "continuous")},
                  **{f"{c}_substeps_per_episode": substeps[p, c] / n_episodes for c in ("pose", "continuous")}}
    out["ratio"] = {key: out["fast"][key] / out["reference"][key]
                    for key in ("algorithm1_grasps_per_s", "pose_episodes_per_s", "continuous_episodes_per_s")}
    return out


def main(args: Args) -> dict[str, Any]:
    """Measure, print and write."""
    r = measure(args)
    for key, label in (("algorithm1_grasps_per_s", "Algorithm 1's collector, grasps/s"),
                       ("pose_episodes_per_s", "pose episodes/s (scripted, new bins)"),
                       ("continuous_episodes_per_s", "continuous episodes/s (random actions)")):
        steps = key.replace("grasps_per_s", "substeps_per_grasp").replace("episodes_per_s", "substeps_per_episode")
        print(f"{label:42s} reference {r['reference'][key]:6.2f}  fast {r['fast'][key]:6.2f}  "
              f"ratio {r['ratio'][key]:.2f}x  (substeps {r['reference'][steps]:.0f} / {r['fast'][steps]:.0f})",
              flush=True)
    settings = {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(args).items()}
    result = {"physics": {p: {"timing": asdict(PHYSICS[p].timing), "solver_iterations": PHYSICS[p].solver_iterations}
                          for p in NAMES}, **r, "settings": settings}
    write_results("physics_speed", result, out=args.out)
    return result


if __name__ == "__main__":
    main(parse_script_args(Args, "physics_speed", __doc__))
