"""The learned part of grasp2vec-gym (PyTorch, Stable-Baselines3 extensions), a subpackage a stage.

The stages follow the paper's loop, each importing only the stages before it:

1. :mod:`g2v_sb3.representation`: the grasp2vec embedding learned from grasp triplets (Table 1);
2. :mod:`g2v_sb3.reward`: goal images scored against outcomes, and the paper's labels (PL, ES, Aux) for a
   replay buffer;
3. :mod:`g2v_sb3.qtopt`: the learners (QT-Opt); it meets the reward stage only at :mod:`g2v_sb3.protocols`;
4. :mod:`g2v_sb3.instance`: instance grasping: localisation, the depth grasp planner, Algorithm 1 and its policy.

This package depends on ``g2v_envs`` only through the public env contracts. Its public names load lazily, so that
``import g2v_sb3`` stays cheap and the embedding works without Stable-Baselines3 imported:

- ``Grasp2Vec``, ``Grasp2VecConfig``: the embedding (:mod:`g2v_sb3.representation.embedding`);
- ``grasp2vec_loss``: its n-pairs objective (:mod:`g2v_sb3.representation.losses`);
- ``Grasp2VecReward``: the reward wrapper (:mod:`g2v_sb3.reward.rewards`);
- ``GoalRelabelingReplayBuffer``: the relabeling buffer (:mod:`g2v_sb3.reward.relabel`);
- ``QTOpt``: the algorithm (:mod:`g2v_sb3.qtopt`);
- ``LocalisingGrasper``: instance grasping with no policy training: localise, grasp, check, retry
  (:mod:`g2v_sb3.instance.localise`);
- ``InstanceGraspPolicy``: instance grasping learned by Algorithm 1 without labels (``.pretrained()``)
  (:mod:`g2v_sb3.instance.critic`);
- ``OutcomeEmbedder``: the Protocol the reward wrapper and the buffer need of an embedding (:mod:`g2v_sb3.protocols`).
"""

from __future__ import annotations

import importlib
from typing import Any

_PUBLIC = {
    "Grasp2Vec": "g2v_sb3.representation.embedding",
    "Grasp2VecConfig": "g2v_sb3.representation.embedding",
    "grasp2vec_loss": "g2v_sb3.representation.losses",
    "Grasp2VecReward": "g2v_sb3.reward.rewards",
    "GoalRelabelingReplayBuffer": "g2v_sb3.reward.relabel",
    "QTOpt": "g2v_sb3.qtopt",
    "OutcomeEmbedder": "g2v_sb3.protocols",
    "LocalisingGrasper": "g2v_sb3.instance.localise",
    "InstanceGraspPolicy": "g2v_sb3.instance.critic",
}
__all__ = sorted(_PUBLIC)


def __getattr__(name: str) -> Any:
    if name not in _PUBLIC:
        raise AttributeError(f"module 'g2v_sb3' has no attribute {name!r}")
    return getattr(importlib.import_module(_PUBLIC[name]), name)


def __dir__() -> list[str]:
    return __all__
