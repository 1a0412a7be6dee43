"""Physics that grasps: scripted success per split, grasp_success from the gripper, the bin protocol, triplets."""

from __future__ import annotations

from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

from g2v_envs.core import PRESENT_POSITION
from g2v_envs.robot import CLOSED
from g2v_envs.scripted import scripted_pose_action


@pytest.mark.parametrize("split", ["train", "test"])
def test_scripted_grasp_on_the_privileged_pose_succeeds_70_percent(split: str) -> None:
    # A fresh bin per grasp: in a kept bin a failed grasp of the same object repeats identically (the world is
    # deterministic), which measures one bin many times over.
    env = gym.make("g2v/KukaBinGrasp-v0", control="pose", object_split=split)
    env.reset(seed=0)
    n, wins, agree = 100, 0, 0
    for _ in range(n):
        _, reward, terminated, _, info = env.step(scripted_pose_action(env))
        assert terminated
        wins += int(reward)
        # The gripper's own signal agrees with the simulation's truth about what was lifted.
        agree += int(info["grasp_success"] == (info["grasped_object"] >= 0))
        env.reset()
    env.close()
    assert wins / n >= 0.70, f"scripted success {wins / n:.2f} on {split}"
    assert agree / n >= 0.90


def test_random_pose_grasps_mostly_miss_and_misses_show_the_empty_gripper() -> None:
    env = gym.make("g2v/KukaInstanceGrasp-v0", control="pose", n_objects=3, image_size=32)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    misses = 0
    for _ in range(12):
        obs, reward, _, _, info = env.step(rng.uniform(-1, 1, 3).astype(np.float32))
        if not info["grasp_success"]:
            misses += 1
            assert reward == 0.0
            assert obs["achieved_goal"].tobytes() == env.unwrapped.world.empty_outcome.tobytes()
            # A miss is not rendered (the image would be the empty gripper's): check that the camera agrees.
            w = env.unwrapped.world
            w.robot.teleport(PRESENT_POSITION, 0.0, CLOSED)
            assert w.render_outcome().tobytes() == w.empty_outcome.tobytes()
        else:
            assert obs["achieved_goal"].tobytes() != env.unwrapped.world.empty_outcome.tobytes()
        env.reset()
    env.close()
    assert misses >= 6


def test_stopping_the_lift_of_fingers_shut_on_nothing_changes_no_outcome_and_saves_physics() -> None:
    # The reference runs every grasp's full lift. Seeded bins make both runs identical up to the moment the fingers
    # shut, so each pair of grasps must end the same way (and hold the same object).
    results, cost = {}, {}
    for stop in (True, False):
        env = gym.make("g2v/KukaBinGrasp-v0", control="pose", n_objects=5, image_size=32)
        w = env.unwrapped.world
        w.timing = replace(w.timing, stop_lift_when_shut=stop)
        rng = np.random.default_rng(0)
        results[stop], cost[stop] = [], 0
        for seed in range(16):
            env.reset(seed=seed)
            action = scripted_pose_action(env) if seed % 4 == 0 else rng.uniform(-1, 1, 3).astype(np.float32)
            before = w.sim.substeps
            _, _, _, _, info = env.step(action)
            cost[stop] += w.sim.substeps - before
            results[stop].append((info["grasp_success"], info["grasped_object"]))
        env.close()
    assert results[True] == results[False]
    assert 0 < sum(s for s, _ in results[True]) < 16
    assert cost[True] < 0.9 * cost[False], cost


def test_triplet_is_consistent_and_the_goal_is_in_the_bin() -> None:
    env = gym.make("g2v/KukaInstanceGrasp-v0", control="pose", n_objects=4)
    found = 0
    for seed in range(8):
        obs, info = env.reset(seed=seed)
        goal = env.unwrapped.goal_object
        assert goal in info["object_ids"]
        _, reward, _, _, info = env.step(scripted_pose_action(env))
        mask = info["pregrasp_mask"]
        assert mask.shape == info["pregrasp_scene"].shape[:2]
        assert set(np.unique(mask)) - {-1} <= set(info["object_ids"].tolist())
        if info["grasp_success"]:
            found += 1
            grasped = info["grasped_object"]
            assert (mask == grasped).sum() > 0, "the grasped object was visible before the grasp"
            assert grasped not in env.unwrapped.world.scene.in_bin, "it left the bin for the post-grasp scene"
            assert info["pregrasp_scene"].tobytes() != info["postgrasp_scene"].tobytes()
            assert reward == float(grasped == goal)
    env.close()
    assert found >= 4


@pytest.mark.parametrize("after_grasp", ["return", "remove"])
def test_the_same_bin_goes_on_for_ten_grasps(after_grasp: str) -> None:
    env = gym.make("g2v/KukaBinGrasp-v0", control="pose", n_objects=6, episodes_per_bin=10, after_grasp=after_grasp)
    _, info = env.reset(seed=3)
    remaining = set(info["object_ids"].tolist())
    assert len(remaining) == 6
    n_grasped = 0
    failed: set[int] = set()
    for _ in range(9):  # the tenth reset starts a new bin
        # A failed grasp would repeat identically in the deterministic world: aim elsewhere next time.
        world = env.unwrapped.world
        candidates = [o for o in world.scene.in_bin if o not in failed] or world.scene.in_bin
        target = max(candidates, key=lambda o: world.grasp_pose_of(o)[3])
        _, _, _, _, info = env.step(scripted_pose_action(env, target))
        grasped = info["grasped_object"]
        n_grasped += int(grasped >= 0)
        if grasped != target:
            failed.add(target)
        if after_grasp == "remove" and grasped >= 0:
            remaining.discard(grasped)
        _, info = env.reset()
        now = set(info["object_ids"].tolist())
        if not remaining:
            break  # an emptied bin is followed by a new one
        # A kept bin holds its own objects (less any that fell over a wall), without the removed ones.
        assert now <= remaining
        if after_grasp == "return":
            assert len(now) >= 5
        remaining = now
    env.close()
    assert n_grasped >= 4


def test_scripted_action_aims_at_the_highest_object_not_excluded() -> None:
    env = gym.make("g2v/KukaBinGrasp-v0", control="pose", n_objects=4)
    env.reset(seed=2)
    world = env.unwrapped.world
    by_height = sorted(world.scene.in_bin, key=lambda o: world.grasp_pose_of(o)[3], reverse=True)
    first = scripted_pose_action(env)
    np.testing.assert_array_equal(first, scripted_pose_action(env, by_height[0]))
    np.testing.assert_array_equal(scripted_pose_action(env, exclude={by_height[0]}),
                                  scripted_pose_action(env, by_height[1]))
    np.testing.assert_array_equal(scripted_pose_action(env, exclude=set(by_height)), first)
    with pytest.raises(ValueError, match="object_id=-5"):
        scripted_pose_action(env, -5)
    env.close()
