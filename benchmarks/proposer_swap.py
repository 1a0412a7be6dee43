"""A saved instance-grasping policy evaluated with another proposer, paired with its own evaluation.

Which share of a Table 2 row's failures is the grasp, not the goal? This takes a row's saved critic (e.g.
``benchmarks/results/ablation_cpu/row_6r/best.pt``), swaps where its proposals come from
(:data:`~g2v_sb3.instance.critic.PROPOSERS`: the grasp-success critic's ranked candidates, as planned, or the depth
planner's), and runs Table 2's evaluation (the same bins and goals, 300 trials a split), paired trial by trial with
the row's own trials beside the checkpoint. Writes ``benchmarks/results/proposer_swap.json``.

Usage:
    python benchmarks/proposer_swap.py benchmarks/results/ablation_cpu/row_6r [--proposer critic] [--trials 300]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
SPLITS = {"seen": "train", "unseen": "test"}


#: The share of a row's trials that must pair with the new ones (same bin, same goal) for its cached trials to do;
#: below it the row is re-evaluated now.
MIN_PAIRED = 0.8


def paired(new: list[dict[str, Any]], old: list[dict[str, Any]]) -> dict[str, float]:
    """Success and holds of both over their own trials, and the trial-by-trial difference with its standard error
    over the trials both ran (the same bin and goal, its n-th trial there: a trial whose goal a grasp knocked out
    of the tray is skipped, so two policies can differ in a few trials; :func:`ablation_report.paired_difference`).

    Raises:
        ValueError: fewer than two trials pair.
    """
    from benchmarks.ablation_report import paired_difference

    mean, se, n = paired_difference(new, old)
    return {"success": float(np.mean([a["success"] for a in new])),
            "row_success": float(np.mean([b["success"] for b in old])),
            "difference": mean, "difference_se": se,
            "held": float(np.mean([len(a["held"]) > 0 for a in new])),
            "row_held": float(np.mean([len(b["held"]) > 0 for b in old])), "n": len(new), "n_row": len(old),
            "n_paired": n}


def paired_line(e: dict[str, Any]) -> str:
    """A :func:`paired` cell as the scripts print it."""
    return (f"{100 * e['success']:.1f} % (the row: {100 * e['row_success']:.1f}), {100 * e['difference']:+.1f} +- "
            f"{100 * e['difference_se']:.1f} points over {e['n_paired']} paired trials; held something "
            f"{100 * e['held']:.1f} % (the row: {100 * e['row_held']:.1f})")


def pairs_enough(new: list[dict[str, Any]], old: list[dict[str, Any]]) -> bool:
    """At least :data:`MIN_PAIRED` of the trials pair."""
    from benchmarks.ablation_report import paired_difference

    try:
        return paired_difference(new, old)[2] >= MIN_PAIRED * max(len(new), len(old))
    except ValueError:
        return False


def row_trials(row: Path, config: dict[str, Any], name: str, trials: list[dict[str, Any]],
               cache: Path | None = None) -> tuple[list[dict[str, Any]], str]:
    """The trials of the cached ``row`` (split ``name``) to pair ``trials`` with, and where they came from: the
    row's own (its first ``len(trials)``), or, where too few of those pair (an earlier version's bins), its
    ``best.pt`` evaluated now with ``config`` (kept in ``cache``, and read back from it, where given).
    """
    from benchmarks import common
    from g2v_sb3.instance.algorithm1.evaluation import evaluate_file

    own = json.loads((row / f"trials_{name}.json").read_text())[:len(trials)]
    if pairs_enough(trials, own):
        return own, "cached"
    if cache is not None and (done := common.kept_trials(cache, len(trials))) is not None:
        own = done
    else:
        own = evaluate_file((str(row / "best.pt"), config, SPLITS[name], len(trials), False))
        if cache is not None:
            cache.write_text(json.dumps(own))
    return own, "re-evaluated (the cached trials are an earlier version's bins)"


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Evaluate, pair, print and write."""
    if __package__ in (None, ""):
        sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from benchmarks import common
    from g2v_sb3.instance.algorithm1.evaluation import evaluate_file
    from g2v_sb3.instance.critic import PROPOSERS, InstanceGraspPolicy

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("row", type=Path, help="a cached row's folder (best.pt, result.json, trials_*.json)")
    p.add_argument("--proposer", default="critic", choices=PROPOSERS)
    p.add_argument("--trials", type=int, default=300, help="trials a split (at most the row's own count)")
    p.add_argument("--n-proposals", type=int, default=None,
                   help="proposals a grasp (default: the policy's own; the grasp critic's ranked candidates, "
                        "cycled where a bin has fewer)")
    p.add_argument("--splits", default="seen,unseen", help="comma-separated, of seen and unseen")
    p.add_argument("--out", type=Path, default=RESULTS / "proposer_swap.json")
    args = p.parse_args(argv)
    splits = [s.strip() for s in args.splits.split(",")]
    if not splits or any(s not in SPLITS for s in splits):
        p.error(f"--splits {args.splits!r}: expected a comma-separated list of {sorted(SPLITS)}")
    result = json.loads((args.row / "result.json").read_text())
    result.setdefault("name", f"row {result['row']}")  # rows cached before the name was written (row 8) ...
    result["config"].pop("row", None)  # ... kept their row in the config too; the evaluation needs neither
    policy = InstanceGraspPolicy.load(args.row / "best.pt")
    if args.n_proposals is not None and args.n_proposals < 1:
        p.error(f"--n-proposals {args.n_proposals}: expected at least 1")
    n_proposals = policy.n_proposals if args.n_proposals is None else args.n_proposals
    swapped = InstanceGraspPolicy(policy.critic, policy.model, policy.cem_samples, policy.cem_elites,
                                  policy.cem_iterations, policy.seed, policy.selection, n_proposals,
                                  jitter=0 if args.proposer == "critic" else 3, jitter_scale=policy.jitter_scale,
                                  proposer=args.proposer)
    entry: dict[str, Any] = {"row": str(args.row), "name": result["name"], "proposer": args.proposer,
                             "was": policy.proposer, "date": time.strftime("%Y-%m-%d")}
    if n_proposals != policy.n_proposals:
        entry["n_proposals"] = n_proposals
    # every evaluation's trials are kept beside the JSON (a run that stops loses nothing it evaluated; a rerun
    # reads them back)
    more = "" if n_proposals == policy.n_proposals else f"_n{n_proposals}"
    # named by the row's table too: two tables hold a row_8u
    kept = args.out.parent / args.out.stem / f"{args.row.parent.name}_{args.row.name}_{args.proposer}{more}"
    kept.mkdir(parents=True, exist_ok=True)

    def trials_of(file: Path, policy_path: Path, split: str) -> list[dict[str, Any]]:
        return common.cached_trials(file, args.trials, lambda: evaluate_file(
            (str(policy_path), result["config"], split, args.trials, False)))[0]

    with tempfile.TemporaryDirectory() as tmp:
        path = swapped.save(Path(tmp) / "policy.pt", meta=policy.meta)
        for name in splits:
            split = SPLITS[name]
            t0 = time.perf_counter()
            trials = trials_of(kept / f"trials_{name}.json", path, split)
            own, source = row_trials(args.row, result["config"], name, trials, kept / f"row_trials_{name}.json")
            entry[name] = {**paired(trials, own), "row_trials": source}
            entry[name]["wall_s"] = time.perf_counter() - t0
            print(f"{result['name']} with proposer={args.proposer}, {name}: {paired_line(entry[name])}", flush=True)
    return common.replace_run(args.out, entry, lambda r: (r["row"], r["proposer"], r.get("n_proposals")),
                              keep=SPLITS)


if __name__ == "__main__":
    main()
