"""What the closed-loop controls allow: privileged controllers, the ceiling that learned closed-loop policies face.

Each cell runs episodes on fresh seeded bins (episode ``t`` of a split is bin ``SEEDS[split] + t``, the same bins for
every cell, so cells pair episode by episode) with one controller of :mod:`g2v_envs.steering`:

- ``random``: uniform random actions;
- ``still``: no motion at all (zero or no-op actions): the automatic descent alone grasps below the start pose, what
  a learned policy that outputs one constant action reaches;
- ``centre``: steer to the nearest object's centre, the yaw left as it is;
- ``grasp``: steer to the nearest object's privileged grasp pose (centre and yaw);
- ``goal`` (instance env): steer to the goal object's privileged grasp pose.

and, beside them, the same privileged grasp pose sent as one ``control="pose"`` action (``pose``): what the pose
grasps reach from the same bins. Controls: ``continuous`` and ``discrete``, with automatic descent (the default, the
anchor's design: the gripper descends ``dv`` = 6 cm every step and grasps at the bottom, reached in 5 steps; yaw
moves at most 0.25 rad a step), and variants of it set by the env's keyword arguments (``--variants``, and
``--discrete-variants`` for the discrete control; random actions run on each, since a variant changes what they
reach too): ``arrive`` (``grasp_when_arrived=True``: the grasp at the bottom
waits for the lagging arm to get there), with ``hover2`` (``hover_steps=2``: the first 2 steps move without
descending) and ``yaw0.5`` (``yaw_step=0.5``) added to it.

For the steering controllers the cell also says where the motion ended: at least how far the end effector was from the
aimed pose and how much yaw was left to turn when the gripper closed (the last step's errors less one step's reach; a
grasp pose's yaw is reachable only if it is within 5 steps of turning).

Usage: ``python benchmarks/closed_loop_ceiling.py --episodes 300 --workers 2`` (about 25 minutes on 2 cores).
Writes ``benchmarks/results/closed_loop_ceiling.json`` and ``.md``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

if __package__ in (None, ""):  # run as `python benchmarks/<name>.py`: `benchmarks` is the checkout's, not installed
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import g2v_envs  # noqa: F401  (registers the ids)
from benchmarks.common import paired_difference, parent_parser, results_path, write_results
from g2v_envs.scripted import scripted_pose_action
from g2v_envs.steering import SteeringController

SPLITS = {"train": "seen", "test": "novel"}
#: Held-out closed-loop evaluation bins: episode t of a split is bin SEEDS[split] + t (the learned closed-loop
#: policies are read on the same bins).
SEEDS = {"train": 30_000, "test": 40_000}
ENVS = {"bin": "g2v/KukaBinGrasp-v0", "instance": "g2v/KukaInstanceGrasp-v0"}
#: Control variants: env keyword arguments beside control="...".
VARIANTS: dict[str, dict[str, Any]] = {
    "default": {},
    "arrive": {"grasp_when_arrived": True},
    "arrive_hover2": {"grasp_when_arrived": True, "hover_steps": 2},
    "arrive_yaw0.5": {"grasp_when_arrived": True, "yaw_step": 0.5},
    "arrive_hover2_yaw0.5": {"grasp_when_arrived": True, "hover_steps": 2, "yaw_step": 0.5},
}
CONTROLLERS = {"bin": ("random", "still", "centre", "grasp", "pose"), "instance": ("random", "still", "goal", "pose")}


@dataclass(frozen=True)
class Cell:
    """One cell: an env, a control and its variant, a controller, a split."""

    env: str
    control: str
    variant: str
    controller: str
    split: str
    episodes: int
    n_objects: int = 5


def run_cell(cell: Cell) -> dict[str, Any]:
    """The cell's episodes; returns its success rate, per-episode outcomes and where the motions ended."""
    kwargs: dict[str, Any] = {"object_split": cell.split, "n_objects": cell.n_objects}
    if cell.controller == "pose":
        kwargs["control"] = "pose"
    else:
        kwargs |= {"control": cell.control, **VARIANTS[cell.variant]}
    env = gym.make(ENVS[cell.env], **kwargs)
    rng = np.random.default_rng(0)
    outcomes, steps, end_xy, end_yaw = [], [], [], []
    start = time.perf_counter()
    for t in range(cell.episodes):
        seed = SEEDS[cell.split] + t
        obs, info = env.reset(seed=seed)
        if cell.controller == "pose":
            _, reward, *_ = env.step(scripted_pose_action(env))
            outcomes.append(float(reward > 0))
            steps.append(1)
            continue
        controller = None
        if cell.controller not in ("random", "still"):
            controller = SteeringController(env, aim="centre" if cell.controller == "centre" else "grasp",
                                            target="goal" if cell.controller == "goal" else "nearest")
        done, n, reward = False, 0, 0.0
        while not done:
            if controller is not None:
                exy, eyaw = controller.errors()
            action = controller(obs) if controller is not None else _still(env) if cell.controller == "still" \
                else _random(env, rng)
            obs, reward, terminated, truncated, info = env.step(action)
            done, n = terminated or truncated, n + 1
        if controller is not None:  # at least what was left when the gripper closed: the last step's errors less a step
            base = env.unwrapped
            end_xy.append(float(np.hypot(*np.maximum(np.abs(exy) - base.dv, 0.0))))
            end_yaw.append(max(0.0, abs(eyaw) - base.yaw_step))
        outcomes.append(float(reward > 0))
        steps.append(n)
    seconds = time.perf_counter() - start
    env.close()
    out: dict[str, Any] = {"cell": asdict(cell), "success": float(np.mean(outcomes)), "episodes": len(outcomes),
                           "steps": float(np.mean(steps)), "seconds_per_episode": seconds / max(1, len(outcomes)),
                           "outcomes": [int(o) for o in outcomes]}
    if end_xy:
        out["end_xy_cm_mean"] = 100 * float(np.mean(end_xy))
        out["end_yaw_left_rad_mean"] = float(np.mean(end_yaw))
        out["end_yaw_left_share"] = float(np.mean(np.array(end_yaw) > 0.1))
    return out


def _still(env: gym.Env) -> Any:
    space = env.action_space
    if isinstance(space, gym.spaces.Discrete):
        return np.int64(0)  # noop
    return np.zeros(space.shape, np.float32)


def _random(env: gym.Env, rng: np.random.Generator) -> Any:
    space = env.action_space
    if isinstance(space, gym.spaces.Discrete):
        return np.int64(rng.integers(space.n))
    return rng.uniform(space.low, space.high).astype(np.float32)


def cells(args: argparse.Namespace) -> list[Cell]:
    """Every cell the arguments ask for (the pose cells once an env and split)."""
    out = []
    for env in args.envs:
        for split in SPLITS:
            out.append(Cell(env, "pose", "default", "pose", split, args.episodes))
            for control in args.controls:
                for variant in args.variants if control == "continuous" else args.discrete_variants:
                    for controller in CONTROLLERS[env]:
                        if controller == "pose":
                            continue
                        out.append(Cell(env, control, variant, controller, split, args.episodes))
    return out


def markdown(results: list[dict[str, Any]]) -> str:
    """A table a row per env, control, variant and controller: success seen / novel, and the paired difference
    against the default variant's same controller.
    """
    by = {(r["cell"]["env"], r["cell"]["control"], r["cell"]["variant"], r["cell"]["controller"],
           r["cell"]["split"]): r for r in results}
    lines = ["| env | control | variant | controller | success seen / novel | vs default variant | "
             "yaw left at the close (share > 0.1 rad) | s an episode |", "|---|---|---|---|---|---|---|---|"]
    keys = sorted({k[:4] for k in by}, key=lambda k: (k[0], k[1] != "pose", k[1], k[2] != "default", k[2], k[3]))
    for key in keys:
        seen, novel = by.get((*key, "train")), by.get((*key, "test"))
        if seen is None or novel is None:
            continue
        cell = f"{100 * seen['success']:.1f} / {100 * novel['success']:.1f}"
        diff = "—"
        base = [by.get((key[0], key[1], "default", key[3], s)) for s in SPLITS]
        if key[2] != "default" and all(base) and min(seen["episodes"], novel["episodes"]) >= 2:
            parts = []
            for r, b in zip((seen, novel), base, strict=True):
                m, se, _ = paired_difference(dict(enumerate(r["outcomes"])), dict(enumerate(b["outcomes"])))
                parts.append(f"{100 * m:+.1f} ± {100 * se:.1f}")
            diff = " / ".join(parts)
        yaw = (f"{100 * seen['end_yaw_left_share']:.0f} / {100 * novel['end_yaw_left_share']:.0f} %"
               if "end_yaw_left_share" in seen else "—")
        secs = 0.5 * (seen["seconds_per_episode"] + novel["seconds_per_episode"])
        lines.append(f"| {key[0]} | {key[1]} | {key[2]} | {key[3]} | {cell} | {diff} | {yaw} | {secs:.2f} |")
    return "\n".join(lines) + "\n"


def main(args: argparse.Namespace) -> Any:
    """Run every cell (``--workers`` at a time) that ``--out`` does not hold yet, print and write the results."""
    results: list[dict[str, Any]] = []
    commands: list[str] = []
    if Path(args.out).is_file() and not args.fresh:
        kept = json.loads(Path(args.out).read_text())
        results, commands = kept["results"], kept.get("commands", [kept["command"]])
    done = {tuple(sorted(r["cell"].items())) for r in results}
    todo = [c for c in cells(args) if tuple(sorted(asdict(c).items())) not in done]
    print(f"{len(todo)} cells to run ({len(results)} kept from {args.out}), {sum(c.episodes for c in todo)} "
          f"episodes, {args.workers} worker(s)", flush=True)
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        for c, r in zip(todo, pool.map(run_cell, todo), strict=True):
            results.append(r)
            print(f"{c.env:>8} {c.control:>10} {c.variant:>13} {c.controller:>6} {SPLITS[c.split]:>5}: "
                  f"{100 * r['success']:5.1f} %  ({r['steps']:.1f} steps, {r['seconds_per_episode']:.2f} s)",
                  flush=True)
    command = "python benchmarks/closed_loop_ceiling.py " + " ".join(args.argv)
    out = write_results("closed_loop_ceiling", {
        "command": command, "commands": [*commands, command],
        "date": time.strftime("%Y-%m-%d"), "seeds": SEEDS, "variants": VARIANTS, "results": results}, out=args.out)
    table = markdown(results)
    out.with_suffix(".md").write_text(table)
    print(table)
    return results


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    """Command-line arguments."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], parents=[parent_parser()])
    p.add_argument("--episodes", type=int, default=300, help="episodes a cell (a split)")
    p.add_argument("--envs", nargs="+", default=list(ENVS), choices=list(ENVS))
    p.add_argument("--controls", nargs="+", default=["continuous", "discrete"], choices=["continuous", "discrete"])
    p.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS),
                   help="variants of the continuous control")
    p.add_argument("--discrete-variants", nargs="+", default=["default", "arrive"], choices=list(VARIANTS),
                   help="variants of the discrete control")
    p.add_argument("--workers", type=int, default=2, help="processes (one core each)")
    p.add_argument("--out", default=None, help="the JSON (default: closed_loop_ceiling.json in --results; and .md); "
                   "the cells it already holds are kept, not run again")
    p.add_argument("--fresh", action="store_true", help="run every cell, ignoring what --out holds")
    args = p.parse_args(argv)
    args.argv = list(argv) if argv is not None else sys.argv[1:]
    if args.episodes < 1 or args.workers < 1:
        p.error(f"--episodes={args.episodes} and --workers={args.workers}: expected integers >= 1")
    args.out = str(args.out or results_path("closed_loop_ceiling", args.results))
    return args


if __name__ == "__main__":
    main(parse())
