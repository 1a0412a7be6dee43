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
    assert re.search(r"trained 12 steps in [\d.]+ s \([\d.]+ steps/s, 6 gradient steps\)", stdout), stdout
    evaluation = re.search(r"instance_success ([\d.]+) grasp_success ([\d.]+)", stdout)
    assert evaluation and 0.0 <= float(evaluation.group(1)) <= float(evaluation.group(2)) <= 1.0
