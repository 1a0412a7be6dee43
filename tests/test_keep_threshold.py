"""The keep threshold's calibration on toy sets of cosines and toy collections, computed by hand."""

from __future__ import annotations

import numpy as np
import pytest

from g2v_sb3.instance.keep_threshold import calibrate_threshold, calibration_curve, outcome_pairs, pair_cosines


def test_curve_counts_pairs_at_or_above_each_threshold() -> None:
    same = np.array([0.95, 0.85, 0.75, 0.65, 0.40])
    other = np.array([0.10, 0.30, 0.50, 0.62, 0.72])
    curve = calibration_curve(same, other, np.array([0.5, 0.6, 0.7, 0.8]))
    assert curve.keep_same.tolist() == [0.8, 0.8, 0.6, 0.4]  # 4, 4, 3, 2 of 5
    assert curve.keep_other.tolist() == [0.6, 0.4, 0.2, 0.0]  # 0.50 counts at 0.5: "at or above"
    assert (curve.n_same, curve.n_other) == (5, 5)
    # the lowest threshold keeping at most 20 % of the other pairs is 0.7; at most 0 % needs 0.8
    assert calibrate_threshold(curve, 0.2) == 0.7
    assert calibrate_threshold(curve, 0.0) == 0.8
    assert calibrate_threshold(curve, 1.0) == 0.5


def test_calibration_refuses_what_it_cannot_answer() -> None:
    curve = calibration_curve(np.array([0.9]), np.array([0.95]), np.array([0.5, 0.9]))
    with pytest.raises(ValueError, match="no threshold up to 0.90 keeps at most 0.000"):
        calibrate_threshold(curve, 0.0)
    with pytest.raises(ValueError, match="max_false_keep=1.5"):
        calibrate_threshold(curve, 1.5)
    with pytest.raises(ValueError, match="same: no pair"):
        calibration_curve(np.array([]), np.array([0.1]))
    with pytest.raises(ValueError, match=r"other: expected finite cosines in \[-1, 1\]"):
        calibration_curve(np.array([0.5]), np.array([np.nan]))
    with pytest.raises(ValueError, match="ascending"):
        calibration_curve(np.array([0.5]), np.array([0.1]), np.array([0.7, 0.5]))


def test_pairs_are_same_object_across_bins_and_other_objects_within_a_bin() -> None:
    # grasps: 0 (obj 1, bin a), 1 (obj 2, bin a), 2 (obj 1, bin b), 3 (obj 3, bin b), 4 (false positive, bin b),
    # 5 (obj 2 lifted with obj 3, bin c: two objects, left out)
    ids = np.array([1, 2, 1, 3, -1, 2])
    bins = np.array(["a", "a", "b", "b", "b", "c"])
    held = np.array([[1, -1], [2, -1], [1, -1], [3, -1], [-1, -1], [2, 3]])
    same, other = outcome_pairs(ids, bins, held)
    assert same.tolist() == [[0, 2]]
    assert other.tolist() == [[0, 1], [2, 3]]
    units = np.eye(4)[[0, 1, 0, 2, 3, 1]]
    assert pair_cosines(units, same).tolist() == [1.0]
    assert pair_cosines(units, other).tolist() == [0.0, 0.0]
    with pytest.raises(ValueError, match="0 same-object pairs"):
        outcome_pairs(np.array([1, 2]), np.array(["a", "a"]))
    with pytest.raises(ValueError, match="one row a grasp"):
        outcome_pairs(np.array([1, 2]), np.array(["a"]))
