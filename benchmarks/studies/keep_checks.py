"""Which keep check rejects a wrong novel object without losing the right ones?

``LocalisingGrasper`` keeps a grasp when the cosine of the outcome's embedding and the goal's reaches 0.7 (calibrated
on seen objects). On novel objects it keeps the wrong one in 11-15 % of trials. This study runs the grasper's trials
with a check that never keeps (every trial makes its 5 grasps) and records, for every grasp that held something, the
images the method sees at its decision (the scene before and after the grasp, the outcome, the goal) and what it
lifted (simulation truth, to score). A check decides from one grasp's record only, so the trial that check would make
is exactly the never-keep trial cut at the first grasp it keeps (the grasps before it were dropped by it too, and the
grasper's later heatmaps steer away from dropped outcomes either way). Every check is therefore compared on the same
trials at no simulation cost, and the 0.7 cosine replays the committed ``localise_grasp.py`` rows trial by trial.

Evidence per held grasp (the default embedding; ``g`` the goal vector, ``o`` the outcome's unit embedding):

- ``cosine``: ``cos(o, g)``, today's check;
- ``colour``: the overlap of the colour histograms of the outcome's and the goal's object pixels
  (:func:`g2v_sb3.instance.outcome_check.colour_overlap`);
- ``gone``: how much of the goal's heatmap peak left the bin, ``1 - max H_after / max H_before`` (``H`` the goal's
  heatmap on the scene before / after the grasp, both on the same camera): the goal's object, lifted, is no longer
  there;
- ``arith``: ``cos(phi_s(before) - phi_s(after), g)``, the paper's embedding arithmetic, the removed object's
  embedding against the goal;
- ``agree``: the correlation of the outcome's heatmap and the goal's on the scene before (the two light up the same
  object);
- ``margin``: ``cos(o, g)`` minus the outcome's best cosine with the heatmap cells far from the goal's peak.

A check is a threshold on one of them, or on a logistic combination fitted on seen tuning grasps (right against
wrong object). Each threshold is calibrated on seen tuning trials only: of those that keep the wrong object in at most
``--max-wrong`` of them, the one that succeeds most often (the paper's check at 0.7 keeps the wrong object in 1.7 % of
seen evaluation trials). Novel tuning trials and the evaluation trials are read at that threshold.

Usage (tuning bins at seed offset 5000, then the evaluation bins of ``localise_grasp.py``; ~10 min each on 2 cores)::

    python benchmarks/studies/keep_checks.py collect --seed-offset 5000 --trials 250 --out out/keep_checks/tune
    python benchmarks/studies/keep_checks.py collect --seed-offset 0 --trials 300 --out out/keep_checks/eval
    python benchmarks/studies/keep_checks.py analyse --tune out/keep_checks/tune --eval out/keep_checks/eval

Writes ``benchmarks/studies/results/keep_checks.json``; the records stay in ``out/keep_checks/``.
"""

from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

if __package__ in (None, ""):  # run as `python benchmarks/studies/<name>.py`: the checkout's root on the path
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import g2v_envs  # noqa: F401,E402  (registers the ids)
from benchmarks.common import paired_difference, results_path, roc_auc, write_results  # noqa: E402
from benchmarks.localise_grasp import SEEDS, SPLITS  # noqa: E402
from benchmarks.studies.flags import parent_parser  # noqa: E402
from g2v_envs.scripted import reset_with_outcome_goals  # noqa: E402
from g2v_sb3.instance.grasp_critic import load_critic  # noqa: E402
from g2v_sb3.instance.localise import LocalisingGrasper  # noqa: E402
from g2v_sb3.instance.outcome_check import colour_overlap  # noqa: E402
from g2v_sb3.representation.embedding import Grasp2Vec  # noqa: E402
from g2v_sb3.weights import existing_weight_path  # noqa: E402

FEATURES = ("cosine", "colour", "gone", "arith", "agree", "margin")
MAX_ATTEMPTS = 5


class RecordingEnv(gym.Wrapper):
    """Keeps the scene each grasp left (the observation of its step), so the record has the scene after."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.after: list[np.ndarray] = []

    def step(self, action: Any) -> Any:
        """The env's step, its scene kept."""
        out = self.env.step(action)
        self.after.append(np.asarray(out[0]["observation"]).copy())
        return out


def collect_split(job: tuple[str, int, int, int, str, str]) -> str:
    """Run one split's never-keep trials (``job``: split, first trial, trials, seed offset, critic name, out);
    writes an ``.npz`` of every attempt and returns its path.
    """
    split, first, n_trials, offset, critic_name, out = job
    torch.set_num_threads(1)
    env = RecordingEnv(gym.make("g2v/KukaInstanceGrasp-v0", object_split=split, image_size=64, outcome_size=64,
                                n_objects=6, control="pose", depth=True, after_grasp="return"))
    model = Grasp2Vec.pretrained(image_size=64)
    critic = load_critic(existing_weight_path(critic_name))
    grasper = LocalisingGrasper(model, threshold=1.0, max_attempts=MAX_ATTEMPTS, critic=critic)
    rows: dict[str, list[Any]] = {k: [] for k in ("seed", "attempt", "held", "hits_goal", "seed_on_goal", "goal",
                                                   "outcome", "before", "after")}
    for t in range(first, first + n_trials):
        seed = SEEDS[split] + offset + t
        start = reset_with_outcome_goals(env, seed, 1)
        if start is None:
            continue
        obs, info, images, ids = start
        env.after = []
        trial = grasper.run(env, obs, info, goal_images=np.stack(images), goal_objects=ids)
        for k, a in enumerate(trial.attempts):
            rows["seed"].append(seed)
            rows["attempt"].append(k)
            rows["held"].append(a.grasp_success)
            rows["hits_goal"].append(bool(set(a.held_objects) & set(ids)))
            rows["seed_on_goal"].append(a.seed_object in ids)
            rows["goal"].append(images[0])
            rows["outcome"].append(a.outcome)
            rows["before"].append(a.scene)
            rows["after"].append(env.after[k])
    env.close()
    path = Path(out) / f"{split}_{first:04d}.npz"
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **{k: np.asarray(v) for k, v in rows.items()})
    return str(path)


def collect(args: argparse.Namespace) -> None:
    """Every split's trials, in chunks (one file a chunk: a chunk already written is kept)."""
    chunk = args.chunk
    jobs = [(split, first, min(chunk, args.trials - first), args.seed_offset, args.grasp_critic, args.out)
            for split in SPLITS for first in range(0, args.trials, chunk)]
    todo = [j for j in jobs if not (Path(args.out) / f"{j[0]}_{j[1]:04d}.npz").is_file()]
    print(f"{len(jobs)} chunks, {len(todo)} to run, {args.workers} worker(s)", flush=True)
    start = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        for path in pool.map(collect_split, todo):
            print(f"{time.perf_counter() - start:7.0f} s  {path}", flush=True)


def load(folder: str, split: str) -> dict[str, np.ndarray]:
    """One split's records, every chunk in order."""
    files = sorted(Path(folder).glob(f"{split}_*.npz"))
    if not files:
        raise FileNotFoundError(f"no {split}_*.npz records in {folder}: run `keep_checks.py collect` first")
    parts = [dict(np.load(f)) for f in files]
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


@torch.no_grad()
def features(model: Grasp2Vec, rec: dict[str, np.ndarray], batch: int = 128) -> dict[str, np.ndarray]:
    """Every check's evidence for every attempt (NaN where the grasp held nothing)."""
    n = len(rec["seed"])
    out = {k: np.full(n, np.nan) for k in FEATURES}
    idx = np.flatnonzero(rec["held"])
    for s in range(0, len(idx), batch):
        i = idx[s:s + batch]
        g = _unit(model.embed_outcome(rec["goal"][i]))
        o = _unit(model.embed_outcome(rec["outcome"][i]))
        sb, sa = model.scene_spatial(rec["before"][i]), model.scene_spatial(rec["after"][i])  # [B, D, h, w]
        hb = torch.einsum("bd,bdhw->bhw", g, sb).flatten(1)
        ha = torch.einsum("bd,bdhw->bhw", g, sa).flatten(1)
        ho = torch.einsum("bd,bdhw->bhw", o, sb).flatten(1)
        out["cosine"][i] = (o * g).sum(1).numpy()
        out["colour"][i] = [colour_overlap(rec["outcome"][j], rec["goal"][j]) for j in i]
        peak = hb.max(1).values
        out["gone"][i] = (1.0 - ha.max(1).values / peak.clamp_min(1e-6)).numpy()
        diff = model.embed_scene(rec["before"][i]) - model.embed_scene(rec["after"][i])
        out["arith"][i] = (_unit(diff) * g).sum(1).numpy()
        out["agree"][i] = _corr(hb, ho).numpy()
        # cells far from the goal's peak: below half the peak's height (the goal's blob left out)
        far = hb < 0.5 * peak[:, None]
        cells = _unit_cells(sb)  # [B, hw, D]
        other = torch.einsum("bd,bkd->bk", o, cells).masked_fill(~far, -2.0).max(1).values
        out["margin"][i] = ((o * g).sum(1) - other).numpy()
    return out


def _unit(z: torch.Tensor) -> torch.Tensor:
    return z / z.norm(dim=-1, keepdim=True).clamp_min(1e-8)


def _unit_cells(spatial: torch.Tensor) -> torch.Tensor:
    return _unit(spatial.flatten(2).transpose(1, 2))


def _corr(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    a, b = a - a.mean(1, keepdim=True), b - b.mean(1, keepdim=True)
    return (a * b).sum(1) / (a.norm(dim=1) * b.norm(dim=1)).clamp_min(1e-8)


def trials(rec: dict[str, np.ndarray], score: np.ndarray, threshold: float) -> dict[int, tuple[int, int, int]]:
    """Per trial (bin seed): (success, wrong kept, success at the first grasp) with the check ``score >= threshold``
    on held grasps, within 5 grasps (a trial's attempts are consecutive records, in order).
    """
    seeds, n = rec["seed"], len(rec["seed"])
    uniq, starts = np.unique(seeds, return_index=True)
    if np.any(np.diff(np.sort(starts)) <= 0) or not np.all(np.diff(seeds[np.sort(starts)]) != 0):
        raise ValueError("records out of order: expected each trial's attempts together")
    keep = rec["held"].astype(bool) & (score >= threshold)
    order = np.argsort(starts)
    first = np.minimum.reduceat(np.where(keep, np.arange(n), n), starts[order])
    out: dict[int, tuple[int, int, int]] = {}
    for seed, f in zip(uniq[order], first, strict=True):
        if f == n:
            out[int(seed)] = (0, 0, 0)
        else:
            hit = int(rec["hits_goal"][f])
            out[int(seed)] = (hit, 1 - hit, int(hit and rec["attempt"][f] == 0))
    return out


def summary(per: dict[int, tuple[int, int, int]]) -> dict[str, float]:
    """Success, wrong kept and success at the first grasp: shares of the trials."""
    v = np.array(list(per.values()), dtype=float)
    return {"success": float(v[:, 0].mean()), "wrong_kept": float(v[:, 1].mean()),
            "success_1_attempt": float(v[:, 2].mean()), "trials": len(v)}


def calibrate(rec: dict[str, np.ndarray], score: np.ndarray, max_wrong: float) -> float:
    """The threshold (among the held grasps' scores) whose trials succeed most often while keeping the wrong object
    in at most ``max_wrong`` of them; ties go to fewer wrong kept, then to the lower threshold.
    """
    best: tuple[float, float, float] | None = None
    for thr in np.unique(score[np.isfinite(score)]):
        s = summary(trials(rec, score, float(thr)))
        if s["wrong_kept"] <= max_wrong:
            key = (s["success"], -s["wrong_kept"], -float(thr))
            best = key if best is None or key > best else best
    return float("inf") if best is None else -best[2]


def fit_logistic(x: np.ndarray, y: np.ndarray, steps: int = 3000, l2: float = 1e-3) -> np.ndarray:
    """Weights (last: bias) of a logistic regression on standardised columns, by Newton's method."""
    mu, sd = x.mean(0), x.std(0) + 1e-8
    z = np.column_stack([(x - mu) / sd, np.ones(len(x))])
    w = np.zeros(z.shape[1])
    for _ in range(50):
        p = 1 / (1 + np.exp(-z @ w))
        grad = z.T @ (p - y) + l2 * w
        hess = (z * (p * (1 - p))[:, None]).T @ z + l2 * np.eye(len(w))
        w -= np.linalg.solve(hess, grad)
    return np.concatenate([w[:-1] / sd, [w[-1] - (w[:-1] / sd) @ mu]])


def analyse(args: argparse.Namespace) -> dict[str, Any]:
    """Each check calibrated on seen tuning trials, read on novel tuning trials and on the evaluation trials."""
    model = Grasp2Vec.pretrained(image_size=64)
    sets = {(name, split): load(folder, split) for name, folder in (("tune", args.tune), ("eval", args.eval))
            if folder for split in SPLITS}
    feats = {key: features(model, rec) for key, rec in sets.items()}
    separation = {}
    for (name, split), f in feats.items():
        rec = sets[(name, split)]
        held = rec["held"].astype(bool)
        right, wrong = held & rec["hits_goal"], held & ~rec["hits_goal"]
        separation[f"{name}_{SPLITS[split]}"] = {k: roc_auc(f[k][held], right[held]) for k in FEATURES} | {
            "held_grasps": int(held.sum()), "wrong_object_share": float(wrong.sum() / max(1, held.sum()))}
    tune_seen, tune_feats = sets[("tune", "train")], feats[("tune", "train")]
    held = tune_seen["held"].astype(bool)
    checks: dict[str, Any] = {f: {"columns": [f], "weights": [1.0, 0.0]} for f in FEATURES}
    for combo in args.combos:
        cols = combo.split("+")
        x = np.column_stack([tune_feats[c][held] for c in cols])
        w = fit_logistic(x, tune_seen["hits_goal"][held].astype(float))
        checks["+".join(cols)] = {"columns": cols, "weights": w.tolist()}
    for f in ("colour", "gone", "margin"):  # today's check, and another on top of it
        checks[f"cosine0.70&{f}"] = {"columns": [f], "weights": [1.0, 0.0], "and_cosine": 0.7}
    rows: dict[str, Any] = {}
    for name, check in checks.items():
        thresholds = {"calibrated": calibrate(tune_seen, score(tune_feats, check), args.max_wrong)}
        if name == "cosine":
            thresholds["paper_0.70"] = 0.7
        for label, thr in thresholds.items():
            row: dict[str, Any] = {"threshold": thr, "check": check}
            for (set_name, split), rec in sets.items():
                row[f"{set_name}_{SPLITS[split]}"] = summary(trials(rec, score(feats[(set_name, split)], check), thr))
            rows[f"{name}@{label}"] = row
    # paired against today's check on every set
    base = "cosine@paper_0.70"
    paired: dict[str, Any] = {}
    for row_name, row in rows.items():
        if row_name == base:
            continue
        paired[row_name] = {}
        for (set_name, split), rec in sets.items():
            f = feats[(set_name, split)]
            a = trials(rec, score(f, row["check"]), row["threshold"])
            b = trials(rec, f["cosine"], 0.7)
            paired[row_name][f"{set_name}_{SPLITS[split]}"] = {
                "success": paired_difference({k: v[0] for k, v in a.items()}, {k: v[0] for k, v in b.items()}),
                "wrong_kept": paired_difference({k: v[1] for k, v in a.items()}, {k: v[1] for k, v in b.items()})}
    for row_name, row in rows.items():
        cells = "  ".join(f"{k} {v['success'] * 100:5.1f}/{v['wrong_kept'] * 100:4.1f}" for k, v in row.items()
                          if isinstance(v, dict) and "success" in v)
        print(f"{row_name:>32} thr {row['threshold']:+.3f}  {cells}")
    return write_results("keep_checks", {
        "command": "python benchmarks/studies/keep_checks.py " + " ".join(args.argv),
        "date": time.strftime("%Y-%m-%d"), "max_wrong_seen_tuning": args.max_wrong,
        "separation_auc": separation, "checks": rows, "paired_against_cosine_0.70": paired,
        "oracle_check": {f"{n}_{SPLITS[sp]}": summary(trials(r, r["hits_goal"].astype(float), 0.5))
                         for (n, sp), r in sets.items()},
        "cells": "success / wrong kept within 5 grasps (and at the first grasp), share of trials; the oracle check "
                 "keeps exactly the grasps that lifted the goal (what the trials' grasps allow)"}, out=args.out)


def score(f: dict[str, np.ndarray], check: dict[str, Any]) -> np.ndarray:
    """A check's score of every attempt: a linear combination of features (one feature: itself), and with
    ``and_cosine`` minus infinity where the cosine is below it (both must pass).
    """
    w = np.asarray(check["weights"])
    s = np.column_stack([f[c] for c in check["columns"]]) @ w[:-1] + w[-1]
    if "and_cosine" in check:
        s = np.where(f["cosine"] >= check["and_cosine"], s, -np.inf)
    return s


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    """Command-line arguments."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("collect", help="run never-keep trials and record every grasp")
    c.add_argument("--seed-offset", type=int, default=5000, help="added to localise_grasp.py's bin seeds")
    c.add_argument("--trials", type=int, default=250)
    c.add_argument("--chunk", type=int, default=50)
    c.add_argument("--grasp-critic", default="grasp_critic_64", help="the planner's grasp critic, by weights name")
    c.add_argument("--workers", type=int, default=2)
    c.add_argument("--out", required=True, help="folder of the records")
    a = sub.add_parser("analyse", help="compare the checks on recorded trials", parents=[parent_parser()])
    a.add_argument("--tune", required=True)
    a.add_argument("--eval", default=None)
    a.add_argument("--max-wrong", type=float, default=0.02)
    a.add_argument("--combos", nargs="*", default=["cosine+colour", "colour+gone", "cosine+colour+gone", "cosine+gone",
                            "cosine+colour+gone+arith+agree+margin"])
    a.add_argument("--out", default=None)
    args = p.parse_args(argv)
    args.argv = list(argv) if argv is not None else sys.argv[1:]
    if args.cmd == "analyse":
        args.out = str(args.out or results_path("keep_checks", args.results))
    return args


def main(argv: list[str] | None = None) -> Any:
    """Run the subcommand the arguments name."""
    args = parse(argv)
    return collect(args) if args.cmd == "collect" else analyse(args)


if __name__ == "__main__":
    main()
