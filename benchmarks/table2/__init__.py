"""The parts of ``benchmarks/table2_eval.py``: evaluations of policies outside Table 2's rows, each on the rows'
own evaluation trials (the same bins and goals, paired trial by trial), and the report's plots.

Modules: :mod:`~benchmarks.table2.pairing` (a cached row and the pairing with its trials),
:mod:`~benchmarks.table2.policies` (shipped policies, hold weights, proposers), :mod:`~benchmarks.table2.localiser`
(grasp2vec's localisation alone), :mod:`~benchmarks.table2.refit` (a finished run's store refitted), and the
report's parts (``benchmarks/ablation_report.py``): :mod:`~benchmarks.table2.markdown` (its tables below Table 2)
and :mod:`~benchmarks.table2.plots` (its bars and curves).
"""


class BadArgument(ValueError):
    """A command-line value the evaluation cannot run with (the command line reports it as a usage error)."""
