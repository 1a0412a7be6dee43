"""A physics-free instance-grasping env with image goals, and a fake embedder whose similarities are known by hand.

Modelled on SB3's ``BitFlippingEnv``: tiny, deterministic, the same Dict-observation contract as
``g2v/KukaInstanceGrasp-v0`` (``observation`` scene, ``desired_goal`` goal image, ``achieved_goal`` outcome image,
uint8 HWC) and the same ``info`` keys (``grasp_success``, ``is_success``, ``grasped_object``, ``goal_object``).

Objects are uniform colours (``COLOURS``). A goal image is its object's colour; the outcome image of a grasp that
held object ``i`` is that colour at half brightness, so its cosine similarity to a goal is the cosine of the two
colours; the empty gripper is uniform grey. With :class:`QuadrantColourEmbedder`:

- cos(red, red) = 1, cos(red, yellow) = cos(green, yellow) = 1/sqrt(2), cos(red, green) = cos(*, blue) = 0.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces

RED, GREEN, YELLOW, BLUE = (200, 0, 0), (0, 200, 0), (200, 200, 0), (0, 0, 200)
COLOURS = (RED, GREEN, YELLOW, BLUE)
EMPTY = (64, 64, 64)


def image(colour: tuple[int, int, int], size: int = 4) -> np.ndarray:
    return np.full((size, size, 3), colour, np.uint8)


def outcome(colour: tuple[int, int, int], size: int = 4) -> np.ndarray:
    return image(tuple(c // 2 for c in colour), size)  # type: ignore[arg-type]


def cos(a: tuple[int, int, int], b: tuple[int, int, int]) -> float:
    va, vb = np.asarray(a, float), np.asarray(b, float)
    return float(va @ vb / np.linalg.norm(va) / np.linalg.norm(vb))


class QuadrantColourEmbedder:
    """Mean colour of each image quadrant: a ``[B, 12]`` non-negative embedding (uint8 HWC or float CHW input)."""

    embedding_dim = 12

    def __init__(self) -> None:
        self.n_embedded = 0

    def embed_outcome(self, images: Any) -> torch.Tensor:
        if isinstance(images, np.ndarray):
            x = torch.from_numpy(images.astype(np.float32) / 255.0)
            x = x[None] if x.ndim == 3 else x
            x = x.permute(0, 3, 1, 2)
        else:
            x = images.float()
        assert x.ndim == 4 and x.shape[1] == 3, x.shape
        self.n_embedded += x.shape[0]
        h, w = x.shape[2] // 2, x.shape[3] // 2
        quads = [x[:, :, :h, :w], x[:, :, :h, w:], x[:, :, h:, :w], x[:, :, h:, w:]]
        return torch.cat([q.mean(dim=(2, 3)) for q in quads], dim=1)


class ColourGraspEnv(gym.Env):
    """Grasp the object whose colour the goal image shows.

    Actions (``Discrete(n_objects + 2)``): ``i < n_objects`` grasps object ``i`` (and holds it), ``n_objects``
    grasps and misses, ``n_objects + 1`` waits. ``continuous=True``: a ``Box(-1, 1, (1,))`` split into the same
    bins. A grasp ends the episode (terminated); ``max_steps`` truncates it.
    """

    metadata = {"render_modes": []}  # noqa: RUF012

    def __init__(self, n_objects: int = 3, image_size: int = 36, max_steps: int = 3, continuous: bool = False) -> None:
        self.n_objects, self.size, self.max_steps, self.continuous = n_objects, image_size, max_steps, continuous
        box = spaces.Box(0, 255, (image_size, image_size, 3), np.uint8)
        self.observation_space = spaces.Dict({"observation": box, "desired_goal": box, "achieved_goal": box})
        self.action_space = (spaces.Box(-1.0, 1.0, (1,), np.float32) if continuous
                             else spaces.Discrete(n_objects + 2))
        self.empty_outcome = image(EMPTY, image_size)
        self._goal, self._steps, self._achieved = 0, 0, self.empty_outcome

    def _obs(self) -> dict[str, np.ndarray]:
        scene = np.full((self.size, self.size, 3), 10 + 20 * self._steps, np.uint8)
        for i in range(self.n_objects):
            scene[i, :, :] = COLOURS[i]
        return {"observation": scene, "desired_goal": image(COLOURS[self._goal], self.size),
                "achieved_goal": self._achieved.copy()}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        self._goal = int(self.np_random.integers(self.n_objects))
        self._steps, self._achieved = 0, self.empty_outcome
        return self._obs(), {"goal_object": self._goal}

    def _decode(self, action: Any) -> int:
        if not self.continuous:
            return int(np.asarray(action).reshape(()))
        u = float(np.clip(np.asarray(action, np.float32).reshape(-1)[0], -1.0, 1.0))
        return min(int((u + 1.0) / 2.0 * (self.n_objects + 2)), self.n_objects + 1)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        a = self._decode(action)
        self._steps += 1
        grasped = a if a < self.n_objects else -1
        attempt = a <= self.n_objects
        if grasped >= 0:
            self._achieved = outcome(COLOURS[grasped], self.size)
        info = {"grasp_success": grasped >= 0, "is_grasp_attempt": attempt, "grasped_object": grasped,
                "goal_object": self._goal, "is_success": grasped == self._goal}
        terminated = attempt
        truncated = not terminated and self._steps >= self.max_steps
        return self._obs(), float(info["is_success"]), terminated, truncated, info

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray | float:
        a, d = np.asarray(achieved_goal).astype(np.int64), np.asarray(desired_goal).astype(np.int64)
        axes = (-3, -2, -1)
        empty = self.empty_outcome if a.shape[-1] == 3 else np.moveaxis(self.empty_outcome, -1, 0)
        held = ~np.all(a == empty, axis=axes)
        match = np.all(2 * a == d, axis=axes)
        r = (held & match).astype(np.float32)
        return float(r) if r.ndim == 0 else r
