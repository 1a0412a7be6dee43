"""Reading a step's ``info``: what the g2v envs report besides the observation, and helpers that read it.

Every ``reset`` and ``step`` of ``g2v/KukaBinGrasp-v0`` and ``g2v/KukaInstanceGrasp-v0`` returns an ``info`` dict
with:

- ``grasp_success`` (bool): the gripper holds something after a grasp attempt, from its own finger opening (the
  paper's ``r_any``); the one signal the self-supervised path uses.
- ``is_grasp_attempt`` (bool): the step ended with a grasp (False on ``reset`` and on closed-loop steps before it).
- ``is_success`` (bool, oracle): the instance env: the goal object was lifted (:func:`holds_goal`); the bin env:
  ``grasp_success``.
- ``grasped_object`` (int): id of the lifted object (the first when several rose), -1 when none.
- ``held_objects`` (list of int): ids of every object that rose with the gripper (a grasp sometimes lifts two, and
  the outcome image then shows both); empty when none did. Older recordings lack it (:func:`lifted_objects`).
- ``object_ids`` (int64 array): the bin's objects at the start of the episode, sorted.
- ``new_bin`` (bool), ``n_steps`` (int): whether this episode drew a new bin; steps taken in it.
- ``goal_object`` (int, instance env only): id of the commanded goal object, -1 when the goal image is of unknown
  identity.
- after a grasp attempt: ``pregrasp_scene`` and ``postgrasp_scene`` (arm-free uint8 scene images before and after),
  ``pregrasp_mask`` (int16 object id per pixel of the pre-grasp scene, -1 elsewhere) and ``outcome_image`` (uint8
  image of the gripper presenting what it holds).
- with ``depth=True``: ``scene_depth`` (float32 metres along the optical axis) and ``scene_calibration`` (the scene
  camera's :class:`~g2v_envs.cameras.CameraCalibration`).

Identities (``grasped_object``, ``held_objects``, ``object_ids``, ``goal_object``, masks) and ``is_success`` are
simulation truth, for evaluation and oracle baselines only; a learner reads ``grasp_success`` and images.

Example:
    >>> from g2v_envs.info import holds_goal, lifted_objects
    >>> info = {"grasp_success": True, "grasped_object": 4, "held_objects": [4, 9]}
    >>> lifted_objects(info)
    [4, 9]
    >>> holds_goal(info, 9), holds_goal(info, 2)
    (True, False)
    >>> lifted_objects({"grasp_success": True, "grasped_object": 3})  # recorded before held_objects existed
    [3]
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any


def lifted_objects(info: Mapping[str, Any]) -> list[int]:
    """Every object a step's ``info`` says rose with the gripper (a grasp sometimes lifts two, and the outcome image
    then shows both). Infos without ``held_objects`` (recorded by an older version) name ``grasped_object`` alone.

    Args:
        info: the ``info`` of a step (or a recorded copy of it).

    Returns:
        The object ids, in the env's order (``grasped_object`` first); empty when nothing was lifted.
    """
    held = info.get("held_objects")
    if held is None:
        held = [info.get("grasped_object", -1)]
    return [int(o) for o in held if int(o) >= 0]


def holds_goal(info: Mapping[str, Any], goal_object: int) -> bool:
    """Whether a step's ``info`` says the gripper lifted the goal object, alone or with another
    (:func:`lifted_objects`).

    Args:
        info: the ``info`` of a step.
        goal_object: the goal's object id; -1 (unknown) is never held.
    """
    return bool(info.get("grasp_success", False)) and goal_object >= 0 and goal_object in lifted_objects(info)
