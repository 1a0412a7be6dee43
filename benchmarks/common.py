"""What the benchmark scripts share: where their JSON goes, the provenance stamped on it, and the common flags.

Example:
    >>> results_path("throughput", "/tmp/r").as_posix()
    '/tmp/r/throughput.json'
    >>> sorted(vars(parent_parser(seed=3).parse_args([])))
    ['results', 'seed']
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import time
from pathlib import Path
from typing import Any

#: The checkout's root (the scripts' relative defaults, such as ``out/data/train``, are relative to it).
REPO_ROOT = Path(__file__).resolve().parents[1]
#: Where the committed results live.
RESULTS_DIR = Path(__file__).resolve().parent / "results"


def results_path(name: str, results_dir: str | Path | None = None) -> Path:
    """The JSON file of benchmark output ``name`` in ``results_dir`` (default :data:`RESULTS_DIR`).

    Args:
        name: the file's stem (``"throughput"``) or name (``"embedding_table_96.json"``).
        results_dir: the folder; None for ``benchmarks/results``.
    """
    folder = Path(results_dir) if results_dir is not None else RESULTS_DIR
    return folder / (name if name.endswith(".json") else f"{name}.json")


def git_commit(root: Path = REPO_ROOT) -> str:
    """The checkout's short commit, with ``-dirty`` when tracked files outside ``benchmarks/results`` differ from
    it (the code measured was not exactly that commit); ``"unknown"`` outside a git checkout.
    """
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True, text=True,
                                check=True, timeout=30).stdout.strip()
        changed = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", ".",
                                  ":(exclude)benchmarks/results"], cwd=root, capture_output=True, text=True,
                                 check=True, timeout=30).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return commit + ("-dirty" if changed else "")


def provenance() -> dict[str, str]:
    """``commit`` (:func:`git_commit`), ``date`` (ISO, local) and ``machine`` (``platform.platform()``)."""
    return {"commit": git_commit(), "date": time.strftime("%Y-%m-%d"), "machine": platform.platform()}


def write_results(name: str, data: dict[str, Any], results_dir: str | Path | None = None, *,
                  out: str | Path | None = None, indent: int = 1) -> Path:
    """Write a benchmark's result as JSON, stamped with :func:`provenance`, and say where.

    ``commit`` and ``date`` are this run's (they replace any the data holds); ``machine`` is added only where the
    script records none of its own (several record a richer dict).

    Args:
        name: the output's name, for :func:`results_path`.
        data: the result (JSON-serialisable); it is updated in place with the provenance.
        results_dir: the folder (default ``benchmarks/results``).
        out: an explicit file (a script's ``--out``), which wins over ``name`` and ``results_dir``.
        indent: JSON indentation (each script keeps its own).

    Returns:
        The file written.
    """
    stamp = provenance()
    data.update(commit=stamp["commit"], date=stamp["date"])
    data.setdefault("machine", stamp["machine"])
    path = Path(out) if out is not None else results_path(name, results_dir)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=indent) + "\n")
    print(f"wrote {path}")
    return path


def parent_parser(seed: int | None = None) -> argparse.ArgumentParser:
    """The flags every script takes, as an ``argparse`` parent: ``--results DIR`` and, for a script that draws
    its randomness from a seed, ``--seed``.

    Args:
        seed: the script's default seed; None for a script without one.
    """
    p = argparse.ArgumentParser(add_help=False)
    group = p.add_argument_group("common benchmark options")
    group.add_argument("--results", type=Path, default=RESULTS_DIR, metavar="DIR",
                       help="folder for the JSON (default: benchmarks/results); an explicit --out wins")
    if seed is not None:
        group.add_argument("--seed", type=int, default=seed, help=f"seed (default: {seed})")
    return p
