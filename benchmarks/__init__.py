"""The benchmark scripts, their shared flags and JSON writing (:mod:`benchmarks.common`) and the suite that runs and
reports them (:mod:`benchmarks.suite`, the ``g2v-bench`` command).

Each script also runs on its own (``python benchmarks/throughput.py --help``). The package is installed with the
project (editable, by ``./dev.sh``) so that ``g2v-bench`` finds the scripts of the checkout it was installed from.
"""
