"""The HDF5 shard format of grasp triplets: one shard per collector worker, written by :class:`ShardWriter` and
read one shard at a time by :class:`ShardReader` (:class:`g2v_envs.data.TripletDataset` presents a folder of
shards as one dataset).

A shard (``shard-00003.h5``) holds, per successful grasp (a *triplet*), the arm-free scene before the grasp
(``pregrasp``), the scene after it (``postgrasp``), the image of the grasped object held up to the outcome camera
(``outcome``), all lossless uint8 and chunked one triplet per chunk; and for evaluation only: the grasped object's id
(``object_id``, -1 when the gripper held something the simulation could not name), its ``split``, the pre-grasp
segmentation ``mask`` (object id per pixel, -1 elsewhere), the bin's objects (``bin_objects``, padded with -1), every
object that rose with the gripper (``held_objects``, padded with -1: a grasp sometimes lifts two, and the outcome
image shows both; ``object_id`` is the first), the bin index (``episode``) and the grasp index in the bin
(``grasp``). Version-1 shards (written before ``held_objects`` existed) read as holding ``object_id`` alone. The
group ``bins`` records every bin that was finished or cut short: its index, grasp attempts, triplets and whether it
ran to its end. The attributes hold the format tag and version, the collection's configuration (JSON), seed, worker
index, number of workers, object split and the package versions.

Triplets are appended as grasps finish and the file is flushed after each, so killing a writer loses at most the
grasp in flight. The attribute ``n_triplets`` is the commit mark: rows past it (a write cut short) are dropped on
the next open.

Every dataset of a shard written since 2026-12-24 carries HDF5's fletcher32 checksum on each chunk; a reopen for
appending reads every committed record back first and refuses a corrupt shard, and a failed read anywhere names the
shard, the dataset and the index (:mod:`g2v_envs.shard_checks`, which also diagnoses a file that will not open).
The layout, and so ``format_version``, is unchanged: older shards read and resume as before, checked by zlib's
check of their compressed images and the consistency of their ids and bin records.

Example:
    >>> import tempfile, numpy as np
    >>> from pathlib import Path
    >>> from g2v_envs.shards import BinRecord, ShardReader, ShardWriter, Triplet, TripletShapes, shard_path
    >>> path = shard_path(Path(tempfile.mkdtemp()), 0)
    >>> config = {"seed": 0, "worker": 0, "n_workers": 1, "object_split": "train"}
    >>> image = np.zeros((16, 16, 3), np.uint8)
    >>> with ShardWriter.open(path, config, TripletShapes(16, 16, 3)) as shard:
    ...     shard.append(Triplet(image, image, image, np.full((16, 16), -1, np.int16), 7, "train", 0, 0,
    ...                          np.array([7, 8, -1])))
    ...     shard.append_bin(BinRecord(episode=0, n_attempts=2, n_triplets=1, is_complete=True))
    >>> reader = ShardReader(path)
    >>> path.name, reader.info.n_triplets, reader.bins()[0].n_attempts
    ('shard-00000.h5', 1, 2)
    >>> reader.read(np.array([0]))["held_objects"]
    array([[ 7, -1, -1]])
    >>> reader.close()
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from importlib import metadata
from pathlib import Path
from types import TracebackType
from typing import Any

import h5py
import numpy as np

from g2v_envs.shard_checks import ShardCorruptError, open_h5, read_rows, verify_records
from g2v_envs.shard_records import BinRecord, ShardError, ShardInfo, Triplet, TripletBatch, TripletShapes

__all__ = [
    "FORMAT", "FORMAT_VERSION", "REQUIRED_CONFIG", "SHARD_GLOB", "BinRecord", "ShardError", "ShardInfo", "ShardReader",
    "ShardWriter", "Triplet", "TripletBatch", "TripletShapes", "check_same_config", "package_versions", "pad_ids",
    "read_shard_info", "shard_path",
]

#: Value of the ``format`` attribute of every shard; a file without it is not ours.
FORMAT = "g2v-triplets"
#: Layout version; a reader refuses shards of a newer version. Version 2 added ``held_objects``.
FORMAT_VERSION = 2
#: The shard files of a collection folder (``shard-00000.h5``, one per worker: :func:`shard_path`).
SHARD_GLOB = "shard-*.h5"
#: Attributes every shard's configuration must name (they are also stored as attributes of their own).
REQUIRED_CONFIG = ("seed", "worker", "n_workers", "object_split")

_IMAGES = ("pregrasp", "postgrasp", "outcome")
_PER_TRIPLET_V1 = (*_IMAGES, "mask", "object_id", "split", "episode", "grasp", "bin_objects")
_PER_TRIPLET = (*_PER_TRIPLET_V1, "held_objects")
_BIN_FIELDS = ("episode", "n_attempts", "n_triplets", "is_complete")
_SPLIT_DTYPE = "S5"


def shard_path(folder: str | Path, worker: int) -> Path:
    """The shard of one worker in a collection folder."""
    if worker < 0:
        raise ValueError(f"worker={worker}: expected an index >= 0")
    return Path(folder) / f"shard-{worker:05d}.h5"


def package_versions() -> dict[str, str]:
    """Versions of the packages that shape the data (g2v_envs, gymnasium, pybullet, numpy, h5py)."""
    import g2v_envs

    versions = {"g2v_envs": g2v_envs.__version__, "numpy": np.__version__, "h5py": h5py.__version__}
    for name in ("gymnasium", "pybullet"):
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "unknown"
    return versions


def _open(path: Path, mode: str) -> h5py.File:
    return open_h5(path, mode)  # a failure diagnosed from what the file and folder are (g2v_envs.shard_checks)


def _per_triplet(version: int) -> tuple[str, ...]:
    """The per-triplet datasets of a shard of that layout version."""
    return _PER_TRIPLET_V1 if version < 2 else _PER_TRIPLET


def _read_info(f: h5py.File, path: Path) -> ShardInfo:
    fmt = f.attrs.get("format")
    if fmt != FORMAT:
        raise ShardError(f"{path}: not a g2v triplet shard (attribute 'format' is {fmt!r}, expected {FORMAT!r}); "
                         "keep only g2v-collect shards in a collection folder")
    version = int(f.attrs.get("format_version", -1))
    if version > FORMAT_VERSION:
        raise ShardError(f"{path}: shard format version {version} is newer than this reader's {FORMAT_VERSION}; "
                         "upgrade g2v_envs")
    per_triplet = _per_triplet(version)
    missing = [name for name in (*per_triplet, *(f"bins/{b}" for b in _BIN_FIELDS)) if name not in f]
    if missing:
        raise ShardError(f"{path}: damaged shard: datasets {missing} are missing")
    n = int(f.attrs.get("n_triplets", -1))
    short = [name for name in per_triplet if f[name].shape[0] < n]
    if n < 0 or short:
        raise ShardError(f"{path}: damaged shard: {n} triplets committed but datasets {short} are shorter")
    n_bins = int(f.attrs.get("n_bins", 0))
    short = [f"bins/{b}" for b in _BIN_FIELDS if f[f"bins/{b}"].shape[0] < n_bins]
    if n_bins < 0 or short:
        raise ShardError(f"{path}: damaged shard: {n_bins} bins committed but datasets {short} are shorter")
    try:
        config = json.loads(f.attrs["config"])
        versions = json.loads(f.attrs["versions"])
    except (KeyError, ValueError) as e:
        raise ShardError(f"{path}: damaged shard: unreadable 'config' or 'versions' attribute ({e})") from e
    return ShardInfo(path, config, versions, n, version)


# --------------------------------------------------------------------------------------------------------------
# writing


class ShardWriter:
    """Appends triplets and bin records to one shard; use :meth:`open`.

    Args:
        file: the open HDF5 file (mode ``"a"``), already checked.
        info: its attributes.
    """

    def __init__(self, file: h5py.File, info: ShardInfo) -> None:
        self._f = file
        self.info = info
        self.path = info.path
        self._n = info.n_triplets
        self._n_bins = int(file.attrs.get("n_bins", 0))
        self._truncate(self._n, self._n_bins)  # rows past the commit mark are a write cut short

    @classmethod
    def open(
        cls, path: str | Path, config: Mapping[str, Any], shapes: TripletShapes, compression: str | None = "gzip",
    ) -> ShardWriter:
        """Create a shard, or reopen one written with the same ``config`` to append to it, after reading back
        every record it holds (:func:`~g2v_envs.shard_checks.verify_records`: a corrupt shard is never extended).

        Args:
            path: the shard file.
            config: JSON-serialisable configuration of the collection; must name :data:`REQUIRED_CONFIG`. A shard
                that exists must have been written with an equal configuration.
            shapes: array sizes (must match an existing shard's).
            compression: lossless HDF5 filter of the image datasets (``"gzip"``, ``"lzf"`` or None).

        Raises:
            ShardError: the file is unreadable, foreign, or was written with another configuration; a
                :class:`~g2v_envs.shard_checks.ShardCorruptError` names the dataset and index of a corrupt record.
        """
        path = Path(path)
        missing = [k for k in REQUIRED_CONFIG if k not in config]
        if missing:
            raise ValueError(f"config {dict(config)}: expected the keys {list(REQUIRED_CONFIG)} (missing {missing})")
        stored: dict[str, Any] = json.loads(json.dumps(dict(config)))  # as in the file (tuples become lists)
        if not path.exists():
            cls._create(path, stored, shapes, compression)
        f = _open(path, "r+")
        try:
            info = _read_info(f, path)
            if info.format_version < FORMAT_VERSION:
                raise ShardError(f"{path}: a shard of format version {info.format_version}, written by an older "
                                 f"g2v_envs (this one writes version {FORMAT_VERSION}); it can be read but not "
                                 "appended to: collect into another folder")
            check_same_config(path, info.config, stored)
            sizes = (f["pregrasp"].shape[1], f["outcome"].shape[1], f["bin_objects"].shape[1])
            if sizes != (shapes.image_size, shapes.outcome_size, shapes.n_objects):
                raise ShardError(f"{path}: holds images/objects of sizes {sizes}, expected {shapes}")
            try:
                verify_records(f, path, info.n_triplets, int(f.attrs.get("n_bins", 0)), info.config, _PER_TRIPLET,
                               _BIN_FIELDS)
            except ShardCorruptError as e:
                raise ShardCorruptError(f"{e}. The shard was not extended, nor changed: a resume appends only to a "
                                        "shard whose every record reads back intact") from e
            return cls(f, info)
        except BaseException:
            f.close()
            raise

    @staticmethod
    def _create(path: Path, config: dict[str, Any], shapes: TripletShapes, compression: str | None) -> None:
        # Build the empty shard under a private name, then rename: a kill never leaves a half-made file.
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        s, o = shapes.image_size, shapes.outcome_size
        with h5py.File(tmp, "w") as f:
            for name, shape in (("pregrasp", (s, s, 3)), ("postgrasp", (s, s, 3)), ("outcome", (o, o, 3))):
                f.create_dataset(name, (0, *shape), np.uint8, maxshape=(None, *shape), chunks=(1, *shape),
                                 compression=compression, fletcher32=True)
            f.create_dataset("mask", (0, s, s), np.int16, maxshape=(None, s, s), chunks=(1, s, s),
                             compression=compression, fletcher32=True)
            scalars: tuple[tuple[str, Any], ...] = (("object_id", np.int64), ("split", _SPLIT_DTYPE),
                                                    ("episode", np.int64), ("grasp", np.int64))
            for name, dtype in scalars:
                f.create_dataset(name, (0,), dtype, maxshape=(None,), chunks=(256,), fletcher32=True)
            for name in ("bin_objects", "held_objects"):
                f.create_dataset(name, (0, shapes.n_objects), np.int64, maxshape=(None, shapes.n_objects),
                                 chunks=(256, shapes.n_objects), fillvalue=-1, fletcher32=True)
            bins = f.create_group("bins")
            for name, dtype in zip(_BIN_FIELDS, (np.int64, np.int64, np.int64, np.bool_), strict=True):
                bins.create_dataset(name, (0,), dtype, maxshape=(None,), chunks=(256,), fletcher32=True)
            f.attrs["format"] = FORMAT
            f.attrs["format_version"] = FORMAT_VERSION
            f.attrs["config"] = json.dumps(config, sort_keys=True)
            for key in REQUIRED_CONFIG:
                f.attrs[key] = config[key]
            f.attrs["versions"] = json.dumps(package_versions(), sort_keys=True)
            f.attrs["n_triplets"] = 0
            f.attrs["n_bins"] = 0
        os.replace(tmp, path)

    # ------------------------------------------------------------------------------------------------------
    @property
    def n_triplets(self) -> int:
        """Committed triplets."""
        return self._n

    def bins(self) -> list[BinRecord]:
        """The recorded bins, in order."""
        columns = [self._f[f"bins/{name}"][: self._n_bins] for name in _BIN_FIELDS]
        return [BinRecord(int(e), int(a), int(t), bool(c)) for e, a, t, c in zip(*columns, strict=True)]

    def episodes(self) -> np.ndarray:
        """``[n_triplets]`` bin index of every committed triplet."""
        return np.asarray(self._f["episode"][: self._n])

    def drop_incomplete_bins(self) -> int:
        """Drop the triplets and records of every bin after the last one that ran to its end (a bin cut short by a
        kill or by reaching the count); returns the index of the first bin to collect next.
        """
        records = self.bins()
        n_bins = 0
        while n_bins < len(records) and records[n_bins].is_complete:
            n_bins += 1
        next_bin = records[n_bins - 1].episode + 1 if n_bins else 0
        n_keep = int(np.searchsorted(self.episodes(), next_bin, side="left"))  # episodes are non-decreasing
        self._truncate(n_keep, n_bins)
        self._commit(n_keep, n_bins)
        return next_bin

    def append(self, triplet: Triplet) -> None:
        """Append one triplet and flush it to the file."""
        f, n = self._f, self._n
        width = f["bin_objects"].shape[1]
        held = [triplet.object_id] if triplet.held_objects is None else triplet.held_objects
        values = {
            "pregrasp": triplet.pregrasp, "postgrasp": triplet.postgrasp, "outcome": triplet.outcome,
            "mask": triplet.mask, "object_id": triplet.object_id, "split": triplet.split.encode(),
            "episode": triplet.episode, "grasp": triplet.grasp,
            "bin_objects": pad_ids(triplet.bin_objects, width, "bin_objects"),
            "held_objects": pad_ids(held, width, "held_objects"),
        }
        for name, value in values.items():
            dataset = f[name]
            dataset.resize(n + 1, axis=0)
            dataset[n] = value
        self._commit(n + 1, self._n_bins)

    def append_bin(self, record: BinRecord) -> None:
        """Record a finished (or cut short) bin and flush."""
        m = self._n_bins
        for name, value in zip(_BIN_FIELDS, record, strict=True):
            dataset = self._f[f"bins/{name}"]
            dataset.resize(m + 1, axis=0)
            dataset[m] = value
        self._commit(self._n, m + 1)

    def _commit(self, n: int, n_bins: int) -> None:
        self._f.attrs["n_triplets"] = n
        self._f.attrs["n_bins"] = n_bins
        self._f.flush()
        self._n, self._n_bins = n, n_bins

    def _truncate(self, n: int, n_bins: int) -> None:
        for name in _PER_TRIPLET:
            if self._f[name].shape[0] != n:
                self._f[name].resize(n, axis=0)
        for name in _BIN_FIELDS:
            if self._f[f"bins/{name}"].shape[0] != n_bins:
                self._f[f"bins/{name}"].resize(n_bins, axis=0)

    def close(self) -> None:
        """Flush and close the file; calling it again is harmless."""
        if self._f.id.valid:
            self._f.close()

    def __enter__(self) -> ShardWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


def pad_ids(ids: np.ndarray | Sequence[int], n: int, what: str = "ids") -> np.ndarray:
    """Object ids as a fixed-shape field: a ``(n,)`` int64 array padded with -1 (the shards' ``bin_objects`` and
    ``held_objects``, Minari's id fields).

    Args:
        ids: object ids (any shape; flattened).
        n: the field's length (a bin's ``n_objects``).
        what: the field's name, for the error.

    Returns:
        ``(n,)`` int64: ``ids`` then -1s.

    Raises:
        ValueError: more than ``n`` ids.

    Example:
        >>> pad_ids([4, 9], 4)
        array([ 4,  9, -1, -1])
    """
    ids = np.asarray(ids, dtype=np.int64).reshape(-1)
    if ids.size > n:
        raise ValueError(f"{what} of size {ids.size}: expected at most n_objects={n} ids")
    return np.concatenate([ids, np.full(n - ids.size, -1, np.int64)])


#: Settings added since saved configurations were first written (a shard's here; an Algorithm 1 run's in
#: ``LoopConfig``), with the value a configuration saved without them was made with (``physics``: the envs'
#: physics before 2026-12-23, now ``"reference"``).
ADDED_SETTINGS: dict[str, Any] = {"physics": "reference"}


def check_same_config(path: Path, stored: dict[str, Any], requested: Mapping[str, Any]) -> None:
    """Raise :class:`ShardError` naming every difference between a shard's stored configuration and a
    requested one (a setting of :data:`ADDED_SETTINGS` that the shard lacks reads as the value it was made with).
    """
    requested = json.loads(json.dumps(dict(requested)))
    stored = {**{k: v for k, v in ADDED_SETTINGS.items() if k in requested}, **stored}
    if stored == requested:
        return
    diffs = [f"{k}: stored {stored.get(k, '<absent>')!r}, requested {requested.get(k, '<absent>')!r}"
             for k in sorted(set(stored) | set(requested)) if stored.get(k) != requested.get(k)]
    raise ShardError(f"{path}: was written with other arguments ({'; '.join(diffs)}); rerun with the stored "
                     "arguments to resume, or collect into another folder")


# --------------------------------------------------------------------------------------------------------------
# reading


def read_shard_info(path: str | Path) -> ShardInfo:
    """Check one shard and return its attributes.

    Raises:
        ShardError: the file is unreadable, foreign or damaged.
    """
    path = Path(path)
    with _open(path, "r") as f:
        return _read_info(f, path)


class ShardReader:
    """Read access to one shard, opened lazily: only the ids and splits are held in memory, and the file is open
    only between a read and :meth:`close` (a folder of a thousand shards must not hold a thousand files open). It
    pickles without its file handle and reopens after unpickling (e.g. in a DataLoader worker).

    Args:
        path: the shard file.

    Attributes:
        path: the shard file.
        info: its attributes.
        object_id: ``[n_triplets]`` int64 grasped object id of every committed triplet.
        split: ``[n_triplets]`` str object split of every committed triplet.
        shapes: the per-triplet shapes ``(scene image, outcome image, bin objects)`` (without the leading axis).

    Raises:
        ShardError: the file is unreadable, foreign or damaged.
    """

    def __init__(self, path: str | Path) -> None:
        path = Path(path)
        self.path = path
        self._f: h5py.File | None = None
        f = self.file
        self.info = _read_info(f, path)
        n = self.info.n_triplets
        self.object_id = read_rows(f, path, "object_id", slice(0, n)).astype(np.int64)
        self.split = read_rows(f, path, "split", slice(0, n)).astype(str)
        self.shapes = (f["pregrasp"].shape[1:], f["outcome"].shape[1:], f["bin_objects"].shape[1:])
        self.close()  # reopened on first read: a folder of a thousand shards must not hold a thousand files open

    @property
    def file(self) -> h5py.File:
        """The open HDF5 file (opened again when closed)."""
        if self._f is None or not self._f.id.valid:
            self._f = _open(self.path, "r")
        return self._f

    def read(self, rows: np.ndarray) -> dict[str, np.ndarray]:
        """Rows ``rows`` (sorted, unique, committed) of every per-triplet dataset, by dataset name; a version-1
        shard's ``held_objects`` is its ``object_id`` padded with -1.

        Raises:
            ShardCorruptError: a record fails its checksum or cannot be decoded (naming the dataset and index).
        """
        f = self.file
        if rows.size and np.all(np.diff(rows) == 1):
            sel: slice | np.ndarray = slice(int(rows[0]), int(rows[-1]) + 1)
        else:
            sel = rows
        out = {name: read_rows(f, self.path, name, sel) for name in _per_triplet(self.info.format_version)
               if name != "split"}
        out["split"] = self.split[rows]
        out["object_id"] = self.object_id[rows]
        if "held_objects" not in out:  # a version-1 shard: the grasped object alone
            held = np.full((rows.size, self.shapes[2][0]), -1, np.int64)
            held[:, 0] = out["object_id"]
            out["held_objects"] = held
        return out

    def bins(self) -> list[BinRecord]:
        """The recorded bins, in order."""
        f = self.file
        m = int(f.attrs.get("n_bins", 0))
        columns = [read_rows(f, self.path, f"bins/{name}", slice(0, m)) for name in _BIN_FIELDS]
        return [BinRecord(int(e), int(a), int(t), bool(c)) for e, a, t, c in zip(*columns, strict=True)]

    def close(self) -> None:
        """Close the file (it reopens on the next read); calling it again is harmless."""
        if self._f is not None and self._f.id.valid:
            self._f.close()
        self._f = None

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_f"] = None  # an h5py handle cannot cross processes; reopen on first use
        return state
