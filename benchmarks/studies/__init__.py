"""The research studies: scripts that answered one question each (a physics candidate, the labels' quality, the
candidates' coverage, the goal critic offline, the learner's speed, ...), kept with their committed results
(``benchmarks/studies/results/``) so that the figures the docs cite can be remade. ``README.md`` beside this file
has one line per study: its question, its answer and its result file.

They are not part of the suite (``g2v-bench``): each runs on its own from the checkout's root
(``python benchmarks/studies/scene_camera.py --help``, which puts the root on the path), and writes into
``benchmarks/studies/results/`` unless told ``--results DIR`` or ``--out FILE``.
"""
