"""Algorithm 1's loop: collectors beside one learner, in chunks, resumable, with early stopping.

Work goes in chunks of ``bins_per_chunk`` bins: with one collector, it collects chunk ``k`` with the weights the
learner had after chunk ``k - 2`` while the learner trains on chunks up to ``k - 1`` (a policy lag of one chunk;
:class:`~g2v_sb3.instance.algorithm1.pool.CollectorPool` generalises it to K collectors). The schedule depends on
counts, never on timing, so a run is reproducible; each chunk's grasps are written to disk as it arrives and the
learner's state after it, so a killed run resumes to the same result.

:func:`run_loop` reads top to bottom: :func:`_resume` (or a fresh start), then per chunk :func:`_learn_chunk`
(store the grasps, train, hand the collector new weights), every ``validate_every`` chunks :func:`_validate`, and
at the end :func:`_finish` (the best checkpoint on both splits).
"""

from __future__ import annotations

import collections
import dataclasses
import json
import multiprocessing as mp
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from g2v_sb3.instance.algorithm1.config import VALIDATION_WORKER, LoopConfig, make_env
from g2v_sb3.instance.algorithm1.evaluation import evaluate, evaluate_file, success_rate
from g2v_sb3.instance.algorithm1.learner import Diverged, Learner, TupleStore
from g2v_sb3.instance.algorithm1.pool import BACKENDS, CollectorPool
from g2v_sb3.representation.embedding import Grasp2Vec
from g2v_sb3.runfiles import FolderLock, RunFileError, load_checkpoint, read_json

#: The weights (and the learner's update count then) of each submitted chunk not yet learned.
Inflight = collections.deque[tuple[dict[str, torch.Tensor], int]]


@dataclass
class LoopState:
    """What a run has done, saved after each chunk."""

    chunk: int = 0
    curve: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    best: dict[str, Any] | None = None
    collect_s: float = 0.0
    learn_s: float = 0.0
    validate_s: float = 0.0
    grasps: int = 0
    sources: dict[str, list[int]] = dataclasses.field(default_factory=dict)
    lag_sum: int = 0  # policy lag (learner updates) summed over the chunks learned, and their count
    lag_n: int = 0
    collector_rates: list[float] = dataclasses.field(default_factory=list)
    restarts: int = 0
    wall_s: float = 0.0  # the loop's wall time (collection, learning and validation together)


def _atomic_save(obj: Any, path: Path) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def _chunk_path(out: Path, chunk: int) -> Path:
    return out / "chunks" / f"chunk_{chunk:04d}.pt"


def check_run_folder(out: Path, config: LoopConfig) -> None:
    """Raise if ``out`` holds a run made with other settings (naming every one that differs), or settings that
    cannot be read (naming the file).
    """
    path = out / "config.json"
    if not path.exists():
        return
    raw = read_json(path, "run's settings")
    try:
        LoopConfig.from_dict(raw)
        saved = LoopConfig.with_defaults(raw)
    except (ValueError, TypeError) as e:
        raise RunFileError(f"{path}: not the settings of an Algorithm 1 run ({e}); delete the folder, or use "
                           "another") from None
    mine = config.to_dict()
    diffs = [f"{key}={saved.get(key)!r}, not {mine.get(key)!r}" for key in sorted(set(saved) | set(mine))
             if saved.get(key) != mine.get(key)]
    if diffs:
        raise RunFileError(f"{out} holds a run made with other settings ({'; '.join(diffs)}): use another folder, "
                           "delete it, or rerun with the same settings")


def run_loop(config: LoopConfig, out: str | Path, workers: int = 1, stop_after_chunks: int | None = None,
             autoencoder_path: str | Path | None = None,
             log: Callable[[str], None] | None = print, backend: str = "local",
             ray_address: str | None = None) -> dict[str, Any]:
    """Train one run with Algorithm 1 and evaluate its best checkpoint (resuming what ``out`` holds).

    Args:
        config: the run's settings and budget.
        out: the run's folder (config, chunks, state, checkpoints, result).
        workers: collectors beside the learner (:class:`~g2v_sb3.instance.algorithm1.pool.CollectorPool`); the
            final evaluation's two splits then run in two processes. 0: one collector, run in this process, like
            ``workers=1, backend="inline"`` (the same results as ``workers=1``).
        stop_after_chunks: stop after this many chunks of this call (a kill, for tests); returns the partial state.
        autoencoder_path: the ``es_model="autoencoder"`` checkpoint
            (:func:`~g2v_sb3.instance.algorithm1.labels.train_es_autoencoder`).
        log: progress lines go here (None: quiet).
        backend: ``"local"`` (spawned processes), ``"ray"`` (actors) or ``"inline"``. The result depends on
            ``workers`` (each collector keeps two chunks in flight: chunk ``k + 2 * workers`` is collected with
            the weights learned up to chunk ``k``), never on the backend, on timing or on restarts.
        ray_address: a running Ray cluster to join (``backend="ray"``); None starts a local one.

    Returns:
        The run's result (also ``out/result.json``).

    Raises:
        ValueError: a bad ``workers`` or ``backend``;
            :class:`~g2v_sb3.runfiles.RunFileError`: ``out`` holding a run with other settings, a file of the run
            that cannot be read (named), or ``out`` locked by another process
            (:class:`~g2v_sb3.runfiles.FolderBusy`);
            :class:`~g2v_sb3.instance.algorithm1.learner.Diverged`: the critic's loss or weights stopped being
            finite (the run stops; ``out`` keeps its state after the last good chunk).
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 0:
        raise ValueError(f"workers={workers!r}: expected an integer >= 0")
    if backend not in BACKENDS:
        raise ValueError(f"backend={backend!r}: expected one of {BACKENDS}")
    n_collectors, backend = (1, "inline") if workers == 0 else (workers, backend)
    window = CollectorPool.window_for(n_collectors)
    torch.set_num_threads(1)
    out = Path(out)
    with FolderLock(out, "run_loop"):  # one process writes a run's folder (its .tmp names, its state)
        return _run_locked(config, out, workers, n_collectors, backend, window, stop_after_chunks, autoencoder_path,
                           log, ray_address)


def _run_locked(config: LoopConfig, out: Path, workers: int, n_collectors: int, backend: str, window: int,
                stop_after_chunks: int | None, autoencoder_path: str | Path | None,
                log: Callable[[str], None] | None, ray_address: str | None) -> dict[str, Any]:
    """:func:`run_loop` in its locked folder."""
    check_run_folder(out, config)
    if (out / "result.json").exists():
        return read_json(out / "result.json", "run's result")
    (out / "chunks").mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps(config.to_dict(), indent=1))
    say = log or (lambda _: None)
    g2v = Grasp2Vec.pretrained(name=config.embedding)
    learner = Learner(config, g2v)

    @torch.no_grad()
    def encode(images: np.ndarray) -> np.ndarray:
        return np.concatenate([g2v.scene_spatial(images[i:i + 64]).numpy().astype(np.float16)
                               for i in range(0, len(images), 64)])

    store = TupleStore(config, encode)
    state, inflight = _resume(out, config, learner, store, window, n_collectors, say)
    pool: Any = None
    val_env: gym.Env | None = None
    done_here = 0
    try:
        if state.chunk < config.n_chunks:
            pool = CollectorPool(config, n_collectors, backend,
                                 None if autoencoder_path is None else str(autoencoder_path), ray_address)
            for c, (w, u) in enumerate(inflight):
                pool.submit(state.chunk + c, w, u)
        mark = time.perf_counter()  # the loop's wall time, after the collectors' start
        for k in range(state.chunk, config.n_chunks):
            try:
                line, loss = _learn_chunk(k, out, config, pool, learner, store, state, inflight, window)
            except Diverged as e:
                kept = (f"{out / 'state.pt'} keeps the state after chunk {state.chunk}" if state.chunk else
                        "no chunk was learned")
                raise Diverged(f"{config.name}: chunk {k + 1} of {config.n_chunks}: {e}. The run stopped: {kept}"
                               f"{', best.pt the best critic validated' if state.best else ''}; rerun it in "
                               "another folder with a lower rate") from None
            if (k + 1) % config.validate_every == 0 or k + 1 == config.n_chunks:
                if val_env is None:
                    val_env = make_env("train", config)
                line += _validate(k, out, config, learner, state, val_env, loss)
            state.chunk = k + 1
            now = time.perf_counter()
            state.wall_s += now - mark
            mark = now
            line += f"; the loop {state.grasps / max(state.wall_s, 1e-9):.2f} grasps/s"
            _atomic_save({"critic": learner.critic.state_dict(), "optimizer": learner.optimizer.state_dict(),
                          "rng": learner.rng.bit_generator.state, "n_updates": learner.n_updates,
                          "state": dataclasses.asdict(state), "window": window, "inflight": list(inflight)},
                         out / "state.pt")
            say(line)
            done_here += 1
            if stop_after_chunks is not None and done_here >= stop_after_chunks and state.chunk < config.n_chunks:
                _pool_figures(state, pool)
                return {"partial": True, "chunk": state.chunk, "state": dataclasses.asdict(state)}
        _pool_figures(state, pool)
    finally:
        if pool is not None:
            pool.close()
        if val_env is not None:
            val_env.close()
    return _finish(config, out, state, store, learner, workers, say)


def _resume(out: Path, config: LoopConfig, learner: Learner, store: TupleStore, window: int, n_collectors: int,
            say: Callable[[str], None]) -> tuple[LoopState, Inflight]:
    """The run's state from ``out/state.pt`` (the learner, the store and the chunks in flight restored), or a
    fresh state with the first ``window`` chunks to collect with the initial weights.
    """
    inflight: Inflight = collections.deque()
    state_path = out / "state.pt"
    if not state_path.exists():
        for _ in range(min(window, config.n_chunks)):
            inflight.append((learner.weights(), 0))
        return LoopState(), inflight
    saved = load_checkpoint(state_path, "run's state (state.pt)")
    try:
        learner.critic.load_state_dict(saved["critic"])
        learner.optimizer.load_state_dict(saved["optimizer"])
        learner.rng.bit_generator.state = saved["rng"]
        learner.n_updates = saved["n_updates"]
        state = LoopState(**saved["state"])
    except (KeyError, TypeError, ValueError, RuntimeError) as e:
        raise RunFileError(f"{state_path}: not the state of this run ({type(e).__name__}: {e}); delete the "
                           "folder to start again, or use another") from None
    if "inflight" in saved:
        if saved["window"] != window:
            was = saved["window"] // CollectorPool.depth
            raise ValueError(f"{out} was run with {was} collector(s) (a window of {saved['window']} chunks), not "
                             f"{n_collectors}: resume it with workers={was} (the count sets which weights each "
                             "chunk is collected with)")
        inflight.extend((w, u) for w, u in saved["inflight"])
    else:  # a run saved before the pool: one collector, the next chunk's weights in "previous"
        if window != 2:
            raise ValueError(f"{out} was run with 1 collector, not {n_collectors}: resume it with workers=1")
        inflight.append((saved["previous"], -1))
        if state.chunk + 1 < config.n_chunks:
            inflight.append((learner.weights(), learner.n_updates))
    for k in range(state.chunk):
        chunk = load_checkpoint(_chunk_path(out, k), f"chunk {k}'s grasps")
        if not isinstance(chunk, dict) or "records" not in chunk:
            raise RunFileError(f"{_chunk_path(out, k)}: not a chunk of grasps (no 'records'); delete the folder to "
                               "start again, or use another")
        store.add_chunk(chunk["records"])
    say(f"{config.name}: resumed after chunk {state.chunk} of {config.n_chunks}")
    return state, inflight


def _learn_chunk(k: int, out: Path, config: LoopConfig, pool: CollectorPool, learner: Learner, store: TupleStore,
                 state: LoopState, inflight: Inflight, window: int) -> tuple[str, float | None]:
    """Chunk ``k``: take its grasps from the pool (saved as they arrive), train on the store, send the collector
    chunk ``k + window`` with the weights now; returns the progress line and the chunk's mean loss (None: no
    step, the store is smaller than a batch).
    """
    message = pool.result(k)
    inflight.popleft()
    records = message["records"]
    _atomic_save(message, _chunk_path(out, k))
    store.add_chunk(records)
    state.collect_s += message["wall_s"]
    state.grasps += len(records)
    for r in records:
        state.sources.setdefault(r["source"], [0, 0])
        state.sources[r["source"]][0] += 1
        state.sources[r["source"]][1] += int(r["grasped"])
    lag = learner.n_updates - message["weights_updates"] if message["weights_updates"] >= 0 else 0
    state.lag_sum += lag
    state.lag_n += 1
    t0 = time.perf_counter()
    losses: list[float] = []
    final = ""
    if len(store.tuples) >= config.batch_size and config.refits_after(k):  # a fresh critic over the whole store
        # The minibatch generator as the refit starts (``benchmarks/table2_eval.py refit --rng-state`` replays it)
        _atomic_save({"rng": learner.rng.bit_generator.state, "n_updates": learner.n_updates,
                      "tuples": len(store.tuples)}, out / "refit_rng.pt")
        losses = learner.refit(store)
        final = f" (the last {config.refit_steps}: a fresh critic's, over the whole store)"
    elif len(store.tuples) >= config.batch_size:
        for group in learner.optimizer.param_groups:
            group["lr"] = config.learning_rate(k)
        losses = [learner.step(store) for _ in range(int(round(config.steps_per_grasp * len(records))))]
    learner.check_finite()  # before these weights are handed to a collector, validated or saved
    state.learn_s += time.perf_counter() - t0
    if k + window < config.n_chunks:
        inflight.append((learner.weights(), learner.n_updates))
        pool.submit(k + window, *inflight[-1])
    rates = ", ".join(f"{r:.1f}" for r in pool.rates())
    line = (f"{config.name}: chunk {k + 1}/{config.n_chunks}, {state.grasps} grasps, "
            f"{learner.n_updates} updates{final} ({learner.n_updates / max(state.learn_s, 1e-9):.1f}/s), "
            f"loss {np.mean(losses) if losses else float('nan'):.3f}; collector {message['collector']}, "
            f"policy lag {lag} updates; grasps/s by collector {rates}"
            + (f", {pool.restarts} replaced" if pool.restarts else ""))
    return line, float(np.mean(losses)) if losses else None


def _validate(k: int, out: Path, config: LoopConfig, learner: Learner, state: LoopState, env: gym.Env,
              loss: float | None) -> str:
    """Score the critic after chunk ``k`` on fresh seen-object bins; keep it as ``best.pt`` if it is the best so
    far (early stopping), or, with ``config.refit_steps``, if it is the last chunk's (the refitted critic is the
    run's policy). Returns the progress line's tail.
    """
    t0 = time.perf_counter()
    trials = evaluate(learner.policy(), env, config.val_trials, config.seed, VALIDATION_WORKER,
                      config.goals_per_eval_bin)
    p, se = success_rate(trials)
    state.validate_s += time.perf_counter() - t0
    point: dict[str, Any] = {"chunk": k + 1, "bins": min((k + 1) * config.bins_per_chunk, config.bins),
                             "grasps": state.grasps, "updates": learner.n_updates, "val_success": p, "val_se": se,
                             "loss": loss}
    state.curve.append(point)
    if state.best is None or p > state.best["val_success"] or config.refits_after(k):
        state.best = point
        learner.policy().save(out / "best.pt", meta={"name": config.name, **point})
    return f", validation {100 * p:.1f} +- {100 * se:.1f} % (best {100 * state.best['val_success']:.1f})"


def _pool_figures(state: LoopState, pool: Any) -> None:
    """The collectors' rates and replacements of this call, into ``state``."""
    if pool is not None:
        state.collector_rates = pool.rates()
        state.restarts += pool.restarts
        pool.restarts = 0


def _finish(config: LoopConfig, out: Path, state: LoopState, store: TupleStore, learner: Learner, workers: int,
            say: Callable[[str], None]) -> dict[str, Any]:
    """Evaluate the best checkpoint on both splits (and the composite goals, with ``config.composite``); write
    the trials and ``result.json``.
    """
    assert state.best is not None  # noqa: S101 - the last chunk always validates
    load_checkpoint(out / "best.pt", "run's best critic (best.pt)")  # a damaged file named here, not in a worker
    say(f"{config.name}: evaluating the best checkpoint (chunk {state.best['chunk']}) on "
        f"{config.eval_trials} trials a split")
    t0 = time.perf_counter()
    jobs = [(str(out / "best.pt"), config.to_dict(), split, config.eval_trials, composite)
            for composite in ((False, True) if config.composite else (False,)) for split in ("train", "test")]
    results = _map(evaluate_file, jobs, workers)
    eval_s = time.perf_counter() - t0
    result: dict[str, Any] = {
        "name": config.name, "labels": config.labels.name, "conditioning": config.conditioning,
        "scene": config.scene, "config": config.to_dict(), "curve": state.curve,
        "best": state.best, "grasps": state.grasps, "updates": learner.n_updates,
        "tuples": len(store.tuples), "label_counts": store.label_counts,
        "label_quality": store.label_quality(),
        "sources": {k: {"grasps": v[0], "held_something": v[1]} for k, v in state.sources.items()},
        "rates": {"collector_grasps_per_s": state.grasps / max(state.collect_s, 1e-9),
                  "learner_updates_per_s": learner.n_updates / max(state.learn_s, 1e-9),
                  "grasps_per_s": state.grasps / max(state.wall_s, 1e-9),
                  "collectors": max(workers, 1), "collector_grasps_per_s_each": state.collector_rates,
                  "collectors_replaced": state.restarts,
                  "policy_lag_updates": state.lag_sum / max(state.lag_n, 1),
                  "collect_s": state.collect_s, "learn_s": state.learn_s, "wall_s": state.wall_s,
                  "validate_s": state.validate_s, "eval_s": eval_s},
    }
    for (_, _, split, _, composite), trials in zip(jobs, results, strict=True):
        p, se = success_rate(trials)
        name = ("composite_" if composite else "") + ("seen" if split == "train" else "unseen")
        result[name] = {"success": p, "se": se, "n": len(trials)}
        (out / f"trials_{name}.json").write_text(json.dumps(trials))
    say(f"{config.name}: seen {100 * result['seen']['success']:.1f} +- {100 * result['seen']['se']:.1f} %, "
        f"unseen {100 * result['unseen']['success']:.1f} +- {100 * result['unseen']['se']:.1f} %")
    tmp = out / "result.json.tmp"
    tmp.write_text(json.dumps(result, indent=1))
    os.replace(tmp, out / "result.json")
    return result


def _map(fn: Callable[[Any], Any], jobs: Sequence[Any], workers: int) -> list[Any]:
    if workers < 1 or len(jobs) == 1:
        return [fn(j) for j in jobs]
    with mp.get_context("spawn").Pool(min(2, len(jobs))) as pool:
        return pool.map(fn, jobs, chunksize=1)


__all__ = ["LoopState", "check_run_folder", "run_loop"]
