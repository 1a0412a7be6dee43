"""What reads the shipped embedding names the weights it was made with: a policy file pairs its critic with them
again, an Algorithm 1 run records them, and files saved before they did read the weights they were made with."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from g2v_sb3 import Grasp2Vec
from g2v_sb3.instance.algorithm1 import LoopConfig, make_critic
from g2v_sb3.instance.critic import InstanceGraspPolicy
from g2v_sb3.representation.embedding import (
    DEFAULT_EMBEDDINGS,
    LEGACY_EMBEDDINGS,
    PRETRAINED_IMAGE_SIZES,
    PRETRAINED_NAMES,
    check_embedding_name,
)


def _same_weights(a: Grasp2Vec, b: Grasp2Vec) -> bool:
    other = b.state_dict()
    return all(torch.equal(v, other[k]) for k, v in a.state_dict().items())


def test_pretrained_models_carry_their_name_and_other_models_none() -> None:
    assert Grasp2Vec.pretrained().pretrained_name == DEFAULT_EMBEDDINGS[64]
    assert Grasp2Vec.pretrained(image_size=96).pretrained_name == DEFAULT_EMBEDDINGS[96]
    assert Grasp2Vec.pretrained(name="mixloc_64").pretrained_name == "mixloc_64"
    assert Grasp2Vec().pretrained_name is None
    assert Grasp2Vec.load(PRETRAINED_NAMES["mixloc_64"]).pretrained_name is None  # a file: not known to be shipped
    # every name ends in the scene size its weights read, and the table says so
    for name, size in PRETRAINED_IMAGE_SIZES.items():
        assert Grasp2Vec.load(PRETRAINED_NAMES[name]).config.image_size == size, name


def test_embedding_names_are_checked_against_the_scene_size() -> None:
    assert check_embedding_name("paper44_96", 96) == "paper44_96"
    with pytest.raises(ValueError, match=r"embedding='nope': the shipped weights are \["):
        check_embedding_name("nope")
    with pytest.raises(ValueError, match=r"embedding='paper44_96' reads 96 px scenes, not image_size=64"):
        check_embedding_name("paper44_96", 64)


def test_a_policy_file_loads_with_the_embedding_it_was_saved_with(tmp_path: Path) -> None:
    config = LoopConfig(bins=2, bins_per_chunk=1)
    mixloc = Grasp2Vec.pretrained(name="mixloc_64")
    path = InstanceGraspPolicy(make_critic(config), mixloc, 8, 2, 1).save(tmp_path / "p.pt")
    assert _same_weights(InstanceGraspPolicy.load(path).model, mixloc)
    assert InstanceGraspPolicy.load(path).model.pretrained_name == "mixloc_64"
    # a file saved before files named their embedding was made with the legacy default of its scene size
    blob = torch.load(path, weights_only=False)
    del blob["embedding"]
    torch.save(blob, tmp_path / "old.pt")
    old = InstanceGraspPolicy.load(tmp_path / "old.pt").model
    assert old.pretrained_name == LEGACY_EMBEDDINGS[64] == "paper44_64"
    assert _same_weights(old, Grasp2Vec.pretrained(name="paper44_64"))
    # a model that is not shipped cannot be guessed: it must be passed again
    unshipped = Grasp2Vec()
    path = InstanceGraspPolicy(make_critic(config), unshipped, 8, 2, 1).save(tmp_path / "own.pt")
    with pytest.raises(ValueError, match="own.pt was saved with a grasp2vec model that is not shipped"):
        InstanceGraspPolicy.load(path)
    assert InstanceGraspPolicy.load(path, unshipped).model is unshipped


def test_an_algorithm1_run_records_its_embedding_and_older_runs_read_the_legacy_one() -> None:
    assert LoopConfig().embedding == DEFAULT_EMBEDDINGS[64]
    assert LoopConfig(image_size=96).embedding == DEFAULT_EMBEDDINGS[96]
    pinned = LoopConfig(embedding="mixloc_64")
    saved = json.loads(json.dumps(pinned.to_dict()))
    assert saved["embedding"] == "mixloc_64" and LoopConfig.from_dict(saved) == pinned
    older = {k: v for k, v in LoopConfig().to_dict().items() if k != "embedding"}
    assert LoopConfig.from_dict(older).embedding == "paper44_64"
    assert LoopConfig.with_defaults(older)["embedding"] == "paper44_64"
    assert LoopConfig.from_dict({**older, "image_size": 96}).embedding == "paper44_96"
    with pytest.raises(ValueError, match="embedding='paper44_96' reads 96 px scenes, not image_size=64"):
        LoopConfig(embedding="paper44_96")
    with pytest.raises(ValueError, match="embedding='nope'"):
        LoopConfig(embedding="nope")
