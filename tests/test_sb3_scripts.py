"""The SB3-side examples and benchmarks run end to end with tiny budgets (as subprocesses, like a user would)."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _run(*args: str) -> str:
    out = subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout


def test_example_dqn_relabeling_trains_stock_dqn_with_the_buffer() -> None:
    stdout = _run("examples/dqn_relabeling.py", "--tiny", "--schemes", "pl,aux,es")
    buffer = re.search(r"buffer (\d+) transitions, (\d+) bytes/transition, sampled labels commanded=(\d+) "
                       r"posthoc=(\d+) auxiliary=(\d+)", stdout)
    assert buffer, stdout
    n, per_transition, *labels = map(int, buffer.groups())
    assert n == 48 and sum(labels) == 256
    # stock SB3 stores 6 images of 48 x 48 x 3 per transition; this buffer keeps each distinct image once
    assert per_transition < 6 * 48 * 48 * 3 / 2
    evaluation = re.search(r"instance_success ([\d.]+) grasp_success ([\d.]+)", stdout)
    assert evaluation and 0.0 <= float(evaluation.group(1)) <= float(evaluation.group(2)) <= 1.0


def test_example_reward_wrapper_scores_grasps_in_a_plain_loop() -> None:
    stdout = _run("examples/reward_wrapper.py", "--episodes", "4", "--n-objects", "2")
    episodes = re.findall(r"grasp_success (\d) oracle (\d) reward ([\d.]+)", stdout)
    assert len(episodes) == 4
    for held, oracle, reward in episodes:
        assert int(oracle) <= int(held)
        if held == "0":
            assert float(reward) == 0.0
        else:
            assert 0.0 <= float(reward) <= 1.0
    summary = dict(re.findall(r"(\w+)=([\d.na]+)", stdout.splitlines()[-1]))
    holds = int(float(summary["holds"]))
    assert holds == sum(int(h) for h, _, _ in episodes)
    # each held episode's goal is embedded once; the all-pairs rescoring finds all of them cached
    assert int(float(summary["cache_misses"])) == holds and int(float(summary["cache_hits"])) == holds ** 2


def test_buffer_memory_benchmark_writes_its_figures(tmp_path: Path) -> None:
    out = tmp_path / "buffer_memory.json"
    _run("benchmarks/buffer_memory.py", "--episodes", "2", "--transitions", "64", "--image-size", "36",
         "--controls", "discrete", "--out", str(out))
    row = json.loads(out.read_text())["results"][0]
    assert row["stock_her_bytes_per_transition"] > 6 * 36 * 36 * 3  # six images a transition, and bookkeeping
    assert row["ours_live_bytes_per_transition"] < row["stock_her_bytes_per_transition"] / 2
