"""The keep threshold of :class:`~g2v_sb3.instance.localise.LocalisingGrasper`, calibrated on seen objects only.

The grasper keeps a grasp when the cosine of its outcome's embedding and the goal's reaches a threshold (the
paper's 0.7). Too low, and it keeps the wrong object; too high, and it drops the right one and spends attempts.
The calibration reads pairs of outcome images of *seen* objects (a collection of the ``train`` split):

- *same*: two grasps of one object, from different bins (another pose in the gripper, as a goal image is);
- *other*: two grasps of different objects from one bin (the distractors a trial meets).

Only grasps that lifted exactly one known object count. For each threshold the curve gives the share of same
pairs kept (the right object kept) and of other pairs kept (the wrong one kept); the calibrated threshold is the
lowest on the grid whose wrong-kept share is at most ``max_false_keep``. Novel objects never enter it.

Example:
    >>> import numpy as np
    >>> curve = calibration_curve(np.array([0.9, 0.8, 0.6]), np.array([0.1, 0.65]), np.array([0.5, 0.7]))
    >>> curve.keep_same.tolist(), curve.keep_other.tolist()
    ([1.0, 0.6666666666666666], [0.5, 0.0])
    >>> float(calibrate_threshold(curve, max_false_keep=0.0))
    0.7
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

#: The thresholds a calibration reads (cosines).
DEFAULT_GRID = np.round(np.arange(0.30, 0.991, 0.01), 2)
#: The share of other-object pairs a calibrated threshold may keep.
DEFAULT_MAX_FALSE_KEEP = 0.02


@dataclass(frozen=True)
class CalibrationCurve:
    """Keep rates per threshold.

    Attributes:
        thresholds: ``[T]`` ascending cosines.
        keep_same: ``[T]`` share of same-object pairs at or above each threshold.
        keep_other: ``[T]`` share of other-object pairs at or above each threshold.
        n_same: same-object pairs read.
        n_other: other-object pairs read.
    """

    thresholds: np.ndarray
    keep_same: np.ndarray
    keep_other: np.ndarray
    n_same: int
    n_other: int

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {"thresholds": self.thresholds.tolist(), "keep_same": self.keep_same.tolist(),
                "keep_other": self.keep_other.tolist(), "n_same": self.n_same, "n_other": self.n_other}


def _check_similarities(name: str, values: np.ndarray) -> np.ndarray:
    values = np.asarray(values, dtype=np.float64).ravel()
    if values.size == 0:
        raise ValueError(f"{name}: no pair to calibrate on (expected at least one cosine)")
    if not np.all(np.isfinite(values)) or values.min() < -1.0 - 1e-6 or values.max() > 1.0 + 1e-6:
        bad = values[~np.isfinite(values) | (np.abs(values) > 1.0 + 1e-6)]
        raise ValueError(f"{name}: expected finite cosines in [-1, 1], got {bad.size} other values (first {bad[0]})")
    return values


def calibration_curve(same: np.ndarray, other: np.ndarray, thresholds: np.ndarray = DEFAULT_GRID
                      ) -> CalibrationCurve:
    """Keep rates of same- and other-object pairs at each threshold (kept: cosine >= threshold).

    Raises:
        ValueError: an empty or out-of-range set of cosines, or thresholds not ascending.
    """
    same, other = _check_similarities("same", same), _check_similarities("other", other)
    thresholds = np.asarray(thresholds, dtype=np.float64)
    if thresholds.ndim != 1 or thresholds.size == 0 or np.any(np.diff(thresholds) <= 0):
        raise ValueError(f"thresholds={thresholds!r}: expected a non-empty ascending 1-D grid")
    keep_same = (same[None, :] >= thresholds[:, None] - 1e-12).mean(axis=1)
    keep_other = (other[None, :] >= thresholds[:, None] - 1e-12).mean(axis=1)
    return CalibrationCurve(thresholds, keep_same, keep_other, int(same.size), int(other.size))


def calibrate_threshold(curve: CalibrationCurve, max_false_keep: float = DEFAULT_MAX_FALSE_KEEP) -> float:
    """The lowest threshold of the curve whose other-object keep rate is at most ``max_false_keep``.

    Raises:
        ValueError: ``max_false_keep`` outside [0, 1], or no threshold of the grid is strict enough.
    """
    if not 0.0 <= max_false_keep <= 1.0:
        raise ValueError(f"max_false_keep={max_false_keep!r}: expected a share in [0, 1]")
    ok = np.flatnonzero(curve.keep_other <= max_false_keep + 1e-12)
    if ok.size == 0:
        raise ValueError(f"no threshold up to {curve.thresholds[-1]:.2f} keeps at most {max_false_keep:.3f} of the "
                         f"other-object pairs (the strictest keeps {curve.keep_other[-1]:.3f}): extend the grid")
    return float(curve.thresholds[ok[0]])


def outcome_pairs(object_ids: np.ndarray, bin_keys: np.ndarray, held: np.ndarray | None = None,
                  max_pairs: int = 20000, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs of grasps: ``(same, other)``, each ``[P, 2]``.

    Args:
        object_ids: ``[N]`` the grasped object (-1: a false positive, left out).
        bin_keys: ``[N]`` the bin of each grasp.
        held: ``[N, K]`` every object each grasp lifted, padded with -1 (None: ``object_ids`` alone); grasps that
            lifted more than one object are left out.
        max_pairs: at most this many pairs of each kind (a seeded sample).
        seed: the sample's seed.

    Raises:
        ValueError: arrays of different lengths, or no pair of either kind.
    """
    ids, bins = np.asarray(object_ids), np.asarray(bin_keys)
    if ids.shape[0] != bins.shape[0] or (held is not None and np.asarray(held).shape[0] != ids.shape[0]):
        raise ValueError(f"object_ids ({ids.shape[0]}), bin_keys ({bins.shape[0]}) and held: expected one row a grasp")
    ok = ids >= 0
    if held is not None:
        ok &= (np.asarray(held) >= 0).sum(axis=1) == 1
    idx = np.flatnonzero(ok)
    i, j = np.triu_indices(idx.size, k=1)
    a, b = idx[i], idx[j]
    same_obj, same_bin = ids[a] == ids[b], bins[a] == bins[b]
    same = np.stack([a, b], axis=1)[same_obj & ~same_bin]
    other = np.stack([a, b], axis=1)[~same_obj & same_bin]
    if len(same) == 0 or len(other) == 0:
        raise ValueError(f"{len(same)} same-object pairs (across bins) and {len(other)} other-object pairs (within a "
                         "bin): expected some of both; use a collection with several grasps a bin and many bins")
    rng = np.random.default_rng(seed)
    pick = [p[np.sort(rng.choice(len(p), max_pairs, replace=False))] if len(p) > max_pairs else p
            for p in (same, other)]
    return pick[0], pick[1]


def pair_cosines(units: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """Cosines of pairs of unit embeddings ``units[pairs[:, 0]] . units[pairs[:, 1]]``."""
    return np.einsum("pd,pd->p", units[pairs[:, 0]], units[pairs[:, 1]])


__all__ = ["DEFAULT_GRID", "DEFAULT_MAX_FALSE_KEEP", "CalibrationCurve", "calibrate_threshold", "calibration_curve",
           "outcome_pairs", "pair_cosines"]
