"""The ``g2v-collect`` command's arguments and the checks the collector makes of its settings before it starts a
worker (:mod:`g2v_envs.collect` runs them): how many worker processes there is work for and this machine can run,
the time limit, the backend's options; and the guard that ends a worker whose parent died.

Example:
    >>> from g2v_envs.protocol import CollectConfig
    >>> active_workers(CollectConfig(n_grasps=3, n_workers=5))
    [0, 1, 2]
    >>> check_time_limit(float("nan"))
    Traceback (most recent call last):
    ...
    ValueError: --time-limit nan: expected a positive, finite number of seconds (omit it for no limit)
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import threading
import time

from g2v_envs.cameras import SCENE_CAMERAS
from g2v_envs.core import PHYSICS
from g2v_envs.protocol import CollectConfig

__all__ = [
    "BACKENDS", "MAX_WORKERS", "MAX_WORKERS_PER_CPU", "active_workers", "available_cpus", "check_backend",
    "check_time_limit", "check_workers", "exit_with_parent", "parser",
]

BACKENDS = ("local", "ray")
#: Most workers a collection may name: shard files are numbered with five digits (``shard-00000.h5``).
MAX_WORKERS = 99_999
#: Most worker processes the local backend starts per CPU of this machine (more only share the CPUs, and each
#: holds a simulator and a Python interpreter); beyond that, use fewer workers or ``--backend ray`` on a cluster.
MAX_WORKERS_PER_CPU = 4


def available_cpus() -> int:
    """CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def active_workers(config: CollectConfig) -> list[int]:
    """The workers with a share of the triplets to collect (at most ``n_grasps``: a worker with a share of 0 starts
    no process and writes no shard, and a later, larger ``--n-grasps`` gives it its share as a fresh run would).
    """
    return [k for k in range(min(config.n_workers, config.n_grasps)) if config.share(k) > 0]


def check_workers(config: CollectConfig, backend: str) -> None:
    """Refuse a worker count no collection can use.

    Raises:
        ValueError: more than :data:`MAX_WORKERS` workers, or a local collection that would start more than
            :data:`MAX_WORKERS_PER_CPU` processes per CPU of this machine.
    """
    if config.n_workers > MAX_WORKERS:
        raise ValueError(f"--workers {config.n_workers}: expected at most {MAX_WORKERS} (shards are numbered with "
                         "five digits)")
    n_cpus = available_cpus()
    n_processes = len(active_workers(config))
    if backend == "local" and n_processes > MAX_WORKERS_PER_CPU * n_cpus:
        raise ValueError(f"--workers {config.n_workers}: would start {n_processes} worker processes on this "
                         f"machine's {n_cpus} CPUs; the local backend starts at most {MAX_WORKERS_PER_CPU} per CPU "
                         f"({MAX_WORKERS_PER_CPU * n_cpus}): use fewer workers, or --backend ray on a cluster")


def check_time_limit(seconds: float | None) -> None:
    """Refuse a time limit that is not a positive, finite number of seconds (None: no limit).

    Raises:
        ValueError: naming the value.
    """
    if seconds is not None and not (math.isfinite(seconds) and seconds > 0):
        raise ValueError(f"--time-limit {seconds}: expected a positive, finite number of seconds (omit it for no "
                         "limit)")


def check_backend(backend: str, ray_address: str | None) -> None:
    """Refuse an unknown backend, and a Ray address the local backend would ignore.

    Raises:
        ValueError: naming the value.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend={backend!r}: expected one of {BACKENDS}")
    if ray_address is not None and backend != "ray":
        raise ValueError(f"--ray-address {ray_address!r} is used only with --backend ray (this run's backend is "
                         f"{backend!r}): add --backend ray, or drop --ray-address")


def exit_with_parent(parent_pid: int, poll_s: float = 0.5) -> None:
    """End this process when ``parent_pid`` (the collector's main process) ends, however it ends: a worker left
    running would go on writing its shard and hold its file lock, so that a rerun is refused.

    On Linux the kernel sends SIGKILL on the parent's death (``prctl(PR_SET_PDEATHSIG)``); everywhere, a daemon
    thread also checks every ``poll_s`` seconds that the parent is still this process's parent. A kill at any
    moment leaves the shard resumable (its commit mark is written last).
    """
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass  # the thread below still watches
    if os.getppid() != parent_pid:  # the parent died before the guard was set
        os._exit(1)

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(poll_s)
        os._exit(1)

    threading.Thread(target=watch, name="g2v-collect-parent-watch", daemon=True).start()


def _folder(value: str) -> str:
    if value == "":
        raise argparse.ArgumentTypeError("'': expected a folder name (use --out . for the current folder)")
    return value


def parser() -> argparse.ArgumentParser:
    """The ``g2v-collect`` argument parser."""
    p = argparse.ArgumentParser(
        prog="g2v-collect", description="Collect grasp triplets (pre-grasp scene, post-grasp scene, outcome image) "
        "into HDF5 shards, one per worker. A rerun with the same arguments resumes.",
    )
    p.add_argument("--out", required=True, type=_folder, help="collection folder")
    p.add_argument("--n-grasps", required=True, type=int, help="successful grasps (triplets) to collect in all")
    p.add_argument("--split", default="train", choices=["train", "test"], help="object split")
    p.add_argument("--workers", default=1, type=int,
                   help="parallel workers (one shard each; part of the seed); at most --n-grasps start, and the "
                   f"local backend starts at most {MAX_WORKERS_PER_CPU} per CPU")
    p.add_argument("--seed", default=0, type=int, help="global seed (>= 0)")
    p.add_argument("--backend", default="local", choices=list(BACKENDS), help="local processes or Ray tasks")
    p.add_argument("--ray-address", default=None,
                   help="a running Ray cluster, with --backend ray (default: start a local one)")
    p.add_argument("--image-size", default=64, type=int, help="scene image side (pixels)")
    p.add_argument("--outcome-size", default=None, type=int, help="outcome image side (default: --image-size)")
    p.add_argument("--n-objects", default=CollectConfig.n_objects, type=int, help="objects per bin")
    p.add_argument("--object-set", default="paper", choices=["paper", "procedural"])
    p.add_argument("--after-grasp", default=CollectConfig.after_grasp, choices=["remove", "return"],
                   help="remove a grasped object or drop it back into the bin")
    p.add_argument("--grasps-per-bin", default=10, type=int, help="grasp attempts per bin")
    p.add_argument("--policy", default="scripted", help="'scripted', 'random' or 'package.module:factory'")
    p.add_argument("--control", default="pose", choices=["pose", "continuous", "discrete"])
    p.add_argument("--scene-camera", default=CollectConfig.scene_camera, choices=list(SCENE_CAMERAS),
                   help="scene camera: framed on the tray, or the anchor env's wider view")
    p.add_argument("--physics", default=CollectConfig.physics, choices=list(PHYSICS),
                   help="the env's physics ('reference': the one of the figures before 2026-12-23)")
    p.add_argument("--time-limit", default=None, type=float,
                   help="stop each worker after this many seconds (positive, finite)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p

