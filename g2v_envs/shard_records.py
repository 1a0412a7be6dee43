"""The records of the triplet shard format (:mod:`g2v_envs.shards`): a triplet, a batch of them, a bin, a shard's
sizes and attributes, and the error a bad shard raises. :mod:`g2v_envs.shards` re-exports every name.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np


class ShardError(ValueError):
    """A shard that cannot be used: unreadable, foreign, of a newer format, or written with other arguments."""


class Triplet(NamedTuple):
    """One successful grasp.

    Attributes:
        pregrasp: ``(H, W, 3)`` uint8 arm-free scene before the grasp.
        postgrasp: ``(H, W, 3)`` uint8 arm-free scene after the grasped object left it.
        outcome: ``(Ho, Wo, 3)`` uint8 image of the gripper presenting what it holds.
        mask: ``(H, W)`` int16 object id per pixel of ``pregrasp`` (-1 elsewhere); for evaluation only.
        object_id: id of the grasped object (simulation truth, for evaluation), -1 if unknown.
        split: object split of the bin, ``"train"`` or ``"test"``.
        episode: index of the bin (of the worker that collected it).
        grasp: index of the grasp attempt in the bin.
        bin_objects: ``(n_objects,)`` int64 ids of the bin's objects at the grasp, padded with -1.
        held_objects: int64 ids of every object that rose with the gripper (``object_id`` first), padded with -1
            to ``(n_objects,)`` when read; None when writing means ``object_id`` alone.
    """

    pregrasp: np.ndarray
    postgrasp: np.ndarray
    outcome: np.ndarray
    mask: np.ndarray
    object_id: int
    split: str
    episode: int
    grasp: int
    bin_objects: np.ndarray
    held_objects: np.ndarray | None = None


class TripletBatch(NamedTuple):
    """Triplets stacked along a leading batch axis ``B`` (the fields of :class:`Triplet`, as arrays).

    Attributes:
        pregrasp: ``[B, H, W, 3]`` uint8.
        postgrasp: ``[B, H, W, 3]`` uint8.
        outcome: ``[B, Ho, Wo, 3]`` uint8.
        mask: ``[B, H, W]`` int16.
        object_id: ``[B]`` int64.
        split: ``[B]`` str.
        episode: ``[B]`` int64.
        grasp: ``[B]`` int64.
        bin_objects: ``[B, n_objects]`` int64.
        held_objects: ``[B, n_objects]`` int64, padded with -1.
    """

    pregrasp: np.ndarray
    postgrasp: np.ndarray
    outcome: np.ndarray
    mask: np.ndarray
    object_id: np.ndarray
    split: np.ndarray
    episode: np.ndarray
    grasp: np.ndarray
    bin_objects: np.ndarray
    held_objects: np.ndarray


class BinRecord(NamedTuple):
    """One bin of a shard: its index, how many grasps were tried and succeeded, whether it ran to its end."""

    episode: int
    n_attempts: int
    n_triplets: int
    is_complete: bool


@dataclass(frozen=True)
class TripletShapes:
    """Array sizes of a shard: scene image side, outcome image side (pixels) and objects per bin."""

    image_size: int
    outcome_size: int
    n_objects: int


@dataclass(frozen=True)
class ShardInfo:
    """What a shard's attributes say.

    Attributes:
        path: the file.
        config: the collection's configuration (decoded JSON).
        versions: package versions of the writer.
        n_triplets: committed triplets.
        format_version: layout version.
    """

    path: Path
    config: dict[str, Any]
    versions: dict[str, str]
    n_triplets: int
    format_version: int
