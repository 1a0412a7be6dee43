"""compute_reward: batched, equal to the step reward, and right under SB3's stock HerReplayBuffer."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import HerReplayBuffer
from stable_baselines3.common.vec_env import DummyVecEnv

from g2v_envs.scripted import scripted_pose_action

KW = {"control": "pose", "n_objects": 3, "image_size": 32}


def _episodes(env: gym.Env, n: int, seed: int) -> list[tuple[dict, float, dict]]:
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        obs, _ = env.reset(seed=seed + k)
        # Half scripted (mostly successful grasps), half random (mostly misses).
        action = scripted_pose_action(env) if k % 2 == 0 else rng.uniform(-1, 1, 3).astype(np.float32)
        next_obs, reward, terminated, _, info = env.step(action)
        assert terminated
        out.append((next_obs, reward, info))
    return out


def test_compute_reward_matches_step_reward_single_and_batched() -> None:
    env = gym.make("g2v/KukaInstanceGrasp-v0", **KW)
    episodes = _episodes(env, 6, seed=0)
    base = env.unwrapped
    achieved = np.stack([o["achieved_goal"] for o, _, _ in episodes])
    desired = np.stack([o["desired_goal"] for o, _, _ in episodes])
    infos = np.array([i for _, _, i in episodes], dtype=object)
    rewards = np.array([r for _, r, _ in episodes], dtype=np.float32)
    assert set(rewards) <= {0.0, 1.0}
    for (obs, reward, info) in episodes:
        assert base.compute_reward(obs["achieved_goal"], obs["desired_goal"], info) == reward
        assert reward == float(info["is_success"])
        assert info["is_success"] == (info["grasp_success"] and info["goal_object"] in info["held_objects"])
        assert info["held_objects"][:1] == ([info["grasped_object"]] if info["grasped_object"] >= 0 else [])
    np.testing.assert_array_equal(base.compute_reward(achieved, desired, infos), rewards)
    # Channel-first batches (as VecTransposeImage stores them) give the same answers.
    chw = np.moveaxis(achieved, -1, 1)
    np.testing.assert_array_equal(base.compute_reward(chw, np.moveaxis(desired, -1, 1), infos), rewards)
    env.close()


def test_a_grasp_that_lifts_the_goal_with_another_object_succeeds_whichever_is_first() -> None:
    """The oracle asks whether the goal rose with the gripper: ``grasped_object`` is only the first of the lifted
    objects (by simulation body order), so comparing it alone would call the same lift a success or a failure by
    chance. Infos recorded before ``held_objects`` existed fall back to ``grasped_object``.
    """
    env = gym.make("g2v/KukaInstanceGrasp-v0", **KW)
    env.reset(seed=0)
    base = env.unwrapped
    infos = np.array([{"grasp_success": True, "grasped_object": 4, "held_objects": [4, 9], "goal_object": 9},
                      {"grasp_success": True, "grasped_object": 4, "held_objects": [4, 9], "goal_object": 5},
                      {"grasp_success": False, "grasped_object": -1, "held_objects": [], "goal_object": 9},
                      {"grasp_success": True, "grasped_object": 9, "goal_object": 9},  # an older info
                      {"grasp_success": True, "grasped_object": 4, "goal_object": 9}], dtype=object)
    rewards = base.compute_reward(np.zeros((5, 32, 32, 3), np.uint8), np.zeros((5, 32, 32, 3), np.uint8), infos)
    np.testing.assert_array_equal(rewards, [1.0, 0.0, 0.0, 1.0, 0.0])
    env.close()


def test_image_only_rewards_of_a_goal_relabeled_with_its_own_outcome() -> None:
    env = gym.make("g2v/KukaInstanceGrasp-v0", **KW)
    episodes = _episodes(env, 8, seed=20)
    base = env.unwrapped
    held = [bool(i["grasp_success"]) for _, _, i in episodes]
    assert any(held) and not all(held), "the episodes must include both grasps and misses"
    outcomes = np.stack([o["achieved_goal"] for o, _, _ in episodes])
    empty_infos = np.array([{} for _ in episodes], dtype=object)
    relabeled = base.compute_reward(outcomes, outcomes, empty_infos)
    np.testing.assert_array_equal(relabeled, np.array(held, dtype=np.float32))
    # Another episode's outcome is never the achieved one.
    shifted = base.compute_reward(outcomes, np.roll(outcomes, 1, axis=0), empty_infos)
    np.testing.assert_array_equal(shifted, np.zeros(len(episodes), dtype=np.float32))
    with pytest.raises(ValueError, match="same shape"):
        base.compute_reward(outcomes[:, :16], outcomes, empty_infos)
    env.close()


def test_stock_her_replay_buffer_relabels_with_reward_one_exactly_for_held_grasps() -> None:
    venv = DummyVecEnv([lambda: gym.make("g2v/KukaInstanceGrasp-v0", **KW)])
    buffer = HerReplayBuffer(
        32, venv.observation_space, venv.action_space, env=venv, n_sampled_goal=4,
        goal_selection_strategy="final",
    )
    venv.seed(5)
    obs = venv.reset()
    held_by_outcome: dict[bytes, bool] = {}
    rng = np.random.default_rng(1)
    for k in range(10):
        inner = venv.envs[0]
        action = scripted_pose_action(inner) if k % 2 == 0 else rng.uniform(-1, 1, 3).astype(np.float32)
        new_obs, rewards, dones, infos = venv.step(action[None])
        assert dones[0]
        next_obs = infos[0]["terminal_observation"]
        held_by_outcome[next_obs["achieved_goal"].tobytes()] = bool(infos[0]["grasp_success"])
        buffer.add(obs, {k2: v[None] for k2, v in next_obs.items()}, action[None], rewards, dones, infos)
        obs = new_obs
    assert len(set(held_by_outcome.values())) == 2
    np.random.seed(0)  # SB3's buffer samples with the global generator
    samples = buffer.sample(64)
    n_real = 64 - int(buffer.her_ratio * 64)  # SB3 concatenates real samples first, then virtual ones
    for i in range(n_real, 64):
        achieved = samples.next_observations["achieved_goal"][i].cpu().numpy().astype(np.uint8)
        desired = samples.observations["desired_goal"][i].cpu().numpy().astype(np.uint8)
        assert achieved.tobytes() == desired.tobytes()  # 'final' of a one-step episode is its own outcome
        expected = 1.0 if held_by_outcome[achieved.tobytes()] else 0.0
        assert float(samples.rewards[i]) == expected
    venv.close()
