"""The shipped weights load offline and do what the README says on grasps collected now, of objects never trained
on."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from g2v_envs.collect import collect
from g2v_envs.protocol import CollectConfig
from g2v_sb3 import Grasp2Vec
from g2v_sb3.representation.embedding import PRETRAINED_NAMES, PRETRAINED_PATH, PRETRAINED_PATHS, Grasp2VecConfig
from g2v_sb3.representation.evaluate import evaluate_model, main, parse_args
from g2v_sb3.representation.train import recalibrate_batch_norm
from g2v_sb3.representation.triplets import load_triplets


@pytest.fixture(scope="module", params=[64, 96], ids=["64px", "96px"])
def novel(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> tuple[int, Path]:
    """60 fresh grasps of novel objects, with scenes of each size weights ship for (outcomes 64 px)."""
    size = int(request.param)
    out = tmp_path_factory.mktemp(f"novel{size}")
    collect(out, CollectConfig(n_grasps=60, object_split="test", seed=123, image_size=size, outcome_size=64),
            show_progress=False)
    return size, out


def test_pretrained_weights_ship_inside_the_package() -> None:
    assert PRETRAINED_PATH.is_file() and PRETRAINED_PATH.stat().st_size < 10e6
    model, meta = Grasp2Vec.load_with_meta(PRETRAINED_PATH)
    assert meta.config == Grasp2VecConfig() and not model.training
    assert meta.training["steps"] > 1000 and meta.training["train_triplets"] > 10_000


def test_weights_ship_for_64_and_96_px_scenes_and_other_sizes_are_a_clear_error() -> None:
    assert sorted(PRETRAINED_PATHS) == [64, 96] and PRETRAINED_PATHS[64] == PRETRAINED_PATH
    for size, path in PRETRAINED_PATHS.items():
        assert path.stat().st_size < 10e6
        model, meta = Grasp2Vec.load_with_meta(path)
        assert (meta.config.image_size, meta.config.outcome_size) == (size, 64)
        assert meta.config.scene == meta.config.outcome == Grasp2VecConfig().scene and not model.training
        assert meta.training["steps"] > 1000 and meta.training["train_triplets"] > 10_000
        assert meta.training["wall_s"] < 45 * 60  # the training budget on this 2-core machine
    assert Grasp2Vec.pretrained(image_size=96).config.image_size == 96
    with pytest.raises(ValueError, match="image_size 80: weights ship for scene images of 64 or 96 px"):
        Grasp2Vec.pretrained(image_size=80)


def test_every_shipped_checkpoint_loads_by_name_and_the_defaults_are_among_them() -> None:
    assert set(PRETRAINED_PATHS.values()) <= set(PRETRAINED_NAMES.values())
    for name, path in PRETRAINED_NAMES.items():
        model = Grasp2Vec.pretrained(name=name)
        reference = Grasp2Vec.load(path).state_dict()
        assert all(torch.equal(v, reference[k]) for k, v in model.state_dict().items()), name
        assert model.config.image_size == int(name.rsplit("_", 1)[1])  # the name ends in its scene size
    with pytest.raises(ValueError, match="name='nope': the shipped weights are"):
        Grasp2Vec.pretrained(name="nope")


def test_pretrained_model_retrieves_and_localises_novel_objects_far_above_an_untrained_one(
        novel: tuple[int, Path]) -> None:
    size, folder = novel
    data = load_triplets(folder)
    model = Grasp2Vec.pretrained(image_size=size)
    torch.manual_seed(0)
    untrained = Grasp2Vec(model.config)
    recalibrate_batch_norm(untrained, data, 16, 0)
    ours, base = evaluate_model(model, data), evaluate_model(untrained.eval(), data)
    # 60 grasps of the 15 test objects: chance retrieval is ~1/15, chance localisation ~1-2 %
    assert ours["retrieval"] >= 0.45 and ours["localisation"] >= 0.5
    assert ours["retrieval"] > base["retrieval"] + 0.2 and ours["localisation"] > base["localisation"] + 0.3


def test_eval_cli_with_pretrained_writes_its_json_in_the_current_folder_not_in_the_package(
        novel: tuple[int, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    size, folder = novel
    if size != 64:
        pytest.skip("one size is enough for where the file goes")
    package_files = sorted(PRETRAINED_PATH.parent.iterdir())
    monkeypatch.chdir(tmp_path)
    results = main(parse_args(["--model", "pretrained", "--data", str(folder), "--threads", "1"]))
    assert results["model"] == str(PRETRAINED_PATHS[64])
    written = json.loads((tmp_path / f"{PRETRAINED_PATHS[64].stem}_eval.json").read_text())
    assert written["sets"]["novel"]["localisation"] == results["sets"]["novel"]["localisation"]
    assert sorted(PRETRAINED_PATH.parent.iterdir()) == package_files
