"""Throughput of our envs against PyBullet's KukaDiverseObjectEnv, side by side in one run, on one core.

Both run random actions with automatic descent, five objects, the same image sizes; the baseline runs behind a
small compatibility shim (it was written for the old ``gym`` API). Prints episodes/s and env steps/s and the
ratio, and the scripted grasp success of our physics (fast physics must still grasp), and writes
``benchmarks/results/throughput.json``.

    python benchmarks/throughput.py            # ~3 minutes
    python benchmarks/throughput.py --seconds 5 --sizes 48   # a quick look
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
import types
import warnings
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import gymnasium as gym
import numpy as np

import g2v_envs
from g2v_envs.scripted import scripted_pose_action

RESULTS = Path(__file__).resolve().parent / "results" / "throughput.json"


@dataclass
class Args:
    """Benchmark settings."""

    seconds: float = 30.0
    """wall-clock budget per (env, image size) measurement"""
    sizes: tuple[int, ...] = (48, 64)
    """image sizes to compare"""
    n_objects: int = 5
    """objects per bin"""
    n_scripted: int = 60
    """scripted grasps per split for the success check"""
    n_paired: int = 100
    """seeded bins grasped with and without the early stop of the lift (see :func:`early_stop_check`)"""
    seed: int = 0
    out: Path = RESULTS


def install_gym_shim() -> None:
    """Let pybullet_envs (old gym API, pkg_resources) import against gymnasium on Python 3.11."""
    if "gym" not in sys.modules:
        gym_mod = types.ModuleType("gym")
        gym_mod.Env = gym.Env  # type: ignore[attr-defined]
        gym_mod.__version__ = "0.21.0"  # type: ignore[attr-defined]
        gym_mod.spaces = gym.spaces  # type: ignore[attr-defined]
        utils = types.ModuleType("gym.utils")
        utils.seeding = gym.utils.seeding  # type: ignore[attr-defined]
        envs = types.ModuleType("gym.envs")
        registration = types.ModuleType("gym.envs.registration")
        registration.registry = types.SimpleNamespace(env_specs={})  # type: ignore[attr-defined]
        registration.register = lambda *a, **k: None  # type: ignore[attr-defined]
        registration.make = registration.spec = None  # type: ignore[attr-defined]
        envs.registration = registration  # type: ignore[attr-defined]
        gym_mod.utils, gym_mod.envs = utils, envs  # type: ignore[attr-defined]
        sys.modules.update({"gym": gym_mod, "gym.utils": utils, "gym.envs": envs, "gym.envs.registration": registration,
                            "gym.spaces": gym.spaces, "gym.utils.seeding": gym.utils.seeding})
    if "pkg_resources" not in sys.modules:
        pkg = types.ModuleType("pkg_resources")
        pkg.parse_version = lambda v: tuple(int(x) for x in v.split(".")[:3] if x.isdigit())  # type: ignore[attr-defined]
        sys.modules["pkg_resources"] = pkg


def make_baseline(size: int, n_objects: int):  # noqa: ANN201 - the baseline's own class
    """PyBullet's KukaDiverseObjectEnv with its defaults (automatic descent, actionRepeat 80, 8 steps)."""
    install_gym_shim()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from pybullet_envs.bullet.kuka_diverse_object_gym_env import KukaDiverseObjectEnv
    return KukaDiverseObjectEnv(renders=False, isDiscrete=False, width=size, height=size, numObjects=n_objects)


@dataclass
class Measurement:
    """One throughput measurement."""

    env: str
    image_size: int
    episodes: int
    steps: int
    seconds: float
    episodes_per_s: float
    steps_per_s: float
    grasp_success_rate: float


def measure_baseline(size: int, args: Args) -> Measurement:
    """Random actions in [-1, 1]^3 on the baseline for ``args.seconds``."""
    env = make_baseline(size, args.n_objects)
    np.random.seed(args.seed)  # the baseline draws from the global generators
    rng = np.random.default_rng(args.seed)
    episodes = steps = successes = 0
    env.reset()
    start = time.perf_counter()
    while time.perf_counter() - start < args.seconds:
        _, reward, done, _ = env.step(rng.uniform(-1, 1, 3))
        steps += 1
        if done:
            episodes += 1
            successes += int(reward > 0)
            env.reset()
    seconds = time.perf_counter() - start
    del env  # its __del__ disconnects the global pybullet client it used
    return Measurement("KukaDiverseObjectEnv", size, episodes, steps, seconds, episodes / seconds, steps / seconds,
                       successes / max(episodes, 1))


def measure_ours(size: int, args: Args, episodes_per_bin: int = 1) -> Measurement:
    """Random actions on g2v/KukaBinGrasp-v0 (continuous control, automatic descent) for ``args.seconds``; with
    ``episodes_per_bin > 1`` a bin goes on across episodes, as in the paper's collection protocol.
    """
    env = gym.make("g2v/KukaBinGrasp-v0", image_size=size, n_objects=args.n_objects, control="continuous",
                   episodes_per_bin=episodes_per_bin)
    env.action_space.seed(args.seed)
    episodes = steps = successes = 0
    env.reset(seed=args.seed)
    start = time.perf_counter()
    while time.perf_counter() - start < args.seconds:
        _, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        steps += 1
        if terminated or truncated:
            episodes += 1
            successes += int(reward > 0)
            env.reset()
    seconds = time.perf_counter() - start
    env.close()
    name = "g2v/KukaBinGrasp-v0" + ("" if episodes_per_bin == 1 else f" ({episodes_per_bin} episodes/bin)")
    return Measurement(name, size, episodes, steps, seconds, episodes / seconds, steps / seconds,
                       successes / max(episodes, 1))


def measure_ours_bin_protocol(size: int, args: Args) -> Measurement:
    """As :func:`measure_ours`, ten episodes per bin (not part of the 10x target: the baseline resets every
    episode).
    """
    return measure_ours(size, args, episodes_per_bin=10)


def scripted_success(split: str, args: Args) -> float:
    """Success rate of the scripted grasper with pose control (privileged choice of where to grasp), a fresh
    bin for every grasp.
    """
    env = gym.make("g2v/KukaBinGrasp-v0", control="pose", object_split=split, n_objects=args.n_objects)
    env.reset(seed=args.seed)
    wins = 0
    for _ in range(args.n_scripted):
        _, reward, _, _, _ = env.step(scripted_pose_action(env))
        wins += int(reward)
        env.reset()
    env.close()
    return wins / args.n_scripted


def early_stop_check(args: Args) -> dict:
    """The lift stops once the fingers have shut on nothing: check on ``args.n_paired`` seeded bins (random
    pose grasps, every fourth one scripted) that each grasp ends as it does with the full lift, and what it saves.
    Seeded bins are byte-reproducible, so a pair is the same grasp up to the moment the fingers shut.
    """
    outcomes, substeps, seconds = {}, {}, {}
    for stop in (True, False):
        env = gym.make("g2v/KukaBinGrasp-v0", control="pose", n_objects=args.n_objects)
        w = env.unwrapped.world  # type: ignore[attr-defined]
        w.timing = replace(w.timing, stop_lift_when_shut=stop)
        rng = np.random.default_rng(args.seed)
        outcomes[stop], substeps[stop], seconds[stop] = [], 0, 0.0
        for k in range(args.n_paired):
            env.reset(seed=args.seed + k)
            action = scripted_pose_action(env) if k % 4 == 0 else rng.uniform(-1, 1, 3).astype(np.float32)
            before, start = w.sim.substeps, time.perf_counter()
            _, _, _, _, info = env.step(action)
            seconds[stop] += time.perf_counter() - start
            substeps[stop] += w.sim.substeps - before
            outcomes[stop].append((bool(info["grasp_success"]), int(info["grasped_object"])))
        env.close()
    n = args.n_paired
    return {
        "grasps": n,
        "outcomes_that_differ": sum(a != b for a, b in zip(outcomes[True], outcomes[False], strict=True)),
        "success_rate": sum(s for s, _ in outcomes[True]) / n,
        "substeps_per_step": {"early_stop": substeps[True] / n, "full_lift": substeps[False] / n},
        "ms_per_step": {"early_stop": 1e3 * seconds[True] / n, "full_lift": 1e3 * seconds[False] / n},
    }


def _ratio(ours: float, base: float) -> float:
    return ours / base if base > 0 else float("nan")  # a budget too short for one baseline episode


def main(args: Args) -> dict:
    """Run every measurement, print a table, write the JSON."""
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})  # one core: figures are per core
    rows = []
    for size in args.sizes:
        for fn in (measure_baseline, measure_ours, measure_ours_bin_protocol):
            m = fn(size, args)
            rows.append(m)
            print(f"{m.env:40s} {size:3d}px  {m.episodes_per_s:6.2f} episodes/s  {m.steps_per_s:7.1f} steps/s  "
                  f"({m.episodes} episodes, random-policy success {m.grasp_success_rate:.2f})", flush=True)
    ratios = {}
    for size in args.sizes:
        base, ours, kept = (next(r for r in rows if r.image_size == size and r.env.startswith(name))
                            for name in ("KukaDiverseObjectEnv", "g2v/KukaBinGrasp-v0", "g2v/KukaBinGrasp-v0 ("))
        ratios[str(size)] = {"episodes_per_s": _ratio(ours.episodes_per_s, base.episodes_per_s),
                             "steps_per_s": _ratio(ours.steps_per_s, base.steps_per_s),
                             "episodes_per_s_10_per_bin": _ratio(kept.episodes_per_s, base.episodes_per_s)}
        print(f"ratio at {size}px: {ratios[str(size)]['episodes_per_s']:.1f}x episodes/s, "
              f"{ratios[str(size)]['steps_per_s']:.1f}x steps/s "
              f"({ratios[str(size)]['episodes_per_s_10_per_bin']:.1f}x episodes/s with 10 episodes per bin)")
    scripted = {split: scripted_success(split, args) for split in ("train", "test")}
    print(f"scripted pose-control grasp success: train {scripted['train']:.2f}, test {scripted['test']:.2f}")
    paired = early_stop_check(args)
    print(f"early stop of the lift on {paired['grasps']} seeded pose grasps (success {paired['success_rate']:.2f}): "
          f"{paired['outcomes_that_differ']} outcomes differ from the full lift's; "
          f"{paired['substeps_per_step']['early_stop']:.0f} against {paired['substeps_per_step']['full_lift']:.0f} "
          f"substeps, {paired['ms_per_step']['early_stop']:.0f} against {paired['ms_per_step']['full_lift']:.0f} ms "
          "per pose step")
    result = {
        "measurements": [asdict(r) for r in rows],
        "ratio_ours_over_baseline": ratios,
        "scripted_grasp_success": scripted,
        "early_stop_of_the_lift": paired,
        "settings": {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(args).items()},
        "machine": {"python": platform.python_version(), "processor": platform.processor(), "cores_used": 1},
        "version": g2v_envs.__version__,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2))
    print(f"wrote {args.out}")
    return result


def parse_args(argv: list[str] | None = None) -> Args:
    """Command-line flags for :class:`Args`."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seconds", type=float, default=Args.seconds)
    p.add_argument("--sizes", type=int, nargs="+", default=list(Args.sizes))
    p.add_argument("--n-objects", type=int, default=Args.n_objects)
    p.add_argument("--n-scripted", type=int, default=Args.n_scripted)
    p.add_argument("--n-paired", type=int, default=Args.n_paired)
    p.add_argument("--seed", type=int, default=Args.seed)
    p.add_argument("--out", type=Path, default=RESULTS)
    a = p.parse_args(argv)
    return Args(a.seconds, tuple(a.sizes), a.n_objects, a.n_scripted, a.n_paired, a.seed, a.out)


if __name__ == "__main__":
    main(parse_args())
