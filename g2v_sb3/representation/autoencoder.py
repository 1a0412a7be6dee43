"""The autoencoder baseline of Table 1 / Table 2: grasp2vec's towers trained to reconstruct their own images.

The scene tower learns to reconstruct scenes and the outcome tower outcomes, each through its own small decoder
from the ReLU feature map; the towers then go into a :class:`~g2v_sb3.representation.embedding.Grasp2Vec` and are
evaluated exactly as grasp2vec is. Nothing ties the two spaces together, which is the point of the baseline:
features that describe images well are not features in which ``phi_s(pre) - phi_s(post)`` equals
``phi_o(outcome)``.

Example:
    >>> import torch
    >>> decoder = Decoder(128, 4)
    >>> decoder(torch.zeros(2, 128, 16, 16)).shape
    torch.Size([2, 3, 64, 64])
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from g2v_sb3.representation.embedding import Grasp2Vec, Grasp2VecConfig, to_float_images
from g2v_sb3.representation.triplets import Triplets


class Decoder(nn.Module):
    """Transposed convolutions from a ``[B, C, h, w]`` feature map back to a ``[B, 3, h * stride, w * stride]`` image
    in [0, 1] (``stride`` a power of two).
    """

    def __init__(self, channels: int, stride: int) -> None:
        super().__init__()
        if stride < 1 or stride & (stride - 1):
            raise ValueError(f"stride={stride}: expected a power of two")
        layers: list[nn.Module] = []
        c = channels
        while stride > 1:
            layers += [nn.ConvTranspose2d(c, max(c // 2, 16), 4, 2, 1), nn.ReLU()]
            c, stride = max(c // 2, 16), stride // 2
        layers.append(nn.Conv2d(c, 3, 3, 1, 1))
        self.net = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Feature map -> image."""
        return torch.sigmoid(self.net(x))


def train_autoencoder(data: Triplets, steps: int, batch_size: int = 16, lr: float = 1e-3, seed: int = 0,
                      time_limit_s: float | None = None, config: Grasp2VecConfig | None = None,
                      ) -> tuple[Grasp2Vec, dict[str, Any]]:
    """Train both towers as autoencoders (mean squared reconstruction error) and return them as a model.

    Args:
        data: training triplets (the scenes train the scene tower, the outcomes the outcome tower).
        steps: optimiser steps.
        batch_size: grasps a batch (pre and post scenes both reconstructed).
        lr: Adam learning rate.
        seed: seeds initialisation and batches.
        time_limit_s: stop early after this many seconds.
        config: the towers (default: those of ``Grasp2Vec()`` at the data's image sizes).

    Returns:
        The model (eval mode, batch-norm statistics recalibrated) and a summary.
    """
    from g2v_sb3.representation.train import recalibrate_batch_norm

    torch.manual_seed(seed)
    size, outcome_size = int(data.pregrasp.shape[1]), int(data.outcome.shape[1])
    model = Grasp2Vec(config or Grasp2VecConfig(image_size=size, outcome_size=outcome_size))
    dim = model.embedding_dim
    scene_dec, outcome_dec = Decoder(dim, model.config.scene.stride), Decoder(dim, model.config.outcome.stride)
    params = [*model.parameters(), *scene_dec.parameters(), *outcome_dec.parameters()]
    optimizer = torch.optim.Adam(params, lr=lr)
    rng = np.random.default_rng(seed)
    model.train()
    start, losses = time.perf_counter(), []
    step = 0
    for step in range(1, steps + 1):  # noqa: B007 (the last step is reported)
        idx = rng.integers(0, len(data), batch_size)
        scenes = to_float_images(np.concatenate([data.pregrasp[idx], data.postgrasp[idx]]))
        outcomes = to_float_images(data.outcome[idx])
        rec_s = scene_dec(model.scene_spatial(scenes))
        rec_o = outcome_dec(model.outcome_spatial(outcomes))
        loss = F.mse_loss(rec_s, scenes) + F.mse_loss(rec_o, outcomes)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
        if time_limit_s is not None and time.perf_counter() - start > time_limit_s:
            break
    recalibrate_batch_norm(model, data, batch_size, seed)
    model.eval()
    return model, {"steps": step, "wall_s": time.perf_counter() - start, "final_mse": float(np.mean(losses[-50:]))}
