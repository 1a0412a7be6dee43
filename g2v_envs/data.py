"""The dataset of a collection: :class:`TripletDataset` presents every shard of one or more collection folders
as one dataset of grasp triplets. The shard format itself (and its writer) is :mod:`g2v_envs.shards`; its names
are re-exported here.

Example:
    >>> import tempfile, numpy as np
    >>> from pathlib import Path
    >>> from g2v_envs.data import TripletDataset
    >>> from g2v_envs.shards import ShardWriter, Triplet, TripletShapes, shard_path
    >>> folder = Path(tempfile.mkdtemp())
    >>> image = np.zeros((16, 16, 3), np.uint8)
    >>> for worker in range(2):
    ...     config = {"seed": 0, "worker": worker, "n_workers": 2, "object_split": "train"}
    ...     with ShardWriter.open(shard_path(folder, worker), config, TripletShapes(16, 16, 3)) as shard:
    ...         shard.append(Triplet(image, image, image, np.full((16, 16), -1, np.int16), 7 + worker, "train",
    ...                              0, 0, np.array([7, 8, -1])))
    >>> data = TripletDataset(folder)
    >>> len(data), data.object_id.tolist(), data[0].pregrasp.shape
    (2, [7, 8], (16, 16, 3))
    >>> data.close()
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

import numpy as np

# Re-exported: the format's names were defined here before g2v_envs.shards held them.
from g2v_envs.shards import (  # noqa: F401
    FORMAT,
    FORMAT_VERSION,
    REQUIRED_CONFIG,
    SHARD_GLOB,
    BinRecord,
    ShardError,
    ShardInfo,
    ShardReader,
    ShardWriter,
    Triplet,
    TripletBatch,
    TripletShapes,
    check_same_config,
    package_versions,
    pad_ids,
    read_shard_info,
    shard_path,
)

#: Most shard files a reader keeps open at once.
MAX_OPEN_FILES = 64


def _item(batch: TripletBatch, k: int) -> Triplet:
    return Triplet(batch.pregrasp[k], batch.postgrasp[k], batch.outcome[k], batch.mask[k], int(batch.object_id[k]),
                   str(batch.split[k]), int(batch.episode[k]), int(batch.grasp[k]), batch.bin_objects[k],
                   batch.held_objects[k])


@dataclass(frozen=True)
class DatasetStats:
    """Counts over a dataset's shards: triplets, grasp attempts, bins, and the grasp success rate."""

    n_triplets: int
    n_attempts: int
    n_bins: int
    success_rate: float


class TripletDataset:
    """All shards of one or more collection folders as one dataset, read lazily (only ids and splits are held in
    memory; images are read on access).

    Args:
        folders: a collection folder (``shard-*.h5`` files), or several.
        split: keep only triplets of this object split.
        object_ids: keep only triplets of these grasped objects.

    Raises:
        ShardError: a shard is unreadable or foreign, or the shards' image sizes differ (a subclass of
            :mod:`g2v_envs.shard_checks` names the cause: busy, read-only, corrupt); reads raise
            :class:`~g2v_envs.shard_checks.ShardCorruptError` naming the shard, dataset and index of a record that
            fails its checksum.
        FileNotFoundError: no shard in the folders.

    Example:
        ``data = TripletDataset("out/train"); batch = next(data.iter_chunks(64)); batch.pregrasp.shape``
        gives ``(64, H, W, 3)``.
    """

    def __init__(
        self, folders: str | Path | Iterable[str | Path], split: str | None = None,
        object_ids: Iterable[int] | None = None,
    ) -> None:
        roots = [Path(folders)] if isinstance(folders, (str, Path)) else [Path(p) for p in folders]
        paths = sorted(p for root in roots for p in root.glob(SHARD_GLOB))
        if not paths:
            raise FileNotFoundError(f"no {SHARD_GLOB} files in {[str(r) for r in roots]}: expected the --out "
                                    "folder of a g2v-collect run")
        self._shards = tuple(ShardReader(p) for p in paths)
        shapes = {s.shapes for s in self._shards}
        if len(shapes) > 1:
            raise ShardError(f"shards {[str(p) for p in paths]} hold images of different sizes {sorted(shapes)}: "
                             "expected one collection's shards")
        shard = np.concatenate([np.full(s.info.n_triplets, k, np.int64) for k, s in enumerate(self._shards)])
        row = np.concatenate([np.arange(s.info.n_triplets, dtype=np.int64) for s in self._shards])
        self._index = (shard, row)
        self._open: OrderedDict[int, None] = OrderedDict()  # shards with an open file, least recently used first
        if split is not None or object_ids is not None:
            self._index = self._select(split, object_ids)

    # ------------------------------------------------------------------------------------------------------
    def _column(self, name: str) -> np.ndarray:
        shard, row = self._index
        if not len(self._shards):
            return np.zeros(0)
        parts = [getattr(s, name) for s in self._shards]
        flat = np.concatenate(parts)
        offsets = np.cumsum([0] + [len(p) for p in parts[:-1]])
        return flat[offsets[shard] + row]

    def _select(self, split: str | None, object_ids: Iterable[int] | None) -> tuple[np.ndarray, np.ndarray]:
        keep = np.ones(len(self), dtype=bool)
        if split is not None:
            if split not in ("train", "test"):
                raise ValueError(f"split={split!r}: expected 'train' or 'test'")
            keep &= self._column("split") == split
        if object_ids is not None:
            keep &= np.isin(self._column("object_id"), np.fromiter(object_ids, dtype=np.int64))
        return self._index[0][keep], self._index[1][keep]

    def filter(self, split: str | None = None, object_ids: Iterable[int] | None = None) -> TripletDataset:
        """A view of the triplets of one split and/or of some grasped objects (shares the open files)."""
        view = object.__new__(TripletDataset)
        view._shards = self._shards
        view._index = self._index
        view._open = self._open
        view._index = view._select(split, object_ids)
        return view

    @property
    def object_id(self) -> np.ndarray:
        """``[len]`` int64 grasped object id of every triplet (for evaluation only)."""
        return self._column("object_id")

    @property
    def shard(self) -> np.ndarray:
        """``[len]`` int64 index (into :attr:`shards`) of the shard that holds each triplet: with ``episode`` it
        names the triplet's bin.
        """
        return self._index[0].copy()

    @property
    def split(self) -> np.ndarray:
        """``[len]`` str object split of every triplet."""
        return self._column("split")

    @property
    def shards(self) -> tuple[ShardInfo, ...]:
        """The attributes of every shard, in file-name order."""
        return tuple(s.info for s in self._shards)

    def stats(self) -> DatasetStats:
        """Triplets, attempts and bins over all shards (not only this view), from the shards' bin records."""
        records = [r for s in self._shards for r in s.bins()]
        n_triplets = sum(s.info.n_triplets for s in self._shards)
        n_attempts = sum(r.n_attempts for r in records)
        return DatasetStats(n_triplets, n_attempts, len(records), n_triplets / n_attempts if n_attempts else 0.0)

    def __len__(self) -> int:
        return int(self._index[0].size)

    def __getitem__(self, i: int) -> Triplet:
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)):
            raise TypeError(f"index {i!r}: expected an integer (use batch() for several triplets)")
        n = len(self)
        if not -n <= i < n:
            raise IndexError(f"index {i}: the dataset has {n} triplets")
        i = int(i) % n
        shard, row = int(self._index[0][i]), int(self._index[1][i])
        d = self._read(shard, np.array([row]))
        return _item(TripletBatch(**d), 0)

    def __iter__(self) -> Iterator[Triplet]:
        for batch in self.iter_chunks():
            for k in range(batch.object_id.size):
                yield _item(batch, k)

    def batch(self, indices: Sequence[int] | np.ndarray) -> TripletBatch:
        """The triplets at ``indices`` (in that order), stacked."""
        idx = np.asarray(indices, dtype=np.int64).reshape(-1)
        n = len(self)
        if idx.size and (idx.min() < -n or idx.max() >= n):
            raise IndexError(f"indices out of range for a dataset of {n} triplets")
        idx = idx % n if n else idx
        shard, row = self._index[0][idx], self._index[1][idx]
        parts: dict[str, list[np.ndarray]] = {name: [] for name in TripletBatch._fields}
        order = []
        for k in np.unique(shard):
            positions = np.flatnonzero(shard == k)
            rows, inverse = np.unique(row[positions], return_inverse=True)
            d = self._read(int(k), rows)
            for name in parts:
                parts[name].append(d[name][inverse])
            order.append(positions)
        if not order:
            return self._empty_batch()
        back = np.argsort(np.concatenate(order), kind="stable")
        return TripletBatch(**{name: np.concatenate(v)[back] for name, v in parts.items()})

    def _empty_batch(self) -> TripletBatch:
        (scene, outcome, objects) = self._shards[0].shapes
        return TripletBatch(
            np.zeros((0, *scene), np.uint8), np.zeros((0, *scene), np.uint8), np.zeros((0, *outcome), np.uint8),
            np.zeros((0, *scene[:2]), np.int16), np.zeros(0, np.int64), np.zeros(0, str), np.zeros(0, np.int64),
            np.zeros(0, np.int64), np.zeros((0, *objects), np.int64), np.zeros((0, *objects), np.int64),
        )

    def _read(self, shard: int, rows: np.ndarray) -> dict[str, np.ndarray]:
        self._open[shard] = None
        self._open.move_to_end(shard)
        while len(self._open) > MAX_OPEN_FILES:
            self._shards[self._open.popitem(last=False)[0]].close()
        return self._shards[shard].read(rows)

    def iter_chunks(self, chunk_size: int = 256) -> Iterator[TripletBatch]:
        """Consecutive batches of at most ``chunk_size`` triplets, in dataset order (one chunk in memory)."""
        if chunk_size < 1:
            raise ValueError(f"chunk_size={chunk_size}: expected >= 1")
        for start in range(0, len(self), chunk_size):
            yield self.batch(np.arange(start, min(start + chunk_size, len(self))))

    def close(self) -> None:
        """Close every shard file (they reopen on the next access)."""
        for s in self._shards:
            s.close()
        self._open.clear()

    def __enter__(self) -> TripletDataset:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"TripletDataset({len(self)} triplets in {len(self._shards)} shards)"
