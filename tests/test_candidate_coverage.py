"""benchmarks/studies/candidate_coverage.py: the share of a bin's objects the grasp critic's candidates reach."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from benchmarks.studies import candidate_coverage


def test_the_shares_count_objects_under_the_candidates_on_evaluation_bins(tmp_path: Path) -> None:
    one = candidate_coverage.main(["--bins", "3", "--first", "1", "--results", str(tmp_path)])
    bins = one["per_bin"]
    assert len(bins) == one["bins"] >= 2
    for b in bins:
        # the first candidate lies on one object or on the tray; all of them reach at most every object
        assert b["reached_first"] in (0, 1) and b["reached_first"] <= b["reached_all"] <= b["objects"]
        assert 1 <= b["candidates"]
    assert one["objects_reached_first"] == pytest.approx(sum(b["reached_first"] / b["objects"] for b in bins)
                                                         / len(bins))
    assert one["candidates_min"] <= one["candidates_median"] <= one["candidates_max"]
    written = json.loads((tmp_path / "candidate_coverage.json").read_text())
    assert written["per_bin"] == bins
    # with more first candidates than any bin has, "the first n" are all of them: the same bins, the same counts
    every = candidate_coverage.main(["--bins", "3", "--first", str(one["candidates_max"]), "--results",
                                     str(tmp_path)])
    assert [b["reached_all"] for b in every["per_bin"]] == [b["reached_all"] for b in bins]
    assert every["objects_reached_first"] == pytest.approx(every["objects_reached_all"])


def test_bad_counts_are_refused() -> None:
    with pytest.raises(SystemExit):
        candidate_coverage.main(["--bins", "0"])
