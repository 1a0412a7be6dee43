"""Table 1 for several grasp2vec checkpoints side by side on the same grasps, with and without test-time flips.

Each model is evaluated as ``g2v-eval-embedding`` does (:func:`g2v_sb3.representation.evaluate.evaluate_model`:
retrieval by cosine, outcome neighbour, localisation on any lifted object), on the same collections (typically
fresh ones, whose bins no model trained on: a checkpoint's own held-out-bin rule applies only to its own training
shards). With ``--flips``, each model is also read with a left-right flip averaged in at test time: every scene and
outcome embedding is the mean of the image's and its mirror's, and every heatmap the mean of the scene's and its
mirror's (flipped back on the pixel grid), both on the query ``phi_o`` averaged the same way. The flip costs
twice the forward passes. With ``--paired-with NAME``, every other model's plain reading is also compared with
``NAME``'s grasp by grasp: the mean difference of the per-grasp hits (retrieval by cosine, localisation) and its
standard error, in points (the same grasps, so the bins' spread cancels).

Writes ``benchmarks/results/embedding_models.json`` and ``.md``. Usage:
``python benchmarks/embedding_models.py --data out/data/seen_fresh2 out/data/test_fresh --flips
--model paper44_64 diverse_64=out/exp/g2v_mixed_64.pt``
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch

if __package__ in (None, ""):  # run as `python benchmarks/<name>.py`: `benchmarks` is the checkout's, not installed
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.common import parent_parser, write_results  # noqa: E402
from g2v_sb3.representation.embedding import PRETRAINED_NAMES, Grasp2Vec, upsample_heatmap  # noqa: E402
from g2v_sb3.representation.evaluate import evaluate_model  # noqa: E402
from g2v_sb3.representation.metrics import (  # noqa: E402
    embed_triplets,
    heatmap_pixels,
    heatmaps,
    localisation_hits,
    outcome_neighbour_accuracy,
    retrieval_accuracy,
    retrieve,
)
from g2v_sb3.representation.triplets import Triplets, load_triplets  # noqa: E402


def model_spec(spec: str) -> tuple[str, Path]:
    """``NAME=CHECKPOINT`` or a shipped name (:data:`PRETRAINED_NAMES`) -> (name, checkpoint)."""
    name, eq, path = spec.partition("=")
    if not eq:
        if spec not in PRETRAINED_NAMES:
            raise ValueError(f"--model {spec!r}: expected NAME=CHECKPOINT or a shipped name "
                             f"({', '.join(sorted(PRETRAINED_NAMES))})")
        return spec, PRETRAINED_NAMES[spec]
    if not name or not Path(path).is_file():
        raise ValueError(f"--model {spec!r}: expected NAME=CHECKPOINT of an existing file")
    return name, Path(path)


def _mirror(images: np.ndarray) -> np.ndarray:
    """Left-right mirror of ``[N, H, W, C]`` images."""
    return np.ascontiguousarray(images[:, :, ::-1])


@torch.no_grad()
def _embed(fn: Any, images: np.ndarray, batch_size: int = 256) -> np.ndarray:
    return np.concatenate([fn(images[s:s + batch_size]).numpy() for s in range(0, len(images), batch_size)])


@torch.no_grad()
def flip_averaged(model: Grasp2Vec, data: Triplets, batch_size: int = 128) -> dict[str, float]:
    """Retrieval, outcome neighbour and localisation with the left-right flip averaged in (see the module doc)."""
    def both(fn: Any, images: np.ndarray) -> np.ndarray:
        return 0.5 * (_embed(fn, images) + _embed(fn, _mirror(images)))

    pre, post = both(model.embed_scene, data.pregrasp), both(model.embed_scene, data.postgrasp)
    out = both(model.embed_outcome, data.outcome)
    size, stride = data.pregrasp.shape[1:3], model.config.scene.stride
    maps = []
    for s in range(0, len(data), batch_size):
        q = torch.from_numpy(out[s:s + batch_size])
        scenes = data.pregrasp[s:s + batch_size]
        # on the pixel grid: a cell is centred on pixel 4 j, its mirror's on 63 - 4 j, between two cells
        a = upsample_heatmap(torch.einsum("bd,bdhw->bhw", q, model.scene_spatial(scenes)), size, stride)
        b = upsample_heatmap(torch.einsum("bd,bdhw->bhw", q, model.scene_spatial(_mirror(scenes))), size, stride)
        maps.append((a + b.flip(-1)).flatten(1).argmax(1).numpy())
    flat = np.concatenate(maps)
    pixels = np.stack([flat // size[1], flat % size[1]], axis=1)
    return {"retrieval": retrieval_accuracy(pre - post, out, data.object_id),
            "outcome_neighbour": outcome_neighbour_accuracy(out, data.object_id),
            "localisation": float(localisation_hits(pixels, data.mask, data.held).mean())}


@torch.no_grad()
def per_grasp_hits(model: Grasp2Vec, data: Triplets) -> dict[str, np.ndarray]:
    """``[N]`` booleans a grasp: its retrieval (by cosine) and its localisation hit, as :func:`evaluate_model`
    counts them (their means are its ``retrieval`` and ``localisation``).
    """
    model.eval()
    emb = embed_triplets(model, data)
    pixels = heatmap_pixels(heatmaps(model, data), data.pregrasp.shape[1:3])
    return {"retrieval": data.object_id[retrieve(emb.pregrasp - emb.postgrasp, emb.outcome)] == data.object_id,
            "localisation": localisation_hits(pixels, data.mask, data.held).astype(bool)}


def paired_difference(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Mean and standard error of ``a - b`` (per-grasp hits of two models on the same grasps), in points."""
    d = 100.0 * (np.asarray(a, np.float64) - np.asarray(b, np.float64))
    return float(d.mean()), float(d.std(ddof=1) / np.sqrt(d.size)) if d.size > 1 else float("nan")


def markdown(results: dict[str, Any]) -> str:
    """The table: a row per model (and its flipped reading), seen and novel columns."""
    sets = results["sets"]
    head = "| Model | trained | " + " | ".join(f"{s} retrieval | {s} localisation" for s in sets) + " |"
    lines = [f"Grasps: {', '.join(f'{s} {n}' for s, n in sets.items())} (`{results['command']}`).", "", head,
             "|" + "---|" * (2 + 2 * len(sets))]
    for name, r in results["models"].items():
        t = r["training"]
        trained = f"{t.get('train_triplets', '?')} triplets, {t.get('steps', '?')} steps, " \
                  f"{t.get('wall_s', float('nan')) / 60:.0f} min"
        for variant in ("plain", "flips"):
            if variant not in r:
                continue
            cells = " | ".join(f"{100 * r[variant][s]['retrieval']:.1f} | {100 * r[variant][s]['localisation']:.1f}"
                               for s in sets)
            label = name if variant == "plain" else f"{name}, flips"
            lines.append(f"| {label} | {trained if variant == 'plain' else ''} | {cells} |")
    if "paired" in results:
        base = results["paired"]["with"]
        lines += ["", f"Paired with `{base}` on the same grasps (mean difference +- standard error, points):", "",
                  "| Model | " + " | ".join(f"{s} retrieval | {s} localisation" for s in sets) + " |",
                  "|" + "---|" * (1 + 2 * len(sets))]
        for name, diff in results["paired"]["models"].items():
            cells = " | ".join(f"{diff[s][m][0]:+.2f} +- {diff[s][m][1]:.2f}" for s in sets
                               for m in ("retrieval", "localisation"))
            lines.append(f"| {name} | {cells} |")
    return "\n".join(lines) + "\n"


def main(args: argparse.Namespace) -> dict[str, Any]:
    """Evaluate every model on every set, print, write JSON and markdown."""
    torch.set_num_threads(args.threads)
    specs = [model_spec(s) for s in args.model]
    sets: dict[str, Triplets] = {}
    for name, split in (("seen", "train"), ("novel", "test")):
        try:
            sets[name] = load_triplets(args.data, split=split)
        except ValueError:
            continue
    if not sets:
        raise ValueError(f"--data {args.data}: no triplet of the train or test split")
    results: dict[str, Any] = {"command": "python benchmarks/embedding_models.py " + " ".join(args.argv),
                               "data": list(args.data), "sets": {k: len(v) for k, v in sets.items()}, "models": {}}
    hits: dict[str, dict[str, dict[str, np.ndarray]]] = {}
    for name, path in specs:
        model, meta = Grasp2Vec.load_with_meta(path)
        model.eval()
        training = {k: meta.training.get(k) for k in ("steps", "train_triplets", "wall_s", "sources", "lr",
                                                       "lr_schedule") if k in meta.training}
        entry: dict[str, Any] = {"checkpoint": str(path), "training": training, "plain": {}}
        for s, data in sets.items():
            entry["plain"][s] = evaluate_model(model, data)
            if args.flips:
                entry.setdefault("flips", {})[s] = flip_averaged(model, data)
            line = f"{name:14s} {s:5s}: retrieval {entry['plain'][s]['retrieval']:.4f}, localisation " \
                   f"{entry['plain'][s]['localisation']:.4f}"
            if args.flips:
                line += f" (flips: {entry['flips'][s]['retrieval']:.4f}, {entry['flips'][s]['localisation']:.4f})"
            print(line, flush=True)
            if args.paired_with is not None:
                hits.setdefault(name, {})[s] = per_grasp_hits(model, data)
        results["models"][name] = entry
    if args.paired_with is not None:
        base = hits[args.paired_with]
        results["paired"] = {"with": args.paired_with, "models": {
            name: {s: {m: paired_difference(h[s][m], base[s][m]) for m in ("retrieval", "localisation")}
                   for s in sets} for name, h in hits.items() if name != args.paired_with}}
    out = write_results("embedding_models", results, results_dir=args.results, out=args.out)
    out.with_suffix(".md").write_text(markdown(results))
    print(markdown(results))
    return results


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    """Command-line arguments."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], parents=[parent_parser()])
    p.add_argument("--data", nargs="+", required=True, help="collection folder(s): the train split is seen, test novel")
    p.add_argument("--model", nargs="+", default=["paper44_64"],
                   help="NAME=CHECKPOINT or a shipped name, one or more (64 px scenes for 64 px data, ...)")
    p.add_argument("--flips", action="store_true", help="also read each model with the left-right flip averaged in")
    p.add_argument("--paired-with", default=None, metavar="NAME",
                   help="one of the --model names: every other model's per-grasp differences from it")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--out", default=None, help="JSON file (default: benchmarks/results/embedding_models.json)")
    args = p.parse_args(argv)
    args.argv = list(argv if argv is not None else sys.argv[1:])
    try:
        names = [model_spec(s)[0] for s in args.model]
    except ValueError as e:
        p.error(str(e))
    if args.paired_with is not None and args.paired_with not in names:
        p.error(f"--paired-with {args.paired_with!r}: expected one of the --model names {names}")
    return args


if __name__ == "__main__":
    main(parse())
