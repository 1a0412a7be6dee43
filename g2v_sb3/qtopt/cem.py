"""The cross-entropy method (CEM) over a box, batched over states, as QT-Opt uses it to pick actions.

Example:
    >>> import torch
    >>> target = torch.tensor([0.3, -0.5])
    >>> def objective(actions):  # [B, N, 2] -> [B, N]
    ...     return -((actions - target) ** 2).sum(-1)
    >>> low, high = -torch.ones(2), torch.ones(2)
    >>> result = cem_maximize(objective, 1, low, high, torch.Generator().manual_seed(0), n_iterations=4)
    >>> bool(torch.allclose(result.action[0], target, atol=0.1))
    True
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import torch


class CEMResult(NamedTuple):
    """The best action found for each state of a batch.

    Attributes:
        action: ``[B, d]`` the highest-scoring sample seen over all iterations.
        value: ``[B]`` its objective value.
    """

    action: torch.Tensor
    value: torch.Tensor


def check_cem_settings(n_samples: int, n_elites: int, n_iterations: int) -> None:
    """Validate CEM settings.

    Raises:
        ValueError: naming the value and what is expected.
    """
    if isinstance(n_samples, bool) or not isinstance(n_samples, int) or n_samples < 2:
        raise ValueError(f"n_samples={n_samples!r}: expected an integer >= 2")
    if isinstance(n_elites, bool) or not isinstance(n_elites, int) or not 2 <= n_elites <= n_samples:
        raise ValueError(f"n_elites={n_elites!r}: expected an integer in [2, n_samples={n_samples}] (the refit "
                         "estimates a standard deviation, so it needs at least two elites)")
    if isinstance(n_iterations, bool) or not isinstance(n_iterations, int) or n_iterations < 1:
        raise ValueError(f"n_iterations={n_iterations!r}: expected an integer >= 1")


def cem_maximize(
    objective: Callable[[torch.Tensor], torch.Tensor],
    batch_size: int,
    low: torch.Tensor,
    high: torch.Tensor,
    generator: torch.Generator,
    n_samples: int = 64,
    n_elites: int = 6,
    n_iterations: int = 2,
    shared_noise: bool = False,
) -> CEMResult:
    """Maximise ``objective`` over the box ``[low, high]`` independently for each of ``batch_size`` states.

    The first iteration samples uniformly over the box (the tensor2robot code starts from N(0, 1); a uniform
    start covers a bounded box evenly); each later one samples a Gaussian refitted (mean, and standard deviation
    with ``ddof=1``) to the previous iteration's ``n_elites`` best samples, clipped to the box. The result is the
    best sample seen in any iteration (tensor2robot returns the last iteration's best; keeping the best so far can
    only score higher). The defaults (64 samples, 6 elites, 2 iterations) are QT-Opt's.

    Args:
        objective: maps ``[B, N, d]`` actions to ``[B, N]`` scores; called once per iteration, so a Q-network can
            run its state tower once outside and broadcast it over the ``N`` samples.
        batch_size: B, the number of states.
        low: ``[d]`` lower corner of the box.
        high: ``[d]`` upper corner.
        generator: the torch generator all sampling draws from (on the device of ``low``).
        n_samples: N, samples per iteration.
        n_elites: samples kept to refit the Gaussian.
        n_iterations: sampling rounds.
        shared_noise: draw one ``[N, d]`` set of noise per iteration and use it for every state of the batch, so
            that a state's result does not depend on the other states or on its place in the batch (with a
            generator seeded the same way, the same state always gets the same action).

    Returns:
        The best action and its score per state.

    Raises:
        ValueError: for invalid settings or a box whose corners do not have one shape with ``low < high``.
    """
    check_cem_settings(n_samples, n_elites, n_iterations)
    if low.ndim != 1 or low.shape != high.shape or not bool(torch.all(low < high)):
        raise ValueError(f"a box from {low.tolist()} to {high.tolist()}: expected two [d] corners with low < high")
    d = low.shape[0]
    span = high - low
    best_action = torch.zeros(batch_size, d, dtype=low.dtype, device=low.device)
    best_value = torch.full((batch_size,), -torch.inf, dtype=low.dtype, device=low.device)
    mean = std = None
    for it in range(n_iterations):
        noise_shape = (1 if shared_noise else batch_size, n_samples, d)
        if it == 0:
            u = torch.rand(noise_shape, generator=generator, dtype=low.dtype, device=low.device)
            samples = (low + u * span).expand(batch_size, -1, -1)  # [B, N, d]
        else:
            assert mean is not None and std is not None  # noqa: S101 - set by the previous iteration
            eps = torch.randn(noise_shape, generator=generator, dtype=low.dtype, device=low.device)
            samples = torch.maximum(torch.minimum(mean[:, None] + std[:, None] * eps, high), low)  # [B, N, d]
        scores = objective(samples)
        if scores.shape != (batch_size, n_samples):
            raise ValueError(f"objective returned shape {tuple(scores.shape)}: expected [B, N] = "
                             f"[{batch_size}, {n_samples}]")
        top_values, top_idx = torch.topk(scores, n_elites, dim=1)  # [B, K], sorted best first
        elites = torch.gather(samples, 1, top_idx[..., None].expand(-1, -1, d))  # [B, K, d]
        improved = top_values[:, 0] > best_value
        best_value = torch.where(improved, top_values[:, 0], best_value)
        best_action = torch.where(improved[:, None], elites[:, 0], best_action)
        mean = elites.mean(dim=1)
        std = elites.std(dim=1, correction=1)
    return CEMResult(best_action, best_value)
