"""``CachedEncoder``: a frozen model's towers, each distinct image computed once."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
import torch

from g2v_sb3 import Grasp2Vec
from g2v_sb3.representation.cache import CachedEncoder


@pytest.fixture(scope="module")
def model() -> Grasp2Vec:
    return Grasp2Vec.pretrained()


def _images(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (n, 64, 64, 3), dtype=np.uint8)


def test_outputs_are_the_towers_and_each_distinct_image_runs_once(model: Grasp2Vec) -> None:
    cached = CachedEncoder(model)
    a, b = _images(3, 0), _images(2, 1)
    batch = np.concatenate([a, a[:1], b, a[2:]])  # 7 images, 5 distinct
    with torch.no_grad():
        direct_map = model.scene_spatial(batch).float()
        direct_z = model.embed_outcome(batch).float()
    got_map = cached.scene_spatial(batch)
    assert cached.misses["scene_spatial"] == 5 and cached.hits["scene_spatial"] == 2
    torch.testing.assert_close(got_map, direct_map, rtol=1e-4, atol=1e-5)  # batch-size rounding at most
    again = cached.scene_spatial(batch[::-1].copy())
    assert cached.misses["scene_spatial"] == 5 and cached.hits["scene_spatial"] == 9  # all from memory now
    assert torch.equal(again, got_map.flip(0))
    torch.testing.assert_close(cached.embed_outcome(batch), direct_z, rtol=1e-4, atol=1e-5)
    assert cached.misses["embed_outcome"] == 5 and len(cached) == 10
    # float tensors (what an SB3 policy hands over) key by their own bytes, apart from uint8 arrays
    as_float = torch.as_tensor(batch).permute(0, 3, 1, 2).float() / 255.0
    torch.testing.assert_close(cached.scene_spatial(as_float), direct_map, rtol=1e-4, atol=1e-5)
    assert cached.misses["scene_spatial"] == 10


def test_the_least_recently_used_go_beyond_max_items_and_a_pickle_forgets(model: Grasp2Vec) -> None:
    cached = CachedEncoder(model, max_items=3)
    imgs = _images(4, 2)
    cached.embed_outcome(imgs[:3])
    cached.embed_outcome(imgs[:1])  # 0 is now the most recent; 1 the least
    cached.embed_outcome(imgs[3:])  # 1 goes
    assert len(cached) == 3
    cached.embed_outcome(imgs[[0, 2, 3]])
    assert cached.misses["embed_outcome"] == 4  # all three kept
    cached.embed_outcome(imgs[[1]])
    assert cached.misses["embed_outcome"] == 5
    copy = pickle.loads(pickle.dumps(cached))
    assert len(copy) == 0 and copy.max_items == 3 and not copy.training
    assert copy.config.image_size == model.config.image_size  # the model's attributes read through


def test_bad_arguments_are_named(model: Grasp2Vec) -> None:
    with pytest.raises(ValueError, match="max_items=0"):
        CachedEncoder(model, max_items=0)
    with pytest.raises(ValueError, match="expected an nn.Module with one of"):
        CachedEncoder(torch.nn.Linear(2, 2))
