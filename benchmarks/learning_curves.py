"""Indiscriminate grasp success against env steps: QT-Opt (pose and closed-loop continuous control; for pose also
with the shipped grasp2vec scene tower as a frozen scene encoder and the spatial action readout, ``qtopt-pose-g2v``)
and SB3 DQN (closed-loop discrete control) on ``g2v/KukaBinGrasp-v0``, evaluated greedily on seen (train) and
unseen (test) objects, next to a uniform random policy of the same control mode.

Writes ``<out>/learning_curves.json`` (curves, random baselines, env steps/s and gradient steps/s while learning)
and ``<out>/learning_curves.png``. Each run trains on the train split; the evaluation envs are reset with fixed
seeds, so every evaluation of a run sees the same bins.

Usage::

    python benchmarks/learning_curves.py                      # the full benchmark (tens of minutes on 2 cores)
    python benchmarks/learning_curves.py --steps 40 --eval-every 20 --eval-episodes 2 --out /tmp/lc   # smoke run
"""

from __future__ import annotations

import multiprocessing as mp
import platform
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import cv2
import gymnasium as gym
import numpy as np
import torch

if __package__ in (None, ""):  # run as `python benchmarks/<name>.py`: `benchmarks` is the checkout's, not installed
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.common import RESULTS_DIR, args_from, script_parser, write_results

RUNS = ("qtopt-pose", "qtopt-pose-g2v", "qtopt-continuous", "dqn-discrete")
SPLITS = ("train", "test")


@dataclass(frozen=True)
class Args:
    """Benchmark settings."""

    steps: int = field(default=2000, metadata={"aliases": ("--budget",)})
    """Env steps of training per run."""
    eval_every: int = 500
    """Env steps between greedy evaluations (one also at step 0)."""
    eval_episodes: int = 40
    """Episodes per split per evaluation."""
    random_episodes: int = 100
    """Episodes per split for the random-policy baseline."""
    runs: tuple[str, ...] = RUNS
    """Which runs, of ``qtopt-pose``, ``qtopt-pose-g2v``, ``qtopt-continuous``, ``dqn-discrete`` (space- or
    comma-separated)."""
    seed: int = 0
    """Seed of the algorithms and of the training envs (evaluation envs use fixed seeds of their own)."""
    n_objects: int = 5
    """Objects per bin."""
    workers: int = 1
    """Runs in parallel (spawned processes, one torch thread each)."""
    out: Path = RESULTS_DIR
    """Folder for the JSON and the PNG."""


def control_of(run: str) -> str:
    """The env control mode of a run name (``qtopt-pose`` and ``qtopt-pose-g2v`` -> ``pose``)."""
    return run.split("-")[1]


def make_env(control: str, split: str, n_objects: int) -> gym.Env:
    """A ``g2v/KukaBinGrasp-v0`` env."""
    import g2v_envs  # noqa: F401  (registers the ids)

    return gym.make("g2v/KukaBinGrasp-v0", control=control, object_split=split, n_objects=n_objects)


def run_episodes(env: gym.Env, act: Any, n: int, seed: int) -> float:
    """Grasp success rate of ``act(obs) -> action`` over ``n`` episodes, the first reset seeded."""
    wins = 0
    obs, _ = env.reset(seed=seed)
    for _ in range(n):
        done, info = False, {}
        while not done:
            obs, _, terminated, truncated, info = env.step(act(obs))
            done = terminated or truncated
        wins += bool(info.get("grasp_success", False))
        obs, _ = env.reset()
    return wins / max(n, 1)


def random_baseline(control: str, args: Args) -> dict[str, float]:
    """Success of uniform random actions on each split."""
    rates = {}
    for k, split in enumerate(SPLITS):
        env = make_env(control, split, args.n_objects)
        env.action_space.seed(args.seed + k)
        rates[split] = run_episodes(env, lambda _obs, e=env: e.action_space.sample(), args.random_episodes,
                                    seed=20_000 + k)
        env.close()
    return rates


def make_model(run: str, env: gym.Env, args: Args) -> Any:
    """The algorithm of a run, with this benchmark's settings."""
    from stable_baselines3 import DQN

    from g2v_sb3.qtopt import QTOpt

    buffer_size = max(args.steps, 100)
    if run.startswith("qtopt"):
        policy_kwargs: dict[str, Any] = {}
        exploration = {"exploration_fraction": 0.4}
        if run.endswith("-g2v"):
            from g2v_sb3 import Grasp2Vec

            # Measured with benchmarks/policy_image_use.py: more random grasps late in the run (epsilon 0.3)
            # lifted this critic's greedy success from 0.43-0.45 to 0.50.
            policy_kwargs = {"scene_encoder": Grasp2Vec.pretrained(), "action_readout": "spatial"}
            exploration = {"exploration_fraction": 0.5, "exploration_final_eps": 0.3}
        return QTOpt("CnnPolicy", env, buffer_size=buffer_size, learning_starts=min(300, args.steps // 4),
                     seed=args.seed, policy_kwargs=policy_kwargs, **exploration)
    return DQN("CnnPolicy", env, buffer_size=buffer_size, learning_starts=min(300, args.steps // 4),
               exploration_fraction=0.4, exploration_final_eps=0.1, target_update_interval=250, train_freq=1,
               batch_size=32, gamma=0.9, learning_rate=3e-4, seed=args.seed)


def train_run(run: str, args: Args) -> dict[str, Any]:
    """Train one run, evaluating every ``eval_every`` steps; returns its curve and throughput."""
    torch.set_num_threads(1)
    from stable_baselines3.common.callbacks import BaseCallback

    control = control_of(run)
    env = make_env(control, "train", args.n_objects)
    env.reset(seed=args.seed)
    eval_envs = {split: make_env(control, split, args.n_objects) for split in SPLITS}
    model = make_model(run, env, args)
    timers = {"train_s": 0.0, "eval_s": 0.0}
    curve: list[dict[str, Any]] = []

    inner_train = model.train

    def timed_train(*a: Any, **kw: Any) -> None:
        t = time.perf_counter()
        inner_train(*a, **kw)
        timers["train_s"] += time.perf_counter() - t

    model.train = timed_train  # measure gradient time apart from collection

    def evaluate(step: int) -> None:
        t = time.perf_counter()
        point: dict[str, Any] = {"step": step}
        for k, (split, ev) in enumerate(eval_envs.items()):
            point[split] = run_episodes(ev, lambda o: model.predict(o, deterministic=True)[0], args.eval_episodes,
                                        seed=10_000 + k)
        curve.append(point)
        timers["eval_s"] += time.perf_counter() - t
        print(f"[{run}] step {step}: success train {point['train']:.3f} test {point['test']:.3f}", flush=True)

    class EvalCallback(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps % args.eval_every == 0:
                evaluate(self.num_timesteps)
            return True

    evaluate(0)
    start = time.perf_counter()
    model.learn(args.steps, callback=EvalCallback())
    wall = time.perf_counter() - start - timers["eval_s"]
    if not curve or curve[-1]["step"] != model.num_timesteps:
        evaluate(model.num_timesteps)
    collect_s = max(wall - timers["train_s"], 1e-9)
    n_updates = int(model._n_updates)
    for e in (env, *eval_envs.values()):
        e.close()
    return {
        "run": run, "algorithm": type(model).__name__, "control": control, "curve": curve,
        "learning_wall_s": wall, "env_steps": int(model.num_timesteps), "gradient_steps": n_updates,
        "env_steps_per_s": model.num_timesteps / max(wall, 1e-9),
        "collect_steps_per_s": model.num_timesteps / collect_s,
        "gradient_steps_per_s": n_updates / max(timers["train_s"], 1e-9),
        "eval_s": timers["eval_s"],
    }


def _job(job: tuple[str, str, Args]) -> tuple[str, str, Any]:
    kind, name, args = job
    torch.set_num_threads(1)
    if kind == "random":
        return kind, name, random_baseline(name, args)
    return kind, name, train_run(name, args)


# -- plot ----------------------------------------------------------------------------------------------------------
_COLORS = {"qtopt-pose": (200, 80, 20), "qtopt-pose-g2v": (160, 30, 160), "qtopt-continuous": (30, 140, 30),
           "dqn-discrete": (30, 30, 200)}
_RANDOM_COLORS = {"pose": (200, 80, 20), "continuous": (30, 140, 30), "discrete": (30, 30, 200)}


def _dashed(img: np.ndarray, p0: tuple[int, int], p1: tuple[int, int], color: tuple[int, int, int],
            dash: int = 8) -> None:
    length = max(int(np.hypot(p1[0] - p0[0], p1[1] - p0[1])), 1)
    for s in range(0, length, 2 * dash):
        a, b = s / length, min(s + dash, length) / length
        q0 = (int(p0[0] + a * (p1[0] - p0[0])), int(p0[1] + a * (p1[1] - p0[1])))
        q1 = (int(p0[0] + b * (p1[0] - p0[0])), int(p0[1] + b * (p1[1] - p0[1])))
        cv2.line(img, q0, q1, color, 2, cv2.LINE_AA)


def plot(results: dict[str, Any], path: Path) -> None:
    """Two panels (pose control; closed-loop control): success against env steps, solid = train (seen) objects,
    dashed = test (unseen), thin dotted = random policy of the same control.
    """
    panels = [("pose control", ["qtopt-pose", "qtopt-pose-g2v"]),
              ("closed-loop control", ["qtopt-continuous", "dqn-discrete"])]
    w, h, margin = 560, 420, 60
    img = np.full((h + 60, 2 * w, 3), 255, np.uint8)
    font = cv2.FONT_HERSHEY_SIMPLEX
    max_step = max([p["step"] for r in results["runs"].values() for p in r["curve"]] + [1])
    for k, (title, names) in enumerate(panels):
        x0, y0, x1, y1 = k * w + margin, 40, (k + 1) * w - 20, h - margin + 20

        def to_px(step: float, rate: float, x0: int = x0, y0: int = y0, x1: int = x1, y1: int = y1) -> tuple[int, int]:
            return int(x0 + step / max_step * (x1 - x0)), int(y1 - rate * (y1 - y0))

        cv2.rectangle(img, (x0, y0), (x1, y1), (0, 0, 0), 1)
        for t in np.linspace(0, 1, 6):
            _, yy = to_px(0, t)
            cv2.line(img, (x0 - 4, yy), (x0, yy), (0, 0, 0), 1)
            cv2.putText(img, f"{t:.1f}", (x0 - 40, yy + 5), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
            xx, _ = to_px(t * max_step, 0)
            cv2.line(img, (xx, y1), (xx, y1 + 4), (0, 0, 0), 1)
            cv2.putText(img, f"{int(t * max_step)}", (xx - 15, y1 + 20), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
        cv2.putText(img, title, (x0 + 60, y0 - 12), font, 0.6, (0, 0, 0), 1, cv2.LINE_AA)
        cv2.putText(img, "env steps", ((x0 + x1) // 2 - 35, y1 + 42), font, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
        cv2.putText(img, "grasp success", (k * w + 2, y0 - 12), font, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
        legend_y = y0 + 18
        for name in names:
            run = results["runs"].get(name)
            if run is None:
                continue
            color = _COLORS[name]
            for split in SPLITS:
                pts = [to_px(p["step"], p[split]) for p in run["curve"]]
                for a, b in zip(pts, pts[1:], strict=False):
                    if split == "train":
                        cv2.line(img, a, b, color, 2, cv2.LINE_AA)
                    else:
                        _dashed(img, a, b, color)
                for p in pts:
                    cv2.circle(img, p, 3, color, -1, cv2.LINE_AA)
            control = run["control"]
            rand = results["random"].get(control, {})
            for split in SPLITS:
                if split in rand:
                    _, yy = to_px(0, rand[split])
                    _dashed(img, (x0, yy), (x1, yy), _RANDOM_COLORS[control], dash=3)
            label = (f"{name}: train {run['curve'][-1]['train']:.2f} / test {run['curve'][-1]['test']:.2f}"
                     f" (random {rand.get('train', float('nan')):.2f} / {rand.get('test', float('nan')):.2f})")
            cv2.putText(img, label, (x0 + 8, legend_y), font, 0.42, color, 1, cv2.LINE_AA)
            legend_y += 18
    note = "solid: train (seen) objects, dashed: test (unseen) objects, dotted: random policy of that control"
    cv2.putText(img, note, (margin, h + 45), font, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), img)


# -- main ----------------------------------------------------------------------------------------------------------
def parse_args(argv: list[str] | None = None) -> Args:
    """Command-line arguments as :class:`Args`."""
    p = script_parser(Args, __doc__, "folder for the JSON and the PNG (default: --results)")
    ns = p.parse_args(argv)
    given = " ".join(ns.runs)
    ns.runs = tuple(r for item in ns.runs for r in item.split(",") if r)  # `--runs a,b` as well as `--runs a b`
    bad = [r for r in ns.runs if r not in RUNS]
    if bad or not ns.runs:
        p.error(f"--runs {given!r}: expected a comma-separated subset of {RUNS}")
    for name in ("steps", "eval_every", "workers"):
        if getattr(ns, name) < 1:
            p.error(f"--{name.replace('_', '-')} {getattr(ns, name)}: expected an integer >= 1")
    ns.out = ns.out or ns.results
    return args_from(ns, Args)


def main(args: Args) -> dict[str, Any]:
    """Run the benchmark; returns what it writes to ``learning_curves.json``."""
    torch.set_num_threads(1)
    start = time.perf_counter()
    controls = sorted({control_of(r) for r in args.runs})
    jobs = [("run", r, args) for r in args.runs] + [("random", c, args) for c in controls]
    if args.workers > 1:
        with mp.get_context("spawn").Pool(min(args.workers, len(jobs))) as pool:
            done = pool.map(_job, jobs, chunksize=1)
    else:
        done = [_job(j) for j in jobs]
    results: dict[str, Any] = {
        "settings": {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(args).items()},
        "machine": {"platform": platform.platform(), "processor": platform.processor(),
                    "cpu_count": mp.cpu_count(), "torch_threads_per_run": 1},
        "runs": {name: value for kind, name, value in done if kind == "run"},
        "random": {name: value for kind, name, value in done if kind == "random"},
    }
    results["wall_s"] = time.perf_counter() - start
    write_results("learning_curves", results, args.out, indent=2)
    plot(results, args.out / "learning_curves.png")
    for name, run in results["runs"].items():
        last = run["curve"][-1]
        rand = results["random"][run["control"]]
        print(f"{name}: success train {last['train']:.3f} test {last['test']:.3f} after {run['env_steps']} steps "
              f"(random {rand['train']:.3f} / {rand['test']:.3f}); {run['env_steps_per_s']:.1f} env steps/s, "
              f"{run['gradient_steps_per_s']:.1f} gradient steps/s, {run['learning_wall_s']:.0f} s learning")
    return results


if __name__ == "__main__":
    main(parse_args())
