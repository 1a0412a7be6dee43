"""Offline study of Table 2's raw-image rows: can a goal CNN trained from scratch learn *which* object to fetch?

Collects Algorithm 1's grasps once (its goal phase and instance phase, every grasp the indiscriminate grasper's:
the data of the loop's exploration), then trains goal-conditioned critics offline on the first N grasps, by the
oracle's labels (row 2's) and by PL + ES (row 6's), in the variants of :data:`VARIANTS`, and measures how well each
picks the goal on held-out bins of seen and of novel objects:

- ``grasp_top1``: for a scene and one of its bin's single-object goals, the share where the critic's Q is highest
  at the goal's object among the scene's objects (each grasped at its pixels' centre): the policy's choice;
- ``top1``: for a grasp that held one object, the share where the goal it held scores highest among the bin's
  goals; ``auc``: the same pairs pooled across grasps (ROC AUC);
- ``cell_top1``: the share of (scene, goal) pairs where the goal's object holds the heatmap's best cell among the
  scene's objects (the critic's goal vector dotted with the scene map: "the goal's cells score highest").

Identities and masks are read for these measures and for the oracle's labels only (the data, the labels and
the measures are :mod:`benchmarks.studies.goal_critic_data`'s; this module trains and reports). Writes
``benchmarks/studies/results/goal_critic_study.{json,md,png}``; runs already in the JSON are skipped (it resumes).

Usage (the runs of docs/ablation.md; collection ~22 min for 10k grasps on 2 cores, a run 2-5 min)::

    python benchmarks/studies/goal_critic_study.py --collect 10000 --collect-val 1500 --workers 2
    python benchmarks/studies/goal_critic_study.py --sizes 3000 10000 --labels oracle --steps 1500 \
        --variants located_all pooled_all factor_all base embedding
    python benchmarks/studies/goal_critic_study.py --sizes 10000 --variants pooled_all factor_all --labels pl_es
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

if __package__ in (None, ""):  # run as a script: the repository root on the path, for ``benchmarks``
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from benchmarks.common import STUDIES_RESULTS, roc_auc  # noqa: E402
from benchmarks.studies.goal_critic_data import (  # noqa: E402
    CHANCE,
    Prepared,
    cell_top1,
    collect,
    held_pairs,
    label_schemes,
    pixel_to_action_map,
    prepare,
    single_goals,
    top1,
    tuples_of,
)

#: The frozen embedding of the committed runs (the default embedding when they were made).
EMBEDDING = "paper44_64"


# -- training ---------------------------------------------------------------------------------------------------
#: The critic and training variants: ``encoder`` the goal CNN ("flat": today's, a flatten layer to 64 then a linear
#: map to the scene map's width; "pooled": shaped like phi_o, convolutions, a 1x1 to the width, global mean),
#: ``aug`` random shifts, flips and brightness of goal images, ``wd`` AdamW's weight decay, ``all_goals`` every goal
#: of the bin labelled after each hold, ``factor`` Q = P(hold) P(match | hold) with the match trained on held tuples
#: only, ``conditioning="embedding"`` the frozen phi_o(g) (row 8: the reference, not a raw-image row),
#: ``goal_size`` the side the pooled goal CNN reads goals at (resized by area; a quarter of the cost at 32),
#: ``cosine`` the learning rate decayed to 0 over the run by a cosine (steadier final readings).
VARIANTS: dict[str, dict[str, Any]] = {
    "base": {},
    "pooled": {"encoder": "pooled"},
    "pooled_aug_wd": {"encoder": "pooled", "aug": True, "wd": 0.01},
    "pooled_all": {"encoder": "pooled", "all_goals": True},
    "factor_all": {"encoder": "pooled", "all_goals": True, "factor": True},
    "factor_all_aug": {"encoder": "pooled", "all_goals": True, "factor": True, "aug": True, "wd": 0.01},
    "embedding": {"conditioning": "embedding"},
    "located_all": {"encoder": "pooled", "all_goals": True, "factor": True, "located": True},
    "located_all_aug": {"encoder": "pooled", "all_goals": True, "factor": True, "located": True, "aug": True,
                        "wd": 0.01},
    "pooled_all_cos": {"encoder": "pooled", "all_goals": True, "cosine": True},
    "pooled_all_32": {"encoder": "pooled", "all_goals": True, "goal_size": 32},
    "pooled_all_32_cos": {"encoder": "pooled", "all_goals": True, "goal_size": 32, "cosine": True},
}


def located_heat(heat: Any, pixels: Any, image_size: int = 64) -> Any:
    """The ``[B, g, g]`` heatmaps bilinearly sampled at ``[B, 2]`` (row, col) image pixels: ``[B]``."""
    import torch.nn.functional as F  # noqa: N812

    # grid_sample's (x, y) in [-1, 1] over the map's extent (align_corners=False: pixel edges)
    xy = (pixels.flip(-1) + 0.5) / image_size * 2.0 - 1.0
    return F.grid_sample(heat[:, None], xy[:, None, None, :], align_corners=False)[:, 0, 0, 0]


def augment(images: Any, gen: Any) -> Any:
    """Random shifts (up to 4 px), left-right flips and brightness (x 0.8-1.2) of ``[B, 3, H, W]`` float images."""
    import torch
    import torch.nn.functional as F  # noqa: N812

    b, _, h, w = images.shape
    padded = F.pad(images, (4, 4, 4, 4), mode="replicate")
    dx, dy = torch.randint(0, 9, (2, b), generator=gen)
    out = torch.stack([padded[i, :, dy[i]:dy[i] + h, dx[i]:dx[i] + w] for i in range(b)])
    flip = torch.rand(b, generator=gen) < 0.5
    out[flip] = out[flip].flip(-1)
    return (out * (0.8 + 0.4 * torch.rand(b, 1, 1, 1, generator=gen))).clamp(0, 1)


class StudyCritic:
    """One variant's critic (and, with ``factor``, its hold critic): training and scoring."""

    def __init__(self, variant: dict[str, Any], seed: int) -> None:
        import torch

        from g2v_sb3.instance.critic import GoalGraspCritic

        self.v = variant
        torch.manual_seed(seed)
        self.critic = GoalGraspCritic(conditioning=variant.get("conditioning", "image"),
                                      goal_encoder=variant.get("encoder", "flat"),
                                      goal_image_size=int(variant.get("goal_size", 64)))
        self.hold = GoalGraspCritic(conditioning="none") if variant.get("factor") else None
        # located: the match logit is a * (the standardised heatmap at the grasp's pixel) + b
        self.located = torch.nn.Parameter(torch.tensor([1.0, 0.0])) if variant.get("located") else None
        params = list(self.critic.parameters()) + (list(self.hold.parameters()) if self.hold else [])
        params += [self.located] if self.located is not None else []
        self.opt = torch.optim.AdamW(params, lr=1e-3, weight_decay=float(variant.get("wd", 0.0)))
        self.gen = torch.Generator().manual_seed(seed)

    def goal_input(self, prep: Prepared, slots: np.ndarray, train: bool = False) -> Any:
        """The critic's goal input for goal slots ``slots`` (augmented when training with ``aug``)."""
        import torch

        from g2v_sb3.representation.embedding import to_float_images

        if self.critic.conditioning == "embedding":
            return torch.from_numpy(prep.goal_emb[slots])
        images = to_float_images(prep.goal_images[slots]).contiguous()
        return augment(images, self.gen) if train and self.v.get("aug") else images

    def step(self, prep: Prepared, tuples: np.ndarray, rng: np.random.Generator, batch: int = 64) -> float:
        """One gradient step on a uniform minibatch of ``tuples`` (and of grasps, for the hold critic)."""
        import torch
        import torch.nn.functional as F  # noqa: N812

        self.critic.train()
        if self.hold is not None:
            self.hold.train()
        idx = rng.integers(0, len(tuples), batch)
        g, s, r = tuples[idx, 0].astype(np.int64), tuples[idx, 1].astype(np.int64), tuples[idx, 2]
        logits = self.logits(prep, g, s, train=True)
        loss = F.binary_cross_entropy_with_logits(logits, torch.from_numpy(r.astype(np.float32)))
        if self.hold is not None:
            h = rng.integers(0, prep.n, batch)
            hold_logits = self.hold(torch.from_numpy(prep.maps[h].astype(np.float32)),
                                    torch.from_numpy(prep.data["action"][h]))
            loss = loss + F.binary_cross_entropy_with_logits(
                hold_logits, torch.from_numpy(prep.data["grasped"][h].astype(np.float32)))
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.critic.parameters(), 10.0)
        self.opt.step()
        return float(loss.item())

    def logits(self, prep: Prepared, g: np.ndarray, s: np.ndarray, train: bool = False,
               actions: np.ndarray | None = None, pixels: np.ndarray | None = None) -> Any:
        """The critic's (or the located match's) logits of grasps ``g`` (scenes) for goal slots ``s``, at the
        stored actions or at ``actions`` (and their ``pixels``).
        """
        import torch

        scene = torch.from_numpy(prep.maps[g].astype(np.float32))
        goal = self.goal_input(prep, s, train)
        acts = prep.data["action"][g] if actions is None else actions
        if self.located is None:
            return self.critic(scene, torch.from_numpy(acts), goal)
        _, heat = self.critic.encode(scene, goal)
        pix = prep.pixels[g] if pixels is None else pixels
        return self.located[0] * located_heat(heat, torch.from_numpy(pix)) + self.located[1]

    def q_at(self, prep: Prepared, g: np.ndarray, s: np.ndarray, actions: np.ndarray,
             pixels: np.ndarray) -> np.ndarray:
        """Log Q of scenes ``g`` for goal slots ``s`` at ``actions`` (log P(hold) + log P(match) when factored)."""
        import torch
        import torch.nn.functional as F  # noqa: N812

        self.critic.eval()
        out = []
        with torch.no_grad():
            for i in range(0, len(g), 256):
                sl = slice(i, i + 256)
                q = F.logsigmoid(self.logits(prep, g[sl], s[sl], actions=actions[sl], pixels=pixels[sl]))
                if self.hold is not None:
                    self.hold.eval()
                    q = q + F.logsigmoid(self.hold(torch.from_numpy(prep.maps[g[sl]].astype(np.float32)),
                                                   torch.from_numpy(actions[sl])))
                out.append(q.numpy())
        return np.concatenate(out)

    def match_scores(self, prep: Prepared, grasps: np.ndarray, slots: np.ndarray) -> np.ndarray:
        """The critic's logit for each (grasp, goal slot) pair (within one grasp, P(hold) adds nothing to the
        ranking of goals, so the factored critic's match logit is what ranks them).
        """
        import torch

        self.critic.eval()
        out = []
        with torch.no_grad():
            for i in range(0, len(grasps), 256):
                g, s = grasps[i:i + 256], slots[i:i + 256]
                out.append(self.logits(prep, g, s).numpy())
        return np.concatenate(out) if out else np.zeros(0)

    def goal_vectors(self, prep: Prepared, slots: np.ndarray) -> np.ndarray:
        """``[len(slots), D]``: the vectors the critic dots with the scene map's cells."""
        import torch

        self.critic.eval()
        with torch.no_grad():
            return self.critic.goal_vector(self.goal_input(prep, slots)).numpy()

def grasp_top1(model: StudyCritic, prep: Prepared, to_action: np.ndarray) -> float:
    """The share of (scene, goal) pairs where the critic's Q (P(hold) P(match) for the factored critic) is highest
    at the goal's object among the scene's objects, each grasped at its pixels' centre (yaw 0): which object the
    policy would fetch.
    """
    rows, slots, pixels, query, goal_index = prep.queries
    if len(goal_index) == 0:
        return float("nan")
    xy = np.c_[np.ones(len(pixels)), pixels] @ to_action
    actions = np.c_[np.clip(xy, -1, 1), np.zeros(len(xy))].astype(np.float32)
    scores = model.q_at(prep, rows, slots, actions, pixels)
    hits = [int(np.argmax(scores[query == n])) == g for n, g in enumerate(goal_index)]
    return float(np.mean(hits))


def evaluate(model: StudyCritic, prep: Prepared, to_action: np.ndarray | None = None) -> dict[str, float]:
    """``auc``, ``top1``, ``cell_top1`` and (with ``to_action``) ``grasp_top1`` on a held-out set."""
    grasps, slots, match, group = held_pairs(prep)
    scores = model.match_scores(prep, grasps, slots)
    all_slots = np.array(sorted({s for b in single_goals(prep).values() for s in b.values()}), np.int64)
    vectors = model.goal_vectors(prep, all_slots)
    out = {"auc": roc_auc(scores, match), "top1": top1(scores, match, group),
           "cell_top1": cell_top1(prep, vectors, {int(s): k for k, s in enumerate(all_slots)}),
           "pairs": int(len(grasps)), "grasps": int(len(np.unique(group)))}
    if to_action is not None:
        out["grasp_top1"] = grasp_top1(model, prep, to_action)
    return out


def run_variant(name: str, variant: dict[str, Any], scheme_name: str, train: Prepared, vals: dict[str, Prepared],
                steps: int, eval_every: int, seed: int) -> dict[str, Any]:
    """Train one variant offline on ``train`` and measure it on ``vals`` every ``eval_every`` steps."""
    import torch

    scheme = label_schemes()[scheme_name]
    tuples = tuples_of(train, scheme, bool(variant.get("all_goals")))
    if variant.get("factor"):
        tuples = tuples[train.data["grasped"][tuples[:, 0].astype(np.int64)]]
    model = StudyCritic(variant, seed)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(model.opt, steps) if variant.get("cosine") else None
    rng = np.random.default_rng(seed)
    to_action = pixel_to_action_map()
    curve: list[dict[str, Any]] = []
    losses: list[float] = []
    start = time.perf_counter()
    for step in range(1, steps + 1):
        losses.append(model.step(train, tuples, rng))
        if schedule is not None:
            schedule.step()
        if step % eval_every == 0 or step == steps:
            row: dict[str, Any] = {"step": step, "loss": float(np.mean(losses[-eval_every:]))}
            row.update({split: evaluate(model, p, to_action) for split, p in vals.items()})
            curve.append(row)
            print(f"  {name}/{scheme_name} n={train.n} step {step}: loss {row['loss']:.3f} " + " ".join(
                f"{split} auc {row[split]['auc']:.3f} top1 {row[split]['top1']:.3f} "
                f"cell {row[split]['cell_top1']:.3f} grasp {row[split]['grasp_top1']:.3f}"
                for split in vals), flush=True)
    return {"variant": name, "settings": variant, "labels": scheme_name, "grasps": train.n,
            "tuples": int(len(tuples)), "positive_share": float((tuples[:, 2] == 1).mean()), "steps": steps,
            "wall_s": time.perf_counter() - start, "curve": curve, "final": curve[-1],
            "best": max(curve, key=lambda r: r["val_seen"]["top1"]) if "val_seen" in vals else curve[-1]}


def study(args: argparse.Namespace) -> dict[str, Any]:
    """Every (size, variant, labels) run not yet in ``args.out``, each written as it finishes."""
    import torch

    from g2v_sb3.representation.embedding import Grasp2Vec

    torch.set_num_threads(args.threads)
    model = Grasp2Vec.pretrained(name=EMBEDDING).eval()
    vals = {f"val_{s}": prepare(f"val_{s}", args.val_limit, model) for s in ("seen", "novel")}
    path = Path(args.out)
    results: dict[str, Any] = json.loads(path.read_text()) if path.exists() else {"runs": []}
    results["command"] = "python benchmarks/studies/goal_critic_study.py " + " ".join(args.argv)
    done = {(r["variant"], r["labels"], r["grasps_limit"], r["steps"]) for r in results["runs"]}
    for size in args.sizes:
        train = prepare("train", size, model)
        for name in args.variants:
            for scheme in args.labels:
                if (name, scheme, size, args.steps) in done:
                    continue
                row = run_variant(name, VARIANTS[name], scheme, train, vals, args.steps, args.eval_every, args.seed)
                row["grasps_limit"] = size
                results["runs"].append(row)
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_text(json.dumps(results, indent=1))
    return results


def report(results: dict[str, Any], md: Path, png: Path) -> str:
    """The final figures of every run as a markdown table (written to ``md``) and a plot of ``grasp_top1`` against
    the number of grasps per variant and labels (``png``; cv2, as matplotlib is not a dependency).
    """
    import cv2

    lines = ["| variant | labels | grasps | steps | tuples | seen top1 | seen cell | seen grasp | novel top1 | "
             "novel cell | novel grasp | loss | wall |", "|" + "---|" * 13]
    for r in results["runs"]:
        f = r["final"]
        lines.append(f"| {r['variant']} | {r['labels']} | {r['grasps']} | {r['steps']} | {r['tuples']} | "
                     + " | ".join(f"{100 * f[s][k]:.1f}" for s in ("val_seen", "val_novel")
                                  for k in ("top1", "cell_top1", "grasp_top1"))
                     + f" | {f['loss']:.3f} | {r['wall_s'] / 60:.1f} min |")
    text = "\n".join(lines) + "\n"
    md.write_text(text)
    series: dict[tuple[str, str, int], list[tuple[int, float, float]]] = {}
    for r in results["runs"]:
        f = r["final"]
        series.setdefault((r["variant"], r["labels"], r["steps"]), []).append(
            (r["grasps"], f["val_seen"]["grasp_top1"], f["val_novel"]["grasp_top1"]))
    w, h, left, bottom, top = 760, 420, 50, 40, 30
    img = np.full((h, w, 3), 255, np.uint8)
    xs = [g for pts in series.values() for g, _, _ in pts] or [1]
    lo, hi = np.log(min(xs) * 0.8), np.log(max(xs) * 1.25)

    def px(g: float, v: float) -> tuple[int, int]:
        return (int(left + (np.log(g) - lo) / (hi - lo) * (w - left - 220)), int(top + (1 - v) * (h - top - bottom)))

    font = cv2.FONT_HERSHEY_SIMPLEX
    for v in (0.0, 0.25, 0.5, 0.75, 1.0):
        cv2.line(img, px(np.exp(lo), v), px(np.exp(hi), v), (225, 225, 225), 1)
        cv2.putText(img, f"{v:.2f}", (5, px(np.exp(lo), v)[1] + 4), font, 0.35, (0, 0, 0), 1)
    for g in sorted(set(xs)):
        cv2.putText(img, str(g), (px(g, 0)[0] - 12, h - bottom + 15), font, 0.35, (0, 0, 0), 1)
    palette = [(200, 60, 40), (40, 140, 40), (40, 40, 210), (160, 40, 160), (0, 140, 200), (100, 100, 100),
               (0, 0, 0), (120, 80, 0), (0, 90, 255), (170, 170, 0), (200, 0, 200), (0, 190, 110), (90, 0, 120),
               (120, 160, 255)]  # one colour a series (up to 14)
    cv2.line(img, px(np.exp(lo), CHANCE), px(np.exp(hi), CHANCE), (150, 150, 150), 1)
    end = px(np.exp(hi), CHANCE)
    cv2.putText(img, "chance", (end[0] - 50, end[1] - 4), font, 0.35, (120, 120, 120), 1)
    for k, ((variant, labels, steps), pts) in enumerate(sorted(series.items())):
        colour = palette[k % len(palette)]
        pts = sorted(pts)
        for split, thick in ((1, 2), (2, 1)):
            line = np.array([px(p[0], p[split]) for p in pts], np.int32)
            cv2.polylines(img, [line], False, colour, thick, cv2.LINE_AA)
            for q in line:
                cv2.circle(img, (int(q[0]), int(q[1])), 3, colour, -1)
        cv2.putText(img, f"{variant} / {labels} / {steps}", (w - 210, top + 15 * k), font, 0.38, colour, 1)
    cv2.putText(img, "grasp_top1: Q highest at the goal's object (seen thick, novel thin) against grasps", (left, 18),
                font, 0.42, (0, 0, 0), 1)
    cv2.imwrite(str(png), img)
    return text


def main(argv: list[str] | None = None) -> None:
    """Collect and/or run the study from the command line."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--collect", type=int, default=0, help="collect the training set to this many grasps")
    parser.add_argument("--collect-val", type=int, default=0, help="collect each held-out set to this many grasps")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--sizes", type=int, nargs="*", default=[], help="train on the first N grasps")
    parser.add_argument("--variants", nargs="+", default=["base", "pooled"], choices=sorted(VARIANTS))
    parser.add_argument("--labels", nargs="+", default=["oracle"], choices=["oracle", "pl_es"])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--eval-every", type=int, default=500)
    parser.add_argument("--val-limit", type=int, default=None)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--out", default=str(STUDIES_RESULTS / "goal_critic_study.json"))
    args = parser.parse_args(argv)
    args.argv = sys.argv[1:] if argv is None else list(argv)
    if args.collect:
        collect("train", args.collect, args.workers)
    if args.collect_val:
        collect("val_seen", args.collect_val, args.workers)
        collect("val_novel", args.collect_val, args.workers)
    if args.sizes:
        results = study(args)
        out = Path(args.out)
        print(report(results, out.with_suffix(".md"), out.with_suffix(".png")))


if __name__ == "__main__":
    main()
