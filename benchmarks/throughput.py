"""Throughput of our envs against PyBullet's KukaDiverseObjectEnv, side by side in one run, on one core.

Both run random actions with automatic descent, five objects, the same image sizes; the baseline runs behind a
small compatibility shim (it was written for the old ``gym`` API). Prints episodes/s and env steps/s and the
ratio, and the scripted grasp success of our physics (fast physics must still grasp), and writes
``benchmarks/results/throughput.json``. The envs of one image size run in turns (10 s each by default), so that
the machine's drifts in speed fall on all of them alike.

    python benchmarks/throughput.py            # ~9 minutes
    python benchmarks/throughput.py --seconds 5 --sizes 48   # a quick look
"""

from __future__ import annotations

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

if __package__ in (None, ""):  # run as `python benchmarks/<name>.py`: `benchmarks` is the checkout's, not installed
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import g2v_envs
from benchmarks.common import parse_script_args, results_path, write_results
from g2v_envs.scripted import scripted_pose_action

RESULTS = results_path("throughput")


@dataclass
class Args:
    """Benchmark settings."""

    seconds: float = 60.0
    """wall-clock budget per (env, image size) measurement"""
    slice_seconds: float = 10.0
    """length of one turn: the three envs of an image size run in turns of this long"""
    sizes: tuple[int, ...] = (48, 64)
    """image sizes to compare"""
    n_objects: int = 5
    """objects per bin"""
    n_scripted: int = 60
    """scripted grasps per split for the success check"""
    n_paired: int = 100
    """seeded bins grasped with and without the early stop of the lift (see :func:`early_stop_check`)"""
    seed: int = 0
    """seed of the bins and of the random actions"""
    out: Path = RESULTS
    """where the JSON goes"""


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


class _Runner:
    """One env under measurement: random actions, counting episodes, steps, successes and the seconds spent."""

    name = ""

    def __init__(self) -> None:
        self.episodes = self.steps = self.successes = 0
        self.seconds = 0.0

    def step(self) -> None:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError

    def run_for(self, seconds: float) -> None:
        start = time.perf_counter()
        while time.perf_counter() - start < seconds:
            self.step()
            self.steps += 1
        self.seconds += time.perf_counter() - start

    def result(self, size: int) -> Measurement:
        return Measurement(self.name, size, self.episodes, self.steps, self.seconds,
                           self.episodes / self.seconds, self.steps / self.seconds,
                           self.successes / max(self.episodes, 1))


class _Baseline(_Runner):
    """Random actions in [-1, 1]^3 on the baseline."""

    name = "KukaDiverseObjectEnv"

    def __init__(self, size: int, args: Args) -> None:
        super().__init__()
        self.env = make_baseline(size, args.n_objects)
        if self.env.cid != 0:
            # The baseline calls pybullet with the default client id 0: it must own that connection.
            raise RuntimeError(f"the baseline got pybullet client {self.env.cid}, expected 0: create it first")
        np.random.seed(args.seed)  # the baseline draws from the global generators
        self.rng = np.random.default_rng(args.seed)
        self.env.reset()

    def step(self) -> None:
        _, reward, done, _ = self.env.step(self.rng.uniform(-1, 1, 3))
        if done:
            self.episodes += 1
            self.successes += int(reward > 0)
            self.env.reset()

    def close(self) -> None:
        del self.env  # its __del__ disconnects the global pybullet client it used


class _Ours(_Runner):
    """Random actions on g2v/KukaBinGrasp-v0 (continuous control, automatic descent); with ``episodes_per_bin
    > 1`` a bin goes on across episodes, as in the paper's collection protocol.
    """

    def __init__(self, size: int, args: Args, episodes_per_bin: int = 1) -> None:
        super().__init__()
        self.name = "g2v/KukaBinGrasp-v0" + ("" if episodes_per_bin == 1 else f" ({episodes_per_bin} episodes/bin)")
        self.env = gym.make("g2v/KukaBinGrasp-v0", image_size=size, n_objects=args.n_objects, control="continuous",
                            episodes_per_bin=episodes_per_bin)
        self.env.action_space.seed(args.seed)
        self.env.reset(seed=args.seed)

    def step(self) -> None:
        _, reward, terminated, truncated, _ = self.env.step(self.env.action_space.sample())
        if terminated or truncated:
            self.episodes += 1
            self.successes += int(reward > 0)
            self.env.reset()

    def close(self) -> None:
        self.env.close()


def measure(size: int, args: Args) -> list[Measurement]:
    """The baseline, our env, and our env with ten episodes a bin (not part of the 10x target: the baseline resets
    every episode), each for ``args.seconds`` in all, taken in turns of ``args.slice_seconds``: the machine's
    speed drifts by 10-20 % over minutes here, and turns give every env the same share of slow and fast minutes.
    """
    runners: list[_Runner] = [_Baseline(size, args)]  # first: it needs pybullet's client 0
    runners += [_Ours(size, args), _Ours(size, args, episodes_per_bin=10)]
    try:
        turns = max(1, round(args.seconds / args.slice_seconds))
        for _ in range(turns):
            for r in runners:
                r.run_for(args.seconds / turns)
        return [r.result(size) for r in runners]
    finally:
        for r in runners:
            r.close()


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
        for m in measure(size, args):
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
    write_results("throughput", result, out=args.out, indent=2)
    return result


def parse_args(argv: list[str] | None = None) -> Args:
    """Command-line flags for :class:`Args`."""
    return parse_script_args(Args, "throughput", __doc__, argv)


if __name__ == "__main__":
    main(parse_args())
