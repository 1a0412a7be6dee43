"""Grasp triplets in memory for training and evaluation, held-out splits by bin, and the authors' augmentations.

A collection of 64 px triplets is ~45 KB a grasp with its mask, so the paper's 15k grasps fit in memory (~0.7 GB)
and training reads no file after the first pass.

Example:
    >>> import torch
    >>> g = torch.Generator().manual_seed(0)
    >>> pre = torch.zeros(4, 3, 64, 64)
    >>> a, b, c = augment_triplets(pre, pre, pre, g)
    >>> a.shape, c.shape
    (torch.Size([4, 3, 64, 64]), torch.Size([4, 3, 64, 64]))
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch
import torch.nn.functional as F

from g2v_envs.data import TripletDataset
from g2v_sb3.checks import check_positive_int

#: Pixels by which the random crop may shift an image each way (the authors' crops moved 40 and 168 of 512 x 640
#: pixels; 4 of 64 is a similar fraction of the tray's extent).
SHIFT = 4


class NoTripletsError(ValueError):
    """Collection folders that hold no triplet (of the split asked for): a :class:`ValueError` apart from a
    :class:`~g2v_envs.shards.ShardError` (a broken shard), so that a caller that skips an empty split never hides a
    corrupt one.
    """


class Triplets(NamedTuple):
    """Grasp triplets as arrays (images uint8 HWC; the rest for evaluation only)."""

    pregrasp: np.ndarray  # [N, H, W, 3]
    postgrasp: np.ndarray  # [N, H, W, 3]
    outcome: np.ndarray  # [N, h, w, 3]
    mask: np.ndarray  # [N, H, W] int16 object id per pixel of the pre-grasp scene, -1 elsewhere
    object_id: np.ndarray  # [N] the grasped object (-1 unknown)
    bin_key: np.ndarray  # [N] str "seed/worker/split/episode": the bin, named as its collection's seed contract does
    held: np.ndarray  # [N, K] every object that rose with the gripper (object_id first), padded with -1

    @property
    def source(self) -> np.ndarray:
        """``[N]`` str "seed/worker/split": the collector worker (shard) each triplet comes from."""
        return np.array([k.rsplit("/", 1)[0] for k in self.bin_key])

    def __len__(self) -> int:
        return int(self.object_id.shape[0])

    def take(self, idx: np.ndarray) -> Triplets:
        """The triplets at ``idx``."""
        return Triplets(*(a[idx] for a in self))


def load_triplets(folders: str | Path | Iterable[str | Path], split: str | None = None,
                  max_triplets: int | None = None) -> Triplets:
    """Read a collection (one or more ``g2v-collect --out`` folders) into memory.

    Args:
        folders: collection folders.
        split: keep only one object split (``"train"`` or ``"test"``).
        max_triplets: read at most this many (the first in dataset order).

    Raises:
        ValueError: ``max_triplets`` is not an integer >= 1.
        FileNotFoundError: a folder has no shards.
        NoTripletsError: the folders hold no triplet (of that split).
        ShardError: a shard cannot be opened or read (a :class:`~g2v_envs.shard_checks.ShardCorruptError` names
            the shard, dataset and index of a record that fails its checksum).
    """
    if max_triplets is not None:
        check_positive_int("max_triplets", max_triplets)
    with TripletDataset(folders, split=split) as data:
        n = len(data) if max_triplets is None else min(len(data), max_triplets)
        if n == 0:
            raise NoTripletsError(f"{folders}: no triplets{'' if split is None else f' of split {split!r}'} "
                             "(a collection with no successful grasp?)")
        sources = [shard_source(info.config) for info in data.shards]
        source = np.array(sources)[data.shard[:n]] if n else np.zeros(0, str)
        parts = [data.batch(np.arange(s, min(s + 512, n))) for s in range(0, n, 512)]
    batch = {name: np.concatenate([getattr(p, name) for p in parts]) for name in
             ("pregrasp", "postgrasp", "outcome", "mask", "object_id", "episode", "held_objects")}
    return Triplets(batch["pregrasp"], batch["postgrasp"], batch["outcome"], batch["mask"],
                    batch["object_id"].astype(np.int64),
                    np.char.add(np.char.add(source.astype(str), "/"), batch["episode"].astype(str)),
                    batch["held_objects"].astype(np.int64))


def shard_source(config: dict[str, object]) -> str:
    """"seed/worker/split" of a shard's collection configuration."""
    return f"{config['seed']}/{config['worker']}/{config['object_split']}"


def split_by_bin(triplets: Triplets, fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Indices of a training part and a held-out part (``fraction`` of the bins, all grasps of a bin together, so
    that no held-out scene was seen in training).

    Raises:
        ValueError: ``fraction`` outside [0, 1).
    """
    if not 0.0 <= fraction < 1.0:
        raise ValueError(f"fraction={fraction}: expected 0 <= fraction < 1")
    bins = np.unique(triplets.bin_key)
    rng = np.random.default_rng(seed)
    n_held = int(round(fraction * bins.size))
    if fraction > 0 and n_held == 0 and bins.size > 1:
        n_held = 1
    held = rng.choice(bins, size=n_held, replace=False) if n_held else bins[:0]
    is_held = np.isin(triplets.bin_key, held)
    return np.flatnonzero(~is_held), np.flatnonzero(is_held)


def _shift(x: torch.Tensor, dy: torch.Tensor, dx: torch.Tensor) -> torch.Tensor:
    """Each image moved by (dy, dx) pixels, the border replicated: a random crop of an edge-padded image."""
    b, _, h, w = x.shape
    padded = F.pad(x, (SHIFT, SHIFT, SHIFT, SHIFT), mode="replicate")
    rows = (torch.arange(h)[None, :] + SHIFT + dy[:, None]).clamp(0, h + 2 * SHIFT - 1)  # [B, H]
    cols = (torch.arange(w)[None, :] + SHIFT + dx[:, None]).clamp(0, w + 2 * SHIFT - 1)  # [B, W]
    idx = torch.arange(b)[:, None, None]
    out = padded.permute(0, 2, 3, 1)[idx, rows[:, :, None], cols[:, None, :]]  # [B, H, W, C]
    return out.permute(0, 3, 1, 2)


def _draw_flips(n: int, g: torch.Generator) -> torch.Tensor:
    return torch.rand(2, n, generator=g) < 0.5  # [left-right, up-down] per image


def _flip(x: torch.Tensor, flips: torch.Tensor) -> torch.Tensor:
    """Left-right (``flips[0]``) and up-down (``flips[1]``) flips per image."""
    x = torch.where(flips[0][:, None, None, None], x.flip(3), x)
    return torch.where(flips[1][:, None, None, None], x.flip(2), x)


def augment_triplets(pre: torch.Tensor, post: torch.Tensor, outcome: torch.Tensor, g: torch.Generator,
                     flip_scenes_together: bool = True) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The authors' training augmentation: a random crop shared by pre and post and another for the outcome, then
    random flips (left-right, up-down).

    The authors drew the flips for every image separately, pre and post included. Here pre and post share their
    flips by default: the towers' features are not flip-invariant, so separately flipped scenes leave a difference
    of background features in ``phi_s(pre) - phi_s(post)``, and at 64 px, where an object covers ~1 % of the scene,
    that difference is larger than the object's own. ``flip_scenes_together=False`` is the authors' scheme.

    Args:
        pre: ``[B, 3, H, W]`` float pre-grasp scenes.
        post: ``[B, 3, H, W]`` post-grasp scenes.
        outcome: ``[B, 3, h, w]`` outcome images.
        g: the generator every draw comes from.
        flip_scenes_together: one flip draw for a grasp's pre and post scenes.
    """
    b = pre.shape[0]
    d = torch.randint(-SHIFT, SHIFT + 1, (4, b), generator=g)
    pre, post = _shift(pre, d[0], d[1]), _shift(post, d[0], d[1])
    outcome = _shift(outcome, d[2], d[3])
    pre_flips = _draw_flips(b, g)
    post_flips = pre_flips if flip_scenes_together else _draw_flips(b, g)
    return _flip(pre, pre_flips), _flip(post, post_flips), _flip(outcome, _draw_flips(b, g))
