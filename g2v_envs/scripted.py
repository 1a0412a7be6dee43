"""A scripted grasper that reads object poses from the simulation (privileged): it chooses *where* to grasp, as a
stand-in for a trained indiscriminate policy. It never feeds identities to a learner.

Example:
    >>> import gymnasium as gym
    >>> import g2v_envs
    >>> from g2v_envs.scripted import scripted_pose_action
    >>> env = gym.make("g2v/KukaBinGrasp-v0", control="pose", n_objects=2)
    >>> _ = env.reset(seed=1)
    >>> action = scripted_pose_action(env)
    >>> bool(env.action_space.contains(action))
    True
    >>> env.close()
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from g2v_envs.bin_env import KukaBinGraspEnv
from g2v_envs.goals import Grasper, outcome_goals


def _unwrap(env: gym.Env) -> KukaBinGraspEnv:
    base = env.unwrapped
    if not isinstance(base, KukaBinGraspEnv):
        raise ValueError(f"env={env!r}: expected a g2v_envs KUKA grasping env")
    return base


def scripted_pose_action(env: gym.Env, object_id: int | None = None, exclude: Collection[int] = ()) -> np.ndarray:
    """The ``control="pose"`` action that grasps one object of the bin.

    The world is deterministic: in a kept bin, the same action after a failed grasp fails the same way again, so
    a caller that keeps bins should ``exclude`` the objects it already failed on.

    Args:
        env: a g2v_envs env with ``control="pose"`` (wrapped or not), after ``reset``.
        object_id: the object to grasp; by default the instance env's goal object, else the highest object of the
            bin (the least likely to be covered by another) that is not in ``exclude``.
        exclude: objects the default choice skips (all of them excluded: the choice ignores ``exclude``).

    Returns:
        float32 ``(3,)`` action in [-1, 1].
    """
    base = _unwrap(env)
    if base.control != "pose":
        raise ValueError(f"control={base.control!r}: scripted_pose_action needs control='pose'")
    world = base.world
    in_bin = world.scene.in_bin
    if not in_bin:
        raise ValueError("the bin is empty: reset the env first")
    if object_id is None:
        goal = getattr(base, "goal_object", -1)
        if goal in in_bin:
            object_id = goal
        else:
            candidates = [o for o in in_bin if o not in exclude] or in_bin
            object_id = max(candidates, key=lambda o: world.grasp_pose_of(o)[3])
    elif object_id not in in_bin:
        raise ValueError(f"object_id={object_id}: expected one of the bin's objects {sorted(in_bin)}")
    x, y, yaw, _ = world.grasp_pose_of(object_id)
    return base.pose_action(x, y, yaw)


def scripted_goal_grasper(env: gym.Env, rng: np.random.Generator) -> Grasper:
    """The scripted grasper of goal sets (:func:`g2v_envs.goals.outcome_goals`): each grasp is at an object of the
    bin not found yet, chosen by ``rng.choice`` among them in the simulation's order (it reads the simulation, not
    the ``info`` it is handed); None (stop) when every object of the bin is found.

    Args:
        env: a g2v_envs env with ``control="pose"`` (wrapped or not).
        rng: chooses the objects (one draw per grasp).
    """
    base = _unwrap(env)

    def grasper(info: dict[str, Any] | None, found_ids: Sequence[int]) -> np.ndarray | None:
        candidates = [o for o in base.world.scene.in_bin if o not in found_ids]
        if not candidates:
            return None
        return scripted_pose_action(env, object_id=int(rng.choice(candidates)))

    return grasper


def scripted_outcome_goals(env: gym.Env, n_goals: int, rng: np.random.Generator,
                           max_tries: int = 8) -> tuple[list[np.ndarray], list[int]]:
    """Goals from outcome images, as Algorithm 1's indiscriminate phase makes them: grasp objects of the bin with
    the scripted grasper (:func:`scripted_goal_grasper`) and keep the outcome images of grasps that lifted exactly
    one object (each of another object), dropping every object back (the env must have ``after_grasp="return"``):
    :func:`g2v_envs.goals.outcome_goals`.

    Args:
        env: a ``g2v/KukaInstanceGrasp-v0`` env with ``control="pose"``, after ``reset``; it is left after a
            grasp: reset it (e.g. with ``options={"goal_image": ..., "goal_object": ...}``) to go on.
        n_goals: distinct objects wanted.
        rng: chooses the objects.
        max_tries: grasps at most.

    Returns:
        The outcome images and the object each shows; fewer than ``n_goals`` if the grasps kept failing.
    """
    base = _unwrap(env)
    if base.after_grasp != "return":
        raise ValueError(f"after_grasp={base.after_grasp!r}: goals from outcomes need after_grasp='return' (the "
                         "grasped objects go back into the bin)")
    return outcome_goals(env, scripted_goal_grasper(env, rng), n_goals, max_tries)


def reset_with_outcome_goals(env: gym.Env, seed: int, n_goals: int = 1
                             ) -> tuple[Any, dict[str, Any], list[np.ndarray], list[int]] | None:
    """A seeded new bin whose goal is an outcome image (:func:`scripted_outcome_goals`, objects chosen by a
    generator from ``seed``): the protocol of ``benchmarks/localise_grasp.py`` and the instance demo.

    Returns:
        The observation and info of the reset that commands the first goal image, and all ``n_goals`` goal
        images and the objects they show; None when the scripted grasps did not make that many goals.
    """
    env.reset(seed=seed)
    images, ids = scripted_outcome_goals(env, n_goals, np.random.default_rng(seed))
    if len(ids) < n_goals:
        return None
    obs, info = env.reset(options={"goal_image": images[0], "goal_object": ids[0]})
    return obs, info, images, ids
