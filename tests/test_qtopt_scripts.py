"""The QT-Opt benchmark and example run end to end with tiny budgets (as subprocesses, like a user would)."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import cv2

ROOT = Path(__file__).resolve().parents[1]


def _run(*args: str) -> str:
    out = subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout


def test_learning_curves_benchmark_writes_json_and_plot(tmp_path: Path) -> None:
    _run("benchmarks/learning_curves.py", "--steps", "8", "--eval-every", "4", "--eval-episodes", "1",
         "--random-episodes", "2", "--runs", "qtopt-pose", "--n-objects", "2", "--out", str(tmp_path))
    results = json.loads((tmp_path / "learning_curves.json").read_text())
    run = results["runs"]["qtopt-pose"]
    assert [p["step"] for p in run["curve"]] == [0, 4, 8]
    assert all(0.0 <= p[s] <= 1.0 for p in run["curve"] for s in ("train", "test"))
    assert run["env_steps"] == 8 and run["gradient_steps"] == 6  # learning starts after 8 // 4 = 2 steps
    assert run["env_steps_per_s"] > 0 and run["gradient_steps_per_s"] > 0
    assert set(results["random"]["pose"]) == {"train", "test"}
    image = cv2.imread(str(tmp_path / "learning_curves.png"))
    assert image is not None and image.shape[0] > 300 and (image < 128).any()


def test_qtopt_instance_example_trains_with_the_relabeling_buffer() -> None:
    stdout = _run("examples/qtopt_instance.py", "--tiny")
    # instance_qtopt's 3 gradient steps a grasp once learning starts: (12 - 6) * 3
    assert re.search(r"trained 12 steps in [\d.]+ s \([\d.]+ steps/s, 18 gradient steps\)", stdout), stdout
    evaluation = re.search(r"instance_success ([\d.]+) grasp_success ([\d.]+)", stdout)
    assert evaluation and 0.0 <= float(evaluation.group(1)) <= float(evaluation.group(2)) <= 1.0


def test_the_sb3_door_benchmark_trains_qtopt_and_scores_it_on_table_2s_trials(tmp_path: Path) -> None:
    out = tmp_path / "door.json"
    stdout = _run("benchmarks/sb3_door.py", "--grasps", "16", "--learning-starts", "8", "--gradient-steps", "2",
                  "--trials", "3", "--out", str(out))  # the rest: instance_qtopt's configuration
    run = json.loads(out.read_text())["runs"][0]
    # SB3 trains after each step once learning has started: 16 - 8 steps, 2 gradient steps each
    assert run["grasps"] == 16 and run["updates"] == 2 * (16 - 8)
    assert run["row"] == "benchmarks/results/ablation_cpu10k/row_8u" and run["proposals"] == "critic"
    assert run["call"] == "instance_qtopt" and (run["physics"], run["embedding"]) == ("fast", "mixloc32k_64")
    assert run["critic"] == "goal_match" and run["scene"] == "grasp2vec"
    # the frozen towers through CachedEncoder: 16 updates of 64 tuples drawn from at most 16 stored grasps (each a
    # scene and a goal image), so nearly every image of a batch is one the towers have already seen
    assert run["cache"] and run["cache_hits"] > 10 * run["cache_misses"] > 0
    for name in ("seen", "unseen"):
        cell = run[name]
        assert cell["n"] == 3 and 0.0 <= cell["success"] <= cell["held"] <= 1.0
        tag = "embedding_pl+es_16_critic_g2vscene_goal_match_x2_b64_lr0.001_fast_mixloc32k_64"
        trials = json.loads((tmp_path / "door" / f"trials_{tag}_{name}.json").read_text())
        assert len(trials) == 3 and cell["success"] == sum(t["success"] for t in trials) / 3
        # a success is a held goal, by the simulation's truth
        assert all(t["success"] == bool(set(t["held"]) & set(t["goals"])) for t in trials)
    assert "SB3 door (embedding, pl,es, proposals critic, scene grasp2vec, critic goal_match), seen:" in stdout
