"""Resets and grasp attempts in one process grow its memory by under 25 KB each (600; 2,000 in the slow tier)."""

from __future__ import annotations

import os

import gymnasium as gym
import numpy as np
import psutil
import pytest

import g2v_envs  # noqa: F401  (registers the ids)


@pytest.mark.parametrize("n", [pytest.param(600, id="600"), pytest.param(2000, id="2000", marks=pytest.mark.slow)])
def test_resets_and_grasps_do_not_leak(n: int) -> None:
    """RSS grows less than 25 KB a reset and grasp (removeBody + reload leaked ~330 KB a reset: 600 of them would
    grow ~200 MB); the default run takes 600, ``-m slow`` 2,000 (``G2V_MEMORY_EPISODES`` overrides either)."""
    n = int(os.environ.get("G2V_MEMORY_EPISODES", str(n)))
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
