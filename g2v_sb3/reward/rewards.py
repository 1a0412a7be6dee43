"""The grasp2vec reward as a Gymnasium wrapper: score a grasp by how much its outcome looks like the goal.

Jang et al. (2018), section 4, "Embedding Similarity": after a grasp that held something (``info["grasp_success"]``,
the gripper's own signal), the reward is ``cos(phi_o(goal image), phi_o(outcome image))``; otherwise it is 0. No
object identity is used. The env's own (oracle) reward stays in ``info["oracle_reward"]`` for evaluation.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from g2v_sb3.protocols import OutcomeEmbedder, check_embedder
from g2v_sb3.reward.similarity import (
    CacheInfo,
    EmbeddingCache,
    Layout,
    check_outcome_size,
    check_threshold,
    embed_unit,
    image_layout,
    similarity_reward,
)


class Grasp2VecReward(gym.Wrapper):
    """Replace a goal-conditioned grasping env's reward with grasp2vec's embedding similarity (ES).

    For an env with Dict observations ``observation``/``desired_goal``/``achieved_goal`` whose goals are outcome-
    camera images (``g2v/KukaInstanceGrasp-v0``). ``step`` returns
    ``cos(phi_o(desired_goal), phi_o(achieved_goal))`` when ``info["grasp_success"]`` (or, with ``threshold``, 1.0
    where the similarity reaches it), else 0.0, and adds to ``info``: ``oracle_reward`` (the wrapped env's reward)
    and, after a successful grasp, ``goal_similarity`` (the cosine). :meth:`compute_reward` gives the same values
    for a batch, so SB3's stock ``HerReplayBuffer`` relabels with this reward: it finds the wrapper's method
    first.

    Goal embeddings are cached by image content (a bounded LRU: an episode's goal is embedded once, however many
    steps or relabeled samples score it); outcomes are embedded once per call. When ``info`` carries no
    ``grasp_success`` (SB3's HER passes empty dicts), a grasp counts as successful when the achieved image is not
    the empty gripper, which the env shows before any grasp and after every failed one (``achieved_goal`` of the
    last ``reset``, unless ``empty_outcome`` is given).

    Under a ``SubprocVecEnv`` each worker process gets its own copy of the model, pickled with the env factory
    (a ``Grasp2Vec`` pickles; keep it on the CPU or mind the GPU memory of every copy).

    Args:
        env: the goal-conditioned env.
        model: the outcome embedder (e.g. ``Grasp2Vec.pretrained()``), in eval mode.
        threshold: None (the similarity is the reward) or a cosine in [-1, 1] from which the reward is 1.0.
        cache_size: goal embeddings kept.
        batch_size: images per forward pass of the model.
        empty_outcome: the empty-gripper outcome image ``(H, W, 3)``; taken from ``reset`` if None.

    Example:
        >>> import numpy as np, torch
        >>> import gymnasium as gym
        >>> import g2v_envs  # noqa: F401
        >>> class Brightness:  # a stand-in for Grasp2Vec: the mean of each colour channel
        ...     embedding_dim = 3
        ...     def embed_outcome(self, images):
        ...         return torch.as_tensor(np.asarray(images, np.float32).mean(axis=(1, 2)))
        >>> env = Grasp2VecReward(gym.make("g2v/KukaInstanceGrasp-v0", control="pose", n_objects=2), Brightness())
        >>> obs, info = env.reset(seed=0)
        >>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        >>> reward == env.compute_reward(obs["achieved_goal"], obs["desired_goal"], info), "oracle_reward" in info
        (True, True)
        >>> env.close()
    """

    def __init__(
        self,
        env: gym.Env,
        model: OutcomeEmbedder,
        threshold: float | None = None,
        cache_size: int = 1024,
        batch_size: int = 64,
        empty_outcome: np.ndarray | None = None,
    ) -> None:
        super().__init__(env)
        space = env.observation_space
        if not (isinstance(space, spaces.Dict) and {"desired_goal", "achieved_goal"} <= set(space.spaces)):
            raise ValueError(f"an env with observation space {space}: expected a Dict with 'desired_goal' and "
                             "'achieved_goal' image keys (a goal-conditioned env such as g2v/KukaInstanceGrasp-v0)")
        goal = space.spaces["desired_goal"]
        if not isinstance(goal, spaces.Box) or goal.shape != space.spaces["achieved_goal"].shape:
            raise ValueError(f"desired_goal {goal} and achieved_goal {space.spaces['achieved_goal']}: expected two "
                             "image Boxes of the same shape")
        layout = image_layout(goal.shape)  # raises for a non-image goal
        self.model = check_embedder(model)
        check_outcome_size(self.model, goal.shape, layout)
        self.threshold = check_threshold(threshold)
        if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
            raise ValueError(f"batch_size={batch_size!r}: expected an integer >= 1")
        self.batch_size = batch_size
        self._goal_cache = EmbeddingCache(cache_size)
        self._empty: np.ndarray | None = None
        if empty_outcome is not None:
            self._set_empty(np.asarray(empty_outcome))

    # ------------------------------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        """Reset the env; its ``achieved_goal`` (nothing grasped yet) becomes the empty-gripper reference."""
        obs, info = self.env.reset(seed=seed, options=options)
        if self._empty is None or not np.array_equal(self._empty, obs["achieved_goal"]):
            self._set_empty(np.asarray(obs["achieved_goal"]))
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the env and score the outcome against the goal; see the class docstring."""
        obs, oracle_reward, terminated, truncated, info = self.env.step(action)
        info = dict(info)
        info["oracle_reward"] = float(oracle_reward)
        success = np.array([bool(info.get("grasp_success", False))])
        achieved = np.asarray(obs["achieved_goal"])[None]
        similarity = self._similarities(achieved, np.asarray(obs["desired_goal"])[None], success)
        if success[0]:
            info["goal_similarity"] = float(similarity[0])
        reward = float(similarity_reward(similarity, self.threshold)[0]) if success[0] else 0.0
        return obs, reward, terminated, truncated, info

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray | float:
        """Batched ES reward, equal to what :meth:`step` returned for the same images and info.

        Args:
            achieved_goal: outcome images ``(..., H, W, 3)`` or ``(..., 3, H, W)``.
            desired_goal: goal images of the same shape.
            info: a dict, or a sequence/array of dicts, one per item (``grasp_success`` is read where present,
                else inferred from the images; see the class docstring).

        Returns:
            float32 rewards of the batch shape (a Python float for one unbatched item).

        Raises:
            ValueError: shapes that differ or are not images, or a wrong number of infos.
        """
        achieved = np.asarray(achieved_goal)
        desired = np.asarray(desired_goal)
        if achieved.shape != desired.shape:
            raise ValueError(f"achieved_goal of shape {achieved.shape} and desired_goal of shape {desired.shape}: "
                             "expected two image batches of the same shape")
        layout = image_layout(achieved.shape)
        batch_shape = achieved.shape[:-3]
        n = int(np.prod(batch_shape)) if batch_shape else 1
        flat_a = achieved.reshape(n, *achieved.shape[-3:])
        flat_d = desired.reshape(n, *desired.shape[-3:])
        success = self._grasp_success(flat_a, layout, info, n)
        rewards = np.zeros(n, np.float32)
        if success.any():
            similarity = self._similarities(flat_a, flat_d, success)
            rewards[success] = similarity_reward(similarity[success], self.threshold)
        if not batch_shape:
            return float(rewards[0])
        return rewards.reshape(batch_shape)

    def cache_info(self) -> CacheInfo:
        """Hits and misses of the goal-embedding cache."""
        return self._goal_cache.info()

    def clear_cache(self) -> None:
        """Forget cached goal embeddings (call it after changing the model's weights)."""
        self._goal_cache.clear()

    # ------------------------------------------------------------------------------------------------------
    def _set_empty(self, image: np.ndarray) -> None:
        if image_layout(image.shape) != "hwc" or image.ndim != 3:
            raise ValueError(f"empty_outcome of shape {image.shape}: expected one (H, W, 3) image")
        self._empty = image.copy()

    def _grasp_success(self, achieved: np.ndarray, layout: Layout, info: Any, n: int) -> np.ndarray:
        infos: Sequence[Any] = [info] if isinstance(info, dict) else list(np.asarray(info, dtype=object).reshape(-1))
        if len(infos) not in (n, 0):
            raise ValueError(f"info of length {len(infos)}: expected one dict per goal ({n})")
        success = np.zeros(n, bool)
        unknown = []
        for k in range(n):
            item = infos[k] if infos else {}
            if isinstance(item, dict) and "grasp_success" in item:
                success[k] = bool(item["grasp_success"])
            else:
                unknown.append(k)
        if unknown:
            if self._empty is None:
                raise RuntimeError("compute_reward without grasp_success in info needs the empty-gripper image: "
                                   "call reset() first, or pass empty_outcome to Grasp2VecReward")
            empty = self._empty if layout == "hwc" else np.moveaxis(self._empty, -1, 0)
            rows = achieved[unknown].reshape(len(unknown), -1)
            success[unknown] = ~np.all(rows == empty.reshape(1, -1), axis=1)
        return success

    def _similarities(self, achieved: np.ndarray, desired: np.ndarray, success: np.ndarray) -> np.ndarray:
        """Cosine similarity per item where ``success`` (0 elsewhere, never embedded)."""
        layout = image_layout(achieved.shape)
        similarity = np.zeros(len(achieved), np.float32)
        if not success.any():
            return similarity
        goals = self._goal_cache.get_many(desired[success],
                                          lambda images: embed_unit(self.model, images, layout, self.batch_size))
        outcomes = embed_unit(self.model, achieved[success], layout, self.batch_size)
        similarity[success] = np.sum(goals * outcomes, axis=1)
        return similarity


__all__ = ["Grasp2VecReward"]
