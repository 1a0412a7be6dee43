"""Paired differences between rows of ``benchmarks/localise_grasp.py`` runs, without running them again.

Every row of that script records its trials by bin seed, and the same seed (at the same ``--seed-offset``) is the
same bin and goal in every run: so a new candidate pairs with rows of earlier runs trial by trial. For each split
and each ``--against`` row, prints and writes the mean difference of success within 5 grasps and of success at the
first grasp, ± one standard error, in points (:func:`benchmarks.common.paired_difference`).

Usage::

    python benchmarks/localise_pairs.py --row mixloc32k_64_critic_0.70 --against paper44_64_critic_0.65
        --files benchmarks/results/localise_grasp_mixloc32k.json benchmarks/results/localise_grasp_mixloc.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as `python benchmarks/<name>.py`: `benchmarks` is the checkout's, not installed
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.common import paired_difference  # noqa: E402

SPLITS = {"train": "seen", "test": "novel"}


def per_trial(row: dict[str, Any]) -> dict[str, dict[int, float]]:
    """A row's success within its grasps and at the first grasp, per bin seed (trials are ``[seed, success,
    wrong_kept, attempts]``).
    """
    return {"success": {int(t[0]): float(t[1]) for t in row["trials"]},
            "first_grasp": {int(t[0]): float(t[1] and t[3] == 1) for t in row["trials"]}}


def load_rows(files: list[str]) -> dict[tuple[str, str, int], dict[str, Any]]:
    """Every row of the files by (name, split, seed offset); a row in several files is read from the first."""
    rows: dict[tuple[str, str, int], dict[str, Any]] = {}
    for path in files:
        for r in json.loads(Path(path).read_text())["results"]:
            c = r["config"]
            rows.setdefault((c["name"], c["split"], int(c.get("seed_offset", 0))), r)
    return rows


def pairs(files: list[str], row: str, against: list[str], seed_offset: int = 0) -> dict[str, Any]:
    """``row`` minus each ``against`` row, per split and figure: ``[mean, se, n]`` in points.

    Raises:
        ValueError: a row missing from the files for a split at that seed offset (naming it).
    """
    rows = load_rows(files)
    out: dict[str, Any] = {}
    for name in [row, *against]:
        for split in SPLITS:
            if (name, split, seed_offset) not in rows:
                raise ValueError(f"row {name!r} ({split}, seed offset {seed_offset}) is in none of {files}")
    for other in against:
        out[other] = {}
        for split, label in SPLITS.items():
            a, b = per_trial(rows[(row, split, seed_offset)]), per_trial(rows[(other, split, seed_offset)])
            out[other][label] = {}
            for figure in ("success", "first_grasp"):
                mean, se, n = paired_difference(a[figure], b[figure])
                out[other][label][figure] = [round(100 * mean, 2), round(100 * se, 2), n]
    return out


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Print the pairs and write them (``--out``)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--files", nargs="+", required=True, help="localise_grasp.py result JSONs")
    p.add_argument("--row", required=True, help="the row compared")
    p.add_argument("--against", nargs="+", required=True, help="the rows it is compared with")
    p.add_argument("--seed-offset", type=int, default=0)
    p.add_argument("--out", default=None, help="JSON to write (default: print only)")
    args = p.parse_args(argv)
    try:
        result = pairs(args.files, args.row, args.against, args.seed_offset)
    except ValueError as e:
        p.error(str(e))
    for other, by_split in result.items():
        cells = ", ".join(f"{s} {f.replace('_', ' ')} {m:+.1f} +- {se:.1f} (n={n})"
                          for s, figs in by_split.items() for f, (m, se, n) in figs.items())
        print(f"{args.row} - {other}: {cells}")
    report = {"command": "python benchmarks/localise_pairs.py " + " ".join(argv if argv is not None else sys.argv[1:]),
              "row": args.row, "seed_offset": args.seed_offset, "points": "mean, standard error, trials paired",
              "against": result}
    if args.out:
        Path(args.out).write_text(json.dumps(report, indent=1) + "\n")
    return report


if __name__ == "__main__":
    main()
