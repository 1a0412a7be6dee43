"""Re-evaluate grasp2vec models with localisation on any lifted object, beside the earlier first-object metric.

For each model: ``g2v-eval-embedding``'s figures on its seen (held-out bins of ``ROOT/train``) and novel
(``ROOT/test``) sets and on a fresh seen set (``ROOT/seen_fresh``: bins none of them was trained on). Results are
merged into the output JSON by model name, so one run per scene size fills one file.

Usage (the README's collections; the models other than the shipped ones are whatever checkpoints you hold)::

    python benchmarks/studies/held_objects_eval.py --root out/data \
        --model 64px_shipped=g2v_sb3/weights/paper44_64.pt
    python benchmarks/studies/held_objects_eval.py --root out/data96 \
        --model 96px_shipped=g2v_sb3/weights/paper44_96.pt

(``64px_shipped`` and ``96px_shipped``: the JSON's names of ``paper44_64`` and ``paper44_96``, the paper-faithful
models.)

Writes ``benchmarks/studies/results/embedding_eval_held_objects.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import torch

if __package__ in (None, ""):  # run as `python benchmarks/studies/<name>.py`: the checkout's root on the path
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from benchmarks.common import STUDIES_RESULTS, provenance, results_path, write_results
from benchmarks.studies.flags import parent_parser
from g2v_sb3.representation.embedding import Grasp2Vec
from g2v_sb3.representation.evaluate import evaluate_model, evaluation_sets

RESULTS = STUDIES_RESULTS
KEYS = ("n_triplets", "retrieval", "retrieval_by", "outcome_neighbour", "localisation", "localisation_first_object",
        "localisation_single_object", "localisation_chance", "false_positive_triplets", "multi_object_triplets")
NOTE = ("Models evaluated by benchmarks/studies/held_objects_eval.py on collections that record every object a "
        "grasp lifted (held_objects). 'localisation' counts a pixel on any lifted object; "
        "'localisation_first_object' is the earlier metric; 'seen_fresh' is the 4,000-grasp fresh seen set (seed 7).")


def _named(text: str) -> tuple[str, str]:
    name, sep, path = text.partition("=")
    if not sep or not name or not path:
        raise argparse.ArgumentTypeError(f"--model {text!r}: expected NAME=CHECKPOINT")
    return name, path


def evaluate(name: str, path: str, root: Path) -> dict[str, Any]:
    """One model's figures on the three sets of a collection root."""
    model, meta = Grasp2Vec.load_with_meta(path)
    sets = evaluation_sets([root / "train", root / "test"], meta.training, config=meta.config)
    sets["seen_fresh"] = evaluation_sets([root / "seen_fresh"], config=meta.config)["seen"]
    stamp = provenance()  # entries of one file are measured at different times
    entry: dict[str, Any] = {"model": path, "data": [str(root / s) for s in ("train", "test", "seen_fresh")],
                             "commit": stamp["commit"], "date": stamp["date"]}
    for split, data in sets.items():
        r = evaluate_model(model, data)
        entry[split] = {k: r[k] for k in KEYS}
        print(f"{name} {split:10s} {r['n_triplets']:5d} grasps: localisation {r['localisation']:.3f} (first object "
              f"{r['localisation_first_object']:.3f}), retrieval {r['retrieval']:.3f}")
    return entry


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Evaluate every model, merge into the JSON, write it."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], parents=[parent_parser()])
    p.add_argument("--root", type=Path, required=True, help="a folder holding train/, test/ and seen_fresh/")
    p.add_argument("--model", type=_named, action="append", required=True, help="NAME=CHECKPOINT (repeatable)")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", type=Path, default=None,
                   help="the JSON, merged into (default: embedding_eval_held_objects.json in --results)")
    args = p.parse_args(argv)
    args.out = args.out or results_path("embedding_eval_held_objects", args.results)
    torch.set_num_threads(args.threads)
    result = json.loads(args.out.read_text()) if args.out.is_file() else {"models": {}}
    result["note"] = NOTE
    for name, path in args.model:
        result["models"][name] = evaluate(name, path, args.root)
    write_results("embedding_eval_held_objects", result, out=args.out)
    return result


if __name__ == "__main__":
    main()
