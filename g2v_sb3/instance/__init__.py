"""Instance grasping: fetch the object a goal image shows.

- :mod:`.localise`: :class:`LocalisingGrasper`, grasp2vec's localisation + an indiscriminate grasp + the
  similarity check, with retries (no policy training);
- :mod:`.depth_grasp`: the indiscriminate top-down grasp chosen from a depth image;
- :mod:`.demo`: the main job's picture and animation of it.
"""
