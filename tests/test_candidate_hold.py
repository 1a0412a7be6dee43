"""benchmarks/studies/candidate_hold.py: every ranked candidate tried from the bin made afresh, under both physics."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from benchmarks.studies import candidate_hold


def test_each_rank_is_tried_under_both_physics_and_summarised_from_its_grasps(tmp_path: Path) -> None:
    result = candidate_hold.main(["--bins", "2", "--ranks", "3", "--results", str(tmp_path)])
    rows = result["rows"]
    for name in candidate_hold.PHYSICS:
        mine = [r for r in rows if r["physics"] == name]
        for b in range(2):
            ranks = [r for r in mine if r["bin"] == b]
            # the critic's ranking: best first, so its P(hold) never rises with the rank
            assert [r["rank"] for r in ranks] == list(range(len(ranks))) and 1 <= len(ranks) <= 3
            assert all(a["p_hold"] >= c["p_hold"] for a, c in zip(ranks, ranks[1:], strict=False))
        summary = result["by_physics"][name]
        assert summary["n"] == len(mine)
        assert summary["held"] == pytest.approx(np.mean([r["held"] for r in mine]))
        first = [r["held"] for r in mine if r["rank"] == 0]
        assert summary["held_by_rank"][0] == pytest.approx(np.mean(first))
    group = result["paired"]["1-1"]
    assert group["n"] == 2
    assert group["fast_minus_reference"] == pytest.approx(group["fast"] - group["reference"])
    assert json.loads((tmp_path / "candidate_hold.json").read_text())["grasps"] == len(rows)


def test_bad_counts_are_refused() -> None:
    with pytest.raises(SystemExit):
        candidate_hold.main(["--ranks", "0"])
