"""2,000 resets and grasp attempts in one process grow its memory by under 50 MB."""

from __future__ import annotations

import os

import gymnasium as gym
import numpy as np
import psutil

import g2v_envs  # noqa: F401  (registers the ids)


def test_two_thousand_resets_and_grasps_do_not_leak() -> None:
    n = int(os.environ.get("G2V_MEMORY_EPISODES", "2000"))
    env = gym.make("g2v/KukaBinGrasp-v0", control="pose", n_objects=2, image_size=16)
    rng = np.random.default_rng(0)
    process = psutil.Process()
    env.reset(seed=0)
    for _ in range(50):  # warm up: caches, first pool, first rebuild
        env.step(rng.uniform(-1, 1, 3).astype(np.float32))
        env.reset()
    before = process.memory_info().rss
    for _ in range(n):
        env.step(rng.uniform(-1, 1, 3).astype(np.float32))
        env.reset()
    grown = (process.memory_info().rss - before) / 2**20
    env.close()
    assert grown < 50 * n / 2000, f"memory grew {grown:.1f} MB over {n} resets and grasps"
