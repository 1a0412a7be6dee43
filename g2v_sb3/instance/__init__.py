"""Stage 4, instance grasping: fetch the object a goal image shows, with the stages before it (the embedding, the
labels, the learners' CEM).

- :mod:`.localise`: :class:`LocalisingGrasper`, grasp2vec's localisation + an indiscriminate grasp + the
  similarity check, with retries (no policy training);
- :mod:`.depth_grasp`: the indiscriminate top-down grasp chosen from a depth image (segments, candidates, and
  proposals of them);
- :mod:`.grasp_critic`: a grasp-success critic over the candidates, trained on the collector's own outcomes
  (``load_critic()``: the shipped one);
- :mod:`.algorithm1`: the paper's Algorithm 1, instance grasping learned without labels, one module a stage
  (config, collector, pool, labels, learner, evaluation, loop);
- :mod:`.critic`: its goal-conditioned critic and :class:`~g2v_sb3.instance.critic.InstanceGraspPolicy` (the
  shipped policy: ``InstanceGraspPolicy.pretrained()``);
- :mod:`.sb3`: :func:`make_instance_env` and :func:`instance_qtopt`, QT-Opt at instance grasping through
  Stable-Baselines3, configured as the measured one;
- :mod:`.demo`: the main job's picture and animation of it.
"""

from __future__ import annotations

import importlib
from typing import Any

_PUBLIC = {"instance_qtopt": "g2v_sb3.instance.sb3", "make_instance_env": "g2v_sb3.instance.sb3"}
__all__ = sorted(_PUBLIC)


def __getattr__(name: str) -> Any:
    if name not in _PUBLIC:
        raise AttributeError(f"module 'g2v_sb3.instance' has no attribute {name!r}")
    return getattr(importlib.import_module(_PUBLIC[name]), name)
