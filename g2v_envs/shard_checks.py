"""What is wrong with a shard or a collection folder, decided from what the file and the folder are: the one
diagnosis every opener of a shard uses (:mod:`g2v_envs.shards`' reader and writer, so ``g2v-collect``,
:class:`~g2v_envs.data.TripletDataset` and the embedding's loaders), the read of a shard's records that names the
dataset and index that failed, and the verification a resume makes of the records it keeps.

A cause is never guessed from a word in HDF5's text (its "superblock" contains "lock"): a file held by another
process is the OS's ``EAGAIN`` from HDF5's file lock; a read-only file or folder is :func:`os.access`'s answer; a
truncated file is one shorter than the end its HDF5 superblock records; a file without the HDF5 signature is not
HDF5.

Example:
    >>> import tempfile
    >>> from pathlib import Path
    >>> path = Path(tempfile.mkdtemp()) / "shard-00000.h5"
    >>> _ = path.write_bytes(b"not an hdf5 file")
    >>> try:
    ...     open_h5(path, "r")
    ... except ShardCorruptError as e:
    ...     print(str(e).split(": ", 2)[2][:35])
    not an HDF5 file (no HDF5 signature
"""

from __future__ import annotations

import errno
import os
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from g2v_envs.shard_records import ShardError

__all__ = [
    "HDF5_SIGNATURE", "FolderError", "ShardBusyError", "ShardCorruptError", "ShardPermissionError",
    "check_out_folder", "check_writable", "diagnose_open_error", "open_h5", "read_rows", "verify_records",
]

#: The eight bytes an HDF5 file starts with (HDF5 also looks at 512, 1024, ... for a user block; shards have none).
HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
_REGENERATE = ("move it out of the folder (do not delete it before you know why it broke): rerunning the "
               "g2v-collect command that made it regenerates the same triplets")


class ShardCorruptError(ShardError):
    """A shard whose bytes are wrong: empty, truncated, not HDF5, damaged metadata, or a record that fails its
    checksum or cannot be decoded.
    """


class ShardBusyError(ShardError):
    """A shard another process holds open (HDF5's file lock), e.g. a ``g2v-collect`` still writing it."""


class ShardPermissionError(ShardError):
    """A shard this process may not read, or may not write where it must (a read-only file or folder)."""


class FolderError(ValueError):
    """A collection folder that cannot be used: empty name, a file, under a file, or read-only."""


# --------------------------------------------------------------------------------------------------------------
# opening


def open_h5(path: Path, mode: str) -> h5py.File:
    """``h5py.File(path, mode)``, with a failure to open diagnosed by :func:`diagnose_open_error`.

    Raises:
        ShardError: (a subclass naming the cause) the file cannot be opened in that mode.
    """
    try:
        return h5py.File(path, mode)
    except OSError as e:
        raise diagnose_open_error(path, mode, e) from e


def diagnose_open_error(path: Path, mode: str, error: OSError) -> ShardError:
    """The error to raise for a shard that HDF5 failed to open, decided by what the file and its folder are.

    Args:
        path: the shard.
        mode: the h5py mode the open asked for (``"r"`` reads; any other mode writes).
        error: what h5py raised (its errno is used; its text only quoted).

    Returns:
        A :class:`ShardPermissionError`, :class:`ShardBusyError`, :class:`ShardCorruptError` or plain
        :class:`ShardError` whose message names the file, the cause and what to do.
    """
    writes = mode != "r"
    if not path.exists():
        return ShardError(f"{path}: cannot open the shard: the file does not exist")
    if path.is_dir():
        return ShardError(f"{path}: cannot open the shard: it is a folder, expected an HDF5 file")
    if not os.access(path, os.R_OK):
        return ShardPermissionError(f"{path}: cannot read the shard: permission denied (mode "
                                    f"{oct(path.stat().st_mode & 0o777)}); make it readable (chmod u+r)")
    if writes and (error.errno == errno.EROFS or not os.access(path, os.W_OK)):
        where = "on a read-only file system" if error.errno == errno.EROFS else (
            f"read-only (mode {oct(path.stat().st_mode & 0o777)})")
        return ShardPermissionError(f"{path}: cannot write the shard: the file is {where}, and g2v-collect appends "
                                    "to it to resume; make it writable (chmod u+w) or collect into another folder. "
                                    "The shard itself is fine: readers (TripletDataset, g2v-train-embedding) read "
                                    "it as it is")
    if isinstance(error, BlockingIOError) or error.errno in (errno.EAGAIN, errno.EWOULDBLOCK):
        return ShardBusyError(f"{path}: another process holds the shard open (HDF5's file lock: a g2v-collect "
                              "still writing it, or a reader while this writes); wait for it to end or stop it, "
                              "then rerun")
    damage = _damage(path)
    if damage is not None:
        return ShardCorruptError(f"{path}: cannot open the shard: {damage}; {_REGENERATE}")
    return ShardCorruptError(f"{path}: cannot open the shard: it is HDF5 of the right length, but HDF5 cannot "
                             f"read its metadata ({error}); {_REGENERATE}")


def _damage(path: Path) -> str | None:
    """What is wrong with the file's bytes (empty, not HDF5, shorter than its superblock says), or None."""
    size = path.stat().st_size
    if size == 0:
        return "the file is empty (0 bytes)"
    with open(path, "rb") as f:
        head = f.read(64)
    if not head.startswith(HDF5_SIGNATURE):
        return f"not an HDF5 file (no HDF5 signature at its start; {size} bytes)"
    end = _superblock_end(head)
    if end is None:
        return f"its HDF5 superblock is damaged ({size} bytes)"
    if end > size:
        return (f"the file is truncated: {size} bytes of the {end} its HDF5 superblock records (a copy cut short, "
                "or a disk that filled up)")
    return None


def _superblock_end(head: bytes) -> int | None:
    """The end-of-file address (bytes) an HDF5 superblock records, or None if it cannot be parsed."""
    if len(head) < 12:
        return None
    version = head[8]
    if version in (0, 1):  # fixed fields to byte 24 (28 in version 1), then base, free-space, EOF addresses
        width, start = head[13], 24 if version == 0 else 28
        fields = 3
    elif version in (2, 3):  # version, offset/length widths, flags, then base, extension, EOF addresses
        width, start = head[9], 12
        fields = 3
    else:
        return None
    if width not in (2, 4, 8) or len(head) < start + fields * width:
        return None
    base = int.from_bytes(head[start:start + width], "little")
    eof = int.from_bytes(head[start + 2 * width:start + 3 * width], "little")
    return base + eof


def check_writable(path: Path) -> None:
    """Refuse, before any worker starts, a shard the collector would have to append to but may not write.

    Raises:
        ShardPermissionError: the file is read-only for this process.
    """
    if not os.access(path, os.W_OK):
        raise diagnose_open_error(path, "r+", PermissionError(errno.EACCES, "not writable"))


# --------------------------------------------------------------------------------------------------------------
# reading records


def read_rows(f: h5py.File, path: Path, name: str, sel: slice | np.ndarray) -> np.ndarray:
    """``f[name][sel]``, a read failure (a checksum that does not match, data that cannot be decompressed) raised
    as a :class:`ShardCorruptError` naming the shard, the dataset and the first index that fails.
    """
    dataset = f[name]
    try:
        return np.asarray(dataset[sel])
    except OSError as e:
        rows = (np.arange(*sel.indices(dataset.shape[0])) if isinstance(sel, slice) else np.asarray(sel))
        raise _record_error(path, dataset, _first_bad_row(dataset, rows), e) from e


def _first_bad_row(dataset: h5py.Dataset, rows: np.ndarray) -> int | None:
    for row in rows:
        try:
            dataset[int(row)]
        except OSError:
            return int(row)
    return None


def _record_error(path: Path, dataset: h5py.Dataset, row: int | None, error: OSError) -> ShardCorruptError:
    what = "fails its checksum" if dataset.fletcher32 else "cannot be decoded"
    chunk = dataset.chunks[0] if dataset.chunks else 1
    if row is None:
        where = "a read"
    elif chunk > 1:
        first = row - row % chunk
        last = min(first + chunk, dataset.shape[0]) - 1
        where = f"index {row} (the chunk of indices {first}-{last})"
    else:
        where = f"index {row}"
    return ShardCorruptError(f"{path}: dataset {dataset.name.lstrip('/')!r}, {where}: the record {what}, so the "
                             f"shard is corrupt ({error}); {_REGENERATE}")


def verify_records(f: h5py.File, path: Path, n: int, n_bins: int, config: dict[str, Any],
                   names: tuple[str, ...], bin_names: tuple[str, ...], block: int = 256) -> None:
    """Read every committed record of a shard back and check what the records promise of each other: what a
    resume must do before it extends a shard.

    Every read is checked by HDF5's fletcher32 checksum where the dataset has one (shards written since
    2026-12-24), by zlib's own check where it is compressed; older shards' uncompressed ids and bin records are
    checked by their consistency (ids in the bin, bins in order, each bin's triplets counted).

    Raises:
        ShardCorruptError: naming the shard, the dataset and the index that failed.
    """
    data = {}
    for name in (*names, *(f"bins/{b}" for b in bin_names)):
        rows = n_bins if name.startswith("bins/") else n
        is_image = name in ("pregrasp", "postgrasp", "outcome", "mask")  # read (so checked), not kept
        parts = [read_rows(f, path, name, slice(s, min(s + block, rows)))[:0 if is_image else None]
                 for s in range(0, rows, block)]
        data[name] = np.concatenate(parts) if parts else np.asarray(f[name][:0])
    _check_consistency(path, data, n, config)


def _check_consistency(path: Path, d: dict[str, np.ndarray], n: int, config: dict[str, Any]) -> None:
    def bad(name: str, index: int, what: str) -> ShardCorruptError:
        return ShardCorruptError(f"{path}: dataset {name!r}, index {index}: {what}, so the shard is corrupt; "
                                 f"{_REGENERATE}")

    object_id, episode, grasp = d["object_id"], d["episode"], d["grasp"]
    bin_objects = d["bin_objects"]
    per_bin = int(config.get("grasps_per_bin", np.iinfo(np.int64).max))
    for name, values, low, high in (("object_id", object_id, -1, None), ("episode", episode, 0, None),
                                    ("grasp", grasp, 0, per_bin - 1), ("bin_objects", bin_objects, -1, None)):
        out = (values < low) | (values > high) if high is not None else values < low
        rows = np.flatnonzero(out.any(axis=tuple(range(1, out.ndim))))
        if rows.size:
            expected = f"expected >= {low}" if high is None else f"expected {low} to {high}"
            raise bad(name, int(rows[0]), f"value {values[rows[0]]}, {expected}")
    if n > 1 and np.any(np.diff(episode) < 0):
        raise bad("episode", int(np.flatnonzero(np.diff(episode) < 0)[0]) + 1, "bins out of order")
    split = d["split"].astype(str)
    wrong = np.flatnonzero(split != str(config.get("object_split", "")))
    if wrong.size:
        raise bad("split", int(wrong[0]), f"split {split[wrong[0]]!r}, expected {config.get('object_split')!r}")
    for k in range(n):  # the grasped object (first of all it lifted) and the rest were in the bin
        ids = set(bin_objects[k].tolist()) | {-1}
        held = d["held_objects"][k].tolist() if "held_objects" in d else [object_id[k]]
        if object_id[k] not in ids or not set(held) <= ids or held[0] != object_id[k]:
            name = "object_id" if object_id[k] not in ids else "held_objects"
            raise bad(name, k, f"object {object_id[k]} (held {held}) is not among the bin's objects "
                      f"{sorted(ids - {-1})}")
    bins = d["bins/episode"]
    for m, (e, a, t) in enumerate(zip(bins, d["bins/n_attempts"], d["bins/n_triplets"], strict=True)):
        if e != m or not 0 <= t <= a <= per_bin:
            raise bad("bins/episode" if e != m else "bins/n_triplets", m,
                      f"bin record (episode {e}, {a} attempts, {t} triplets) is not bin {m} of at most {per_bin} "
                      "attempts")
        if int(np.count_nonzero(episode == e)) != t:
            raise bad("bins/n_triplets", m, f"bin {e} records {t} triplets, but {np.count_nonzero(episode == e)} "
                      "are stored")


# --------------------------------------------------------------------------------------------------------------
# the collection folder


def check_out_folder(out: str | Path) -> Path:
    """Check that a collector can write its shards in ``out`` (made if absent) and return it as a path.

    Raises:
        FolderError: ``out`` is empty, a file, lies under a file, or is (under) a read-only folder.
    """
    if str(out) == "":
        raise FolderError("--out '': expected a folder name (use --out . for the current folder)")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise FolderError(f"--out {out}: is a file, expected a folder (one shard-*.h5 per worker goes into it); "
                          "name a folder")
    existing = out
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise FolderError(f"--out {out}: lies under {existing}, which is a file, not a folder; name a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        what = "the folder" if existing == out else f"its nearest existing folder {existing}"
        raise FolderError(f"--out {out}: {what} is read-only, and g2v-collect writes its shards there; make it "
                          "writable or collect into another folder (shards already there are untouched and read "
                          "as they are)")
    return out
