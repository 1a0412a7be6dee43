"""Minari export: the collector's grasps and an Algorithm 1 run, written, loaded back and checked against the
shards, the env and the learner's own labels (lossless, every grasp, the env recoverable).
"""

from __future__ import annotations

import dataclasses
import json
import tempfile
from collections.abc import Iterator
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

minari = pytest.importorskip("minari")

from g2v_envs.collect import collect  # noqa: E402
from g2v_envs.data import TripletDataset  # noqa: E402
from g2v_envs.minari_io import record_collection, triplets_from_episode  # noqa: E402
from g2v_envs.protocol import ENV_ID, CollectConfig, bin_seed  # noqa: E402
from g2v_sb3.instance.algorithm1 import LoopConfig, TupleStore, run_loop  # noqa: E402
from g2v_sb3.instance.datasets import SOURCES, cli, export_run  # noqa: E402
from g2v_sb3.reward.labels import LabelScheme  # noqa: E402

CONFIG = CollectConfig(n_grasps=1, n_objects=5, image_size=32, grasps_per_bin=6, seed=3)
N_BINS = 3
TINY = {"bins": 2, "bins_per_chunk": 1, "goal_tries": 4, "n_goals": 3, "instance_grasps": 4, "steps_per_grasp": 1.0,
        "batch_size": 8, "validate_every": 1, "val_trials": 2, "eval_trials": 2, "goals_per_eval_bin": 2,
        "cem": (16, 4, 2)}


@pytest.fixture(autouse=True)
def datasets_root(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    root = tmp_path / "minari"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    return root


@pytest.fixture(scope="module")
def recorded() -> Iterator[tuple[list, list]]:
    """The first bins of a collection as a Minari dataset (loaded back), and g2v-collect's shard of them."""
    with tempfile.TemporaryDirectory() as root, pytest.MonkeyPatch.context() as mp:
        mp.setenv("MINARI_DATASETS_PATH", root)
        record_collection(CONFIG, N_BINS, "g2v/KukaBinGrasp/test-v0")
        episodes = list(minari.load_dataset("g2v/KukaBinGrasp/test-v0").iterate_episodes())
        n_triplets = sum(int(np.sum(e.infos["grasp_success"][1:])) for e in episodes)
        folder = Path(root) / "shards"
        collect(folder, dataclasses.replace(CONFIG, n_grasps=n_triplets), show_progress=False)
        with TripletDataset(folder) as data:
            triplets = list(data)
            bins = [b for s in data._shards for b in s.bins()]
        yield episodes, [triplets, bins]


def test_the_recorded_grasps_are_the_shards_triplets_byte_for_byte(recorded) -> None:
    episodes, (triplets, _) = recorded
    from_minari = [t for e in episodes for t in triplets_from_episode(e, "train")]
    assert len(from_minari) == len(triplets) >= 4
    for mine, theirs in zip(from_minari, triplets, strict=True):
        for name, a, b in zip(mine._fields, mine, theirs, strict=True):
            assert np.array_equal(np.asarray(a), np.asarray(b)), f"{name} of bin {mine.episode} grasp {mine.grasp}"


def test_every_attempt_is_an_episode_with_the_envs_reward_and_its_first_scene(recorded) -> None:
    episodes, (_, bins) = recorded
    per_bin = np.bincount([int(e.infos["bin"][0]) for e in episodes], minlength=N_BINS)
    # Bins the shard finished: their attempts (failures included) are the dataset's episodes of that bin.
    complete = [b for b in bins if b.is_complete]
    assert complete and all(per_bin[b.episode] == b.n_attempts for b in complete)
    successes = np.concatenate([e.infos["grasp_success"][1:] for e in episodes])
    assert 0 < successes.sum() < len(successes), "the scripted grasper fails some grasps on 5 objects"
    env = gym.make(ENV_ID, **CONFIG.env_kwargs())
    try:
        for e in episodes:
            # KukaBinGrasp's reward: 1.0 for a grasp that holds something.
            assert np.array_equal(e.rewards, e.infos["grasp_success"][1:].astype(float))
            assert e.terminations[-1] and not e.truncations.any()
            if int(e.infos["grasp"][0]) == 0:  # a bin's first episode starts from the seeded reset
                obs, _ = env.reset(seed=bin_seed(CONFIG.seed, 0, int(e.infos["bin"][0])))
                assert np.array_equal(e.observations[0], obs), "the stored scene is not the env's (lossy?)"
                assert e.observations.dtype == np.uint8
    finally:
        env.close()


def test_the_dataset_recovers_its_env_and_refuses_to_overwrite(datasets_root: Path) -> None:
    dataset = record_collection(CONFIG, 1, "g2v/KukaBinGrasp/one-v0")
    assert dataset.storage.metadata["jpeg_encoding"] is False  # raw uint8 arrays: lossless
    env = minari.load_dataset("g2v/KukaBinGrasp/one-v0").recover_environment()
    try:
        assert env.spec.id == ENV_ID and env.spec.kwargs == CONFIG.env_kwargs()
        episode = next(iter(dataset.iterate_episodes()))
        env.reset(seed=bin_seed(CONFIG.seed, 0, 0))
        _, reward, terminated, _, info = env.step(episode.actions[0])
        # The same seed and action in the recovered env give the recorded grasp.
        assert terminated and reward == episode.rewards[0] and info["grasped_object"] == episode.infos[
            "grasped_object"][1]
    finally:
        env.close()
    with pytest.raises(FileExistsError, match="overwrite"):
        record_collection(CONFIG, 1, "g2v/KukaBinGrasp/one-v0")
    with pytest.raises(ValueError, match="n_bins=0"):
        record_collection(CONFIG, 0, "g2v/KukaBinGrasp/two-v0")


# -- Algorithm 1 ------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def a1_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[LoopConfig, Path]:
    # PL + Aux + ES with phi_o(g) conditioning: every kind of label
    config = LoopConfig(conditioning="embedding", labels=LabelScheme(pl=True, es=True, aux="es"), **TINY)
    out = tmp_path_factory.mktemp("a1") / "row_7e"
    run_loop(config, out, workers=0, stop_after_chunks=2, log=None)
    return config, out


def test_an_algorithm_1_run_exports_every_goal_carrying_grasp_with_the_learners_labels(a1_run) -> None:
    config, out = a1_run
    records = [r for k in range(2) for r in torch.load(out / "chunks" / f"chunk_{k:04d}.pt",
                                                      weights_only=False)["records"]]
    export_run(out, "g2v/KukaInstanceGrasp/a1-v0")
    dataset = minari.load_dataset("g2v/KukaInstanceGrasp/a1-v0")
    episodes = list(dataset.iterate_episodes())
    with_goal = [r for r in records if r["goal"] >= 0]
    assert len(episodes) == len(with_goal) > 0
    assert str(len(records) - len(with_goal)) in dataset.storage.metadata["description"]
    # The learner's own labels (TupleStore, the slower reference): (grasp, goal slot) -> reward.
    store = TupleStore(config, lambda images: images)
    store.add_chunk(records)
    slot = {}
    for r in records:
        if r["grasped"]:
            slot[(r["bin"], r["k"])] = len(slot)
    learned = {(g, s): reward for g, s, reward in store.tuples}
    index = {(r["bin"], r["k"]): i for i, r in enumerate(records)}
    by_key = {(r["bin"], r["k"]): r for r in records}
    assert {SOURCES[int(e.infos["source"][1])] for e in episodes} >= {"goal_phase", "indiscriminate"}
    for e in episodes:
        b, k = int(e.infos["bin"][1]), int(e.infos["k"][1])
        r, goal = by_key[(b, k)], by_key[(b, int(e.infos["goal_k"][1]))]
        assert goal["k"] == r["goal"] and int(e.infos["other_k"][1]) == r["other"]
        obs = e.observations
        assert np.array_equal(obs["observation"][0], r["scene"]) and np.array_equal(obs["observation"][1],
                                                                                     r["next_scene"])
        assert np.array_equal(obs["desired_goal"][0], goal["outcome"]) and np.array_equal(obs["desired_goal"][1],
                                                                                           goal["outcome"])
        if r["grasped"]:
            assert np.array_equal(obs["achieved_goal"][1], r["outcome"])
        else:  # nothing held: the empty gripper before and after
            assert np.array_equal(obs["achieved_goal"][1], obs["achieved_goal"][0])
        assert np.array_equal(e.actions[0], r["action"])
        assert e.rewards[0] == float(bool(set(r["held"]) & set(goal["held"])))  # instance success by identity
        assert bool(e.infos["grasp_success"][1]) == r["grasped"] and not e.infos["grasp_success"][0]
        assert bool(e.infos["commanded"][1]) == (r["source"] != "goal_phase")
        want = learned.get((index[(b, k)], slot[(b, goal["k"])]))
        label = float(e.infos["label"][1])
        if want is None:
            assert np.isnan(label)
        else:
            assert label == pytest.approx(want, abs=1e-6)
        if r["grasped"]:
            cos = float(np.asarray(goal["emb"]) @ np.asarray(r["emb"]))
            assert float(e.infos["similarity"][1]) == pytest.approx(cos, abs=1e-5)
    env = dataset.recover_environment()
    try:
        assert env.spec.id == "g2v/KukaInstanceGrasp-v0" and env.observation_space == dataset.observation_space
    finally:
        env.close()


def test_export_errors_name_the_problem(a1_run, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    config, out = a1_run
    with pytest.raises(FileNotFoundError, match="config.json"):
        export_run(tmp_path / "nothing")
    old = tmp_path / "old"
    (old / "chunks").mkdir(parents=True)
    (old / "config.json").write_text(json.dumps(config.to_dict()))
    chunk = torch.load(out / "chunks" / "chunk_0000.pt", weights_only=False)
    for r in chunk["records"]:
        del r["next_scene"]
    torch.save(chunk, old / "chunks" / "chunk_0000.pt")
    with pytest.raises(ValueError, match="next_scene"):
        export_run(old, "g2v/KukaInstanceGrasp/old-v0")
    cli(["run", str(out), "--id", "g2v/KukaInstanceGrasp/cli-v0"])
    assert "minari.load_dataset('g2v/KukaInstanceGrasp/cli-v0')" in capsys.readouterr().out
    with pytest.raises(SystemExit) as e:  # a message and exit status 2, as every CLI's error
        cli(["run", str(out), "--id", "g2v/KukaInstanceGrasp/cli-v0"])
    assert e.value.code == 2 and "exists" in capsys.readouterr().err
