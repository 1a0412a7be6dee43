"""Offline study of Table 2's raw-image rows: can a goal CNN trained from scratch learn *which* object to fetch?

Collects Algorithm 1's grasps once (its goal phase and instance phase, every grasp the indiscriminate grasper's:
the data of the loop's exploration), then trains goal-conditioned critics offline on the first N grasps, by the
oracle's labels and by PL + ES, in variants of the critic and of its training, and measures how well each picks the
goal among the bin's objects on held-out bins of seen and of novel objects:

- ``auc``: held grasps of one object against the bin's goals that show one object, the critic's Q for the goal it
  held above the others (pooled ROC AUC);
- ``top1``: the share of those grasps where the goal it held scores highest among the bin's goals;
- ``cell_top1``: the share of (scene, goal) pairs where the goal's object holds the heatmap's best cell among the
  scene's objects (the critic's goal vector dotted with the scene map: "the goal's cells score highest").

Identities and masks are read for these measures and for the oracle's labels only.

Usage:
    python benchmarks/goal_critic_study.py --collect 10000 --workers 2
    python benchmarks/goal_critic_study.py --sizes 3000 10000 --variants base pooled pooled_all
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import multiprocessing as mp
import time
from pathlib import Path
from typing import Any

import numpy as np

DATA = Path("out/study")
RESULTS = Path(__file__).resolve().parent / "results"
#: Bins of each dataset come from ``bin_seed(seed, 0, b)`` with these seeds (training, and held-out bins).
SEEDS = {"train": 0, "val_seen": 2718, "val_novel": 3141}
SPLITS = {"train": "train", "val_seen": "train", "val_novel": "test"}
BINS_PER_FILE = 10


def study_config(seed: int, bins_per_file: int = BINS_PER_FILE) -> Any:
    """Algorithm 1's protocol with every grasp the indiscriminate grasper's (no policy acts)."""
    from g2v_sb3.instance.algorithm1.config import LoopConfig
    from g2v_sb3.reward.labels import LabelScheme

    return LoopConfig(name="study", conditioning="image", labels=LabelScheme(pl=True, es=True, oracle=True),
                      seed=seed, bins=10**6, bins_per_chunk=bins_per_file, explore_initial=1.0, explore_final=1.0,
                      random_eps=0.0)


def pack(records: list[dict[str, Any]]) -> dict[str, np.ndarray]:
    """A file's records as arrays (``held`` padded with -1; outcome and embedding zero where nothing was held)."""
    n = len(records)
    held = np.full((n, 3), -1, np.int16)
    outcome = np.zeros((n, 64, 64, 3), np.uint8)
    emb = np.zeros((n, 128), np.float32)
    for i, r in enumerate(records):
        held[i, :len(r["held"][:3])] = r["held"][:3]
        if r["grasped"]:
            outcome[i], emb[i] = r["outcome"], r["emb"]
    return {"bin": np.array([r["bin"] for r in records], np.int32), "k": np.array([r["k"] for r in records], np.int16),
            "scene": np.stack([r["scene"] for r in records]), "action": np.stack([r["action"] for r in records]),
            "grasped": np.array([r["grasped"] for r in records]), "held": held,
            "goal": np.array([r["goal"] for r in records], np.int16),
            "goal_phase": np.array([r["source"] == "goal_phase" for r in records]),
            "outcome": outcome, "emb": emb, "mask": np.stack([r["mask"] for r in records]).astype(np.int16)}


def _collect_worker(args: tuple[str, list[int], Path, int]) -> int:
    """Collect the files ``files`` of dataset ``name`` into ``root`` (each written whole, so a killed run
    resumes).
    """
    import torch

    from g2v_sb3.instance.algorithm1.collector import Collector

    name, files, root, bins_per_file = args
    torch.set_num_threads(1)
    collector = Collector(study_config(SEEDS[name], bins_per_file), split=SPLITS[name])
    out = root / name
    weights = {k: v.clone() for k, v in collector.policy.critic.state_dict().items()}
    n = 0
    try:
        for f in files:
            path = out / f"part_{f:05d}.npz"
            if path.exists():
                continue
            records = collector.collect(f, weights)["records"]
            tmp = path.with_suffix(".tmp.npz")
            np.savez_compressed(tmp, **pack(records))  # type: ignore[arg-type]
            tmp.replace(path)
            n += len(records)
    finally:
        collector.close()
    return n


def collect(name: str, n_grasps: int, workers: int) -> None:
    """Collect dataset ``name`` until it holds at least ``n_grasps`` grasps (about 15 a bin)."""
    out = DATA / name
    out.mkdir(parents=True, exist_ok=True)
    n_files = -(-n_grasps // (15 * BINS_PER_FILE))
    start = time.perf_counter()
    jobs = [(name, list(range(w, n_files, workers)), DATA, BINS_PER_FILE) for w in range(workers)]
    if workers == 1:
        counts = [_collect_worker(jobs[0])]
    else:
        with mp.get_context("spawn").Pool(workers) as pool:
            counts = pool.map(_collect_worker, jobs)
    print(f"{name}: {sum(counts)} new grasps in {time.perf_counter() - start:.0f} s ({n_files} files)")


def load(name: str, limit: int | None = None) -> dict[str, np.ndarray]:
    """Dataset ``name``'s files in order, cut to the first ``limit`` grasps (whole bins)."""
    files = sorted((DATA / name).glob("part_*.npz"))
    if not files:
        raise FileNotFoundError(f"{DATA / name} holds no part_*.npz: collect it first (--collect)")
    parts: list[dict[str, np.ndarray]] = []
    total = 0
    for f in files:
        with np.load(f) as z:
            parts.append({k: z[k] for k in z.files})
        total += len(parts[-1]["bin"])
        if limit is not None and total >= limit:
            break
    data = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    if limit is not None:
        bins = data["bin"]
        keep = np.isin(bins, np.unique(bins[:limit]))
        data = {k: v[keep] for k, v in data.items()}
    return data



# -- training ---------------------------------------------------------------------------------------------------
#: The critic and training variants: ``encoder`` the goal CNN ("flat": today's, a flatten layer to 64 then a linear
#: map to the scene map's width; "pooled": shaped like phi_o, convolutions, a 1x1 to the width, global mean),
#: ``aug`` random shifts, flips and brightness of goal images, ``wd`` AdamW's weight decay, ``all_goals`` every goal
#: of the bin labelled after each hold, ``factor`` Q = P(hold) P(match | hold) with the match trained on held tuples
#: only, ``conditioning="embedding"`` the frozen phi_o(g) (row 8: the reference, not a raw-image row).
VARIANTS: dict[str, dict[str, Any]] = {
    "base": {},
    "pooled": {"encoder": "pooled"},
    "pooled_aug_wd": {"encoder": "pooled", "aug": True, "wd": 0.01},
    "pooled_all": {"encoder": "pooled", "all_goals": True},
    "factor_all": {"encoder": "pooled", "all_goals": True, "factor": True},
    "factor_all_aug": {"encoder": "pooled", "all_goals": True, "factor": True, "aug": True, "wd": 0.01},
    "embedding": {"conditioning": "embedding"},
}


def label_schemes() -> dict[str, Any]:
    """Row 2's labels (PL with the oracle's scores) and row 6's (PL + ES)."""
    from g2v_sb3.reward.labels import LabelScheme

    return {"oracle": LabelScheme(pl=True, es=True, oracle=True), "pl_es": LabelScheme(pl=True, es=True)}


class Prepared:
    """A dataset's frozen scene maps, its goal slots (the outcomes of held grasps) and each bin's goal set."""

    def __init__(self, data: dict[str, np.ndarray], maps: np.ndarray) -> None:
        self.data, self.maps = data, maps
        self.n = len(data["bin"])
        held = data["grasped"]
        self.slot = np.full(self.n, -1, np.int64)
        self.slot[held] = np.arange(int(held.sum()))
        self.goal_images = data["outcome"][held]
        self.goal_emb = data["emb"][held]
        self.shows = [tuple(int(o) for o in h if o >= 0) for h in data["held"][held]]
        index = {(int(b), int(k)): i for i, (b, k) in enumerate(zip(data["bin"], data["k"], strict=True))}
        self.record_of = index
        # a bin's goal set: the slots of its goal phase's holds
        self.goal_set: dict[int, list[int]] = {}
        for i in np.flatnonzero(held & data["goal_phase"]):
            self.goal_set.setdefault(int(data["bin"][i]), []).append(int(self.slot[i]))

    def records(self) -> list[dict[str, Any]]:
        """The grasps as the collector's records (for :class:`TupleStore`'s labels)."""
        d = self.data
        return [{"bin": int(d["bin"][i]), "k": int(d["k"][i]), "scene": d["scene"][i], "action": d["action"][i],
                 "grasped": bool(d["grasped"][i]), "held": tuple(int(o) for o in d["held"][i] if o >= 0),
                 "goal": int(d["goal"][i]), "other": -1, "outcome": d["outcome"][i] if d["grasped"][i] else None,
                 "emb": d["emb"][i]} for i in range(self.n)]


def scene_maps(images: np.ndarray, model: Any) -> np.ndarray:
    """``phi_spatial`` of ``[N, H, W, 3]`` scenes, float16, in batches."""
    import torch

    with torch.no_grad():
        return np.concatenate([model.scene_spatial(images[i:i + 256]).half().numpy()
                               for i in range(0, len(images), 256)])


def tuples_of(prep: Prepared, scheme: Any, all_goals: bool) -> np.ndarray:
    """``[T, 3]`` (grasp, goal slot, reward) tuples: Algorithm 1's labels (:class:`TupleStore`), and with
    ``all_goals`` every other goal of the bin's set labelled after each hold (its oracle score, or its cosine).
    """
    from g2v_sb3.instance.algorithm1.learner import TupleStore

    config = dataclasses.replace(study_config(0), labels=scheme)
    store = TupleStore(config, lambda images: np.zeros((len(images), 1), np.float16))
    store.add_chunk(prep.records())
    rows = [(g, s, r) for g, s, r in store.tuples]
    if all_goals:
        d = prep.data
        for i in np.flatnonzero(d["grasped"]):
            own, commanded = int(prep.slot[i]), None
            if d["goal"][i] >= 0:
                j = prep.record_of.get((int(d["bin"][i]), int(d["goal"][i])))
                commanded = None if j is None else int(prep.slot[j])
            for s in prep.goal_set.get(int(d["bin"][i]), []):
                if s in (own, commanded):
                    continue
                if scheme.oracle:
                    r = 1.0 if set(prep.shows[s]) & set(prep.shows[own]) else 0.0
                else:
                    r = float(np.clip(prep.goal_emb[s] @ prep.goal_emb[own], 0.0, 1.0))
                rows.append((int(i), s, r))
    return np.asarray(rows, np.float64).reshape(-1, 3)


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
                                      goal_encoder=variant.get("encoder", "flat"))
        self.hold = GoalGraspCritic(conditioning="none") if variant.get("factor") else None
        params = list(self.critic.parameters()) + (list(self.hold.parameters()) if self.hold else [])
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
        idx = rng.integers(0, len(tuples), batch)
        g, s, r = tuples[idx, 0].astype(np.int64), tuples[idx, 1].astype(np.int64), tuples[idx, 2]
        scene = torch.from_numpy(prep.maps[g].astype(np.float32))
        logits = self.critic(scene, torch.from_numpy(prep.data["action"][g]), self.goal_input(prep, s, True))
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
                out.append(self.critic(torch.from_numpy(prep.maps[g].astype(np.float32)),
                                       torch.from_numpy(prep.data["action"][g]), self.goal_input(prep, s)).numpy())
        return np.concatenate(out) if out else np.zeros(0)

    def goal_vectors(self, prep: Prepared, slots: np.ndarray) -> np.ndarray:
        """``[len(slots), D]``: the vectors the critic dots with the scene map's cells."""
        import torch

        self.critic.eval()
        with torch.no_grad():
            return self.critic.goal_vector(self.goal_input(prep, slots)).numpy()


def single_goals(prep: Prepared) -> dict[int, dict[int, int]]:
    """Per bin, object id -> the first goal slot that shows that object alone."""
    out: dict[int, dict[int, int]] = {}
    for b, slots in prep.goal_set.items():
        for s in slots:
            if len(prep.shows[s]) == 1:
                out.setdefault(b, {}).setdefault(prep.shows[s][0], s)
    return out


def held_pairs(prep: Prepared) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Validation pairs: each grasp that held one object of its bin's goals (not a goal's own grasp), with each
    of the bin's single-object goals (at least two of them). Returns grasp, slot, match and pair-group arrays.
    """
    goals = single_goals(prep)
    own = set(s for slots in prep.goal_set.values() for s in slots)
    d = prep.data
    grasps, slots, match, group = [], [], [], []
    for i in np.flatnonzero(d["grasped"]):
        b, shows = int(d["bin"][i]), prep.shows[int(prep.slot[i])]
        by_object = goals.get(b, {})
        if int(prep.slot[i]) in own or len(shows) != 1 or shows[0] not in by_object or len(by_object) < 2:
            continue
        for o, s in by_object.items():
            grasps.append(int(i))
            slots.append(s)
            match.append(o == shows[0])
            group.append(int(i))
    return np.array(grasps, np.int64), np.array(slots, np.int64), np.array(match, bool), np.array(group)


def auc(scores: np.ndarray, positive: np.ndarray) -> float:
    """The ROC AUC (Mann-Whitney, ties counted half)."""
    pos, neg = scores[positive], scores[~positive]
    if len(pos) == 0 or len(neg) == 0:
        return float("nan")
    order = np.argsort(np.concatenate([pos, neg]), kind="mergesort")
    ranks = np.empty(len(order))
    allv = np.concatenate([pos, neg])[order]
    ranks[order] = np.arange(1, len(order) + 1)
    # average ranks of ties
    _, inverse, counts = np.unique(allv, return_inverse=True, return_counts=True)
    sums = np.bincount(inverse, weights=ranks[order])
    ranks[order] = (sums / counts)[inverse]
    return float((ranks[:len(pos)].sum() - len(pos) * (len(pos) + 1) / 2) / (len(pos) * len(neg)))


def top1(scores: np.ndarray, match: np.ndarray, group: np.ndarray) -> float:
    """The share of groups whose matching pair scores highest."""
    hits = []
    for g in np.unique(group):
        k = group == g
        hits.append(bool(match[k][np.argmax(scores[k])]))
    return float(np.mean(hits)) if hits else float("nan")


def cell_top1(prep: Prepared, vectors: np.ndarray, slot_index: dict[int, int]) -> float:
    """The share of (scene, goal) pairs where the goal's object holds the heatmap's best cell among the scene's
    objects; ``vectors`` are the goal vectors of the slots ``slot_index`` maps to rows.
    """
    goals = single_goals(prep)
    hits = []
    d = prep.data
    grid = prep.maps.shape[-1]
    for i in range(prep.n):
        by_object = goals.get(int(d["bin"][i]), {})
        if len(by_object) < 2:
            continue
        mask = d["mask"][i]
        f = mask.shape[0] // grid
        cells = mask.reshape(grid, f, grid, f).transpose(0, 2, 1, 3).reshape(grid, grid, f * f)
        present = [o for o in np.unique(mask) if o >= 0]
        if len(present) < 2:
            continue
        owns = {o: (cells == o).any(-1) for o in present}
        fmap = prep.maps[i].astype(np.float32)
        for o, s in by_object.items():
            if o not in owns:
                continue
            heat = np.tensordot(vectors[slot_index[s]], fmap, axes=(0, 0))
            best = max(present, key=lambda p: heat[owns[p]].max())
            hits.append(best == o)
    return float(np.mean(hits)) if hits else float("nan")


def evaluate(model: StudyCritic, prep: Prepared) -> dict[str, float]:
    """``auc``, ``top1`` and ``cell_top1`` on a held-out set."""
    grasps, slots, match, group = held_pairs(prep)
    scores = model.match_scores(prep, grasps, slots)
    all_slots = np.array(sorted({s for b in single_goals(prep).values() for s in b.values()}), np.int64)
    vectors = model.goal_vectors(prep, all_slots)
    return {"auc": auc(scores, match), "top1": top1(scores, match, group),
            "cell_top1": cell_top1(prep, vectors, {int(s): k for k, s in enumerate(all_slots)}),
            "pairs": int(len(grasps)), "grasps": int(len(np.unique(group)))}


def run_variant(name: str, variant: dict[str, Any], scheme_name: str, train: Prepared, vals: dict[str, Prepared],
                steps: int, eval_every: int, seed: int) -> dict[str, Any]:
    """Train one variant offline on ``train`` and measure it on ``vals`` every ``eval_every`` steps."""
    scheme = label_schemes()[scheme_name]
    tuples = tuples_of(train, scheme, bool(variant.get("all_goals")))
    if variant.get("factor"):
        tuples = tuples[train.data["grasped"][tuples[:, 0].astype(np.int64)]]
    model = StudyCritic(variant, seed)
    rng = np.random.default_rng(seed)
    curve: list[dict[str, Any]] = []
    losses: list[float] = []
    start = time.perf_counter()
    for step in range(1, steps + 1):
        losses.append(model.step(train, tuples, rng))
        if step % eval_every == 0 or step == steps:
            row: dict[str, Any] = {"step": step, "loss": float(np.mean(losses[-eval_every:]))}
            row.update({split: evaluate(model, p) for split, p in vals.items()})
            curve.append(row)
            print(f"  {name}/{scheme_name} n={train.n} step {step}: loss {row['loss']:.3f} " + " ".join(
                f"{split} auc {row[split]['auc']:.3f} top1 {row[split]['top1']:.3f} cell {row[split]['cell_top1']:.3f}"
                for split in vals), flush=True)
    return {"variant": name, "settings": variant, "labels": scheme_name, "grasps": train.n,
            "tuples": int(len(tuples)), "positive_share": float((tuples[:, 2] == 1).mean()), "steps": steps,
            "wall_s": time.perf_counter() - start, "curve": curve, "final": curve[-1],
            "best": max(curve, key=lambda r: r["val_seen"]["top1"]) if "val_seen" in vals else curve[-1]}


def prepare(name: str, limit: int | None, model: Any) -> Prepared:
    """Dataset ``name`` (its first ``limit`` grasps) with ``model``'s scene maps."""
    data = load(name, limit)
    return Prepared(data, scene_maps(data["scene"], model))


def study(args: argparse.Namespace) -> dict[str, Any]:
    """Every (size, variant, labels) run not yet in ``args.out``, each written as it finishes."""
    import torch

    from g2v_sb3.representation.embedding import Grasp2Vec

    torch.set_num_threads(args.threads)
    model = Grasp2Vec.pretrained(image_size=64).eval()
    vals = {f"val_{s}": prepare(f"val_{s}", args.val_limit, model) for s in ("seen", "novel")}
    path = Path(args.out)
    results: dict[str, Any] = json.loads(path.read_text()) if path.exists() else {"runs": []}
    results["command"] = "python benchmarks/goal_critic_study.py " + " ".join(args.argv)
    done = {(r["variant"], r["labels"], r["grasps_limit"]) for r in results["runs"]}
    for size in args.sizes:
        train = prepare("train", size, model)
        for name in args.variants:
            for scheme in args.labels:
                if (name, scheme, size) in done:
                    continue
                row = run_variant(name, VARIANTS[name], scheme, train, vals, args.steps, args.eval_every, args.seed)
                row["grasps_limit"] = size
                results["runs"].append(row)
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_text(json.dumps(results, indent=1))
    return results


def main(argv: list[str] | None = None) -> None:
    """Collect and/or run the study from the command line."""
    import sys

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
    parser.add_argument("--out", default=str(RESULTS / "goal_critic_study.json"))
    args = parser.parse_args(argv)
    args.argv = sys.argv[1:] if argv is None else list(argv)
    if args.collect:
        collect("train", args.collect, args.workers)
    if args.collect_val:
        collect("val_seen", args.collect_val, args.workers)
        collect("val_novel", args.collect_val, args.workers)
    if args.sizes:
        study(args)


if __name__ == "__main__":
    main()
