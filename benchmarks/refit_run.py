"""Refit a finished Algorithm 1 run's critic with other refit settings, on its own grasps, and evaluate it.

Is a row's refit (``LoopConfig.refit_steps``, ``refit_lr``) the limit at its store's size? This rebuilds the run's
store from its chunks (``RUN/chunks/chunk_*.pt``, exactly as a resumed run does), trains a fresh critic over it
with ``--steps`` (and ``--lr``), and runs Table 2's evaluation (the same bins and goals, 300 trials a split),
paired trial by trial with the row's cached trials. Writes ``benchmarks/results/refit_run.json``.

Usage:
    python benchmarks/refit_run.py out/ablation/cpu10k_paper44/row_6t \
        --row benchmarks/results/ablation_cpu10k_paper44/row_6t \
        --steps 4500
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from benchmarks import common  # noqa: E402
from benchmarks.proposer_swap import SPLITS, paired, paired_line  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Rebuild, refit, evaluate, pair, print and write."""
    from g2v_sb3.instance.algorithm1 import LoopConfig
    from g2v_sb3.instance.algorithm1.evaluation import evaluate_file
    from g2v_sb3.instance.algorithm1.learner import Learner, TupleStore
    from g2v_sb3.representation.embedding import Grasp2Vec

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run", type=Path, help="a finished run folder (config.json, chunks/)")
    p.add_argument("--row", type=Path, required=True, help="the cached row of that run (result.json, trials)")
    p.add_argument("--steps", type=int, required=True, help="the refit's steps")
    p.add_argument("--lr", type=float, default=None, help="the refit's first rate (default: the run's)")
    p.add_argument("--sample-seed", type=int, default=0,
                   help="which minibatch sequence (0: the learner's own generator, as a fresh run draws it)")
    p.add_argument("--rng-state", type=Path, default=None,
                   help="start the minibatch generator from this file's 'rng' (a run's refit_rng.pt, kept as its "
                        "refit starts, or a state.pt saved before it)")
    p.add_argument("--trials", type=int, default=300)
    p.add_argument("--threads", type=int, default=2, help="torch threads of the refit")
    p.add_argument("--set", nargs="+", default=[], metavar="KEY=VALUE",
                   help="other LoopConfig settings of the refit, VALUE as JSON (e.g. precision='\"bfloat16\"' "
                        "goal_image_size=32)")
    p.add_argument("--save", type=Path, default=None, help="also save the refitted policy here (InstanceGraspPolicy)")
    p.add_argument("--wait-row", type=float, default=0.0, metavar="SECONDS",
                   help="wait up to this long for the row's trials (a row still evaluating beside this refit)")
    p.add_argument("--out", type=Path, default=RESULTS / "refit_run.json")
    args = p.parse_args(argv)
    chunks = sorted((args.run / "chunks").glob("chunk_*.pt"))
    if not (args.run / "config.json").exists() or not chunks:
        p.error(f"{args.run}: expected a run folder with config.json and chunks/chunk_*.pt")
    if args.steps < 1:
        p.error(f"--steps {args.steps}: expected >= 1")
    if args.trials < 2:  # the paired difference needs two trials, and would fail only after the refit
        p.error(f"--trials {args.trials}: expected >= 2 (trials are paired with the row's)")
    config = LoopConfig.from_dict(json.loads((args.run / "config.json").read_text()))
    overrides: dict[str, Any] = {}
    for item in args.set:
        key, sep, value = item.partition("=")
        if not sep or key not in {f.name for f in dataclasses.fields(LoopConfig)}:
            p.error(f"--set {item!r}: expected KEY=VALUE with KEY a LoopConfig setting")
        try:
            overrides[key] = json.loads(value)
        except json.JSONDecodeError:
            overrides[key] = value  # a bare string (precision=bfloat16)
    config = dataclasses.replace(config, refit_steps=args.steps, refit_lr=args.lr or config.refit_lr,
                                 refit_threads=args.threads, **overrides)
    if len(chunks) != config.n_chunks:
        p.error(f"{args.run}: {len(chunks)} chunks of {config.n_chunks}: expected a finished run")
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
    entry: dict[str, Any] = {"run": str(args.run), "row": str(args.row), "steps": args.steps,
                             "sample_seed": args.sample_seed,
                             "rng_state": None if args.rng_state is None else str(args.rng_state),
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


if __name__ == "__main__":
    main()
