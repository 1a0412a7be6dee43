"""The ``g2v-bench`` command: runs ``benchmarks/suite.py`` of the checkout this package is installed from.

The benchmarks are scripts of the repository (``benchmarks/``, with their committed results), not part of the
installed package: a top-level ``benchmarks`` package in site-packages would share its name with other projects'
(TorchRL installs one). An editable install (``./dev.sh``, or ``pip install -e .``) leaves this package inside the
checkout, so the suite is found beside it; any other install says so and exits.
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

_NOT_A_CHECKOUT = (
    "g2v-bench runs from a checkout of grasp2vec-gym: the benchmarks are scripts of the repository, not part of "
    "the installed package, and none is beside this one ({package}). Clone the repository and install it "
    "editable (`./dev.sh`, or `pip install -e .`), or run `python benchmarks/suite.py` in the checkout."
)


def checkout_root(package_dir: Path | None = None) -> Path | None:
    """The grasp2vec-gym checkout that holds ``package_dir`` (default: this package's folder), or None: a folder
    with ``pyproject.toml`` naming the project and ``benchmarks/suite.py``.
    """
    root = (package_dir or Path(__file__).resolve().parent).parent
    pyproject = root / "pyproject.toml"
    if not (root / "benchmarks" / "suite.py").is_file() or not pyproject.is_file():
        return None
    return root if 'name = "grasp2vec-gym"' in pyproject.read_text(encoding="utf-8") else None


def cli(argv: list[str] | None = None) -> None:
    """Entry point of ``g2v-bench``: the checkout's ``benchmarks.suite.cli``."""
    root = checkout_root()
    if root is None:
        sys.exit(_NOT_A_CHECKOUT.format(package=Path(__file__).resolve().parent))
    sys.path.insert(0, str(root))  # the checkout's `benchmarks`, ahead of any installed package of that name
    # Imported by name at run time: the library itself never depends on the benchmarks.
    suite = importlib.import_module("benchmarks.suite")
    suite.cli(argv)
