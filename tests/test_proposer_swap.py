"""benchmarks/proposer_swap.py: the pairing by hand, and the row's trials it pairs with."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from benchmarks.proposer_swap import paired, pairs_enough

ROOT = Path(__file__).resolve().parents[1]


def trial(seed: int, goal: int, held: list[int], success: bool) -> dict:
    return {"bin_seed": seed, "goals": [goal], "held": held, "success": success}


def test_paired_differences_by_hand_and_other_trials_refused() -> None:
    old = [trial(1, 3, [], False), trial(1, 4, [4], True), trial(2, 5, [6], False), trial(2, 6, [], False)]
    new = [trial(1, 3, [3], True), trial(1, 4, [4], True), trial(2, 5, [5], True), trial(2, 6, [7], False)]
    out = paired(new, old)
    # differences 1, 0, 1, 0: mean 0.5, sample std sqrt(1/3), s.e. sqrt(1/3) / 2
    assert out["success"] == 0.75 and out["row_success"] == 0.25 and out["difference"] == 0.5
    assert out["difference_se"] == pytest.approx((1 / 3) ** 0.5 / 2)
    assert out["held"] == 1.0 and out["row_held"] == 0.5 and out["n"] == out["n_paired"] == 4
    # trials pair by bin and goal, not by position: the order does not matter
    assert paired(new[::-1], old)["difference"] == 0.5
    # a trial one policy skipped (its goal knocked out of the tray) goes unpaired: differences 1, 1, 0 over 3
    skipped = paired([new[0], new[2], new[3]], old)
    assert skipped["n_paired"] == 3 and skipped["difference"] == pytest.approx(2 / 3)
    assert skipped["success"] == pytest.approx(2 / 3) and skipped["row_success"] == 0.25
    # 3 of 4 pair: short of the 80 % that lets a row's cached trials stand; other bins pair not at all
    assert pairs_enough(new, old) and not pairs_enough(new[:3], old)
    other = [trial(7, 3, [], False), trial(8, 3, [], False)]
    assert not pairs_enough(other, old)
    with pytest.raises(ValueError, match="paired trials"):
        paired(other, old)


def test_row_trials_are_the_rows_own_where_they_pair_else_its_checkpoint_evaluated_now(tmp_path: Path) -> None:
    import shutil

    from benchmarks.proposer_swap import row_trials

    cached = ROOT / "benchmarks" / "results" / "ablation_cpu" / "row_8"
    config = json.loads((cached / "result.json").read_text())["config"]
    config.pop("row", None)
    new = json.loads((cached / "trials_seen.json").read_text())[:2]  # the bins and goals of today's evaluation
    own, source = row_trials(cached, config, "seen", new)
    assert source == "cached" and own == new
    # A row whose cached trials are an earlier version's bins: its checkpoint evaluated on today's (deterministic)
    row = tmp_path / "row_8"
    row.mkdir()
    shutil.copy(cached / "best.pt", row / "best.pt")
    stale = [{**t, "bin_seed": t["bin_seed"] + 1} for t in new]
    (row / "trials_seen.json").write_text(json.dumps(stale))
    cache = tmp_path / "row_trials_seen.json"
    own, source = row_trials(row, config, "seen", new, cache)
    assert source.startswith("re-evaluated") and own == new and json.loads(cache.read_text()) == new
    (row / "best.pt").unlink()  # kept: read back, not evaluated again
    assert row_trials(row, config, "seen", new, cache) == (new, source)
