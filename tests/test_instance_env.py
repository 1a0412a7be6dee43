"""The instance env's parts for grasping a commanded object on purpose: scene depth and camera calibration checked
against the simulator's true object positions, keeping the bin and the goal across attempts, goals from outside,
the pose action of a world point, and video frames of a step."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from g2v_envs.cameras import CameraCalibration
from g2v_envs.identities import IMAGE_IDENTITIES
from g2v_envs.scripted import scripted_outcome_goals, scripted_pose_action
from tests.conftest import assert_same

KW = {"control": "pose", "n_objects": 5, "depth": True}


def test_depth_and_calibration_put_every_object_pixel_on_its_object() -> None:
    """Back-projected through the calibration, each pixel's depth lands inside the bounding box (grown by 3 mm) of
    the object the segmentation says it shows, and the tray floor's pixels at the floor's height; projecting the
    points again gives the pixels back."""
    env = gym.make("g2v/KukaInstanceGrasp-v0", **KW, camera_randomization=1.0)
    for seed in (0, 1):
        _, info = env.reset(seed=seed)
        cal, depth, mask = info["scene_calibration"], info["scene_depth"], None
        w = env.unwrapped.world
        mask = w.object_mask(w.arm_free_scene().segmentation)
        assert isinstance(cal, CameraCalibration) and depth.shape == (64, 64) and depth.dtype == np.float32
        points = cal.depth_to_points(depth)
        n_checked = 0
        for o in w.scene.in_bin:
            lo, hi = w.sim.get_aabb(w.scene.body_of(o))
            p = points[mask == o]
            n_checked += len(p)
            assert len(p) and np.all((p >= lo - 0.003) & (p <= hi + 0.003)), o
        assert n_checked > 200
        tray = w.arm_free_scene().segmentation == w.scene.tray_body
        floor = points[tray & (np.abs(points[..., 2] - w.floor_z) < 0.01)]
        assert len(floor) > 0.5 * tray.sum()  # most of the tray seen is its floor (the rest: its walls)
        rows, cols = np.indices((64, 64))
        pixels = np.stack([rows.ravel(), cols.ravel()], axis=1)
        np.testing.assert_allclose(cal.points_to_pixels(points.reshape(-1, 3)), pixels, atol=1e-6)
        # The camera sits where its configuration says: distance from the look-at point.
        camera = w.scene_camera
        assert np.linalg.norm(cal.position - np.array(camera.target)) == pytest.approx(camera.distance, abs=1e-4)
    env.close()


def test_same_goal_keeps_the_bin_and_the_goal_and_drops_the_lifted_object_back() -> None:
    env = gym.make("g2v/KukaInstanceGrasp-v0", **KW)
    obs, info = env.reset(seed=3)
    goal, goal_image, bin_objects = info["goal_object"], obs["desired_goal"].copy(), set(info["object_ids"])
    for _ in range(3):  # grasp other objects: each goes back into the bin
        others = [o for o in env.unwrapped.world.scene.in_bin if o != goal]
        _, _, _, _, step_info = env.step(scripted_pose_action(env, object_id=others[0]))
        obs, info = env.reset(options={"same_goal": True})
        assert info["goal_object"] == goal and np.array_equal(obs["desired_goal"], goal_image)
        assert set(info["object_ids"]) == bin_objects and not info["new_bin"]
    # Without the option a new bin and goal are drawn (episodes_per_bin=1).
    _, info = env.reset()
    assert info["new_bin"]
    env.close()


def test_goals_from_outside_command_that_object_and_that_image() -> None:
    env = gym.make("g2v/KukaInstanceGrasp-v0", **KW)
    env.reset(seed=5)
    images, ids = scripted_outcome_goals(env, 2, np.random.default_rng(0))
    assert len(ids) == 2 and ids[0] != ids[1]
    obs, info = env.reset(options={"goal_image": images[1], "goal_object": ids[1]})
    assert info["goal_object"] == ids[1] and np.array_equal(obs["desired_goal"], images[1])
    assert set(ids) <= set(info["object_ids"])  # both were dropped back
    assert IMAGE_IDENTITIES.lookup(images[1]) == (ids[1],)  # an outcome: what it showed when it was made
    obs, info = env.reset(options={"goal_object": ids[0]})
    assert info["goal_object"] == ids[0] and IMAGE_IDENTITIES.lookup(obs["desired_goal"]) == (ids[0],)
    # Grasping the commanded object succeeds, as the step's oracle and compute_reward say alike.
    obs, reward, _, _, info = env.step(scripted_pose_action(env))
    assert reward == float(info["is_success"]) == env.unwrapped.compute_reward(obs["achieved_goal"],
                                                                               obs["desired_goal"], info)
    env.close()


@pytest.mark.parametrize(("options", "match"), [
    ({"same_goal": True, "new_bin": True}, "cannot go with"),
    ({"goal_object": 99999}, "expected one of the bin's objects"),
    ({"goal_object": "red"}, "expected an object id"),
    ({"goal_image": np.zeros((8, 8, 3), np.uint8)}, "expected a uint8 image of shape"),
    ({"colour": "red"}, "expected only"),
])
def test_bad_reset_options_say_what_was_expected(options: dict, match: str) -> None:
    env = gym.make("g2v/KukaInstanceGrasp-v0", **KW)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.reset(options=options)
    with pytest.raises(ValueError, match="no goal to keep yet"):
        gym.make("g2v/KukaInstanceGrasp-v0", **KW).reset(options={"same_goal": True})
    env.close()


def test_pose_action_grasps_the_world_point_it_is_given() -> None:
    env = gym.make("g2v/KukaBinGrasp-v0", control="pose", n_objects=2)
    env.reset(seed=0)
    base = env.unwrapped
    lo, hi = base.pose_workspace
    for x, y, yaw in [(lo[0], lo[1], 0.0), (hi[0], hi[1], np.pi / 2), (0.5 * (lo[0] + hi[0]), lo[1] + 0.01, 2.0)]:
        a = base.pose_action(x, y, yaw)
        xy = lo + (a[:2] + 1.0) * 0.5 * (hi - lo)  # what step() does with the action
        np.testing.assert_allclose(xy, [x, y], atol=1e-6)
        folded = (yaw + np.pi / 2) % np.pi - np.pi / 2
        assert a[2] * np.pi / 2 == pytest.approx(folded, abs=1e-6)
    assert np.all(np.abs(base.pose_action(lo[0] - 1.0, hi[1] + 1.0, 0.0)[:2]) == 1.0)  # clipped
    env.close()


def test_recording_returns_frames_of_the_grasp_and_changes_nothing() -> None:
    runs = []
    for record in (False, True):
        env = gym.make("g2v/KukaInstanceGrasp-v0", **KW)
        env.reset(seed=2)
        action = scripted_pose_action(env)
        if record:
            with env.unwrapped.recording(every_substeps=20, size=48) as frames:
                result = env.step(action)
            assert len(frames) > 10 and all(f.shape == (48, 48, 3) for f in frames)
            # The arm moves through the view: the frames differ.
            assert len({f.tobytes() for f in frames}) > 5
        else:
            result = env.step(action)
        runs.append(result)
        env.close()
    for a, b in zip(runs[0], runs[1], strict=True):
        assert_same(a, b)
