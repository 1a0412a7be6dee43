"""Where the milliseconds of a grasp go: pose grasps and continuous-control episodes, phase by phase.

Each scenario runs its episodes (reset and steps) with the world's parts timed in place: the phases (``rebuild`` of
a seeded reset's fresh world, ``new bin`` drop and ``settle``, ``return`` of a grasped object, the arm's
``descend`` or closed-loop ``move``, ``close``, ``lift``, the ``goal image`` of the instance env) and, inside each,
the leaves (``physics``: stepSimulation; ``render``: TinyRenderer images with their culling; ``IK``: inverse
kinematics; ``other``: Python and the remaining PyBullet calls). Prints a table of milliseconds per episode and
writes ``benchmarks/studies/results/profile_grasp.json``, with the substeps and PyBullet calls per episode.

Scenarios (64 px, random or scripted actions, one core):

- ``pose``: ``g2v/KukaBinGrasp-v0``, ``control="pose"``, five objects, a new bin every episode, scripted grasps;
- ``continuous``: the same env with ``control="continuous"`` (automatic descent), random actions, as
  ``benchmarks/throughput.py`` runs it;
- ``collect``: the collector's setting (``g2v-collect``): six objects, ten scripted pose grasps a seeded bin,
  grasped objects removed.

    python benchmarks/studies/profile_grasp.py                 # ~1 minute
    python benchmarks/studies/profile_grasp.py --episodes 20   # a quick look
    git worktree add /tmp/wt_before <old commit> && mkdir -p /tmp/wt_before/benchmarks/studies
    cp benchmarks/common.py /tmp/wt_before/benchmarks/   # this script and what it imports, copied in
    cp benchmarks/studies/{__init__,flags,profile_grasp}.py /tmp/wt_before/benchmarks/studies/
    python benchmarks/studies/profile_grasp.py --before /tmp/wt_before   # before and after, in turns, in one run
"""

from __future__ import annotations

import functools
import json
import os
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable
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

RESULTS = results_path("profile_grasp", STUDIES_RESULTS)
LEAVES = ("physics", "render", "IK")
SCENARIOS = ("pose", "continuous", "collect")


@dataclass
class Args:
    """Benchmark settings."""

    episodes: int = 120
    """episodes per scenario (after five warm-up episodes)"""
    scenarios: tuple[str, ...] = SCENARIOS
    """which scenarios to run"""
    seed: int = 0
    """seed of the bins and the actions"""
    before: Path | None = None
    """another checkout (the code before a change: a git worktree of the old commit, with this script copied in):
    each scenario is profiled there too, in turns with this one, and the JSON holds both and their ratios"""
    physics: str = "fast"
    """the envs' physics (``reference``: the one before 2026-12-23; a checkout from before has no such setting)"""
    out: Path = RESULTS
    """where the JSON goes"""


class PhaseTimer:
    """Exclusive wall time per nested label path (``"step/lift/physics"``), from wrapped callables."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)
        self.counts: dict[str, int] = defaultdict(int)
        self._stack: list[str] = []
        self._child: list[float] = [0.0]

    def wrap(self, owner: Any, name: str, label: str | Callable[..., str]) -> None:
        """Replace ``owner.name`` by a timed call recorded under ``label`` (or ``label(*args, **kwargs)``)."""
        func = getattr(owner, name)

        @functools.wraps(func)
        def timed(*args: Any, **kwargs: Any) -> Any:
            self._stack.append(label(*args, **kwargs) if callable(label) else label)
            self._child.append(0.0)
            start = time.perf_counter()
            try:
                return func(*args, **kwargs)
            finally:
                elapsed = time.perf_counter() - start
                child = self._child.pop()
                key = "/".join(self._stack)
                self.seconds[key] += elapsed - child
                self.counts[key] += 1
                self._stack.pop()
                self._child[-1] += elapsed

        setattr(owner, name, timed)


class _CountingClient:
    """A BulletClient stand-in that counts the PyBullet calls made through it."""

    def __init__(self, client: Any, counts: dict[str, int]) -> None:
        self._wrapped, self._counts = client, counts

    def __getattr__(self, name: str) -> Any:
        attr = getattr(self._wrapped, name)
        if callable(attr):
            def counted(*args: Any, **kwargs: Any) -> Any:
                self._counts[name] += 1
                return attr(*args, **kwargs)
            return counted
        return attr


def _make(scenario: str, physics: str = "fast") -> gym.Env:
    kwargs: dict[str, Any] = {"image_size": 64, "n_objects": 5, "disable_env_checker": True, "physics": physics}
    if scenario == "collect":
        kwargs.update(n_objects=6, after_grasp="remove", episodes_per_bin=10)
    return gym.make("g2v/KukaBinGrasp-v0", control="continuous" if scenario == "continuous" else "pose", **kwargs)


def _episodes(env: gym.Env, scenario: str, seed: int, n: int, first: int = 0) -> int:
    """Run ``n`` episodes; returns the grasp attempts that held something."""
    rng = np.random.default_rng(seed)
    wins = 0
    for k in range(first, first + n):
        bin_seed = seed + k // 10 if scenario == "collect" and k % 10 == 0 else None
        env.reset(seed=bin_seed)
        done = False
        while not done:
            if scenario == "continuous":
                action = rng.uniform(-1, 1, 3).astype(np.float32)
            else:
                action = scripted_pose_action(env)
            _, reward, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
        wins += int(reward > 0)
    return wins


def _instrument(env: gym.Env, timer: PhaseTimer) -> None:
    base: Any = env.unwrapped
    w = base.world
    timer.wrap(base, "reset", "reset")
    timer.wrap(base, "step", "step")

    def move_label(*_: Any, finger_angle: float | None = None, close_over: int = 0, until: Any = None,
                   **__: Any) -> str:
        if finger_angle is not None and close_over > 0:
            return "close"
        return "lift" if until is not None else ("descend" if base.control == "pose" else "move")

    # The world is rebuilt in place (GraspWorld.rebuild): wrap its parts again after every rebuild.
    def wrap_parts() -> None:
        timer.wrap(w.robot, "move", move_label)
        timer.wrap(w.scene, "settle", "settle")

    build = w._build

    def rebuilt() -> None:
        build()
        wrap_parts()

    w._build = rebuilt
    timer.wrap(w, "rebuild", "rebuild")
    timer.wrap(w, "new_bin", "new bin")
    timer.wrap(w, "return_objects", "return")
    timer.wrap(w, "render_held", "goal image")
    timer.wrap(w.sim, "step", "physics")
    timer.wrap(w.sim, "render", "render")
    timer.wrap(w.sim, "inverse_kinematics", "IK")
    wrap_parts()


def profile(scenario: str, args: Args) -> dict[str, Any]:
    """One scenario's table: milliseconds per episode by phase and leaf, substeps and PyBullet calls."""
    env = _make(scenario, args.physics)
    env.reset(seed=args.seed)
    _episodes(env, scenario, args.seed, 5, first=1)  # warm-up: object meshes and resting orientations loaded
    # Counted pass (the counting proxy costs time, so it is not the timed one).
    sim = env.unwrapped.world.sim  # type: ignore[attr-defined]
    calls: dict[str, int] = defaultdict(int)
    plain = sim._client
    sim._client = _CountingClient(plain, calls)
    substeps = sim.substeps
    n_count = max(1, args.episodes // 4)
    _episodes(env, scenario, args.seed + 1000, n_count)
    substeps = (sim.substeps - substeps) / n_count
    sim._client = plain
    env.close()
    # Timed pass, on a fresh env of the same scenario.
    env = _make(scenario, args.physics)
    env.reset(seed=args.seed)
    _episodes(env, scenario, args.seed, 5, first=1)
    timer = PhaseTimer()
    _instrument(env, timer)
    start = time.perf_counter()
    wins = _episodes(env, scenario, args.seed, args.episodes)
    wall = time.perf_counter() - start
    env.close()
    n = args.episodes
    table: dict[str, dict[str, float]] = defaultdict(lambda: defaultdict(float))
    for key, seconds in timer.seconds.items():
        parts = key.split("/")
        leaf = parts[-1] if parts[-1] in LEAVES else "other"
        phases = [p for p in parts[1:] if p not in LEAVES]
        phase = "/".join(phases) if phases else parts[0]
        table[phase][leaf] += 1e3 * seconds / n
    by_leaf = {leaf: sum(row.get(leaf, 0.0) for row in table.values()) for leaf in (*LEAVES, "other")}
    total = 1e3 * wall / n
    n_calls = sum(calls.values()) / n_count
    return {
        "episodes": n, "success_rate": wins / n, "ms_per_episode": total,
        "ms_by_phase": {p: {k: round(v, 3) for k, v in sorted(row.items())} for p, row in sorted(table.items())},
        "ms_by_leaf": {k: round(v, 3) for k, v in by_leaf.items()},
        "substeps_per_episode": substeps, "pybullet_calls_per_episode": n_calls,
        "pybullet_calls_per_substep": n_calls / max(substeps, 1e-9),
        "top_pybullet_calls_per_episode": dict(sorted(((k, v / n_count) for k, v in calls.items()),
                                                      key=lambda kv: -kv[1])[:12]),
    }


def _print(name: str, r: dict[str, Any]) -> None:
    print(f"{name}: {r['ms_per_episode']:.1f} ms an episode ({r['substeps_per_episode']:.0f} substeps, "
          f"{r['pybullet_calls_per_episode']:.0f} PyBullet calls, success {r['success_rate']:.2f})")
    for phase, row in r["ms_by_phase"].items():
        cells = "  ".join(f"{leaf} {row[leaf]:6.2f}" for leaf in (*LEAVES, "other") if leaf in row)
        print(f"  {phase:20s} {sum(row.values()):7.2f} ms   {cells}")
    print("  by leaf: " + "  ".join(f"{k} {v:.2f}" for k, v in r["ms_by_leaf"].items()), flush=True)


def profile_elsewhere(checkout: Path, scenario: str, args: Args) -> dict[str, Any]:
    """One scenario profiled by this script's copy in another checkout (a subprocess there); returns its JSON."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "profile.json"
        subprocess.run([sys.executable, "benchmarks/studies/profile_grasp.py", "--scenarios", scenario, "--episodes",
                        str(args.episodes), "--seed", str(args.seed), "--out", str(out)],
                       cwd=checkout, check=True, stdout=subprocess.DEVNULL)
        data = json.loads(out.read_text())
    return {**data["scenarios"][scenario], "commit": data.get("commit")}


def main(args: Args) -> dict[str, Any]:
    """Profile every scenario (and, with ``before``, the other checkout's in turns), print, write the JSON."""
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})  # one core: figures are per core
    results, before = {}, {}
    for scenario in args.scenarios:
        if scenario not in SCENARIOS:
            raise ValueError(f"scenario {scenario!r}: expected one of {SCENARIOS}")
        if args.before is not None:
            before[scenario] = profile_elsewhere(args.before, scenario, args)
            _print(f"{scenario} (before, {before[scenario]['commit']})", before[scenario])
        results[scenario] = profile(scenario, args)
        _print(scenario, results[scenario])
        if args.before is not None:
            speedup = before[scenario]["ms_per_episode"] / results[scenario]["ms_per_episode"]
            print(f"  {scenario}: {speedup:.3f}x the episodes/s of before", flush=True)
    result: dict[str, Any] = {"scenarios": results}
    if args.before is not None:
        result["before"] = before
        result["speedup_over_before"] = {k: before[k]["ms_per_episode"] / results[k]["ms_per_episode"]
                                         for k in results}
    result.update(settings={k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(args).items()},
                  version=g2v_envs.__version__)
    write_results("profile_grasp", result, out=args.out, indent=1)
    return result


def parse_args(argv: list[str] | None = None) -> Args:
    """Command-line flags for :class:`Args`."""
    return parse_script_args(Args, "profile_grasp", __doc__, argv)


if __name__ == "__main__":
    main(parse_args())
