"""The keep threshold of ``LocalisingGrasper``, calibrated on seen objects only, and checked on novel ones.

Reads a collection of the ``train`` split (seen objects; e.g. ``g2v-collect --split train --n-objects 6
--grasps-per-bin 10``), embeds every outcome image with each model, and draws pairs
(:func:`g2v_sb3.instance.keep_threshold.outcome_pairs`): two grasps of one object from different bins (*same*), two
grasps of different objects in one bin (*other*). The curve is the share of each kept at every threshold; the
calibrated threshold is the lowest whose other-object share is at most ``--max-false-keep``. A collection of the
``test`` split (novel objects), if given, is read with the same threshold only to report what it does there; it never
moves the threshold.

Writes ``benchmarks/studies/results/keep_threshold.json`` and a PNG of the curves beside it. Usage:
``python benchmarks/studies/keep_threshold.py --seen out/data/seen_fresh2 --novel out/data/test_fresh
--model paper44_64=g2v_sb3/weights/paper44_64.pt``
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch

if __package__ in (None, ""):  # run as `python benchmarks/studies/<name>.py`: the checkout's root on the path
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from benchmarks.common import results_path, write_results  # noqa: E402
from benchmarks.studies.flags import parent_parser  # noqa: E402
from g2v_sb3.instance.keep_threshold import (  # noqa: E402
    DEFAULT_MAX_FALSE_KEEP,
    calibrate_threshold,
    calibration_curve,
    outcome_pairs,
    pair_cosines,
)
from g2v_sb3.representation.embedding import Grasp2Vec  # noqa: E402
from g2v_sb3.representation.triplets import load_triplets  # noqa: E402


@torch.no_grad()
def unit_outcomes(model: Grasp2Vec, outcomes: np.ndarray, batch_size: int = 256) -> np.ndarray:
    """Normalised ``phi_o`` of every outcome image, as the grasper's check computes it."""
    z = np.concatenate([model.embed_outcome(outcomes[s:s + batch_size]).numpy()
                        for s in range(0, len(outcomes), batch_size)]).astype(np.float64)
    return z / np.maximum(np.linalg.norm(z, axis=1, keepdims=True), 1e-8)


def split_curve(model: Grasp2Vec, folder: str, split: str, seed: int) -> tuple[Any, dict[str, Any]]:
    """The calibration curve of one split's collection."""
    data = load_triplets([folder], split=split)
    same, other = outcome_pairs(data.object_id, data.bin_key, data.held, seed=seed)
    units = unit_outcomes(model, data.outcome)
    curve = calibration_curve(pair_cosines(units, same), pair_cosines(units, other))
    n_objects = int(np.unique(data.object_id[data.object_id >= 0]).size)
    return curve, {"folder": folder, "grasps": len(data), "objects": n_objects}


def _at(curve: Any, threshold: float) -> dict[str, float]:
    k = int(np.argmin(np.abs(curve.thresholds - threshold)))
    return {"threshold": float(curve.thresholds[k]), "keep_same": float(curve.keep_same[k]),
            "keep_other": float(curve.keep_other[k])}


def plot(results: dict[str, Any], path: Path) -> None:
    """Keep rates against the threshold, one panel per model (cv2: matplotlib is not a dependency)."""
    import cv2

    models = results["models"]
    pw, ph, left, bottom, top = 420, 300, 45, 40, 40
    img = np.full((ph, pw * len(models), 3), 255, np.uint8)
    colours = {"same": (60, 160, 40), "other": (40, 40, 210)}  # BGR: green, red
    font = cv2.FONT_HERSHEY_SIMPLEX
    for k, (name, r) in enumerate(models.items()):
        x0 = k * pw

        def px(t: float, v: float, x0: int = x0) -> tuple[int, int]:
            return (int(x0 + left + (t - 0.3) / 0.7 * (pw - left - 15)), int(top + (1 - v) * (ph - top - bottom)))

        for v in (0.0, 0.25, 0.5, 0.75, 1.0):
            cv2.line(img, px(0.3, v), px(1.0, v), (225, 225, 225), 1)
            cv2.putText(img, f"{v:.2f}", (x0 + 5, px(0.3, v)[1] + 4), font, 0.35, (0, 0, 0), 1)
        for t in (0.3, 0.5, 0.7, 0.9):
            cv2.putText(img, f"{t:.1f}", (px(t, 0)[0] - 8, ph - bottom + 15), font, 0.35, (0, 0, 0), 1)
        for split, thick in (("seen", 2), ("novel", 1)):
            if split not in r:
                continue
            c = r[split]["curve"]
            for kind in ("same", "other"):
                pts = np.array([px(t, v) for t, v in zip(c["thresholds"], c[f"keep_{kind}"], strict=True)], np.int32)
                cv2.polylines(img, [pts], False, colours[kind], thick, cv2.LINE_AA)
        cv2.line(img, px(r["calibrated_threshold"], 0), px(r["calibrated_threshold"], 1), (0, 0, 0), 1)
        cv2.line(img, px(0.7, 0), px(0.7, 1), (150, 150, 150), 1)
        cv2.putText(img, f"{name}: calibrated {r['calibrated_threshold']:.2f} (grey: 0.7)", (x0 + 10, 15), font,
                    0.4, (0, 0, 0), 1)
        cv2.putText(img, "kept: same object (green), other (red); seen thick, novel thin", (x0 + 10, 30), font,
                    0.33, (0, 0, 0), 1)
        cv2.putText(img, "keep threshold (cosine)", (x0 + pw // 2 - 60, ph - 8), font, 0.38, (0, 0, 0), 1)
    cv2.imwrite(str(path), img)


def main(args: argparse.Namespace) -> dict[str, Any]:
    """Calibrate each model, print, write JSON and the PNG."""
    torch.set_num_threads(args.threads)
    results: dict[str, Any] = {"command": "python benchmarks/studies/keep_threshold.py " + " ".join(args.argv),
                               "max_false_keep": args.max_false_keep, "models": {}}
    for spec in args.model:
        name, _, path = spec.partition("=")
        model = Grasp2Vec.load(path).eval()
        seen, seen_info = split_curve(model, args.seen, "train", args.seed)
        threshold = calibrate_threshold(seen, args.max_false_keep)
        entry: dict[str, Any] = {"checkpoint": path, "calibrated_threshold": threshold,
                                 "seen": {**seen_info, "pairs": [seen.n_same, seen.n_other], "curve": seen.to_dict(),
                                          "at_calibrated": _at(seen, threshold), "at_0.7": _at(seen, 0.7)}}
        if args.novel:
            novel, novel_info = split_curve(model, args.novel, "test", args.seed)
            entry["novel"] = {**novel_info, "pairs": [novel.n_same, novel.n_other], "curve": novel.to_dict(),
                              "at_calibrated": _at(novel, threshold), "at_0.7": _at(novel, 0.7)}
        results["models"][name] = entry
        line = f"{name}: calibrated threshold {threshold:.2f} (other kept <= {args.max_false_keep:.3f} on seen pairs)"
        for split in ("seen", "novel"):
            if split in entry:
                a, b = entry[split]["at_calibrated"], entry[split]["at_0.7"]
                line += (f"; {split}: same kept {a['keep_same']:.3f}, other kept {a['keep_other']:.3f} "
                         f"(at 0.7: {b['keep_same']:.3f}, {b['keep_other']:.3f})")
        print(line, flush=True)
    out = write_results("keep_threshold", results, out=args.out)
    plot(results, out.with_suffix(".png"))
    print(f"wrote {out.with_suffix('.png')}")
    return results


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    """Command-line arguments."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], parents=[parent_parser(seed=0)])
    p.add_argument("--seen", required=True, help="a collection of the train split (seen objects): calibrates")
    p.add_argument("--novel", default=None, help="a collection of the test split (novel objects): reported only")
    p.add_argument("--model", nargs="+", default=["paper44_64=g2v_sb3/weights/paper44_64.pt"],
                   help="NAME=CHECKPOINT, one or more")
    p.add_argument("--max-false-keep", type=float, default=DEFAULT_MAX_FALSE_KEEP,
                   help="the share of other-object pairs the threshold may keep")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", default=None, help="the JSON (default: keep_threshold.json in --results)")
    args = p.parse_args(argv)
    for spec in args.model:
        if "=" not in spec or not spec.split("=", 1)[0]:
            p.error(f"--model {spec!r}: expected NAME=CHECKPOINT")
    args.out = str(args.out or results_path("keep_threshold", args.results))
    args.argv = list(argv) if argv is not None else sys.argv[1:]
    return args


if __name__ == "__main__":
    main(parse())
