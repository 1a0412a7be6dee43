"""Which objects an image shows: the identities of the goal and outcome images the envs have made.

``compute_reward(achieved_goal, desired_goal, info)`` must score the pair it is handed. Relabeling (SB3's stock
``HerReplayBuffer`` included) passes a step's stored ``info`` with a *different* desired goal, so the episode's
own goal id in ``info`` says nothing about that goal. The env made every goal and outcome image it shows, so it
records what each one shows, keyed by the image's content, and looks both images of a pair up.

One registry serves every env of a process (:data:`IMAGE_IDENTITIES`): SB3 asks the *first* env of a VecEnv to
score every env's transitions, so an env must know the images its siblings made. Object ids are unique across
splits and object sets, so envs of different configurations share it safely. Envs in other processes
(``SubprocVecEnv`` workers) are not seen; their images fall back to the image comparison of
:meth:`g2v_envs.instance_env.KukaInstanceGraspEnv.compute_reward`.

Example:
    >>> import numpy as np
    >>> registry = ImageIdentities(capacity=2)
    >>> a, b = np.zeros((8, 8, 3), np.uint8), np.ones((8, 8, 3), np.uint8)
    >>> registry.register(a, [4, 9])
    >>> registry.lookup(a), registry.lookup(b)
    ((4, 9), None)
    >>> registry.lookup(np.moveaxis(a, -1, 0))  # channel-first, as SB3's VecTransposeImage stores images
    (4, 9)
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from collections.abc import Iterable

import numpy as np

#: Images the shared registry remembers (about 400 bytes each, both layouts' digests; the least recently used are
#: forgotten first). Two per pose-control episode (its goal and its outcome): enough for a replay buffer of 125,000
#: episodes. Set ``IMAGE_IDENTITIES.capacity`` for more.
DEFAULT_CAPACITY = 250_000


def _digest(layout: bytes, image: np.ndarray) -> bytes:
    h = hashlib.sha1(layout, usedforsecurity=False)  # not for security: a content key, collisions need intent
    h.update(np.asarray(image.shape, np.int64).tobytes())
    h.update(np.ascontiguousarray(image).data)
    return h.digest()


def _key(image: np.ndarray) -> bytes | None:
    """A digest of an ``(H, W, 3)`` or ``(3, H, W)`` uint8-valued image as it is laid out, or None for anything
    else (hashing the layout given, not a transposed copy, keeps a lookup at a few microseconds).
    """
    if image.ndim != 3 or 3 not in (image.shape[-1], image.shape[0]):
        return None
    if image.dtype != np.uint8:
        # SB3 hands back float copies of uint8 observations; anything not integral in [0, 255] was never ours.
        as_uint8 = image.astype(np.uint8)
        if not np.array_equal(as_uint8, image):
            return None
        image = as_uint8
    return _digest(b"hwc" if image.shape[-1] == 3 else b"chw", image)


class ImageIdentities:
    """A bounded map from image content to the object ids the image shows (least recently used forgotten first).

    Args:
        capacity: images remembered.
    """

    def __init__(self, capacity: int = DEFAULT_CAPACITY) -> None:
        if isinstance(capacity, bool) or not isinstance(capacity, int) or capacity < 1:
            raise ValueError(f"capacity={capacity!r}: expected an integer >= 1")
        self.capacity = capacity
        self._ids: OrderedDict[bytes, tuple[int, ...]] = OrderedDict()

    def __len__(self) -> int:
        """Images remembered."""
        return len(self._ids) // 2

    def register(self, image: np.ndarray, object_ids: Iterable[int]) -> None:
        """Record that the ``(H, W, 3)`` uint8 ``image`` shows ``object_ids`` (empty: no object, as the empty
        gripper); it is found in either layout.

        An image registered again keeps the ids it was first registered with (an image shows what it shows).
        """
        image = np.asarray(image)
        if image.ndim != 3 or image.shape[-1] != 3 or image.dtype != np.uint8:
            raise ValueError(f"an image of shape {image.shape} and dtype {image.dtype}: expected (H, W, 3) uint8")
        keys = (_digest(b"hwc", image), _digest(b"chw", np.moveaxis(image, -1, 0)))
        ids = tuple(sorted({int(o) for o in object_ids if int(o) >= 0}))
        for key in keys:
            if key in self._ids:
                self._ids.move_to_end(key)
            else:
                self._ids[key] = ids
        while len(self._ids) > 2 * self.capacity:
            self._ids.popitem(last=False)

    def lookup(self, image: np.ndarray) -> tuple[int, ...] | None:
        """The ids ``image`` was registered with, or None for an image never registered (or forgotten)."""
        key = _key(np.asarray(image))
        if key is None:
            return None
        ids = self._ids.get(key)
        if ids is not None:
            self._ids.move_to_end(key)
        return ids

    def clear(self) -> None:
        """Forget every image."""
        self._ids.clear()


#: The registry every env of this process records its goal and outcome images in.
IMAGE_IDENTITIES = ImageIdentities()

__all__ = ["DEFAULT_CAPACITY", "IMAGE_IDENTITIES", "ImageIdentities"]
