"""The keep check of :class:`~g2v_sb3.instance.localise.LocalisingGrasper` (since 1.2.0): did the grasp lift the goal?

The paper's check keeps a grasp when the cosine of grasp2vec's outcome embedding and the goal's reaches 0.7. It tells
seen objects apart (ROC AUC 0.97 between the right and a wrong object held, on tuning bins) but novel ones less well
(0.89): it kept the wrong novel object in 11.7 % of trials. Two other pieces of evidence, read from the same images,
tell novel objects apart better and fail on other grasps (``benchmarks/studies/keep_checks.py``):

- **colour**: the outcome and the goal show an object of the same colours (:func:`colour_overlap`; AUC 0.97 / 0.92);
- **gone**: the goal's heatmap peak left the bin: grasp2vec's heatmap of the goal on the scene after the grasp peaks
  lower than on the scene before (:func:`goal_gone`), as it does when the goal's object was the one taken.

:func:`keep_score` weighs the two by a logistic regression fitted on seen tuning grasps (right object against wrong),
with its threshold calibrated on seen tuning trials (the most successes with the wrong object kept in at most 2 % of
them); novel objects never entered the fit. On Table 2-style evaluation trials (``benchmarks/localise_grasp.py``) it
kept the goal within 5 grasps in 96.0 / 90.0 % of trials (seen / novel) and the wrong object in 0.3 / 5.0 %, where the
cosine at 0.7 reads 94.3 / 83.3 and 1.7 / 11.7.

Colour: an outcome image shows the held object on the outcome camera's white background with the gripper's neutral
grey fingers. The object's pixels are the others: every pixel that is not pure white and not a neutral grey as dark as
the gripper's (lighter neutral pixels count, so grey objects have pixels). Their colours, quantised to ``LEVELS``
levels a channel, make a normalised histogram; two images overlap by the histograms' intersection (1: the same colours
in the same shares; 0: no colour in common, or no object pixels in one of them).

Example:
    >>> import numpy as np
    >>> red, blue = np.full((8, 8, 3), 255, np.uint8), np.full((8, 8, 3), 255, np.uint8)
    >>> red[2:6, 2:6] = (200, 30, 30)
    >>> blue[2:6, 2:6] = (30, 30, 200)
    >>> half = red.copy()
    >>> half[2:6, 4:6] = (30, 30, 200)
    >>> colour_overlap(red, red), colour_overlap(red, blue), colour_overlap(red, half)
    (1.0, 0.0, 0.5)
    >>> keep_score(1.0, 0.5) > 0 > keep_score(0.2, 0.0)
    True
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

#: Quantisation levels a channel (8: a 512-bin histogram).
LEVELS = 8
#: Neutral pixels (r = g = b) up to this value are the gripper's; lighter neutral pixels may be an object's.
GRIPPER_MAX_VALUE = 135
#: :func:`keep_score`'s weights on the colour overlap and on the share of the goal's heatmap peak gone, and its bias
#: (the logistic regression's bias less the calibrated threshold: a grasp is kept where the score is >= 0). Fitted
#: on 951 held grasps of 250 seen tuning bins (seeds 15000-15249 of ``localise_grasp.py``, offset 5000).
KEEP_WEIGHTS = (9.580, 13.986)
KEEP_BIAS = -4.817


def object_pixels(image: Any) -> np.ndarray:
    """``(H, W)`` bool: the pixels of an outcome image ``(H, W, 3)`` uint8 that show the held object."""
    im = _image(image).astype(np.int64)
    neutral = (im[..., 0] == im[..., 1]) & (im[..., 1] == im[..., 2])
    white = neutral & (im[..., 0] == 255)
    gripper = neutral & (im[..., 0] <= GRIPPER_MAX_VALUE)
    return ~(white | gripper)


def colour_histogram(image: Any, levels: int = LEVELS) -> np.ndarray:
    """The normalised ``(levels ** 3,)`` colour histogram of the object pixels (all zeros where there are none)."""
    if isinstance(levels, bool) or not isinstance(levels, int) or not 2 <= levels <= 256 or 256 % levels:
        raise ValueError(f"levels={levels!r}: expected an integer in [2, 256] that divides 256")
    im = _image(image)
    px = im[object_pixels(im)].astype(np.int64) // (256 // levels)
    h = np.bincount((px[:, 0] * levels + px[:, 1]) * levels + px[:, 2], minlength=levels ** 3).astype(np.float64)
    return h / h.sum() if h.sum() > 0 else h


def colour_overlap(a: Any, b: Any, levels: int = LEVELS) -> float:
    """The intersection of two images' colour histograms, in [0, 1]."""
    return float(np.minimum(colour_histogram(a, levels), colour_histogram(b, levels)).sum())


@torch.no_grad()
def goal_gone(model: Any, goal: np.ndarray, before: np.ndarray, after: np.ndarray) -> float:
    """``1 - max H_after / max H_before``: how much of the goal's heatmap peak left the bin, ``H`` the goal vector's
    dot product with every cell of ``phi_spatial`` of the scene before / after the grasp (the cells, not upsampled).

    Args:
        model: the :class:`~g2v_sb3.representation.embedding.Grasp2Vec` model whose scene tower reads the scenes.
        goal: ``(D,)`` the goal vector.
        before: ``(H, W, 3)`` the scene the grasp was planned on.
        after: ``(H, W, 3)`` the scene it left.
    """
    spatial = model.scene_spatial(np.stack([before, after]))  # [2, D, h, w]
    query = torch.as_tensor(np.asarray(goal), dtype=spatial.dtype, device=spatial.device)
    peaks = torch.einsum("d,bdhw->bhw", query, spatial).flatten(1).max(1).values.cpu().numpy().astype(np.float64)
    return float(1.0 - peaks[1] / max(peaks[0], 1e-6))


def keep_score(colour: float, gone: float) -> float:
    """The check's score of one held grasp: keep it where it is >= 0 (:data:`KEEP_WEIGHTS`, :data:`KEEP_BIAS`)."""
    return float(KEEP_WEIGHTS[0] * colour + KEEP_WEIGHTS[1] * gone + KEEP_BIAS)


def _image(image: Any) -> np.ndarray:
    im = np.asarray(image)
    if im.ndim != 3 or im.shape[2] != 3 or im.dtype != np.uint8:
        raise ValueError(f"image of shape {im.shape} and dtype {im.dtype}: expected an (H, W, 3) uint8 outcome image")
    return im
