"""A frozen encoder that remembers what it computed: each distinct image goes through a tower once.

A learner that reads a frozen grasp2vec model (``QTOptPolicy(scene_encoder=..., embedder=...)``, the SB3 door of
Table 2's row 8) runs its towers on every replay batch, though a replay buffer holds a few thousand distinct scenes
and goal images, each drawn hundreds of times. :class:`CachedEncoder` wraps the model and keeps every output by
the image it came from (a BLAKE2 digest of its bytes), so only images it has not seen run through a tower. The
model is frozen, so an output is a function of the image alone: a hit is what the tower would give, up to the
last bits of float rounding between batch sizes.

Example:
    >>> from g2v_sb3 import Grasp2Vec
    >>> cached = CachedEncoder(Grasp2Vec.pretrained())  # doctest: +SKIP
    >>> policy_kwargs = {"embedder": cached, "scene_encoder": cached}  # doctest: +SKIP
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from typing import Any

import numpy as np
import torch
from torch import nn

#: The towers a :class:`CachedEncoder` serves, by method name.
CACHED_METHODS = ("scene_spatial", "embed_outcome", "embed_scene")


class CachedEncoder(nn.Module):
    """A frozen model's ``scene_spatial``, ``embed_outcome`` and ``embed_scene`` with a per-image memory.

    Args:
        model: the frozen model (e.g. :class:`~g2v_sb3.representation.embedding.Grasp2Vec`), put in eval mode and
            frozen here; it stays the module's only parameters.
        max_items: outputs kept per method; the least recently used go first beyond it (``None``: no bound; a
            64 px grasp2vec scene map is 128 x 16 x 16 floats, 128 KiB in float32).
        dtype: the dtype outputs are kept in (float16 halves the memory and rounds them; a hit is cast back to the
            tower's dtype).

    Raises:
        ValueError: a model with none of the methods, or a bad ``max_items``.
    """

    def __init__(self, model: nn.Module, max_items: int | None = 100_000, dtype: torch.dtype = torch.float32) -> None:
        super().__init__()
        if not isinstance(model, nn.Module) or not any(callable(getattr(model, m, None)) for m in CACHED_METHODS):
            raise ValueError(f"model={type(model).__name__}: expected an nn.Module with one of {CACHED_METHODS}")
        if max_items is not None and (isinstance(max_items, bool) or not isinstance(max_items, int) or max_items < 1):
            raise ValueError(f"max_items={max_items!r}: expected an integer >= 1 or None")
        self.model = model.eval()
        self.model.requires_grad_(False)
        self.max_items, self.dtype = max_items, dtype
        self._memory: dict[str, OrderedDict[bytes, torch.Tensor]] = {m: OrderedDict() for m in CACHED_METHODS}
        self._out_dtype: dict[str, torch.dtype] = {}
        #: Images served from memory and computed, per method.
        self.hits: dict[str, int] = dict.fromkeys(CACHED_METHODS, 0)
        self.misses: dict[str, int] = dict.fromkeys(CACHED_METHODS, 0)
        self.eval()

    def __getattr__(self, name: str) -> Any:
        # the wrapped model's attributes (its config, image size, ...) read through; nn.Module's own lookup first
        try:
            return super().__getattr__(name)
        except AttributeError:
            return getattr(super().__getattr__("model"), name)

    def __getstate__(self) -> dict[str, Any]:
        # a pickled policy (SB3's model.save) carries the model, not the memory
        state = self.__dict__.copy()
        state["_memory"] = {m: OrderedDict() for m in CACHED_METHODS}
        return state

    def clear(self) -> None:
        """Forget every kept output (call it after the wrapped model's weights changed)."""
        for memory in self._memory.values():
            memory.clear()

    def __len__(self) -> int:
        return sum(len(m) for m in self._memory.values())

    @staticmethod
    def _keys(images: Any) -> list[bytes]:
        array = images.detach().cpu().contiguous().numpy() if isinstance(images, torch.Tensor) else np.asarray(images)
        array = np.ascontiguousarray(array)
        head = f"{array.dtype.str}{array.shape[1:]}".encode()
        return [hashlib.blake2b(row.tobytes(), digest_size=16, person=b"g2v-cache").digest() + head
                for row in array.reshape(array.shape[0], -1)]

    @torch.no_grad()
    def _cached(self, method: str, images: Any) -> torch.Tensor:
        tower = getattr(self.model, method, None)
        if not callable(tower):
            raise AttributeError(f"{type(self.model).__name__} has no {method}")
        if len(images) == 0:
            return tower(images)
        memory = self._memory[method]
        keys = self._keys(images)
        first: dict[bytes, int] = {}
        for i, k in enumerate(keys):
            if k not in memory and k not in first:
                first[k] = i
        missing = list(first.values())
        self.hits[method] += len(keys) - len(missing)
        self.misses[method] += len(missing)
        if missing:
            index = torch.as_tensor(missing) if isinstance(images, torch.Tensor) else np.asarray(missing)
            computed = tower(images[index])
            self._out_dtype[method] = computed.dtype
            for i, value in zip(missing, computed, strict=True):
                memory[keys[i]] = value.detach().to(self.dtype).clone()
        rows = []
        for k in keys:
            value = memory[k]
            memory.move_to_end(k)
            rows.append(value)
        if self.max_items is not None:
            while len(memory) > self.max_items:
                memory.popitem(last=False)
        return torch.stack(rows).to(self._out_dtype.get(method, torch.float32))

    def scene_spatial(self, images: Any) -> torch.Tensor:
        """The wrapped model's ``scene_spatial``, each distinct image computed once."""
        return self._cached("scene_spatial", images)

    def embed_outcome(self, images: Any) -> torch.Tensor:
        """The wrapped model's ``embed_outcome``, each distinct image computed once."""
        return self._cached("embed_outcome", images)

    def embed_scene(self, images: Any) -> torch.Tensor:
        """The wrapped model's ``embed_scene``, each distinct image computed once."""
        return self._cached("embed_scene", images)

    def forward(self, images: Any) -> torch.Tensor:
        """``embed_outcome`` (the module called as a function)."""
        return self.embed_outcome(images)


__all__ = ["CACHED_METHODS", "CachedEncoder"]
