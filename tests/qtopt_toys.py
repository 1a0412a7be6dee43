"""Toy envs, embedders and a success rate for the QT-Opt tests (tests/test_qtopt.py): bandits whose answer is known."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from torch import nn


# -- toy envs ------------------------------------------------------------------------------------------------------
class MarkerBandit(gym.Env):
    """One-step contextual bandit: a white square at a random position p in a black image; reward 1 iff the 2-d
    action lies within `radius` of p (the image's [-1, 1]^2 coordinates). Random actions succeed with probability
    about pi r^2 / 4 (0.07 for r = 0.3)."""

    def __init__(self, size: int = 32, radius: float = 0.3) -> None:
        self.size, self.radius = size, radius
        self.observation_space = spaces.Box(0, 255, (size, size, 3), np.uint8)
        self.action_space = spaces.Box(-1, 1, (2,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.p = self.np_random.uniform(-0.8, 0.8, 2)
        img = np.zeros((self.size, self.size, 3), np.uint8)
        cx, cy = np.round((self.p + 1) / 2 * (self.size - 1)).astype(int)
        img[max(cy - 2, 0):cy + 2, max(cx - 2, 0):cx + 2] = 255
        self.img = img
        return img, {}

    def step(self, action):
        reward = float(np.linalg.norm(np.asarray(action, dtype=np.float64) - self.p) < self.radius)
        return self.img, reward, True, False, {"is_success": reward > 0}


class TwoStepMarker(gym.Env):
    """Two-step chain: the marker image of :class:`MarkerBandit`, on a grey background at step 0 (black at step 1).
    The first action only moves on (reward 0, not terminal); the second is rewarded as the bandit's and ends
    the episode. So Q(s0, a) = gamma * max Q(s1, .) for every a, and Q(s1, a) = 1 near the marker, 0 far from it."""

    def __init__(self, size: int = 32, radius: float = 0.3) -> None:
        self.bandit = MarkerBandit(size, radius)
        self.observation_space, self.action_space = self.bandit.observation_space, self.bandit.action_space

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if seed is not None:
            self.bandit.reset(seed=seed)
        img, _ = self.bandit.reset()
        self.t = 0
        return self.first(img), {}

    @staticmethod
    def first(img: np.ndarray) -> np.ndarray:
        return np.where(img == 0, 96, img).astype(np.uint8)

    def step(self, action):
        if self.t == 0:
            self.t = 1
            return self.bandit.img, 0.0, False, False, {"is_success": False}
        return self.bandit.step(action)


class StateBandit(gym.Env):
    """One-step toy whose answer is in the state, not the image: the image is blank grey, the ``"gripper"`` vector
    is ``[s, 0]`` with s = 0 or 1 at random; reward 1 iff the action's first component is beyond 0.5 on s's side
    (above for s = 1, below -0.5 for s = 0). Random actions succeed 25 % of the time; a policy blind to the state
    at most 50 %; one that reads it, always."""

    def __init__(self, size: int = 16) -> None:
        self.size = size
        img = spaces.Box(0, 255, (size, size, 3), np.uint8)
        self.observation_space = spaces.Dict({"observation": img, "gripper": spaces.Box(0.0, 1.0, (2,), np.float32)})
        self.action_space = spaces.Box(-1, 1, (2,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.s = int(self.np_random.integers(2))
        img = np.full((self.size, self.size, 3), 128, np.uint8)
        self.obs = {"observation": img, "gripper": np.array([self.s, 0.0], np.float32)}
        return self.obs, {}

    def step(self, action):
        x = float(np.asarray(action)[0])
        reward = float(x > 0.5 if self.s == 1 else x < -0.5)
        return self.obs, reward, True, False, {"is_success": reward > 0}


class ColorGoalBandit(gym.Env):
    """Goal-conditioned one-step toy: a red and a green square; the goal image is a red or green frame; reward 1
    iff the action is near the square of the goal's colour. Dict obs as the instance env's."""

    COLORS = np.array([[255, 0, 0], [0, 255, 0]], np.uint8)

    def __init__(self, size: int = 32, radius: float = 0.3) -> None:
        self.size, self.radius = size, radius
        img = spaces.Box(0, 255, (size, size, 3), np.uint8)
        self.observation_space = spaces.Dict({"observation": img, "desired_goal": img, "achieved_goal": img})
        self.action_space = spaces.Box(-1, 1, (2,), np.float32)

    def _goal_image(self, k: int) -> np.ndarray:
        return np.broadcast_to(self.COLORS[k], (self.size, self.size, 3)).copy()

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.p = self.np_random.uniform(-0.8, 0.8, (2, 2))
        while np.linalg.norm(self.p[0] - self.p[1]) < 0.7:
            self.p[1] = self.np_random.uniform(-0.8, 0.8, 2)
        self.goal = int(self.np_random.integers(2))
        img = np.zeros((self.size, self.size, 3), np.uint8)
        for k in range(2):
            cx, cy = np.round((self.p[k] + 1) / 2 * (self.size - 1)).astype(int)
            img[max(cy - 2, 0):cy + 2, max(cx - 2, 0):cx + 2] = self.COLORS[k]
        self.img = img
        return self._obs(np.zeros_like(img)), {}

    def _obs(self, achieved):
        return {"observation": self.img, "desired_goal": self._goal_image(self.goal), "achieved_goal": achieved}

    def step(self, action):
        dists = np.linalg.norm(np.asarray(action, dtype=np.float64) - self.p, axis=1)
        hit = int(np.argmin(dists)) if dists.min() < self.radius else -1
        achieved = self._goal_image(hit) if hit >= 0 else np.zeros_like(self.img)
        reward = float(hit == self.goal)
        return self._obs(achieved), reward, True, False, {"is_success": reward > 0}

    def compute_reward(self, achieved_goal, desired_goal, info):
        a = np.asarray(achieved_goal).reshape(len(achieved_goal), -1) if np.ndim(achieved_goal) == 4 else None
        if a is None:
            return float(np.array_equal(achieved_goal, desired_goal) and np.any(achieved_goal))
        d = np.asarray(desired_goal).reshape(len(desired_goal), -1)
        return ((a == d).all(axis=1) & a.any(axis=1)).astype(np.float32)


class TinyEmbedder(nn.Module):
    """A frozen stand-in for Grasp2Vec: mean colour per channel (non-negative), D = 3."""

    embedding_dim = 3

    def __init__(self) -> None:
        super().__init__()
        self.scale = nn.Parameter(torch.ones(3))

    def embed_outcome(self, x: torch.Tensor) -> torch.Tensor:
        return x.mean(dim=(2, 3)) * self.scale


class PooledPixels(nn.Module):
    """A frozen stand-in for grasp2vec's scene tower: 4 x 4 average pooling, so ``scene_spatial`` is [B, 3, H/4, W/4]
    (one learnable scale so that freezing can be checked)."""

    def __init__(self) -> None:
        super().__init__()
        self.scale = nn.Parameter(torch.ones(1))
        self.calls = 0

    def scene_spatial(self, x: torch.Tensor) -> torch.Tensor:
        self.calls += 1
        return nn.functional.avg_pool2d(x, 4) * self.scale


def success_rate(model, env, n: int, seed: int) -> float:
    env.reset(seed=seed)
    wins = 0.0
    for _ in range(n):
        obs, _ = env.reset()
        action, _ = model.predict(obs, deterministic=True)
        wins += env.step(action)[1]
    return wins / n


# -- CEM -----------------------------------------------------------------------------------------------------------
