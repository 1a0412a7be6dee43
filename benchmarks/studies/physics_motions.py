"""Does a physics finish the motions it commands? And what it does to random closed-loop grasps.

A budget cut that shortens a motion can save substeps without making the grasp faster: the arm's motors move the
end effector ~0.7 mm a substep, whatever the target does. Two parts, each physics on the same seeds:

- ``motions``: collector-style pose grasps (``g2v/KukaBinGrasp-v0``, 6 objects, the scripted grasp, ten grasps a
  seeded bin, grasped objects removed, so the lowest objects come last and need the longest descents). For every
  grasp: how far above the commanded pose the end effector is when the fingers start to close, and for every grasp
  whose gripper reads a hold, how far below the lift's top it is when the hold is judged; also how often the
  gripper's ``grasp_success`` is the simulation's truth (an object rose 4 cm). Variants: ``reference``, ``fast``,
  and two cuts measured and rejected on 2026-12-23: ``fast`` with a descent at 1.0 mm a substep
  (``fast_descend_1mm``) and with the lift in 100 substeps (``fast_lift_100``).
- ``closed_loop``: random-action continuous and discrete episodes in chains as
  ``benchmarks/studies/rollout_identity.py`` runs them (a seeded bin, then episodes in the same bin), how often a
  grasp held something (the truth), ``fast`` minus ``reference`` paired episode by episode.

Writes ``benchmarks/studies/results/physics_motions.json``.

    python benchmarks/studies/physics_motions.py                      # ~10 minutes on one core
    python benchmarks/studies/physics_motions.py --bins 3 --chains 4  # a quick look
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

if __package__ in (None, ""):  # run as `python benchmarks/studies/<name>.py`: the checkout's root on the path
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import g2v_envs  # noqa: F401  (registers the ids)
from benchmarks.common import STUDIES_RESULTS, results_path, write_results
from benchmarks.studies.flags import parse_script_args
from benchmarks.studies.rollout_identity import run_chain
from g2v_envs.core import PHYSICS, GraspTiming, GraspWorld
from g2v_envs.scripted import scripted_pose_action

RESULTS = results_path("physics_motions", STUDIES_RESULTS)
#: ``(physics, changes to its GraspTiming)`` of each variant.
VARIANTS: dict[str, tuple[str, dict[str, Any]]] = {
    "reference": ("reference", {}),
    "fast": ("fast", {}),
    "fast_descend_1mm": ("fast", {"descend_per_substep": 0.001}),
    "fast_lift_100": ("fast", {"lift": 100}),
}


@dataclass
class Args:
    """Benchmark settings."""

    bins: int = 15
    """seeded bins of ten pose grasps a variant (motions)"""
    chains: int = 60
    """seeded chains of six random episodes a control and physics (closed loop)"""
    seed: int = 900
    """first bin seed of the motions; the chains start at 100"""
    chain_seed: int = 100
    """first seed of the closed-loop chains"""
    out: Path = RESULTS
    """where the JSON goes"""


@contextmanager
def spied() -> Iterator[dict[str, list[float]]]:
    """Record, while open, the end effector's height above its target as each grasp starts to close
    (``at_close``) and below it where a hold is judged (``at_judgement``; only grasps whose gripper reads a hold).
    """
    seen: dict[str, list[float]] = {"at_close": [], "at_judgement": []}
    grasp, held_objects = GraspWorld.grasp, GraspWorld._held_objects

    def spy_grasp(self: GraspWorld) -> Any:
        seen["at_close"].append(float(self.robot.end_effector_position()[2] - self.robot.target_position[2]))
        return grasp(self)

    def spy_held(self: GraspWorld, bottoms: dict[int, float]) -> list[int]:
        seen["at_judgement"].append(float(self.robot.target_position[2] - self.robot.end_effector_position()[2]))
        return held_objects(self, bottoms)

    GraspWorld.grasp, GraspWorld._held_objects = spy_grasp, spy_held  # type: ignore[method-assign]
    try:
        yield seen
    finally:
        GraspWorld.grasp, GraspWorld._held_objects = grasp, held_objects  # type: ignore[method-assign]


def _timing(variant: str) -> GraspTiming:
    physics, changes = VARIANTS[variant]
    return replace(PHYSICS[physics].timing, **changes)


def motions(variant: str, args: Args) -> dict[str, Any]:
    """One variant's collector-style grasps: where the motions ended, and the gripper's signal against the truth."""
    env = gym.make("g2v/KukaBinGrasp-v0", control="pose", n_objects=6, image_size=64, after_grasp="remove",
                   episodes_per_bin=10, physics=VARIANTS[variant][0], disable_env_checker=True)
    env.unwrapped.world.timing = _timing(variant)  # type: ignore[attr-defined]
    held, agree = [], []
    with spied() as seen:
        for b in range(args.bins):
            for k in range(10):
                env.reset(seed=args.seed + b if k == 0 else None)
                info = env.step(scripted_pose_action(env))[4]
                held.append(bool(info["held_objects"]))
                agree.append(bool(info["grasp_success"]) == bool(info["held_objects"]))
    env.close()
    close, judged = 1e3 * np.array(seen["at_close"]), 1e3 * np.array(seen["at_judgement"])
    return {"grasps": len(held), "held": float(np.mean(held)), "signal_is_truth": float(np.mean(agree)),
            "mm_above_pose_at_close": {"mean": float(close.mean()), "p90": float(np.percentile(close, 90)),
                                       "max": float(close.max())},
            "mm_below_lift_top_at_judgement": {"mean": float(judged.mean()) if judged.size else None,
                                               "max": float(judged.max()) if judged.size else None,
                                               "n": int(judged.size)}}


def closed_loop(control: str, args: Args) -> dict[str, Any]:
    """Random episodes of ``control`` under both physics on the same chains: holds, paired."""
    held: dict[str, list[float]] = {}
    for physics in ("reference", "fast"):
        env = gym.make("g2v/KukaBinGrasp-v0", control=control, n_objects=5, image_size=48, depth=True,
                       episodes_per_bin=6, physics=physics, disable_env_checker=True)
        episodes = [e for c in range(args.chains) for e in run_chain(env, control, args.chain_seed + c, 6)]
        env.close()
        held[physics] = [float(bool(e["held_objects"])) for e in episodes]
    d = np.array(held["fast"]) - np.array(held["reference"])
    return {"episodes": len(d), "held_reference": float(np.mean(held["reference"])),
            "held_fast": float(np.mean(held["fast"])), "difference": float(d.mean()),
            "difference_se": float(d.std(ddof=1) / np.sqrt(len(d)))}


def main(args: Args) -> dict[str, Any]:
    """Both parts, printed and written."""
    result: dict[str, Any] = {"motions": {}, "closed_loop": {}}
    for variant in VARIANTS:
        r = result["motions"][variant] = motions(variant, args)
        c, j = r["mm_above_pose_at_close"], r["mm_below_lift_top_at_judgement"]
        judged = f"{j['mean']:.1f} mean, {j['max']:.1f} max" if j["n"] else "no holds"
        print(f"{variant:18s} {r['grasps']} grasps: fingers close {c['mean']:.1f} mm above the pose (p90 "
              f"{c['p90']:.1f}, max {c['max']:.1f}); a hold judged {judged} mm below the lift's top; held "
              f"{100 * r['held']:.1f} %, the gripper's signal the truth in {100 * r['signal_is_truth']:.1f} %",
              flush=True)
    for control in ("continuous", "discrete"):
        r = result["closed_loop"][control] = closed_loop(control, args)
        print(f"random {control:10s} {r['episodes']} episodes: held {100 * r['held_reference']:.1f} % reference, "
              f"{100 * r['held_fast']:.1f} % fast ({100 * r['difference']:+.1f} +- {100 * r['difference_se']:.1f} "
              "paired)", flush=True)
    result["variants"] = {k: {"physics": p, "timing": asdict(_timing(k))} for k, (p, _) in VARIANTS.items()}
    result["settings"] = {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(args).items()}
    write_results("physics_motions", result, out=args.out)
    return result


if __name__ == "__main__":
    main(parse_script_args(Args, "physics_motions", __doc__))
