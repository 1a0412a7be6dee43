"""The studies' common flags: :mod:`benchmarks.common`'s, with ``--results`` defaulting to the studies' own folder
(:data:`benchmarks.common.STUDIES_RESULTS`, ``benchmarks/studies/results``) instead of the suite's.

Example:
    >>> from benchmarks.common import STUDIES_RESULTS
    >>> parent_parser().parse_args([]).results == STUDIES_RESULTS
    True
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import TypeVar

from benchmarks import common
from benchmarks.common import STUDIES_RESULTS

T = TypeVar("T")


def _studies_results(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """``p`` with ``--results`` defaulting to :data:`STUDIES_RESULTS`, and its help saying so."""
    p.set_defaults(results=STUDIES_RESULTS)
    for action in p._actions:  # argparse gives no public handle on an inherited flag's help
        if action.dest == "results":
            action.default = STUDIES_RESULTS
            action.help = "folder for the JSON (default: benchmarks/studies/results); an explicit --out wins"
    return p


def parent_parser(seed: int | None = None) -> argparse.ArgumentParser:
    """:func:`benchmarks.common.parent_parser` (``--results DIR``, and ``--seed`` where ``seed`` is given), with
    ``--results`` defaulting to ``benchmarks/studies/results``.
    """
    return _studies_results(common.parent_parser(seed=seed))


def parse_script_args(cls: type[T], name: str, description: str | None, argv: Sequence[str] | None = None,
                      out_type: type = Path) -> T:
    """:func:`benchmarks.common.parse_script_args` with ``--results`` defaulting to ``benchmarks/studies/results``:
    ``cls`` from the command line, ``--out`` defaulting to ``name``'s JSON in ``--results``.
    """
    p = _studies_results(common.script_parser(cls, description, f"the JSON (default: {name}.json in --results)",
                                              out_type))
    ns = p.parse_args(argv)
    ns.out = out_type(ns.out or common.results_path(name, ns.results))
    return common.args_from(ns, cls)
