"""The goal-conditioned env, ``g2v/KukaInstanceGrasp-v0``: fetch the object shown in a goal image.

Example:
    >>> import gymnasium as gym
    >>> import g2v_envs  # noqa: F401  (registers the ids)
    >>> env = gym.make("g2v/KukaInstanceGrasp-v0", control="pose", n_objects=3)
    >>> obs, info = env.reset(seed=0)
    >>> sorted(obs), obs["desired_goal"].shape
    (['achieved_goal', 'desired_goal', 'observation'], (64, 64, 3))
    >>> env.close()
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from g2v_envs.bin_env import KukaBinGraspEnv
from g2v_envs.core import GraspOutcome
from g2v_envs.identities import IMAGE_IDENTITIES
from g2v_envs.info import holds_goal, lifted_objects


class KukaInstanceGraspEnv(KukaBinGraspEnv):
    """Goal-conditioned (instance) grasping: fetch the object shown in a goal image.

    Observation: ``Dict(observation=scene image, desired_goal=goal image, achieved_goal=outcome image)``. The goal
    image shows an object of the bin held in the gripper, in the outcome camera's view, at a random in-hand pose:
    it looks like an outcome image, not like a clean render. Before a grasp, ``achieved_goal`` is the image of the
    empty, closed gripper.

    Reward (oracle, from the simulation's identities): 1.0 when the gripper lifted the goal object (alone or with
    another: :func:`~g2v_envs.info.holds_goal`).

    :meth:`compute_reward` scores the pair of images it is handed, whatever goal the episode ran with: 1.0 when
    the desired goal image shows an object that the achieved outcome lifted. The env records what every goal and
    outcome image it makes shows (:mod:`g2v_envs.identities`, shared by the envs of a process), so a goal
    relabeled with any outcome or goal image it produced is scored by identity; for the commanded goal this is the
    step reward. Where the achieved image is unknown, the step's ``info`` (``grasp_success``, ``held_objects``)
    says what it lifted. A desired goal the env never produced (or an image from another process) falls back to
    the images alone: 1.0 where the achieved image equals the desired one and is not the empty gripper.

    Several attempts at one goal (the paper's "drop it and try again"): ``reset(options={"same_goal": True})``
    keeps the bin and the goal, with what the last grasp lifted dropped back (``after_grasp="return"``), whatever
    ``episodes_per_bin``. Goals from outside (Algorithm 1's earlier outcomes of the bin): ``reset(options=
    {"goal_object": id})`` commands that object of the bin (a goal image rendered as usual), ``{"goal_image":
    image, "goal_object": id}`` commands that image (``id`` the object it shows, for the oracle, or -1 if
    unknown); both keep the bin (a seed or ``new_bin=True`` draws a new one first).

    Args: as :class:`KukaBinGraspEnv`.
    """

    reset_options = ("new_bin", "same_goal", "goal_object", "goal_image")

    def _make_observation_space(self, scene: spaces.Box) -> spaces.Space:
        size = self.outcome_size
        goal = spaces.Box(0, 255, (size, size, 3), np.uint8)
        return spaces.Dict({"observation": scene, "desired_goal": goal, "achieved_goal": goal})

    def _check_reset_options(self, options: dict[str, Any], seed: int | None) -> bool:
        same = options.get("same_goal", False)
        if not isinstance(same, (bool, np.bool_)):
            raise ValueError(f"reset option same_goal={same!r}: expected True or False")
        outside = "goal_object" in options or "goal_image" in options
        if same and (outside or seed is not None or options.get("new_bin", False)):
            raise ValueError("reset option same_goal=True keeps the bin and its goal: it cannot go with a seed, "
                             "new_bin, goal_object or goal_image")
        if same and getattr(self, "_goal_image", None) is None:
            raise ValueError("reset option same_goal=True before any episode: there is no goal to keep yet")
        if "goal_object" in options:
            goal = options["goal_object"]
            if isinstance(goal, bool) or not isinstance(goal, (int, np.integer)):
                raise ValueError(f"reset option goal_object={goal!r}: expected an object id (int)")
        if "goal_image" in options:
            image = np.asarray(options["goal_image"])
            shape = self.observation_space["desired_goal"].shape  # type: ignore[index]
            if image.shape != shape or image.dtype != np.uint8:
                raise ValueError(f"reset option goal_image of shape {image.shape} and dtype {image.dtype}: "
                                 f"expected a uint8 image of shape {shape} (an outcome image of this env)")
        return bool(same) or outside

    def _on_new_episode(self, rng: np.random.Generator, options: dict[str, Any], new_bin: bool) -> None:
        w = self.world
        if options.get("same_goal", False):
            return  # the goal (and, unless the bin had to be redrawn, the bin) of the last episode goes on
        goal = options.get("goal_object")
        if goal is not None and int(goal) not in w.scene.in_bin and not (int(goal) == -1 and "goal_image" in options):
            raise ValueError(f"reset option goal_object={goal}: expected one of the bin's objects "
                             f"{sorted(w.scene.in_bin)} (or -1 with a goal_image of unknown identity)")
        self._goal_object = int(goal) if goal is not None else int(rng.choice(w.scene.in_bin))
        if "goal_image" in options:
            self._goal_image = np.array(options["goal_image"], dtype=np.uint8)
        else:
            self._goal_image = w.render_held(self._goal_object, rng)
        IMAGE_IDENTITIES.register(self._goal_image, [self._goal_object])
        IMAGE_IDENTITIES.register(w.empty_outcome, [])

    def _observation(self, scene: np.ndarray, outcome: GraspOutcome | None) -> Any:
        if outcome is not None:
            IMAGE_IDENTITIES.register(outcome.outcome_image, outcome.held_objects if outcome.grasp_success else [])
        achieved = self.world.empty_outcome if outcome is None else outcome.outcome_image
        return {"observation": scene, "desired_goal": self._goal_image.copy(), "achieved_goal": achieved.copy()}

    @property
    def goal_object(self) -> int:
        """Object id of this episode's goal (simulation truth: for evaluation and scripted policies only); -1
        before the first reset.
        """
        return getattr(self, "_goal_object", -1)

    def _task_info(self) -> dict[str, Any]:
        return {"goal_object": self._goal_object}

    def _is_success(self, info: dict[str, Any]) -> bool:
        return holds_goal(info, self._goal_object)

    def _reward(self, info: dict[str, Any]) -> float:
        return 1.0 if info["is_success"] else 0.0

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray | float:
        """Batched reward of each (achieved, desired) pair; see the class docstring.

        Args:
            achieved_goal: ``(..., H, W, 3)`` or ``(..., 3, H, W)`` (as SB3's ``VecTransposeImage`` stores) images.
            desired_goal: same shape.
            info: a dict, or a sequence/array of dicts, one per item of the batch (the infos of the steps whose
                outcomes ``achieved_goal`` holds; never read for the desired goal), or an empty sequence.

        Returns:
            float32 rewards of the batch shape (a Python float for a single, unbatched item).
        """
        achieved = np.asarray(achieved_goal)
        desired = np.asarray(desired_goal)
        if achieved.shape != desired.shape or achieved.ndim < 3:
            raise ValueError(f"achieved_goal of shape {achieved.shape} and desired_goal of shape {desired.shape}: "
                             "expected two image batches of the same shape (..., H, W, 3) or (..., 3, H, W)")
        batch_shape = achieved.shape[:-3]
        infos = [info] if isinstance(info, dict) else list(np.asarray(info, dtype=object).reshape(-1))
        n = int(np.prod(batch_shape)) if batch_shape else 1
        if len(infos) not in (n, 0):
            raise ValueError(f"info of length {len(infos)}: expected one dict per goal ({n})")
        images_a = achieved.reshape(n, *achieved.shape[-3:])
        images_d = desired.reshape(n, *desired.shape[-3:])
        empty = self.world.empty_outcome
        if achieved.shape[-1] != 3:
            empty = np.moveaxis(empty, -1, 0)
        rewards = np.zeros(n, dtype=np.float32)
        for k in range(n):
            item = infos[k] if infos else {}
            shown = IMAGE_IDENTITIES.lookup(images_d[k])
            lifted = IMAGE_IDENTITIES.lookup(images_a[k])
            if lifted is None and isinstance(item, dict) and ("held_objects" in item or "grasped_object" in item):
                lifted = tuple(lifted_objects(item)) if item.get("grasp_success", False) else ()
            if shown is not None and lifted is not None:
                ok = bool(set(shown) & set(lifted))
            else:
                ok = bool(np.array_equal(images_a[k], images_d[k]) and not np.array_equal(images_a[k], empty))
            rewards[k] = 1.0 if ok else 0.0
        if not batch_shape:
            return float(rewards[0])
        return rewards.reshape(batch_shape)
