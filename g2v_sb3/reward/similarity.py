"""Grasp2vec's embedding-similarity (ES) reward, shared by :mod:`g2v_sb3.reward.rewards` and
:mod:`g2v_sb3.reward.relabel`.

The reward of a grasp that held something is ``cos(phi_o(goal), phi_o(outcome))`` (Jang et al. 2018, section 4,
"Embedding Similarity"), optionally thresholded to 0/1; a grasp that held nothing earns 0 whatever the goal.
Images arrive either channels-last ``(..., H, W, 3)`` (as the envs emit them) or channels-first ``(..., 3, H, W)``
(as SB3's ``VecTransposeImage`` stores them).
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from collections.abc import Callable
from typing import Literal, NamedTuple

import numpy as np
import torch

from g2v_sb3.protocols import OutcomeEmbedder

Layout = Literal["hwc", "chw"]


def image_layout(shape: tuple[int, ...]) -> Layout:
    """``"hwc"`` for ``(..., H, W, 3)``, ``"chw"`` for ``(..., 3, H, W)``.

    Raises:
        ValueError: neither (fewer than 3 axes, or no axis of 3 channels where one is expected).
    """
    if len(shape) >= 3 and shape[-1] == 3:
        return "hwc"
    if len(shape) >= 3 and shape[-3] == 3:
        return "chw"
    raise ValueError(f"images of shape {tuple(shape)}: expected RGB images (..., H, W, 3) or (..., 3, H, W)")


def to_embedder_input(images: np.ndarray, layout: Layout) -> np.ndarray | torch.Tensor:
    """A ``[B, ...]`` image batch in a form :class:`OutcomeEmbedder` accepts.

    Channels-last uint8 goes through as it is; channels-first (or float) images become a float ``[B, 3, H, W]``
    tensor in [0, 1].
    """
    if layout == "hwc" and images.dtype == np.uint8:
        return np.ascontiguousarray(images)
    x = torch.from_numpy(np.ascontiguousarray(images))
    if layout == "hwc":
        x = x.permute(0, 3, 1, 2)
    x = x.float()
    return x / 255.0 if images.dtype == np.uint8 else x


def embed_unit(embedder: OutcomeEmbedder, images: np.ndarray, layout: Layout, batch_size: int = 64) -> np.ndarray:
    """Unit-length outcome embeddings (zero vectors stay zero).

    Args:
        embedder: the outcome tower.
        images: ``[B, H, W, 3]`` or ``[B, 3, H, W]`` (see ``layout``).
        layout: the images' layout.
        batch_size: images per forward pass.

    Returns:
        float32 ``[B, D]``.
    """
    chunks = []
    with torch.no_grad():
        for start in range(0, len(images), batch_size):
            out = embedder.embed_outcome(to_embedder_input(images[start:start + batch_size], layout))
            chunks.append(out.detach().to("cpu", torch.float32).numpy())
    if not chunks:
        return np.zeros((0, 0), np.float32)
    z = np.concatenate(chunks).astype(np.float32, copy=False)
    norms = np.linalg.norm(z, axis=1, keepdims=True)
    return z / np.maximum(norms, 1e-8)


def similarity_reward(similarity: np.ndarray, threshold: float | None) -> np.ndarray:
    """The ES reward from cosine similarities: the similarity itself, or 1.0 where it reaches ``threshold``."""
    similarity = np.asarray(similarity, np.float32)
    if threshold is None:
        return similarity
    return (similarity >= threshold).astype(np.float32)


def check_threshold(threshold: float | None) -> float | None:
    """Validate a similarity threshold (None, or a finite number in [-1, 1]).

    Raises:
        ValueError: anything else.
    """
    if threshold is None:
        return None
    if isinstance(threshold, bool) or not isinstance(threshold, (int, float, np.floating)) \
            or not -1.0 <= float(threshold) <= 1.0:
        raise ValueError(f"threshold={threshold!r}: expected None (the raw cosine similarity is the reward) or a "
                         "number in [-1, 1] (reward 1 where the similarity reaches it, else 0)")
    return float(threshold)


def image_digest(image: np.ndarray) -> bytes:
    """A 128-bit content key of one array (its shape and dtype included)."""
    h = hashlib.blake2b(digest_size=16)
    h.update(f"{image.dtype.str}{image.shape}".encode())
    h.update(np.ascontiguousarray(image).data)
    return h.digest()


class CacheInfo(NamedTuple):
    """Counters of an :class:`EmbeddingCache` (as ``functools.lru_cache`` reports them)."""

    hits: int
    misses: int
    size: int
    max_size: int


class EmbeddingCache:
    """A bounded least-recently-used map from image content to its unit embedding.

    Args:
        max_size: entries kept; the least recently used goes first.
    """

    def __init__(self, max_size: int = 1024) -> None:
        if isinstance(max_size, bool) or not isinstance(max_size, (int, np.integer)) or max_size < 1:
            raise ValueError(f"cache_size={max_size!r}: expected an integer >= 1")
        self.max_size = int(max_size)
        self._entries: OrderedDict[bytes, np.ndarray] = OrderedDict()
        self._hits = 0
        self._misses = 0

    def get_many(self, images: np.ndarray, compute: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
        """Embeddings of ``images`` (``[B, ...]``), calling ``compute`` once on the distinct images not cached.

        Args:
            images: the batch.
            compute: maps a ``[M, ...]`` image batch to ``[M, D]`` embeddings.

        Returns:
            ``[B, D]``.
        """
        keys = [image_digest(image) for image in images]
        missing: dict[bytes, int] = {}
        for i, key in enumerate(keys):
            if key in self._entries:
                self._hits += 1
                self._entries.move_to_end(key)
            elif key in missing:
                self._hits += 1  # a repeat within the batch is computed once
            else:
                self._misses += 1
                missing[key] = i
        fresh: dict[bytes, np.ndarray] = {}
        if missing:
            rows = compute(images[list(missing.values())])
            fresh = dict(zip(missing, rows, strict=True))
        out = [fresh[key] if key in fresh else self._entries[key] for key in keys]
        for key, row in fresh.items():
            self._entries[key] = row
            if len(self._entries) > self.max_size:
                self._entries.popitem(last=False)
        return np.stack(out) if out else np.zeros((0, 0), np.float32)

    def info(self) -> CacheInfo:
        """Hits, misses and size so far."""
        return CacheInfo(self._hits, self._misses, len(self._entries), self.max_size)

    def clear(self) -> None:
        """Forget every entry (after the embedding model changed) and reset the counters."""
        self._entries.clear()
        self._hits = self._misses = 0


def check_outcome_size(model: OutcomeEmbedder, shape: tuple[int, ...], layout: Layout) -> None:
    """Refuse a model that records the outcome size it was trained on (``model.config.outcome_size``, as a
    ``Grasp2Vec`` does) when the env's goal images (``shape``, in ``layout``) are of another size, as
    ``g2v-eval-embedding`` refuses such data: the towers are fully convolutional, so it would run, and score
    real-looking but meaningless rewards.
    """
    size = getattr(getattr(model, "config", None), "outcome_size", None)
    h, w = shape[-3:-1] if layout == "hwc" else shape[-2:]
    if isinstance(size, int) and (h, w) != (size, size):
        raise ValueError(f"model was trained on {size} px outcomes; the env's goal images are {h} x {w} px: make the "
                         f"env with outcome_size={size}, or use a model trained on {h} px outcomes")


__all__ = ["CacheInfo", "EmbeddingCache", "check_outcome_size", "embed_unit", "image_digest", "image_layout",
           "similarity_reward", "to_embedder_input"]
