"""The grasp2vec embedding: loss against a numpy reference, heatmaps, checkpoints, metrics, and a real (tiny)
training run on collected triplets."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from g2v_envs.collect import collect
from g2v_envs.protocol import CollectConfig
from g2v_sb3 import Grasp2Vec, grasp2vec_loss
from g2v_sb3.representation.embedding import CheckpointError, Grasp2VecConfig, heatmap_argmax, upsample_heatmap
from g2v_sb3.representation.losses import grasp2vec_loss_terms, localisation_loss, npairs_loss
from g2v_sb3.representation.metrics import (
    embed_triplets,
    localisation_hits,
    outcome_neighbour_accuracy,
    retrieval_accuracy,
)
from g2v_sb3.representation.resnet import RESNET50, SMALL, SMALL_STRIDE2, ResNetConfig, ResNetTrunk
from g2v_sb3.representation.train import BatchSampler, TrainConfig, train
from g2v_sb3.representation.triplets import Triplets, _shift, load_triplets, split_by_bin


def _np_npairs(a: np.ndarray, p: np.ndarray, lam: float) -> float:
    """Slow reference: a loop over anchors of -log softmax, plus lam * mean squared norms."""
    total = 0.0
    for i in range(a.shape[0]):
        logits = np.array([a[i] @ p[j] for j in range(p.shape[0])])
        m = logits.max()
        total += -(logits[i] - m - np.log(np.exp(logits - m).sum()))
    reg = np.mean([x @ x for x in a]) + np.mean([x @ x for x in p])
    return total / a.shape[0] + lam * reg


def test_loss_matches_a_numpy_reference_in_both_directions() -> None:
    rng = np.random.default_rng(0)
    pre, post, out = (rng.uniform(0, 2, (16, 32)) for _ in range(3))
    t = [torch.tensor(x) for x in (pre, post, out)]
    terms = grasp2vec_loss_terms(*t)
    a = pre - post
    assert float(terms.anchor_to_outcome) + float(terms.regularizer) == pytest.approx(_np_npairs(a, out, 5e-4))
    assert float(terms.outcome_to_anchor) + float(terms.regularizer) == pytest.approx(_np_npairs(out, a, 5e-4))
    assert float(terms.regularizer) == pytest.approx(5e-4 * ((a**2).sum(1).mean() + (out**2).sum(1).mean()))
    expected = _np_npairs(a, out, 5e-4) + _np_npairs(out, a, 5e-4)
    assert float(grasp2vec_loss(*t)) == pytest.approx(expected)
    assert float(npairs_loss(t[0] - t[1], t[2])) == pytest.approx(_np_npairs(a, out, 5e-4))
    # the two directions differ on random data (the loss is not one softmax counted twice)
    assert abs(float(terms.anchor_to_outcome) - float(terms.outcome_to_anchor)) > 1e-3


def test_loss_rejects_mismatched_shapes() -> None:
    with pytest.raises(ValueError, match="expected one"):
        grasp2vec_loss(torch.zeros(4, 8), torch.zeros(4, 8), torch.zeros(4, 9))
    with pytest.raises(ValueError, match=r"\[batch, dim\]"):
        grasp2vec_loss(torch.zeros(4), torch.zeros(4), torch.zeros(4))


def test_localisation_loss_by_hand_and_against_a_loop() -> None:
    # One feature, two cells: the object (feature 2) is in cell 0 of the pre-grasp scene and gone after.
    o = torch.tensor([[1.0]])
    pre = torch.tensor([[[[2.0, 0.0]]]])
    post = torch.zeros(1, 1, 1, 2)
    # softplus(log(e^0 + e^0) - log(e^2 + e^0)) = log(1 + 2 / (e^2 + 1))
    assert float(localisation_loss(o, pre, post, 1.0)) == pytest.approx(np.log(1 + 2 / (np.e**2 + 1)))
    # at T = 2 the object's cell reads 1: log(1 + 2 / (e + 1))
    assert float(localisation_loss(o, pre, post, 2.0)) == pytest.approx(np.log(1 + 2 / (np.e + 1)))
    rng = np.random.default_rng(1)
    out, a, b = rng.normal(size=(5, 3)), rng.uniform(0, 2, (5, 3, 4, 4)), rng.uniform(0, 2, (5, 3, 4, 4))
    ref = []
    for i in range(5):
        h_pre = [out[i] @ a[i, :, r, c] for r in range(4) for c in range(4)]
        h_post = [out[i] @ b[i, :, r, c] for r in range(4) for c in range(4)]
        ref.append(-np.log(np.exp(h_pre).sum() / (np.exp(h_pre).sum() + np.exp(h_post).sum())))
    got = localisation_loss(*(torch.tensor(x) for x in (out, a, b)), temperature=1.0)
    assert float(got) == pytest.approx(np.mean(ref))


def test_localisation_loss_falls_only_when_the_grasped_object_outscores_the_others() -> None:
    # Cell 0 holds the grasped object A in the pre-grasp scene only; cell 1 a distractor B in both scenes.
    def loss(a_response: float, b_response: float) -> float:
        o = torch.tensor([[1.0, 0.0]])  # the outcome's embedding
        pre = torch.zeros(1, 2, 1, 2)
        pre[0, 0, 0, 0], pre[0, 0, 0, 1] = a_response, b_response
        post = pre.clone()
        post[0, :, 0, 0] = 0.0  # A has left the bin
        return float(localisation_loss(o, pre, post, 1.0))

    assert loss(8.0, 1.0) < 0.01  # A's cell dominates both scenes' softmax
    assert loss(1.0, 8.0) > 0.6  # the distractor answers the goal as much in the scene A has left: ~log 2
    assert loss(8.0, 1.0) < loss(4.0, 1.0) < loss(4.0, 4.0) < loss(1.0, 4.0)
    with pytest.raises(ValueError, match=r"\[batch, dim, h, w\]"):
        localisation_loss(torch.zeros(2, 3), torch.zeros(2, 3, 4, 4), torch.zeros(2, 3, 4, 5))
    with pytest.raises(ValueError, match="to match"):
        localisation_loss(torch.zeros(2, 4), torch.zeros(2, 3, 4, 4), torch.zeros(2, 3, 4, 4))
    with pytest.raises(ValueError, match="temperature=0"):
        localisation_loss(torch.zeros(2, 3), torch.zeros(2, 3, 4, 4), torch.zeros(2, 3, 4, 4), 0)


def test_resnet50_towers_have_the_papers_shape() -> None:
    # blocks 1-3 of ResNet-50 v2 at 472 px give 30 x 30 x 1024 (the authors' code); 1/16 of any input
    trunk = ResNetTrunk(RESNET50).eval()
    assert trunk(torch.zeros(1, 3, 96, 96)).shape == (1, 1024, 6, 6)
    n_params = sum(p.numel() for p in trunk.parameters())
    assert 8.0e6 < n_params < 9.0e6  # ResNet-50's stem + conv2_x..conv4_x hold ~8.5 M weights


def test_heatmap_is_the_dot_product_per_cell_and_argmax_maps_to_that_cells_pixels() -> None:
    model = Grasp2Vec().eval()
    rng = np.random.default_rng(1)
    scenes = rng.integers(0, 255, (3, 64, 64, 3), dtype=np.uint8)
    outcomes = rng.integers(0, 255, (3, 64, 64, 3), dtype=np.uint8)
    with torch.no_grad():
        h = model.heatmap(outcomes, scenes)
        q, s = model.embed_outcome(outcomes), model.scene_spatial(scenes)
    assert h.shape == (3, 16, 16)
    assert torch.allclose(h[1, 5, 7], (q[1] * s[1, :, 5, 7]).sum(), rtol=1e-5)
    assert (model.embed_scene(scenes) >= 0).all()  # post-ReLU: non-negative, not normalised
    # a hand-built map with one hot cell (i, j) of a 16 x 16 map over 64 px: the argmax is that cell's centre,
    # pixel (4i, 4j) (see the receptive-field test below)
    for i, j in [(0, 0), (5, 11), (15, 15)]:
        hm = torch.zeros(1, 16, 16)
        hm[0, i, j] = 1.0
        assert tuple(heatmap_argmax(hm, (64, 64))[0]) == (4 * i, 4 * j)
    # non-square images and maps: rows and columns are not swapped
    hm = torch.zeros(1, 4, 8)
    hm[0, 3, 1] = 1.0
    assert tuple(heatmap_argmax(hm, (16, 32))[0]) == (12, 4)
    # two equal neighbours: the peak lies halfway between their centres
    hm = torch.zeros(1, 16, 16)
    hm[0, 6, 6] = hm[0, 6, 7] = 1.0
    assert tuple(heatmap_argmax(hm, (64, 64))[0]) == (24, 26)
    # upsampled maps agree with the cells at their centres
    hm = torch.rand(2, 16, 16)
    up = upsample_heatmap(hm, (64, 64))
    assert up.shape == (2, 64, 64) and torch.allclose(up[:, ::4, ::4], hm, atol=1e-5)
    with pytest.raises(ValueError, match="does not cover"):
        upsample_heatmap(hm, (64, 64), stride=2)


@pytest.mark.parametrize("config", [
    SMALL,
    SMALL_STRIDE2,
    # the paper's stem (7 x 7 convolution, max pooling) and bottleneck strides, narrow so that it runs quickly
    ResNetConfig(stem_channels=4, stem_kernel=7, stem_pool=True, bottleneck=True, widths=(4, 4, 4), blocks=(1, 1, 1),
                 strides=(1, 2, 2)),
])
def test_a_heatmap_cell_is_centred_on_the_pixel_the_argmax_reports(config: ResNetConfig) -> None:
    # With positive weights (no cancellation) and identity batch norm, the input gradient of one output cell is a
    # blob symmetric about the cell's receptive-field centre (up to which input max pooling picks: random inputs,
    # averaged over a batch): its centroid must be the pixel heatmap_argmax maps that cell to.
    trunk = ResNetTrunk(config).eval()
    with torch.no_grad():
        for m in trunk.modules():
            if isinstance(m, torch.nn.Conv2d):
                m.weight.fill_(1.0 / m.weight[0].numel())
    s = config.stride
    size = 24 * s
    torch.manual_seed(0)
    x = (0.25 + 0.5 * torch.rand(16, 3, size, size)).requires_grad_()
    out = trunk(x)
    i, j = 9, 14
    out[:, :, i, j].sum().backward()
    g = x.grad.abs().sum((0, 1))
    rows, cols = torch.meshgrid(torch.arange(size), torch.arange(size), indexing="ij")
    centroid = ((g * rows).sum() / g.sum()).item(), ((g * cols).sum() / g.sum()).item()
    hm = torch.zeros(1, *out.shape[2:])
    hm[0, i, j] = 1.0
    r, c = heatmap_argmax(hm, (size, size), stride=s)[0]
    assert abs(centroid[0] - r) < 0.25 and abs(centroid[1] - c) < 0.25, (centroid, (r, c))


def test_save_load_round_trip_gives_identical_embeddings(tmp_path: Path) -> None:
    torch.manual_seed(0)
    model = Grasp2Vec().eval()
    x = np.random.default_rng(2).integers(0, 255, (2, 64, 64, 3), dtype=np.uint8)
    path = model.save(tmp_path / "m.pt", training={"steps": 3})
    again, meta = Grasp2Vec.load_with_meta(path)
    assert meta.training == {"steps": 3} and meta.config == model.config
    with torch.no_grad():
        assert torch.equal(model.embed_scene(x), again.embed_scene(x))
        assert torch.equal(model.embed_outcome(x), again.embed_outcome(x))


def test_the_stride_2_architecture_has_twice_as_fine_scene_maps_and_round_trips(tmp_path: Path) -> None:
    torch.manual_seed(0)
    model = Grasp2Vec(Grasp2VecConfig.named("small-s2")).eval()
    x = np.random.default_rng(3).integers(0, 255, (2, 64, 64, 3), dtype=np.uint8)
    with torch.no_grad():
        assert model.scene_spatial(x).shape == (2, 128, 32, 32)
        assert model.outcome_spatial(x).shape == (2, 128, 16, 16)
        assert model.heatmap(x, x).shape == (2, 32, 32)
    again = Grasp2Vec.load(model.save(tmp_path / "s2.pt"))
    assert again.config == model.config and again.config.scene.stride == 2
    with torch.no_grad():
        assert torch.equal(model.heatmap(x, x), again.heatmap(x, x))
    with pytest.raises(ValueError, match="small-s2"):
        Grasp2VecConfig.named("small-s3")


def test_checkpoint_errors_name_the_problem(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="no grasp2vec checkpoint"):
        Grasp2Vec.load(tmp_path / "missing.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="not a readable"):
        Grasp2Vec.load(tmp_path / "junk.pt")
    torch.save({"weights": 1}, tmp_path / "foreign.pt")
    with pytest.raises(CheckpointError, match="not a grasp2vec checkpoint"):
        Grasp2Vec.load(tmp_path / "foreign.pt")
    path = Grasp2Vec().save(tmp_path / "m.pt")
    blob = torch.load(path, weights_only=True)
    blob["config"] = Grasp2VecConfig.named("resnet50").to_dict()  # weights of the small towers, config of another
    torch.save(blob, tmp_path / "mismatch.pt")
    with pytest.raises(CheckpointError, match="do not fit"):
        Grasp2Vec.load(tmp_path / "mismatch.pt")
    blob["version"] = 99
    torch.save(blob, tmp_path / "future.pt")
    with pytest.raises(CheckpointError, match="version 99"):
        Grasp2Vec.load(tmp_path / "future.pt")


def test_image_inputs_are_checked() -> None:
    model = Grasp2Vec()
    with pytest.raises(ValueError, match="expected uint8"):
        model.embed_scene(np.zeros((1, 64, 64, 3), np.float32))
    with pytest.raises(ValueError, match=r"\[B, H, W, 3\]"):
        model.embed_scene(np.zeros((1, 3, 64, 64), np.uint8))


def test_metrics_on_hand_made_embeddings() -> None:
    ids = np.array([1, 2, 1, 3])
    outcomes = np.array([[1.0, 0, 0], [0, 1.0, 0], [0.9, 0.1, 0], [0, 0, 1.0]])
    # anchors 0-2 point at outcomes of their object; anchor 3 points at object 2's outcome: 3 of 4 right
    anchors = np.array([[2.0, 0, 0], [0, 1.0, 0], [0.1, 0, 0], [0, 1.0, 0.5]])
    assert retrieval_accuracy(anchors, outcomes, ids) == 0.75
    # by cosine and by dot product anchor 2 retrieves outcome 0 (object 1): correct; by L2 it is nearest outcome 0 too
    assert retrieval_accuracy(anchors, outcomes, ids, "dot") == 0.75
    assert retrieval_accuracy(anchors, outcomes, ids, "l2") == 0.75
    # an outcome with a large norm captures dot-product queries; cosine similarity ranks by direction only
    hub = np.array([[10.0, 0.0], [0.5, 1.0]])
    queries = np.array([[1.0, 0.0], [0.3, 1.0]])  # dot with hub: [10, 0.5], [3, 1.15]
    assert retrieval_accuracy(queries, hub, np.array([1, 2]), "dot") == 0.5
    assert retrieval_accuracy(queries, hub, np.array([1, 2])) == 1.0
    # outcome neighbours: 0 <-> 2 share object 1; 1 and 3 have no same-object neighbour
    assert outcome_neighbour_accuracy(outcomes, ids) == 0.5
    masks = np.full((2, 4, 4), -1, np.int16)
    masks[0, 1, 2] = 7
    masks[1, 0, 0] = 9
    hits = localisation_hits(np.array([[1, 2], [3, 3]]), masks, np.array([7, 9]))
    assert hits.tolist() == [True, False]
    # a false-positive triplet (id -1, nothing was grasped) is a miss wherever its argmax lands, the tray included
    assert localisation_hits(np.array([[0, 0], [3, 3]]), masks, np.array([-1, -1])).tolist() == [False, False]
    # a grasp that lifted two objects (7 and 8): its outcome shows both, and a pixel on either is a hit
    masks[0, 2, 2] = 8
    held = np.array([[7, 8], [9, -1]])
    assert localisation_hits(np.array([[2, 2], [0, 0]]), masks, held).tolist() == [True, True]
    assert localisation_hits(np.array([[2, 2], [0, 0]]), masks, held[:, 0]).tolist() == [False, True]
    assert localisation_hits(np.array([[0, 0], [1, 1]]), masks, held).tolist() == [False, False]  # tray; -1 pad


def test_random_crop_shifts_with_replicated_borders() -> None:
    x = torch.arange(2 * 1 * 6 * 6, dtype=torch.float32).reshape(2, 1, 6, 6)
    y = _shift(x, torch.tensor([1, -2]), torch.tensor([0, 3]))
    ref0 = np.pad(x[0, 0].numpy(), 4, mode="edge")[4 + 1:4 + 1 + 6, 4:4 + 6]
    ref1 = np.pad(x[1, 0].numpy(), 4, mode="edge")[4 - 2:4 - 2 + 6, 4 + 3:4 + 3 + 6]
    assert np.array_equal(y[0, 0].numpy(), ref0) and np.array_equal(y[1, 0].numpy(), ref1)


@pytest.fixture(scope="module")
def triplets_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("triplets")
    collect(out, CollectConfig(n_grasps=12, seed=3, image_size=32, n_objects=4, grasps_per_bin=4),
            show_progress=False)
    return out


def test_a_tiny_training_run_learns_retrieval_on_its_triplets(triplets_dir: Path, tmp_path: Path) -> None:
    data = load_triplets(triplets_dir)
    assert len(data) == 12 and len(np.unique(data.object_id)) >= 6
    untrained = Grasp2Vec(Grasp2VecConfig(image_size=32, outcome_size=32)).eval()
    e0 = embed_triplets(untrained, data)
    before = retrieval_accuracy(e0.pregrasp - e0.postgrasp, e0.outcome, data.object_id)
    config = TrainConfig(data=(str(triplets_dir),), out=str(tmp_path / "m.pt"), steps=120, batch_size=12, lr=1e-3,
                         augment=False, val_fraction=0.0, val_every=0, checkpoint_every=1000, threads=2,
                         progress=False)
    result = train(config)
    e = embed_triplets(result.model, data)
    after = retrieval_accuracy(e.pregrasp - e.postgrasp, e.outcome, data.object_id)
    assert after == 1.0 and before < 0.7
    assert result.summary["final_loss"] < 0.5 * 2 * np.log(12)
    assert Grasp2Vec.load(tmp_path / "m.pt").config.image_size == 32


def test_training_is_seeded_and_resumes_to_the_same_weights(triplets_dir: Path, tmp_path: Path) -> None:
    kw = dict(data=(str(triplets_dir),), batch_size=4, val_fraction=0.25, val_every=0, checkpoint_every=3,
              threads=1, progress=False)
    full = train(TrainConfig(out=str(tmp_path / "a.pt"), steps=6, **kw))  # type: ignore[arg-type]
    again = train(TrainConfig(out=str(tmp_path / "b.pt"), steps=6, **kw))  # type: ignore[arg-type]
    train(TrainConfig(out=str(tmp_path / "c.pt"), steps=3, **kw))  # type: ignore[arg-type]
    resumed = train(TrainConfig(out=str(tmp_path / "c.pt"), steps=6, **kw), resume=True)  # type: ignore[arg-type]
    for other in (again, resumed):
        for (k, v), w in zip(full.model.state_dict().items(), other.model.state_dict().values(), strict=True):
            assert torch.equal(v, w), k
    held = full.summary["heldout_bins"]
    assert held and full.summary["val_triplets"] > 0
    train_idx, val_idx = split_by_bin(load_triplets(triplets_dir), 0.25, 0)
    assert len(set(train_idx) & set(val_idx)) == 0 and len(train_idx) + len(val_idx) == 12


def _localisation_term(model: Grasp2Vec, data: Triplets) -> float:
    model.eval()
    with torch.no_grad():
        o = model.embed_outcome(data.outcome)
        return float(localisation_loss(o, model.scene_spatial(data.pregrasp), model.scene_spatial(data.postgrasp)))


def test_the_localisation_term_trains_from_a_checkpoint_and_falls(triplets_dir: Path, tmp_path: Path) -> None:
    data = load_triplets(triplets_dir)
    kw = dict(data=(str(triplets_dir),), batch_size=12, augment=False, val_fraction=0.0, val_every=0,
              checkpoint_every=1000, threads=2, progress=False)
    start = train(TrainConfig(out=str(tmp_path / "a.pt"), steps=60, lr=1e-3, **kw))  # type: ignore[arg-type]
    # init: the run starts from the checkpoint's weights (a rate too small to move them shows it)
    same = train(TrainConfig(out=str(tmp_path / "b.pt"), steps=2, lr=1e-12, init=str(tmp_path / "a.pt"),
                             **kw))  # type: ignore[arg-type]
    for (k, v), w in zip(start.model.state_dict().items(), same.model.state_dict().values(), strict=True):
        if k.endswith("weight") and v.ndim == 4:
            assert torch.allclose(v, w, atol=1e-8), k
    before = _localisation_term(start.model, data)
    tuned = train(TrainConfig(out=str(tmp_path / "c.pt"), steps=60, lr=1e-3, init=str(tmp_path / "a.pt"),
                              localisation_weight=1.0, **kw))  # type: ignore[arg-type]
    after = _localisation_term(tuned.model, data)
    assert after < 0.5 * before, (before, after)
    assert "localisation" in tuned.summary["history"][-1] and "localisation" not in start.summary["history"][-1]
    e = embed_triplets(tuned.model, data)
    assert retrieval_accuracy(e.pregrasp - e.postgrasp, e.outcome, data.object_id) == 1.0  # retrieval kept
    with pytest.raises(ValueError, match="differs from the one --arch"):
        train(TrainConfig(out=str(tmp_path / "d.pt"), steps=1, arch="small-s2", init=str(tmp_path / "a.pt"),
                          **kw))  # type: ignore[arg-type]
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        train(TrainConfig(out=str(tmp_path / "d.pt"), steps=1, init=str(tmp_path / "none.pt"),
                          **kw))  # type: ignore[arg-type]


def test_a_folder_without_triplets_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="no shard"):
        train(TrainConfig(data=(str(tmp_path),), out=str(tmp_path / "m.pt"), progress=False))


def test_augmentation_moves_and_flips_a_grasps_two_scenes_together() -> None:
    from g2v_sb3.representation.triplets import augment_triplets

    g = torch.Generator().manual_seed(0)
    scenes = torch.rand(32, 3, 16, 16, generator=g)
    pre, post, out = augment_triplets(scenes, scenes.clone(), scenes.clone(), g)
    assert torch.equal(pre, post)  # identical scenes stay identical: the background cancels in pre - post
    assert not torch.equal(pre, out)  # the outcome has its own crop and flips
    pre, post, _ = augment_triplets(scenes, scenes.clone(), scenes.clone(), g, flip_scenes_together=False)
    assert not torch.equal(pre, post)  # the authors' independent flips


def test_bin_grouped_batches_take_k_distinct_grasps_a_bin_and_k_1_is_the_uniform_draw() -> None:
    # 7 bins of 1..7 triplets, keys deliberately not sorted.
    keys = np.array([f"0/0/train/{b}" for b in range(7) for _ in range(b + 1)])
    keys = keys[np.random.default_rng(3).permutation(28)]
    uniform = BatchSampler(keys, 16, 1)
    a, b = np.random.default_rng(5), np.random.default_rng(5)
    assert np.array_equal(uniform(a), b.integers(0, 28, 16))  # the paper's draw, unchanged by the option
    sample = BatchSampler(keys, 16, 4)
    rng = np.random.default_rng(0)
    seen_bins: set[str] = set()
    for _ in range(50):
        idx = sample(rng)
        assert idx.size == 16 and np.unique(idx).size == 16  # never one triplet twice
        bins, counts = np.unique(keys[idx], return_counts=True)
        seen_bins.update(bins.tolist())
        sizes = {k: int((keys == k).sum()) for k in bins}
        # Every bin gives min(4, its size) grasps, except the last one drawn, which fills the batch.
        short = [k for k, c in zip(bins, counts, strict=True) if c != min(4, sizes[k])]
        assert len(short) <= 1 and counts.max() <= 4
    assert len(seen_bins) == 7
    # A batch larger than all the bins' first passes goes round the bins again (distinct triplets still).
    big = BatchSampler(keys, 24, 4)(np.random.default_rng(1))
    assert big.size == 24 and np.unique(big).size == 24


def test_train_config_rejects_bad_settings(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="lr_schedule='linear'"):
        TrainConfig(data=(str(tmp_path),), out=str(tmp_path / "m.pt"), lr_schedule="linear")
    with pytest.raises(ValueError, match="batch_size=1"):
        TrainConfig(data=(str(tmp_path),), out=str(tmp_path / "m.pt"), batch_size=1)
    with pytest.raises(ValueError, match="localisation_weight=-1"):
        TrainConfig(data=(str(tmp_path),), out=str(tmp_path / "m.pt"), localisation_weight=-1.0)


def test_pictures_draw_scenes_and_smaller_outcomes_side_by_side(tmp_path: Path) -> None:
    """The 96 px weights see 96 px scenes and 64 px outcomes: each row pads the outcome to the scene's height."""
    import cv2

    from g2v_sb3.representation.pictures import GREEN, SCALE, save_heatmaps, save_retrievals

    rng = np.random.default_rng(0)
    n, big, small = 3, 24, 16
    mask = np.full((n, big, big), -1, np.int16)
    mask[:, 4:8, 4:8] = 7
    data = Triplets(rng.integers(0, 255, (n, big, big, 3), np.uint8), rng.integers(0, 255, (n, big, big, 3), np.uint8),
                    rng.integers(0, 255, (n, small, small, 3), np.uint8), mask, np.full(n, 7),
                    np.array([f"0/0/train/{k}" for k in range(n)]), np.array([[7, -1]] * n))
    maps = np.zeros((n, big // 4, big // 4), np.float32)
    maps[:, 1, 1] = 1.0  # the cell centred on pixel (4, 4): on the object
    heat = cv2.imread(str(save_heatmaps(tmp_path / "h.png", data, maps)))
    assert heat.shape == (n * (big * SCALE + 4), 3 * big * SCALE + small * SCALE, 3)
    centre = 4 * SCALE + SCALE // 2  # the argmax pixel (4, 4), on the object: a green circle of radius 6 around it
    assert tuple(heat[centre, centre + 6]) == GREEN and tuple(heat[big * SCALE + 4 + centre, centre + 6]) == GREEN
    retr = cv2.imread(str(save_retrievals(tmp_path / "r.png", data, np.arange(n), np.roll(np.arange(n), 1))))
    assert retr.shape == (n * (big * SCALE + 4), 2 * big * SCALE + 2 * small * SCALE, 3)
