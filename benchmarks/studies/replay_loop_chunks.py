"""Replay an Algorithm 1 run's own grasps through the offline study's trainer.

Does the loop's data teach the critic what the study's data does? (``benchmarks/studies/goal_critic_study.py``; its
held-out bins must be collected.)

It reads the chunks a run wrote (``RUN/chunks/chunk_*.pt``: every grasp, its outcome and embeddings), trains one
study variant on them offline and scores it on the study's held-out seen and novel bins. Writes
``benchmarks/studies/results/replay_loop_chunks.json`` (one entry per run folder, variant and labels).

With ``--schedule loop`` it trains the way the loop does instead: the store grows chunk by chunk,
``--steps-per-grasp`` steps follow each chunk, at the chunk's rate (``--lr-mode``: the loop's per-chunk cosine,
a cosine over the run's steps, or constant); ``--final-steps N`` then adds N steps over the whole store with a
cosine from ``--final-lr`` to 0 (what a loop could do after its last chunk).

With ``--checkpoint PATH`` it trains nothing: it scores a loop's saved policy (e.g. a cached row's ``best.pt``) by
the same measures, so the loop's critic and the replayed one are compared on the same bins.

Usage:
    python benchmarks/studies/replay_loop_chunks.py out/ablation/cpu/row_6c [--variant pooled_all_cos] [--labels pl_es]
    python benchmarks/studies/replay_loop_chunks.py \
        --checkpoint benchmarks/studies/results/ablation_cpu3k/row_6c/best.pt
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

if __package__ in (None, ""):  # run as a script: the repository root on the path, for ``benchmarks``
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
import benchmarks.studies.goal_critic_data as study_data  # noqa: E402
import benchmarks.studies.goal_critic_study as study  # noqa: E402
from benchmarks import common  # noqa: E402

RESULTS = common.STUDIES_RESULTS


def load_run(run: Path) -> dict[str, Any]:
    """The run's grasps, in chunk order, as the study's arrays (``chunk_ends``: where each chunk's grasps end)."""
    import torch

    files = sorted((run / "chunks").glob("chunk_*.pt"))
    if not files:
        raise FileNotFoundError(f"{run}/chunks holds no chunk_*.pt: expected an Algorithm 1 run folder")
    chunks = [torch.load(f, map_location="cpu", weights_only=False)["records"] for f in files]
    records = [r for c in chunks for r in c]
    for r in records:
        if r.get("mask") is None:
            raise ValueError(f"{run}: its records carry no object mask (a run made before 2026-12-20)")
    data = study_data.pack(records)
    data["chunk_ends"] = np.cumsum([len(c) for c in chunks])
    return data


def chunk_rate(mode: str, lr: float, chunk: int, n_chunks: int, step: int, n_steps: int) -> float:
    """The rate of one step of the loop-like schedule (``--lr-mode``)."""
    if mode == "constant":
        return lr
    frac = chunk / n_chunks if mode == "chunk_cosine" else step / n_steps
    return lr * 0.5 * (1.0 + math.cos(math.pi * frac))


def run_loop_like(variant: dict[str, Any], scheme_name: str, train: Any, vals: dict[str, Any],
                  steps_per_grasp: float, lr_mode: str, final_steps: int, final_lr: float,
                  seed: int = 0) -> dict[str, Any]:
    """Train as Algorithm 1's learner does (the store growing by chunk, steps after each chunk), then
    ``final_steps`` over the whole store; measure after each phase.
    """
    import torch

    tuples = study_data.tuples_of(train, study_data.label_schemes()[scheme_name], bool(variant.get("all_goals")))
    ends = train.data["chunk_ends"]
    model = study.StudyCritic(variant, seed)
    rng = np.random.default_rng(seed)
    to_action = study_data.pixel_to_action_map()
    counts = np.diff(np.concatenate([[0], ends]))
    per_chunk = [int(round(steps_per_grasp * c)) for c in counts]
    n_steps, step, curve = sum(per_chunk), 0, []
    start = time.perf_counter()

    def measure(tag: str, losses: list[float]) -> None:
        row: dict[str, Any] = {"phase": tag, "step": step, "loss": float(np.mean(losses)) if losses else None}
        row.update({split: study.evaluate(model, p, to_action) for split, p in vals.items()})
        curve.append(row)
        print(f"  {tag} step {step}: loss {row['loss']} grasp_top1 " + " / ".join(
            f"{100 * row[s]['grasp_top1']:.1f}" for s in vals), flush=True)

    for k, end in enumerate(ends):
        avail = tuples[tuples[:, 0] < end]
        losses = []
        for _ in range(per_chunk[k]):
            for group in model.opt.param_groups:
                group["lr"] = chunk_rate(lr_mode, 1e-3, k, len(ends), step, n_steps)
            if len(avail) >= 64:
                losses.append(model.step(train, avail, rng))
            step += 1
        if k + 1 == len(ends) or (k + 1) % 4 == 0:
            measure(f"chunk {k + 1}", losses)
    if final_steps:
        for group in model.opt.param_groups:
            group["lr"] = final_lr
        schedule = torch.optim.lr_scheduler.CosineAnnealingLR(model.opt, final_steps)
        losses = []
        for _ in range(final_steps):
            losses.append(model.step(train, tuples, rng))
            schedule.step()
            step += 1
        measure("final", losses)
    return {"variant": "loop_like", "settings": variant, "labels": scheme_name, "grasps": train.n,
            "steps_per_grasp": steps_per_grasp, "lr_mode": lr_mode, "final_steps": final_steps,
            "final_lr": final_lr, "wall_s": time.perf_counter() - start, "curve": curve, "final": curve[-1]}


def score_checkpoint(path: Path, model: Any) -> dict[str, Any]:
    """A saved :class:`~g2v_sb3.instance.critic.InstanceGraspPolicy`'s critic scored on the study's held-out
    bins.
    """
    from g2v_sb3.instance.critic import InstanceGraspPolicy

    critic = study.StudyCritic(study.VARIANTS["pooled_all"], 0)
    critic.critic = InstanceGraspPolicy.load(path, model).critic.eval()
    to_action = study_data.pixel_to_action_map()
    out = {s: study.evaluate(critic, study_data.prepare(f"val_{s}", None, model), to_action) for s in ("seen", "novel")}
    print(f"{path}: grasp_top1 {100 * out['seen']['grasp_top1']:.1f} / {100 * out['novel']['grasp_top1']:.1f} %, "
          f"top1 {100 * out['seen']['top1']:.1f} / {100 * out['novel']['top1']:.1f} %")
    return out


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Train and score; print and write the figures."""
    import torch

    from g2v_sb3.representation.embedding import Grasp2Vec

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run", type=Path, nargs="?", help="an Algorithm 1 run folder (with chunks/)")
    p.add_argument("--checkpoint", type=Path, help="score this saved policy instead of training one")
    p.add_argument("--variant", default="pooled_all_cos", choices=sorted(study.VARIANTS))
    p.add_argument("--labels", default="pl_es", choices=["oracle", "pl_es"])
    p.add_argument("--steps", type=int, default=1500)
    p.add_argument("--eval-every", type=int, default=500)
    p.add_argument("--schedule", default="offline", choices=["offline", "loop"],
                   help="offline: the study's trainer over the whole set; loop: the loop's growing store")
    p.add_argument("--steps-per-grasp", type=float, default=1.0, help="--schedule loop: steps after each chunk")
    p.add_argument("--lr-mode", default="chunk_cosine", choices=["chunk_cosine", "step_cosine", "constant"])
    p.add_argument("--final-steps", type=int, default=0, help="--schedule loop: steps over the whole store after")
    p.add_argument("--final-lr", type=float, default=1e-3)
    p.add_argument("--tag", default="", help="a label for this entry of the JSON")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--out", type=Path, default=RESULTS / "replay_loop_chunks.json")
    args = p.parse_args(argv)
    if (args.run is None) == (args.checkpoint is None):
        p.error("expected a run folder or --checkpoint (one of them)")
    torch.set_num_threads(args.threads)
    model = Grasp2Vec.pretrained(name=study.EMBEDDING).eval()
    if args.checkpoint is not None:
        return score_checkpoint(args.checkpoint, model)
    data = load_run(args.run)
    train = study_data.Prepared(data, study_data.scene_maps(data["scene"], model))
    train.pixels = study_data.grasp_pixels(data["action"])
    vals = {f"val_{s}": study_data.prepare(f"val_{s}", None, model) for s in ("seen", "novel")}
    if args.schedule == "loop":
        row = run_loop_like(study.VARIANTS[args.variant], args.labels, train, vals, args.steps_per_grasp,
                            args.lr_mode, args.final_steps, args.final_lr)
    else:
        row = study.run_variant(args.variant, study.VARIANTS[args.variant], args.labels, train, vals, args.steps,
                                args.eval_every, 0)
    row["run"], row["tag"] = str(args.run), args.tag
    common.replace_run(args.out, row, lambda r: (r["run"], r["variant"], r["labels"], r.get("tag", "")))
    f = row["final"]
    print(f"{args.run} ({row['grasps']} grasps), {args.variant} / {args.labels}: grasp_top1 "
          f"{100 * f['val_seen']['grasp_top1']:.1f} / {100 * f['val_novel']['grasp_top1']:.1f} %")
    return row


if __name__ == "__main__":
    main()
