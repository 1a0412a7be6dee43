"""Probes of the data side (issue 48): broken shards, read-only and misnamed folders, bad collector arguments, and a
killed collector. Each probe uses real files (a truncated shard, a flipped byte in a real chunk, a read-only folder,
a SIGKILL), asserts the message a user sees (it names the file or the value) and that the data on disk is unchanged.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from collections.abc import Iterator
from pathlib import Path

import h5py
import numpy as np
import pytest

from g2v_envs.collect import cli, collect
from g2v_envs.collect_args import MAX_WORKERS, MAX_WORKERS_PER_CPU, available_cpus
from g2v_envs.data import TripletDataset
from g2v_envs.protocol import CollectConfig
from g2v_envs.shard_checks import (
    FolderError,
    ShardBusyError,
    ShardCorruptError,
    ShardPermissionError,
    check_out_folder,
)
from g2v_envs.shards import SHARD_GLOB, ShardError, read_shard_info, shard_path
from tests.processes import spawned_workers

ROOT = Path(__file__).resolve().parents[1]
SMALL = {"image_size": 32, "n_objects": 4, "grasps_per_bin": 3, "seed": 3}
N = 6
ARGS = ["--n-grasps", str(N), "--workers", "1", "--seed", "3", "--image-size", "32", "--n-objects", "4",
        "--grasps-per-bin", "3", "--no-progress"]
MORE = ["--n-grasps", str(N + 2), *ARGS[2:]]  # a resume that must extend the shard
NOT_HDF5_ADVICE = "another process"  # the old misdiagnosis of a truncated shard


def _hashes(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir()) if p.is_file()}


@pytest.fixture(scope="module")
def source(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real one-worker collection of N triplets (32 px, three grasps a bin)."""
    out = tmp_path_factory.mktemp("source")
    collect(out, CollectConfig(n_grasps=N, n_workers=1, **SMALL), show_progress=False)
    return out


@pytest.fixture
def copy(source: Path, tmp_path: Path) -> Path:
    out = tmp_path / "copy"
    shutil.copytree(source, out)
    return out


def _cli_error(capsys: pytest.CaptureFixture[str], *args: str) -> str:
    with pytest.raises(SystemExit) as exc:
        cli(list(args))
    err = capsys.readouterr().err
    assert exc.value.code == 2, err
    assert "Traceback" not in err
    return err


def _flip(path: Path, offset: int, mask: int = 0x40) -> None:
    with open(path, "r+b") as f:
        f.seek(offset)
        byte = f.read(1)[0]
        f.seek(offset)
        f.write(bytes([byte ^ mask]))


def _chunk_offset(path: Path, name: str, row: int) -> int:
    """Byte offset in the file of the chunk that holds ``row`` of dataset ``name``."""
    with h5py.File(path, "r") as f:
        ds = f[name]
        return int(ds.id.get_chunk_info_by_coord((row - row % ds.chunks[0], *([0] * (ds.ndim - 1)))).byte_offset)


# ------------------------------------------------------------------------------------------------------------------
# defect 1: each cause of a shard that will not open gets its own message


def test_a_truncated_shard_is_reported_truncated_everywhere(copy: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from g2v_sb3.representation.triplets import load_triplets

    path = shard_path(copy, 0)
    os.truncate(path, path.stat().st_size // 3)
    before = _hashes(copy)
    for opener in (TripletDataset, load_triplets, read_shard_info):
        with pytest.raises(ShardCorruptError) as exc:
            opener(path if opener is read_shard_info else copy)
        message = str(exc.value)
        assert str(path) in message and "truncated" in message and "bytes of the" in message
        assert NOT_HDF5_ADVICE not in message
    err = _cli_error(capsys, "--out", str(copy), *ARGS)
    assert str(path) in err and "truncated" in err and NOT_HDF5_ADVICE not in err
    assert _hashes(copy) == before


@pytest.mark.parametrize(("damage", "expected"), [
    ("superblock", "superblock is damaged"),
    ("garbage", "not an HDF5 file (no HDF5 signature"),
    ("empty", "the file is empty (0 bytes)"),
])
def test_a_shard_that_is_not_hdf5_or_has_a_bad_superblock_says_so(copy: Path, damage: str, expected: str,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    path = shard_path(copy, 0)
    if damage == "superblock":
        _flip(path, 8, 0xFF)  # the superblock's version byte
    elif damage == "garbage":
        path.write_bytes(b"not an hdf5 file" * 100)
    else:
        os.truncate(path, 0)
    before = _hashes(copy)
    with pytest.raises(ShardCorruptError) as exc:
        TripletDataset(copy)
    assert expected in str(exc.value) and str(path) in str(exc.value) and NOT_HDF5_ADVICE not in str(exc.value)
    assert expected in _cli_error(capsys, "--out", str(copy), *ARGS)
    assert _hashes(copy) == before


@pytest.fixture
def held_open(copy: Path) -> Iterator[Path]:
    """The copy's shard held open for appending by another (real) process, as a running g2v-collect holds it."""
    script = textwrap.dedent(f"""
        import sys, time, h5py
        f = h5py.File({str(shard_path(copy, 0))!r}, "r+")
        print("open", flush=True)
        sys.stdin.read()
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "open"
    try:
        yield copy
    finally:
        proc.communicate("", timeout=30)


def test_a_shard_held_by_another_process_is_reported_busy(held_open: Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    path = shard_path(held_open, 0)
    with pytest.raises(ShardBusyError, match="another process holds the shard open") as exc:
        TripletDataset(held_open)
    assert str(path) in str(exc.value) and "corrupt" not in str(exc.value)
    err = _cli_error(capsys, "--out", str(held_open), *MORE)
    assert "another process holds the shard open" in err and str(path) in err


def _as_other_user() -> list[str]:
    """A prefix that runs a command as a user who cannot write what root's chmod made read-only ([] if not root)."""
    if os.geteuid() != 0:
        return []
    setpriv = shutil.which("setpriv")
    if setpriv is None:
        pytest.skip("running as root without setpriv: chmod cannot make a folder read-only for this process")
    return [setpriv, "--reuid=65534", "--regid=65534", "--clear-groups"]


def test_a_valid_shard_in_a_read_only_folder_reads_and_the_collector_says_read_only(source: Path) -> None:
    """Run as a user who cannot write (under root, 'nobody': root's writes ignore chmod): a read-only folder, and a
    read-only shard in a writable folder. Readers read both; the collector and the writer say what is read-only.
    """
    base = Path(tempfile.mkdtemp(prefix="g2v-readonly-", dir="/tmp"))  # a folder the other user can reach
    try:
        folder, writable = base / "data", base / "writable"
        for f in (folder, writable):
            shutil.copytree(source, f)
            for p in f.iterdir():
                p.chmod(0o444)
        folder.chmod(0o555)
        writable.chmod(0o777)
        base.chmod(0o755)
        before = {f: _hashes(f) for f in (folder, writable)}
        probe = textwrap.dedent(f"""
            from g2v_envs.collect import cli
            from g2v_envs.data import TripletDataset
            from g2v_envs.shard_checks import ShardPermissionError
            from g2v_envs.shards import ShardWriter, TripletShapes, read_shard_info
            for folder in ({str(folder)!r}, {str(writable)!r}):
                with TripletDataset(folder) as data:
                    print("read", len(data), data[0].pregrasp.shape, flush=True)
                path = folder + "/shard-00000.h5"
                try:
                    ShardWriter.open(path, read_shard_info(path).config, TripletShapes(32, 32, 4))
                except ShardPermissionError as e:
                    print("writer:", e, flush=True)
                try:
                    cli(["--out", folder, {", ".join(repr(a) for a in MORE)}])
                except SystemExit as e:
                    print("exit", e.code, flush=True)
            try:
                cli(["--out", {str(folder / "new")!r}, {", ".join(repr(a) for a in MORE)}])
            except SystemExit as e:
                print("exit", e.code, flush=True)
        """)
        env = {**os.environ, "PYTHONPATH": str(ROOT), "HOME": str(base)}
        result = subprocess.run([*_as_other_user(), sys.executable, "-c", probe], capture_output=True, text=True,
                                cwd=base, env=env, timeout=300)
        out, err = result.stdout, result.stderr
        assert out.count(f"read {N} (32, 32, 3)") == 2, err  # readers read them as they are
        assert out.count("exit 2") == 3, err
        for f in (folder, writable):
            assert (f"writer: {shard_path(f, 0)}: cannot write the shard: the file is read-only (mode 0o444), and "
                    "g2v-collect appends to it to resume") in out
        assert f"--out {folder}: the folder is read-only" in err
        assert f"--out {folder / 'new'}: its nearest existing folder {folder} is read-only" in err
        assert not (folder / "new").exists()
        assert f"{shard_path(writable, 0)}: cannot write the shard: the file is read-only" in err
        for word in ("corrupt", "delete", "Traceback"):
            assert word not in out and word not in err
        assert {f: _hashes(f) for f in (folder, writable)} == before
    finally:
        for p in [base, *base.rglob("*")]:
            p.chmod(0o755)
        shutil.rmtree(base)


# ------------------------------------------------------------------------------------------------------------------
# defect 3: checksums; a resume verifies what it keeps; a read error names shard, dataset and index


@pytest.mark.parametrize(("name", "row", "where"), [
    ("pregrasp", 2, "index 2"),
    ("object_id", 4, "index 0 (the chunk of indices 0-5)"),
])
def test_a_flipped_byte_in_a_record_is_named_by_the_readers(copy: Path, name: str, row: int, where: str) -> None:
    from g2v_sb3.representation.triplets import load_triplets

    path = shard_path(copy, 0)
    _flip(path, _chunk_offset(path, name, row) + 8 * (row % 256 if name == "object_id" else 1))
    before = _hashes(copy)
    expected = f"{path}: dataset '{name}', {where}: the record fails its checksum"
    if name == "pregrasp":  # the ids are fine: the dataset opens, and the bad image fails when read
        with TripletDataset(copy) as data:
            assert data[1].pregrasp.shape == (32, 32, 3)
            with pytest.raises(ShardCorruptError) as exc:
                data.batch(np.arange(N))
            assert expected in str(exc.value)
    with pytest.raises(ShardCorruptError) as exc:
        load_triplets(copy)
    assert expected in str(exc.value)
    assert _hashes(copy) == before


@pytest.mark.parametrize("name", ["pregrasp", "mask", "object_id", "held_objects", "bins/n_triplets"])
def test_a_resume_refuses_to_extend_a_shard_with_a_corrupt_record(copy: Path, name: str,
                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    path = shard_path(copy, 0)
    _flip(path, _chunk_offset(path, name, 1) + 3)
    before = _hashes(copy)
    err = _cli_error(capsys, "--out", str(copy), *MORE)
    assert f"{path}: dataset '{name}'" in err and "index" in err and "fails its checksum" in err
    assert "move it out of the folder" in err and "The shard was not extended, nor changed" in err
    assert _hashes(copy) == before


def _without_checksums(path: Path) -> None:
    """Rewrite a shard as a collector before checksums wrote it: the same datasets, no fletcher32 filter."""
    old = path.with_suffix(".old")
    path.rename(old)
    with h5py.File(old, "r") as src, h5py.File(path, "w") as dst:
        def copy(name: str, obj: object) -> None:
            if isinstance(obj, h5py.Dataset):
                dst.create_dataset(name, data=obj[()], maxshape=obj.maxshape, chunks=obj.chunks,
                                   compression=obj.compression, fillvalue=obj.fillvalue)
        src.visititems(copy)
        for key, value in src.attrs.items():
            dst.attrs[key] = value
    old.unlink()


def test_an_old_shard_without_checksums_reads_resumes_and_is_verified_where_it_can_be(
        copy: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = shard_path(copy, 0)
    _without_checksums(path)
    with h5py.File(path, "r") as f:
        assert not f["object_id"].fletcher32
        object_ids = f["object_id"][:]
    with TripletDataset(copy) as data:
        assert data.object_id.tolist() == object_ids.tolist()
    bad = tmp_path / "bad"
    shutil.copytree(copy, bad)
    cli(["--out", str(copy), *MORE])  # an intact old shard resumes
    assert f"{N + 2}/{N + 2} triplets" in capsys.readouterr().out
    # A flipped byte in an uncompressed id of an old shard: no checksum, but the id is not one of the bin's objects.
    _flip(shard_path(bad, 0), _chunk_offset(shard_path(bad, 0), "object_id", 0) + 8 * 3)
    before = _hashes(bad)
    err = _cli_error(capsys, "--out", str(bad), *MORE)
    assert f"{shard_path(bad, 0)}: dataset 'object_id', index 3: " in err and "so the shard is corrupt" in err
    assert _hashes(bad) == before


# ------------------------------------------------------------------------------------------------------------------
# defect 6: workers capped at the work there is; absurd counts refused


def test_workers_without_a_share_start_nothing_and_write_no_shard(tmp_path: Path, copy: Path,
                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "many"
    summary = collect(out, CollectConfig(n_grasps=2, n_workers=10_000, **SMALL), show_progress=False)
    assert [w.worker for w in summary.workers] == [0, 1] and summary.n_triplets == 2
    assert sorted(p.name for p in out.glob(SHARD_GLOB)) == ["shard-00000.h5", "shard-00001.h5"]
    # A shard of that collection among a one-worker collection's: the message names the count it was made with.
    shutil.copy(shard_path(out, 1), shard_path(copy, 1))
    before = _hashes(copy)
    err = _cli_error(capsys, "--out", str(copy), *ARGS)
    assert ("the shard of worker 1 of a collection made with --workers 10000, which this run (--workers 1) has no "
            "worker for; rerun with --workers 10000") in err
    assert _hashes(copy) == before


@pytest.mark.parametrize(("workers", "grasps", "message"), [
    (MAX_WORKERS + 1, 10**6, f"--workers {MAX_WORKERS + 1}: expected at most {MAX_WORKERS}"),
    (MAX_WORKERS_PER_CPU * available_cpus() + 1, 10**6,
     f"--workers {MAX_WORKERS_PER_CPU * available_cpus() + 1}: would start "
     f"{MAX_WORKERS_PER_CPU * available_cpus() + 1} worker processes"),
])
def test_absurd_worker_counts_are_refused(tmp_path: Path, workers: int, grasps: int, message: str,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    err = _cli_error(capsys, "--out", str(tmp_path / "out"), "--n-grasps", str(grasps), "--workers", str(workers))
    assert message in err
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------------------------------------------------------------
# defect 7: workers exit when the main process dies


def test_killing_the_main_process_ends_its_workers_and_a_rerun_resumes(tmp_path: Path) -> None:
    psutil = pytest.importorskip("psutil")
    out = tmp_path / "killed"
    args = [sys.executable, "-m", "g2v_envs.collect", "--out", str(out), "--n-grasps", "80", "--workers", "2",
            "--seed", "3", "--image-size", "32", "--n-objects", "4", "--grasps-per-bin", "3", "--no-progress"]
    # No pipes: a reader of the workers' inherited stdout would wait for them, and so hide an orphan.
    proc = subprocess.Popen(args, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        workers: list = []
        while time.monotonic() < deadline and proc.poll() is None:
            workers = spawned_workers(psutil, proc.pid)
            if len(workers) == 2 and any(out.glob(SHARD_GLOB)):
                break
            time.sleep(0.05)
        assert proc.poll() is None and len(workers) == 2, "the run ended before its workers could be orphaned"
        os.kill(proc.pid, signal.SIGKILL)  # the main process alone: its workers are not signalled
        proc.wait(timeout=30)
        _, alive = psutil.wait_procs(workers, timeout=3)  # PDEATHSIG: at once; the watch: 0.5 s
        assert not alive, f"workers {[p.pid for p in alive]} outlived their parent"
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    result = subprocess.run(args, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert "80/80 triplets" in result.stdout
    with TripletDataset(out) as data:
        assert len(data) == 80


# ------------------------------------------------------------------------------------------------------------------
# defects 10 and 11: the collector's folder and arguments


def test_an_out_that_is_a_file_or_under_one_or_empty_is_refused(tmp_path: Path,
                                                                capsys: pytest.CaptureFixture[str]) -> None:
    file = tmp_path / "a-file"
    file.write_bytes(b"keep me")
    err = _cli_error(capsys, "--out", str(file), *ARGS)
    assert f"--out {file}: is a file, expected a folder" in err
    err = _cli_error(capsys, "--out", str(file / "sub" / "dir"), *ARGS)
    assert f"--out {file / 'sub' / 'dir'}: lies under {file}, which is a file" in err
    assert "expected a folder name" in _cli_error(capsys, "--out", "", *ARGS)
    assert file.read_bytes() == b"keep me"
    with pytest.raises(FolderError, match="expected a folder name"):
        collect("", CollectConfig(n_grasps=1))


def test_a_read_only_out_folder_is_refused_by_the_folder_check(tmp_path: Path) -> None:
    if os.geteuid() == 0:
        pytest.skip("root passes os.access's write check; the read-only folder probe above runs as 'nobody'")
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        with pytest.raises(FolderError, match="the folder is read-only"):
            check_out_folder(folder)
        with pytest.raises(FolderError, match="its nearest existing folder"):
            check_out_folder(folder / "new")
    finally:
        folder.chmod(0o755)


@pytest.mark.parametrize(("extra", "message"), [
    (["--time-limit", "nan"], "--time-limit nan: expected a positive, finite number of seconds"),
    (["--time-limit", "inf"], "--time-limit inf: expected a positive, finite number of seconds"),
    (["--time-limit", "-1"], "--time-limit -1.0: expected a positive, finite number of seconds"),
    (["--time-limit", "0"], "--time-limit 0.0: expected"),
    (["--ray-address", "auto"], "--ray-address 'auto' is used only with --backend ray"),
])
def test_meaningless_collector_options_are_refused(tmp_path: Path, extra: list[str], message: str,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    assert message in _cli_error(capsys, "--out", str(tmp_path / "out"), *ARGS, *extra)
    assert not (tmp_path / "out").exists()


def test_a_renamed_shard_is_named_as_renamed(copy: Path, capsys: pytest.CaptureFixture[str]) -> None:
    shard_path(copy, 0).rename(shard_path(copy, 1))
    before = _hashes(copy)
    err = _cli_error(capsys, "--out", str(copy), *ARGS)
    assert f"{shard_path(copy, 1)}: holds worker 0's triplets, but worker 0's shard is named shard-00000.h5" in err
    assert _hashes(copy) == before


def test_every_shard_error_is_a_value_error() -> None:
    for error in (ShardCorruptError, ShardBusyError, ShardPermissionError):
        assert issubclass(error, ShardError) and issubclass(error, ValueError)
    assert issubclass(FolderError, ValueError)


def test_an_evaluation_never_skips_a_corrupt_split_and_max_triplets_below_one_is_refused(copy: Path) -> None:
    """Only a split with no triplet is left out of the evaluation sets; a shard failing its checksum is an error
    naming it (it used to be skipped as if the split were empty). ``max_triplets=-1`` read N-1 triplets."""
    from g2v_sb3.representation.evaluate import evaluation_sets
    from g2v_sb3.representation.triplets import load_triplets

    assert set(evaluation_sets([copy])) == {"seen"}  # a train-split collection: no novel set, no error
    with pytest.raises(ValueError, match=r"max_triplets=-1: expected an integer >= 1"):
        load_triplets(copy, max_triplets=-1)
    assert len(load_triplets(copy, max_triplets=N - 1)) == N - 1
    path = shard_path(copy, 0)
    _flip(path, _chunk_offset(path, "pregrasp", 2) + 8)
    with pytest.raises(ShardCorruptError, match="dataset 'pregrasp', index 2"):
        evaluation_sets([copy])
