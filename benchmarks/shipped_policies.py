"""The shipped instance-grasping policies (``InstanceGraspPolicy.pretrained(name)``), scored as Table 2 on today's
physics, paired trial by trial with a row of the rerun.

Each shipped policy's figure in the README was measured with the preset it was made under (most with the reference
physics). This script runs Table 2's evaluation (the same bins and goals as the rows, 300 trials a split) for each
named policy with the settings of a cached row (default the rerun's row 8u: ``physics="fast"``), so the shipped
policies compare with each other and with the rerun's rows on one set of trials. Each policy's trials are kept
beside the JSON (a rerun reads them back). Writes ``benchmarks/results/shipped_policies.json``.

Usage:
    python benchmarks/shipped_policies.py [--names raw_10k,row8_10k] [--row benchmarks/results/ablation_cpu10k/row_8u]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

RESULTS = Path(__file__).resolve().parent / "results"
SPLITS = {"seen": "train", "unseen": "test"}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Evaluate, pair, print and write."""
    if __package__ in (None, ""):
        sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    import torch

    from benchmarks import common
    from benchmarks.proposer_swap import paired, paired_line
    from g2v_sb3.instance.algorithm1.evaluation import evaluate_file
    from g2v_sb3.instance.critic import DEFAULT_POLICY, PRETRAINED_POLICIES, InstanceGraspPolicy

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--names", default=DEFAULT_POLICY,
                   help=f"comma-separated shipped policies (of {', '.join(sorted(PRETRAINED_POLICIES))}; 'all')")
    p.add_argument("--row", type=Path, default=RESULTS / "ablation_cpu10k" / "row_8u",
                   help="the cached row whose settings (physics, bins) to evaluate with and whose trials to pair")
    p.add_argument("--trials", type=int, default=300, help="trials a split (at most the row's own count)")
    p.add_argument("--out", type=Path, default=RESULTS / "shipped_policies.json")
    args = p.parse_args(argv)
    names = sorted(PRETRAINED_POLICIES) if args.names == "all" else [n for n in args.names.split(",") if n]
    unknown = [n for n in names if n not in PRETRAINED_POLICIES]
    if not names or unknown:
        p.error(f"--names {args.names!r}: expected shipped policies of {sorted(PRETRAINED_POLICIES)} or 'all'")
    if args.trials < 2:
        p.error(f"--trials {args.trials}: expected at least 2 (a paired standard error)")
    if not (args.row / "result.json").exists():
        p.error(f"--row {args.row}: no result.json there (expected a cached Table 2 row)")
    torch.set_num_threads(1)
    config = json.loads((args.row / "result.json").read_text())["config"]
    config.pop("row", None)
    table = f"{args.row.parent.name}_{args.row.name}"
    out: dict[str, Any] = {}
    for name in names:
        policy = InstanceGraspPolicy.pretrained(name)
        kept = args.out.parent / args.out.stem / f"{table}_{name}"
        kept.mkdir(parents=True, exist_ok=True)
        entry: dict[str, Any] = {"name": name, "row": str(args.row), "physics": config.get("physics"),
                                 "policy": policy.meta.get("name"), "embedding": policy.model.pretrained_name,
                                 "hold_weight": policy.hold_weight, "n_proposals": policy.n_proposals,
                                 "date": time.strftime("%Y-%m-%d")}
        with tempfile.TemporaryDirectory() as tmp:
            path = policy.save(Path(tmp) / "policy.pt", meta=policy.meta)
            for split_name, split in SPLITS.items():
                file = kept / f"trials_{split_name}.json"
                t0 = time.perf_counter()
                job = (str(path), config, split, args.trials, False)
                trials, read_back = common.cached_trials(file, args.trials, lambda job=job: evaluate_file(job))
                source = "cached" if read_back else "evaluated"
                own = json.loads((args.row / f"trials_{split_name}.json").read_text())[:args.trials]
                entry[split_name] = {**paired(trials, own), "trials": source, "wall_s": time.perf_counter() - t0}
                print(f"{name} on {table}'s trials, {split_name}: {paired_line(entry[split_name])}", flush=True)
        out[name] = common.replace_run(args.out, entry, lambda r: (r["name"], r["row"]), keep=SPLITS)
    return out


if __name__ == "__main__":
    main()
