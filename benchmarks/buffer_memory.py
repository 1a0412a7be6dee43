"""Bytes per transition: GoalRelabelingReplayBuffer against SB3's stock HerReplayBuffer on g2v/KukaInstanceGrasp-v0.

Real episodes of the instance env (random actions; closed-loop ``discrete`` control, episodes of up to 8 steps, and
one-step ``pose`` control) fill both buffers to capacity. To measure a buffer larger than the episodes it is cheap to
simulate, the episodes are tiled: each copy gets its own scene and goal images (one pixel changed), so
deduplication gets no credit beyond the structure real data has (a goal repeated over its episode, the empty
gripper shown before every grasp and after every miss, each scene handed on from ``s'`` to the next ``s``).

Both buffers are measured with :func:`g2v_sb3.reward.relabel.replay_buffer_nbytes`: every numpy array they hold, the
image stores, and the info dicts of SB3's object array. "allocated" is what the process holds (an image store
grows by a quarter when full); "live" counts only the distinct images in use.

Usage: ``python benchmarks/buffer_memory.py --episodes 8 --transitions 4096``
"""

from __future__ import annotations

import platform
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.her.her_replay_buffer import HerReplayBuffer

if __package__ in (None, ""):  # run as `python benchmarks/<name>.py`: `benchmarks` is the checkout's, not installed
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import g2v_envs  # noqa: F401  (registers the ids)
from benchmarks.common import parse_script_args, results_path, write_results
from g2v_sb3.representation.embedding import Grasp2Vec, Grasp2VecConfig
from g2v_sb3.reward.relabel import GoalRelabelingReplayBuffer, replay_buffer_nbytes

RESULTS = results_path("buffer_memory")
Step = tuple[dict[str, np.ndarray], dict[str, np.ndarray], Any, float, bool, dict[str, Any]]


@dataclass(frozen=True)
class Args:
    """Benchmark settings."""

    episodes: int = 8
    """real episodes collected per control mode"""
    transitions: int = 4096
    """buffer capacity (and transitions added to each buffer)"""
    image_size: int = 64
    """scene and goal image side (pixels)"""
    controls: str = "discrete,pose"
    """comma-separated control modes"""
    seed: int = 0
    """seed of the env and of the random actions"""
    out: str = str(RESULTS)
    """where the JSON goes"""


def collect(control: str, args: Args) -> tuple[list[list[Step]], spaces.Dict, spaces.Space]:
    """Random-action episodes of the instance env: a list of episodes, each a list of steps."""
    env = gym.make("g2v/KukaInstanceGrasp-v0", control=control, image_size=args.image_size, n_objects=4)
    env.action_space.seed(args.seed)
    episodes = []
    obs, _ = env.reset(seed=args.seed)
    for _ in range(args.episodes):
        steps: list[Step] = []
        done = False
        while not done:
            action = env.action_space.sample()
            next_obs, reward, terminated, truncated, info = env.step(action)
            done = terminated or truncated
            info = {k: info[k] for k in ("grasp_success", "is_success", "goal_object", "grasped_object")}
            if truncated and not terminated:
                info["TimeLimit.truncated"] = True
            steps.append((obs, next_obs, action, float(reward), done, info))
            obs = next_obs
        episodes.append(steps)
        obs, _ = env.reset()
    space, action_space = env.observation_space, env.action_space
    env.close()
    assert isinstance(space, spaces.Dict)  # noqa: S101 - the instance env's contract
    return episodes, space, action_space


def _marked(image: np.ndarray, copy: int) -> np.ndarray:
    """The image with its first pixel set from ``copy``: a distinct image per tiled copy."""
    out = image.copy()
    out.reshape(-1)[:3] = (copy % 251, (copy // 251) % 251, 7)
    return out


def fill(buffer: HerReplayBuffer, episodes: list[list[Step]], n: int) -> None:
    """Add ``n`` transitions, tiling the episodes (each copy with distinct scenes and goal images)."""
    added, copy = 0, 0
    while added < n:
        for steps in episodes:
            copy += 1
            for obs, next_obs, action, reward, done, info in steps:
                o = {"observation": _marked(obs["observation"], copy),
                     "desired_goal": _marked(obs["desired_goal"], copy), "achieved_goal": obs["achieved_goal"]}
                no = {"observation": _marked(next_obs["observation"], copy),
                      "desired_goal": _marked(next_obs["desired_goal"], copy),
                      "achieved_goal": next_obs["achieved_goal"] if not info["grasp_success"]
                      else _marked(next_obs["achieved_goal"], copy)}
                buffer.add({k: v[None] for k, v in o.items()}, {k: v[None] for k, v in no.items()},
                           np.asarray(action).reshape(1, -1), np.array([reward]), np.array([done]), [info])
                added += 1
                if added == n:
                    return


def live_bytes(buffer: GoalRelabelingReplayBuffer) -> int:
    """Bytes of the buffer with each image store counted at its live items only."""
    total = replay_buffer_nbytes(buffer)
    for store in {id(s): s for s in buffer.stores.values()}.values():
        item = store.data[0].nbytes
        total -= (store.capacity - len(store)) * item
    return total


def measure(control: str, args: Args) -> dict[str, Any]:
    """Both buffers filled with the same transitions of one control mode."""
    episodes, space, action_space = collect(control, args)
    n = args.transitions
    stock = HerReplayBuffer(n, space, action_space, env=None, device="cpu")  # type: ignore[arg-type]
    fill(stock, episodes, n)
    torch.manual_seed(args.seed)
    # an untrained model of the goals' size (the memory does not depend on its weights)
    model = Grasp2Vec(Grasp2VecConfig(image_size=args.image_size, outcome_size=args.image_size)).eval()
    ours = GoalRelabelingReplayBuffer(n, space, action_space, device="cpu", model=model, schemes=("pl", "es"),
                                      seed=args.seed)
    fill(ours, episodes, n)
    ours.sample(32)  # allocates the embedding table
    lengths = [len(steps) for steps in episodes]
    holds = [steps[-1][5]["grasp_success"] for steps in episodes]
    image_bytes = args.image_size ** 2 * 3
    result: dict[str, Any] = {
        "control": control,
        "episodes": len(episodes),
        "mean_episode_length": float(np.mean(lengths)),
        "hold_rate": float(np.mean(holds)),
        "transitions": n,
        "image_bytes": image_bytes,
        "stock_her_bytes_per_transition": replay_buffer_nbytes(stock) / n,
        "ours_allocated_bytes_per_transition": replay_buffer_nbytes(ours) / n,
        "ours_live_bytes_per_transition": live_bytes(ours) / n,
        "distinct_images": {k: len(s) for k, s in ours.stores.items() if k != "achieved_goal"},
    }
    result["ratio_stock_over_ours_allocated"] = (result["stock_her_bytes_per_transition"]
                                                 / result["ours_allocated_bytes_per_transition"])
    result["stock_gb_per_100k"] = result["stock_her_bytes_per_transition"] * 1e5 / 1e9
    result["ours_allocated_gb_per_100k"] = result["ours_allocated_bytes_per_transition"] * 1e5 / 1e9
    return result


def main(args: Args) -> dict[str, Any]:
    """Measure every control mode, print a table and write the JSON."""
    torch.set_num_threads(1)
    start = time.perf_counter()
    rows = [measure(control, args) for control in args.controls.split(",") if control]
    for r in rows:
        print(f"{r['control']:9s} L={r['mean_episode_length']:.1f} {args.image_size}px: stock HER "
              f"{r['stock_her_bytes_per_transition']:9.0f} B/transition, "
              f"ours {r['ours_allocated_bytes_per_transition']:8.0f} allocated "
              f"({r['ours_live_bytes_per_transition']:.0f} live), "
              f"{r['ratio_stock_over_ours_allocated']:.1f}x less")
    result = {"args": asdict(args), "results": rows, "seconds": time.perf_counter() - start,
              "machine": platform.platform(), "note": __doc__.split("\n\n")[1].replace("\n", " ")}
    write_results("buffer_memory", result, out=args.out, indent=2)
    return result


def parse_args(argv: list[str] | None = None) -> Args:
    """Command-line flags for :class:`Args`."""
    return parse_script_args(Args, "buffer_memory", __doc__, argv, out_type=str)


if __name__ == "__main__":
    main(parse_args())
