"""The embedding's command lines end to end, as a user runs them: collect, train, evaluate, the Table 1 benchmark."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path
from types import ModuleType, SimpleNamespace

import numpy as np
import pytest

from g2v_sb3.representation.embedding import Grasp2Vec, Grasp2VecConfig
from g2v_sb3.representation.evaluate import check_image_sizes
from g2v_sb3.representation.triplets import load_triplets

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def _run(*args: str, ok: bool = True) -> subprocess.CompletedProcess[str]:
    out = subprocess.run(list(args), cwd=ROOT, capture_output=True, text=True, timeout=600)
    if ok:
        assert out.returncode == 0, out.stderr[-3000:]
    return out


@pytest.fixture(scope="module")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("e2e")
    common = ["--image-size", "32", "--n-objects", "4", "--grasps-per-bin", "3", "--no-progress"]
    _run(str(BIN / "g2v-collect"), "--out", str(root / "train"), "--n-grasps", "12", "--seed", "4", *common)
    _run(str(BIN / "g2v-collect"), "--out", str(root / "test"), "--split", "test", "--n-grasps", "6", "--seed", "5",
         *common)
    _run(str(BIN / "g2v-train-embedding"), "--data", str(root / "train"), "--out", str(root / "m.pt"), "--steps",
         "8", "--batch-size", "4", "--val-fraction", "0.3", "--threads", "1", "--no-progress")
    return root


def test_eval_cli_evaluates_held_out_bins_and_test_objects_and_draws(workdir: Path) -> None:
    out = _run(str(BIN / "g2v-eval-embedding"), "--model", str(workdir / "m.pt"), "--data", str(workdir / "train"),
               str(workdir / "test"), "--out", str(workdir / "eval.json"), "--pictures", str(workdir / "pics"))
    assert "seen" in out.stdout and "novel" in out.stdout
    result = json.loads((workdir / "eval.json").read_text())
    meta = Grasp2Vec.load_with_meta(workdir / "m.pt")[1].training
    # only the held-out bins of the training collection count as "seen": no trained-on scene is evaluated
    assert result["sets"]["seen"]["n_triplets"] == meta["val_triplets"] > 0
    assert result["sets"]["novel"]["n_triplets"] == 6
    for r in result["sets"].values():
        assert 0.0 <= r["retrieval"] <= 1.0 and 0.0 <= r["localisation"] <= 1.0
        assert 0.0 < r["localisation_chance"] < 0.2  # an object covers a small share of a scene
    for name in ("heatmaps_seen.png", "heatmaps_novel.png", "retrievals_seen.png", "retrievals_novel.png"):
        assert (workdir / "pics" / name).stat().st_size > 1000


def test_eval_cli_errors_are_one_clear_line(workdir: Path, tmp_path: Path) -> None:
    out = _run(str(BIN / "g2v-eval-embedding"), "--model", str(tmp_path / "none.pt"), "--data", str(workdir / "test"),
               ok=False)
    assert out.returncode != 0 and "no grasp2vec checkpoint" in out.stderr and "Traceback" not in out.stderr
    out = _run(str(BIN / "g2v-train-embedding"), "--data", str(tmp_path), "--out", str(tmp_path / "m.pt"), ok=False)
    assert out.returncode != 0 and "no shard-*.h5 files" in out.stderr and "Traceback" not in out.stderr


def test_embedding_table_benchmark_writes_json_and_markdown(workdir: Path) -> None:
    out = workdir / "table.json"
    _run(sys.executable, "benchmarks/embedding_table.py", "--model", str(workdir / "m.pt"), "--data",
         str(workdir / "train"), str(workdir / "test"), "--ae-steps", "3", "--ae-model", str(workdir / "ae.pt"),
         "--threads", "1", "--out", str(out))
    result = json.loads(out.read_text())
    assert set(result["rows"]) == {"grasp2vec", "untrained", "autoencoder"}
    assert result["paper"]["retrieval"]["seen"] == 0.88
    table = out.with_suffix(".md").read_text()
    assert "Retrieval (paper) | 88.0% | 64.0%" in table and "ImageNet" in table
    assert "Localization, first lifted object only (grasp2vec) |" in table


def test_held_objects_benchmark_merges_models_into_one_json(workdir: Path, tmp_path: Path) -> None:
    root = tmp_path / "root"
    root.mkdir()
    for name, target in (("train", "train"), ("test", "test"), ("seen_fresh", "train")):
        (root / name).symlink_to(workdir / target)
    out = tmp_path / "held.json"
    for name in ("a", "b"):
        _run(sys.executable, "benchmarks/studies/held_objects_eval.py", "--root", str(root), "--model",
             f"{name}={workdir / 'm.pt'}", "--out", str(out))
    models = json.loads(out.read_text())["models"]
    assert set(models) == {"a", "b"} and models["a"]["novel"] == models["b"]["novel"]
    data = load_triplets(workdir / "train")
    assert models["a"]["seen_fresh"]["n_triplets"] == len(data)  # no training bin left out of a fresh set
    assert models["a"]["seen"]["n_triplets"] < len(data)  # only the model's held-out bins
    for split in ("seen", "novel", "seen_fresh"):
        r = models["a"][split]
        assert r["localisation"] >= r["localisation_first_object"]  # any lifted object includes the first


def test_a_model_is_not_evaluated_on_scenes_of_another_size(workdir: Path) -> None:
    data = load_triplets(workdir / "test")
    trained_on = Grasp2Vec.load_with_meta(workdir / "m.pt")[1].config
    assert (trained_on.image_size, data.pregrasp.shape[1]) == (32, 32)
    check_image_sizes(trained_on, data)  # its own size passes
    with pytest.raises(ValueError, match=r"trained on 64 px scenes and 64 px outcomes; the data hold 32 px scenes"):
        check_image_sizes(Grasp2VecConfig(), data)
    # 'pretrained' picks the shipped weights for the data's scene size, and there are none for 32 px
    out = _run(str(BIN / "g2v-eval-embedding"), "--model", "pretrained", "--data", str(workdir / "test"), ok=False)
    assert out.returncode != 0 and "32 px scenes; weights ship for 64 and 96 px" in out.stderr
    assert "Traceback" not in out.stderr


def _misses_module() -> ModuleType:
    spec = importlib.util.spec_from_file_location("localisation_misses",
                                                  ROOT / "benchmarks" / "studies" / "localisation_misses.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_misses_benchmark_breaks_hits_down_by_contact_clutter_and_area_on_hand_made_masks() -> None:
    misses = _misses_module()
    masks = np.full((3, 8, 8), -1, np.int16)
    masks[0, 1:3, 1:3] = 1
    masks[0, 2, 3] = 2  # touches object 1 (right of its lower-right pixel)
    masks[1, 1:3, 1:3] = 1
    masks[1, 6, 6] = 2  # far from it
    masks[1, 0, 7] = 3
    ids = np.array([1, 1, -1])  # the third is a false positive: left out of every breakdown
    hit = np.array([False, True, False])
    clutter = misses.by_clutter(hit, masks, ids)
    assert clutter["hit_by_contact"] == {"touching_another_object": {"n": 1, "hit": 0.0},
                                         "isolated": {"n": 1, "hit": 1.0}}
    assert clutter["hit_by_objects_in_scene"] == {"2": {"n": 1, "hit": 0.0}, "3": {"n": 1, "hit": 1.0}}
    # 4 px of an 8 x 8 scene is 1/16 of it: 256 px at 64 px
    area = misses.by_area(hit, masks, ids)
    assert area["160-inf"] == {"n": 2, "hit": 0.5} and area["0-40"]["n"] == 0


def test_misses_benchmark_scores_the_heatmap_normalised_per_cell() -> None:
    misses = _misses_module()
    mask = np.full((1, 8, 8), -1, np.int16)
    mask[0, 0:3, 0:3] = 1  # the grasped object, around cell (0, 0) of a stride-4 map
    mask[0, 3:6, 3:6] = 2  # a neighbour around cell (1, 1)
    data = SimpleNamespace(pregrasp=np.zeros((1, 8, 8, 3), np.uint8), mask=mask, object_id=np.array([1]),
                           held=np.array([[1, -1]]))
    maps = np.array([[[2.0, 0.0], [0.0, 3.0]]], np.float32)  # the dot product peaks on the neighbour
    norms = np.array([[[1.0, 1.0], [1.0, 9.0]]], np.float32)  # whose feature is 9x longer
    # cosine: 2 against 3 / 9; over the square root of the norm: 2 against 1
    assert misses.by_heatmap(maps, norms, data, 4) == {"dot": 0.0, "cosine": 1.0, "dot_over_sqrt_norm": 1.0}
    # had the grasp lifted the neighbour too, the outcome would show both, and every variant would be a hit
    data.held = np.array([[1, 2]])
    assert misses.by_heatmap(maps, norms, data, 4) == {"dot": 1.0, "cosine": 1.0, "dot_over_sqrt_norm": 1.0}
