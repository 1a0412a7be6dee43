"""A row's saved critic choosing by a :class:`~g2v_sb3.instance.choice.ChoiceRule` among all of the grasp critic's
candidates, on Table 2's evaluation trials, paired with the row, the localiser and the shipped policy.

The rule comes from ``--rule`` (its settings as JSON) or from a study's result (``--tuned``: the ``best`` of
``benchmarks/studies/choice_rules.py``'s JSON, chosen on tuning bins); it is evaluated once on the evaluation
trials. Each split's trials are kept under ``choice_rule/<table>_<row>_<rule>/`` as they end (a rerun reads them
back); the two splits run side by side (one process each).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from benchmarks import common
from benchmarks.table2 import BadArgument
from benchmarks.table2.pairing import SPLITS, paired, paired_line, read_row, row_trials

#: What the rule's trials are paired with besides the row: (name, trials folder relative to the results folder).
REFERENCES = (("localiser", "table2_localiser/fast_mixloc32k_64"),
              ("row8_fast", "shipped_policies/ablation_cpu10k_row_8u_row8_fast"))


def parse_rule(args: argparse.Namespace) -> tuple[Any, dict[str, Any]]:
    """The rule and where it came from (``--rule`` JSON or ``--tuned`` file)."""
    from g2v_sb3.instance.choice import ChoiceRule

    if (args.rule is None) == (args.tuned is None):
        raise BadArgument("give one of --rule JSON and --tuned FILE")
    try:
        if args.rule is not None:
            return ChoiceRule.from_dict(json.loads(args.rule)), {"rule_from": "--rule"}
        tuned = json.loads(Path(args.tuned).read_text())
        return ChoiceRule.from_dict(tuned["best"]["rule"]), {
            "rule_from": common.repo_relative(args.tuned), "tuning_success": tuned["best"]["success"],
            "tuning_goals": tuned["goals"], "tuning_tables": tuned["tables"]}
    except (ValueError, KeyError, OSError, TypeError) as e:
        raise BadArgument(f"--rule / --tuned: {e}") from None


def breakdown(trials: list[dict[str, Any]]) -> dict[str, float]:
    """Shares of trials that held the goal, another object, nothing."""
    n = max(len(trials), 1)
    success = sum(t["success"] for t in trials) / n
    held = sum(bool(t["held"]) for t in trials) / n
    return {"success": success, "wrong": held - success, "nothing": 1 - held}


def rule_eval(args: argparse.Namespace) -> dict[str, Any]:
    """Evaluate, pair, print and write; returns the entry."""
    from g2v_sb3.instance.algorithm1.evaluation import evaluate_file
    from g2v_sb3.instance.critic import InstanceGraspPolicy

    rule, source = parse_rule(args)
    if args.trials < 2:
        raise BadArgument(f"--trials {args.trials}: expected at least 2 (a paired standard error)")
    result = read_row(args.row)
    saved = InstanceGraspPolicy.load(args.row / "best.pt")
    grasp_critic = None if args.grasp_critic is None else str(args.grasp_critic)
    policy = InstanceGraspPolicy(saved.critic, saved.model, saved.cem_samples, saved.cem_elites,
                                 saved.cem_iterations, saved.seed, "proposals", 64, jitter=0,
                                 jitter_scale=saved.jitter_scale, proposer="critic", rule=rule,
                                 grasp_critic=grasp_critic, hold_weight=saved.hold_weight)
    critic_tag = "" if grasp_critic is None else f"_{grasp_critic}"
    kept = args.out.parent / args.out.stem / f"{args.row.parent.name}_{args.row.name}_{rule.name()}{critic_tag}"
    kept.mkdir(parents=True, exist_ok=True)
    entry: dict[str, Any] = {"row": common.repo_relative(args.row), "name": result["name"], "rule": rule.to_dict(),
                             "rule_name": rule.name(), "grasp_critic": grasp_critic or "grasp_critic_64", **source,
                             "date": time.strftime("%Y-%m-%d")}
    meta = {**saved.meta, "row": common.repo_relative(args.row), "rule": rule.to_dict(), **source}
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        path = policy.save(args.save or Path(tmp) / "policy.pt", meta=meta)
        todo = [n for n in SPLITS if common.kept_trials(kept / f"trials_{n}.json", args.trials) is None]
        jobs = [(str(path), result["config"], SPLITS[n], args.trials, False) for n in todo]
        with ProcessPoolExecutor(max_workers=max(1, min(args.workers, len(jobs)))) as pool:
            for name, trials in zip(todo, pool.map(evaluate_file, jobs), strict=True):
                (kept / f"trials_{name}.json").write_text(json.dumps(trials))  # each split kept as it ends
    for name in SPLITS:
        trials = json.loads((kept / f"trials_{name}.json").read_text())[:args.trials]
        own, where = row_trials(args.row, result["config"], name, trials, kept / f"row_trials_{name}.json")
        cell: dict[str, Any] = {**paired(trials, own), "row_trials": where, **breakdown(trials)}
        print(f"{result['name']} with {rule.name()}, {name}: {paired_line(cell)}; wrong object "
              f"{100 * cell['wrong']:.1f} %, nothing {100 * cell['nothing']:.1f} %", flush=True)
        for ref, folder in REFERENCES:
            file = args.out.parent / folder / f"trials_{name}.json"
            if file.is_file():
                other = json.loads(file.read_text())[:args.trials]
                cell[ref] = {k: v for k, v in paired(trials, other).items() if k.startswith(("row_", "diff"))}
                print(f"    against {ref}: {100 * cell[ref]['difference']:+.1f} +- "
                      f"{100 * cell[ref]['difference_se']:.1f} (it: {100 * cell[ref]['row_success']:.1f})")
        entry[name] = cell
    entry["wall_s"] = time.perf_counter() - t0
    return common.replace_run(args.out, entry, lambda r: (r["row"], r["rule_name"], r.get("grasp_critic")),
                              keep=SPLITS)


__all__ = ["REFERENCES", "breakdown", "parse_rule", "rule_eval"]
