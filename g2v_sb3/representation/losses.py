"""The grasp2vec objective: a symmetric n-pairs loss on raw dot products (Sohn 2016; Jang et al. 2018, sec. 3.2).

For a batch of B successful grasps, the anchors are the scene differences ``a_i = phi_s(pre_i) - phi_s(post_i)``
and the positives the outcome embeddings ``p_i = phi_o(o_i)``. One direction of the loss is

    NPairs(a, p) = mean_i [ -log softmax_j(a_i . p_j)[i] ] + lambda (mean_i |a_i|^2 + mean_i |p_i|^2),

the tf-slim ``npairs_loss`` the authors call (its ``0.25 * reg_lambda`` with ``reg_lambda = 0.002`` is the paper's
lambda = 0.0005); grasp2vec sums both directions, so the regulariser counts twice. No normalisation, no temperature.

Example:
    >>> import torch
    >>> a = torch.tensor([[1.0, 0.0], [0.0, 1.0]])
    >>> terms = grasp2vec_loss_terms(a, torch.zeros(2, 2), a)
    >>> round(float(terms.anchor_to_outcome), 4), round(float(terms.regularizer), 4)
    (0.3133, 0.001)
"""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F

#: The paper's weight of the squared-norm regulariser.
REG_LAMBDA = 0.0005
#: The default temperature of :func:`localisation_loss`, in units of the heatmap's raw dot products.
LOCALISATION_TEMPERATURE = 10.0


class LossTerms(NamedTuple):
    """The parts of :func:`grasp2vec_loss` (scalars)."""

    loss: torch.Tensor
    #: cross-entropy of retrieving each grasp's outcome from its scene difference
    anchor_to_outcome: torch.Tensor
    #: cross-entropy of retrieving each grasp's scene difference from its outcome
    outcome_to_anchor: torch.Tensor
    #: ``lambda (mean |a|^2 + mean |p|^2)``, counted once here (the loss counts it twice)
    regularizer: torch.Tensor


def _check(name: str, x: torch.Tensor) -> None:
    if x.ndim != 2:
        raise ValueError(f"{name} has shape {tuple(x.shape)}: expected [batch, dim] embeddings")


def npairs_loss(anchor: torch.Tensor, positive: torch.Tensor, reg_lambda: float = REG_LAMBDA) -> torch.Tensor:
    """One direction of the n-pairs loss: softmax cross-entropy of ``anchor @ positive.T`` against the diagonal,
    averaged over anchors, plus ``reg_lambda`` times the mean squared norms of both sets.

    Args:
        anchor: ``[B, D]`` anchors.
        positive: ``[B, D]`` positives, row i pairs with anchor i.
        reg_lambda: weight of the squared-norm regulariser.

    Returns:
        The scalar loss.
    """
    _check("anchor", anchor)
    _check("positive", positive)
    if anchor.shape != positive.shape:
        raise ValueError(f"anchor {tuple(anchor.shape)} and positive {tuple(positive.shape)}: expected equal shapes")
    logits = anchor @ positive.T  # [B, B]
    labels = torch.arange(anchor.shape[0], device=anchor.device)
    reg = anchor.pow(2).sum(1).mean() + positive.pow(2).sum(1).mean()
    return F.cross_entropy(logits, labels) + reg_lambda * reg


def grasp2vec_loss_terms(
    pregrasp: torch.Tensor, postgrasp: torch.Tensor, outcome: torch.Tensor, reg_lambda: float = REG_LAMBDA,
    non_negative: bool = False,
) -> LossTerms:
    """The symmetric grasp2vec loss and its parts.

    Args:
        pregrasp: ``[B, D]`` scene embeddings before the grasps.
        postgrasp: ``[B, D]`` scene embeddings after them.
        outcome: ``[B, D]`` outcome embeddings.
        reg_lambda: weight of the squared-norm regulariser.
        non_negative: pass the scene difference through a ReLU (the authors' option for objects that fall into the
            bin during a grasp).

    Returns:
        The loss and its parts.
    """
    for name, x in (("pregrasp", pregrasp), ("postgrasp", postgrasp), ("outcome", outcome)):
        _check(name, x)
    if not pregrasp.shape == postgrasp.shape == outcome.shape:
        raise ValueError(f"pregrasp {tuple(pregrasp.shape)}, postgrasp {tuple(postgrasp.shape)} and outcome "
                         f"{tuple(outcome.shape)}: expected one [batch, dim] shape")
    anchor = pregrasp - postgrasp
    if non_negative:
        anchor = torch.relu(anchor)
    labels = torch.arange(anchor.shape[0], device=anchor.device)
    logits = anchor @ outcome.T  # [B, B]: row i = anchor i against every outcome
    reg = reg_lambda * (anchor.pow(2).sum(1).mean() + outcome.pow(2).sum(1).mean())
    a_to_o = F.cross_entropy(logits, labels)
    o_to_a = F.cross_entropy(logits.T, labels)
    return LossTerms(a_to_o + o_to_a + 2 * reg, a_to_o, o_to_a, reg)


def localisation_loss(outcome: torch.Tensor, pre_spatial: torch.Tensor, post_spatial: torch.Tensor,
                      temperature: float = LOCALISATION_TEMPERATURE) -> torch.Tensor:
    """The grasped object is in the pre-grasp scene and not in the post-grasp one (a label-free localisation term;
    not in the paper).

    With the heatmaps ``h_pre = phi_o(o) . phi_spatial(pre)`` and ``h_post`` per cell, the loss is the
    cross-entropy of "the outcome lies in the pre-grasp scene" when one softmax at ``temperature`` runs over the
    cells of both:

        mean_i softplus( LSE_c (h_post_i(c) / T) - LSE_c (h_pre_i(c) / T) ),   LSE_c x(c) = log sum_c exp x(c).

    The other objects of the bin are in both scenes, so the term only falls when the grasped object's cells of the
    pre-grasp scene outscore every other object's: the localisation the paper's heatmap is read for. The n-pairs
    loss sees only the pooled maps, where a distractor's response cancels in ``pre - post``. The temperature
    matters: a trained model's heatmap peaks at ~200, so at T = 1 the softmax is a hard max, and where a distractor
    outscores the object the term sits at log 2 with no gradient towards the object's cells.

    Args:
        outcome: ``[B, D]`` outcome embeddings.
        pre_spatial: ``[B, D, h, w]`` scene maps before the grasps.
        post_spatial: ``[B, D, h, w]`` scene maps after them.
        temperature: divides every heatmap value (> 0).

    Returns:
        The scalar loss.
    """
    _check("outcome", outcome)
    if not temperature > 0:
        raise ValueError(f"temperature={temperature}: expected > 0")
    if pre_spatial.ndim != 4 or pre_spatial.shape != post_spatial.shape:
        raise ValueError(f"pre_spatial {tuple(pre_spatial.shape)} and post_spatial {tuple(post_spatial.shape)}: "
                         "expected one [batch, dim, h, w] shape")
    if pre_spatial.shape[:2] != outcome.shape:
        raise ValueError(f"pre_spatial {tuple(pre_spatial.shape)} and outcome {tuple(outcome.shape)}: expected "
                         "[batch, dim] to match")
    h_pre = torch.einsum("bd,bdhw->bhw", outcome, pre_spatial).flatten(1)
    h_post = torch.einsum("bd,bdhw->bhw", outcome, post_spatial).flatten(1)
    return F.softplus(torch.logsumexp(h_post / temperature, 1) - torch.logsumexp(h_pre / temperature, 1)).mean()


def grasp2vec_loss(
    pregrasp: torch.Tensor, postgrasp: torch.Tensor, outcome: torch.Tensor, reg_lambda: float = REG_LAMBDA,
    non_negative: bool = False,
) -> torch.Tensor:
    """``NPairs(pre - post, outcome) + NPairs(outcome, pre - post)``: the scalar loss of
    :func:`grasp2vec_loss_terms`.
    """
    return grasp2vec_loss_terms(pregrasp, postgrasp, outcome, reg_lambda, non_negative).loss
