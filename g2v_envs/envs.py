"""The two registered envs in one place: indiscriminate (``g2v/KukaBinGrasp-v0``, :mod:`g2v_envs.bin_env`) and
goal-conditioned (``g2v/KukaInstanceGrasp-v0``, :mod:`g2v_envs.instance_env`) KUKA bin grasping.

This module only gathers them (and the names older code imported from here): it imports both env modules, and
neither imports it, so ``g2v_envs.envs:KukaInstanceGraspEnv`` (the entry point older Minari datasets and pickles
name) resolves without an import circle.

Example:
    >>> import gymnasium as gym
    >>> import g2v_envs  # noqa: F401  (registers the ids)
    >>> env = gym.make("g2v/KukaBinGrasp-v0", control="pose", n_objects=3)
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape, obs.dtype
    ((64, 64, 3), dtype('uint8'))
    >>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    >>> terminated, sorted(k for k in info if k.endswith("scene"))
    (True, ['postgrasp_scene', 'pregrasp_scene'])
    >>> env.close()
"""

from __future__ import annotations

from g2v_envs.bin_env import GRASP_TIP_HEIGHT, START_TIP_HEIGHT, KukaBinGraspEnv
from g2v_envs.info import holds_goal, lifted_objects
from g2v_envs.instance_env import KukaInstanceGraspEnv

__all__ = ["GRASP_TIP_HEIGHT", "START_TIP_HEIGHT", "KukaBinGraspEnv", "KukaInstanceGraspEnv", "holds_goal",
           "lifted_objects"]
