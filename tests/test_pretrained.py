"""The shipped weights load offline and do what the README says on grasps collected now, of objects never trained
on."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from g2v_envs.collect import CollectConfig, collect
from g2v_sb3 import Grasp2Vec
from g2v_sb3.embedding import PRETRAINED_PATH, Grasp2VecConfig
from g2v_sb3.evaluate import evaluate_model
from g2v_sb3.train import recalibrate_batch_norm
from g2v_sb3.triplets import load_triplets


@pytest.fixture(scope="module")
def novel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("novel")
    collect(out, CollectConfig(n_grasps=60, object_split="test", seed=123), show_progress=False)
    return out


def test_pretrained_weights_ship_inside_the_package() -> None:
    assert PRETRAINED_PATH.is_file() and PRETRAINED_PATH.stat().st_size < 10e6
    model, meta = Grasp2Vec.load_with_meta(PRETRAINED_PATH)
    assert meta.config == Grasp2VecConfig() and not model.training
    assert meta.training["steps"] > 1000 and meta.training["train_triplets"] > 10_000


def test_pretrained_model_retrieves_and_localises_novel_objects_far_above_an_untrained_one(novel: Path) -> None:
    data = load_triplets(novel)
    model = Grasp2Vec.pretrained()
    torch.manual_seed(0)
    untrained = Grasp2Vec()
    recalibrate_batch_norm(untrained, data, 16, 0)
    ours, base = evaluate_model(model, data), evaluate_model(untrained.eval(), data)
    # 60 grasps of the 15 test objects: chance retrieval is ~1/15, chance localisation ~1-2 %
    assert ours["retrieval"] >= 0.45 and ours["localisation"] >= 0.5
    assert ours["retrieval"] > base["retrieval"] + 0.2 and ours["localisation"] > base["localisation"] + 0.3
