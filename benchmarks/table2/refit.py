"""Refit a finished Algorithm 1 run's critic with other refit settings, on its own grasps, and evaluate it.

Is a row's refit (``LoopConfig.refit_steps``, ``refit_lr``) the limit at its store's size? This rebuilds the run's
store from its chunks (``RUN/chunks/chunk_*.pt``, exactly as a resumed run does), trains a fresh critic over it
with ``--steps`` (and ``--lr``), and runs Table 2's evaluation (the same bins and goals, 300 trials a split),
paired trial by trial with the row's cached trials. Writes ``refit_run.json`` beside the row's table.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks import common
from benchmarks.table2 import BadArgument
from benchmarks.table2.pairing import SPLITS, paired, paired_line


def _overrides(items: list[str]) -> dict[str, Any]:
    """``KEY=VALUE`` settings of the refit (VALUE as JSON, else a bare string such as ``precision=bfloat16``)."""
    from g2v_sb3.instance.algorithm1 import LoopConfig

    overrides: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or key not in {f.name for f in dataclasses.fields(LoopConfig)}:
            raise BadArgument(f"--set {item!r}: expected KEY=VALUE with KEY a LoopConfig setting")
        try:
            overrides[key] = json.loads(value)
        except json.JSONDecodeError:
            overrides[key] = value
    return overrides


def refit(args: argparse.Namespace) -> dict[str, Any]:
    """Rebuild, refit, evaluate, pair, print and write (``args.out``); returns the entry."""
    import torch

    from g2v_sb3.instance.algorithm1 import LoopConfig
    from g2v_sb3.instance.algorithm1.evaluation import evaluate_file
    from g2v_sb3.instance.algorithm1.learner import Learner, TupleStore
    from g2v_sb3.representation.embedding import Grasp2Vec

    chunks = sorted((args.run / "chunks").glob("chunk_*.pt"))
    if not (args.run / "config.json").exists() or not chunks:
        raise BadArgument(f"{args.run}: expected a run folder with config.json and chunks/chunk_*.pt")
    if args.steps < 1:
        raise BadArgument(f"--steps {args.steps}: expected >= 1")
    if args.trials < 2:  # the paired difference needs two trials, and would fail only after the refit
        raise BadArgument(f"--trials {args.trials}: expected >= 2 (trials are paired with the row's)")
    config = LoopConfig.from_dict(json.loads((args.run / "config.json").read_text()))
    overrides = _overrides(args.set)
    config = dataclasses.replace(config, refit_steps=args.steps, refit_lr=args.lr or config.refit_lr,
                                 refit_threads=args.threads, **overrides)
    if len(chunks) != config.n_chunks:
        raise BadArgument(f"{args.run}: {len(chunks)} chunks of {config.n_chunks}: expected a finished run")
    torch.set_num_threads(args.threads)
    g2v = Grasp2Vec.pretrained(name=config.embedding)

    @torch.no_grad()
    def encode(images: np.ndarray) -> np.ndarray:
        return np.concatenate([g2v.scene_spatial(images[i:i + 64]).numpy().astype(np.float16)
                               for i in range(0, len(images), 64)])

    store = TupleStore(config, encode)
    for path in chunks:
        store.add_chunk(torch.load(path, map_location="cpu", weights_only=False)["records"])
    learner = Learner(config, g2v)
    if args.rng_state is not None:
        learner.rng.bit_generator.state = torch.load(args.rng_state, map_location="cpu", weights_only=False)["rng"]
    elif args.sample_seed:
        learner.rng = np.random.default_rng(np.random.SeedSequence(config.seed, spawn_key=(11, args.sample_seed)))
    t0 = time.perf_counter()
    losses = learner.refit(store)
    refit_s = time.perf_counter() - t0
    print(f"refit {args.steps} steps over {len(store.tuples)} tuples in {refit_s:.0f} s, mean loss "
          f"{np.mean(losses):.3f}, last 100 {np.mean(losses[-100:]):.3f}", flush=True)
    torch.set_num_threads(1)
    entry: dict[str, Any] = {"run": common.repo_relative(args.run), "row": common.repo_relative(args.row),
                             "steps": args.steps, "sample_seed": args.sample_seed,
                             "rng_state": None if args.rng_state is None else common.repo_relative(args.rng_state),
                             "lr": config.refit_lr, "settings": overrides, "threads": args.threads,
                             "tuples": len(store.tuples), "refit_s": refit_s,
                             "mean_loss": float(np.mean(losses)), "last_loss": float(np.mean(losses[-100:])),
                             "date": time.strftime("%Y-%m-%d")}
    tag = "".join(f"_{k}{v}" for k, v in sorted(overrides.items())) + ("" if args.threads == 2 else f"_t{args.threads}")
    # named by the run's table too: two tables hold a row_6u (the ~10k table and its rerun)
    kept = (args.out.parent / args.out.stem
            / f"{args.run.parent.name}_{args.run.name}_{args.steps}_{args.sample_seed}{tag}")
    kept.mkdir(parents=True, exist_ok=True)
    meta = {"name": f"{config.name}, refitted {args.steps} steps", "refit_steps": args.steps,
            "sample_seed": args.sample_seed, "grasps": store.n_grasps, "tuples": len(store.tuples)}
    with tempfile.TemporaryDirectory() as tmp:
        path = learner.policy().save(args.save or Path(tmp) / "policy.pt", meta=meta)
        for name, split in SPLITS.items():
            trials = evaluate_file((str(path), config.to_dict(), split, args.trials, False))
            (kept / f"trials_{name}.json").write_text(json.dumps(trials))
            own = json.loads(_wait_for(args.row / f"trials_{name}.json", args.wait_row).read_text())
            entry[name] = paired(trials, own)
            print(f"refit {args.steps} steps, {name}: {paired_line(entry[name])}", flush=True)
    return common.replace_run(args.out, entry, lambda r: (r["run"], r["steps"], r["lr"], r.get("sample_seed", 0),
                                                           json.dumps(r.get("settings", {}), sort_keys=True),
                                                           r.get("threads", 2)))


def _wait_for(path: Path, seconds: float) -> Path:
    """``path``, once it exists (polled for up to ``seconds``; FileNotFoundError after that)."""
    deadline = time.monotonic() + seconds
    while not path.exists() and time.monotonic() < deadline:
        time.sleep(10)
    if not path.exists():
        raise FileNotFoundError(f"{path}: the row's trials are not there (waited {seconds:.0f} s; --wait-row)")
    return path


__all__ = ["refit"]
