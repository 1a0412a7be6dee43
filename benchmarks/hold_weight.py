"""A saved instance-grasping policy choosing by its Q and the grasp-success critic's hold probability.

Table 2's policies pick, among the grasp-success critic's ranked proposals, the one their goal-conditioned critic
scores highest: which object, and whether the grasp holds, both from one Q learned on ~10k grasps. The grasp-success
critic (:mod:`g2v_sb3.instance.grasp_critic`, self-supervised on its own outcomes) knows the second far better
(its first choice holds 94-96 %; the rows' chosen grasps hold 75-81 %). ``InstanceGraspPolicy(hold_weight=w)``
picks the proposal maximising ``log Q + w log P(hold)``.

This script takes a row's saved policy, chooses ``w`` on *tuning bins* (seen objects, bins of Algorithm 1's
evaluation protocol drawn from another worker's seeds than the evaluation's, so the reported figures are not the
ones ``w`` was picked on), then runs Table 2's evaluation (the same bins and goals, 300 trials a split) with the
chosen ``w``, paired trial by trial with the row's own trials. ``--weights 1`` skips the tuning (one weight: it is
the chosen one). Every evaluation's trials are kept beside the JSON (a rerun reads them back).
Writes ``benchmarks/results/hold_weight.json``.

Usage:
    python benchmarks/hold_weight.py benchmarks/results/ablation_cpu10k_paper44/row_8u \
        [--weights 0,0.5,1,2] [--trials 300]
    python benchmarks/hold_weight.py benchmarks/results/ablation_cpu10k_paper44/row_7u --weights 1   # a chosen weight
    python benchmarks/hold_weight.py benchmarks/results/ablation_cpu10k/row_8u --n-proposals 64 \
        --save g2v_sb3/weights/instance_policy_row8_fast_64.pt   # the shipped row8_fast (trials read back)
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
#: The worker index whose bin seeds tune the weight (Algorithm 1's collectors are 0.., its validation 1, its
#: evaluation 2, the autoencoder's data 3): :func:`~g2v_envs.protocol.bin_seed` of another stream.
TUNING_WORKER = 7


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Tune, evaluate, pair, print and write."""
    if __package__ in (None, ""):
        sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    import torch

    from benchmarks import common
    from benchmarks.proposer_swap import paired, paired_line, row_trials
    from g2v_sb3.instance.algorithm1 import LoopConfig
    from g2v_sb3.instance.algorithm1.config import EVALUATION_SEED, make_env
    from g2v_sb3.instance.algorithm1.evaluation import evaluate, evaluate_file, success_rate
    from g2v_sb3.instance.critic import InstanceGraspPolicy

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("row", type=Path, help="a cached row's folder (best.pt, result.json, trials_*.json)")
    p.add_argument("--weights", default="0,0.5,1,2", help="comma-separated hold weights to tune among (>= 0)")
    p.add_argument("--trials", type=int, default=300, help="trials a split (at most the row's own count)")
    p.add_argument("--tuning-trials", type=int, default=300, help="trials on the tuning bins a weight")
    p.add_argument("--n-proposals", type=int, default=None,
                   help="proposals a grasp (default: the policy's own; the grasp critic's ranked candidates, "
                        "cycled where a bin has fewer)")
    p.add_argument("--out", type=Path, default=RESULTS / "hold_weight.json")
    p.add_argument("--save", type=Path, default=None,
                   help="also save the policy with the chosen weight here (InstanceGraspPolicy; its meta names the "
                        "row, the weight and the tuning)")
    args = p.parse_args(argv)
    try:
        weights = [float(w) for w in args.weights.split(",") if w.strip()]
    except ValueError:
        p.error(f"--weights {args.weights!r}: expected comma-separated numbers")
    if not weights or any(not np.isfinite(w) or w < 0 for w in weights):
        p.error(f"--weights {args.weights!r}: expected one or more finite numbers >= 0")
    if args.trials < 1 or args.tuning_trials < 1:
        p.error(f"--trials {args.trials}, --tuning-trials {args.tuning_trials}: expected >= 1")
    torch.set_num_threads(1)
    result = json.loads((args.row / "result.json").read_text())
    result.setdefault("name", f"row {result['row']}")
    result["config"].pop("row", None)
    config = LoopConfig.from_dict(result["config"])
    policy = InstanceGraspPolicy.load(args.row / "best.pt")
    if policy.selection != "proposals" or policy.proposer != "critic":
        p.error(f"{args.row}: a policy with selection={policy.selection!r}, proposer={policy.proposer!r}; expected "
                "the grasp-success critic's proposals (the hold probabilities are its)")
    if args.n_proposals is not None and args.n_proposals < 1:
        p.error(f"--n-proposals {args.n_proposals}: expected at least 1")
    n_proposals = policy.n_proposals if args.n_proposals is None else args.n_proposals
    more = "" if n_proposals == policy.n_proposals else f"_n{n_proposals}"
    kept = args.out.parent / args.out.stem / f"{args.row.parent.name}_{args.row.name}{more}"  # two tables: row_8u
    kept.mkdir(parents=True, exist_ok=True)

    def with_weight(w: float) -> InstanceGraspPolicy:
        return InstanceGraspPolicy(policy.critic, policy.model, policy.cem_samples, policy.cem_elites,
                                   policy.cem_iterations, policy.seed, policy.selection, n_proposals,
                                   policy.jitter, policy.jitter_scale, policy.proposer, policy.grasp_critic,
                                   hold_weight=w)

    entry: dict[str, Any] = {"row": str(args.row), "name": result["name"], "weights": weights,
                             "tuning_worker": TUNING_WORKER, "date": time.strftime("%Y-%m-%d")}
    if n_proposals != policy.n_proposals:
        entry["n_proposals"] = n_proposals
    tuning: dict[str, Any] = {}
    if len(weights) > 1:
        env = make_env("train", config)
        try:
            for w in weights:
                t0 = time.perf_counter()
                trials, _ = common.cached_trials(kept / f"tuning_w{w:g}.json", args.tuning_trials,
                                lambda w=w: evaluate(with_weight(w), env, args.tuning_trials, EVALUATION_SEED,
                                                     TUNING_WORKER, config.goals_per_eval_bin))
                rate, se = success_rate(trials)
                tuning[f"{w:g}"] = {"success": rate, "se": se,
                                    "held": float(np.mean([len(t["held"]) > 0 for t in trials])),
                                    "n": len(trials), "wall_s": time.perf_counter() - t0}
                print(f"{result['name']}, tuning bins (seen), hold_weight {w:g}: {100 * rate:.1f} +- {100 * se:.1f} "
                      f"%, held something {100 * tuning[f'{w:g}']['held']:.1f} %", flush=True)
        finally:
            env.close()
        chosen = max(weights, key=lambda w: (tuning[f"{w:g}"]["success"], -w))  # ties: the smaller weight
    else:
        chosen = weights[0]
    entry.update(tuning=tuning, chosen=chosen)
    meta = {**policy.meta, "row": str(args.row), "hold_weight": chosen, "n_proposals": n_proposals,
            "hold_weight_tuning": {w: t["success"] for w, t in tuning.items()}, "tuning_worker": TUNING_WORKER}
    with tempfile.TemporaryDirectory() as tmp:
        path = with_weight(chosen).save(args.save or Path(tmp) / "policy.pt", meta=meta)
        for name, split in SPLITS.items():
            t0 = time.perf_counter()
            trials, _ = common.cached_trials(kept / f"trials_w{chosen:g}_{name}.json", args.trials,
                            lambda split=split: evaluate_file((str(path), result["config"], split, args.trials,
                                                               False)))
            own, source = row_trials(args.row, result["config"], name, trials, kept / f"row_trials_{name}.json")
            entry[name] = {**paired(trials, own), "row_trials": source, "wall_s": time.perf_counter() - t0}
            print(f"{result['name']} with hold_weight {chosen:g}, {name}: {paired_line(entry[name])}", flush=True)
    return common.replace_run(args.out, entry, lambda r: (r["row"], tuple(r["weights"]), r.get("n_proposals")),
                              keep=SPLITS)


if __name__ == "__main__":
    main()
