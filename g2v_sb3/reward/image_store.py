"""A deduplicated, reference-counted array store: each distinct image is held once, however many transitions use
it.

SB3's ``DictReplayBuffer`` copies every key of every observation twice per transition (``observations`` and
``next_observations``); a goal-conditioned grasping episode repeats the same goal image at every step, shows the
same empty-gripper image until its grasp, and hands each step's scene on as the next step's observation.
:class:`ImageStore` keeps one copy per distinct content (found by a 128-bit hash, confirmed byte for byte) and
frees it when the last transition that refers to it is overwritten.
"""

from __future__ import annotations

import sys

import numpy as np

from g2v_sb3.reward.similarity import image_digest


class ImageStore:
    """Distinct arrays of one shape and dtype, addressed by slot index.

    The storage grows by a quarter (at least 16 slots) when full, so at most a fifth of it stands empty, and
    reuses the slots of released items; it never shrinks.

    Args:
        shape: the shape of one item, e.g. ``(64, 64, 3)``.
        dtype: its dtype.
        initial_capacity: slots allocated up front.

    Example:
        >>> store = ImageStore((2, 2, 3), np.uint8)
        >>> a, b = np.zeros((2, 2, 3), np.uint8), np.ones((2, 2, 3), np.uint8)
        >>> store.add(np.stack([a, b, a])).tolist(), len(store)
        ([0, 1, 0], 2)
        >>> store.release(np.array([1])).tolist(), len(store)
        ([1], 1)
    """

    def __init__(self, shape: tuple[int, ...], dtype: np.dtype | type, initial_capacity: int = 16) -> None:
        if initial_capacity < 1:
            raise ValueError(f"initial_capacity={initial_capacity!r}: expected an integer >= 1")
        self.shape = tuple(int(s) for s in shape)
        self.dtype = np.dtype(dtype)
        self.data = np.zeros((initial_capacity, *self.shape), self.dtype)
        self.refcount = np.zeros(initial_capacity, np.int64)
        self._digest: list[bytes | None] = [None] * initial_capacity
        self._index: dict[bytes, int] = {}
        self._free = list(range(initial_capacity - 1, -1, -1))  # a stack of free slots, the lowest on top

    @property
    def capacity(self) -> int:
        """Slots allocated."""
        return len(self.refcount)

    def __len__(self) -> int:
        """Distinct items held."""
        return self.capacity - len(self._free)

    def add(self, items: np.ndarray) -> np.ndarray:
        """Take one reference to each item, storing the ones not held yet.

        Args:
            items: ``[n, *shape]``.

        Returns:
            int64 ``[n]`` slots (equal items share one).

        Raises:
            ValueError: items of another shape.
        """
        items = np.asarray(items)
        if items.shape[1:] != self.shape:
            raise ValueError(f"items of shape {items.shape[1:]}: this store holds {self.shape}")
        slots = np.empty(len(items), np.int64)
        for i, item in enumerate(items):
            key = image_digest(item)
            slot = self._index.get(key, -1)
            if slot < 0 or not np.array_equal(self.data[slot], item):
                slot = self._new_slot(item, key if slot < 0 else None)  # None: a hash collision, kept apart
            self.refcount[slot] += 1
            slots[i] = slot
        return slots

    def release(self, slots: np.ndarray) -> np.ndarray:
        """Drop one reference per entry of ``slots`` (repeats drop several).

        Returns:
            The slots freed (no reference left), in the order they were freed.

        Raises:
            ValueError: a slot that holds no reference.
        """
        freed = []
        for slot in np.asarray(slots, np.int64).reshape(-1):
            if self.refcount[slot] <= 0:
                raise ValueError(f"slot {slot}: released more often than it was added")
            self.refcount[slot] -= 1
            if self.refcount[slot] == 0:
                key = self._digest[slot]
                if key is not None and self._index.get(key) == slot:
                    del self._index[key]
                self._digest[slot] = None
                self._free.append(int(slot))
                freed.append(int(slot))
        return np.array(freed, np.int64)

    def __getitem__(self, slots: np.ndarray) -> np.ndarray:
        """The items at ``slots`` (a copy, of shape ``[*slots.shape, *shape]``)."""
        return self.data[slots]

    def nbytes(self) -> int:
        """Bytes held: the allocated items, their counters and the content index (an estimate for the dict)."""
        index = sys.getsizeof(self._index) + len(self._index) * (sys.getsizeof(b"0" * 16) + 8)
        return int(self.data.nbytes + self.refcount.nbytes + 8 * len(self._digest) + 8 * len(self._free) + index)

    def _new_slot(self, item: np.ndarray, key: bytes | None) -> int:
        if not self._free:
            self._grow()
        slot = self._free.pop()
        self.data[slot] = item
        self._digest[slot] = key
        if key is not None:
            self._index[key] = slot
        return slot

    def _grow(self) -> None:
        old = self.capacity
        extra = max(16, old // 4)  # a smaller factor than doubling: less memory standing empty, a few more copies
        self.data = np.concatenate([self.data, np.zeros((extra, *self.shape), self.dtype)])
        self.refcount = np.concatenate([self.refcount, np.zeros(extra, np.int64)])
        self._digest.extend([None] * extra)
        self._free.extend(range(old + extra - 1, old - 1, -1))


__all__ = ["ImageStore"]
