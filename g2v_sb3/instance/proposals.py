"""Grasp proposals in the observation: the candidates Algorithm 1 chooses among, for any SB3 algorithm.

Algorithm 1's policy (:class:`~g2v_sb3.instance.critic.InstanceGraspPolicy`) scores a set of indiscriminate grasps
read off the depth image, and explores with them; an SB3 algorithm sees only its observation. The
:class:`GraspProposals` wrapper puts the same set into the observation (key ``"proposals"``: ``[n, 3]`` pose actions
in [-1, 1]), so that :class:`~g2v_sb3.qtopt.QTOpt` with ``policy_kwargs={"proposals_key": "proposals"}`` picks the
best of them by its critic and explores with a random one of them: one proposal set for both doors.

Example:
    >>> import gymnasium as gym, g2v_envs
    >>> env = GraspProposals(gym.make("g2v/KukaInstanceGrasp-v0", control="pose", depth=True))  # doctest: +SKIP
    >>> obs, info = env.reset(seed=0)  # doctest: +SKIP
    >>> obs["proposals"].shape  # doctest: +SKIP
    (16, 3)
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

#: The observation key of the proposals.
PROPOSALS_KEY = "proposals"
#: Where proposals come from: the grasp-success critic's ranked candidates, or the depth planner's object pixels.
PROPOSAL_SOURCES = ("critic", "depth")


def _check(n: int, source: str) -> None:
    if source not in PROPOSAL_SOURCES:
        raise ValueError(f"source={source!r}: expected one of {PROPOSAL_SOURCES}")
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"n={n!r}: expected an integer >= 1")


def pose_proposals(env: gym.Env, info: dict[str, Any], n: int, source: str = "critic", grasp_critic: Any = None,
                   rng: np.random.Generator | None = None) -> np.ndarray:
    """``[n, 3]`` float32 pose actions of ``env`` (``control="pose"``, ``depth=True``) for the scene of ``info``.

    ``"critic"``: the ``n`` candidates the grasp-success critic (default: the shipped one) ranks first, as planned,
    repeated in order where the bin has fewer (the depth planner's where it has none); ``"depth"``: the depth
    planner's proposals (:func:`~g2v_sb3.instance.depth_grasp.grasp_proposals`, drawing from ``rng``).

    Raises:
        ValueError: an unknown ``source``, ``n`` < 1, or an ``info`` without the depth image.
    """
    return pose_proposals_with_hold(env, info, n, source, grasp_critic, rng)[0]


def pose_proposals_with_hold(env: gym.Env, info: dict[str, Any], n: int, source: str = "critic",
                             grasp_critic: Any = None, rng: np.random.Generator | None = None
                             ) -> tuple[np.ndarray, np.ndarray | None]:
    """:func:`pose_proposals` and, for ``source="critic"``, the grasp-success critic's probability that each
    proposal holds something (``[n]`` float32; None for the depth planner's proposals, which have no such score,
    and where the bin has no candidate).
    """
    from g2v_sb3.instance.depth_grasp import grasp_proposals

    _check(n, source)
    if "scene_depth" not in info:
        raise ValueError("info without 'scene_depth': make the env with depth=True (the proposals read the depth "
                         "image)")
    base: Any = env.unwrapped
    if source == "critic":
        from g2v_sb3.instance.grasp_critic import load_critic, ranked_candidates

        ranked = ranked_candidates(info["scene_depth"], info["scene_calibration"], base.pose_workspace,
                                   grasp_critic if grasp_critic is not None else load_critic())
        if ranked:
            chosen = [ranked[i % len(ranked)] for i in range(n)]
            actions = np.stack([base.pose_action(c.plan.x, c.plan.y, c.plan.yaw) for c, _ in chosen])
            return actions.astype(np.float32), np.array([p for _, p in chosen], dtype=np.float32)
    plans = grasp_proposals(info["scene_depth"], info["scene_calibration"],
                            rng if rng is not None else np.random.default_rng(0), base.pose_workspace, n)
    return np.stack([base.pose_action(p.x, p.y, p.yaw) for p in plans]).astype(np.float32), None


class GraspProposals(gym.Wrapper):
    """Adds ``n`` grasp proposals for the current scene to a Dict observation (key :data:`PROPOSALS_KEY`).

    The wrapped env is ``g2v/KukaInstanceGrasp-v0`` (or ``KukaBinGrasp-v0`` with Dict observations) with
    ``control="pose"`` and ``depth=True``; the proposals are computed from each reset's and step's ``info``,
    except after a step that ends the episode (``terminated``: every pose grasp does): no action follows a terminal
    state (QTOpt's Bellman target skips it), so its proposals are the grasp just taken, repeated, and nothing is
    ranked (half the proposal work of a one-step episode).

    Args:
        env: the env.
        n: proposals an observation.
        source: :data:`PROPOSAL_SOURCES`.
        grasp_critic: the grasp-success critic of ``source="critic"`` (default: the shipped one).
        seed: seeds the depth planner's draws (``source="depth"``).

    Raises:
        ValueError: an env without pose control or Dict observations, or a bad ``n`` or ``source``.
    """

    def __init__(self, env: gym.Env, n: int = 16, source: str = "critic", grasp_critic: Any = None,
                 seed: int = 0) -> None:
        super().__init__(env)
        _check(n, source)
        if getattr(env.unwrapped, "control", None) != "pose":
            raise ValueError(f"control={getattr(env.unwrapped, 'control', None)!r}: the proposals are pose actions; "
                             "expected an env made with control='pose' (and depth=True)")
        space = env.observation_space
        if not isinstance(space, spaces.Dict) or PROPOSALS_KEY in space.spaces:
            raise ValueError(f"observation_space={space}: expected a Dict without a {PROPOSALS_KEY!r} key")
        if source == "critic" and grasp_critic is None:
            from g2v_sb3.instance.grasp_critic import load_critic

            grasp_critic = load_critic()
        self.n, self.source, self.grasp_critic = n, source, grasp_critic
        self._rng = np.random.default_rng(seed)
        self._box = spaces.Box(-1.0, 1.0, (n, int(np.prod(env.action_space.shape or (3,)))), np.float32)
        self.observation_space = spaces.Dict({**space.spaces, PROPOSALS_KEY: self._box})

    def _with_proposals(self, obs: dict[str, Any], info: dict[str, Any]) -> dict[str, Any]:
        return {**obs, PROPOSALS_KEY: pose_proposals(self.env, info, self.n, self.source, self.grasp_critic,
                                                     self._rng)}

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        """Reset, and propose for the new scene."""
        obs, info = self.env.reset(**kwargs)
        return self._with_proposals(obs, info), info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Step, and propose for the scene after it (after a terminal step: the grasp taken, repeated)."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        if terminated:
            taken = np.clip(np.asarray(action, dtype=np.float32).reshape(-1), self._box.low[0], self._box.high[0])
            return {**obs, PROPOSALS_KEY: np.tile(taken, (self.n, 1))}, float(reward), terminated, truncated, info
        return self._with_proposals(obs, info), float(reward), terminated, truncated, info


__all__ = ["PROPOSALS_KEY", "PROPOSAL_SOURCES", "GraspProposals", "pose_proposals"]
