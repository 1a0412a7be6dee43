"""benchmarks/studies/closed_loop_online.py: a run killed mid-way goes on from its last checkpoint, with its curve,
replay buffer and env-step count; other settings are refused; SAC and DQN read 32 px images through SmallCnn."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from gymnasium import spaces

from benchmarks.studies import closed_loop_online as clon
from g2v_sb3.qtopt import SmallCnn

ROOT = Path(__file__).resolve().parents[1]
TINY = ["--eval-episodes", "2", "--tuning-episodes", "1", "--final-episodes", "3", "--learning-starts", "10",
        "--batch-size", "8", "--eval-every", "20"]


def test_a_killed_run_goes_on_from_its_last_checkpoint(tmp_path: Path) -> None:
    out, results = tmp_path / "runs", tmp_path / "r.json"
    args = [sys.executable, "benchmarks/studies/closed_loop_online.py", "--runs", "dqn", "--steps", "100", *TINY,
            "--out", str(out), "--results", str(results)]
    proc = subprocess.Popen(args, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    progress = out / "dqn" / "progress.json"
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        if progress.is_file() and json.loads(progress.read_text())["curve"][-1]["steps"] >= 20:
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the run ended before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    before = json.loads(progress.read_text())
    done = before["curve"][-1]["steps"]
    assert 20 <= done < 100 and (out / "dqn" / before["checkpoint"] / "model.zip").is_file()
    result = subprocess.run(args, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert f"[dqn] resuming at {done} env steps" in result.stdout
    record = json.loads(results.read_text())["runs"][0]
    steps = [p["steps"] for p in record["curve"]]
    assert steps == list(range(0, 101, 20)) and record["env_steps"] == 100
    assert record["curve"][: len(before["curve"])] == before["curve"]  # the points before the kill, kept as they were
    # The buffer went on from the checkpoint's (what ran after it, up to the kill, is lost): one transition an env
    # step, the step the checkpoint was written at included.
    model = clon.load_model("dqn", out / "dqn" / json.loads(progress.read_text())["checkpoint"],
                            clon.make_env("discrete", "train", clon.parse(["--runs", "dqn"])), clon.parse([]))
    assert model.num_timesteps == 100 and model.replay_buffer.size() == 100
    assert sorted(p.name for p in (out / "dqn").iterdir()) == ["ckpt_00000100", "progress.json", "snapshots", "tb"]
    # Every evaluated model is kept; the one reported is the best on the seen tuning bins, read on 3 held-out bins.
    assert sorted(p.name for p in (out / "dqn" / "snapshots").iterdir()) == [
        f"model_{s:08d}.zip" for s in range(0, 101, 20)]
    assert record["selected"]["steps"] == clon.select(record["curve"])["steps"] > 0
    assert len(record["selected"]["final_3"]["seen"]["outcomes"]) == 3
    with pytest.raises(ValueError, match="lr differ"):
        clon.main(["--runs", "dqn", "--steps", "100", *TINY, "--lr", "1e-3", "--out", str(out),
                   "--results", str(results)])


@pytest.mark.parametrize("space", [
    spaces.Box(0, 255, (3, 32, 32), np.uint8),
    spaces.Dict({"observation": spaces.Box(0, 255, (3, 16, 16), np.uint8),
                 "gripper": spaces.Box(0.0, 1.0, (2,), np.float32)}),
])
def test_small_cnn_reads_small_images_and_puts_the_gripper_state_beside_them(space: spaces.Space) -> None:
    net = SmallCnn(space, features_dim=16)
    batch = {k: torch.as_tensor(np.stack([v.sample() for _ in range(2)])).float() for k, v in space.items()} \
        if isinstance(space, spaces.Dict) else torch.as_tensor(np.stack([space.sample() for _ in range(2)])).float()
    features = net(batch)
    assert features.shape == (2, net.features_dim)
    if isinstance(space, spaces.Dict):
        assert net.features_dim == 18
        torch.testing.assert_close(features[:, 16:], batch["gripper"])  # the state passes as it is


def test_the_reported_snapshot_is_the_best_on_seen_tuning_bins_never_step_0() -> None:
    def point(steps: int, seen: float, novel: float) -> dict:
        return {"steps": steps, "tuning": {"seen": {"success": seen}, "novel": {"success": novel}}}

    curve = [point(0, 0.9, 0.9), point(10, 0.2, 0.9), point(20, 0.4, 0.1), point(30, 0.4, 0.5), point(40, 0.3, 0.8)]
    assert clon.select(curve)["steps"] == 20  # the seen split decides; the earliest of ties; step 0 never
    assert clon.select([{"steps": 10, "result": {}}]) is None


@pytest.mark.parametrize("run", ["qtopt", "sac", "dqn"])
def test_the_rl_zoo_hyperparameter_files_hold_the_settings_the_study_measured(run: str) -> None:
    from g2v_sb3.qtopt import hyperparams

    settings = hyperparams.load(run)
    args = clon.parse(["--runs", run])
    env = clon.make_env(clon.RUNS[run][1], "train", args)
    assert {"control": env.unwrapped.control, "image_size": env.unwrapped.image_size} == hyperparams.ENV_KWARGS[run]
    model = clon.make_model(run, env, args, None)
    assert settings.pop("env_kwargs") == hyperparams.ENV_KWARGS[run]
    assert settings.pop("n_timesteps") == args.steps and settings.pop("policy") == "CnnPolicy"
    assert settings.pop("train_freq") == model.train_freq.frequency == 1
    extractor = {k: v for k, v in model.policy_kwargs.items() if k == "features_extractor_class"}
    assert settings.pop("policy_kwargs", {}) == extractor
    assert {k: getattr(model, k) for k in settings} == settings
    env.close()
    with pytest.raises(ValueError, match="algo 'ppo': expected one of"):
        hyperparams.load("ppo")


def test_an_instance_run_ships_its_chosen_snapshot_as_a_policy_file_that_loads_without_env(tmp_path: Path) -> None:
    from g2v_sb3.qtopt import QTOpt

    out, ship = tmp_path / "runs", tmp_path / "policy.zip"
    payload = clon.main(["--env", "instance", "--runs", "qtopt", "--steps", "40", *TINY, "--out", str(out),
                         "--results", str(tmp_path / "r.json"), "--ship", str(ship), "--read-variant", "arrive"])
    record = payload["runs"][0]
    arrive = record["selected"]["variants"]["arrive"]  # the chosen snapshot on grasp_when_arrived=True, same bins
    assert len(arrive["result"]["novel"]["outcomes"]) == 3 and set(arrive["ceiling"]) >= {"random", "goal"}
    assert record["shipped"] == {"file": "policy.zip", "steps": record["selected"]["steps"]}
    shipped = QTOpt.load(ship)  # no env needed: the relabeling buffer's class is not kept
    snapshot = out / "qtopt" / "snapshots" / f"model_{record['selected']['steps']:08d}.zip"
    env = clon.make_env("continuous", "test", clon.parse(["--env", "instance", "--runs", "qtopt"]))
    chosen = QTOpt.load(snapshot, env=env)
    obs, _ = env.reset(seed=7)
    action = shipped.predict(obs, deterministic=True)[0]
    np.testing.assert_array_equal(action, chosen.predict(obs, deterministic=True)[0])
    assert ship.stat().st_size < 0.7 * snapshot.stat().st_size  # no optimizer moments
    env.close()
