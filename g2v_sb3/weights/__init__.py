"""Where each named weight file lies: in the package, or in a checkout's ``archive/weights/``.

The wheel ships the defaults and the paper-faithful models only (:data:`PACKAGED`): the default embedding
``mixloc32k_64``, the paper-faithful ``paper44_64`` and ``paper44_96``, the default instance policy's critic
``row8_fast``, and the grasp critics ``grasp_critic_64`` (``LocalisingGrasper``'s) and ``grasp_critic_fast_64`` (the
default instance policy's: trained under today's physics on the instance env's bins). Each file is named after its
registry name. Beside them, ``qtopt_bin_continuous.zip`` is the shipped closed-loop QT-Opt policy, an SB3 model
file (``QTOpt.pretrained("bin-continuous")``, :mod:`g2v_sb3.qtopt.shipped`). The other weights of the 0.x releases
(:data:`ARCHIVED`) left the package in 1.0.0 for ``archive/weights/`` of the repository: a checkout (``pip install
-e .``) still loads them by name, so old runs and cached Table 2 rows that name them load as they were made; an
installed wheel says where they went.

Example:
    >>> weight_path("mixloc32k_64").name
    'mixloc32k_64.pt'
    >>> sorted(PACKAGED)
    ['grasp_critic_64', 'grasp_critic_fast_64', 'mixloc32k_64', 'paper44_64', 'paper44_96', 'row8_fast']
"""

from __future__ import annotations

from pathlib import Path

#: The package's own weights folder (in the wheel).
PACKAGE_DIR = Path(__file__).resolve().parent
#: A checkout's archive of the weights that left the package (not in the wheel).
ARCHIVE_DIR = PACKAGE_DIR.parents[1] / "archive" / "weights"
#: The weights in the wheel.
PACKAGED = ("grasp_critic_64", "grasp_critic_fast_64", "mixloc32k_64", "paper44_64", "paper44_96", "row8_fast")
#: The weights that left the wheel in 1.0.0, and what each was.
ARCHIVED = {
    "diverse_64": "embedding trained on the procedural object set (~890 objects) and the paper set",
    "mixloc_64": "paper44_64 fine-tuned 4,000 steps with the localisation term",
    "mixloc16k_64": "paper44_64 fine-tuned 16,000 steps with the localisation term",
    "raw_10k": "instance policy: the goal read by a CNN of its own (row 6t of the first ~10k Table 2, refitted)",
    "row7_10k": "instance policy: row 7u of the first ~10k Table 2",
    "row8_10k": "instance policy: row 8u of the first ~10k Table 2",
    "row8": "instance policy: row 8 of the ~3,100-grasp Table 2",
}


class ArchivedWeightsError(FileNotFoundError):
    """Weights that left the package in 1.0.0 were asked for outside a checkout."""


def weight_path(name: str) -> Path:
    """The file of the weights named ``name`` (packaged, or archived in a checkout); it may not exist for an
    archived name outside a checkout: :func:`existing_weight_path` checks.

    Raises:
        ValueError: ``name`` is neither packaged nor archived.
    """
    if name in PACKAGED:
        return PACKAGE_DIR / f"{name}.pt"
    if name in ARCHIVED:
        return ARCHIVE_DIR / f"{name}.pt"
    raise ValueError(f"weights {name!r}: expected one of the packaged {list(PACKAGED)} or the archived "
                     f"{sorted(ARCHIVED)}")


def existing_weight_path(name: str) -> Path:
    """:func:`weight_path`, checked to exist.

    Raises:
        ValueError: an unknown name.
        ArchivedWeightsError: archived weights outside a checkout, saying where they went and how to get them.
    """
    path = weight_path(name)
    if not path.is_file():
        if name in ARCHIVED:
            raise ArchivedWeightsError(
                f"weights {name!r} ({ARCHIVED[name]}) left the package in grasp2vec-gym 1.0.0: the wheel ships "
                f"only {list(PACKAGED)}. They are archive/weights/{name}.pt in the repository: install from a "
                f"checkout (`pip install -e .` in a clone) to load them by name, or copy that file and pass its "
                f"path to `load`.")
        raise FileNotFoundError(f"weights {name!r}: {path} is missing from the package (a broken install?)")
    return path


__all__ = ["ARCHIVED", "ARCHIVE_DIR", "PACKAGED", "PACKAGE_DIR", "ArchivedWeightsError", "existing_weight_path",
           "weight_path"]
