"""Helpers for the tests that kill collectors: finding a run's worker processes without racing their exits."""

from __future__ import annotations

from typing import Any


def spawned_workers(psutil: Any, pid: int) -> list[Any]:
    """The multiprocessing workers (``spawn_main`` in their command line) under ``pid``. A child can end, or turn
    zombie, between the listing and the reading of its command line (the resource tracker, a worker that has just
    finished): such a child is no worker to watch, so it is skipped rather than raised (psutil.ZombieProcess failed
    CI once)."""
    workers: list[Any] = []
    try:
        children = psutil.Process(pid).children(recursive=True)
    except psutil.Error:
        return workers
    for child in children:
        try:
            if "spawn_main" in " ".join(child.cmdline()):
                workers.append(child)
        except psutil.Error:  # NoSuchProcess, ZombieProcess, AccessDenied
            continue
    return workers
