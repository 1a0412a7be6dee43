"""The paper's embedding metrics (Table 1): retrieval, outcome neighbours, localisation.

- *Retrieval*: for each grasp, the outcome (among all outcomes of the evaluation set, its own included) nearest to
  ``phi_s(pre) - phi_s(post)``; correct when it shows the object that was grasped.
- *Outcome neighbour* (the paper's ImageNet row): the nearest *other* outcome of each outcome shows the same object.
- *Localisation*: the argmax of ``phi_o(o) . phi_spatial(pre)``, upsampled to image pixels, lies on the grasped
  object in the pre-grasp segmentation mask.

"Nearest" is the largest cosine similarity by default: the paper compares embeddings by cosine everywhere outside
the loss (its ES reward, its 0.7 threshold for a grasped goal), and one outcome with a large norm cannot capture
the queries (with raw dot products, the score the n-pairs loss ranks by, it can). ``similarity="dot"`` and
``"l2"`` (Euclidean) are options; evaluations report all three. Pure maths on arrays: no drawing, no logging.

Example:
    >>> import numpy as np
    >>> anchors = np.array([[1.0, 0.0], [0.0, 1.0]]); outcomes = np.array([[0.9, 0.1], [0.2, 0.8]])
    >>> retrieval_accuracy(anchors, outcomes, np.array([3, 5]))
    1.0
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

from g2v_sb3.representation.embedding import Grasp2Vec, heatmap_argmax
from g2v_sb3.representation.triplets import Triplets

Array = np.ndarray | torch.Tensor


class TripletEmbeddings(NamedTuple):
    """Embeddings of an evaluation set, ``[N, D]`` float32 numpy each."""

    pregrasp: np.ndarray
    postgrasp: np.ndarray
    outcome: np.ndarray


def _np(x: Array) -> np.ndarray:
    return x.detach().cpu().numpy() if isinstance(x, torch.Tensor) else np.asarray(x)


@torch.no_grad()
def embed_triplets(model: Grasp2Vec, data: Triplets, batch_size: int = 256) -> TripletEmbeddings:
    """phi_s of every pre- and post-grasp scene and phi_o of every outcome (the model's current mode)."""
    parts: list[list[np.ndarray]] = [[], [], []]
    for s in range(0, len(data), batch_size):
        sl = slice(s, s + batch_size)
        parts[0].append(model.embed_scene(data.pregrasp[sl]).numpy())
        parts[1].append(model.embed_scene(data.postgrasp[sl]).numpy())
        parts[2].append(model.embed_outcome(data.outcome[sl]).numpy())
    d = model.embedding_dim
    cat = [np.concatenate(p) if p else np.zeros((0, d), np.float32) for p in parts]
    return TripletEmbeddings(*cat)


def similarity_matrix(queries: Array, keys: Array, similarity: str = "dot") -> np.ndarray:
    """``[Q, K]`` scores, larger = nearer: dot product (``"dot"``), cosine or negative Euclidean distance
    (``"l2"``).
    """
    q, k = _np(queries).astype(np.float64), _np(keys).astype(np.float64)
    if q.ndim != 2 or k.ndim != 2 or q.shape[1] != k.shape[1]:
        raise ValueError(f"queries {q.shape} and keys {k.shape}: expected [Q, D] and [K, D]")
    if similarity == "dot":
        return q @ k.T
    if similarity == "cosine":
        qn = q / np.maximum(np.linalg.norm(q, axis=1, keepdims=True), 1e-12)
        kn = k / np.maximum(np.linalg.norm(k, axis=1, keepdims=True), 1e-12)
        return qn @ kn.T
    if similarity == "l2":
        d2 = (q * q).sum(1)[:, None] - 2 * q @ k.T + (k * k).sum(1)[None, :]
        return -np.sqrt(np.maximum(d2, 0.0))
    raise ValueError(f"similarity={similarity!r}: expected 'l2', 'dot' or 'cosine'")


def retrieve(anchors: Array, outcomes: Array, similarity: str = "cosine") -> np.ndarray:
    """``[N]`` index of the outcome nearest to each anchor."""
    return similarity_matrix(anchors, outcomes, similarity).argmax(1)


def retrieval_accuracy(anchors: Array, outcomes: Array, object_ids: Array, similarity: str = "cosine") -> float:
    """Fraction of grasps whose nearest outcome (to the scene difference) shows the grasped object.

    Args:
        anchors: ``[N, D]`` ``phi_s(pre) - phi_s(post)``.
        outcomes: ``[N, D]`` ``phi_o(o)``, row i is grasp i's outcome.
        object_ids: ``[N]`` the object of each grasp.
        similarity: ``"dot"``, ``"cosine"`` or ``"l2"``.
    """
    ids = _np(object_ids)
    if ids.shape[0] != _np(anchors).shape[0] or ids.shape[0] != _np(outcomes).shape[0]:
        raise ValueError(f"{_np(anchors).shape[0]} anchors, {_np(outcomes).shape[0]} outcomes and {ids.shape[0]} "
                         "ids: expected one of each a grasp")
    if ids.size == 0:
        return float("nan")
    return float((ids[retrieve(anchors, outcomes, similarity)] == ids).mean())


def outcome_neighbour_accuracy(outcomes: Array, object_ids: Array, similarity: str = "cosine") -> float:
    """Fraction of outcomes whose nearest other outcome (by cosine: the grasp2vec reward's score) shows the same
    object.
    """
    ids = _np(object_ids)
    if ids.size < 2:
        return float("nan")
    s = similarity_matrix(outcomes, outcomes, similarity)
    np.fill_diagonal(s, -np.inf)
    return float((ids[s.argmax(1)] == ids).mean())


@torch.no_grad()
def localise(model: Grasp2Vec, data: Triplets, batch_size: int = 128) -> np.ndarray:
    """``[N, 2]`` (row, column) pixel of each grasp's heatmap argmax in its pre-grasp scene."""
    out = []
    for s in range(0, len(data), batch_size):
        sl = slice(s, s + batch_size)
        out.append(model.locate(data.outcome[sl], data.pregrasp[sl]))
    return np.concatenate(out) if out else np.zeros((0, 2), np.int64)


def localisation_hits(pixels: np.ndarray, masks: np.ndarray, object_ids: np.ndarray) -> np.ndarray:
    """``[N]`` bool: the pixel lies on the grasped object in the mask.

    Args:
        pixels: ``[N, 2]`` (row, column).
        masks: ``[N, H, W]`` object id per pixel, -1 elsewhere.
        object_ids: ``[N]`` the grasped object of each grasp, or ``[N, K]`` every object it lifted, padded with -1
            (:attr:`Triplets.held`): when a grasp lifted two objects the outcome image shows both, and a pixel on
            either is on an object of the outcome.

    A false-positive triplet (``object_id`` -1: the gripper read "holding" but nothing rose) has no object to find,
    so no pixel is right for it (the paper counts its "empty (meaningless) goal" among the failures); without this,
    every argmax on the tray (mask -1) would count as a hit.
    """
    ids = np.asarray(object_ids)
    ids = ids[:, None] if ids.ndim == 1 else ids
    n = np.arange(len(ids))
    label = masks[n, pixels[:, 0], pixels[:, 1]]
    return ((label[:, None] == ids) & (ids >= 0)).any(axis=1)


@torch.no_grad()
def heatmaps(model: Grasp2Vec, data: Triplets, batch_size: int = 128) -> np.ndarray:
    """``[N, h, w]`` raw heatmaps of each grasp's outcome over its pre-grasp scene."""
    out = [model.heatmap(data.outcome[s:s + batch_size], data.pregrasp[s:s + batch_size]).numpy()
           for s in range(0, len(data), batch_size)]
    return np.concatenate(out)


def heatmap_pixels(maps: np.ndarray, image_size: tuple[int, int]) -> np.ndarray:
    """:func:`g2v_sb3.representation.embedding.heatmap_argmax` on numpy heatmaps."""
    return heatmap_argmax(torch.from_numpy(maps), image_size)
