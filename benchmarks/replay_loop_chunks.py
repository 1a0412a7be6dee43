"""Replay an Algorithm 1 run's own grasps through the offline study's trainer.

Does the loop's data teach the critic what the study's data does? (``benchmarks/goal_critic_study.py``; its
held-out bins must be collected.)

It reads the chunks a run wrote (``RUN/chunks/chunk_*.pt``: every grasp, its outcome and embeddings), trains one
study variant on them offline and scores it on the study's held-out seen and novel bins. Writes
``benchmarks/results/replay_loop_chunks.json`` (one entry per run folder, variant and labels).

With ``--checkpoint PATH`` it trains nothing: it scores a loop's saved policy (e.g. a cached row's ``best.pt``) by
the same measures, so the loop's critic and the replayed one are compared on the same bins.

Usage:
    python benchmarks/replay_loop_chunks.py out/ablation/cpu/row_6c [--variant pooled_all_cos] [--labels pl_es]
    python benchmarks/replay_loop_chunks.py --checkpoint benchmarks/results/ablation_cpu/row_6c/best.pt
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as a script: the repository root on the path, for ``benchmarks``
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import benchmarks.goal_critic_study as study  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"


def load_run(run: Path) -> dict[str, Any]:
    """The run's grasps, in chunk order, as the study's arrays."""
    import torch

    files = sorted((run / "chunks").glob("chunk_*.pt"))
    if not files:
        raise FileNotFoundError(f"{run}/chunks holds no chunk_*.pt: expected an Algorithm 1 run folder")
    records = [r for f in files for r in torch.load(f, map_location="cpu", weights_only=False)["records"]]
    for r in records:
        if r.get("mask") is None:
            raise ValueError(f"{run}: its records carry no object mask (a run made before 2026-12-20)")
    return study.pack(records)


def score_checkpoint(path: Path, model: Any) -> dict[str, Any]:
    """A saved :class:`~g2v_sb3.instance.critic.InstanceGraspPolicy`'s critic scored on the study's held-out
    bins.
    """
    from g2v_sb3.instance.critic import InstanceGraspPolicy

    critic = study.StudyCritic(study.VARIANTS["pooled_all"], 0)
    critic.critic = InstanceGraspPolicy.load(path, model).critic.eval()
    to_action = study.pixel_to_action_map()
    out = {s: study.evaluate(critic, study.prepare(f"val_{s}", None, model), to_action) for s in ("seen", "novel")}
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
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--out", type=Path, default=RESULTS / "replay_loop_chunks.json")
    args = p.parse_args(argv)
    if (args.run is None) == (args.checkpoint is None):
        p.error("expected a run folder or --checkpoint (one of them)")
    torch.set_num_threads(args.threads)
    model = Grasp2Vec.pretrained(image_size=64).eval()
    if args.checkpoint is not None:
        return score_checkpoint(args.checkpoint, model)
    data = load_run(args.run)
    train = study.Prepared(data, study.scene_maps(data["scene"], model))
    train.pixels = study.grasp_pixels(data["action"])
    vals = {f"val_{s}": study.prepare(f"val_{s}", None, model) for s in ("seen", "novel")}
    row = study.run_variant(args.variant, study.VARIANTS[args.variant], args.labels, train, vals, args.steps,
                            args.eval_every, 0)
    row["run"] = str(args.run)
    results = json.loads(args.out.read_text()) if args.out.exists() else {"runs": []}
    results["runs"] = [r for r in results["runs"]
                       if (r["run"], r["variant"], r["labels"]) != (row["run"], args.variant, args.labels)] + [row]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=1))
    f = row["final"]
    print(f"{args.run} ({row['grasps']} grasps), {args.variant} / {args.labels}: grasp_top1 "
          f"{100 * f['val_seen']['grasp_top1']:.1f} / {100 * f['val_novel']['grasp_top1']:.1f} %")
    return row


if __name__ == "__main__":
    main()
