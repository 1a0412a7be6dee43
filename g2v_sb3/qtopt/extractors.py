"""A features extractor for SB3's own algorithms (SAC, DQN, TD3, ...) on the envs' small images.

SB3's ``NatureCNN`` (its ``CnnPolicy`` default) needs images of 36 px or more; the envs' closed-loop scenes are often
32 px (``image_size=32``: a quarter of the 64 px learner's cost). :class:`SmallCnn` reads any size from 16 px with
the QT-Opt critic's own image tower, and puts the gripper's state of a ``gripper_state=True`` observation beside it.

Example:
    >>> from stable_baselines3 import SAC  # doctest: +SKIP
    >>> SAC("CnnPolicy", env, policy_kwargs={"features_extractor_class": SmallCnn})  # doctest: +SKIP
"""

from __future__ import annotations

from typing import Any

import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn


class SmallCnn(BaseFeaturesExtractor):
    """The scene through a 5x5 stride-2 conv, a pool, a 3x3 conv, a pool and a 3x3 conv (ReLUs between), flattened
    into ``features_dim`` by a linear layer and a ReLU; with a Dict observation (``"observation"`` the image,
    ``"gripper"`` the state vector) the state is concatenated after it as it is.

    Args:
        observation_space: a channel-first image Box, or a Dict with ``"observation"`` and ``"gripper"``.
        features_dim: the image features' width (the extractor's ``features_dim`` adds the state's).
        n_channels: the convolutions' width.
    """

    def __init__(self, observation_space: spaces.Space, features_dim: int = 128, n_channels: int = 32) -> None:
        state = 0
        image = observation_space
        if isinstance(observation_space, spaces.Dict):
            if not {"observation", "gripper"} <= set(observation_space.spaces):
                raise ValueError(f"observation space keys {sorted(observation_space.spaces)}: expected "
                                 "'observation' (the image) and 'gripper' (gripper_state=True)")
            image = observation_space["observation"]
            gripper = observation_space["gripper"]
            state = int(gripper.shape[0]) if isinstance(gripper, spaces.Box) else 0
        if not isinstance(image, spaces.Box) or len(image.shape) != 3 or min(image.shape[1:]) < 16:
            raise ValueError(f"image space {image}: expected a channel-first image Box of 16 px or more")
        super().__init__(observation_space, features_dim + state)
        c = image.shape[0]
        self.cnn = nn.Sequential(
            nn.Conv2d(c, n_channels, 5, stride=2, padding=2), nn.ReLU(), nn.MaxPool2d(2),
            nn.Conv2d(n_channels, n_channels, 3, padding=1), nn.ReLU(), nn.MaxPool2d(2),
            nn.Conv2d(n_channels, n_channels, 3, padding=1), nn.ReLU(), nn.Flatten(),
        )
        with torch.no_grad():
            n = self.cnn(torch.zeros(1, *image.shape)).shape[1]
        self.fc = nn.Sequential(nn.Linear(n, features_dim), nn.ReLU())
        self.has_state = state > 0

    def forward(self, obs: Any) -> torch.Tensor:
        """``[B, features_dim (+ state)]`` features of a batch (images already scaled by SB3's preprocessing)."""
        if not self.has_state:
            return self.fc(self.cnn(obs))
        return torch.cat([self.fc(self.cnn(obs["observation"])), obs["gripper"]], dim=1)


__all__ = ["SmallCnn"]
