"""Saved instance-grasping policies on Table 2's evaluation trials: the shipped ones by name, a row's policy with a
hold weight tuned on bins of their own, and a row's critic with another proposer.

Each evaluation's trials are kept beside its JSON (``<out stem>/<table>_<row>.../trials_<split>.json``; a run that
stops loses nothing it evaluated, and a rerun reads them back), named by the row's table too: two tables hold a
``row_8u``.
"""

from __future__ import annotations

import argparse
import functools
import json
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks import common
from benchmarks.table2 import BadArgument
from benchmarks.table2.pairing import SPLITS, held_share, paired, paired_line, read_row, row_trials

#: The worker index whose bin seeds tune the hold weight (Algorithm 1's collectors are 0.., its validation 1, its
#: evaluation 2, the autoencoder's data 3): :func:`~g2v_envs.protocol.bin_seed` of another stream.
TUNING_WORKER = 7


def _with(policy: Any, **changes: Any) -> Any:
    """``policy`` (an :class:`~g2v_sb3.instance.critic.InstanceGraspPolicy`) with some settings changed."""
    from g2v_sb3.instance.critic import InstanceGraspPolicy

    settings = {"cem_samples": policy.cem_samples, "cem_elites": policy.cem_elites,
                "cem_iterations": policy.cem_iterations, "seed": policy.seed, "selection": policy.selection,
                "n_proposals": policy.n_proposals, "jitter": policy.jitter, "jitter_scale": policy.jitter_scale,
                "proposer": policy.proposer, "grasp_critic": policy.grasp_critic, "hold_weight": policy.hold_weight,
                "rule": policy.rule}
    return InstanceGraspPolicy(policy.critic, policy.model, **{**settings, **changes})


def _n_proposals(policy: Any, asked: int | None) -> int:
    if asked is not None and asked < 1:
        raise BadArgument(f"--n-proposals {asked}: expected at least 1")
    return policy.n_proposals if asked is None else asked


def shipped(args: argparse.Namespace) -> dict[str, Any]:
    """Each named shipped policy (``InstanceGraspPolicy.pretrained(name)``) on the trials of the cached row
    ``args.row``, with its settings (physics, bins), paired with the row's own trials; returns the entries by name.
    """
    import torch

    from g2v_sb3.instance.algorithm1.evaluation import evaluate_file
    from g2v_sb3.instance.critic import PRETRAINED_POLICIES, InstanceGraspPolicy

    names = sorted(PRETRAINED_POLICIES) if args.names == "all" else [n for n in args.names.split(",") if n]
    if not names or [n for n in names if n not in PRETRAINED_POLICIES]:
        raise BadArgument(f"--names {args.names!r}: expected shipped policies of {sorted(PRETRAINED_POLICIES)} or "
                          "'all'")
    if args.trials < 2:
        raise BadArgument(f"--trials {args.trials}: expected at least 2 (a paired standard error)")
    config = read_row(args.row)["config"]
    torch.set_num_threads(1)
    table = f"{args.row.parent.name}_{args.row.name}"
    out: dict[str, Any] = {}
    for name in names:
        policy = InstanceGraspPolicy.pretrained(name)
        kept = args.out.parent / args.out.stem / f"{table}_{name}"
        kept.mkdir(parents=True, exist_ok=True)
        entry: dict[str, Any] = {"name": name, "row": common.repo_relative(args.row), "physics": config.get("physics"),
                                 "policy": policy.meta.get("name"), "embedding": policy.model.pretrained_name,
                                 "hold_weight": policy.hold_weight, "n_proposals": policy.n_proposals,
                                 "date": time.strftime("%Y-%m-%d")}
        with tempfile.TemporaryDirectory() as tmp:
            path = policy.save(Path(tmp) / "policy.pt", meta=policy.meta)
            for split_name, split in SPLITS.items():
                t0 = time.perf_counter()
                job = (str(path), config, split, args.trials, False)
                trials, read_back = common.cached_trials(kept / f"trials_{split_name}.json", args.trials,
                                                         functools.partial(evaluate_file, job))
                own = json.loads((args.row / f"trials_{split_name}.json").read_text())[:args.trials]
                entry[split_name] = {**paired(trials, own), "trials": "cached" if read_back else "evaluated",
                                     "wall_s": time.perf_counter() - t0}
                print(f"{name} on {table}'s trials, {split_name}: {paired_line(entry[split_name])}", flush=True)
        out[name] = common.replace_run(args.out, entry, lambda r: (r["name"], r["row"]), keep=SPLITS)
    return out


def hold_weight(args: argparse.Namespace) -> dict[str, Any]:
    """The row's saved policy choosing by ``log Q + w log P(hold)``: ``w`` chosen among ``args.weights`` on tuning
    bins (seen objects, :data:`TUNING_WORKER`'s bin seeds, not the evaluation's), then evaluated on the row's
    trials with the chosen ``w``, paired with the row's own; returns the entry.
    """
    import torch

    from g2v_sb3.instance.algorithm1 import LoopConfig
    from g2v_sb3.instance.algorithm1.config import EVALUATION_SEED, make_env
    from g2v_sb3.instance.algorithm1.evaluation import evaluate, evaluate_file, success_rate
    from g2v_sb3.instance.critic import InstanceGraspPolicy

    try:
        weights = [float(w) for w in args.weights.split(",") if w.strip()]
    except ValueError:
        raise BadArgument(f"--weights {args.weights!r}: expected comma-separated numbers") from None
    if not weights or any(not np.isfinite(w) or w < 0 for w in weights):
        raise BadArgument(f"--weights {args.weights!r}: expected one or more finite numbers >= 0")
    if args.trials < 1 or args.tuning_trials < 1:
        raise BadArgument(f"--trials {args.trials}, --tuning-trials {args.tuning_trials}: expected >= 1")
    result = read_row(args.row)
    torch.set_num_threads(1)
    config = LoopConfig.from_dict(result["config"])
    policy = InstanceGraspPolicy.load(args.row / "best.pt")
    if policy.selection != "proposals" or policy.proposer != "critic":
        raise BadArgument(f"{args.row}: a policy with selection={policy.selection!r}, proposer={policy.proposer!r}; "
                          "expected the grasp-success critic's proposals (the hold probabilities are its)")
    n_proposals = _n_proposals(policy, args.n_proposals)
    more = "" if n_proposals == policy.n_proposals else f"_n{n_proposals}"
    kept = args.out.parent / args.out.stem / f"{args.row.parent.name}_{args.row.name}{more}"
    kept.mkdir(parents=True, exist_ok=True)

    def with_weight(w: float) -> Any:
        return _with(policy, n_proposals=n_proposals, hold_weight=w)

    entry: dict[str, Any] = {"row": common.repo_relative(args.row), "name": result["name"], "weights": weights,
                             "tuning_worker": TUNING_WORKER, "date": time.strftime("%Y-%m-%d")}
    if n_proposals != policy.n_proposals:
        entry["n_proposals"] = n_proposals
    tuning: dict[str, Any] = {}
    if len(weights) > 1:
        env = make_env("train", config)

        def tune(w: float) -> list[dict[str, Any]]:
            return evaluate(with_weight(w), env, args.tuning_trials, EVALUATION_SEED, TUNING_WORKER,
                            config.goals_per_eval_bin)

        try:
            for w in weights:
                t0 = time.perf_counter()
                trials, _ = common.cached_trials(kept / f"tuning_w{w:g}.json", args.tuning_trials,
                                                 functools.partial(tune, w))
                rate, se = success_rate(trials)
                tuning[f"{w:g}"] = {"success": rate, "se": se, "held": held_share(trials), "n": len(trials),
                                    "wall_s": time.perf_counter() - t0}
                print(f"{result['name']}, tuning bins (seen), hold_weight {w:g}: {100 * rate:.1f} +- {100 * se:.1f} "
                      f"%, held something {100 * tuning[f'{w:g}']['held']:.1f} %", flush=True)
        finally:
            env.close()
        chosen = max(weights, key=lambda w: (tuning[f"{w:g}"]["success"], -w))  # ties: the smaller weight
    else:
        chosen = weights[0]
    entry.update(tuning=tuning, chosen=chosen)
    meta = {**policy.meta, "row": common.repo_relative(args.row), "hold_weight": chosen, "n_proposals": n_proposals,
            "hold_weight_tuning": {w: t["success"] for w, t in tuning.items()}, "tuning_worker": TUNING_WORKER}
    with tempfile.TemporaryDirectory() as tmp:
        path = with_weight(chosen).save(args.save or Path(tmp) / "policy.pt", meta=meta)
        for name, split in SPLITS.items():
            t0 = time.perf_counter()
            trials, _ = common.cached_trials(kept / f"trials_w{chosen:g}_{name}.json", args.trials,
                                             functools.partial(evaluate_file, (str(path), result["config"], split,
                                                                               args.trials, False)))
            own, source = row_trials(args.row, result["config"], name, trials, kept / f"row_trials_{name}.json")
            entry[name] = {**paired(trials, own), "row_trials": source, "wall_s": time.perf_counter() - t0}
            print(f"{result['name']} with hold_weight {chosen:g}, {name}: {paired_line(entry[name])}", flush=True)
    return common.replace_run(args.out, entry, lambda r: (r["row"], tuple(r["weights"]), r.get("n_proposals")),
                              keep=SPLITS)


def proposers(args: argparse.Namespace) -> dict[str, Any]:
    """The row's saved critic choosing among another proposer's proposals (the grasp-success critic's ranked
    candidates or the depth planner's), evaluated on the row's trials and paired with its own; returns the entry.
    """
    from g2v_sb3.instance.algorithm1.evaluation import evaluate_file
    from g2v_sb3.instance.critic import InstanceGraspPolicy

    splits = [s.strip() for s in args.splits.split(",")]
    if not splits or any(s not in SPLITS for s in splits):
        raise BadArgument(f"--splits {args.splits!r}: expected a comma-separated list of {sorted(SPLITS)}")
    result = read_row(args.row)
    policy = InstanceGraspPolicy.load(args.row / "best.pt")
    n_proposals = _n_proposals(policy, args.n_proposals)
    swapped = InstanceGraspPolicy(policy.critic, policy.model, policy.cem_samples, policy.cem_elites,
                                  policy.cem_iterations, policy.seed, policy.selection, n_proposals,
                                  jitter=0 if args.proposer == "critic" else 3, jitter_scale=policy.jitter_scale,
                                  proposer=args.proposer)
    entry: dict[str, Any] = {"row": common.repo_relative(args.row), "name": result["name"],
                             "proposer": args.proposer, "was": policy.proposer, "date": time.strftime("%Y-%m-%d")}
    if n_proposals != policy.n_proposals:
        entry["n_proposals"] = n_proposals
    more = "" if n_proposals == policy.n_proposals else f"_n{n_proposals}"
    kept = args.out.parent / args.out.stem / f"{args.row.parent.name}_{args.row.name}_{args.proposer}{more}"
    kept.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        path = swapped.save(Path(tmp) / "policy.pt", meta=policy.meta)
        for name in splits:
            t0 = time.perf_counter()
            trials = common.cached_trials(kept / f"trials_{name}.json", args.trials, functools.partial(
                evaluate_file, (str(path), result["config"], SPLITS[name], args.trials, False)))[0]
            own, source = row_trials(args.row, result["config"], name, trials, kept / f"row_trials_{name}.json")
            entry[name] = {**paired(trials, own), "row_trials": source, "wall_s": time.perf_counter() - t0}
            print(f"{result['name']} with proposer={args.proposer}, {name}: {paired_line(entry[name])}", flush=True)
    return common.replace_run(args.out, entry, lambda r: (r["row"], r["proposer"], r.get("n_proposals")),
                              keep=SPLITS)


__all__ = ["TUNING_WORKER", "hold_weight", "proposers", "shipped"]
