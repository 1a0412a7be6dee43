"""Closed-loop QT-Opt learns from a small offline set (slow: ``pytest -m slow``, ~25 minutes on 2 cores).

6,000 closed-loop episodes of ``g2v/KukaBinGrasp-v0`` (continuous control, automatic descent, 32 px scenes), half of
them by the privileged steering controller, are collected and fitted offline by ``closed_loop_offline.py``
(Bellman targets through the CEM, clipped double Q, Polyak targets: QT-Opt's own ``train``); the greedy policy is
read on the closed-loop ceiling's first 100 held-out bins a split, paired bin by bin with the random policy there
(committed in ``benchmarks/results/closed_loop_ceiling.json``). The fit is
``benchmarks/studies/results/closed_loop_offline_32px.json``'s (26 / 26 % there, on the same episodes); on 1,500
episodes and 4,000 gradient steps the greedy policy read 14 / 10, level with random (7 / 16).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from benchmarks.studies import closed_loop_offline as offline


@pytest.mark.slow
def test_closed_loop_qtopt_beats_random_on_a_small_offline_set(tmp_path: Path) -> None:
    data, out = tmp_path / "episodes", tmp_path / "fit.json"
    offline.main(["collect", "--episodes", "6000", "--image-size", "32", "--workers", "2", "--out", str(data)])
    offline.main(["fit", "--data", str(data), "--episodes", "6000", "--steps", "10000", "--log-every", "1000",
                  "--lr", "5e-4", "--threads", "1", "--eval-episodes", "100", "--out", str(out)])
    row = json.loads(out.read_text())["rows"][0]
    assert row["transitions"] > 6000 and 0.5 == pytest.approx(row["scripted_share"], abs=0.05)
    wins = {split: sum(r["outcomes"]) for split, r in row["result"].items()}
    random = {split: sum(json.loads(out.read_text())["baselines"]["outcomes"]["random"][split][:100])
              for split in wins}
    # Random holds 7 + 16 of these 200 bins; the fitted policy at least 15 more (+7.5 points over both splits).
    assert sum(wins.values()) >= sum(random.values()) + 15, (wins, random)
