"""benchmarks/shipped_policies.py: a shipped policy scored on a rerun row's trials, paired, kept and read back."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from benchmarks import shipped_policies


def test_a_shipped_policy_runs_the_rows_trials_and_pairs_with_them(tmp_path: Path) -> None:
    out = tmp_path / "shipped.json"
    row = shipped_policies.RESULTS / "ablation_cpu10k" / "row_8u"
    entry = shipped_policies.main(["--names", "row8_10k", "--trials", "3", "--out", str(out)])["row8_10k"]
    assert entry["physics"] == "fast" and entry["embedding"] == "paper44_64"  # made under the first table's
    for name in ("seen", "unseen"):
        trials = json.loads((tmp_path / "shipped" / "ablation_cpu10k_row_8u_row8_10k" / f"trials_{name}.json")
                            .read_text())
        own = json.loads((row / f"trials_{name}.json").read_text())[:3]
        # the same bins and goals as the row's first trials; a success is a hold of the goal
        assert [(t["bin_seed"], t["goals"]) for t in trials] == [(t["bin_seed"], t["goals"]) for t in own]
        assert all(t["success"] == bool(set(t["held"]) & set(t["goals"])) for t in trials)
        assert entry[name]["n_paired"] == 3 and entry[name]["trials"] == "evaluated"
        assert entry[name]["success"] == pytest.approx(sum(t["success"] for t in trials) / 3)
    again = shipped_policies.main(["--names", "row8_10k", "--trials", "3", "--out", str(out)])["row8_10k"]
    assert again["seen"]["trials"] == "cached" and again["seen"]["success"] == entry["seen"]["success"]
    assert len(json.loads(out.read_text())["runs"]) == 1


def test_unknown_names_are_refused() -> None:
    with pytest.raises(SystemExit):
        shipped_policies.main(["--names", "row9"])
