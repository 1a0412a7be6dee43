"""Issue 48's probes of the learning side, as a careless or unlucky user meets them: each bad input or broken file
gets an error naming the file, setting or value and what was expected, and the files on disk stay as they were.

Real parts throughout: a real tiny collection and training run, real Algorithm 1 loops (tiny budgets), a real NaN
goal on the shipped embedding.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import cv2
import gymnasium as gym
import numpy as np
import pytest
import torch

import g2v_envs  # noqa: F401
from g2v_envs.collect import CollectConfig, collect
from g2v_sb3.instance.algorithm1 import LoopConfig, run_loop
from g2v_sb3.instance.algorithm1.learner import Diverged
from g2v_sb3.instance.algorithm1.pool import CollectorDied
from g2v_sb3.instance.critic import InstanceGraspPolicy
from g2v_sb3.instance.localise import LocalisingGrasper
from g2v_sb3.representation import evaluate as evaluate_cli
from g2v_sb3.representation import train as train_cli
from g2v_sb3.representation.embedding import Grasp2Vec
from g2v_sb3.representation.train import TrainConfig, train
from g2v_sb3.reward.labels import LabelScheme
from g2v_sb3.reward.relabel import GoalRelabelingReplayBuffer
from g2v_sb3.reward.rewards import Grasp2VecReward
from g2v_sb3.runfiles import FolderBusy, FolderLock, RunFileError

torch.set_num_threads(1)


def _hashes(folder: Path) -> dict[str, str]:
    """Each file under ``folder`` (by relative path) and the SHA-256 of its bytes."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def _cli(main: object, argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    """Run a console entry point in this process; returns its exit status and what it wrote to stderr."""
    with pytest.raises(SystemExit) as e:
        main(argv)  # type: ignore[operator]
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return int(e.value.code or 0), err


# -- g2v-train-embedding: no overwriting progress, no resume that mixes runs ----------------------------------
@pytest.fixture(scope="module")
def triplets(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("triplets")
    collect(out, CollectConfig(n_grasps=8, seed=3, image_size=32, n_objects=4, grasps_per_bin=4),
            show_progress=False)
    return out


def _config(data: Path, out: Path, **kw: object) -> TrainConfig:
    settings: dict[str, object] = {"steps": 2, "batch_size": 4, "val_fraction": 0.0, "val_every": 0,
                                   "checkpoint_every": 1, "threads": 1, "progress": False, **kw}
    return TrainConfig(data=(str(data),), out=str(out), **settings)  # type: ignore[arg-type]


def test_a_rerun_without_resume_refuses_to_overwrite_the_earlier_runs_files(triplets: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    train(_config(triplets, run / "m.pt"))
    before = _hashes(run)
    assert {"m.pt", "m.pt.resume.pt", "m.pt.json"} <= set(before)
    with pytest.raises(RunFileError, match=r"m\.pt\.resume\.pt.*already exist.*--resume.*--overwrite"):
        train(_config(triplets, run / "m.pt"))
    assert _hashes(run) == before  # nothing written
    step = torch.load(run / "m.pt.resume.pt", weights_only=False)["step"]
    assert step == 2
    train(_config(triplets, run / "m.pt", steps=1), overwrite=True)  # told to: it starts again
    assert torch.load(run / "m.pt.resume.pt", weights_only=False)["step"] == 1


def test_a_resume_with_other_settings_is_refused_listing_every_difference(triplets: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    train(_config(triplets, run / "m.pt", steps=1))
    before = _hashes(run)
    with pytest.raises(RunFileError) as e:
        train(_config(triplets, run / "m.pt", lr=1e-3, seed=7), resume=True)
    message = str(e.value)
    assert "m.pt.resume.pt was made with other settings" in message
    assert "lr: saved 0.0001, requested 0.001" in message and "seed: saved 0, requested 7" in message
    other = tmp_path / "other"
    other.mkdir()
    with pytest.raises(RunFileError, match=r"data: saved \[.*triplets.*\], requested \[.*other"):
        train(TrainConfig(**{**_config(triplets, run / "m.pt").__dict__, "data": (str(other),)}), resume=True)
    assert _hashes(run) == before
    # What a resume may change (when it stops, how it is watched) is not a difference: it goes on to step 2.
    resumed = train(_config(triplets, run / "m.pt", steps=2, checkpoint_every=5), resume=True)
    assert resumed.summary["steps"] == 2


def test_train_cli_refuses_bad_threads_and_a_folder_as_out_before_reading_any_data(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    status, err = _cli(train_cli.cli, ["--data", str(tmp_path / "none"), "--out", str(tmp_path / "m.pt"),
                                       "--threads", "-1"], capsys)
    assert status == 2 and "threads=-1: expected an integer >= 0" in err
    # --data names no collection: the error about --out shows it is checked before any data is read
    status, err = _cli(train_cli.cli, ["--data", str(tmp_path / "none"), "--out", str(tmp_path), "--no-progress"],
                       capsys)
    assert status == 2 and f"out={str(tmp_path)!r}: expected the path of a model file" in err
    status, err = _cli(train_cli.cli, ["--data", str(tmp_path / "none"), "--out", str(tmp_path / "m.pt"), "--lr",
                                       "nan"], capsys)
    assert status == 2 and "lr=nan: expected a finite number" in err
    (tmp_path / "file").write_text("")
    status, err = _cli(train_cli.cli, ["--data", str(tmp_path / "none"), "--out", str(tmp_path / "file" / "m.pt")],
                       capsys)
    assert status == 2 and f"{tmp_path / 'file'} is a file, not a folder" in err


def test_train_cli_names_the_checkpoint_it_will_not_overwrite(triplets: Path, tmp_path: Path,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    args = ["--data", str(triplets), "--out", str(tmp_path / "m.pt"), "--steps", "1", "--batch-size", "4",
            "--val-fraction", "0", "--threads", "1", "--no-progress"]
    train_cli.cli(args)
    capsys.readouterr()
    before = _hashes(tmp_path)
    status, err = _cli(train_cli.cli, args, capsys)
    assert status == 2 and f"{tmp_path / 'm.pt'}" in err and "--overwrite" in err
    status, err = _cli(train_cli.cli, [*args, "--resume", "--seed", "3"], capsys)
    assert status == 2 and "seed: saved 0, requested 3" in err
    assert _hashes(tmp_path) == before


def test_a_truncated_resume_checkpoint_is_named(triplets: Path, tmp_path: Path) -> None:
    train(_config(triplets, tmp_path / "m.pt", steps=1))
    path = tmp_path / "m.pt.resume.pt"
    path.write_bytes(path.read_bytes()[:1000])
    before = _hashes(tmp_path)
    with pytest.raises(RunFileError, match=rf"{path}: cannot read the resume checkpoint \(--resume\).*truncated"):
        train(_config(triplets, tmp_path / "m.pt", steps=2), resume=True)
    with pytest.raises(ValueError, match="--resume and --overwrite: expected one of them"):
        train(_config(triplets, tmp_path / "m.pt", steps=2), resume=True, overwrite=True)
    assert _hashes(tmp_path) == before


@pytest.mark.parametrize("n", ["0", "-1"])
def test_eval_cli_refuses_a_max_triplets_below_one(n: str, tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    status, err = _cli(evaluate_cli.cli, ["--model", "pretrained", "--data", str(tmp_path), "--max-triplets", n],
                       capsys)
    assert status == 2 and f"--max-triplets={n}: expected an integer >= 1" in err


# -- Algorithm 1: every setting checked, a diverged critic stops the run, one process a folder, named files ----

#: A loop of one or two one-bin chunks (as tests/test_algorithm1.py's), a batch small enough to train on its grasps.
TINY = {"bins": 1, "bins_per_chunk": 1, "goal_tries": 4, "n_goals": 3, "instance_grasps": 3, "steps_per_grasp": 1.0,
        "batch_size": 2, "validate_every": 1, "val_trials": 2, "eval_trials": 2, "goals_per_eval_bin": 2,
        "cem": (16, 4, 2), "conditioning": "embedding", "labels": LabelScheme(pl=True, es=True)}
NAN, INF = float("nan"), float("inf")


@pytest.mark.parametrize(("setting", "value", "expected"), [
    ("lr", INF, "lr=inf: expected a finite number"),
    ("lr", NAN, "lr=nan: expected a finite number"),
    ("refit_lr", -INF, "refit_lr=-inf: expected a finite number"),
    ("steps_per_grasp", NAN, "steps_per_grasp=nan: expected a finite number"),
    ("explore_final", NAN, "explore_final=nan: expected a probability in [0, 1]"),
    ("cem", (64, 6), "cem=(64, 6): expected (samples, elites, iterations)"),
    ("cem", "64,6,3", "cem='64,6,3': expected (samples, elites, iterations)"),
    ("cem", (64, 100, 3), "cem=(64, 100, 3): n_elites=100: expected an integer in [2, n_samples=64]"),
    ("n_proposals", 0, "n_proposals=0: expected an integer >= 1"),
    ("seed", "a", "seed='a': expected an integer >= 0"),
    ("seed", -1, "seed=-1: expected an integer >= 0"),
    ("image_size", 64.0, "image_size=64.0: expected an integer >= 1"),
    ("selection", "best", "selection='best': expected one of ('cem', 'proposals')"),
    ("ae_steps", 0, "ae_steps=0: expected an integer >= 1"),
])
def test_loop_config_names_every_bad_setting(setting: str, value: object, expected: str) -> None:
    with pytest.raises(ValueError) as e:
        LoopConfig(**{setting: value})  # type: ignore[arg-type]
    assert str(e.value).startswith(expected)


def test_a_saved_configs_cem_list_still_reads_as_its_tuple() -> None:
    config = LoopConfig(cem=(16, 4, 2))
    assert LoopConfig.from_dict(config.to_dict()) == config and LoopConfig(cem=[16, 4, 2]).cem == (16, 4, 2)  # type: ignore[arg-type]


@pytest.mark.parametrize("rate", [1e36, 1e38])  # NaN weights; a step size beyond float32 (Adam's lr / 0.1)
def test_a_diverged_critic_stops_the_run_and_keeps_its_last_good_state(rate: float, tmp_path: Path) -> None:
    """Chunk 1 learns at a sane rate and is validated (best.pt, state.pt); chunk 2's refit runs at ``rate`` and
    diverges: the run stops naming the rate, and the files of chunk 1 are left as they were."""
    out = tmp_path / "run"
    config = LoopConfig(**{**TINY, "bins": 2}, refit_steps=5, refit_lr=rate)
    run_loop(config, out, workers=0, stop_after_chunks=1, log=None)
    kept = {k: v for k, v in _hashes(out).items() if k in ("state.pt", "best.pt")}
    assert set(kept) == {"state.pt", "best.pt"}
    with pytest.raises(Diverged) as e:
        run_loop(config, out, workers=0, log=None)
    message = str(e.value)
    assert "chunk 2 of 2" in message and f"refit_lr={rate}" in message and "the run diverged" in message
    assert f"{out / 'state.pt'} keeps the state after chunk 1" in message
    assert {k: v for k, v in _hashes(out).items() if k in kept} == kept
    assert not (out / "result.json").exists()


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[BaseException]]:
    """A tiny run to its end, its log trying a second run_loop on its folder while it holds it."""
    out = tmp_path_factory.mktemp("loop") / "run"
    config = LoopConfig(**TINY)
    refused: list[BaseException] = []

    def log(line: str) -> None:
        try:
            run_loop(config, out, workers=0, log=None)
        except FolderBusy as e:
            refused.append(e)

    run_loop(config, out, workers=0, log=log)
    return out, refused


def test_a_second_run_loop_on_a_folder_in_use_is_refused(finished_run: tuple[Path, list[BaseException]]) -> None:
    out, refused = finished_run
    assert refused, "the second run_loop was not refused"
    assert all(f"{out}: another run_loop is writing this folder (process " in str(e) for e in refused)
    assert (out / "result.json").exists()  # the first went on to its end
    assert run_loop(LoopConfig(**TINY), out, workers=0, log=None) == json.loads((out / "result.json").read_text())


@pytest.mark.parametrize(("name", "expected"), [("state.pt", "cannot read the run's state"),
                                                ("chunks/chunk_0000.pt", "cannot read the chunk 0's grasps"),
                                                ("best.pt", "cannot read the run's best critic"),
                                                ("config.json", "cannot read the run's settings")])
def test_a_damaged_file_of_a_run_is_named(finished_run: tuple[Path, list[BaseException]], name: str,
                                          expected: str) -> None:
    out, _ = finished_run
    result = (out / "result.json").read_bytes()
    (out / "result.json").unlink()  # the run killed as it evaluated: the rerun reads all its files again
    path = out / name
    good = path.read_bytes()
    try:
        path.write_bytes(good[: len(good) // 2] if name.endswith(".pt") else b"{not json")
        before = _hashes(out)
        with pytest.raises(RunFileError) as e:
            run_loop(LoopConfig(**TINY), out, workers=0, log=None)
        assert str(e.value).startswith(f"{path}: {expected}")
        assert _hashes(out) == before
    finally:
        path.write_bytes(good)
        (out / "result.json").write_bytes(result)


def test_a_config_json_of_other_settings_is_named_with_every_difference(tmp_path: Path) -> None:
    (tmp_path / "config.json").write_text(json.dumps([1, 2]))
    with pytest.raises(RunFileError, match=r"config\.json: not the settings of an Algorithm 1 run"):
        run_loop(LoopConfig(**TINY), tmp_path, workers=0, log=None)
    (tmp_path / "config.json").write_text(json.dumps(LoopConfig(**TINY, seed=3, lr=1e-2).to_dict()))
    with pytest.raises(RunFileError, match=r"other settings \(lr=0\.01, not 0\.001; seed=3, not 0\)"):
        run_loop(LoopConfig(**TINY), tmp_path, workers=0, log=None)


def test_run_loop_at_a_scripts_top_level_says_to_guard_it(tmp_path: Path) -> None:
    script = tmp_path / "unguarded.py"
    script.write_text("import sys\nfrom g2v_sb3.instance.algorithm1 import LoopConfig, run_loop\n"
                      "from g2v_sb3.reward.labels import LabelScheme\n"
                      f"run_loop(LoopConfig(**{ {k: v for k, v in TINY.items() if k != 'labels'} !r}, "
                      "labels=LabelScheme(pl=True, es=True)), sys.argv[1], workers=1, log=None)\n")
    done = subprocess.run([sys.executable, str(script), str(tmp_path / "run")], capture_output=True, text=True,
                          timeout=600, cwd=tmp_path)
    assert done.returncode != 0
    assert CollectorDied.__name__ in done.stderr and 'put that call under `if __name__ == "__main__":`' in done.stderr
    # the collector's own run_loop, a second process on the folder, was refused by the first's lock
    assert f"{tmp_path / 'run'}: another run_loop is writing this folder" in done.stderr


def test_a_killed_holder_leaves_no_stale_lock(tmp_path: Path) -> None:
    """The lock is the kernel's: a process SIGKILLed while it holds a folder frees it (a rerun resumes at once)."""
    code = ("import os, signal, sys\nfrom g2v_sb3.runfiles import FolderLock\n"
            "FolderLock(sys.argv[1], 'run_loop').acquire()\nos.kill(os.getpid(), signal.SIGKILL)\n")
    done = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True, timeout=120)
    assert done.returncode == -9 and (tmp_path / ".lock").exists()
    with FolderLock(tmp_path, "run_loop"):
        with pytest.raises(FolderBusy, match=f"process {os.getpid()}"):  # held again, by this process
            FolderLock(tmp_path, "run_loop").acquire()


# -- instance grasping: goals it cannot use are refused, naming what it expected ------------------------------
@pytest.fixture(scope="module")
def instance_env() -> Any:
    env = gym.make("g2v/KukaInstanceGrasp-v0", control="pose", depth=True, n_objects=3)
    obs, info = env.reset(seed=0)
    yield env, obs, info
    env.close()


@pytest.fixture(scope="module")
def g2v() -> Grasp2Vec:
    return Grasp2Vec.pretrained()


def test_the_localising_grasper_refuses_goals_it_cannot_use(instance_env: Any, g2v: Grasp2Vec) -> None:
    env, obs, info = instance_env
    grasper = LocalisingGrasper(g2v, planner="depth")
    width = g2v.embedding_dim
    with pytest.raises(ValueError, match=f"goal vector of width {width} holds nan: expected finite numbers"):
        grasper.run(env, obs, info, goal=np.full(width, np.nan))
    with pytest.raises(ValueError, match=rf"goal vector of shape \(64,\): expected width {width}"):
        grasper.run(env, obs, info, goal=np.ones(64))
    small = cv2.resize(obs["desired_goal"], (32, 32), interpolation=cv2.INTER_AREA)
    with pytest.raises(ValueError, match=r"goal image of shape \(32, 32, 3\): expected \(64, 64, 3\)"):
        grasper.run(env, obs, info, goal_images=small)
    with pytest.raises(ValueError, match=r"goal image of shape \(32, 32, 3\)"):
        grasper.run(env, {**obs, "desired_goal": small}, info)
    with pytest.raises(ValueError, match=f"goal vector of width {width} holds inf"):
        grasper.heatmap(obs["observation"], np.full(width, np.inf))


def test_the_localising_grasper_refuses_no_model_and_an_env_without_goals(g2v: Grasp2Vec) -> None:
    with pytest.raises(ValueError, match=r"model=None: expected a Grasp2Vec model"):
        LocalisingGrasper(None)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"check_model='x': expected a Grasp2Vec model"):
        LocalisingGrasper(g2v, check_model="x")  # type: ignore[arg-type]
    env = gym.make("g2v/KukaBinGrasp-v0", control="pose", depth=True, n_objects=2)
    try:
        obs, info = env.reset(seed=0)
        with pytest.raises(ValueError, match="without a desired_goal: expected a goal-conditioned env"):
            LocalisingGrasper(g2v, planner="depth").run(env, obs, info)  # type: ignore[arg-type]
    finally:
        env.close()


def test_the_instance_policy_refuses_goals_it_cannot_use(instance_env: Any) -> None:
    env, obs, info = instance_env
    policy = InstanceGraspPolicy.pretrained()
    width = policy.critic.feature_dim
    with pytest.raises(ValueError, match=f"goal vector of width {width} holds nan"):
        policy.grasp(env, obs, info, goal_vector=np.full(width, np.nan))
    with pytest.raises(ValueError, match=rf"goal vector of shape \(1, 3\): expected width {width}"):
        policy.grasp(env, obs, info, goal_vector=np.ones(3))
    small = {**obs, "desired_goal": obs["desired_goal"][::2, ::2]}
    with pytest.raises(ValueError, match=r"goal image of shape \(1, 32, 32, 3\): expected \(64, 64, 3\)"):
        policy.grasp(env, small, info)
    with pytest.raises(ValueError, match=r"goal image of shape \(1, 32, 32, 3\): expected \(64, 64, 3\)"):
        policy.predict(small)
    action, _ = policy.predict(obs)  # the goal it can use still gives a grasp
    assert action.shape == (3,) and np.isfinite(action).all()


def test_the_reward_and_the_buffer_refuse_a_model_of_another_outcome_size(g2v: Grasp2Vec) -> None:
    from g2v_sb3.reward.relabel import GoalRelabelingReplayBuffer

    env = gym.make("g2v/KukaInstanceGrasp-v0", control="pose", n_objects=2, image_size=32)
    message = r"model was trained on 64 px outcomes; the env's goal images are 32 x 32 px: make the env with " \
              r"outcome_size=64"
    try:
        with pytest.raises(ValueError, match=message):
            Grasp2VecReward(env, g2v)
        with pytest.raises(ValueError, match=message):
            GoalRelabelingReplayBuffer(8, env.observation_space, env.action_space, schemes=("pl", "es"), model=g2v)
        # 64 px outcomes beside 32 px scenes: the model's outcome tower reads them, both accept it
        ok = gym.make("g2v/KukaInstanceGrasp-v0", control="pose", n_objects=2, image_size=32, outcome_size=64)
        GoalRelabelingReplayBuffer(8, ok.observation_space, ok.action_space, schemes=("pl", "es"), model=g2v)
        Grasp2VecReward(ok, g2v).close()
    finally:
        env.close()


# -- tracebacks where a message is promised --------------------------------------------------------------------
@pytest.mark.parametrize("env_id", ["g2v/KukaBinGrasp-v0", "g2v/KukaInstanceGrasp-v0"])
@pytest.mark.parametrize(("kwargs", "expected"), [
    ({"camera_randomization": "x"}, "camera_randomization='x': expected a finite number"),
    ({"camera_randomization": NAN}, "camera_randomization=nan: expected a finite number"),
    ({"camera_randomization": -1.0}, "camera_randomization=-1.0: expected a number >= 0.0"),
    ({"dv": "a"}, "dv='a': expected a finite number"),
    ({"dv": 0.5}, r"dv=0.5: expected a number in \(0.0, 0.2\]"),
])
def test_env_arguments_of_the_wrong_type_are_named(env_id: str, kwargs: dict[str, Any], expected: str) -> None:
    with pytest.raises(ValueError, match=expected):
        gym.make(env_id, **kwargs)


@pytest.mark.parametrize(("size", "n_envs", "expected"), [
    (0, 1, "buffer_size=0: expected an integer >= 1"),
    (2, 4, r"buffer_size=2: expected at least one transition per env \(n_envs=4\)"),
    (8, 0, "n_envs=0: expected an integer >= 1"),
])
def test_a_relabeling_buffer_of_no_room_is_refused(size: int, n_envs: int, expected: str) -> None:
    from tests.goal_toy_env import QuadrantColourEmbedder

    image = gym.spaces.Box(0, 255, (8, 8, 3), np.uint8)
    space = gym.spaces.Dict({"observation": image, "desired_goal": image, "achieved_goal": image})
    with pytest.raises(ValueError, match=expected):
        GoalRelabelingReplayBuffer(size, space, gym.spaces.Discrete(5), env=None, device="cpu", n_envs=n_envs,
                                   model=QuadrantColourEmbedder())


# -- silent acceptances: g2v-minari -----------------------------------------------------------------------------
def test_minari_collection_checks_the_id_before_collecting_any_bin(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("minari")
    from g2v_envs.minari_io import record_collection
    from g2v_envs.protocol import CollectConfig as ProtocolConfig
    from g2v_sb3.instance.datasets import cli

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    bins_done: list[int] = []
    config = ProtocolConfig(n_grasps=1, n_objects=2, image_size=32, grasps_per_bin=1)
    with pytest.raises(ValueError, match=r"dataset_id='no version': expected a Minari id"):
        record_collection(config, 2, "no version", progress=lambda done, _: bins_done.append(done))
    assert bins_done == []  # refused before the first bin
    status, err = _cli(cli, ["collection", "--n-bins", "1", "--id", "bad id", "--image-size", "32"], capsys)
    assert status == 2 and "g2v-minari: error: dataset_id='bad id': expected a Minari id" in err
    assert not (tmp_path / "minari").exists()


def test_minari_run_says_when_it_exports_a_partial_run(finished_run: tuple[Path, list[BaseException]],
                                                       tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    minari = pytest.importorskip("minari")
    from g2v_sb3.instance.datasets import cli

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    done, _ = finished_run
    partial = tmp_path / "partial"  # the finished run's first chunk, of a run of two
    (partial / "chunks").mkdir(parents=True)
    (partial / "config.json").write_text(json.dumps(LoopConfig(**{**TINY, "bins": 2}).to_dict()))
    (partial / "chunks" / "chunk_0000.pt").write_bytes((done / "chunks" / "chunk_0000.pt").read_bytes())
    cli(["run", str(partial), "--id", "g2v/KukaInstanceGrasp/partial-v0"])
    assert f"g2v-minari: note: {partial} is a partial run: 1 of 2 chunks exported" in capsys.readouterr().err
    description = minari.load_dataset("g2v/KukaInstanceGrasp/partial-v0").storage.metadata["description"]
    assert description.startswith("a partial run: 1 of 2 chunks")
    cli(["run", str(done), "--id", "g2v/KukaInstanceGrasp/whole-v0"])  # a finished run: no note
    assert "partial" not in capsys.readouterr().err
    assert "partial" not in minari.load_dataset("g2v/KukaInstanceGrasp/whole-v0").storage.metadata["description"]
