"""Seeded rollouts, recorded and compared: the check that a speed change left every outcome as it was.

For each env (``g2v/KukaBinGrasp-v0`` and ``g2v/KukaInstanceGrasp-v0``) and each control (``pose``, ``continuous``,
``discrete``), and for the collector's setting (pose grasps, objects removed), runs chains of episodes: a seeded
``reset`` (a new bin), then unseeded episodes that go on in the same bin (the grasped object dropped back), with
actions from a seeded generator (pose control: every third grasp scripted, the rest uniform). Every episode records
what it lifted (``grasp_success``, ``grasped_object``, ``held_objects``, the reward) and a SHA-1 of every image it
produced: each observation (scene, goal and outcome images), ``pregrasp_scene``, ``pregrasp_mask``,
``postgrasp_scene``, ``outcome_image`` and ``scene_depth``. The record goes to a JSON with the git commit;
``--compare`` checks it against a recorded one (exit status 1 where any episode differs).

    python benchmarks/studies/rollout_identity.py --out benchmarks/studies/results/rollout_identity_fast.json   # record
    python benchmarks/studies/rollout_identity.py --compare benchmarks/studies/results/rollout_identity_fast.json
    python benchmarks/studies/rollout_identity.py --physics reference --compare ...rollout_identity_reference.json
    python benchmarks/studies/rollout_identity.py --chains 2 --compare ...   # a quick look (a prefix of the record)
"""

from __future__ import annotations

import hashlib
import json
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

if __package__ in (None, ""):  # run as `python benchmarks/studies/<name>.py`: the checkout's root on the path
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import g2v_envs
from benchmarks.common import STUDIES_RESULTS, results_path, write_results
from benchmarks.studies.flags import parse_script_args
from g2v_envs.scripted import scripted_pose_action

RESULTS = results_path("rollout_identity", STUDIES_RESULTS)
CONTROLS = ("pose", "continuous", "discrete")


@dataclass
class Args:
    """Benchmark settings."""

    chains: int = 20
    """seeded chains per (env, control)"""
    episodes_per_chain: int = 6
    """episodes per chain: the seeded one, then unseeded ones in the same bin"""
    n_objects: int = 5
    """objects per bin"""
    image_size: int = 48
    """scene and outcome image side (pixels)"""
    seed: int = 0
    """first seed of the chains"""
    physics: str = "fast"
    """the envs' physics: ``fast`` (recorded in rollout_identity_fast.json) or ``reference`` (in
    rollout_identity_reference.json, recorded at bca53d6 before the setting existed)"""
    compare: Path | None = None
    """a recorded JSON to compare against (its first ``chains`` chains); None: only record"""
    out: Path = RESULTS
    """where the JSON goes"""


def _digest(value: Any) -> str:
    arr = np.ascontiguousarray(np.asarray(value))
    return hashlib.sha1(arr.dtype.str.encode() + str(arr.shape).encode() + arr.tobytes()).hexdigest()[:16]


def _images(obs: Any, info: dict[str, Any]) -> dict[str, str]:
    out: dict[str, str] = {}
    if isinstance(obs, dict):
        out.update({f"obs.{k}": _digest(v) for k, v in sorted(obs.items())})
    else:
        out["obs"] = _digest(obs)
    for key in ("pregrasp_scene", "pregrasp_mask", "postgrasp_scene", "outcome_image", "scene_depth"):
        if key in info and info[key] is not None:
            out[key] = _digest(info[key])
    return out


def _action(env: gym.Env, control: str, rng: np.random.Generator, k: int) -> Any:
    if control == "pose":
        if k % 3 == 0:
            return scripted_pose_action(env)
        return rng.uniform(-1, 1, 3).astype(np.float32)
    space = env.action_space
    if control == "discrete":
        return int(rng.integers(space.n))  # type: ignore[attr-defined]
    return rng.uniform(-1, 1, space.shape).astype(np.float32)


def run_chain(env: gym.Env, control: str, seed: int, n_episodes: int) -> list[dict[str, Any]]:
    """One seeded chain of episodes; returns a record per episode."""
    rng = np.random.default_rng([seed, 28])
    records = []
    for episode in range(n_episodes):
        obs, info = env.reset(seed=seed if episode == 0 else None)
        images = [_images(obs, info)]
        steps, done, reward = 0, False, 0.0
        while not done:
            obs, reward, terminated, truncated, info = env.step(_action(env, control, rng, steps + episode))
            images.append(_images(obs, info))
            done = terminated or truncated
            steps += 1
        records.append({
            "seed": seed, "episode": episode, "steps": steps, "reward": float(reward),
            "grasp_success": bool(info["grasp_success"]), "grasped_object": int(info["grasped_object"]),
            "held_objects": [int(o) for o in info["held_objects"]],
            "object_ids": [int(o) for o in info["object_ids"]], "images": images,
        })
    return records


def runs_of(args: Args) -> list[tuple[str, str, str, dict[str, Any]]]:
    """``(key, env id, control, gym.make kwargs)`` of every run: each env with each control, and the collector's
    setting (``g2v-collect``: pose grasps, six objects, 64 px, grasped objects removed).
    """
    base = {"n_objects": args.n_objects, "image_size": args.image_size, "depth": True,
            "episodes_per_bin": args.episodes_per_chain, "physics": args.physics}
    runs = [(f"{env_id} {control}", env_id, control, base) for env_id in g2v_envs.ENV_IDS for control in CONTROLS]
    collector = {**base, "n_objects": 6, "image_size": 64, "after_grasp": "remove"}
    runs.append(("g2v/KukaBinGrasp-v0 pose remove 64px", "g2v/KukaBinGrasp-v0", "pose", collector))
    return runs


def record(args: Args) -> dict[str, Any]:
    """Every run's chains; returns ``{"runs": {key: [episodes]}, ...}``."""
    runs: dict[str, list[dict[str, Any]]] = {}
    timing: dict[str, float] = {}
    for key, env_id, control, kwargs in runs_of(args):
        env = gym.make(env_id, control=control, disable_env_checker=True, **kwargs)
        start = time.perf_counter()
        episodes = []
        for c in range(args.chains):
            episodes += run_chain(env, control, args.seed + c, args.episodes_per_chain)
        env.close()
        runs[key], timing[key] = episodes, time.perf_counter() - start
        wins = sum(e["grasp_success"] for e in episodes)
        print(f"{key:40s} {len(episodes):4d} episodes, {wins:4d} held something, {timing[key]:6.1f} s", flush=True)
    n = sum(len(v) for v in runs.values())
    attempts = sum(1 for v in runs.values() for e in v if "outcome_image" in e["images"][-1])
    return {"runs": runs, "episodes": n, "grasp_attempts": attempts, "seconds": timing,
            "settings": {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(args).items()}}


def compare(new: dict[str, Any], old: dict[str, Any]) -> list[str]:
    """Differences between two records, over the episodes both hold (one line each)."""
    problems = []
    for key, episodes in new["runs"].items():
        reference = old["runs"].get(key)
        if reference is None:
            problems.append(f"{key}: not in the reference")
            continue
        for a, b in zip(episodes, reference, strict=False):
            if a != b:
                what = [f for f in a if a[f] != b.get(f)]
                problems.append(f"{key} seed {a['seed']} episode {a['episode']}: {', '.join(what)} differ")
    return problems


def main(args: Args) -> dict[str, Any]:
    """Record, write, and compare when asked."""
    result = record(args)
    print(f"{result['episodes']} episodes, {result['grasp_attempts']} grasp attempts")
    if args.compare is not None:
        old = json.loads(Path(args.compare).read_text())
        problems = compare(result, old)
        paired = sum(min(len(v), len(old["runs"].get(k, []))) for k, v in result["runs"].items())
        result["compared_with"] = {"file": str(args.compare), "commit": old.get("commit"), "episodes": paired,
                                   "differences": problems}
        for line in problems[:20]:
            print(line)
        print(f"compared {paired} episodes with {args.compare} (commit {old.get('commit')}): "
              f"{'IDENTICAL' if not problems else f'{len(problems)} DIFFER'}")
    write_results("rollout_identity", result, out=args.out, indent=None)  # type: ignore[arg-type]
    if args.compare is not None and result["compared_with"]["differences"]:
        sys.exit(1)
    return result


def parse_args(argv: list[str] | None = None) -> Args:
    """Command-line flags for :class:`Args`."""
    return parse_script_args(Args, "rollout_identity", __doc__, argv)


if __name__ == "__main__":
    main(parse_args())
