"""Stage 2, rewards and relabeling: a goal image scored against an outcome image, and the paper's labels.

In: an embedding that satisfies :class:`~g2v_sb3.protocols.OutcomeEmbedder` (stage 1's ``Grasp2Vec``, or any
other), goal and outcome images, the gripper's ``grasp_success``. Out: rewards for an env (the
:class:`~g2v_sb3.reward.rewards.Grasp2VecReward` wrapper) and labelled ``(transition, goal, reward)`` tuples for an
off-policy learner (:class:`~g2v_sb3.reward.relabel.GoalRelabelingReplayBuffer`, or Algorithm 1's own store).

- :mod:`.labels`: the paper's labelling rules (PL, ES, Aux, Aux(0), oracle) in one vocabulary,
  :class:`~g2v_sb3.reward.labels.LabelScheme`, used by the buffer and by Algorithm 1;
- :mod:`.similarity`: cosine similarity of unit embeddings, thresholds, an embedding cache;
- :mod:`.rewards`: the reward wrapper; :mod:`.relabel`: the SB3 replay buffer; :mod:`.image_store`: images stored
  once.

This stage meets the learners (:mod:`g2v_sb3.qtopt`) only through :mod:`g2v_sb3.protocols`.
"""
