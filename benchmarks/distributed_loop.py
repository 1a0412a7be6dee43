"""Algorithm 1's loop with 0, 1 and 2 collectors beside one learner: grasps/s, learner updates/s, policy lag.

The baseline is the single-process loop (``workers=0``: collect a chunk, then learn from it), run in the same
invocation on the same budget. Each variant runs a short row-8 loop (``--bins`` bins, two a chunk) and stops
before validation, so the figures are the loop's alone: grasps/s over the loop's wall time, the learner's
updates/s over its learning time, each collector's grasps/s over its busy time, and the policy lag (learner
updates between the weights a chunk was collected with and the learner's when it learns from it). The scaling it
predicts for K collectors: ``min(K * collector rate, learner updates/s / updates per grasp)``.

Usage:
    python benchmarks/distributed_loop.py                        # inline, local x1, local x2 (~5 min)
    python benchmarks/distributed_loop.py --variants inline,local:1,local:2,ray:2

Writes ``benchmarks/results/distributed_loop.json``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import torch

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.ablation_rows import row  # noqa: E402
from benchmarks.common import parent_parser, write_results  # noqa: E402
from g2v_sb3.instance.algorithm1 import LoopConfig, run_loop  # noqa: E402


def measure(backend: str, workers: int, config: LoopConfig) -> dict[str, Any]:
    """One variant's figures (``workers=0``: the single-process loop)."""
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        partial = run_loop(config, Path(tmp) / "row", workers=workers, backend=backend,
                           stop_after_chunks=config.n_chunks - 1, log=None)
        total_s = time.perf_counter() - t0
        saved = torch.load(Path(tmp) / "row" / "state.pt", weights_only=False)
    state = partial["state"]
    return {"backend": "inline (one process)" if workers == 0 else backend, "collectors": max(workers, 1),
            "grasps": state["grasps"], "updates": saved["n_updates"],
            "grasps_per_s": state["grasps"] / state["wall_s"],
            "learner_updates_per_s": saved["n_updates"] / max(state["learn_s"], 1e-9),
            "collector_grasps_per_s_each": state["collector_rates"],
            "policy_lag_updates": state["lag_sum"] / max(state["lag_n"], 1),
            "loop_s": state["wall_s"], "with_start_s": total_s}


def predicted(run: dict[str, Any], rate: float, steps_per_grasp: float) -> float:
    """The loop's grasps/s from its parts: one process alternates collecting and learning (``1 / (1 / rate +
    steps / updates_per_s)``); collectors beside the learner give ``min(K * rate, updates_per_s / steps)``.
    """
    collect_s = 1.0 / rate if rate > 0 else float("inf")  # seconds a grasp
    learn_s = steps_per_grasp / run["learner_updates_per_s"] if run["learner_updates_per_s"] > 0 else 0.0
    if run["backend"].startswith("inline"):
        return 1.0 / (collect_s + learn_s)
    return 1.0 / max(collect_s / run["collectors"], learn_s)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Measure the variants, print them and write the JSON."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], parents=[parent_parser(seed=0)])
    p.add_argument("--bins", type=int, default=24, help="bins a variant (two a chunk; the last chunk is not run)")
    p.add_argument("--instance-grasps", type=int, default=10, help="instance-phase grasps a bin (the cpu preset's)")
    p.add_argument("--variants", default="inline,local:1,local:2",
                   help="comma-separated: inline (one process), local:K (K processes), ray:K (K actors)")
    args = p.parse_args(argv)
    variants = []
    for v in args.variants.split(","):
        backend, _, k = v.strip().partition(":")
        if backend not in ("inline", "local", "ray") or (backend != "inline" and not k.isdigit()):
            p.error(f"--variants: {v!r}: expected inline, local:K or ray:K")
        variants.append((backend, 0 if backend == "inline" else int(k)))
    if args.bins < 6:
        p.error(f"--bins {args.bins}: expected at least 6 (3 chunks)")
    torch.set_num_threads(1)
    config = LoopConfig(**row("8").settings(), seed=args.seed, bins=args.bins, bins_per_chunk=2,
                        validate_every=10**6, instance_grasps=args.instance_grasps)
    runs = []
    for backend, workers in variants:
        r = measure("local" if backend == "inline" else backend, workers, config)
        runs.append(r)
        print(f"{r['backend']} x{r['collectors']}: {r['grasps_per_s']:.2f} grasps/s, "
              f"{r['learner_updates_per_s']:.1f} updates/s, collectors "
              f"{', '.join(f'{x:.2f}' for x in r['collector_grasps_per_s_each'])} grasps/s, "
              f"policy lag {r['policy_lag_updates']:.0f} updates", flush=True)
    base = next((r for r in runs if r["backend"].startswith("inline")), None)
    for r in runs:
        r["ratio_over_one_process"] = r["grasps_per_s"] / base["grasps_per_s"] if base else None
        rate = sum(r["collector_grasps_per_s_each"]) / max(len(r["collector_grasps_per_s_each"]), 1)
        r["predicted_grasps_per_s"] = predicted(r, rate, config.steps_per_grasp)
    data = {"config": config.to_dict(), "runs": runs,
            "note": "grasps/s over the loop's wall time (collection, learning; no validation), the single-process "
                    "loop measured in the same invocation; predicted: see predicted()"}
    write_results("distributed_loop", data, args.results)
    return data


if __name__ == "__main__":
    main()
