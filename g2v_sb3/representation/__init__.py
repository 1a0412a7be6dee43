"""Stage 1, representation learning: the grasp2vec embedding learned from grasp triplets.

In: grasp triplets ``(scene before, scene after, outcome image)`` from the collector's HDF5 shards
(:mod:`g2v_envs.data`). Out: a :class:`~g2v_sb3.representation.embedding.Grasp2Vec` (the scene tower ``phi_s``
with its spatial map and the outcome tower ``phi_o``), saved as a checkpoint, and its Table 1 figures.

- :mod:`.resnet`: the ResNet trunks of both towers;
- :mod:`.embedding`: :class:`~g2v_sb3.representation.embedding.Grasp2Vec` (``embed_scene``, ``embed_outcome``,
  ``heatmap``, ``save``/``load``/``pretrained``);
- :mod:`.losses`: the n-pairs objective on ``phi_s(pre) - phi_s(post)`` against ``phi_o(outcome)``;
- :mod:`.triplets`: triplets as tensors (loading shards, augmentation, splits by bin);
- :mod:`.train`: training (``g2v-train-embedding``); :mod:`.autoencoder`: the same towers trained as autoencoders
  (Table 2's row 5 baseline);
- :mod:`.metrics`, :mod:`.evaluate`, :mod:`.pictures`: retrieval and localisation (``g2v-eval-embedding``) and
  their pictures; :mod:`.demo`: the main job's embedding half;
- :mod:`.cache`: :class:`~g2v_sb3.representation.cache.CachedEncoder`, a frozen model whose towers see each
  distinct image once (a learner reading the frozen model on every replay batch).

This stage never imports the reward, the learners or instance grasping (a test checks it).
"""
