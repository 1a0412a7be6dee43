"""Regenerate the simulation columns of the paper's Table 1 (retrieval and localisation, seen and novel objects)
for a grasp2vec model and its baselines, side by side with the paper's figures.

Rows: grasp2vec (the shipped model by default), the same network untrained, and the same towers trained as
autoencoders on the same triplets. The paper's ImageNet row needs downloaded ImageNet weights, which this project
cannot fetch: the table says so. Writes ``benchmarks/results/embedding_table.json`` and ``.md``.

Example:
    ``python benchmarks/embedding_table.py --data out/data/train out/data/test``
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

if __package__ in (None, ""):  # run as `python benchmarks/<name>.py`: `benchmarks` is the checkout's, not installed
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.common import RESULTS_DIR, parent_parser, results_path, write_results
from g2v_sb3 import Grasp2Vec
from g2v_sb3.representation.autoencoder import train_autoencoder
from g2v_sb3.representation.embedding import PRETRAINED_PATH
from g2v_sb3.representation.evaluate import check_image_sizes, evaluate_model, evaluation_sets
from g2v_sb3.representation.train import recalibrate_batch_norm
from g2v_sb3.representation.triplets import load_triplets

RESULTS = RESULTS_DIR
#: Table 1 of the paper, simulation columns.
PAPER = {"retrieval": {"seen": 0.88, "novel": 0.64}, "localisation": {"seen": 0.96, "novel": 0.77}}
IMAGENET_NOTE = ("not available: the ImageNet baseline needs ImageNet-trained ResNet-50 weights, which this "
                 "project cannot download (and the paper gives no simulation figure for it either)")


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """Command line."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], parents=[parent_parser()])
    p.add_argument("--model", default=str(PRETRAINED_PATH), help="grasp2vec checkpoint (default: the shipped one)")
    p.add_argument("--data", nargs="+", default=["out/data/train", "out/data/test"], help="collection folders")
    p.add_argument("--ae-steps", type=int, default=2000, help="autoencoder training steps")
    p.add_argument("--ae-time-limit", type=float, default=600.0, help="autoencoder training time limit (s)")
    p.add_argument("--ae-model", default="out/autoencoder.pt", help="autoencoder checkpoint (reused if present)")
    p.add_argument("--max-triplets", type=int, default=None, help="at most this many triplets a set")
    p.add_argument("--max-train-triplets", type=int, default=None, help="autoencoder / batch-norm training data")
    p.add_argument("--threads", type=int, default=0)
    p.add_argument("--out", default=None, help="the JSON (default: embedding_table.json in --results; and .md)")
    args = p.parse_args(argv)
    args.out = str(args.out or results_path("embedding_table", args.results))
    return args


def _pct(x: float | None) -> str:
    return "—" if x is None or x != x else f"{100 * x:.1f}%"


def markdown(rows: dict[str, dict[str, dict[str, float]]], sizes: dict[str, int]) -> str:
    """The table as markdown: paper's figures, then ours, per metric."""
    lines = ["| | sim seen | sim novel |", "|---|---|---|"]
    for metric, label in (("retrieval", "Retrieval"), ("localisation", "Localization"),
                          ("outcome_neighbour", "Outcome neighbour")):
        if metric in PAPER:
            lines.append(f"| {label} (paper) | {_pct(PAPER[metric]['seen'])} | {_pct(PAPER[metric]['novel'])} |")
        for name, sets in rows.items():
            seen, novel = sets.get("seen", {}), sets.get("novel", {})
            lines.append(f"| {label} ({name}) | {_pct(seen.get(metric))} | {_pct(novel.get(metric))} |")
        lines.append(f"| {label} (ImageNet) | n/a | n/a |")
        if metric == "localisation":  # the metric before held objects were recorded
            for name, sets in rows.items():
                first = [sets.get(k, {}).get("localisation_first_object") for k in ("seen", "novel")]
                lines.append(f"| {label}, first lifted object only ({name}) | {_pct(first[0])} | {_pct(first[1])} |")
        if metric == "retrieval":  # the headline is by cosine similarity; the loss ranks by dot product
            for name, sets in rows.items():
                dot = [sets.get(k, {}).get("retrieval_by", {}).get("dot") for k in ("seen", "novel")]
                lines.append(f"| {label} by dot product ({name}) | {_pct(dot[0])} | {_pct(dot[1])} |")
    lines.append("")
    lines.append(f"Grasps evaluated: {sizes.get('seen', 0)} seen (held-out bins of training objects), "
                 f"{sizes.get('novel', 0)} novel (test objects). Localization counts a pixel on any object the grasp "
                 "lifted (some grasps lift two; the outcome image shows both). ImageNet: "
                 f"{IMAGENET_NOTE}.")
    return "\n".join(lines) + "\n"


def main(args: argparse.Namespace) -> dict[str, Any]:
    """Evaluate every row, print the table, write JSON and markdown."""
    if args.threads:
        torch.set_num_threads(args.threads)
    model, meta = Grasp2Vec.load_with_meta(args.model)
    sets = evaluation_sets(args.data, meta.training, args.max_triplets, meta.config)
    # the training part of the training split (the held-out bins are the seen evaluation set)
    train_all = load_triplets(args.data, split="train", max_triplets=args.max_train_triplets)
    heldout = np.asarray(meta.training.get("heldout_bins", []), dtype=str)
    train_data = train_all.take(np.flatnonzero(~np.isin(train_all.bin_key, heldout)))
    models: dict[str, Grasp2Vec] = {"grasp2vec": model}
    torch.manual_seed(0)
    untrained = Grasp2Vec(model.config)
    recalibrate_batch_norm(untrained, train_data, 16, 0)  # normalised activations, no learning
    models["untrained"] = untrained.eval()
    ae_path = Path(args.ae_model)
    ae_info: dict[str, Any]
    if ae_path.is_file():
        models["autoencoder"], ae_meta = Grasp2Vec.load_with_meta(ae_path)
        for data in sets.values():
            check_image_sizes(ae_meta.config, data, str(ae_path))
        ae_info = ae_meta.training
    else:
        ae, ae_info = train_autoencoder(train_data, args.ae_steps, time_limit_s=args.ae_time_limit,
                                        config=model.config)
        ae.save(ae_path, training=ae_info)
        models["autoencoder"] = ae
    rows: dict[str, dict[str, dict[str, float]]] = {}
    t0 = time.perf_counter()
    for name, m in models.items():
        rows[name] = {split: evaluate_model(m, data) for split, data in sets.items()}
    sizes = {split: len(data) for split, data in sets.items()}
    table = markdown(rows, sizes)
    print(table)
    result = {"paper": PAPER, "rows": rows, "imagenet": IMAGENET_NOTE, "sizes": sizes, "model": str(args.model),
              "model_training": {k: v for k, v in meta.training.items() if k not in ("history", "heldout_bins")},
              "autoencoder_training": ae_info, "eval_wall_s": time.perf_counter() - t0, "data": args.data}
    out = write_results("embedding_table", result, out=args.out)
    out.with_suffix(".md").write_text(table)
    print(f"wrote {out.with_suffix('.md')}")
    return result


if __name__ == "__main__":
    main(parse_args())
