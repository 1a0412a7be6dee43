"""benchmarks/studies/goal_critic_study.py and its data (goal_critic_data.py): its labels on a hand-made bin
(Algorithm 1's rules and every goal of the set), its measures on hand-made scores and heatmaps, the goal images'
augmentation, and a smoke run on a real collection."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import benchmarks.studies.goal_critic_data as study_data
import benchmarks.studies.goal_critic_study as study
from benchmarks.common import roc_auc as auc
from benchmarks.studies.goal_critic_data import Prepared, cell_top1, held_pairs, label_schemes, top1, tuples_of
from benchmarks.studies.goal_critic_study import augment


def hand_bin() -> Prepared:
    """One bin: goal phase k0 holds object 7, k1 holds nothing, k2 holds 9; instance phase k3 (goal k0) holds 9,
    k4 (goal k2) holds nothing. Outcome embeddings e0 = x, e1 = 0.6 x + 0.8 y, e2 = y (slots 0, 1, 2)."""
    n = 5
    e = np.zeros((n, 128), np.float32)
    e[0, 0] = 1.0
    e[2, :2] = 0.6, 0.8
    e[3, 1] = 1.0
    held = np.full((n, 3), -1, np.int16)
    held[0, 0], held[2, 0], held[3, 0] = 7, 9, 9
    data: dict[str, np.ndarray] = {"bin": np.zeros(n, np.int32), "k": np.arange(n, dtype=np.int16),
            "scene": np.zeros((n, 64, 64, 3), np.uint8), "action": np.zeros((n, 3), np.float32),
            "grasped": np.array([True, False, True, True, False]), "held": held,
            "goal": np.array([-1, 0, 0, 0, 2], np.int16), "goal_phase": np.array([True, True, True, False, False]),
            "outcome": np.zeros((n, 64, 64, 3), np.uint8), "emb": e, "mask": np.full((n, 64, 64), -1, np.int16)}
    return Prepared(data, np.zeros((n, 128, 16, 16), np.float16))


def as_set(t: np.ndarray) -> set[tuple[int, int, float]]:
    return {(int(g), int(s), round(float(r), 6)) for g, s, r in t}


def test_labels_of_a_hand_made_bin() -> None:
    prep = hand_bin()
    assert prep.goal_set == {0: [0, 1]}
    oracle, pl_es = label_schemes()["oracle"], label_schemes()["pl_es"]
    # Algorithm 1's: a hold's own outcome (PL) 1; the commanded goal 1 / 0 by identity (oracle) or its cosine (ES);
    # a failed grasp 0 for its commanded goal.
    base_oracle = {(0, 0, 1.0), (1, 0, 0.0), (2, 0, 0.0), (2, 1, 1.0), (3, 0, 0.0), (3, 2, 1.0), (4, 1, 0.0)}
    assert as_set(tuples_of(prep, oracle, False)) == base_oracle
    base_es = {(0, 0, 1.0), (1, 0, 0.0), (2, 0, 0.6), (2, 1, 1.0), (3, 0, 0.0), (3, 2, 1.0), (4, 1, 0.0)}
    assert as_set(tuples_of(prep, pl_es, False)) == base_es
    # every other goal of the set after each hold (not its own, not the commanded one): k0 against slot 1 (9, not
    # 7; cosine 0.6), k3 against slot 1 (9 = 9; cosine 0.8); k2's only other goal is the commanded one.
    assert as_set(tuples_of(prep, oracle, True)) == base_oracle | {(0, 1, 0.0), (3, 1, 1.0)}
    assert as_set(tuples_of(prep, pl_es, True)) == base_es | {(0, 1, 0.6), (3, 1, 0.8)}


def test_held_pairs_of_a_hand_made_bin() -> None:
    grasps, slots, match, group = held_pairs(hand_bin())
    # only k3 qualifies (k0 and k2 are the goals' own grasps): against goal 7 (slot 0) and goal 9 (slot 1)
    assert grasps.tolist() == [3, 3]
    assert sorted(zip(slots.tolist(), match.tolist(), strict=True)) == [(0, False), (1, True)]
    assert group.tolist() == [3, 3]


def test_auc_and_top1_by_hand() -> None:
    scores = np.array([1.0, 2.0, 3.0, 3.0])
    positive = np.array([False, True, False, True])
    # pairs (pos, neg): 2>1, 2<3, 3>1, 3=3 -> (1 + 0 + 1 + 0.5) / 4
    assert auc(scores, positive) == pytest.approx(0.625)
    assert auc(np.array([0.1, 0.9]), np.array([False, True])) == 1.0
    group = np.array([0, 0, 1, 1])
    # group 0: the positive (2) beats 1; group 1: a tie between 3 (neg, first) and 3 (pos): argmax takes the first
    assert top1(scores, positive, group) == 0.5


def test_cell_top1_reads_the_goal_objects_cells() -> None:
    prep = hand_bin()
    # the scene of record 3 shows object 7 in the top-left cell block and 9 in the bottom-right one
    mask = np.full((64, 64), -1, np.int16)
    mask[:4, :4], mask[60:, 60:] = 7, 9
    prep.data["mask"][:] = mask
    fmap = np.zeros((128, 16, 16), np.float16)
    fmap[0, 0, 0] = 1.0  # channel 0 lights object 7's cell, channel 1 object 9's
    fmap[1, 15, 15] = 1.0
    prep.maps[:] = fmap
    vectors = np.zeros((2, 128), np.float32)
    vectors[0, 0] = 1.0  # goal slot 0 (object 7) looks at channel 0
    vectors[1, 0] = 1.0  # goal slot 1 (object 9) wrongly looks at channel 0 too
    assert cell_top1(prep, vectors, {0: 0, 1: 1}) == 0.5
    vectors[1] = 0.0
    vectors[1, 1] = 1.0
    assert cell_top1(prep, vectors, {0: 0, 1: 1}) == 1.0


def test_augment_shifts_flips_and_scales_within_range() -> None:
    import torch

    gen = torch.Generator().manual_seed(0)
    images = torch.rand(16, 3, 64, 64)
    out = augment(images, gen)
    assert out.shape == images.shape and float(out.min()) >= 0.0 and float(out.max()) <= 1.0
    assert not torch.equal(out, images)
    # a constant image stays constant under shifts and flips: only the brightness factor (0.8-1.2) changes it
    flat = torch.full((8, 3, 64, 64), 0.5)
    ratio = augment(flat, gen) / flat
    per_image = ratio.flatten(1)
    assert torch.allclose(per_image, per_image[:, :1].expand_as(per_image))
    assert float(per_image.min()) >= 0.8 - 1e-6 and float(per_image.max()) <= 1.2 + 1e-6


def test_smoke_run_collects_trains_and_writes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(study_data, "DATA", tmp_path / "data")
    monkeypatch.setattr(study_data, "BINS_PER_FILE", 1)
    out = tmp_path / "study.json"
    study.main(["--collect", "15", "--collect-val", "15", "--workers", "1", "--sizes", "15",
                "--variants", "pooled_all", "factor_all", "--labels", "oracle", "--steps", "4", "--eval-every", "2",
                "--threads", "1", "--out", str(out)])
    results = json.loads(out.read_text())
    assert [(r["variant"], r["labels"]) for r in results["runs"]] == [("pooled_all", "oracle"),
                                                                      ("factor_all", "oracle")]
    data = study_data.load("train")
    assert len(data["bin"]) >= 10 and data["mask"].shape[1:] == (64, 64)
    # the factored critic's match head trains on the held grasps' tuples only: those of the same labels (every
    # goal of the set) less the failed grasps'
    assert 0 < results["runs"][1]["tuples"] < results["runs"][0]["tuples"]
    for r in results["runs"]:
        assert [c["step"] for c in r["curve"]] == [2, 4]
        assert 0.0 <= r["final"]["val_seen"]["cell_top1"] <= 1.0 or np.isnan(r["final"]["val_seen"]["cell_top1"])


def test_located_heat_samples_the_grasp_pixels_cell() -> None:
    import torch

    from benchmarks.studies.goal_critic_study import located_heat

    heat = torch.zeros(2, 16, 16)
    heat[:, 5, 9] = 1.0
    # 64 px images on a 16-cell grid: cell (5, 9) spans rows 20-23 and columns 36-39, its centre (21.5, 37.5)
    at = located_heat(heat, torch.tensor([[21.5, 37.5], [23.5, 37.5]]))
    assert at.tolist() == pytest.approx([1.0, 0.5])  # half a cell below the centre: halfway to the next cell


def test_grasp_pixels_land_on_the_held_object() -> None:
    """The calibration's projection of a grasp's centre lies where the object it lifted was seen (within the
    objects' size), and the fitted inverse map takes those pixels back to the action."""
    from benchmarks.studies.goal_critic_data import grasp_pixels, pixel_to_action_map

    actions = np.array([[-0.5, -0.5, 0.0], [0.0, 0.0, 0.0], [0.6, -0.2, 0.3]], np.float32)
    pixels = grasp_pixels(actions)
    assert pixels.shape == (3, 2) and np.all((pixels > 0) & (pixels < 64))
    # the tray's centre appears near the image's centre; x and y move the pixel along different image axes
    assert np.abs(pixels[1] - 32).max() < 6
    back = np.c_[np.ones(3), pixels] @ pixel_to_action_map()
    np.testing.assert_allclose(back, actions[:, :2], atol=0.03)


def test_pooled_goal_encoder_centres_goals_over_the_batch() -> None:
    """Its batch norm removes what every goal shares. Freshly initialised, the pooled vectors of 32 different images
    differ by about 1 % of their common part (what made the critic blind to the goal); after the norm each channel
    has zero mean over the batch, so only the differences remain."""
    import torch

    from g2v_sb3.instance.critic import GoalGraspCritic, PooledGoalEncoder

    torch.manual_seed(0)
    critic = GoalGraspCritic(conditioning="image", goal_encoder="pooled").train()
    goals = torch.rand(32, 3, 64, 64)
    assert isinstance(critic.goal_encoder, PooledGoalEncoder)
    with torch.no_grad():
        raw = critic.goal_encoder.net(goals).mean(dim=(2, 3))
        v = critic.goal_vector(goals)
    assert float(raw.std(0).mean()) < 0.05 * float(raw.mean(0).abs().mean())
    assert v.shape == (32, 128)
    torch.testing.assert_close(v.mean(0), torch.zeros(128), atol=1e-5, rtol=0)
    assert float(v.std(0).mean()) > 10 * float(v.mean(0).abs().mean())
    assert GoalGraspCritic(goal_encoder="pooled").settings()["goal_encoder"] == "pooled"
    with pytest.raises(ValueError, match="goal_encoder='wide'"):
        GoalGraspCritic(goal_encoder="wide")


@pytest.mark.slow
def test_oracle_labels_teach_the_raw_cnn_critic_to_rank_the_goal_first(tmp_path: Path,
                                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    """Offline, on ~1,500 fresh grasps: the study's critic (the batch-normalised goal CNN, every goal of
    the set labelled) trained by the oracle's labels ranks a held grasp's own goal first among its bin's goals far
    above chance (0.38 on these bins; today's flat goal CNN stays there)."""
    monkeypatch.setattr(study_data, "DATA", tmp_path / "data")
    out = tmp_path / "study.json"
    study.main(["--collect", "1500", "--collect-val", "400", "--workers", "2", "--sizes", "1500",
                "--variants", "pooled_all", "--labels", "oracle", "--steps", "1200", "--eval-every", "400",
                "--out", str(out)])
    run = json.loads(out.read_text())["runs"][0]
    seen = np.mean([c["val_seen"]["top1"] for c in run["curve"][1:]])
    assert run["final"]["val_seen"]["grasps"] >= 40
    assert seen >= 0.55, run["curve"]
