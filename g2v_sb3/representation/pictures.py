"""Pictures of an embedding at work: localisation heatmaps (the paper's Figure 5) and retrievals (Appendix A).

Drawing only (opencv); the numbers come from :mod:`g2v_sb3.representation.metrics`.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import torch

from g2v_sb3.representation.embedding import upsample_heatmap
from g2v_sb3.representation.metrics import heatmap_pixels, localisation_hits
from g2v_sb3.representation.triplets import Triplets

SCALE = 4
GREEN, RED = (0, 200, 0), (0, 0, 230)  # BGR


def _big(rgb: np.ndarray) -> np.ndarray:
    return cv2.resize(np.ascontiguousarray(rgb[..., ::-1]), None, fx=SCALE, fy=SCALE, interpolation=cv2.INTER_NEAREST)


def _label(img: np.ndarray, text: str) -> np.ndarray:
    img = img.copy()
    cv2.putText(img, text, (3, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    return img


def _row(images: list[np.ndarray]) -> np.ndarray:
    """Images side by side, each padded (white, at the bottom) to the tallest: outcome images may be smaller than
    scenes.
    """
    height = max(im.shape[0] for im in images)
    return np.concatenate([np.pad(im, ((0, height - im.shape[0]), (0, 0), (0, 0)), constant_values=255)
                           for im in images], 1)


def _write(path: Path, rows: list[np.ndarray]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    width = max(r.shape[1] for r in rows)
    rows = [np.pad(r, ((0, 4), (0, width - r.shape[1]), (0, 0)), constant_values=255) for r in rows]
    if not cv2.imwrite(str(path), np.concatenate(rows)):
        raise OSError(f"could not write {path}")
    return path


def save_heatmaps(path: str | Path, data: Triplets, maps: np.ndarray) -> Path:
    """One row per grasp: the pre-grasp scene with the argmax marked (green on the grasped object, red off it), the
    heatmap over the scene, the grasped object's mask, and the outcome image.

    Args:
        path: the PNG to write.
        data: the grasps.
        maps: ``[N, h, w]`` their heatmaps (:func:`g2v_sb3.representation.metrics.heatmaps`).
    """
    size = data.pregrasp.shape[1:3]
    pixels = heatmap_pixels(maps, size)
    on_pixels = upsample_heatmap(torch.from_numpy(maps), size).numpy()
    hits = localisation_hits(pixels, data.mask, data.held)
    rows = []
    for k in range(len(data)):
        scene = _big(data.pregrasp[k])
        r, c = pixels[k]
        hit = hits[k]
        marked = scene.copy()
        cv2.circle(marked, (int(c) * SCALE + SCALE // 2, int(r) * SCALE + SCALE // 2), 6, GREEN if hit else RED, 2)
        m = on_pixels[k]
        norm = ((m - m.min()) / max(float(m.max() - m.min()), 1e-12) * 255).astype(np.uint8)
        heat = cv2.applyColorMap(cv2.resize(norm, None, fx=SCALE, fy=SCALE, interpolation=cv2.INTER_NEAREST),
                                 cv2.COLORMAP_JET)
        overlay = cv2.addWeighted(scene, 0.45, heat, 0.55, 0)
        lifted = data.held[k][data.held[k] >= 0]
        mask = np.where(np.isin(data.mask[k], lifted)[..., None], 255, 40).astype(np.uint8).repeat(3, 2)
        rows.append(_row([_label(marked, "scene + argmax"), _label(overlay, "heatmap"),
                          _label(_big(mask), "grasped object"), _label(_big(data.outcome[k]), "outcome")]))
    return _write(Path(path), rows)


def save_retrievals(path: str | Path, data: Triplets, queries: np.ndarray, retrieved: np.ndarray) -> Path:
    """One row per query grasp: its pre- and post-grasp scenes, the outcome retrieved by ``phi_s(pre) - phi_s(post)``
    (framed green when it shows the grasped object, red when not), and the grasp's own outcome (the truth).

    Args:
        path: the PNG to write.
        data: the evaluation set.
        queries: ``[Q]`` indices of the query grasps.
        retrieved: ``[Q]`` index of the outcome retrieved for each.
    """
    rows = []
    for q, r in zip(queries, retrieved, strict=True):
        hit = data.object_id[r] == data.object_id[q]
        got = cv2.copyMakeBorder(_big(data.outcome[r])[3:-3, 3:-3], 3, 3, 3, 3, cv2.BORDER_CONSTANT,
                                 value=GREEN if hit else RED)
        rows.append(_row([_label(_big(data.pregrasp[q]), "pre"), _label(_big(data.postgrasp[q]), "post"),
                          _label(got, "retrieved"), _label(_big(data.outcome[q]), "truth")]))
    return _write(Path(path), rows)
