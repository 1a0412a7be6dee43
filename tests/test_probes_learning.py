"""Issue 48's probes of the learning side, as a careless or unlucky user meets them: each bad input or broken file
gets an error naming the file, setting or value and what was expected, and the files on disk stay as they were.

Real parts throughout: a real tiny collection and training run, real Algorithm 1 loops (tiny budgets), a real NaN
goal on the shipped embedding.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest
import torch

from g2v_envs.collect import CollectConfig, collect
from g2v_sb3.representation import evaluate as evaluate_cli
from g2v_sb3.representation import train as train_cli
from g2v_sb3.representation.train import TrainConfig, train
from g2v_sb3.runfiles import RunFileError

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


@pytest.mark.parametrize("n", ["0", "-1"])
def test_eval_cli_refuses_a_max_triplets_below_one(n: str, tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    status, err = _cli(evaluate_cli.cli, ["--model", "pretrained", "--data", str(tmp_path), "--max-triplets", n],
                       capsys)
    assert status == 2 and f"--max-triplets={n}: expected an integer >= 1" in err
