"""Gymnasium KUKA bin-grasping environments for Grasp2Vec (PyBullet).

Importing the package registers the envs listed in :data:`ENV_IDS` (string entry points: no simulator starts and
no torch is imported)::

    import gymnasium as gym
    import g2v_envs  # noqa: F401

    env = gym.make("g2v/KukaInstanceGrasp-v0", object_split="test", control="pose")

The ids are also reachable without an import as ``gym.make("g2v_envs:g2v/KukaBinGrasp-v0")``.
"""

from __future__ import annotations

import gymnasium

__version__ = "1.5.0"

_ENVS = {
    "g2v/KukaBinGrasp-v0": "g2v_envs.bin_env:KukaBinGraspEnv",
    "g2v/KukaInstanceGrasp-v0": "g2v_envs.instance_env:KukaInstanceGraspEnv",
}

for _env_id, _entry_point in _ENVS.items():
    # Episodes end inside the env (a grasp attempt terminates; ``max_steps`` truncates after a full last step), so
    # no TimeLimit wrapper is registered.
    gymnasium.register(id=_env_id, entry_point=_entry_point)

#: Every registered id; tests parametrize over it.
ENV_IDS: tuple[str, ...] = tuple(_ENVS)

__all__ = ["ENV_IDS", "__version__"]
