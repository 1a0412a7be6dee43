"""Evaluation of a grasp2vec model (``g2v-eval-embedding``): the paper's Table 1 metrics on seen and novel objects.

*Seen* = triplets of the ``train`` object split; those from the model's own training shards count only when their
bin was held out (the checkpoint records which), so no evaluation scene was trained on. *Novel* = the ``test``
split. Prints a table, writes JSON, and with ``--pictures DIR`` draws heatmaps (Figure 5) and retrievals
(Appendix A) as PNG.

Example:
    ``g2v-eval-embedding --model out/grasp2vec.pt --data out/data/train out/data/test --out out/eval.json``
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from g2v_sb3.checks import check_non_negative_int, check_positive_int
from g2v_sb3.representation.embedding import PRETRAINED_PATHS, CheckpointError, Grasp2Vec, Grasp2VecConfig
from g2v_sb3.representation.metrics import (
    embed_triplets,
    heatmap_pixels,
    heatmaps,
    localisation_hits,
    outcome_neighbour_accuracy,
    retrieval_accuracy,
    retrieve,
)
from g2v_sb3.representation.triplets import NoTripletsError, Triplets, load_triplets

SIMILARITIES = ("dot", "cosine", "l2")


def evaluation_sets(folders: Sequence[str | Path], training: dict[str, Any] | None = None,
                    max_triplets: int | None = None, config: Grasp2VecConfig | None = None) -> dict[str, Triplets]:
    """The ``seen`` and ``novel`` evaluation sets of some collections (either may be empty and is then left out).

    Args:
        folders: collection folders.
        training: a checkpoint's training summary; train-split triplets from its training shards are kept only
            when their bin is in its ``heldout_bins``.
        max_triplets: at most this many triplets a set.
        config: the architecture of the model to evaluate; its scene and outcome sizes must be the data's
            (:func:`check_image_sizes`).

    Raises:
        ValueError: no triplet of either split (after dropping trained-on bins), or images of another size than
            ``config``'s.
    """
    trained = {str(s) for s in (training or {}).get("sources", [])}
    heldout = np.asarray((training or {}).get("heldout_bins", []), dtype=str)
    out: dict[str, Triplets] = {}
    for name, split in (("seen", "train"), ("novel", "test")):
        try:
            data = load_triplets(folders, split=split)
        except NoTripletsError:  # no triplet of this split in the folders (a broken shard is an error)
            continue
        keep = ~np.isin(data.source, list(trained)) | np.isin(data.bin_key, heldout)
        data = data.take(np.flatnonzero(keep)[:max_triplets])
        if len(data):
            if config is not None:
                check_image_sizes(config, data)
            out[name] = data
    if not out:
        raise ValueError(f"{list(map(str, folders))}: no triplet to evaluate on (every train-split bin was trained "
                         "on and there is no test split): collect evaluation data with another --seed")
    return out


def check_image_sizes(config: Grasp2VecConfig, data: Triplets, what: str = "the model") -> None:
    """Refuse to evaluate a model on scenes or outcomes of another size than it was trained on (the towers are
    fully convolutional, so it would run, but an object's size in pixels would not be the one its features learned).

    Raises:
        ValueError: naming both sizes.
    """
    scene, outcome = data.pregrasp.shape[1], data.outcome.shape[1]
    if (scene, outcome) != (config.image_size, config.outcome_size):
        raise ValueError(f"{what} was trained on {config.image_size} px scenes and {config.outcome_size} px outcomes; "
                         f"the data hold {scene} px scenes and {outcome} px outcomes: evaluate it on a collection "
                         f"made with g2v-collect --image-size {config.image_size} --outcome-size "
                         f"{config.outcome_size}")


def evaluate_model(model: Grasp2Vec, data: Triplets) -> dict[str, Any]:
    """Retrieval (per similarity), outcome-neighbour and localisation accuracy of ``model`` on ``data``."""
    model.eval()
    emb = embed_triplets(model, data)
    anchors = emb.pregrasp - emb.postgrasp
    ids = data.object_id
    maps = heatmaps(model, data)
    pixels = heatmap_pixels(maps, data.pregrasp.shape[1:3])
    hits = localisation_hits(pixels, data.mask, data.held)
    n_held = (data.held >= 0).sum(axis=1)
    retrieval_by = {s: retrieval_accuracy(anchors, emb.outcome, ids, s) for s in SIMILARITIES}
    return {
        "n_triplets": len(data),
        "n_objects": int(np.unique(ids).size),
        "retrieval": retrieval_by["cosine"],
        "retrieval_by": retrieval_by,
        "outcome_neighbour": outcome_neighbour_accuracy(emb.outcome, ids),
        # on any object the grasp lifted (the outcome image shows them all)
        "localisation": float(hits.mean()),
        # on the first lifted object only (what this figure was before held objects were recorded)
        "localisation_first_object": float(localisation_hits(pixels, data.mask, ids).mean()),
        "localisation_single_object": float(hits[n_held == 1].mean()) if (n_held == 1).any() else float("nan"),
        # what chance gives: the lifted objects' share of the pixels of its scene
        # (0 for a false-positive triplet: no pixel is right for it)
        "localisation_chance": float(np.mean([np.isin(m, h[h >= 0]).mean() for m, h in
                                              zip(data.mask, data.held, strict=True)])),
        "false_positive_triplets": int((ids < 0).sum()),
        "multi_object_triplets": int((n_held > 1).sum()),
    }


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """The command line of ``g2v-eval-embedding``."""
    p = argparse.ArgumentParser(prog="g2v-eval-embedding", description=__doc__.split("\n\n")[0])
    p.add_argument("--model", required=True,
                   help="checkpoint (.pt) from g2v-train-embedding, or 'pretrained' (the shipped weights for the "
                        "data's scene size)")
    p.add_argument("--data", nargs="+", required=True, help="collection folder(s) from g2v-collect")
    p.add_argument("--out", default=None,
                   help="JSON file to write (default: MODEL without suffix + _eval.json; for 'pretrained', "
                        "grasp2vec_small_SIZE_eval.json in the current folder, not inside the installed package)")
    p.add_argument("--pictures", default=None, help="folder for heatmap and retrieval PNGs")
    p.add_argument("--max-triplets", type=int, default=None, help="at most this many triplets a set")
    p.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    a = p.parse_args(argv)
    try:
        if a.max_triplets is not None:
            check_positive_int("--max-triplets", a.max_triplets)
        check_non_negative_int("--threads", a.threads)
    except ValueError as e:
        p.error(str(e))
    return a


def main(args: argparse.Namespace) -> dict[str, Any]:
    """Evaluate, print, write JSON (and pictures); returns the results."""
    if args.threads:
        torch.set_num_threads(args.threads)
    if args.model == "pretrained":  # the shipped weights for the data's scene size
        size = int(load_triplets(args.data, max_triplets=1).pregrasp.shape[1])
        if size not in PRETRAINED_PATHS:
            raise ValueError(f"{list(map(str, args.data))}: {size} px scenes; weights ship for "
                             f"{' and '.join(map(str, sorted(PRETRAINED_PATHS)))} px")
        args.model = str(PRETRAINED_PATHS[size])
        default_out = Path(PRETRAINED_PATHS[size].stem + "_eval.json")  # the current folder, not the package's
    else:
        default_out = Path(args.model).with_name(Path(args.model).stem + "_eval.json")
    out = Path(args.out) if args.out else default_out
    model, meta = Grasp2Vec.load_with_meta(args.model)
    sets = evaluation_sets(args.data, meta.training, args.max_triplets, meta.config)
    results: dict[str, Any] = {"model": str(args.model), "data": [str(d) for d in args.data], "sets": {}}
    for name, data in sets.items():
        results["sets"][name] = evaluate_model(model, data)
        r = results["sets"][name]
        print(f"{name:6s} {r['n_triplets']:5d} grasps of {r['n_objects']:2d} objects: retrieval {r['retrieval']:.3f} "
              f"(by cosine; dot {r['retrieval_by']['dot']:.3f}, l2 {r['retrieval_by']['l2']:.3f}), outcome neighbour "
              f"{r['outcome_neighbour']:.3f}, localisation {r['localisation']:.3f} "
              f"(chance {r['localisation_chance']:.3f})")
        if args.pictures:
            from g2v_sb3.representation.pictures import save_heatmaps, save_retrievals

            folder = Path(args.pictures)
            emb = embed_triplets(model, data)
            picks = np.random.default_rng(0).choice(len(data), size=min(8, len(data)), replace=False)
            save_heatmaps(folder / f"heatmaps_{name}.png", data.take(picks), heatmaps(model, data.take(picks)))
            retrieved = retrieve(emb.pregrasp - emb.postgrasp, emb.outcome)
            save_retrievals(folder / f"retrievals_{name}.png", data, picks, retrieved[picks])
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=1))
    print(f"g2v-eval-embedding: wrote {out}")
    return results


def cli(argv: Sequence[str] | None = None) -> None:
    """Entry point of ``g2v-eval-embedding``."""
    args = parse_args(argv)  # argparse's own errors exit with status 2
    try:
        main(args)
    except (ValueError, FileNotFoundError, CheckpointError) as e:
        print(f"g2v-eval-embedding: error: {e}", file=sys.stderr)
        raise SystemExit(2) from None


if __name__ == "__main__":
    cli()
