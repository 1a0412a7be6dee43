"""Goal sets from a bin's own grasps: Algorithm 1's indiscriminate phase (Jang et al. 2018), whose outcome images
of single objects become the goals G of the bin's instance grasps.

:func:`outcome_goals` is the one loop; the grasper that chooses each grasp is an argument (the scripted grasper of
:func:`g2v_envs.scripted.scripted_outcome_goals`, a learned indiscriminate policy, ...). The identities it returns
are simulation truth, for evaluation and for commanding the env's oracle, never for a learner.

Example:
    >>> import gymnasium as gym, g2v_envs
    >>> from g2v_envs.goals import outcome_goals
    >>> from g2v_envs.scripted import scripted_pose_action
    >>> env = gym.make("g2v/KukaInstanceGrasp-v0", control="pose", n_objects=3, image_size=32)
    >>> _, info = env.reset(seed=0)
    >>> def lowest_id_first(info, found_ids):  # grasp the bin's objects in id order; stop when all are found
    ...     rest = [o for o in info["object_ids"] if o not in found_ids]
    ...     return scripted_pose_action(env, object_id=int(rest[0])) if rest else None
    >>> images, ids = outcome_goals(env, lowest_id_first, n_goals=2, max_tries=4, info=info)
    >>> len(images) == len(ids) <= 2, all(image.shape == (32, 32, 3) for image in images)
    (True, True)
    >>> env.close()
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from g2v_envs.info import lifted_objects

#: ``grasper(info, found_ids) -> action | None``: the pose action of the next grasp for the scene ``info``
#: describes (the info of the env's last reset), given the object ids already made goals of; None stops the loop.
Grasper = Callable[[dict[str, Any] | None, Sequence[int]], np.ndarray | None]


def _check_count(name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise ValueError(f"{name}={value!r}: expected an integer >= 0")
    return int(value)


def outcome_goals(
    env: gym.Env, grasper: Grasper, n_goals: int, max_tries: int, info: dict[str, Any] | None = None,
) -> tuple[list[np.ndarray], list[int]]:
    """Goals from outcome images: grasp in the bin with ``grasper`` and keep the outcome image of every grasp that
    lifted exactly one object not kept yet, until ``n_goals`` are kept, ``max_tries`` grasps were made or the
    grasper stops.

    Grasp ``k`` (from 0): when ``k > 0``, ``env.reset(options={"same_goal": True})`` first (the bin goes on, with
    what the last grasp lifted dropped back when the env has ``after_grasp="return"``); then
    ``action = grasper(info, found_ids)`` with the info of that reset (for ``k == 0``: the ``info`` argument) and
    the ids kept so far (None: stop); then ``env.step(action)``. The grasp is kept when the step's
    ``info["grasp_success"]`` holds and :func:`~g2v_envs.info.lifted_objects` is one object not kept yet: its image
    is a copy of the step's ``obs["achieved_goal"]``. The loop draws no randomness of its own: a grasper's draws
    are all there is.

    Args:
        env: a goal-conditioned env that keeps its bin on ``reset(options={"same_goal": True})``
            (``g2v/KukaInstanceGrasp-v0``, ``control="pose"`` for a pose grasper), after ``reset``. It is left
            after a grasp: reset it (e.g. with ``options={"goal_image": ..., "goal_object": ...}``) to go on.
        grasper: ``grasper(info, found_ids) -> action | None`` (:data:`Grasper`); ``found_ids`` is a tuple.
        n_goals: goals wanted (distinct objects).
        max_tries: grasps at most.
        info: the ``info`` of the reset that started the bin, handed to the first grasp; None when the grasper
            does not read it (e.g. the scripted grasper, which reads the simulation).

    Returns:
        ``(images, ids)``: the outcome images (uint8 ``(outcome_size, outcome_size, 3)``) and the object each shows,
        in the order they were grasped; fewer than ``n_goals`` when the grasps kept failing or the grasper stopped.

    Raises:
        ValueError: ``n_goals`` or ``max_tries`` is not an integer >= 0, or ``env`` cannot keep its bin and goal.
    """
    n_goals = _check_count("n_goals", n_goals)
    max_tries = _check_count("max_tries", max_tries)
    options = getattr(env.unwrapped, "reset_options", None)
    if options is not None and "same_goal" not in options:
        raise ValueError(f"env={env!r}: expected a goal-conditioned env that keeps its bin with "
                         f"reset(options={{'same_goal': True}}) (g2v/KukaInstanceGrasp-v0); its reset options are "
                         f"{list(options)}")
    images: list[np.ndarray] = []
    ids: list[int] = []
    for k in range(max_tries):
        if len(ids) >= n_goals:
            break
        if k > 0:
            _, info = env.reset(options={"same_goal": True})
        action = grasper(info, tuple(ids))
        if action is None:
            break
        obs, _, _, _, step_info = env.step(action)
        held = lifted_objects(step_info) if step_info["grasp_success"] else []
        if len(held) == 1 and held[0] not in ids:
            images.append(np.array(obs["achieved_goal"]))
            ids.append(held[0])
    return images, ids
