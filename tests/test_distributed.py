"""Algorithm 1 with several collectors (``g2v_sb3.instance.algorithm1.pool``): processes and Ray actors collect what the
inline reference does, the learner's store gets every chunk with the right labels, the policy the collectors use
moves as the learner trains, and a killed collector is replaced without changing the result.
"""

from __future__ import annotations

import os
import signal
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from g2v_sb3.instance.algorithm1 import LoopConfig, TupleStore, make_critic, run_loop
from g2v_sb3.instance.algorithm1.pool import CollectorFailed, CollectorPool
from g2v_sb3.reward.labels import LabelScheme

TINY = {"bins": 6, "bins_per_chunk": 1, "goal_tries": 3, "n_goals": 2, "instance_grasps": 3, "steps_per_grasp": 1.0,
        "batch_size": 4, "validate_every": 6, "val_trials": 2, "eval_trials": 2, "goals_per_eval_bin": 2,
        "cem": (16, 4, 2)}
CONFIG = LoopConfig(conditioning="embedding", labels=LabelScheme(pl=True), **TINY)  # PL, phi_o(g)
#: Runs stop after 5 of their 6 chunks (before the validation and the evaluation): chunk 4 is the first that
#: two collectors collect with learned weights.
CHUNKS = 5


def _same_records(a: list[dict[str, Any]], b: list[dict[str, Any]]) -> bool:
    if len(a) != len(b):
        return False
    for x, y in zip(a, b, strict=True):
        if set(x) != set(y):
            return False
        for key in x:
            u, v = x[key], y[key]
            if isinstance(u, np.ndarray) or isinstance(v, np.ndarray):
                if not np.array_equal(np.asarray(u), np.asarray(v)):
                    return False
            elif u != v:
                return False
    return True


def _chunks(out: Path) -> list[dict[str, Any]]:
    return [torch.load(p, weights_only=False) for p in sorted((out / "chunks").glob("chunk_*.pt"))]


@pytest.fixture(scope="module")
def inline_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The reference: two collectors' schedule (a window of 4 chunks), all run in this process, killed after two
    chunks and resumed (a resume with another collector count is refused).
    """
    out = tmp_path_factory.mktemp("inline") / "row"
    run_loop(CONFIG, out, workers=2, backend="inline", stop_after_chunks=2, log=None)
    with pytest.raises(ValueError, match="resume it with workers=2"):
        run_loop(CONFIG, out, workers=1, backend="inline", log=None)
    run_loop(CONFIG, out, workers=2, backend="inline", stop_after_chunks=CHUNKS - 2, log=None)
    return out


@pytest.fixture(scope="module")
def weights() -> dict[str, torch.Tensor]:
    return make_critic(CONFIG).state_dict()


def _assert_same_run(out: Path, reference: Path) -> None:
    mine, theirs = torch.load(out / "state.pt", weights_only=False), torch.load(reference / "state.pt",
                                                                                weights_only=False)
    assert all(torch.equal(mine["critic"][k], theirs["critic"][k]) for k in theirs["critic"]), \
        "the learner's weights differ from the inline run's"
    for a, b in zip(_chunks(out), _chunks(reference), strict=True):
        assert _same_records(a["records"], b["records"])
        assert a["weights_updates"] == b["weights_updates"]


@pytest.mark.parametrize("backend", ["local", "ray"])
def test_two_collectors_give_the_inline_result_and_use_newer_policies(backend: str, inline_run: Path,
                                                                      tmp_path: Path) -> None:
    if backend == "ray":
        pytest.importorskip("ray", reason="the Ray backend is an optional extra")
    out = tmp_path / "row"
    # Ray: the pool starts a local cluster of two CPUs (two actors) and stops it at the end.
    partial = run_loop(CONFIG, out, workers=2, backend=backend, stop_after_chunks=CHUNKS, log=None)
    _assert_same_run(out, inline_run)
    chunks = _chunks(out)
    assert {c["collector"] for c in chunks} == {0, 1}, "grasps arrive from both collectors"
    # Chunks 0-3 are collected with the first weights; chunk k + 4 with those learned up to chunk k.
    updates = [c["weights_updates"] for c in chunks]
    saved = torch.load(out / "state.pt", weights_only=False)
    assert updates[:4] == [0, 0, 0, 0] and 0 < updates[4] < saved["n_updates"]
    state = partial["state"]
    assert len(state["collector_rates"]) == 2 and min(state["collector_rates"]) > 0
    assert state["lag_sum"] > 0 and state["lag_n"] == CHUNKS
    # The learner's store holds every grasp of both collectors, labelled as Algorithm 1 says.
    store = TupleStore(CONFIG, lambda images: images)
    for c in chunks:
        store.add_chunk(c["records"])
    assert store.n_grasps == state["grasps"] == sum(len(c["records"]) for c in chunks)
    records = [r for c in chunks for r in c["records"]]
    # PL: each outcome is a positive for itself; a failure is a negative for its goal (when it had one).
    assert store.label_counts["positive"] == sum(r["grasped"] for r in records)
    assert store.label_counts["zero"] == sum(not r["grasped"] and r["goal"] >= 0 for r in records)


def test_a_killed_collector_process_is_replaced_and_its_chunk_collected_again(weights) -> None:
    reference = CollectorPool(CONFIG, workers=1, backend="inline")
    try:
        for k in range(3):
            reference.submit(k, weights, 0)
        expected = [reference.result(k)["records"] for k in range(3)]
    finally:
        reference.close()
    pool = CollectorPool(CONFIG, workers=2, backend="local")
    try:
        for k in range(3):
            pool.submit(k, weights, 0)
        os.kill(pool.pids[0], signal.SIGKILL)  # chunk 0's collector, mid-chunk
        got = [pool.result(k) for k in range(3)]
        assert pool.restarts == 1 and pool.lost_s > 0
        assert all(_same_records(g["records"], e) for g, e in zip(got, expected, strict=True))
    finally:
        pool.close()


def test_a_collector_that_raises_stops_the_run_with_its_reason() -> None:
    with pytest.raises(CollectorFailed, match="autoencoder_path"):
        CollectorPool(LoopConfig(conditioning="image", es_model="autoencoder", **TINY), workers=1,
                      backend="local")
    with pytest.raises(ValueError, match="backend='gpu'"):
        CollectorPool(CONFIG, backend="gpu")
    with pytest.raises(ValueError, match="workers=0"):
        CollectorPool(CONFIG, workers=0)


def test_two_ray_actors_collect_what_the_inline_collector_does_and_a_killed_one_is_replaced(
        inline_run: Path, weights) -> None:
    ray = pytest.importorskip("ray", reason="the Ray backend is an optional extra")
    ray.init(num_cpus=3, include_dashboard=False, log_to_driver=False)  # two actors and a replacement
    pool = None
    try:
        pool = CollectorPool(CONFIG, workers=2, backend="ray")
        for k in range(3):
            pool.submit(k, weights, 0)
        ray.kill(pool.handles[0].actor)  # chunk 0's actor, mid-chunk
        got = [pool.result(k) for k in range(3)]
        assert pool.restarts == 1
        assert {g["collector"] for g in got} == {0, 1}, "grasps arrive from both actors"
        # The same grasps as the inline run's first chunks (collected there with the same first weights).
        for g, c in zip(got, _chunks(inline_run)[:3], strict=True):
            assert _same_records(g["records"], c["records"])
    finally:
        if pool is not None:
            pool.close()
        ray.shutdown()
