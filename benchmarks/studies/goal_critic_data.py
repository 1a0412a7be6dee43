"""The goal-critic study's data and measures (:mod:`benchmarks.studies.goal_critic_study` trains the critics).

The data: Algorithm 1's grasps collected once under ``out/study/`` (its goal phase and instance phase, every grasp
the indiscriminate grasper's), loaded as arrays, and :class:`Prepared` with the frozen scene maps, the goal slots
and each bin's goal set; the labels are Algorithm 1's own (:func:`tuples_of`). The measures read the held-out
bins' identities and masks (evaluation only): :func:`held_pairs` and :func:`top1` (``top1``, ``auc``),
:func:`cell_top1`, and :func:`object_queries` (the candidate grasps of ``grasp_top1``).
"""

from __future__ import annotations

import dataclasses
import functools
import multiprocessing as mp
import time
from pathlib import Path
from typing import Any

import numpy as np

DATA = Path("out/study")
#: Bins of each dataset come from ``bin_seed(seed, 0, b)`` with these seeds (training, and held-out bins).
SEEDS = {"train": 0, "val_seen": 2718, "val_novel": 3141}
SPLITS = {"train": "train", "val_seen": "train", "val_novel": "test"}
BINS_PER_FILE = 10
#: ``grasp_top1``'s chance on the held-out sets (one over the scene's objects, averaged: 0.208 seen, 0.203 novel).
CHANCE = 0.21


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


#: Height (metres) above the floor at which a grasp's (x, y) is projected into the scene image.
GRASP_HEIGHT = 0.02


def grasp_pixels(actions: np.ndarray) -> np.ndarray:
    """``[N, 2]`` (row, col) of the scene image where pose actions' grasp centres appear (the env's fixed scene
    camera, its calibration read once from the env, as a robot knows its camera's).
    """
    lo, hi, height, calibration = _scene_geometry()
    xy = lo + (np.asarray(actions, np.float64)[:, :2] + 1.0) / 2.0 * (hi - lo)
    points = np.concatenate([xy, np.full((len(xy), 1), height)], axis=1)
    return calibration.points_to_pixels(points).astype(np.float32)


@functools.cache
def _scene_geometry() -> tuple[np.ndarray, np.ndarray, float, Any]:
    """The pose workspace's corners, the grasp height and the scene camera's calibration (read once)."""
    from g2v_sb3.instance.algorithm1.config import make_env

    env = make_env("train", study_config(0))
    try:
        _, info = env.reset(seed=0)
        base: Any = env.unwrapped
        lo, hi = base.pose_workspace
        return lo, hi, float(base.world.floor_z + GRASP_HEIGHT), info["scene_calibration"]
    finally:
        env.close()


def pixel_to_action_map() -> np.ndarray:
    """``[3, 2]``: the affine map from (1, row, col) to the action's (x, y), fitted to :func:`grasp_pixels` on a
    grid of actions (the top-down camera's projection is affine to a fraction of a pixel over the tray).
    """
    grid = np.stack(np.meshgrid(np.linspace(-1, 1, 11), np.linspace(-1, 1, 11)), -1).reshape(-1, 2)
    pixels = grasp_pixels(np.concatenate([grid, np.zeros((len(grid), 1))], axis=1))
    coef, *_ = np.linalg.lstsq(np.c_[np.ones(len(grid)), pixels], grid, rcond=None)
    return coef

def label_schemes() -> dict[str, Any]:
    """Row 2's labels (PL with the oracle's scores) and row 6's (PL + ES)."""
    from g2v_sb3.reward.labels import LabelScheme

    return {"oracle": LabelScheme(pl=True, es=True, oracle=True), "pl_es": LabelScheme(pl=True, es=True)}


class Prepared:
    """A dataset's frozen scene maps, its goal slots (the outcomes of held grasps) and each bin's goal set."""

    def __init__(self, data: dict[str, np.ndarray], maps: np.ndarray) -> None:
        self.data, self.maps = data, maps
        self.n = len(data["bin"])
        self.pixels = np.zeros((self.n, 2), np.float32)  # grasp pixels, set by :func:`prepare`
        held = data["grasped"]
        self.slot = np.full(self.n, -1, np.int64)
        self.slot[held] = np.arange(int(held.sum()))
        self.goal_images = data["outcome"][held]
        self.goal_emb = data["emb"][held]
        self.shows = [tuple(int(o) for o in h if o >= 0) for h in data["held"][held]]
        # a bin's goal set: the slots of its goal phase's holds
        self.goal_set: dict[int, list[int]] = {}
        for i in np.flatnonzero(held & data["goal_phase"]):
            self.goal_set.setdefault(int(data["bin"][i]), []).append(int(self.slot[i]))

    @functools.cached_property
    def queries(self) -> tuple[np.ndarray, ...]:
        """:func:`object_queries` (made once: every evaluation reads the same)."""
        return object_queries(self)

    def records(self) -> list[dict[str, Any]]:
        """The grasps as the collector's records (for :class:`TupleStore`'s labels)."""
        d = self.data
        return [{"bin": int(d["bin"][i]), "k": int(d["k"][i]), "scene": d["scene"][i], "action": d["action"][i],
                 "grasped": bool(d["grasped"][i]), "held": tuple(int(o) for o in d["held"][i] if o >= 0),
                 "goal": int(d["goal"][i]), "other": -1, "outcome": d["outcome"][i] if d["grasped"][i] else None,
                 "emb": d["emb"][i], "source": "goal_phase" if d["goal_phase"][i] else "instance"}
                for i in range(self.n)]


def scene_maps(images: np.ndarray, model: Any) -> np.ndarray:
    """``phi_spatial`` of ``[N, H, W, 3]`` scenes, float16, in batches."""
    import torch

    with torch.no_grad():
        return np.concatenate([model.scene_spatial(images[i:i + 256]).half().numpy()
                               for i in range(0, len(images), 256)])


def tuples_of(prep: Prepared, scheme: Any, all_goals: bool) -> np.ndarray:
    """``[T, 3]`` (grasp, goal slot, reward) tuples: Algorithm 1's labels (:class:`TupleStore`, the learner's own
    rules), with ``all_goals`` its ``label_goal_set`` (every goal of the bin's set labelled after each hold).
    """
    from g2v_sb3.instance.algorithm1.learner import TupleStore

    config = dataclasses.replace(study_config(0), labels=scheme, label_goal_set=all_goals)
    store = TupleStore(config, lambda images: np.zeros((len(images), 1), np.float16))
    store.add_chunk(prep.records())
    return np.asarray(store.tuples, np.float64).reshape(-1, 3)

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


def object_queries(prep: Prepared, every: int = 3,
                   min_pixels: int = 8) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``grasp_top1``'s candidate grasps: for every ``every``-th scene of ``prep`` showing two or more objects (at
    least ``min_pixels`` pixels each) and each of its bin's single-object goals whose object it shows, one grasp at
    each shown object's pixel centre. Returns the candidates' record, goal slot, pixel and query index, and each
    query's goal candidate (its index among the query's candidates).
    """
    goals = single_goals(prep)
    d = prep.data
    rows: list[int] = []
    slots: list[int] = []
    pixels: list[np.ndarray] = []
    query: list[int] = []
    goal_index: list[int] = []
    for i in range(0, prep.n, every):
        ids, counts = np.unique(d["mask"][i], return_counts=True)
        present = [int(o) for o, c in zip(ids, counts, strict=True) if o >= 0 and c >= min_pixels]
        if len(present) < 2:
            continue
        centres = [np.argwhere(d["mask"][i] == o).mean(0) for o in present]
        for o, s in goals.get(int(d["bin"][i]), {}).items():
            if o not in present:
                continue
            for c in centres:
                rows.append(i)
                slots.append(s)
                pixels.append(c)
                query.append(len(goal_index))
            goal_index.append(present.index(o))
    return (np.array(rows, np.int64), np.array(slots, np.int64), np.array(pixels, np.float32).reshape(-1, 2),
            np.array(query, np.int64), np.array(goal_index, np.int64))

def prepare(name: str, limit: int | None, model: Any) -> Prepared:
    """Dataset ``name`` (its first ``limit`` grasps) with ``model``'s scene maps."""
    data = load(name, limit)
    prep = Prepared(data, scene_maps(data["scene"], model))
    prep.pixels = grasp_pixels(data["action"])
    return prep

