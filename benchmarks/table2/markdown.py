"""Table 2's report as markdown: the paired differences, the targets, the grasp breakdown and the labels' quality
(the tables :func:`benchmarks.ablation_report.report` writes below Table 2 itself).
"""

from __future__ import annotations

from typing import Any


def _pm(v: tuple[float, float] | None, signed: bool = False) -> str:
    if v is None:
        return "-"
    return f"{100 * v[0]:{'+' if signed else ''}.1f} ± {100 * v[1]:.1f}"


def comparison_markdown(found: list[dict[str, Any]], goals: list[dict[str, Any]],
                        breakdown: list[dict[str, Any]] | None = None) -> str:
    """The paired differences, the targets and the grasp breakdown, as markdown."""
    lines = []
    if breakdown:
        lines += ["Grasp quality and discrimination (evaluation trials; success = held something x held the goal "
                  "given a hold), %:", "",
                  "| row | held something, seen | held the goal given a hold, seen | held something, unseen | "
                  "held the goal given a hold, unseen |", "|---|---|---|---|---|"]
        for b in breakdown:
            lines.append(f"| {b['row']} | {100 * b['seen']['held']:.1f} | {100 * b['seen']['goal_given_held']:.1f} | "
                         f"{100 * b['unseen']['held']:.1f} | {100 * b['unseen']['goal_given_held']:.1f} |")
        lines.append("")
    lines += ["Paired differences (points, ± one standard error of the trial-by-trial difference):", "",
             "| row | against | what | seen | unseen |", "|---|---|---|---|---|"]
    for c in found:
        lines.append(f"| {c['row']} | {c['against']} | {c['what']} | "
                     f"{_pm((c['seen']['mean'], c['seen']['se']), True)} | "
                     f"{_pm((c['unseen']['mean'], c['unseen']['se']), True)} |")
    lines += ["", "The targets (a difference for the comparisons, a success otherwise):", "",
              "| target | rows | seen | unseen | met | by |", "|---|---|---|---|---|---|"]
    signed = {"ES rows at least 15 points above PL (seen)", "Aux(0) and ES (autoencoder) no better than PL",
              "oracle at least row 6 (seen)"}
    for t in goals:
        met = {True: "yes", False: "**no**", None: "not run"}[t["met"]] + (" (within 2 s.e.)" if t["within_2se"]
                                                                          else "")
        sg = t["target"] in signed
        lines.append(f"| {t['target']} | {t['rows']} | {_pm(t['seen'], sg)} | {_pm(t['unseen'], sg)} | {met} | "
                     f"{t['by']} |")
    return "\n".join(lines) + "\n"


def label_markdown(rows: dict[str, dict[str, Any]]) -> str:
    """:func:`label_quality`'s figures as a markdown table, one line per row and kind of tuple."""
    lines = ["Labels against the simulation's truth (every stored tuple; 'true': the grasp lifted the object the "
             "goal shows, or for a goal-free tuple anything; 'wrong': the reward on the other side of 0.5 from the "
             "truth):", "",
             "| row | labels | tuple | n | true, % | mean reward if true | mean reward if false | wrong, % |",
             "|---|---|---|---|---|---|---|---|"]

    def f(v: float | None) -> str:
        return "-" if v is None else f"{v:.2f}"

    for key, r in rows.items():
        for kind, q in r["quality"].items():  # in TupleStore.label_quality's order: each kind, then all
            lines.append(f"| {key} | {r['labels']} | {kind} | {q['n']} | {100 * q['true']:.1f} | "
                         f"{f(q['mean_if_true'])} | {f(q['mean_if_false'])} | {100 * q['wrong']:.1f} |")
    return "\n".join(lines) + "\n"


__all__ = ["comparison_markdown", "label_markdown"]
