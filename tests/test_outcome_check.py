"""The keep check of LocalisingGrasper (since 1.2.0): the colours of hand-made and real outcome images, the share of
the goal's heatmap peak that left the bin by hand, and the grasper keeping exactly the grasps the check passes."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch

from g2v_envs.scripted import reset_with_outcome_goals, scripted_pose_action
from g2v_sb3 import Grasp2Vec
from g2v_sb3.instance.localise import DEFAULT_KEEP_CHECK, LocalisingGrasper
from g2v_sb3.instance.outcome_check import (
    KEEP_BIAS,
    KEEP_WEIGHTS,
    colour_histogram,
    colour_overlap,
    goal_gone,
    keep_score,
    object_pixels,
)

torch.set_num_threads(1)


def test_object_pixels_leave_out_the_white_background_and_the_grippers_grey() -> None:
    im = np.full((4, 4, 3), 255, np.uint8)
    im[0, 0] = (100, 100, 100)  # the gripper's grey
    im[0, 1] = (135, 135, 135)  # still the gripper's
    im[0, 2] = (180, 180, 180)  # a light grey object
    im[0, 3] = (255, 254, 255)  # not pure white: an object's
    im[1, 0] = (10, 200, 30)
    assert object_pixels(im).sum() == 3 and object_pixels(im)[0, 2] and object_pixels(im)[0, 3]
    # 8 levels a channel: (180, 180, 180) -> bin (5, 5, 5); (255, 254, 255) -> (7, 7, 7); (10, 200, 30) -> (0, 6, 0)
    h = colour_histogram(im)
    expected = np.zeros(512)
    for r, g, b in ((5, 5, 5), (7, 7, 7), (0, 6, 0)):
        expected[(r * 8 + g) * 8 + b] = 1 / 3
    np.testing.assert_allclose(h, expected)
    assert colour_histogram(np.full((4, 4, 3), 255, np.uint8)).sum() == 0.0  # no object: all zeros
    with pytest.raises(ValueError, match=r"image of shape \(4, 4\) and dtype uint8: expected an \(H, W, 3\) uint8"):
        colour_histogram(np.zeros((4, 4), np.uint8))
    with pytest.raises(ValueError, match="levels=7: expected an integer in"):
        colour_histogram(im, levels=7)


def test_real_outcomes_the_empty_gripper_shows_no_object_and_a_held_one_overlaps_itself() -> None:
    env = gym.make("g2v/KukaInstanceGrasp-v0", control="pose", n_objects=3)
    obs, _ = env.reset(seed=4)
    empty = obs["achieved_goal"]  # before a grasp: the empty, closed gripper
    assert object_pixels(empty).sum() == 0
    obs, _, _, _, info = env.step(scripted_pose_action(env))
    assert info["grasp_success"]
    held = obs["achieved_goal"]
    assert object_pixels(held).sum() > 30
    assert colour_overlap(held, held) == pytest.approx(1.0)
    assert colour_overlap(held, empty) == 0.0
    env.close()


def test_goal_gone_is_one_less_the_ratio_of_the_heatmap_peaks_by_hand() -> None:
    model = Grasp2Vec.pretrained()
    env = gym.make("g2v/KukaInstanceGrasp-v0", control="pose", n_objects=4)
    obs, _ = env.reset(seed=2)
    before = obs["observation"]
    with torch.no_grad():
        z = model.embed_outcome(obs["desired_goal"][None]).numpy()[0].astype(np.float64)
    goal = z / np.linalg.norm(z)
    obs, *_ = env.step(scripted_pose_action(env))
    after = obs["observation"]
    with torch.no_grad():
        cells = [float(np.einsum("d,dhw->hw", goal, model.scene_spatial(s[None])[0].numpy()).max())
                 for s in (before, after)]
    assert goal_gone(model, goal, before, after) == pytest.approx(1 - cells[1] / cells[0], abs=1e-5)
    assert goal_gone(model, goal, before, before) == pytest.approx(0.0, abs=1e-6)
    env.close()


def test_keep_score_is_the_weighted_sum_by_hand() -> None:
    assert keep_score(1.0, 0.5) == pytest.approx(9.580 + 0.5 * 13.986 - 4.817)
    assert keep_score(0.0, 0.0) == pytest.approx(KEEP_BIAS)
    # the boundary: a grasp with no colour in common needs 34 % of the peak gone; one with nothing gone an overlap
    # of 0.50
    assert keep_score(0.0, -KEEP_BIAS / KEEP_WEIGHTS[1]) == pytest.approx(0.0, abs=1e-12)
    assert -KEEP_BIAS / KEEP_WEIGHTS[0] == pytest.approx(0.503, abs=1e-3)


class _After(gym.Wrapper):
    """Keeps the scene each grasp left."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.after: list[np.ndarray] = []

    def step(self, action: Any) -> Any:
        out = self.env.step(action)
        self.after.append(out[0]["observation"].copy())
        return out


def test_the_grasper_keeps_exactly_the_grasps_whose_colour_and_gone_pass() -> None:
    """The default check, recomputed by hand for every attempt of real trials (seen and novel bins of 6): the
    attempt's colour and gone are the functions' values on its outcome, the goal and the scenes before and after, it
    was kept iff its score is >= 0, a kept grasp ends the trial, and the cosine is still recorded."""
    assert DEFAULT_KEEP_CHECK == "colour_gone"
    model = Grasp2Vec.pretrained()
    grasper = LocalisingGrasper(model)
    held_seen = 0
    for split, seeds in (("train", range(10_000, 10_004)), ("test", range(20_000, 20_004))):
        env = _After(gym.make("g2v/KukaInstanceGrasp-v0", object_split=split, control="pose", depth=True,
                              n_objects=6))
        for seed in seeds:
            start = reset_with_outcome_goals(env, seed, 1)
            assert start is not None
            obs, info, images, ids = start
            env.after = []
            trial = grasper.run(env, obs, info, goal_images=np.stack(images), goal_objects=ids)
            goal = grasper.goal_embedding(images[0])
            for k, a in enumerate(trial.attempts):
                if not a.grasp_success:
                    assert not a.kept and np.isnan(a.colour) and np.isnan(a.gone)
                    continue
                held_seen += 1
                assert a.colour == pytest.approx(colour_overlap(a.outcome, images[0]))
                assert a.gone == pytest.approx(goal_gone(model, goal, a.scene, env.after[k]), abs=1e-6)
                assert a.kept == (keep_score(a.colour, a.gone) >= 0.0)
                assert np.isfinite(a.similarity)
                assert a.kept == (k == trial.n_attempts - 1 and trial.kept)
        env.close()
    assert held_seen >= 8
