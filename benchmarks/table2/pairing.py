"""A cached Table 2 row, and the pairing of new evaluation trials with its own, trial by trial.

Every Table 2 row is evaluated on the same bins with the same goals (300 trials a split), so a policy evaluated on
them pairs with any row: the difference of two policies on the same trials carries far less noise than the
difference of two independent figures.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks import common

#: Table 2's two splits: the name a row's trials file carries, and the env's object split.
SPLITS = {"seen": "train", "unseen": "test"}
#: The share of a row's trials that must pair with the new ones (same bin, same goal) for its cached trials to do;
#: below it the row is re-evaluated now.
MIN_PAIRED = 0.8


def read_row(row: Path) -> dict[str, Any]:
    """The cached row's ``result.json``, with a ``name`` (rows cached before the name was written, such as row 8,
    get ``"row <key>"``) and without the ``row`` key that those rows kept in their config (the evaluation needs
    neither).

    Raises:
        BadArgument: ``row`` holds no ``result.json``.
    """
    from benchmarks.table2 import BadArgument

    if not (row / "result.json").is_file():
        raise BadArgument(f"{row}: no result.json there (expected a cached Table 2 row)")
    result = json.loads((row / "result.json").read_text())
    result.setdefault("name", f"row {result['row']}")
    result["config"].pop("row", None)
    return result


def beside(row: Path) -> Path:
    """The results folder that holds ``row``'s table (``.../ablation_<preset>/row_<key>`` -> ``...``): an
    evaluation's JSON goes beside the table it pairs with (the current table's in ``benchmarks/results``, older
    tables' in ``benchmarks/studies/results``).
    """
    return Path(row).resolve().parent.parent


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
    """A :func:`paired` cell as the evaluations print it."""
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


def held_share(trials: list[dict[str, Any]]) -> float:
    """The share of trials whose grasp held something (NaN for none)."""
    return float(np.mean([len(t["held"]) > 0 for t in trials])) if trials else float("nan")


__all__ = ["MIN_PAIRED", "SPLITS", "beside", "held_share", "paired", "paired_line", "pairs_enough", "read_row",
           "row_trials"]
