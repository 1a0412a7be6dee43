"""Regenerate the simulation columns of the paper's Table 1 (retrieval and localisation, seen and novel objects)
for grasp2vec models and their baselines, side by side with the paper's figures; or compare several checkpoints
on the same grasps.

Table 1 (the default): for each ``--model`` (a shipped name such as ``mixloc32k_64``, the default embedding, or a
checkpoint), rows for grasp2vec, the same network untrained, and the same towers trained as autoencoders on the
same triplets. The paper's ImageNet row needs downloaded ImageNet weights, which this project cannot fetch: the
table says so. Writes ``embedding_table_<model>.json`` and ``.md`` (one pair a model: a run of one model never
overwrites another's figures) in ``--results``.

Models (``--models NAME ...``): several checkpoints side by side on the same grasps, each evaluated as
``g2v-eval-embedding`` does (:func:`g2v_sb3.representation.evaluate.evaluate_model`: retrieval by cosine, outcome
neighbour, localisation on any lifted object), on the same collections (typically fresh ones, whose bins no model
trained on: a checkpoint's own held-out-bin rule applies only to its own training shards). With ``--flips``, each
model is also read with a left-right flip averaged in at test time: every scene and outcome embedding is the mean
of the image's and its mirror's, and every heatmap the mean of the scene's and its mirror's (flipped back on the
pixel grid), both on the query ``phi_o`` averaged the same way. The flip costs twice the forward passes. With
``--paired-with NAME``, every other model's plain reading is also compared with ``NAME``'s grasp by grasp: the
mean difference of the per-grasp hits (retrieval by cosine, localisation) and its standard error, in points (the
same grasps, so the bins' spread cancels). Writes ``embedding_models.json`` and ``.md``.

Example:
    ``python benchmarks/embedding_table.py --data out/data/train out/data/test --model mixloc32k_64 paper44_64``;
    ``python benchmarks/embedding_table.py --data out/data/seen_fresh2 out/data/test_fresh --flips
    --models paper44_64 diverse_64=out/exp/g2v_mixed_64.pt --paired-with paper44_64``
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

from benchmarks.common import parent_parser, repo_relative, write_results  # noqa: E402
from g2v_sb3 import Grasp2Vec  # noqa: E402
from g2v_sb3.representation.autoencoder import train_autoencoder  # noqa: E402
from g2v_sb3.representation.embedding import DEFAULT_EMBEDDINGS, PRETRAINED_NAMES, upsample_heatmap  # noqa: E402
from g2v_sb3.representation.evaluate import check_image_sizes, evaluate_model, evaluation_sets  # noqa: E402
from g2v_sb3.representation.metrics import (  # noqa: E402
    embed_triplets,
    heatmap_pixels,
    heatmaps,
    localisation_hits,
    outcome_neighbour_accuracy,
    retrieval_accuracy,
    retrieve,
)
from g2v_sb3.representation.train import recalibrate_batch_norm  # noqa: E402
from g2v_sb3.representation.triplets import NoTripletsError, Triplets, load_triplets  # noqa: E402

#: Table 1 of the paper, simulation columns.
PAPER = {"retrieval": {"seen": 0.88, "novel": 0.64}, "localisation": {"seen": 0.96, "novel": 0.77}}
IMAGENET_NOTE = ("not available: the ImageNet baseline needs ImageNet-trained ResNet-50 weights, which this "
                 "project cannot download (and the paper gives no simulation figure for it either)")
#: The model Table 1 evaluates by default: the default 64 px embedding.
DEFAULT_MODEL = DEFAULT_EMBEDDINGS[64]


def model_spec(spec: str) -> tuple[str, Path]:
    """``NAME=CHECKPOINT`` or a shipped name (:data:`PRETRAINED_NAMES`) -> (name, checkpoint)."""
    name, eq, path = spec.partition("=")
    if not eq:
        if spec not in PRETRAINED_NAMES:
            raise ValueError(f"--models {spec!r}: expected NAME=CHECKPOINT or a shipped name "
                             f"({', '.join(sorted(PRETRAINED_NAMES))})")
        return spec, PRETRAINED_NAMES[spec]
    if not name or not Path(path).is_file():
        raise ValueError(f"--models {spec!r}: expected NAME=CHECKPOINT of an existing file")
    return name, Path(path)


def table_model(spec: str) -> tuple[str, Path]:
    """A Table 1 model: a shipped name, ``NAME=CHECKPOINT``, or a checkpoint file (named by its registry name
    where it is a shipped file, else by its stem) -> (name, checkpoint).
    """
    if "=" not in spec and spec not in PRETRAINED_NAMES and Path(spec).is_file():
        shipped = {p.resolve(): n for n, p in PRETRAINED_NAMES.items()}
        return shipped.get(Path(spec).resolve(), Path(spec).stem), Path(spec)
    try:
        return model_spec(spec)
    except ValueError:
        raise ValueError(f"--model {spec!r}: expected a shipped name ({', '.join(sorted(PRETRAINED_NAMES))}), "
                         "NAME=CHECKPOINT or an existing checkpoint file") from None


# -- Table 1 -------------------------------------------------------------------------------------------------------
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


def table1(args: argparse.Namespace, name: str, path: Path) -> dict[str, Any]:
    """Table 1 of one model: evaluate every row, print the table, write JSON and markdown."""
    model, meta = Grasp2Vec.load_with_meta(path)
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
    for row, m in models.items():
        rows[row] = {split: evaluate_model(m, data) for split, data in sets.items()}
    sizes = {split: len(data) for split, data in sets.items()}
    table = markdown(rows, sizes)
    print(f"Table 1, {name}:\n{table}")
    result = {"paper": PAPER, "rows": rows, "imagenet": IMAGENET_NOTE, "sizes": sizes, "model": repo_relative(path),
              "model_training": {k: v for k, v in meta.training.items() if k not in ("history", "heldout_bins")},
              "autoencoder_training": ae_info, "eval_wall_s": time.perf_counter() - t0, "data": args.data,
              "model_name": name}
    out = write_results(f"embedding_table_{name}", result, args.results, out=args.out)
    out.with_suffix(".md").write_text(table)
    print(f"wrote {out.with_suffix('.md')}")
    return result


# -- several models on the same grasps ------------------------------------------------------------------------------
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


def models_markdown(results: dict[str, Any]) -> str:
    """The comparison: a row per model (and its flipped reading), seen and novel columns."""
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


def compare(args: argparse.Namespace) -> dict[str, Any]:
    """Evaluate every ``--models`` model on every set, print, write JSON and markdown."""
    specs = [model_spec(s) for s in args.models]
    sets: dict[str, Triplets] = {}
    for name, split in (("seen", "train"), ("novel", "test")):
        try:
            sets[name] = load_triplets(args.data, split=split)
        except NoTripletsError:  # no triplet of this split (a broken shard is an error, never skipped)
            continue
    if not sets:
        raise ValueError(f"--data {args.data}: no triplet of the train or test split")
    results: dict[str, Any] = {"command": "python benchmarks/embedding_table.py " + " ".join(args.argv),
                               "data": list(args.data), "sets": {k: len(v) for k, v in sets.items()}, "models": {}}
    hits: dict[str, dict[str, dict[str, np.ndarray]]] = {}
    for name, path in specs:
        model, meta = Grasp2Vec.load_with_meta(path)
        model.eval()
        training = {k: meta.training.get(k) for k in ("steps", "train_triplets", "wall_s", "sources", "lr",
                                                       "lr_schedule") if k in meta.training}
        entry: dict[str, Any] = {"checkpoint": repo_relative(path), "training": training, "plain": {}}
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
    out.with_suffix(".md").write_text(models_markdown(results))
    print(models_markdown(results))
    return results


# -- command line --------------------------------------------------------------------------------------------------
def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """Command line (errors name the bad value and what was expected)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], parents=[parent_parser()])
    p.add_argument("--data", nargs="+", default=["out/data/train", "out/data/test"],
                   help="collection folders: the train split is seen, test novel (default: out/data/train "
                        "out/data/test)")
    table = p.add_argument_group("Table 1 (the default)")
    table.add_argument("--model", nargs="+", default=[DEFAULT_MODEL], metavar="MODEL",
                       help=f"shipped names, NAME=CHECKPOINT or checkpoint files, one table each (default: "
                            f"{DEFAULT_MODEL}, the default embedding)")
    table.add_argument("--ae-steps", type=int, default=2000, help="autoencoder training steps")
    table.add_argument("--ae-time-limit", type=float, default=600.0, help="autoencoder training time limit (s)")
    table.add_argument("--ae-model", default="out/autoencoder.pt", help="autoencoder checkpoint (reused if present)")
    table.add_argument("--max-triplets", type=int, default=None, help="at most this many triplets a set")
    table.add_argument("--max-train-triplets", type=int, default=None, help="autoencoder / batch-norm training data")
    models = p.add_argument_group("several models on the same grasps")
    models.add_argument("--models", nargs="+", default=None, metavar="NAME",
                        help="NAME=CHECKPOINT or a shipped name, one or more (64 px scenes for 64 px data, ...): "
                             "compare them instead of Table 1")
    models.add_argument("--flips", action="store_true", help="also read each model with the left-right flip "
                        "averaged in")
    models.add_argument("--paired-with", default=None, metavar="NAME",
                        help="one of the --models names: every other model's per-grasp differences from it")
    p.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    p.add_argument("--out", default=None, help="the JSON (and .md beside it; default: embedding_table_<model>.json, "
                   "or embedding_models.json with --models, in --results)")
    args = p.parse_args(argv)
    args.argv = list(argv if argv is not None else sys.argv[1:])
    if args.models is not None:
        try:
            names = [model_spec(s)[0] for s in args.models]
        except ValueError as e:
            p.error(str(e))
        if args.paired_with is not None and args.paired_with not in names:
            p.error(f"--paired-with {args.paired_with!r}: expected one of the --models names {names}")
        return args
    if args.flips or args.paired_with is not None:
        p.error("--flips and --paired-with compare --models: pass --models NAME ...")
    try:
        args.table_models = [table_model(s) for s in args.model]
    except ValueError as e:
        p.error(str(e))
    if args.out is not None and len(args.table_models) > 1:
        p.error(f"--out {args.out} with {len(args.table_models)} models: one file a model (leave --out out)")
    return args


def main(args: argparse.Namespace) -> dict[str, Any]:
    """Table 1 for each model (returns its result by model name), or the comparison of ``--models``."""
    if args.threads:
        torch.set_num_threads(args.threads)
    if args.models is not None:
        return compare(args)
    return {name: table1(args, name, path) for name, path in args.table_models}


if __name__ == "__main__":
    main(parse_args())
