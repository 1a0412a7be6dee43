"""The interface the reward wrapper and the relabeling buffer need from an embedding model.

:class:`g2v_sb3.representation.embedding.Grasp2Vec` satisfies it; so does any object with the same method, e.g. a
test double.

Example:
    >>> import numpy as np
    >>> import torch
    >>> class MeanColour:
    ...     embedding_dim = 3
    ...     def embed_outcome(self, images):
    ...         return torch.as_tensor(np.asarray(images, np.float32).reshape(-1, 4, 3).mean(1))
    >>> isinstance(MeanColour(), OutcomeEmbedder)
    True
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import torch


@runtime_checkable
class OutcomeEmbedder(Protocol):
    """An outcome tower phi_o: images of what the gripper holds to ``[B, D]`` embeddings.

    ``embed_outcome`` must accept a uint8 numpy array ``[B, H, W, 3]`` (or one ``[H, W, 3]`` image) and a float
    torch tensor ``[B, 3, H, W]`` in [0, 1], and return a float32 ``[B, D]`` tensor (grasp2vec's are non-negative,
    so cosine similarities lie in [0, 1]). Callers embed under ``torch.no_grad()`` and normalise the result
    themselves.
    """

    @property
    def embedding_dim(self) -> int:
        """D, the size of each embedding."""
        ...

    def embed_outcome(self, images: Any) -> torch.Tensor:
        """``[B, D]`` embeddings of a batch of outcome (or goal) images."""
        ...


def check_embedder(embedder: object, name: str = "model") -> OutcomeEmbedder:
    """Validate an embedder at a public boundary.

    Args:
        embedder: the candidate.
        name: the argument's name, for the error message.

    Returns:
        ``embedder``, typed.

    Raises:
        ValueError: it has no ``embed_outcome`` method, or it is a torch module in training mode (its batch-norm
            statistics would drift with every reward it computes; call ``.eval()`` first).
    """
    if not callable(getattr(embedder, "embed_outcome", None)):
        raise ValueError(f"{name}={embedder!r}: expected an OutcomeEmbedder (an object with embed_outcome(images), "
                         "such as g2v_sb3.representation.embedding.Grasp2Vec)")
    if isinstance(embedder, torch.nn.Module) and embedder.training:
        raise ValueError(f"{name} is a torch module in training mode: its batch-norm statistics would change with "
                         "every reward; call model.eval() before handing it over")
    return embedder  # type: ignore[return-value]


__all__ = ["OutcomeEmbedder", "check_embedder"]
