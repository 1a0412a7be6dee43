"""Examples, benchmarks and the demo run end to end with tiny budgets (as subprocesses, like a user would)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from g2v_sb3.representation.embedding import PRETRAINED_PATH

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


def test_localise_grasp_benchmark_writes_json_and_markdown(tmp_path: Path) -> None:
    out = tmp_path / "localise_grasp.json"
    shipped = f"g2v_sb3/weights/{PRETRAINED_PATH.name}"  # the default 64 px weights, as a file
    _run("benchmarks/localise_grasp.py", "--trials", "2", "--sizes", "64", "--planner-trials", "0",
         "--ablation-trials", "0", "--curve-trials", "1", "--thresholds", "0.9", "--composite-trials", "1",
         "--depth-trials", "1", "--cosine-trials", "1", "--workers", "1", "--out", str(out),
         "--candidate", f"same={shipped}", "--candidate-planner", "critic")
    result = json.loads(out.read_text())
    rows = {(r["config"]["name"], r["config"]["split"]): r for r in result["results"]}
    assert set(rows) == {(n, s) for n in ("default_64px", "same", "depth_planner_64px", "threshold_0.90_64px",
                                          "cosine_check_64px", "composite_64px") for s in ("train", "test")}
    assert rows["default_64px", "train"]["config"]["planner"] == "critic"  # LocalisingGrasper's default
    assert rows["depth_planner_64px", "train"]["config"]["planner"] == "depth"
    for split in ("train", "test"):  # the shipped weights loaded from their file, as the main row: the same trials
        assert rows["same", split]["trials"] == rows["default_64px", split]["trials"]
    for r in rows.values():
        assert 0.0 <= r["wrong_kept"] <= 1.0 - r["success"] + 1e-9 and 1.0 <= r["attempts"] <= 5.0
        assert r["success_1_attempt"] <= r["success"]
    table = out.with_suffix(".md").read_text()
    assert "| default_64px | 2 / 2 |" in table and "80.8 / 62.9" in table and "51.9 / 42.9" in table
    # a candidate paired against the reference rows of that run, read from its file instead of run again
    again = tmp_path / "again.json"
    _run("benchmarks/localise_grasp.py", "--trials", "2", "--sizes", "--reference", str(out), "--planner-trials", "0",
         "--ablation-trials", "0", "--curve-trials", "0", "--composite-trials", "0", "--depth-trials", "0",
         "--cosine-trials", "0", "--workers", "1", "--out", str(again), "--candidate-threshold", "0.5",
         "--candidate", f"same={shipped}@0.7",
         f"self_check={shipped},{shipped}@0.7",
         "--candidate-planner", "critic", "--candidate-keep-check", "cosine")
    rerun = {(r["config"]["name"], r["config"]["split"]): r for r in json.loads(again.read_text())["results"]}
    assert set(rerun) == {(n, s) for n in ("default_64px", "same", "self_check") for s in ("train", "test")}
    for split in ("train", "test"):  # a keep check by a second copy of the same weights: the same trials
        assert rerun["self_check", split]["config"]["check_model"].endswith(PRETRAINED_PATH.name)
        assert rerun["self_check", split]["trials"] == rerun["same", split]["trials"]
    for split in ("train", "test"):
        assert rerun["default_64px", split]["copied_from"] == str(out) and "copied_from" not in rerun["same", split]
        assert rerun["same", split]["config"]["threshold"] == 0.7  # its own threshold wins over the default
        assert rerun["same", split]["config"]["keep_check"] == "cosine"  # the paper's check at 0.7, as that row's
        assert rerun["same", split]["trials"][:1] == rows["cosine_check_64px", split]["trials"]  # its one trial
    assert "| same | 2 / 2 |" in again.with_suffix(".md").read_text()


def test_instance_demo_writes_its_picture_and_animation(tmp_path: Path) -> None:
    import cv2
    from PIL import Image

    stdout = _run("-m", "g2v_sb3.instance.demo", "--out", str(tmp_path), "--trials", "2", "--seed", "7")
    assert "instance grasping by localisation" in stdout
    picture = cv2.imread(str(tmp_path / "instance_grasping.png"))
    assert picture is not None and picture.shape[0] > 2 * 192  # a legend and a row a trial
    with Image.open(tmp_path / "instance_grasping.gif") as gif:
        assert gif.n_frames > 20 and gif.size == (3 * 192, 192)
    figures = json.loads((tmp_path / "instance_grasping.json").read_text())
    assert figures["n_trials"] == 2 and figures["replay_identical"]
