"""Where a grasp2vec model's localisation misses land, and what the cell-to-pixel mapping does to the figure.

For each evaluation set (as ``g2v-eval-embedding`` builds them): the hit rate (a pixel on any object the grasp
lifted; also on the first one only, and by how many it lifted), the share of grasps whose argmax
lands on another object or on the tray, how far misses are from the grasped object (px), false-positive triplets
(the gripper read "holding" while nothing rose: no pixel can be right), the hit rate by the object's area, by the
number of objects in the scene and by whether the object touches another, the hit rate with the heatmap normalised
per cell (cosine, or by the square root of the cell's norm) against the paper's dot product, and under three
mappings of the heatmap to pixels: the block-middle reading (bilinear, ``align_corners=False``, what the project
first used), bilinear between the cells' real centres, and bicubic between them (the shipped
:func:`upsample_heatmap`).

Usage: ``python benchmarks/studies/localisation_misses.py --data out/data/train out/data/test``
Writes ``benchmarks/studies/results/localisation_misses.json``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np
import torch
import torch.nn.functional as F  # noqa: N812 - the usual torch alias

if __package__ in (None, ""):  # run as `python benchmarks/studies/<name>.py`: the checkout's root on the path
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from benchmarks.common import STUDIES_RESULTS, results_path, write_results
from benchmarks.studies.flags import parent_parser
from g2v_sb3.representation.embedding import Grasp2Vec, heatmap_argmax, upsample_heatmap
from g2v_sb3.representation.evaluate import evaluation_sets
from g2v_sb3.representation.metrics import heatmaps, localisation_hits

RESULTS = STUDIES_RESULTS
#: The model of the committed results (``paper44_64``, the default embedding when they were made).
MODEL = "g2v_sb3/weights/paper44_64.pt"


def argmax_pixels(up: torch.Tensor) -> np.ndarray:
    """``[B, 2]`` (row, column) of each ``[B, H, W]`` map's maximum."""
    flat = up.flatten(1).argmax(1).numpy()
    return np.stack([flat // up.shape[2], flat % up.shape[2]], axis=1)


def mappings(maps: np.ndarray, size: tuple[int, int], stride: int) -> dict[str, np.ndarray]:
    """Argmax pixels under each cell-to-pixel mapping."""
    t = torch.from_numpy(maps)[:, None].float()
    h, w = maps.shape[1:]
    span = ((h - 1) * stride + 1, (w - 1) * stride + 1)
    pad = (0, size[1] - span[1], 0, size[0] - span[0])
    centres_bilinear = F.pad(F.interpolate(t, size=span, mode="bilinear", align_corners=True), pad, mode="replicate")
    return {
        "block_middle_bilinear": argmax_pixels(F.interpolate(t, size=size, mode="bilinear", align_corners=False)[:, 0]),
        "centres_bilinear": argmax_pixels(centres_bilinear[:, 0]),
        "centres_bicubic": argmax_pixels(upsample_heatmap(torch.from_numpy(maps), size, stride)),
    }


@torch.no_grad()
def cell_norms(model: Grasp2Vec, data, batch_size: int = 128) -> np.ndarray:  # noqa: ANN001 - a Triplets
    """``[N, h, w]`` the norm of each cell's ``phi_spatial`` feature in each pre-grasp scene."""
    return np.concatenate([model.scene_spatial(data.pregrasp[s:s + batch_size]).norm(dim=1).numpy()
                           for s in range(0, len(data), batch_size)])


def by_heatmap(maps: np.ndarray, norms: np.ndarray, data, stride: int) -> dict[str, float]:  # noqa: ANN001
    """Hit rate with the paper's heatmap (raw dot products) and two normalisations of it per cell: by the cell
    feature's norm (a cosine) and by its square root.
    """
    size = data.pregrasp.shape[1:3]
    norms = np.maximum(norms, 1e-6)
    variants = {"dot": maps, "cosine": maps / norms, "dot_over_sqrt_norm": maps / np.sqrt(norms)}
    return {k: float(localisation_hits(heatmap_argmax(torch.from_numpy(v), size, stride), data.mask,
                                       data.held).mean()) for k, v in variants.items()}


def analyse(model: Grasp2Vec, data) -> dict:  # noqa: ANN001 - a Triplets
    """The figures of one evaluation set."""
    maps = heatmaps(model, data)
    size = data.pregrasp.shape[1:3]
    n, ids = np.arange(len(data)), data.object_id
    by_mapping = mappings(maps, size, model.config.scene.stride)
    px = by_mapping["centres_bicubic"]
    label = data.mask[n, px[:, 0], px[:, 1]]
    held = data.held  # a hit is a pixel on any object the grasp lifted
    n_held = (held >= 0).sum(axis=1)
    hit = localisation_hits(px, data.mask, held)  # a false-positive triplet (id -1) is always a miss
    dist = []
    for i in np.flatnonzero(~hit & (ids >= 0)):
        on = np.isin(data.mask[i], held[i][held[i] >= 0]).astype(np.uint8)
        if on.any():
            dist.append(float(cv2.distanceTransform(1 - on, cv2.DIST_L2, 3)[px[i, 0], px[i, 1]]))
    return {
        "n_triplets": len(data),
        "false_positive_triplets": int((ids < 0).sum()),
        "hit": float(hit.mean()),
        "hit_first_object_only": float(localisation_hits(px, data.mask, ids).mean()),
        "hit_by_objects_lifted": {str(k): _rate(hit, n_held == k) for k in np.unique(n_held[ids >= 0])},
        "miss_on_other_object": float((~hit & (label >= 0) & (ids >= 0)).mean()),
        "miss_on_tray_or_floor": float((~hit & (label < 0) & (ids >= 0)).mean()),
        "miss_false_positive": float((ids < 0).mean()),
        "miss_distance_px_quartiles": np.percentile(dist, [25, 50, 75]).round(2).tolist() if dist else [],
        "hit_by_mapping": {k: float(localisation_hits(v, data.mask, held).mean()) for k, v in by_mapping.items()},
        "hit_by_heatmap": by_heatmap(maps, cell_norms(model, data), data, model.config.scene.stride),
        "hit_by_object_area_px": by_area(hit, data.mask, ids),
        **by_clutter(hit, data.mask, ids),
    }


AREA_EDGES = (0, 40, 80, 160, 10**9)


def _rate(hit: np.ndarray, sel: np.ndarray) -> dict[str, float | None]:
    """How many grasps ``sel`` picks and the share of them that are hits (None for none)."""
    return {"n": int(sel.sum()), "hit": float(hit[sel].mean()) if sel.any() else None}


def by_area(hit: np.ndarray, masks: np.ndarray, ids: np.ndarray) -> dict[str, dict[str, float | None]]:
    """Hit rate of the grasps with an object (false positives left out), by the object's pixels in the scene, counted
    at 64 px (a larger scene's counts scaled by ``64^2 / (H W)``, so that the same object falls in the same band at
    every image size).
    """
    real = np.flatnonzero(ids >= 0)
    area = (masks[real] == ids[real, None, None]).sum((1, 2)) * (64 * 64) / (masks.shape[1] * masks.shape[2])
    return {f"{lo}-{hi if hi < 10**9 else 'inf'}": _rate(hit[real], (area >= lo) & (area < hi))
            for lo, hi in zip(AREA_EDGES[:-1], AREA_EDGES[1:], strict=True)}


def by_clutter(hit: np.ndarray, masks: np.ndarray, ids: np.ndarray) -> dict[str, dict[str, dict[str, float | None]]]:
    """Hit rate of the grasps with an object, by how many objects the scene shows and by whether the grasped object
    touches another one in the mask (an 8-neighbour pixel of another object).
    """
    real = np.flatnonzero(ids >= 0)
    n_objects = np.array([np.unique(masks[i][masks[i] >= 0]).size for i in real])
    touching = np.zeros(real.size, bool)
    for k, i in enumerate(real):
        on = (masks[i] == ids[i]).astype(np.uint8)
        ring = cv2.dilate(on, np.ones((3, 3), np.uint8)) > on
        touching[k] = bool(((masks[i] >= 0) & ring).any())
    hit = hit[real]
    return {"hit_by_objects_in_scene": {str(k): _rate(hit, n_objects == k) for k in np.unique(n_objects)},
            "hit_by_contact": {"touching_another_object": _rate(hit, touching), "isolated": _rate(hit, ~touching)}}


def main(argv: list[str] | None = None) -> dict:
    """Analyse every evaluation set, print and write JSON."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], parents=[parent_parser()])
    p.add_argument("--model", default=MODEL, help=f"the checkpoint (default: {MODEL})")
    p.add_argument("--data", nargs="+", default=["out/data/train", "out/data/test"])
    p.add_argument("--out", type=Path, default=None, help="the JSON (default: localisation_misses.json in --results)")
    args = p.parse_args(argv)
    args.out = args.out or results_path("localisation_misses", args.results)
    model, meta = Grasp2Vec.load_with_meta(args.model)
    result = {"model": args.model, "data": args.data, "sets": {}}
    for name, data in evaluation_sets(args.data, meta.training, config=meta.config).items():
        r = result["sets"][name] = analyse(model.eval(), data)
        print(f"{name:6s} {r['n_triplets']} grasps: hit {r['hit']:.3f}; misses on another object "
              f"{r['miss_on_other_object']:.3f}, on the tray {r['miss_on_tray_or_floor']:.3f}; miss distance "
              f"quartiles {r['miss_distance_px_quartiles']} px; false positives {r['false_positive_triplets']}; by "
              "mapping " + ", ".join(f"{k} {v:.3f}" for k, v in r["hit_by_mapping"].items()) + "; by heatmap "
              + ", ".join(f"{k} {v:.3f}" for k, v in r["hit_by_heatmap"].items()))
    write_results("localisation_misses", result, out=args.out)
    return result


if __name__ == "__main__":
    main()
