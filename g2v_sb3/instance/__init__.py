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
- :mod:`.demo`: the main job's picture and animation of it.
"""
