"""Do more yaw and offset samples on the chosen object make the grasp on it hold?

On the tuning bins' candidate tables (``candidate_outcomes.py --goals``), for each goal: a rule's (``--rule``) best
``--parents`` candidates, each turned and shifted (:func:`~g2v_sb3.instance.grasp_critic.perturbed_inputs`: 8 a
parent), every perturbed grasp tried from the bin made afresh, as the tables' own were. Then the rule chooses once
among the ordinary candidates alone and once among them and the perturbed ones (a perturbed grasp has its
parent's heatmap value, and its own ``Q`` and ``P(hold)``), on the same goals: paired.

Usage:
    python benchmarks/studies/dense_candidates.py --grasp-critic out/grasp_critic_fast_64.pt [--bins 75]

Writes ``out/candidate_outcomes/dense_<tables>/bin_<index>.npz`` (the perturbed outcomes, resumable) and
``benchmarks/studies/results/dense_candidates.json``.
"""

from __future__ import annotations

import argparse
import json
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
from benchmarks.studies import flags  # noqa: E402
from benchmarks.studies.candidate_outcomes import DATA, MAX_HELD, folder, load_tables  # noqa: E402

DEFAULT_RULE = '{"heat_gate": true, "heat_power": 0.5}'


def _calibration(t: dict[str, np.ndarray]) -> Any:
    from g2v_envs.cameras import CameraCalibration

    return CameraCalibration(t["intrinsics"], t["camera_from_world"], t["depth"].shape[1], t["depth"].shape[0])


def goal_evidence(policy: Any, critic: Any, t: dict[str, np.ndarray], parents_per_goal: int, rule: Any
                  ) -> tuple[list[Any], np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
    """A bin's ordinary candidates (made again), their ``P``, the parents (union over goals), the perturbed
    candidates' inputs, and per goal the ordinary candidates' ``(q, h)`` and its parents.
    """
    from g2v_sb3.instance.choice import candidate_evidence
    from g2v_sb3.instance.grasp_critic import bin_inputs

    ws = (t["workspace"][0], t["workspace"][1])
    candidates, crops, scalars = bin_inputs(t["depth"], _calibration(t), ws)
    p = critic.probabilities(crops, scalars).astype(np.float64)
    goals, parents = [], []
    for image in t["goal_images"]:
        q, h = candidate_evidence(policy, t["scene"], image, t["action"], t["pixel"])
        order = np.argsort(-rule.scores(q, p, h), kind="stable")[:parents_per_goal]
        goals.append({"q": q, "h": h, "parents": [int(i) for i in order]})
        parents += [int(i) for i in order if int(i) not in parents]
    return candidates, p, np.asarray(parents, np.int64), crops, goals


def _run(job: tuple[str, str, list[int], str, str, int, str]) -> int:
    """Try the perturbed grasps of the bins ``job`` names that are not written yet."""
    import torch

    from benchmarks.ablation import preset_config
    from g2v_envs.info import lifted_objects
    from g2v_sb3.instance.algorithm1.config import make_env
    from g2v_sb3.instance.choice import ChoiceRule
    from g2v_sb3.instance.critic import InstanceGraspPolicy
    from g2v_sb3.instance.grasp_critic import load_critic, perturbed_inputs

    tables, out, indices, critic_file, row, n_parents, rule_json = job
    torch.set_num_threads(1)
    env = make_env("train", preset_config("cpu10k", "8u"))
    base = env.unwrapped
    critic, policy = load_critic(Path(critic_file)), InstanceGraspPolicy.load(Path(row) / "best.pt")
    rule = ChoiceRule.from_dict(json.loads(rule_json))
    files = sorted(Path(tables).glob("bin_*.npz"))
    written = 0
    try:
        for b in indices:
            path = Path(out) / files[b].name
            if path.exists():
                continue
            t = dict(np.load(files[b]))
            if len(t["plan"]) == 0 or len(t["goal_ids"]) == 0:
                np.savez(path, parents=np.zeros(0, np.int64))
                continue
            candidates, _, parents, _, _ = goal_evidence(policy, critic, t, n_parents, rule)
            ws = (t["workspace"][0], t["workspace"][1])
            dense, _, _ = perturbed_inputs(t["depth"], _calibration(t), ws, [candidates[i] for i in parents],
                                           len(candidates))
            held = np.full((len(dense), MAX_HELD), -1, np.int64)
            success = np.zeros(len(dense), bool)
            for k, c in enumerate(dense):
                again, _ = env.reset(seed=int(t["bin_seed"]))
                if not np.array_equal(np.asarray(again["observation"]), t["scene"]):
                    raise RuntimeError(f"{files[b]}: the seeded reset gave another scene than the table's")
                step_info = env.step(base.pose_action(c.plan.x, c.plan.y, c.plan.yaw))[4]
                success[k] = bool(step_info["grasp_success"])
                lifted = lifted_objects(step_info) if success[k] else []
                held[k, :min(len(lifted), MAX_HELD)] = lifted[:MAX_HELD]
            plan = np.asarray([[c.plan.x, c.plan.y, c.plan.yaw] for c in dense])
            tmp = path.with_name(path.stem + f".{os.getpid()}.tmp.npz")
            np.savez_compressed(tmp, parents=parents, plan=plan, grasp_success=success, held=held)
            tmp.replace(path)
            written += 1
    finally:
        env.close()
    return written


def evaluate(tables: list[dict[str, np.ndarray]], dense: list[dict[str, np.ndarray]], policy: Any, critic: Any,
             rule: Any, n_parents: int) -> dict[str, Any]:
    """The rule among the ordinary candidates, and among them plus the perturbed ones, on the same goals."""
    from g2v_sb3.instance.choice import candidate_evidence
    from g2v_sb3.instance.grasp_critic import perturbed_inputs

    base_goal, dense_goal, base_aimed, dense_aimed, chose_perturbed = [], [], [], [], []
    for t, d in zip(tables, dense, strict=True):
        if len(d["parents"]) == 0:
            continue
        candidates, p, parents, _, goals = goal_evidence(policy, critic, t, n_parents, rule)
        ws = (t["workspace"][0], t["workspace"][1])
        made, crops, scalars = perturbed_inputs(t["depth"], _calibration(t), ws, [candidates[i] for i in parents],
                                                len(candidates))
        p_dense = critic.probabilities(crops, scalars).astype(np.float64)
        per = len(made) // len(parents)
        base = t["action"].shape[0]
        aim = t["mask"][t["pixel"][:, 0], t["pixel"][:, 1]]
        for g, goal_id, image in zip(goals, t["goal_ids"], t["goal_images"], strict=True):
            k = rule.choose(g["q"], p, g["h"])
            base_goal.append(bool((t["held"][k] == goal_id).any()))
            base_aimed.append(bool(aim[k] == goal_id))
            rows = [j * per + i for j, parent in enumerate(parents) if parent in g["parents"] for i in range(per)]
            owners = [int(parents[r // per]) for r in rows]
            actions = np.asarray([_action(made[r].plan, t) for r in rows], np.float32).reshape(-1, 3)
            q_d = candidate_evidence(policy, t["scene"], image, actions, t["pixel"][owners])[0] if rows \
                else np.zeros(0)
            q_all = np.concatenate([g["q"], q_d])
            p_all = np.concatenate([p, p_dense[rows]])
            h_all = np.concatenate([g["h"], g["h"][owners]])
            held_all = np.concatenate([t["held"], d["held"][rows]])
            aim_all = np.concatenate([aim, aim[owners]])
            j = rule.choose(q_all, p_all, h_all)
            dense_goal.append(bool((held_all[j] == goal_id).any()))
            dense_aimed.append(bool(aim_all[j] == goal_id))
            chose_perturbed.append(j >= base)
    a, b = np.array(base_goal, float), np.array(dense_goal, float)
    diff = b - a
    return {"goals": len(a), "ordinary": float(a.mean()), "dense": float(b.mean()), "difference": float(diff.mean()),
            "difference_se": float(diff.std(ddof=1) / np.sqrt(len(diff))),
            "chose_perturbed": float(np.mean(chose_perturbed)),
            "held_when_aimed_ordinary": _rate(base_goal, base_aimed),
            "held_when_aimed_dense": _rate(dense_goal, dense_aimed)}


def _action(plan: Any, t: dict[str, np.ndarray]) -> np.ndarray:
    """The env's pose action of a plan (as ``pose_action``: the workspace mapped to [-1, 1], yaw over pi/2)."""
    lo, hi = t["workspace"]
    xy = 2 * (np.array([plan.x, plan.y]) - lo) / (hi - lo) - 1
    yaw = (float(plan.yaw) + np.pi / 2) % np.pi - np.pi / 2
    return np.clip(np.array([xy[0], xy[1], yaw / (np.pi / 2)]), -1, 1)


def _rate(hit: list[bool], aimed: list[bool]) -> float:
    on = [h for h, a in zip(hit, aimed, strict=True) if a]
    return float(np.mean(on)) if on else float("nan")


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Collect the perturbed outcomes, evaluate, print and write."""
    import torch

    from g2v_sb3.instance.choice import ChoiceRule
    from g2v_sb3.instance.critic import InstanceGraspPolicy
    from g2v_sb3.instance.grasp_critic import load_critic

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], parents=[flags.parent_parser()])
    p.add_argument("--tables", type=Path, default=folder("train", 7, DATA))
    p.add_argument("--bins", type=int, default=75)
    p.add_argument("--grasp-critic", type=Path, required=True)
    p.add_argument("--row", type=Path, default=common.RESULTS_DIR / "ablation_cpu10k" / "row_8u")
    p.add_argument("--rule", default=DEFAULT_RULE, help="the rule's settings as JSON")
    p.add_argument("--parents", type=int, default=2, help="the rule's best candidates a goal that get perturbed")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    out = args.tables.parent / f"dense_{args.tables.name}"
    out.mkdir(parents=True, exist_ok=True)
    n = min(args.bins, len(list(args.tables.glob("bin_*.npz"))))
    t0 = time.perf_counter()
    jobs = [(str(args.tables), str(out), list(range(i, n, args.workers)), str(args.grasp_critic), str(args.row),
             args.parents, args.rule) for i in range(args.workers)]
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        written = sum(pool.map(_run, jobs))
    torch.set_num_threads(1)
    tables = load_tables(args.tables, n)
    dense = [dict(np.load(out / f"bin_{int(i):05d}.npz")) for i in range(n)]
    rule = ChoiceRule.from_dict(json.loads(args.rule))
    result = evaluate(tables, dense, InstanceGraspPolicy.load(args.row / "best.pt"), load_critic(args.grasp_critic),
                      rule, args.parents)
    result.update(rule=rule.to_dict(), parents=args.parents, bins=n, written=written,
                  grasp_critic=common.repo_relative(args.grasp_critic), wall_s=time.perf_counter() - t0)
    print(json.dumps(result, indent=1))
    common.write_results("dense_candidates", result, args.results, out=args.out)
    return result


if __name__ == "__main__":
    main()
