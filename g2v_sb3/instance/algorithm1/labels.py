"""Algorithm 1's labels of one grasp: the rules of :mod:`g2v_sb3.reward.labels` applied to a grasp and its goals,
the scores they read (a cosine of unit embeddings, or the oracle's identities), and the autoencoder that scores
goals when ``es_model="autoencoder"`` (the paper's ES (autoencoder) baseline).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from g2v_envs.protocol import bin_seed
from g2v_sb3.instance.algorithm1.collector import indiscriminate_action
from g2v_sb3.instance.algorithm1.config import AUTOENCODER_WORKER, ENV_ID, LoopConfig
from g2v_sb3.reward.labels import Label, LabelScheme


def grasp_score(scheme: LabelScheme, goal_held: Sequence[int], outcome_held: Sequence[int],
                goal_vector: np.ndarray | None, outcome_vector: np.ndarray | None) -> float | None:
    """A goal scored against a grasp's outcome under ``scheme``: the cosine of their unit embeddings, or with
    ``scheme.oracle`` 1.0 / 0.0 by shared objects (the oracle baseline only); None when the scheme scores nothing.

    Raises:
        ValueError: a similarity scheme without both embeddings.
    """
    if not (scheme.es or scheme.aux == "es"):
        return None
    if scheme.oracle:
        return 1.0 if set(goal_held) & set(outcome_held) else 0.0
    if goal_vector is None or outcome_vector is None:
        raise ValueError(f"{scheme.name} scores by embedding similarity: expected the goal's and the outcome's "
                         "embeddings, got None")
    return float(np.asarray(goal_vector) @ np.asarray(outcome_vector))


def algorithm1_labels(scheme: LabelScheme, grasped: bool, goal: Any, other: Any, outcome: Any,
                      goal_score: float | None, other_score: float | None) -> list[tuple[Any, float]]:
    """The labelled goals of one grasp, as Algorithm 1 stores them (scores clipped to [0, 1]: the critic's
    target is a probability).

    Args:
        scheme: the run's labels.
        grasped: the gripper held something (``r_any``).
        goal: the commanded goal (any reference; None when there was none to command).
        other: the auxiliary goal ``g'`` (None when the goal set had one goal only).
        outcome: the grasp's outcome image (reference), used when ``grasped``.
        goal_score: the commanded goal's :func:`grasp_score` (None where the scheme scores nothing).
        other_score: the same for ``g'``.

    Returns:
        ``(goal, reward)`` pairs in :data:`~g2v_sb3.reward.labels.LABEL_ORDER`; the goal is None for ``goal_free``
        schemes.

    Raises:
        ValueError: a label that needs a score without one.
    """
    labels = scheme.labels_of(grasped, goal is not None, other is not None)
    refs = {Label.COMMANDED: None if scheme.goal_free else goal, Label.POSTHOC: outcome, Label.AUXILIARY: other}
    given = {Label.COMMANDED: goal_score, Label.AUXILIARY: other_score}
    scored = {Label.COMMANDED: scheme.es, Label.AUXILIARY: scheme.aux == "es", Label.POSTHOC: False}
    scores = []
    for label in labels:
        value = given.get(label)
        if grasped and scored[label] and value is None:
            raise ValueError(f"{scheme.name}: the {label.name.lower()} goal is scored and no score was given")
        scores.append(np.nan if value is None else float(np.clip(value, 0.0, 1.0)))
    rewards = scheme.rewards(np.array(labels, np.int64), np.full(len(labels), grasped),
                             np.array(scores, np.float64))
    return [(refs[label], float(r)) for label, r in zip(labels, rewards, strict=True)]


def train_es_autoencoder(config: LoopConfig, path: Path) -> Path:
    """The ``es_model="autoencoder"`` similarity model: grasp2vec's towers trained as autoencoders
    (:mod:`g2v_sb3.representation.autoencoder`) on triplets of ``ae_bins`` bins of indiscriminate grasps of the
    training split (label-free, like grasp2vec's own data). Cached at ``path``.
    """
    from g2v_sb3.representation.autoencoder import train_autoencoder
    from g2v_sb3.representation.triplets import Triplets

    if path.exists():
        return path
    env = gym.make(ENV_ID, object_split="train", n_objects=config.n_objects, image_size=config.image_size,
                   outcome_size=64, control="pose", depth=True, after_grasp="remove", episodes_per_bin=10**9,
                   physics=config.physics)
    pre, post, out = [], [], []
    try:
        for b in range(config.ae_bins):
            seed_b = bin_seed(config.seed, AUTOENCODER_WORKER, b)
            rng = np.random.default_rng(seed_b)
            _, info = env.reset(seed=seed_b)
            for k in range(config.n_objects):
                if k > 0:
                    _, info = env.reset()
                if len(info["object_ids"]) == 0:
                    break
                obs, _, _, _, step_info = env.step(indiscriminate_action(env, info, rng))
                if step_info["grasp_success"]:
                    pre.append(step_info["pregrasp_scene"])
                    post.append(step_info["postgrasp_scene"])
                    out.append(np.array(obs["achieved_goal"]))
    finally:
        env.close()
    n = len(out)
    data = Triplets(np.stack(pre), np.stack(post), np.stack(out), np.full((n, 1, 1), -1, np.int16),
                    np.full(n, -1, np.int64), np.array(["ae"] * n), np.full((n, 1), -1, np.int64))
    model, info = train_autoencoder(data, config.ae_steps, seed=config.seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    model.save(tmp, training={**info, "triplets": n})
    os.replace(tmp, path)
    return path


__all__ = ["algorithm1_labels", "grasp_score", "train_es_autoencoder"]
