"""Every grasp-critic candidate of a bin tried, with the bin's goals: the table that choice rules and grasp critics
are measured on without a policy in the loop.

For each seeded bin of Table 2's instance env (its preset's settings: 5 objects, ``physics="fast"``): the scene
image, depth and calibration; the grasp critic's candidates (:func:`~g2v_sb3.instance.grasp_critic.bin_inputs`, in
its order) with the shipped critic's ``P(hold)``; every candidate tried from the bin made afresh from its seed (each
is the bin's first grasp: the world is rebuilt on a seeded reset, so every try starts from the same state, checked
on the scene image) and the objects it lifted; the simulation's object mask of the scene (which object each
candidate aims at, for the analysis only); and, where asked, the bin's goals made as Table 2's evaluation makes
them (:func:`~g2v_sb3.instance.algorithm1.evaluation.outcome_goals`: outcome images of single objects).

A candidate's outcome does not depend on the goal, so each goal of a bin is a trial whose every choice is scored:
any rule that picks one candidate from ``(Q, P(hold), heatmap)`` is evaluated on these tables at no simulation cost
(``benchmarks/studies/choice_rules.py``). The same tables are grasp-critic training data under today's physics on
the instance env's bins (:func:`~g2v_sb3.instance.grasp_critic.training_arrays` reads them).

Bins are seeded by :func:`~g2v_envs.protocol.bin_seed` of Table 2's evaluation seed and a worker stream apart from
the evaluation's (default 7: the tuning bins of ``table2_eval.py hold-weight``). One file a bin, written whole (a
killed run resumes at the bin it was in); ``--workers`` processes share the bins.

Usage:
    python benchmarks/studies/candidate_outcomes.py --bins 150 --worker 7 --goals          # tuning bins
    python benchmarks/studies/candidate_outcomes.py --bins 400 --worker 8                  # grasp-critic data

Writes ``out/candidate_outcomes/<split>_w<worker>/bin_<index>.npz`` and a summary,
``benchmarks/studies/results/candidate_outcomes_<split>_w<worker>.json``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from benchmarks import common  # noqa: E402

#: Where the tables go (not committed: a study's data; its results are).
DATA = Path("out/candidate_outcomes")
#: Most objects one grasp lifts that a table records (the rest are dropped; two is already rare).
MAX_HELD = 3


def folder(split: str, worker: int, root: Path = DATA) -> Path:
    """The tables of a split and worker stream."""
    return root / f"{split}_w{worker}"


def collect_bin(env: Any, critic: Any, seed: int, goals: bool, n_goals: int = 3, max_goal_tries: int = 8
                ) -> dict[str, np.ndarray]:
    """One bin's table (see the module docstring): ``env`` is Table 2's instance env (``make_env``)."""
    from g2v_envs.info import lifted_objects
    from g2v_sb3.instance.algorithm1.evaluation import outcome_goals
    from g2v_sb3.instance.grasp_critic import bin_inputs

    base = env.unwrapped
    obs, info = env.reset(seed=seed)
    scene = np.asarray(obs["observation"]).copy()
    depth, cal = np.asarray(info["scene_depth"], np.float32), info["scene_calibration"]
    candidates, crops, scalars = bin_inputs(depth, cal, base.pose_workspace)
    p_hold = critic.probabilities(crops, scalars) if candidates else np.zeros(0, np.float32)
    goal_images, goal_ids = np.zeros((0, 64, 64, 3), np.uint8), np.zeros(0, np.int64)
    if goals:
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(5,)))  # as the evaluation draws them
        images, ids = outcome_goals(env, info, rng, n_goals, max_goal_tries)
        if ids:
            goal_images, goal_ids = np.stack(images).astype(np.uint8), np.asarray(ids, np.int64)
    held = np.full((len(candidates), MAX_HELD), -1, np.int64)
    success = np.zeros(len(candidates), bool)
    mask = np.full(depth.shape, -1, np.int16)
    for k, c in enumerate(candidates):
        again, _ = env.reset(seed=seed)
        if not np.array_equal(np.asarray(again["observation"]), scene):
            raise RuntimeError(f"bin seed {seed}: the reset before candidate {k} gave another scene; the table "
                               "needs every try to start from the same state")
        step_info = env.step(base.pose_action(c.plan.x, c.plan.y, c.plan.yaw))[4]
        success[k] = bool(step_info["grasp_success"])
        mask = np.asarray(step_info["pregrasp_mask"], np.int16)  # the simulation's objects, the same every try
        ids_up = lifted_objects(step_info) if success[k] else []
        held[k, :min(len(ids_up), MAX_HELD)] = ids_up[:MAX_HELD]
    plan = np.asarray([[c.plan.x, c.plan.y, c.plan.yaw] for c in candidates], np.float64).reshape(-1, 3)
    return {"bin_seed": np.uint64(seed), "scene": scene, "depth": depth, "intrinsics": np.asarray(cal.intrinsics),
            "camera_from_world": np.asarray(cal.camera_from_world), "workspace": np.asarray(base.pose_workspace),
            "object_ids": np.asarray(info["object_ids"], np.int64), "plan": plan,
            "kind": np.asarray([c.kind for c in candidates], np.int64),
            "pixel": np.asarray([c.plan.seed_pixel for c in candidates], np.int64).reshape(-1, 2),
            "action": np.asarray([base.pose_action(*p) for p in plan], np.float32).reshape(-1, 3),
            "p_hold": np.asarray(p_hold, np.float32), "grasp_success": success, "held": held,
            "goal_images": goal_images, "goal_ids": goal_ids, "mask": mask}


def _run(job: tuple[str, int, list[int], bool, str, str]) -> int:
    """Collect the bins ``job = (split, worker, indices, goals, folder, preset)`` not yet written; returns how many
    were written.
    """
    import torch

    from benchmarks.ablation import preset_config
    from g2v_envs.protocol import bin_seed
    from g2v_sb3.instance.algorithm1.config import EVALUATION_SEED, make_env
    from g2v_sb3.instance.grasp_critic import load_critic

    split, worker, indices, goals, out, preset = job
    torch.set_num_threads(1)
    env = make_env(split, preset_config(preset, "8u"))
    critic = load_critic()
    written = 0
    try:
        for b in indices:
            path = Path(out) / f"bin_{b:05d}.npz"
            if path.exists():
                continue
            table = collect_bin(env, critic, bin_seed(EVALUATION_SEED, worker, b), goals)
            tmp = path.with_name(path.stem + f".{os.getpid()}.tmp.npz")
            np.savez_compressed(tmp, **table)  # type: ignore[arg-type]
            tmp.replace(path)
            written += 1
    finally:
        env.close()
    return written


def load_tables(path: Path, n: int | None = None) -> list[dict[str, np.ndarray]]:
    """The tables of a folder, by bin index (the first ``n``)."""
    files = sorted(Path(path).glob("bin_*.npz"))[:n]
    return [dict(np.load(f)) for f in files]


def main(argv: list[str] | None = None) -> int:
    """Collect; returns the bins written."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--bins", type=int, default=150, help="bins (indices 0..bins-1 of the stream)")
    p.add_argument("--worker", type=int, default=7, help="the bin seeds' worker stream (2 is the evaluation's)")
    p.add_argument("--split", default="train", choices=("train", "test"), help="object split (train: seen)")
    p.add_argument("--goals", action="store_true", help="also make the bin's goals (Table 2's way)")
    p.add_argument("--workers", type=int, default=2, help="processes")
    p.add_argument("--preset", default="cpu10k", help="the Table 2 preset whose env settings to use")
    p.add_argument("--root", type=Path, default=DATA, help=f"where the tables go (default: {DATA})")
    p.add_argument("--results", type=Path, default=common.STUDIES_RESULTS,
                   help="folder of the summary JSON (default: benchmarks/studies/results)")
    args = p.parse_args(argv)
    if args.bins < 1 or args.workers < 1:
        p.error(f"--bins {args.bins}, --workers {args.workers}: expected at least 1")
    if args.worker == 2:
        p.error("--worker 2 is Table 2's evaluation stream: tables for choosing must come from other bins")
    out = folder(args.split, args.worker, args.root)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    jobs = [(args.split, args.worker, list(range(i, args.bins, args.workers)), args.goals, str(out), args.preset)
            for i in range(args.workers)]
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        written = sum(pool.map(_run, jobs))
    tables = load_tables(out, args.bins)
    n = sum(len(t["plan"]) for t in tables)
    held = sum(int(t["grasp_success"].sum()) for t in tables)
    print(f"{out}: {written} bins written ({len(tables)} in all), {n} candidates tried, {100 * held / max(n, 1):.1f} "
          f"% held, {time.perf_counter() - t0:.0f} s")
    goals = sum(len(t["goal_ids"]) for t in tables)
    common.write_results(f"candidate_outcomes_{out.name}", {
        "tables": out.as_posix(), "split": args.split, "worker": args.worker, "preset": args.preset,
        "bins": len(tables), "candidates": n, "held": held / max(n, 1), "goals": goals,
        "candidates_per_bin": [int(np.min([len(t["plan"]) for t in tables])), float(n / len(tables)),
                               int(np.max([len(t["plan"]) for t in tables]))]}, args.results)
    return written


if __name__ == "__main__":
    main()
