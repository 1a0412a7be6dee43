"""Examples, benchmarks and the demo run end to end with tiny budgets (as subprocesses, like a user would)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _run(*args: str) -> str:
    out = subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout


def test_example_grasp_rollouts_runs_and_scripted_beats_random() -> None:
    stdout = _run("examples/grasp_rollouts.py", "--episodes", "6")
    lines = [line for line in stdout.splitlines() if "success" in line]
    rate = {tuple(line.split()[:2]): float(line.split()[-1]) for line in lines}
    assert rate[("g2v/KukaBinGrasp-v0", "scripted")] > rate[("g2v/KukaBinGrasp-v0", "random")]


def test_throughput_benchmark_writes_its_figures(tmp_path: Path) -> None:
    out = tmp_path / "throughput.json"
    _run("benchmarks/throughput.py", "--seconds", "2", "--sizes", "32", "--n-scripted", "2", "--n-paired", "4",
         "--out", str(out))
    result = json.loads(out.read_text())
    ratio = result["ratio_ours_over_baseline"]["32"]["episodes_per_s"]
    assert ratio > 0 and len(result["measurements"]) == 3
    paired = result["early_stop_of_the_lift"]
    assert paired["grasps"] == 4 and paired["outcomes_that_differ"] == 0


def test_demo_writes_its_picture(tmp_path: Path) -> None:
    _run("-m", "g2v_envs.demo", "--out", str(tmp_path), "--episodes", "2", "--image-size", "32")
    assert (tmp_path / "demo.png").stat().st_size > 1000
    rates = json.loads((tmp_path / "demo.json").read_text())
    assert set(rates) == {"train_instance_success", "train_grasp_success", "test_instance_success",
                          "test_grasp_success"}
