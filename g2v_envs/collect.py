"""Running a collection: workers (processes, or Ray tasks beyond one machine) that each run the bin protocol of
:mod:`g2v_envs.protocol` and write one HDF5 shard (:mod:`g2v_envs.shards`), progress, and the ``g2v-collect``
command.

Worker ``k`` writes ``shard-0000k.h5`` with bins ``bin_seed(seed, k, 0), bin_seed(seed, k, 1), ...`` until it holds
its share (:meth:`~g2v_envs.protocol.CollectConfig.share`). A rerun resumes each shard from its last complete bin.
The same arguments (the number of workers included) give the same triplets, byte for byte; a larger
``--n-grasps`` extends a collection with exactly the triplets a fresh run of that size would hold.

The protocol's names (``CollectConfig``, ``bin_seed``, ``collect_bin``, ...) and the policies are re-exported here.

Example:
    >>> import tempfile
    >>> from g2v_envs.collect import collect
    >>> from g2v_envs.protocol import CollectConfig
    >>> summary = collect(tempfile.mkdtemp(), CollectConfig(n_grasps=2, n_objects=3, image_size=32),
    ...                   show_progress=False)
    >>> summary.n_triplets, [w.n_triplets for w in summary.workers]
    (2, [2])
"""

from __future__ import annotations

import os
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import gymnasium as gym

import g2v_envs  # noqa: F401  (registers the ids)
from g2v_envs.collect_args import (
    BACKENDS,  # noqa: F401  (re-exported: it was defined here)
    active_workers,
    check_backend,
    check_time_limit,
    check_workers,
    exit_with_parent,
    parser,
)

# Re-exported: the collector's public names include its policies (they live in g2v_envs.policies).
from g2v_envs.policies import (  # noqa: F401
    POLICIES,
    Policy,
    PolicyFactory,
    RandomPolicy,
    ScriptedGrasper,
    resolve_policy,
)

# Re-exported: the protocol's names were defined here before g2v_envs.protocol held them.
from g2v_envs.protocol import (  # noqa: F401
    ENV_ID,
    CollectConfig,
    GraspAttempt,
    bin_seed,
    collect_bin,
)
from g2v_envs.shard_checks import FolderError, check_out_folder, check_writable
from g2v_envs.shards import (
    SHARD_GLOB,
    BinRecord,
    ShardError,
    ShardWriter,
    check_same_config,
    read_shard_info,
    shard_path,
)

# --------------------------------------------------------------------------------------------------------------
# one worker


class _Sink(Protocol):
    def put(self, item: Any) -> None: ...


@dataclass(frozen=True)
class WorkerSummary:
    """What one worker did in this run.

    Attributes:
        worker: its index.
        shard: its shard file.
        n_triplets: triplets in the shard now.
        n_new: triplets this run added.
        n_dropped: triplets of an unfinished bin dropped on resume (collected again).
        n_attempts: grasp attempts this run made.
        seconds: wall-clock time of this run.
    """

    worker: int
    shard: str
    n_triplets: int
    n_new: int
    n_dropped: int
    n_attempts: int
    seconds: float


def run_worker(
    out: str | Path, config: CollectConfig, worker: int, progress: _Sink | None = None,
    time_limit_s: float | None = None,
) -> WorkerSummary:
    """Collect worker ``worker``'s share of ``config`` into its shard of ``out``, resuming what is there.

    Args:
        out: the collection folder.
        config: the collection.
        worker: this worker's index.
        progress: receives ``("start", worker, n_triplets)`` once and ``("grasp", worker, success)`` per attempt.
        time_limit_s: stop after this long, once at least one grasp was tried (the shard stays resumable); None:
            run to the share.

    Raises:
        ShardError: the shard is unreadable, foreign, written with other arguments, or holds more than the share.
    """
    start = time.perf_counter()
    share = config.share(worker)
    factory = resolve_policy(config.policy)
    with ShardWriter.open(shard_path(out, worker), config.shard_config(worker), config.shapes()) as shard:
        n_before = shard.n_triplets
        if n_before > share:
            raise ShardError(f"{shard.path}: holds {n_before} triplets, more than this run's share of {share} "
                             f"(--n-grasps {config.n_grasps} is smaller than before); use another folder")
        next_bin = shard.drop_incomplete_bins() if n_before < share else 0
        n_kept = shard.n_triplets
        if progress is not None:
            progress.put(("start", worker, n_kept))
        n_attempts = 0
        if n_kept < share:
            env = gym.make(ENV_ID, **config.env_kwargs())
            try:
                policy = factory(env)
                bin_index = next_bin
                while shard.n_triplets < share:
                    # The clock stops a worker once it has tried a grasp: on a loaded machine a short limit could
                    # run out while the env starts, and a measurement of no grasps says nothing.
                    if n_attempts and time_limit_s is not None and time.perf_counter() - start > time_limit_s:
                        break
                    n_attempts += _run_one_bin(env, policy, config, worker, bin_index, shard, share, start,
                                               time_limit_s, progress)
                    bin_index += 1
            finally:
                env.close()
        return WorkerSummary(worker, str(shard.path), shard.n_triplets, shard.n_triplets - n_kept,
                             n_before - n_kept if n_before < share else 0, n_attempts, time.perf_counter() - start)


def _run_one_bin(
    env: gym.Env, policy: Policy, config: CollectConfig, worker: int, bin_index: int, shard: ShardWriter,
    share: int, start: float, time_limit_s: float | None, progress: _Sink | None,
) -> int:
    attempts = collect_bin(env, policy, bin_seed(config.seed, worker, bin_index), config.grasps_per_bin, bin_index)
    n_attempts = n_triplets = 0
    is_complete = True
    for attempt in attempts:
        n_attempts += 1
        if attempt.triplet is not None:
            shard.append(attempt.triplet)
            n_triplets += 1
        if progress is not None:
            progress.put(("grasp", worker, attempt.grasp_success))
        out_of_time = time_limit_s is not None and time.perf_counter() - start > time_limit_s
        if shard.n_triplets >= share or out_of_time:
            is_complete = False
            break
    attempts.close()
    shard.append_bin(BinRecord(bin_index, n_attempts, n_triplets, is_complete))
    return n_attempts


# --------------------------------------------------------------------------------------------------------------
# running the workers


@dataclass(frozen=True)
class CollectSummary:
    """What a collection run did.

    Attributes:
        out: the folder.
        config: the collection.
        workers: one summary per worker.
        seconds: wall-clock time.
    """

    out: str
    config: CollectConfig
    workers: tuple[WorkerSummary, ...]
    seconds: float
    n_triplets: int = field(init=False)
    n_new: int = field(init=False)
    n_attempts: int = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "n_triplets", sum(w.n_triplets for w in self.workers))
        object.__setattr__(self, "n_new", sum(w.n_new for w in self.workers))
        object.__setattr__(self, "n_attempts", sum(w.n_attempts for w in self.workers))

    @property
    def success_rate(self) -> float:
        """Triplets per grasp attempt in this run."""
        return self.n_new / self.n_attempts if self.n_attempts else 0.0


class _Progress:
    """The progress display: a tqdm bar when tqdm is importable, else a line every few seconds (stderr)."""

    def __init__(self, total: int, enabled: bool, every_s: float = 5.0) -> None:
        self.total, self.enabled, self.every_s = total, enabled, every_s
        self.n = self.n_attempts = self.n_success = 0
        self._start = self._last = time.perf_counter()
        self._bar: Any = None
        if enabled:
            try:
                from tqdm import tqdm

                self._bar = tqdm(total=total, unit="triplet", desc="g2v-collect", dynamic_ncols=True)
            except ImportError:
                self._bar = None

    def put(self, item: Any) -> None:
        kind, _, value = item
        if kind == "start":
            self.n += int(value)
            delta = int(value)
        else:
            self.n_attempts += 1
            self.n_success += int(bool(value))
            self.n += int(bool(value))
            delta = int(bool(value))
        if not self.enabled:
            return
        elapsed = max(time.perf_counter() - self._start, 1e-9)
        rate = self.n_success / self.n_attempts if self.n_attempts else 0.0
        postfix = f"{self.n_attempts / elapsed:.2f} grasps/s, success {rate:.2f}"
        if self._bar is not None:
            self._bar.set_postfix_str(postfix, refresh=False)
            self._bar.update(delta)
        elif time.perf_counter() - self._last >= self.every_s or self.n >= self.total:
            self._last = time.perf_counter()
            print(f"g2v-collect: {self.n}/{self.total} triplets, {postfix}", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


def _process_main(out: str, config: CollectConfig, worker: int, queue: Any, time_limit_s: float | None,
                  parent_pid: int) -> None:
    # Entry point of a spawned worker process: report the result (or the error) through the queue.
    exit_with_parent(parent_pid)  # an orphan would go on writing its shard, and a rerun would be refused
    try:
        queue.put(("done", worker, run_worker(out, config, worker, queue, time_limit_s)))
    except BaseException as e:  # noqa: BLE001 - reported to the parent, which raises
        error: BaseException = e if isinstance(e, ShardError) else RuntimeError(
            f"worker {worker} failed: {type(e).__name__}: {e}\n{traceback.format_exc()}")
        queue.put(("error", worker, error))


def _run_local(out: Path, config: CollectConfig, progress: _Progress,
               time_limit_s: float | None) -> list[WorkerSummary]:
    workers = active_workers(config)  # a worker with no share starts no process
    if len(workers) == 1:
        return [run_worker(out, config, workers[0], progress, time_limit_s)]
    import multiprocessing as mp
    import queue as queue_module

    ctx = mp.get_context("spawn")  # never fork a live PyBullet client (nor anything else)
    q = ctx.Queue()
    procs = {k: ctx.Process(target=_process_main, args=(str(out), config, k, q, time_limit_s, os.getpid()),
                            daemon=True, name=f"g2v-collect-{k}") for k in workers}
    for p in procs.values():
        p.start()
    results: dict[int, WorkerSummary] = {}

    def handle(message: tuple[str, int, Any]) -> None:
        kind, worker, value = message
        if kind == "done":
            results[worker] = value
        elif kind == "error":
            raise value
        else:
            progress.put(message)

    try:
        while len(results) < len(procs):
            try:
                handle(q.get(timeout=0.5))
            except queue_module.Empty:
                pass
            dead = [k for k, p in procs.items() if k not in results and p.exitcode is not None]
            if dead:  # it may have reported before it exited: read what it left in the queue, then judge
                deadline = time.monotonic() + 2.0
                while time.monotonic() < deadline and any(k not in results for k in dead):
                    try:
                        handle(q.get(timeout=0.2))
                    except queue_module.Empty:
                        break
                for k in dead:
                    if k not in results:
                        raise RuntimeError(f"worker {k} exited with code {procs[k].exitcode} without a result; "
                                           "rerun with the same arguments to resume")
    finally:
        for p in procs.values():
            if p.is_alive() and len(results) < len(procs):
                p.terminate()
            p.join(timeout=10)
    return [results[k] for k in workers]


def _run_ray(out: Path, config: CollectConfig, progress: _Progress, time_limit_s: float | None,
             address: str | None) -> list[WorkerSummary]:
    try:
        import ray
        from ray.util.queue import Empty, Queue
    except ImportError as e:
        raise RuntimeError("--backend ray needs Ray: pip install ray (or pip install 'grasp2vec-gym[ray]')") from e
    started = not ray.is_initialized()
    if started:
        if address is None:  # a local cluster of one CPU per worker
            ray.init(num_cpus=len(active_workers(config)), include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)
    try:
        q = Queue()
        # A retried task resumes its shard, so retries are safe.
        task: Any = ray.remote(num_cpus=1, max_retries=2)(run_worker)
        pending = [task.remote(str(out), config, k, q, time_limit_s) for k in active_workers(config)]
        refs = list(pending)
        while pending:
            _, pending = ray.wait(pending, num_returns=len(pending), timeout=0.5)
            while True:
                try:
                    progress.put(q.get_nowait())
                except Empty:
                    break
        try:
            results = ray.get(refs)
        except ray.exceptions.RayTaskError as e:
            cause = getattr(e, "cause", None)
            if isinstance(cause, ShardError):
                raise type(cause)(str(cause)) from None  # ShardCorruptError, ShardBusyError, ... as they were
            raise RuntimeError(f"a Ray worker failed: {e}") from None
        while not q.empty():
            progress.put(q.get_nowait())
        return list(results)
    finally:
        if started:
            ray.shutdown()


def check_folder(out: str | Path, config: CollectConfig) -> None:
    """Check the shards already in ``out`` before any worker starts: each must be readable, ours, written with
    ``config`` by one of its workers, writable, and hold at most that worker's share.

    Raises:
        ShardError: naming the first shard that is not.
    """
    for path in sorted(Path(out).glob(SHARD_GLOB)):
        info = read_shard_info(path)
        worker = info.config.get("worker")
        made_with = info.config.get("n_workers")
        if not isinstance(worker, int) or not 0 <= worker < config.n_workers:
            raise ShardError(f"{path}: the shard of worker {worker!r} of a collection made with --workers "
                             f"{made_with!r}, which this run (--workers {config.n_workers}) has no worker for; "
                             f"rerun with --workers {made_with!r} to resume it, or collect into another folder")
        if path != shard_path(out, worker):
            raise ShardError(f"{path}: holds worker {worker}'s triplets, but worker {worker}'s shard is named "
                             f"{shard_path(out, worker).name} (a file renamed, or copied from another collection); "
                             "move it out of the folder, or give it its name")
        check_same_config(path, info.config, config.shard_config(worker))
        check_writable(path)  # every worker opens its shard to append (or to find it complete)
        if info.n_triplets > config.share(worker):
            raise ShardError(f"{path}: holds {info.n_triplets} triplets, more than this run's share of "
                             f"{config.share(worker)} (--n-grasps {config.n_grasps} is smaller than before); use "
                             "another folder")


def collect(
    out: str | Path, config: CollectConfig, backend: str = "local", show_progress: bool = True,
    time_limit_s: float | None = None, ray_address: str | None = None,
) -> CollectSummary:
    """Collect ``config.n_grasps`` triplets into ``out`` with ``config.n_workers`` workers (resuming what is there).

    Args:
        out: the collection folder (one ``shard-*.h5`` per worker).
        config: the collection.
        backend: ``"local"`` (spawned processes; one worker runs in this process) or ``"ray"`` (Ray tasks, on a
            local cluster or on ``ray_address``; the folder must then be shared by the nodes).
        show_progress: show a progress bar (tqdm if installed, else a periodic line).
        time_limit_s: each worker stops after this long (rerun to go on).
        ray_address: address of a running Ray cluster (``"auto"``); None starts a local one.

    Raises:
        ValueError: on invalid arguments (more workers than :func:`~g2v_envs.collect_args.check_workers` allows, a
            time limit that is not positive and finite, a Ray address without the Ray backend).
        FolderError: ``out`` is empty, a file, under a file, or read-only.
        ShardError: a shard is unreadable, foreign, corrupt or was written with other arguments.
        RuntimeError: a worker failed.
    """
    check_backend(backend, ray_address)
    check_workers(config, backend)
    check_time_limit(time_limit_s)
    resolve_policy(config.policy)
    gym.make(ENV_ID, **config.env_kwargs()).close()  # the env checks its arguments (it starts no simulator)
    out = check_out_folder(out)
    out.mkdir(parents=True, exist_ok=True)
    check_folder(out, config)
    start = time.perf_counter()
    progress = _Progress(config.n_grasps, show_progress)
    try:
        if backend == "ray":
            workers = _run_ray(out, config, progress, time_limit_s, ray_address)
        else:
            workers = _run_local(out, config, progress, time_limit_s)
    finally:
        progress.close()
    return CollectSummary(str(out), config, tuple(workers), time.perf_counter() - start)


# --------------------------------------------------------------------------------------------------------------
# command line


def _summary_text(s: CollectSummary) -> str:
    c = s.config
    if s.n_attempts == 0:
        return f"g2v-collect: {s.n_triplets}/{c.n_grasps} triplets in {s.out}: already complete, nothing to do"
    dropped = sum(w.n_dropped for w in s.workers)
    lines = [
        f"g2v-collect: {s.n_triplets}/{c.n_grasps} triplets in {s.out} ({s.n_new} new"
        + (f", {s.n_triplets - s.n_new} kept from an earlier run" if s.n_triplets > s.n_new else "")
        + (f", {dropped} of them again: their bins were cut short" if dropped else "") + ")",
        f"  {s.n_attempts} grasp attempts, {s.n_attempts - s.n_new} failures, success rate "
        f"{s.success_rate:.2f}; {s.seconds:.1f} s, "
        f"{3600 * s.n_new / max(s.seconds, 1e-9) / len(s.workers):.0f} triplets per hour per worker",
    ]
    lines += [f"  {Path(w.shard).name}: {w.n_triplets} triplets ({w.n_new} new, {w.n_attempts} attempts)"
              for w in s.workers]
    return "\n".join(lines)


def cli(argv: list[str] | None = None) -> None:
    """Console entry point ``g2v-collect``."""
    p = parser()
    a = p.parse_args(argv)
    if a.n_grasps < 1:
        p.error(f"--n-grasps={a.n_grasps}: expected at least 1")
    if a.workers < 1:
        p.error(f"--workers={a.workers}: expected at least 1")
    try:
        check_time_limit(a.time_limit)
        check_backend(a.backend, a.ray_address)
        config = CollectConfig(
            n_grasps=a.n_grasps, object_split=a.split, n_workers=a.workers, seed=a.seed, n_objects=a.n_objects,
            image_size=a.image_size, outcome_size=a.outcome_size, object_set=a.object_set,
            after_grasp=a.after_grasp, grasps_per_bin=a.grasps_per_bin, control=a.control, policy=a.policy,
            scene_camera=a.scene_camera, physics=a.physics,
        )
        check_workers(config, a.backend)
        resolve_policy(config.policy)
        gym.make(ENV_ID, **config.env_kwargs()).close()
        check_out_folder(a.out)
    except ValueError as e:  # FolderError included
        p.error(str(e))
    try:
        summary = collect(a.out, config, a.backend, not a.no_progress, a.time_limit, a.ray_address)
    except (ShardError, FolderError) as e:
        p.exit(2, f"g2v-collect: error: {e}\n")
    except (RuntimeError, ValueError, OSError) as e:
        p.exit(1, f"g2v-collect: error: {e}\n")
    print(_summary_text(summary))


if __name__ == "__main__":
    cli()
