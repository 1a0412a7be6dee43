"""What instance grasping accepts as a goal: images of the size its grasp2vec model reads, vectors of its
embedding's width, nothing that is not finite. Each check raises ``ValueError`` naming the shape, width or value
it got and the one expected (a NaN goal vector would otherwise aim at pixel (0, 0), and a 32 px goal image would
give real-looking grasps where the model reads 64 px).

Example:
    >>> import numpy as np
    >>> check_goal_vectors(np.ones(128), 128).shape
    (1, 128)
    >>> check_goal_vectors(np.full(128, np.nan), 128)
    Traceback (most recent call last):
    ...
    ValueError: goal vector of width 128 holds nan: expected finite numbers
    >>> check_goal_images(np.zeros((32, 32, 3), np.uint8), 64)
    Traceback (most recent call last):
    ...
    ValueError: goal image of shape (32, 32, 3): expected (64, 64, 3) or (K, 64, 64, 3), the model's outcome size
"""

from __future__ import annotations

from typing import Any

import numpy as np


def check_goal_images(images: Any, size: int, what: str = "goal image") -> np.ndarray:
    """``images`` as a ``[K, size, size, 3]`` array, if they are one ``(size, size, 3)`` image or a batch of them,
    with finite values.

    Raises:
        ValueError: another shape or size, or a value that is not finite.
    """
    a = np.asarray(images)
    batch = a[None] if a.ndim == 3 else a
    if batch.ndim != 4 or batch.shape[1:] != (size, size, 3) or batch.shape[0] < 1:
        raise ValueError(f"{what} of shape {a.shape}: expected ({size}, {size}, 3) or (K, {size}, {size}, 3), the "
                         "model's outcome size")
    if not np.issubdtype(batch.dtype, np.number) or np.issubdtype(batch.dtype, np.complexfloating):
        raise ValueError(f"{what} of dtype {batch.dtype}: expected uint8 images")
    if np.issubdtype(batch.dtype, np.floating) and not np.isfinite(batch).all():
        raise ValueError(f"{what} holds {batch[~np.isfinite(batch)].flat[0]}: expected finite pixel values")
    return batch


def check_goal_vectors(vectors: Any, width: int, what: str = "goal vector") -> np.ndarray:
    """``vectors`` as a float ``[B, width]`` array, if they are one ``(width,)`` vector or a batch, all finite and
    not all zero.

    Raises:
        ValueError: another width or shape, a value that is not finite, or a zero vector (it points nowhere).
    """
    try:
        a = np.asarray(vectors, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{what} {vectors!r}: expected numbers ({e})") from None
    batch = a[None] if a.ndim == 1 else a
    if batch.ndim != 2 or batch.shape[1] != width or batch.shape[0] < 1:
        raise ValueError(f"{what} of shape {a.shape}: expected width {width} (the grasp2vec embedding's): "
                         f"({width},) or (B, {width})")
    bad = ~np.isfinite(batch)
    if bad.any():
        raise ValueError(f"{what} of width {width} holds {batch[bad][0]}: expected finite numbers")
    if (np.abs(batch).sum(axis=1) == 0).any():
        raise ValueError(f"{what} of width {width} is all zeros: expected a direction (a unit embedding, or a mean "
                         "of several)")
    return batch


__all__ = ["check_goal_images", "check_goal_vectors"]
