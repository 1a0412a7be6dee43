"""How many of a bin's objects the rows' proposals can reach: the grasp critic's ranked candidates on Table 2's
evaluation bins, and the share of the bin's objects with a candidate among the first ``n`` (the rows choose among
16) and among all of them. A candidate is on the object its seed pixel lies on (the pre-grasp mask: evaluation only).

Usage:
    python benchmarks/studies/candidate_coverage.py [--bins 40] [--first 16] [--split train]

Writes ``benchmarks/studies/results/candidate_coverage.json``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from benchmarks import common  # noqa: E402
from benchmarks.studies import flags  # noqa: E402


def bins_parser() -> argparse.ArgumentParser:
    """The flags of the scripts that look at Table 2's evaluation bins one by one (this one and
    ``candidate_hold.py``), as an ``argparse`` parent: ``--preset``, ``--bins``, ``--split``.
    """
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument("--preset", default="cpu10k", help="the Table 2 preset whose env settings to use")
    p.add_argument("--bins", type=int, default=40, help="evaluation bins, from the first")
    p.add_argument("--split", default="train", choices=("train", "test"))
    return p


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Count, print and write."""
    from benchmarks.ablation import preset_config
    from g2v_envs.protocol import bin_seed
    from g2v_sb3.instance.algorithm1.config import EVALUATION_SEED, EVALUATION_WORKER, make_env
    from g2v_sb3.instance.grasp_critic import load_critic, ranked_candidates

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], parents=[flags.parent_parser(), bins_parser()])
    p.add_argument("--first", type=int, default=16, help="the proposals a row chooses among")
    args = p.parse_args(argv)
    if args.bins < 1 or args.first < 1:
        p.error(f"--bins {args.bins}, --first {args.first}: expected at least 1")
    config = preset_config(args.preset, "8u")
    env = make_env(args.split, config)
    base: Any = env.unwrapped
    critic = load_critic()
    counts, first, every, per_bin = [], [], [], []
    try:
        for b in range(args.bins):
            _, info = env.reset(seed=bin_seed(EVALUATION_SEED, EVALUATION_WORKER, b))
            ranked = ranked_candidates(info["scene_depth"], info["scene_calibration"], base.pose_workspace, critic)
            if not ranked:
                continue
            top = ranked[0][0].plan  # one grasp, for the pre-grasp mask of this very scene
            _, _, _, _, step = env.step(base.pose_action(top.x, top.y, top.yaw))
            mask, objects = step["pregrasp_mask"], {int(o) for o in info["object_ids"]}
            on = [int(mask[c.plan.seed_pixel]) for c, _ in ranked]
            reached_first, reached_all = len(objects & set(on[:args.first])), len(objects & set(on))
            counts.append(len(ranked))
            first.append(reached_first / len(objects))
            every.append(reached_all / len(objects))
            per_bin.append({"bin": b, "candidates": len(ranked), "objects": len(objects),
                            "reached_first": reached_first, "reached_all": reached_all})
    finally:
        env.close()
    if not counts:
        raise RuntimeError(f"no candidates on any of the {args.bins} bins: the grasp critic proposes nothing")
    result = {"preset": args.preset, "split": args.split, "bins": len(counts), "first": args.first,
              "candidates_median": float(np.median(counts)), "candidates_min": int(min(counts)),
              "candidates_max": int(max(counts)), "objects_reached_first": float(np.mean(first)),
              "objects_reached_all": float(np.mean(every)), "per_bin": per_bin}
    print(f"{len(counts)} bins: {result['candidates_median']:.0f} candidates a bin ({result['candidates_min']}-"
          f"{result['candidates_max']}); a bin's objects with a candidate among the first {args.first}: "
          f"{100 * result['objects_reached_first']:.1f} %, among all: {100 * result['objects_reached_all']:.1f} %")
    common.write_results("candidate_coverage", result, args.results)
    return result


if __name__ == "__main__":
    main()
