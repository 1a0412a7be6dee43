"""The benchmark scripts, their shared flags and JSON writing (:mod:`benchmarks.common`) and the suite that runs and
reports them (:mod:`benchmarks.suite`, the ``g2v-bench`` command).

These are the repository's scripts, not an installed package: each runs on its own from the checkout's root
(``python benchmarks/throughput.py --help``, which puts the root on the path), ``pytest`` imports them from the root,
and ``g2v-bench`` (:mod:`g2v_sb3.bench_cli`) runs the suite of the checkout it was installed from (editable).
"""
