"""The named QT-Opt policies in the package (:meth:`~g2v_sb3.qtopt.QTOpt.pretrained`), each with the env it acts in.

``bin-continuous``: indiscriminate closed-loop grasping on ``g2v/KukaBinGrasp-v0`` with ``control="continuous"``
(the default automatic descent) at ``image_size=32``: QT-Opt trained online from RGB alone, 6,000 offline episodes
(half by a scripted steering controller) in its replay buffer first, then 30,000 env steps of its own
(``benchmarks/studies/closed_loop_online.py``; the snapshot chosen on seen tuning bins). Its figures (held-out bins,
300 a split, against random on the same bins) are in ``docs/learning.md`` and the README.

A policy file is an SB3 model zip (``QTOpt.load`` reads it as well), saved without replay buffer and with a fresh
optimizer: ``model.learn`` goes on from it as from a new run's weights.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from g2v_sb3.weights import PACKAGE_DIR


@dataclass(frozen=True)
class ShippedPolicy:
    """A named policy: its file in the package, the env id and the ``gym.make`` keywords it was trained in."""

    file: str
    env_id: str
    env_kwargs: dict[str, Any] = field(default_factory=dict)

    @property
    def path(self) -> Path:
        """The policy file."""
        return PACKAGE_DIR / self.file


#: The named policies.
PRETRAINED: dict[str, ShippedPolicy] = {
    "bin-continuous": ShippedPolicy("qtopt_bin_continuous.zip", "g2v/KukaBinGrasp-v0",
                                    {"control": "continuous", "image_size": 32}),
}


def shipped(name: str) -> ShippedPolicy:
    """The named policy's record.

    Raises:
        ValueError: ``name`` is not a shipped policy.
        FileNotFoundError: its file is missing from the package.
    """
    if name not in PRETRAINED:
        raise ValueError(f"QT-Opt policy {name!r}: expected one of {sorted(PRETRAINED)}")
    record = PRETRAINED[name]
    if not record.path.is_file():
        raise FileNotFoundError(f"QT-Opt policy {name!r}: {record.path} is missing from the package (a broken "
                                "install?)")
    return record


__all__ = ["PRETRAINED", "ShippedPolicy", "shipped"]
