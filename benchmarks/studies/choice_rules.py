"""Which choice rule picks the goal's object and a grasp that holds? Every rule of a grid scored on the tuning bins'
candidate tables, with a row's saved critic, at no simulation cost.

The tables (``benchmarks/studies/candidate_outcomes.py --goals``: every grasp-critic candidate of a bin tried from
the bin made afresh, and the bin's goals made as Table 2 makes them) give, for each goal of a bin, the outcome of
every choice. For each goal this script computes every candidate's ``Q`` (the row's critic), ``P(hold)`` (the shipped
grasp critic, as stored) and ``H`` (grasp2vec's heatmap blob), and scores each
:class:`~g2v_sb3.instance.choice.ChoiceRule` of the grid: success (the goal's object lifted), wrong object, nothing
held. Beside them: the shipped rule (``log Q + 0.5 log P``, ``q_power=2``), the localiser's
(``heat_gate, heat_power=1``), and the oracle (a candidate that lifts the goal exists), the ceiling of any rule
among these candidates. It also reports how the grasp critic's ``P(hold)`` is calibrated on these bins, by decile.

The bins are the tuning bins (worker 7's seeds of Table 2's evaluation seed, seen objects), never the evaluation's:
the winner is then evaluated once on Table 2's evaluation trials (``benchmarks/table2_eval.py rule``).

Usage:
    python benchmarks/studies/choice_rules.py [--row benchmarks/results/ablation_cpu10k/row_8u] [--tables DIR]

Writes ``benchmarks/studies/results/choice_rules_<table>_<row>.json``.
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from benchmarks import common  # noqa: E402
from benchmarks.studies import flags  # noqa: E402
from benchmarks.studies.candidate_outcomes import DATA, folder, load_tables  # noqa: E402

#: The grid: Q gate margins (None: none), heat gate, powers of Q and of the heat.
MARGINS = (None, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5)
Q_POWERS = (0.0, 0.5, 1.0, 2.0, 4.0, 8.0)
HEAT_POWERS = (0.0, 0.5, 1.0, 2.0)


def grid() -> list[Any]:
    """Every rule of the grid."""
    from g2v_sb3.instance.choice import ChoiceRule

    return [ChoiceRule(q_margin=m, heat_gate=g, q_power=qp, heat_power=hp)
            for m, g, qp, hp in itertools.product(MARGINS, (False, True), Q_POWERS, HEAT_POWERS)]


def rescored(tables: list[dict[str, np.ndarray]], critic: Any) -> list[dict[str, np.ndarray]]:
    """The tables with ``p_hold`` from another grasp critic (the candidates made again from each depth image)."""
    from benchmarks.studies.grasp_critic_fast import arrays

    crops, scalars, _, bins = arrays(tables)
    p = critic.probabilities(crops, scalars)
    return [{**t, "p_hold": p[bins == b]} for b, t in enumerate(tables)]


def evidence(policy: Any, tables: list[dict[str, np.ndarray]]) -> list[dict[str, np.ndarray]]:
    """One record a goal: the candidates' ``q``, ``p``, ``h``, outcome (``goal`` lifted, ``other`` lifted), the
    object each aims at (``aim``) and the localiser's pick.
    """
    from g2v_sb3.instance.choice import ChoiceRule, candidate_evidence

    localiser = ChoiceRule(heat_gate=True, heat_power=1.0)  # the localiser's first grasp, which each rule pairs with
    out = []
    for t in tables:
        if len(t["plan"]) == 0:
            continue
        for image, goal_id in zip(t["goal_images"], t["goal_ids"], strict=True):
            q, h = candidate_evidence(policy, t["scene"], image, t["action"], t["pixel"])
            goal = (t["held"] == goal_id).any(axis=1)
            other = t["grasp_success"] & ~goal
            aim = t["mask"][t["pixel"][:, 0], t["pixel"][:, 1]] if "mask" in t else np.full(len(q), -2)
            p = t["p_hold"].astype(np.float64)
            out.append({"q": q, "p": p, "h": h, "goal": goal, "other": other, "aim": aim,
                        "localiser": localiser.choose(q, p, h), "bin_seed": int(t["bin_seed"]),
                        "goal_id": int(goal_id)})
    return out


def score(rule: Any, records: list[dict[str, np.ndarray]]) -> dict[str, Any]:
    """Success, wrong object and nothing held of ``rule`` over the records (shares, with success's s.e.)."""
    picks = [rule.choose(r["q"], r["p"], r["h"]) for r in records]
    goal = np.array([r["goal"][k] for r, k in zip(records, picks, strict=True)])
    localiser = [r["localiser"] for r in records]  # the localiser's pick (:func:`evidence`)
    diff = goal.astype(float) - np.array([r["goal"][k] for r, k in zip(records, localiser, strict=True)], float)
    other = np.array([r["other"][k] for r, k in zip(records, picks, strict=True)])
    n = len(records)
    p = float(goal.mean())
    se = float(np.sqrt(max(p * (1 - p), 1e-12) / n))
    return {"rule": rule.to_dict(), "name": rule.name(), "success": p, "se": se,
            "vs_localiser": float(diff.mean()), "vs_localiser_se": float(diff.std(ddof=1) / np.sqrt(n)),
            "wrong": float(other.mean()), "nothing": float(1 - goal.mean() - other.mean()), "n": n,
            **aimed(records, picks)}


def aimed(records: list[dict[str, np.ndarray]], picks: list[int]) -> dict[str, float]:
    """``aimed_at_goal``: the share of picks whose pixel lies on the goal's object (the simulation's mask);
    ``goal_held_when_aimed``: of those, the share that lifted it (the grasp on the chosen object).
    """
    on = [bool(r["aim"][k] == r["goal_id"]) for r, k in zip(records, picks, strict=True)]
    held = [bool(r["goal"][k]) for (r, k), o in zip(zip(records, picks, strict=True), on, strict=True) if o]
    return {"aimed_at_goal": float(np.mean(on)), "goal_held_when_aimed": float(np.mean(held)) if held else float("nan")}


def privileged(records: list[dict[str, np.ndarray]]) -> dict[str, Any]:
    """The likeliest hold among the candidates on the goal's object, told by the simulation: the grasp critic's
    share once the object is known (what a perfect choice of object would reach with these grasps).
    """
    picks, kept = [], []
    for r in records:
        on = np.flatnonzero(r["aim"] == r["goal_id"])
        if on.size:
            picks.append(int(on[np.argmax(r["p"][on])]))
            kept.append(r)
    goal = np.array([r["goal"][k] for r, k in zip(kept, picks, strict=True)])
    return {"success": float(goal.sum() / max(len(records), 1)), "goal_has_candidate": len(kept) / max(len(records), 1),
            "goal_held_when_aimed": float(goal.mean()) if goal.size else float("nan")}


def calibration(tables: list[dict[str, np.ndarray]]) -> list[dict[str, float]]:
    """The grasp critic's ``P(hold)`` against the held rate, by decile of ``P``."""
    p = np.concatenate([t["p_hold"] for t in tables]).astype(np.float64)
    held = np.concatenate([t["grasp_success"] for t in tables]).astype(np.float64)
    edges = np.quantile(p, np.linspace(0, 1, 11))
    rows = []
    for d in range(10):
        inside = (p >= edges[d]) & ((p < edges[d + 1]) if d < 9 else (p <= edges[d + 1]))
        rows.append({"decile": d + 1, "predicted": float(p[inside].mean()), "held": float(held[inside].mean()),
                     "n": int(inside.sum())})
    return rows


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Score the grid, print the best rules and write the JSON."""
    import torch

    from g2v_sb3.instance.choice import ChoiceRule
    from g2v_sb3.instance.critic import InstanceGraspPolicy

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], parents=[flags.parent_parser()])
    p.add_argument("--row", type=Path, default=common.RESULTS_DIR / "ablation_cpu10k" / "row_8u",
                   help="the cached row whose critic gives Q (best.pt)")
    p.add_argument("--tables", type=Path, default=folder("train", 7, DATA), help="the candidate tables")
    p.add_argument("--bins", type=int, default=None, help="the first bins of the tables (default: all)")
    p.add_argument("--grasp-critic", type=Path, default=None,
                   help="P(hold) from this grasp critic's file (default: the shipped one's, as the tables hold)")
    p.add_argument("--out", type=Path, default=None, help="the JSON (default: choice_rules_<table>_<row>.json)")
    args = p.parse_args(argv)
    tables = load_tables(args.tables, args.bins)
    if not tables:
        p.error(f"--tables {args.tables}: no bin_*.npz there (make them with candidate_outcomes.py --goals)")
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    policy = InstanceGraspPolicy.load(args.row / "best.pt")
    if args.grasp_critic is not None:
        from g2v_sb3.instance.grasp_critic import load_critic

        tables = rescored(tables, load_critic(args.grasp_critic))
    records = evidence(policy, tables)
    scored = [score(r, records) for r in grid()]
    scored.sort(key=lambda s: (-s["success"], s["name"]))
    references = {"shipped (log Q + 0.5 log P)": score(ChoiceRule(q_power=2.0), records),
                  "localiser (heat gate, P * H)": score(ChoiceRule(heat_gate=True, heat_power=1.0), records),
                  "Q alone": score(ChoiceRule(q_power=1e3), records),
                  "P(hold) alone": score(ChoiceRule(), records)}
    oracle = float(np.mean([r["goal"].any() for r in records]))
    for name, s in [*references.items(), *[(s["name"], s) for s in scored[:12]]]:
        print(f"{name:34s} {100 * s['success']:5.1f} +- {100 * s['se']:.1f}  wrong {100 * s['wrong']:5.1f}  "
              f"nothing {100 * s['nothing']:5.1f}  aimed at goal {100 * s['aimed_at_goal']:5.1f}, held then "
              f"{100 * s['goal_held_when_aimed']:5.1f}; against the localiser {100 * s['vs_localiser']:+.1f} +- "
              f"{100 * s['vs_localiser_se']:.1f}")
    told = privileged(records)
    print(f"oracle (some candidate lifts the goal): {100 * oracle:.1f} %, {len(records)} goals of {len(tables)} bins; "
          f"the likeliest hold on the goal's object (told): {100 * told['success']:.1f} % "
          f"(held when aimed {100 * told['goal_held_when_aimed']:.1f})")
    cal = calibration(tables)
    for row in cal:
        print(f"P(hold) decile {row['decile']:2d}: predicted {100 * row['predicted']:5.1f}, held "
              f"{100 * row['held']:5.1f} ({row['n']})")
    result = {"row": common.repo_relative(args.row), "tables": args.tables.as_posix(), "bins": len(tables),
              "grasp_critic": "shipped" if args.grasp_critic is None else common.repo_relative(args.grasp_critic),
              "goals": len(records), "oracle": oracle, "privileged": told, "references": references, "best": scored[0],
              "grid": scored, "calibration": cal, "wall_s": time.perf_counter() - t0}
    common.write_results(f"choice_rules_{args.row.parent.name}_{args.row.name}", result, args.results, out=args.out)
    return result


if __name__ == "__main__":
    main()
