"""benchmarks/localise_grasp.py --pairs: rows of earlier runs paired by bin seed, as a hand computation does."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from benchmarks.localise_grasp import main, pairs, parse


def _row(name: str, split: str, trials: list[list[int]], offset: int = 0) -> dict:
    return {"config": {"name": name, "split": split, "seed_offset": offset}, "trials": trials}


def test_rows_of_two_files_pair_on_their_seeds_by_hand(tmp_path: Path) -> None:
    # trials are [seed, success, wrong_kept, attempts]; seed 4 is the new row's alone and is left out
    new = [_row("new", "train", [[1, 1, 0, 1], [2, 1, 0, 2], [3, 0, 0, 5], [4, 1, 0, 1]]),
           _row("new", "test", [[1, 1, 0, 1], [2, 0, 1, 1]])]
    old = [_row("old", "train", [[1, 0, 0, 5], [2, 1, 0, 1], [3, 0, 0, 5]]),
           _row("old", "test", [[1, 1, 0, 2], [2, 1, 0, 1]]),
           _row("old", "train", [[1, 1, 0, 1], [2, 1, 0, 1]], offset=50000)]
    (tmp_path / "a.json").write_text(json.dumps({"results": new}))
    (tmp_path / "b.json").write_text(json.dumps({"results": old}))
    files = [str(tmp_path / "a.json"), str(tmp_path / "b.json")]
    got = pairs(files, "new", ["old"])["old"]
    # seen success: differences 1, 0, 0 -> mean 1/3, sd sqrt(1/3), se 1/3 (in points: 33.33 +- 33.33)
    assert got["seen"]["success"] == [33.33, 33.33, 3]
    # seen first grasp: new 1, 0, 0 against old 0, 1, 0 -> differences 1, -1, 0: mean 0, sd 1, se 1/sqrt(3)
    assert got["seen"]["first_grasp"] == [0.0, 57.74, 3]
    # novel success 1 - 1, 0 - 1 -> mean -1/2, sd sqrt(1/2), se 1/2; first grasp 1 - 0, 0 - 1 -> 0, se 1
    assert got["novel"]["success"] == [-50.0, 50.0, 2] and got["novel"]["first_grasp"] == [0.0, 100.0, 2]
    out = tmp_path / "pairs.json"
    report = main(parse(["--pairs", *files, "--row", "new", "--against", "old", "--out", str(out)]))
    assert json.loads(out.read_text())["against"] == report["against"] == {"old": got}
    with pytest.raises(ValueError, match="row 'new' \\(train, seed offset 50000\\) is in none of"):
        pairs(files, "new", ["old"], seed_offset=50000)
    with pytest.raises(SystemExit):  # a row of no file: said before anything else
        parse(["--pairs", *files, "--row", "nosuch", "--against", "old"])
    with pytest.raises(SystemExit):  # the three flags go together
        parse(["--pairs", *files, "--row", "new"])
    assert parse(["--pairs", *files, "--row", "new", "--against", "old"]).out is None  # printed only
