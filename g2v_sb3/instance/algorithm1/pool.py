"""Algorithm 1's collectors: K of them beside one learner, in this process, in spawned processes or as Ray actors.

One code path for every backend: :class:`CollectorPool` hands chunks (a few bins each) to idle collectors with the
critic weights they are to act with, and gives the learner each chunk's grasps in chunk order. Which collector
takes a chunk, and when, does not change what it collects: a chunk's grasps are a function of the run's
configuration, the chunk's index (its bins' seeds) and the weights it was sent with. So a run's result depends on
the schedule (:attr:`CollectorPool.window`), never on timing or on how many machines ran it.

Backends:

- ``"inline"``: the collectors' work runs in this process, when the learner asks for a chunk (tests; one core).
- ``"local"``: each collector is a spawned process (the machine's other cores).
- ``"ray"``: each collector is a Ray actor (``num_cpus=1``), on a local Ray cluster or on ``ray_address``'s;
  the nodes need this package installed.

A collector that dies (its process killed, its node lost) is replaced and its chunk is collected again by the new
one, from the same seeds and weights: the run loses the time of that chunk and nothing else. A collector that
raises (a bug, a bad configuration) stops the run with its traceback. After ``max_restarts`` deaths the pool
gives up.
"""

from __future__ import annotations

import collections
import copy
import multiprocessing as mp
import os
import time
import traceback
from typing import Any

import torch

from g2v_sb3.instance.algorithm1.collector import Collector
from g2v_sb3.instance.algorithm1.config import LoopConfig

BACKENDS = ("inline", "local", "ray")


#: What to do when a spawned collector dies as it starts: most often the script that called ``run_loop`` did so at
#: its top level, and the collector, importing that script's ``__main__`` again, ran it again.
SPAWN_HINT = ("a spawned collector imports the calling script's __main__ module again; if the script calls run_loop "
              "(or makes a CollectorPool) at its top level, put that call under `if __name__ == \"__main__\":` "
              "(the collector's own error is printed above)")


class CollectorDied(RuntimeError):
    """A collector's process or actor is gone (killed, out of memory, its node lost)."""


class CollectorFailed(RuntimeError):
    """A collector raised: the traceback says why (retrying would raise again)."""


Job = tuple[int, dict[str, torch.Tensor], int]  # (chunk, weights, the learner's updates when they were taken)


# -- handles: one collector each ---------------------------------------------------------------------------------
class _InlineHandle:
    def __init__(self, config: LoopConfig, autoencoder_path: str | None) -> None:
        self.collector = Collector(config, autoencoder_path)
        self.jobs: collections.deque[tuple[int, dict[str, torch.Tensor]]] = collections.deque()
        self.pid = os.getpid()

    def ready(self) -> None:
        """Started in the constructor."""

    def start(self, chunk: int, weights: dict[str, torch.Tensor]) -> None:
        self.jobs.append((chunk, copy.deepcopy(weights)))

    def poll(self) -> dict[str, Any] | None:
        job = self.jobs.popleft()
        try:
            return self.collector.collect(*job)
        except Exception as e:
            raise CollectorFailed(f"the collector raised:\n{traceback.format_exc()}") from e

    def close(self) -> None:
        self.collector.close()


def _process_main(config: dict[str, Any], autoencoder_path: str | None, conn: Any) -> None:
    try:
        collector = Collector(LoopConfig.from_dict(config), autoencoder_path)
    except Exception:
        conn.send(("error", traceback.format_exc()))
        return
    conn.send(("ready", os.getpid()))
    try:
        while True:
            message = conn.recv()
            if message is None:
                break
            try:
                conn.send(("ok", collector.collect(*message)))
            except Exception:
                conn.send(("error", traceback.format_exc()))
    except (EOFError, BrokenPipeError):
        pass  # the learner is gone
    finally:
        collector.close()


class _ProcessHandle:
    def __init__(self, config: LoopConfig, autoencoder_path: str | None) -> None:
        ctx = mp.get_context("spawn")
        self.conn, child = ctx.Pipe()
        self.process = ctx.Process(target=_process_main, args=(config.to_dict(), autoencoder_path, child),
                                   daemon=True)
        self.process.start()
        child.close()
        self.pid = -1

    def ready(self) -> None:
        """Wait until the collector has started (its env made, its models loaded)."""
        try:
            kind, value = self._recv(timeout=600)
        except CollectorDied:
            self.close()  # reaps it: its exit code is known after
            raise CollectorDied(f"the collector process (pid {self.process.pid}) died before it started (exit code "
                                f"{self.process.exitcode}): {SPAWN_HINT}") from None
        if kind == "error":
            self.close()
            raise CollectorFailed(f"the collector could not start:\n{value}")
        self.pid = int(value)

    def _recv(self, timeout: float) -> tuple[str, Any]:
        try:
            if not self.conn.poll(timeout):
                raise CollectorDied(f"the collector process (pid {self.process.pid}) did not answer in {timeout} s")
            return self.conn.recv()
        except (EOFError, ConnectionResetError, BrokenPipeError) as e:
            raise CollectorDied(f"the collector process (pid {self.process.pid}) died (exit code "
                                f"{self.process.exitcode})") from e

    def start(self, chunk: int, weights: dict[str, torch.Tensor]) -> None:
        try:
            self.conn.send((chunk, {k: v.clone() for k, v in weights.items()}))
        except (BrokenPipeError, ConnectionResetError, OSError) as e:
            raise CollectorDied(f"the collector process (pid {self.process.pid}) died") from e

    def poll(self) -> dict[str, Any] | None:
        alive = self.process.is_alive()
        if not self.conn.poll(0):
            if alive:
                return None
            raise CollectorDied(f"the collector process (pid {self.process.pid}) died (exit code "
                                f"{self.process.exitcode})")
        kind, value = self._recv(timeout=0)
        if kind == "error":
            raise CollectorFailed(f"the collector raised:\n{value}")
        return value

    def close(self) -> None:
        try:
            self.conn.send(None)
        except (BrokenPipeError, ConnectionResetError, OSError):
            pass
        self.process.join(timeout=30)
        if self.process.is_alive():
            self.process.terminate()
            self.process.join(timeout=5)
        self.conn.close()


class _RayActor:
    """The collector as a Ray actor's state."""

    def __init__(self, config: dict[str, Any], autoencoder_path: str | None) -> None:
        torch.set_num_threads(1)
        self.collector = Collector(LoopConfig.from_dict(config), autoencoder_path)

    def pid(self) -> int:
        return os.getpid()

    def collect(self, chunk: int, weights: dict[str, torch.Tensor]) -> dict[str, Any]:
        return self.collector.collect(chunk, weights)


def _ray() -> Any:
    try:
        import ray
    except ImportError as e:
        raise RuntimeError("backend='ray' needs Ray: pip install 'grasp2vec-gym[ray]'") from e
    return ray


class _RayHandle:
    def __init__(self, config: LoopConfig, autoencoder_path: str | None) -> None:
        ray = self.ray = _ray()
        actor_class = ray.remote(num_cpus=1, max_restarts=0)(_RayActor)
        self.actor = actor_class.remote(config.to_dict(), autoencoder_path)
        self.refs: collections.deque[Any] = collections.deque()  # the actor runs its calls in order
        self.pid = -1

    def ready(self) -> None:
        """Wait until the actor has started (its env made, its models loaded)."""
        ray = self.ray
        try:
            self.pid = int(ray.get(self.actor.pid.remote()))
        except ray.exceptions.RayError as e:
            ray.kill(self.actor)
            raise CollectorFailed(f"the collector actor could not start: {e}") from None

    def start(self, chunk: int, weights: dict[str, torch.Tensor]) -> None:
        self.refs.append(self.actor.collect.remote(chunk, weights))

    def poll(self) -> dict[str, Any] | None:
        ray = self.ray
        ready, _ = ray.wait([self.refs[0]], timeout=0)
        if not ready:
            return None
        try:
            return ray.get(self.refs.popleft())
        except ray.exceptions.RayActorError as e:
            raise CollectorDied(f"the collector actor (pid {self.pid}) died: {e}") from None
        except ray.exceptions.RayTaskError as e:
            raise CollectorFailed(f"the collector raised: {e}") from None

    def close(self) -> None:
        try:
            self.ray.kill(self.actor)
        except Exception:  # noqa: S110 - already gone
            pass


_HANDLES: dict[str, Any] = {"inline": _InlineHandle, "local": _ProcessHandle, "ray": _RayHandle}


# -- the pool ------------------------------------------------------------------------------------------------
class CollectorPool:
    """``workers`` collectors and the chunks they work on.

    Args:
        config: the run.
        workers: collectors (at least 1).
        backend: ``"inline"``, ``"local"`` (spawned processes) or ``"ray"`` (actors).
        autoencoder_path: row 5's autoencoder, for every collector.
        ray_address: a running Ray cluster (``"auto"``, ``"ray://host:10001"``); None starts a local one of
            ``workers`` CPUs (``backend="ray"`` only).
        max_restarts: collectors that may die over the run before the pool gives up.

    The learner keeps :attr:`window` chunks submitted ahead of the one it learns from (two a collector: one being
    collected, one waiting in its mailbox, so that it never idles while the learner learns), so chunk
    ``k + window`` is collected with the weights learned up to chunk ``k``.
    """

    #: Chunks a collector holds at once: the one it collects and the next.
    depth = 2

    @classmethod
    def window_for(cls, workers: int) -> int:
        """The chunks submitted ahead of the one the learner learns from, with ``workers`` collectors."""
        return cls.depth * workers

    def __init__(self, config: LoopConfig, workers: int = 1, backend: str = "local",
                 autoencoder_path: str | None = None, ray_address: str | None = None, max_restarts: int = 3) -> None:
        if backend not in BACKENDS:
            raise ValueError(f"backend={backend!r}: expected one of {BACKENDS}")
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ValueError(f"workers={workers!r}: expected an integer >= 1")
        if ray_address is not None and backend != "ray":
            raise ValueError(f"ray_address={ray_address!r} goes with backend='ray', not {backend!r}")
        self.config, self.workers, self.backend = config, workers, backend
        self.autoencoder_path, self.max_restarts = autoencoder_path, max_restarts
        self.window = self.window_for(workers)
        self.restarts = 0
        self.lost_s = 0.0  # collection time lost to dead collectors
        self._started_ray = False
        if backend == "ray":
            ray = _ray()
            if not ray.is_initialized():
                if ray_address is None:
                    ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
                else:
                    ray.init(address=ray_address, log_to_driver=False)
                self._started_ray = True
        self.handles: list[Any] = []
        try:  # started together, then waited for: the collectors load their models in parallel
            self.handles = [_HANDLES[backend](config, autoencoder_path) for _ in range(workers)]
            for handle in self.handles:
                handle.ready()
        except BaseException:
            self.close()
            raise
        self.queue: collections.deque[Job] = collections.deque()
        # collector index -> its jobs, oldest (the one it collects) first, with the time each was handed over
        self.running: dict[int, collections.deque[tuple[Job, float]]] = {i: collections.deque()
                                                                            for i in range(workers)}
        self.done: dict[int, dict[str, Any]] = {}
        self.grasps = [0] * workers
        self.busy_s = [0.0] * workers

    def _new_handle(self) -> Any:
        handle = _HANDLES[self.backend](self.config, self.autoencoder_path)
        handle.ready()
        return handle

    @property
    def pids(self) -> list[int]:
        """The process id of each collector (Ray: on its node)."""
        return [h.pid for h in self.handles]

    def submit(self, chunk: int, weights: dict[str, torch.Tensor], updates: int) -> None:
        """Queue chunk ``chunk`` to be collected with ``weights`` (taken after ``updates`` learner updates)."""
        self.queue.append((chunk, weights, updates))
        self._dispatch()

    def _dispatch(self) -> None:
        while self.queue:
            i = min(self.running, key=lambda j: len(self.running[j]))  # the least loaded collector
            if len(self.running[i]) >= self.depth:
                return
            job = self.queue.popleft()
            try:
                self.handles[i].start(job[0], job[1])
            except CollectorDied as e:
                self.queue.appendleft(job)
                self._lose(i, e)
                continue
            self.running[i].append((job, time.perf_counter()))

    def _lose(self, i: int, why: CollectorDied) -> None:
        """Collector ``i`` died: its chunks go back to the queue (collected again, identically, from the same
        seeds and weights) and a new collector takes its place.
        """
        if self.running[i]:
            self.lost_s += time.perf_counter() - self.running[i][0][1]
        self.queue.extend(job for job, _ in self.running[i])
        self.queue = collections.deque(sorted(self.queue, key=lambda job: job[0]))
        self.running[i].clear()
        self.restarts += 1
        if self.restarts > self.max_restarts:
            raise RuntimeError(f"{self.restarts} collectors died in this run (max_restarts={self.max_restarts}); "
                               f"last: {why}")
        try:
            self.handles[i].close()
        except Exception:  # noqa: S110 - it is dead already
            pass
        self.handles[i] = self._new_handle()

    def result(self, chunk: int) -> dict[str, Any]:
        """Chunk ``chunk``'s message (records, wall_s, and the ``collector`` and ``weights_updates`` it was
        collected by and with), once it is there; replaces collectors that die on the way.
        """
        held = {job[0] for jobs in self.running.values() for job, _ in jobs}
        if chunk not in self.done and chunk not in held and chunk not in {job[0] for job in self.queue}:
            raise ValueError(f"chunk {chunk} was never submitted")
        while chunk not in self.done:
            self._dispatch()
            progressed = False
            for i, jobs in self.running.items():
                if not jobs:
                    continue
                try:
                    message = self.handles[i].poll()
                except CollectorDied as e:
                    self._lose(i, e)
                    progressed = True
                    break  # self.running changed
                if message is None:
                    continue
                job, _ = jobs.popleft()
                if jobs:  # the next one starts now
                    jobs[0] = (jobs[0][0], time.perf_counter())
                message = {**message, "collector": i, "weights_updates": job[2]}
                self.grasps[i] += len(message["records"])
                self.busy_s[i] += float(message["wall_s"])
                self.done[job[0]] = message
                progressed = True
            if not progressed and chunk not in self.done:
                time.sleep(0.02)
        return self.done.pop(chunk)

    def rates(self) -> list[float]:
        """Grasps per second of each collector slot, over the chunks it finished."""
        return [g / b if b > 0 else 0.0 for g, b in zip(self.grasps, self.busy_s, strict=True)]

    def close(self) -> None:
        """Stop the collectors (and the Ray cluster this pool started)."""
        for handle in self.handles:
            try:
                handle.close()
            except Exception:  # noqa: S110 - closing what may be dead
                pass
        self.handles = []
        if self._started_ray:
            _ray().shutdown()
            self._started_ray = False


__all__ = ["BACKENDS", "CollectorDied", "CollectorFailed", "CollectorPool"]
