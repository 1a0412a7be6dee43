"""How often each of the grasp critic's ranked candidates holds, under each physics, on Table 2's evaluation bins.

Table 2's rows choose among the grasp-success critic's first 16 candidates; under ``physics="fast"`` every row's
chosen grasps hold less than under ``"reference"`` (71-73 % of seen trials against 79-81 %, the indiscriminate row
as much as the others), while the critic's first choice still holds ~95 %. This script tries every one of the first
``--ranks`` candidates of each bin (the bin made afresh from its seed before each try, so each is the bin's first
grasp) under both physics, in alternating order, and reports the hold rate by rank, the critic's predicted P(hold)
beside it (the critic was trained on its own outcomes under the reference physics), and the paired difference. A
hold is the simulation's truth: the gripper reads a grasp and an object rose.

Usage:
    python benchmarks/studies/candidate_hold.py [--bins 40] [--ranks 16] [--split train] [--preset cpu10k]

Writes ``benchmarks/studies/results/candidate_hold.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from benchmarks import common  # noqa: E402
from benchmarks.studies import candidate_coverage, flags  # noqa: E402

PHYSICS = ("reference", "fast")
#: Rank groups the summary reports (0-based, end exclusive).
GROUPS = ((0, 1), (1, 4), (4, 8), (8, 16), (16, 64))


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Grasp, print and write."""
    from benchmarks.ablation import preset_config
    from g2v_envs.info import lifted_objects
    from g2v_envs.protocol import bin_seed
    from g2v_sb3.instance.algorithm1.config import EVALUATION_SEED, EVALUATION_WORKER, make_env
    from g2v_sb3.instance.grasp_critic import load_critic, ranked_candidates

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                parents=[flags.parent_parser(), candidate_coverage.bins_parser()])
    p.add_argument("--ranks", type=int, default=16, help="candidates tried a bin, best first")
    args = p.parse_args(argv)
    if args.bins < 1 or args.ranks < 1:
        p.error(f"--bins {args.bins}, --ranks {args.ranks}: expected at least 1")
    config = preset_config(args.preset, "8u")
    envs = {name: make_env(args.split, dataclasses.replace(config, physics=name)) for name in PHYSICS}
    critic = load_critic()
    rows: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    try:
        for b in range(args.bins):
            seed = bin_seed(EVALUATION_SEED, EVALUATION_WORKER, b)
            order = PHYSICS if b % 2 == 0 else PHYSICS[::-1]
            for name in order:
                env = envs[name]
                base: Any = env.unwrapped
                _, info = env.reset(seed=seed)
                ranked = ranked_candidates(info["scene_depth"], info["scene_calibration"], base.pose_workspace,
                                           critic)[:args.ranks]
                for k, (candidate, prob) in enumerate(ranked):
                    if k:
                        env.reset(seed=seed)
                    step = env.step(base.pose_action(candidate.plan.x, candidate.plan.y, candidate.plan.yaw))[4]
                    held = bool(step["grasp_success"]) and bool(lifted_objects(step))
                    rows.append({"bin": b, "physics": name, "rank": k, "p_hold": prob, "held": held})
    finally:
        for env in envs.values():
            env.close()
    wall_s = time.perf_counter() - t0
    result: dict[str, Any] = {"preset": args.preset, "split": args.split, "bins": args.bins, "ranks": args.ranks,
                              "grasps": len(rows), "wall_s": wall_s, "by_physics": {}, "paired": {}}
    for name in PHYSICS:
        mine = [r for r in rows if r["physics"] == name]
        by_rank = [[r["held"] for r in mine if r["rank"] == k] for k in range(args.ranks)]
        result["by_physics"][name] = {
            "held_by_rank": [float(np.mean(h)) if h else None for h in by_rank],
            "p_hold_by_rank": [float(np.mean([r["p_hold"] for r in mine if r["rank"] == k])) if by_rank[k] else None
                               for k in range(args.ranks)],
            "held": float(np.mean([r["held"] for r in mine])), "p_hold": float(np.mean([r["p_hold"] for r in mine])),
            "n": len(mine)}
    # paired: the same bin, the same rank, both physics (the candidates are a function of the depth image, so a
    # pair exists where both physics made the bin the same; a bin whose objects settled differently pairs less)
    keyed = {(r["bin"], r["rank"], r["physics"]): r for r in rows}
    for lo, hi in GROUPS:
        if lo >= args.ranks:
            break
        d = [float(keyed[(b, k, "fast")]["held"]) - float(keyed[(b, k, "reference")]["held"])
             for b in range(args.bins) for k in range(lo, min(hi, args.ranks))
             if (b, k, "fast") in keyed and (b, k, "reference") in keyed]
        group = {"ranks": [lo + 1, min(hi, args.ranks)], "n": len(d)}
        if d:
            group.update(fast_minus_reference=float(np.mean(d)),
                         se=float(np.std(d, ddof=1) / np.sqrt(len(d))) if len(d) > 1 else float("nan"))
            for name in PHYSICS:
                group[name] = float(np.mean([keyed[(b, k, name)]["held"] for b in range(args.bins)
                                             for k in range(lo, min(hi, args.ranks)) if (b, k, name) in keyed]))
        result["paired"][f"{lo + 1}-{min(hi, args.ranks)}"] = group
    result["rows"] = rows
    for name in PHYSICS:
        f = result["by_physics"][name]
        print(f"{name}: {f['n']} grasps, held {100 * f['held']:.1f} % (critic's P(hold) {100 * f['p_hold']:.1f})")
    for key, g in result["paired"].items():
        if g["n"]:
            print(f"ranks {key}: reference {100 * g['reference']:.1f} %, fast {100 * g['fast']:.1f} %, fast - "
                  f"reference {100 * g['fast_minus_reference']:+.1f} +- {100 * g['se']:.1f} (n {g['n']})")
    common.write_results("candidate_hold", result, args.results)
    return result


if __name__ == "__main__":
    main()
