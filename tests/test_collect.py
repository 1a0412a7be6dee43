"""The triplet collector: consistent triplets, exact counts, resume after SIGKILL, the seed contract, shard
errors, the CLI's argument checks, the reader, the policy-driven collector and the Ray backend."""

from __future__ import annotations

import json
import os
import pickle
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import h5py
import numpy as np
import pytest

from g2v_envs.collect import cli, collect
from g2v_envs.data import TripletDataset
from g2v_envs.policies import RandomPolicy, ScriptedGrasper
from g2v_envs.protocol import CollectConfig, bin_seed, collect_bin
from g2v_envs.shards import SHARD_GLOB, ShardError, ShardWriter, TripletShapes, shard_path
from tests.processes import spawned_workers

N, WORKERS, SEED = 24, 2, 3
SMALL = {"image_size": 32, "n_objects": 4}
ARGS = ["--n-grasps", str(N), "--workers", str(WORKERS), "--seed", str(SEED), "--image-size", "32",
        "--n-objects", "4", "--no-progress"]
CONFIG = CollectConfig(n_grasps=N, n_workers=WORKERS, seed=SEED, **SMALL)
TRIPLET_DATA = ("pregrasp", "postgrasp", "outcome", "mask", "object_id", "split", "episode", "grasp", "bin_objects",
                "held_objects")
ROOT = Path(__file__).resolve().parents[1]


def _cli_command(out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "g2v_envs.collect", "--out", str(out), *ARGS, *extra]


def _run_cli(out: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(_cli_command(out, *extra), capture_output=True, text=True, cwd=ROOT, timeout=300)


def _shard_arrays(folder: Path) -> dict[str, dict[str, np.ndarray]]:
    """Every per-triplet dataset of every shard, as committed."""
    out = {}
    for path in sorted(folder.glob(SHARD_GLOB)):
        with h5py.File(path, "r") as f:
            n = int(f.attrs["n_triplets"])
            out[path.name] = {name: f[name][:n] for name in TRIPLET_DATA}
    return out


def _recorded_bins(path: Path) -> int | None:
    """Bins a shard that a writer holds open has recorded so far (None while it cannot be read)."""
    try:
        with h5py.File(path, "r", locking=False) as f:
            return int(f.attrs.get("n_bins", 0))
    except (OSError, KeyError, RuntimeError):
        return None


def _assert_same_triplets(a: Path, b: Path, n: int | None = None) -> None:
    """Byte-equal triplets in two folders (the first ``n`` of each shard of ``b``, if given)."""
    x, y = _shard_arrays(a), _shard_arrays(b)
    assert set(x) == set(y)
    for shard in x:
        for name in TRIPLET_DATA:
            left = x[shard][name] if n is None else x[shard][name][:n]
            right = y[shard][name] if n is None else y[shard][name][:n]
            assert left.dtype == right.dtype and left.shape == right.shape, f"{shard}/{name}"
            assert left.tobytes() == right.tobytes(), f"{shard}/{name} differs"


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An uninterrupted CLI run: N triplets, two workers."""
    out = tmp_path_factory.mktemp("reference")
    result = _run_cli(out)
    assert result.returncode == 0, result.stderr
    assert f"{N}/{N} triplets" in result.stdout
    return out


# ------------------------------------------------------------------------------------------------------------------
def test_a_two_worker_collection_gives_consistent_triplets(reference: Path) -> None:
    env = gym.make("g2v/KukaBinGrasp-v0", control="pose", **SMALL)
    env.reset(seed=0)
    empty_gripper = env.unwrapped.world.empty_outcome.copy()
    env.close()
    with TripletDataset(reference) as data:
        assert len(data) == N
        assert [s.n_triplets for s in data.shards] == [N // 2, N // 2]
        for info in data.shards:
            assert info.config["seed"] == SEED and info.config["n_workers"] == WORKERS
            assert info.config["object_split"] == "train" and info.config["image_size"] == 32
            assert set(info.versions) == {"g2v_envs", "gymnasium", "pybullet", "numpy", "h5py"}
        n_known = 0
        for t in data:
            assert t.pregrasp.shape == t.postgrasp.shape == t.outcome.shape == (32, 32, 3)
            assert t.pregrasp.dtype == np.uint8 and t.mask.dtype == np.int16 and t.split == "train"
            assert t.outcome.tobytes() != empty_gripper.tobytes(), "a success shows something in the gripper"
            assert t.pregrasp.tobytes() != t.postgrasp.tobytes()
            assert set(np.unique(t.mask).tolist()) - {-1} <= set(t.bin_objects.tolist())
            held = t.held_objects[t.held_objects >= 0]
            assert held.tolist() == ([] if t.object_id < 0 else [t.object_id, *held[1:].tolist()])
            assert set(held.tolist()) <= set(t.bin_objects.tolist())
            if t.object_id >= 0:  # -1: the gripper held something the simulation could not name (rare)
                n_known += 1
                assert t.object_id in t.bin_objects
                in_pre = t.mask == t.object_id
                assert in_pre.sum() > 0, "the grasped object was visible before the grasp"
                changed = (t.pregrasp != t.postgrasp).any(axis=-1)
                assert changed[in_pre].mean() > 0.5, "where the grasped object was, the post-grasp scene changed"
        assert n_known >= 0.8 * N
        # Bin and grasp indices run in order; each shard is its worker's bins 0, 1, 2, ...
        for k in range(WORKERS):
            part = data.batch(np.flatnonzero(np.repeat(np.arange(WORKERS), N // 2) == k))
            order = part.episode * 100 + part.grasp
            assert part.episode[0] == 0 and np.all(np.diff(order) > 0)
        stats = data.stats()
        assert stats.n_attempts >= N and 0.3 < stats.success_rate <= 1.0


def test_sigkill_mid_run_then_rerun_gives_exactly_the_uninterrupted_triplets(reference: Path, tmp_path: Path) -> None:
    psutil = pytest.importorskip("psutil")
    out = tmp_path / "killed"

    def start_and_kill(kill_one_worker: bool) -> None:
        proc = subprocess.Popen(_cli_command(out), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                cwd=ROOT, start_new_session=True)
        bins: dict[Path, int] = {}
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            for path in out.glob(SHARD_GLOB):
                n = _recorded_bins(path)
                if n is not None and bins.setdefault(path, n) < n:  # a bin finished since we first looked
                    break
            else:
                time.sleep(0.02)
                continue
            break
        assert proc.poll() is None, "the run ended before it could be killed"
        family = psutil.Process(proc.pid).children(recursive=True)
        if kill_one_worker:
            workers = spawned_workers(psutil, proc.pid)
            assert workers, "no worker process found"
            os.kill(workers[0].pid, signal.SIGKILL)
            _, err = proc.communicate(timeout=60)
            assert proc.returncode == 1 and "exited with code -9" in err, err
            assert "rerun with the same arguments to resume" in err
        else:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate(timeout=30)
        try:  # leave nothing of it running, and wait until it is gone (it holds the shards' file locks)
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        psutil.wait_procs(family, timeout=30)
        with TripletDataset(out) as partial:
            assert len(partial) < N

    start_and_kill(kill_one_worker=True)  # the CLI reports the dead worker and stops the other
    start_and_kill(kill_one_worker=False)  # the CLI and both workers die at once
    result = _run_cli(out)
    assert result.returncode == 0, result.stderr
    assert "kept from an earlier run" in result.stdout
    with TripletDataset(out) as data:
        assert len(data) == N
    _assert_same_triplets(reference, out)


def test_same_seed_and_arguments_give_the_same_triplets_and_another_seed_does_not(
    reference: Path, tmp_path: Path,
) -> None:
    collect(tmp_path / "again", CONFIG, show_progress=False)  # the Python API, against the CLI's run
    _assert_same_triplets(reference, tmp_path / "again")
    other = collect(tmp_path / "other", CollectConfig(n_grasps=2, n_workers=2, seed=SEED + 1, **SMALL),
                    show_progress=False)
    assert other.n_triplets == 2
    with TripletDataset(tmp_path / "other") as a, TripletDataset(reference) as b:
        assert a[0].pregrasp.tobytes() != b[0].pregrasp.tobytes()


def test_a_larger_count_extends_a_collection_to_what_a_fresh_run_holds(reference: Path, tmp_path: Path) -> None:
    out = tmp_path / "grown"
    small = collect(out, CollectConfig(n_grasps=5, n_workers=WORKERS, seed=SEED, **SMALL), show_progress=False)
    assert [w.n_triplets for w in small.workers] == [3, 2]  # N // K, one more for the first N % K workers
    _assert_same_triplets(reference, out, n=2)  # each shard is a prefix of the larger run's
    grown = collect(out, CONFIG, show_progress=False)
    assert grown.n_triplets == N and grown.n_new >= N - 5
    _assert_same_triplets(reference, out)


# ------------------------------------------------------------------------------------------------------------------
def test_corrupt_and_foreign_files_raise_errors_that_name_the_file(reference: Path, tmp_path: Path,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    garbage = tmp_path / "garbage"
    garbage.mkdir()
    (garbage / "shard-00000.h5").write_bytes(b"not an hdf5 file" * 100)
    with pytest.raises(ShardError, match="shard-00000.h5.*cannot open"):
        TripletDataset(garbage)

    foreign = tmp_path / "foreign"
    foreign.mkdir()
    with h5py.File(foreign / "shard-00000.h5", "w") as f:
        f.create_dataset("images", data=np.zeros((2, 4, 4, 3), np.uint8))
    with pytest.raises(ShardError, match="shard-00000.h5: not a g2v triplet shard"):
        TripletDataset(foreign)

    truncated = tmp_path / "truncated"
    shutil.copytree(reference, truncated)
    path = shard_path(truncated, 1)
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 3])
    with pytest.raises(ShardError, match="shard-00001.h5"):
        TripletDataset(truncated)

    for folder, name in ((garbage, "shard-00000.h5"), (foreign, "shard-00000.h5"), (truncated, "shard-00001.h5")):
        with pytest.raises(SystemExit) as exc:
            cli(["--out", str(folder), *ARGS])
        assert exc.value.code == 2 and name in capsys.readouterr().err

    with pytest.raises(FileNotFoundError, match="no shard"):
        TripletDataset(tmp_path / "empty-folder-that-does-not-exist")


@pytest.mark.parametrize(("change", "message"), [
    (["--n-objects", "5"], "n_objects: stored 4, requested 5"),
    (["--seed", "4"], "seed: stored 3, requested 4"),
    (["--after-grasp", "return"], "after_grasp: stored 'remove', requested 'return'"),
    (["--workers", "3"], "n_workers: stored 2, requested 3"),
    (["--n-grasps", "10"], "more than this run's share"),
    (["--physics", "reference"], "physics: stored 'fast', requested 'reference'"),
])
def test_a_rerun_with_other_arguments_is_refused(reference: Path, tmp_path: Path, change: list[str], message: str,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "copy"
    shutil.copytree(reference, out)
    args = ARGS.copy()
    for flag, value in zip(change[::2], change[1::2], strict=True):
        if flag in args:
            args[args.index(flag) + 1] = value
        else:
            args += [flag, value]
    with pytest.raises(SystemExit) as exc:
        cli(["--out", str(out), *args])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err
    _assert_same_triplets(reference, out)  # nothing was touched


def test_a_shard_written_before_the_physics_setting_resumes_only_with_the_reference_physics(
        reference: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "copy"
    shutil.copytree(reference, out)
    for path in out.glob(SHARD_GLOB):
        with h5py.File(path, "r+") as f:
            config = json.loads(f.attrs["config"])
            assert config.pop("physics") == "fast"
            f.attrs["config"] = json.dumps(config, sort_keys=True)
    with pytest.raises(SystemExit):
        cli(["--out", str(out), *ARGS])
    assert "physics: stored 'reference', requested 'fast'" in capsys.readouterr().err
    cli(["--out", str(out), *ARGS, "--physics", "reference"])  # complete: nothing to do, and no error
    assert "already complete" in capsys.readouterr().out


@pytest.mark.parametrize(("args", "message"), [
    (["--n-grasps", "0"], "--n-grasps=0: expected at least 1"),
    (["--n-grasps", "5", "--workers", "0"], "--workers=0: expected at least 1"),
    (["--n-grasps", "5", "--split", "valid"], "invalid choice: 'valid'"),
    (["--n-grasps", "5", "--backend", "spark"], "invalid choice: 'spark'"),
    (["--n-grasps", "5", "--image-size", "8"], "image_size=8"),
    (["--n-grasps", "5", "--n-objects", "99"], "n_objects=99"),
    (["--n-grasps", "5", "--seed", "-1"], "seed=-1"),
    (["--n-grasps", "5", "--policy", "no_such_module:factory"], "cannot import"),
    (["--n-grasps", "5", "--control", "continuous"], "the scripted policy needs control='pose'"),
    (["--n-grasps", "5", "--grasps-per-bin", "0"], "grasps_per_bin=0"),
    (["--n-grasps", "five"], "invalid int value"),
])
def test_bad_arguments_exit_non_zero_with_a_message(tmp_path: Path, args: list[str], message: str,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        cli(["--out", str(tmp_path / "out"), *args])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists(), "nothing is written before the arguments are checked"


# ------------------------------------------------------------------------------------------------------------------
def test_a_grasp_that_lifts_two_objects_records_both(tmp_path: Path) -> None:
    """Bin 2 of seed 7 (six objects, ten grasps a bin) holds a grasp that lifts two objects: both are recorded, both
    leave the bin, and the post-grasp scene changed where each lay.
    """
    config = CollectConfig(n_grasps=11, n_workers=1, seed=7, image_size=32, n_objects=6, grasps_per_bin=10)
    collect(tmp_path, config, show_progress=False)
    with TripletDataset(tmp_path) as data:
        batch = data.batch(np.arange(len(data)))
    n_held = (batch.held_objects >= 0).sum(axis=1)
    doubles = np.flatnonzero(n_held == 2)
    assert doubles.size >= 1 and n_held.max() == 2
    for i in doubles:
        held = batch.held_objects[i][:2]
        assert held[0] == batch.object_id[i] and held[0] != held[1]
        changed = (batch.pregrasp[i] != batch.postgrasp[i]).any(axis=-1)
        for o in held:
            on = batch.mask[i] == o
            assert on.sum() > 0 and changed[on].mean() > 0.5, f"object {o} was visible and left the scene"
        later = np.flatnonzero((batch.episode == batch.episode[i]) & (batch.grasp > batch.grasp[i]))
        for j in later:
            assert not set(held.tolist()) & set(batch.bin_objects[j].tolist()), "both objects left the bin"


def test_a_version_1_shard_reads_as_holding_the_grasped_object_alone_and_is_not_appended_to(
        reference: Path, tmp_path: Path) -> None:
    old = tmp_path / "old"
    shutil.copytree(reference, old)
    path = sorted(old.glob(SHARD_GLOB))[0]
    with h5py.File(path, "a") as f:  # what a version-1 writer made: no held_objects
        del f["held_objects"]
        f.attrs["format_version"] = 1
    with TripletDataset(old) as data:
        batch = data.batch(np.arange(N // 2))
    assert batch.held_objects.shape == batch.bin_objects.shape
    assert (batch.held_objects[:, 0] == batch.object_id).all() and (batch.held_objects[:, 1:] == -1).all()
    with h5py.File(path, "r") as f:
        config = json.loads(f.attrs["config"])
    with pytest.raises(ShardError, match=r"format version 1.*collect into another folder"):
        ShardWriter.open(path, config, TripletShapes(32, 32, 4))


def test_the_reader_indexes_filters_and_iterates_in_chunks(reference: Path) -> None:
    with TripletDataset(reference) as data:
        everything = data.batch(np.arange(len(data)))
        assert everything.pregrasp.shape == (N, 32, 32, 3) and everything.mask.shape == (N, 32, 32)
        chunks = list(data.iter_chunks(5))
        assert [c.object_id.size for c in chunks] == [5, 5, 5, 5, 4]
        for name in ("pregrasp", "outcome", "object_id", "episode"):
            assert np.array_equal(np.concatenate([getattr(c, name) for c in chunks]), getattr(everything, name))
        last = data[-1]
        assert last.pregrasp.tobytes() == data[N - 1].pregrasp.tobytes() == everything.pregrasp[-1].tobytes()
        picked = data.batch([7, 2, 7, 20])  # any order, repeats allowed
        assert picked.object_id.tolist() == [data[i].object_id for i in (7, 2, 7, 20)]
        assert picked.outcome[1].tobytes() == data[2].outcome.tobytes()
        with pytest.raises(IndexError):
            data[N]
        with pytest.raises(TypeError):
            data[1:3]

        target = int(np.bincount(data.object_id[data.object_id >= 0]).argmax())
        same = data.filter(object_ids=[target])
        assert len(same) == int((data.object_id == target).sum()) >= 1
        assert all(t.object_id == target for t in same)
        assert len(data.filter(split="train")) == N and len(data.filter(split="test")) == 0
        assert len(TripletDataset(reference, split="test")) == 0
        with pytest.raises(ValueError, match="split='valid'"):
            data.filter(split="valid")

        clone = pickle.loads(pickle.dumps(same))  # e.g. into a DataLoader worker: files reopen there
        assert clone[0].outcome.tobytes() == same[0].outcome.tobytes()
        clone.close()


def test_the_policy_driven_collector_runs_any_policy_and_is_reproducible() -> None:
    env = gym.make("g2v/KukaBinGrasp-v0", control="continuous", episodes_per_bin=3, **SMALL)
    attempts = list(collect_bin(env, RandomPolicy(env), bin_seed(0, 0, 0), grasps_per_bin=3, episode=5))
    assert len(attempts) == 3 and [a.grasp for a in attempts] == [0, 1, 2]
    assert all(a.episode == 5 and (a.triplet is not None) == a.grasp_success for a in attempts)
    assert all(a.grasp_success <= a.is_grasp_attempt for a in attempts)
    env.close()

    def run(seed: int) -> list:
        env = gym.make("g2v/KukaBinGrasp-v0", control="pose", after_grasp="remove", episodes_per_bin=10, **SMALL)
        grasper = ScriptedGrasper(env)
        out = list(collect_bin(env, lambda obs: grasper(obs), seed, grasps_per_bin=10))  # a plain callable
        env.close()
        return out

    first, again = run(11), run(11)
    assert len(first) == len(again) and len(first) <= 10
    assert sum(a.grasp_success for a in first) <= SMALL["n_objects"]  # grasped objects leave the bin
    for a, b in zip(first, again, strict=True):
        assert (a.triplet is None) == (b.triplet is None)
        if a.triplet is not None and b.triplet is not None:
            assert a.triplet.outcome.tobytes() == b.triplet.outcome.tobytes()
    with pytest.raises(ValueError, match="episodes_per_bin"):
        env = gym.make("g2v/KukaBinGrasp-v0", control="pose", **SMALL)
        next(collect_bin(env, ScriptedGrasper(env), 0, grasps_per_bin=10))


def test_bin_seeds_depend_on_seed_worker_and_bin_only() -> None:
    seeds = {bin_seed(s, k, b) for s in range(3) for k in range(3) for b in range(3)}
    assert len(seeds) == 27 and bin_seed(1, 2, 3) == bin_seed(1, 2, 3)
    assert [CollectConfig(n_grasps=10, n_workers=4).share(k) for k in range(4)] == [3, 3, 2, 2]


def test_the_ray_backend_writes_the_same_triplets(reference: Path, tmp_path: Path) -> None:
    pytest.importorskip("ray", reason="the Ray backend is an optional extra: pip install ray")
    out = tmp_path / "ray"
    config = CollectConfig(n_grasps=6, n_workers=WORKERS, seed=SEED, **SMALL)
    summary = collect(out, config, backend="ray", show_progress=False)
    assert summary.n_triplets == 6 and [w.n_triplets for w in summary.workers] == [3, 3]
    _assert_same_triplets(reference, out, n=3)  # the same worker function, the same seeds


def test_the_throughput_benchmark_runs_and_writes_its_figures(tmp_path: Path) -> None:
    out = tmp_path / "collect_throughput.json"
    result = subprocess.run(
        [sys.executable, "benchmarks/collect_throughput.py", "--seconds", "2", "--baseline-seconds", "2",
         "--settings", "train:remove", "--n-objects", "3", "--image-size", "32", "--out", str(out)],
        capture_output=True, text=True, cwd=ROOT, timeout=300,
    )
    assert result.returncode == 0, result.stderr
    figures = json.loads(out.read_text())
    ours, naive = figures["measurements"]
    assert ours["collector"] == "g2v-collect" and naive["collector"] == "naive baseline"
    assert ours["n_attempts"] >= 1 and naive["n_attempts"] >= 1
    assert "triplets/h/core" in result.stdout


def test_without_tqdm_progress_is_a_periodic_line(monkeypatch: pytest.MonkeyPatch,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    from g2v_envs.collect import _Progress

    monkeypatch.setitem(sys.modules, "tqdm", None)  # tqdm is optional: import fails
    progress = _Progress(total=3, enabled=True, every_s=0.0)
    progress.put(("start", 0, 1))
    progress.put(("grasp", 0, True))
    progress.put(("grasp", 1, False))
    progress.put(("grasp", 1, True))
    progress.close()
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert last.startswith("g2v-collect: 3/3 triplets") and "grasps/s, success 0.67" in last


def test_the_old_import_paths_name_the_moved_objects() -> None:
    # The protocol moved to g2v_envs.protocol and the shard format to g2v_envs.shards; the old paths still work.
    import g2v_envs.collect as collect_module
    import g2v_envs.data as data_module
    import g2v_envs.envs as envs_module
    import g2v_envs.info as info_module
    import g2v_envs.protocol as protocol_module
    import g2v_envs.shards as shards_module

    for name in ("ENV_ID", "CollectConfig", "GraspAttempt", "bin_seed", "collect_bin"):
        assert getattr(collect_module, name) is getattr(protocol_module, name), name
    for name in ("SHARD_GLOB", "ShardError", "ShardWriter", "Triplet", "TripletShapes", "shard_path", "pad_ids",
                 "package_versions", "read_shard_info", "check_same_config"):
        assert getattr(data_module, name) is getattr(shards_module, name), name
    for name in ("lifted_objects", "holds_goal"):
        assert getattr(envs_module, name) is getattr(info_module, name), name
    # The instance env moved to g2v_envs.instance_env and the shard records to g2v_envs.shard_records.
    import g2v_envs.instance_env as instance_module
    import g2v_envs.shard_records as records_module

    assert envs_module.KukaInstanceGraspEnv is instance_module.KukaInstanceGraspEnv
    for name in ("BinRecord", "ShardError", "ShardInfo", "Triplet", "TripletBatch", "TripletShapes"):
        assert getattr(shards_module, name) is getattr(records_module, name), name
    with pytest.raises(AttributeError, match="no attribute 'NoSuchEnv'"):
        _ = envs_module.NoSuchEnv
    assert callable(collect_module.run_worker) and callable(collect_module.collect)


def test_bin_seed_is_a_function_of_its_arguments_and_refuses_negative_ones() -> None:
    seeds = {bin_seed(SEED, k, b) for k in range(3) for b in range(3)}
    assert len(seeds) == 9 and bin_seed(SEED, 1, 2) == bin_seed(SEED, 1, 2)
    assert bin_seed(0, 0, 0) == int(np.random.SeedSequence(0, spawn_key=(0, 0)).generate_state(1, np.uint64)[0])
    with pytest.raises(ValueError, match="worker=-1: expected an integer >= 0"):
        bin_seed(SEED, -1, 0)
