"""The learned part of grasp2vec-gym (PyTorch, Stable-Baselines3 extensions).

This package depends on ``g2v_envs`` only through the public env contracts. Its public names (``Grasp2Vec``,
``grasp2vec_loss``, ``Grasp2VecReward``, ``GoalRelabelingReplayBuffer``, ``QTOpt``) land with the embedding and
SB3 issues; until then it exports nothing.
"""

__all__: list[str] = []
