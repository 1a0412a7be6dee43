"""The files a run writes and reads back: one rule for each, shared by every tool that writes a checkpoint.

- :func:`check_no_clobber`: a fresh run refuses to overwrite files it did not make (a resume checkpoint, a model,
  a summary) unless told to (``overwrite``), naming them and how to go on;
- :func:`setting_differences` / :func:`check_same_settings`: a resume whose settings differ from the saved ones is
  refused, every difference listed;
- :class:`FolderLock`: one process at a time writes a run's folder (an ``fcntl.flock`` on a lock file in it, held
  until the process closes it or dies, so a killed run never leaves a stale lock);
- :func:`load_checkpoint` / :func:`read_json`: a file that cannot be read back is a :class:`RunFileError` naming
  it, not a traceback from the unpickler.

Example:
    >>> setting_differences({"lr": 1e-3, "seed": 0}, {"lr": 1e-4, "seed": 0})
    ['lr: saved 0.001, requested 0.0001']
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from types import TracebackType
from typing import Any

import torch


class RunFileError(ValueError):
    """A run's file is missing, unreadable, or belongs to another run (the message names it)."""


class FolderBusy(RunFileError):
    """Another process is writing the run's folder."""


def check_no_clobber(paths: Iterable[str | Path], what: str, how: str) -> None:
    """Raise :class:`RunFileError` if any of ``paths`` exists.

    Args:
        paths: the files a fresh run would write.
        what: what the caller is (``"g2v-train-embedding"``), for the message.
        how: how to go on (``"rerun with --resume to go on from it, or --overwrite to start again"``).
    """
    existing = [str(p) for p in map(Path, paths) if p.exists()]
    if existing:
        raise RunFileError(f"{what}: {', '.join(existing)} already exist{'s' if len(existing) == 1 else ''} "
                           f"(made by an earlier run); {how}")


def setting_differences(saved: Mapping[str, Any], requested: Mapping[str, Any],
                        ignore: Iterable[str] = ()) -> list[str]:
    """``"key: saved X, requested Y"`` for each setting that differs (keys in ``ignore`` skipped; both sides
    compared as their JSON forms, so a tuple equals its list).
    """
    saved, requested = json.loads(json.dumps(dict(saved))), json.loads(json.dumps(dict(requested)))
    skip = set(ignore)
    return [f"{k}: saved {saved.get(k, '<absent>')!r}, requested {requested.get(k, '<absent>')!r}"
            for k in sorted((set(saved) | set(requested)) - skip) if saved.get(k) != requested.get(k)]


def check_same_settings(path: str | Path, saved: Mapping[str, Any], requested: Mapping[str, Any], how: str,
                        ignore: Iterable[str] = ()) -> None:
    """Raise :class:`RunFileError` listing every setting in which ``requested`` differs from ``saved`` (those of
    the run at ``path``); ``how`` says how to go on.
    """
    diffs = setting_differences(saved, requested, ignore)
    if diffs:
        raise RunFileError(f"{path} was made with other settings ({'; '.join(diffs)}); {how}")


def load_checkpoint(path: str | Path, what: str = "checkpoint") -> Any:
    """``torch.load`` of ``path`` on the CPU, or a :class:`RunFileError` naming it (missing, truncated, not a
    torch file).
    """
    path = Path(path)
    if not path.is_file():
        raise RunFileError(f"{path}: no {what} there")
    try:
        return torch.load(path, map_location="cpu", weights_only=False)
    except Exception as e:  # the unpickler's and the zip reader's errors have no common base
        raise RunFileError(f"{path}: cannot read the {what} ({type(e).__name__}: {e}); it is truncated or not a "
                           "torch checkpoint") from e


def read_json(path: str | Path, what: str = "file") -> Any:
    """The JSON in ``path``, or a :class:`RunFileError` naming it."""
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise RunFileError(f"{path}: cannot read the {what} ({e})") from e


class FolderLock:
    """An exclusive lock on a run's folder (``folder/.lock``), held from :meth:`acquire` (or ``with``) to
    :meth:`release`; a second holder, in this process or another, is refused with :class:`FolderBusy`.

    The lock is the kernel's (``fcntl.flock``): it goes with the process, so a killed run leaves no stale lock,
    and a rerun after a kill resumes at once.

    Args:
        folder: the run's folder (made if missing).
        what: what holds it, for the message (``"run_loop"``).
    """

    def __init__(self, folder: str | Path, what: str) -> None:
        self.folder, self.what = Path(folder), what
        self._fd: int | None = None

    def acquire(self) -> FolderLock:
        """Take the lock, or raise :class:`FolderBusy` naming the folder and the process holding it."""
        import fcntl

        path = self.folder / ".lock"
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as e:
            raise RunFileError(f"{self.folder}: cannot write the run's folder ({e.strerror}); expected a folder "
                               "this user can write") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.read(fd, 64).decode(errors="replace").strip() or "?"
            os.close(fd)
            raise FolderBusy(f"{self.folder}: another {self.what} is writing this folder (process {holder}); "
                             "wait for it to finish, or use another folder") from None
        os.ftruncate(fd, 0)
        os.write(fd, str(os.getpid()).encode())
        self._fd = fd
        return self

    def release(self) -> None:
        """Let the lock go (the lock file stays: removing it would race a process about to lock it)."""
        if self._fd is not None:
            os.close(self._fd)  # closing the descriptor releases the flock
            self._fd = None

    def __enter__(self) -> FolderLock:
        return self.acquire()

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.release()


__all__ = ["FolderBusy", "FolderLock", "RunFileError", "check_no_clobber", "check_same_settings", "load_checkpoint",
           "read_json", "setting_differences"]
