"""Instance grasping through the SB3 door: ``QTOpt`` + ``GoalRelabelingReplayBuffer`` on the pose instance env,
configured as the measured one (one call each for the env and the algorithm).

:func:`make_instance_env` is the pose instance env with depth and the grasp critic's ranked candidates in each
observation (:class:`~g2v_sb3.instance.proposals.GraspProposals`), as an SB3 ``VecEnv``. :func:`instance_qtopt`
is QT-Opt reading grasp2vec's frozen scene map and ``phi_o(g)`` through Algorithm 1's critic
(:class:`~g2v_sb3.instance.critic.GoalGraspCritic`, the goal matched against each cell of the scene map), relabeled
with posthoc labels and embedding-similarity rewards (PL + ES): at 3,076 grasps it reads 48.3 / 41.7 % on Table 2's
trials (seen / novel objects; ``g2v-bench run sb3_door``), where QT-Opt's own ``QNetwork`` read 13.7 / 16.3
(``QTOpt("MultiInputPolicy", env)`` is that plain configuration).

Example:
    >>> from g2v_sb3.instance import instance_qtopt, make_instance_env
    >>> env = make_instance_env(seed=0)  # doctest: +SKIP
    >>> agent = instance_qtopt(env, buffer_size=5_000)  # doctest: +SKIP
    >>> agent.learn(3_076)  # doctest: +SKIP
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from g2v_sb3.instance.proposals import PROPOSALS_KEY, GraspProposals
from g2v_sb3.representation.embedding import Grasp2Vec

#: The instance env's id.
ENV_ID = "g2v/KukaInstanceGrasp-v0"


def make_instance_env(object_split: str = "train", n_envs: int = 1, seed: int = 0, n_proposals: int = 16,
                      proposals: str = "critic", **env_kwargs: Any) -> Any:
    """``g2v/KukaInstanceGrasp-v0`` with pose control and depth, the grasp critic's ``n_proposals`` best candidates
    in each observation, as a ``DummyVecEnv`` of ``n_envs`` (SB3's ``make_vec_env``).

    Args:
        object_split: ``"train"`` (seen objects) or ``"test"`` (novel).
        n_envs: envs stepped together.
        seed: seeds the envs and the proposals' draws.
        n_proposals: candidates an observation (:class:`~g2v_sb3.instance.proposals.GraspProposals`).
        proposals: ``"critic"`` (the grasp critic's ranked candidates) or ``"depth"`` (the depth planner's).
        **env_kwargs: further keyword arguments of the env (``n_objects``, ``physics``, ...).

    Raises:
        ValueError: ``env_kwargs`` that set ``control``, ``depth`` or ``object_split`` (this env needs pose
            control and depth).
    """
    from stable_baselines3.common.env_util import make_vec_env

    import g2v_envs  # noqa: F401  (registers the ids)

    fixed = {"control", "depth", "object_split"} & set(env_kwargs)
    if fixed:
        raise ValueError(f"env_kwargs {sorted(fixed)}: make_instance_env sets control='pose' and depth=True; pass "
                         "object_split as its own argument")
    return make_vec_env(ENV_ID, n_envs=n_envs, seed=seed,
                        env_kwargs={"control": "pose", "depth": True, "object_split": object_split, **env_kwargs},
                        wrapper_class=GraspProposals,
                        wrapper_kwargs={"n": n_proposals, "source": proposals, "seed": seed})


def instance_qtopt(env: Any, model: Grasp2Vec | None = None, buffer_size: int = 20_000,
                   schemes: Sequence[str] = ("pl", "es"), learning_starts: int = 300, gradient_steps: int = 3,
                   batch_size: int = 64, learning_rate: float = 1e-3, cache: bool = True, seed: int | None = 0,
                   **qtopt_kwargs: Any) -> Any:
    """QT-Opt at instance grasping, configured as the measured configuration (module docstring).

    Args:
        env: :func:`make_instance_env`'s (a VecEnv whose observations carry the proposals).
        model: the frozen grasp2vec model (default :meth:`Grasp2Vec.pretrained`): the scene map, the goal vector
            and the ES rewards.
        buffer_size: transitions the relabeling buffer holds (one a grasp).
        schemes: the buffer's relabeling (``"pl"``, ``"es"``, ``"aux"``).
        learning_starts: grasps before the first gradient step.
        gradient_steps: gradient steps a grasp (3, as the measured run).
        batch_size: transitions a step.
        learning_rate: Adam's rate.
        cache: each distinct image through the frozen towers once
            (:class:`~g2v_sb3.representation.cache.CachedEncoder`).
        seed: seeds the algorithm.
        **qtopt_kwargs: any other :class:`~g2v_sb3.qtopt.QTOpt` argument (``verbose``, ``tensorboard_log``...).

    Raises:
        ValueError: an env without the proposals in its observations.
    """
    from g2v_sb3.instance.critic import GoalGraspCritic
    from g2v_sb3.qtopt import QTOpt
    from g2v_sb3.reward.relabel import GoalRelabelingReplayBuffer

    space = getattr(env, "observation_space", None)
    if not hasattr(space, "spaces") or PROPOSALS_KEY not in space.spaces:  # type: ignore[union-attr]
        raise ValueError(f"env observation_space={space}: expected the Dict of make_instance_env (with the "
                         f"{PROPOSALS_KEY!r} proposals)")
    embedder: Any = model if model is not None else Grasp2Vec.pretrained()
    if cache:
        from g2v_sb3.representation.cache import CachedEncoder

        embedder = CachedEncoder(embedder)
    scene = space.spaces["observation"]  # type: ignore[union-attr]
    with torch.no_grad():
        d, grid = embedder.scene_spatial(np.zeros((1, *scene.shape), np.uint8)).shape[1:3]
    policy_kwargs = {"embedder": embedder, "proposals_key": PROPOSALS_KEY, "scene_encoder": embedder,
                     "q_net_class": GoalGraspCritic,
                     "q_net_kwargs": {"conditioning": "embedding", "scene": "grasp2vec", "feature_dim": int(d),
                                      "grid": int(grid), "goal_encoder": "pooled"}}
    settings: dict[str, Any] = {"exploration_fraction": 0.5, "exploration_final_eps": 0.2, "device": "cpu",
                                **qtopt_kwargs}
    return QTOpt("MultiInputPolicy", env, buffer_size=buffer_size, learning_starts=learning_starts,
                 gradient_steps=gradient_steps, batch_size=batch_size, learning_rate=learning_rate,
                 replay_buffer_class=GoalRelabelingReplayBuffer,
                 replay_buffer_kwargs={"schemes": tuple(schemes), "model": embedder, "seed": seed},
                 policy_kwargs=policy_kwargs, seed=seed, **settings)


__all__ = ["ENV_ID", "instance_qtopt", "make_instance_env"]
