"""Grasp2VecReward: the step reward is the embedding similarity of goal and outcome after a hold (0 otherwise),
compute_reward equals it and is batched, goal embeddings are cached, and it works under SB3's VecEnvs and on the
real instance env."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3.common.env_checker import check_env
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecTransposeImage

import g2v_envs  # noqa: F401
from g2v_envs.scripted import scripted_pose_action
from g2v_sb3.representation.embedding import Grasp2Vec, Grasp2VecConfig
from g2v_sb3.reward.rewards import Grasp2VecReward
from tests.goal_toy_env import (
    BLUE,
    COLOURS,
    EMPTY,
    GREEN,
    RED,
    YELLOW,
    ColourGraspEnv,
    QuadrantColourEmbedder,
    cos,
    image,
    outcome,
)

torch.set_num_threads(1)
MISS, WAIT = 4, 5  # actions of ColourGraspEnv(n_objects=4)


def wrapped(**kwargs) -> Grasp2VecReward:
    return Grasp2VecReward(ColourGraspEnv(n_objects=4, image_size=8), QuadrantColourEmbedder(), **kwargs)


@pytest.mark.parametrize("grasped", range(4))
def test_step_reward_is_the_similarity_of_goal_and_outcome(grasped: int) -> None:
    env = wrapped()
    obs, _ = env.reset(seed=0)
    goal = COLOURS[env.unwrapped._goal]  # type: ignore[attr-defined]
    obs, reward, terminated, _, info = env.step(grasped)
    assert terminated and info["grasp_success"]
    assert reward == pytest.approx(cos(goal, COLOURS[grasped]), abs=1e-6)
    assert info["goal_similarity"] == pytest.approx(reward)
    assert info["oracle_reward"] == float(goal == COLOURS[grasped])
    assert env.compute_reward(obs["achieved_goal"], obs["desired_goal"], info) == reward


@pytest.mark.parametrize("action", [MISS, WAIT])
def test_no_hold_no_reward_and_nothing_embedded(action: int) -> None:
    env = wrapped()
    env.reset(seed=0)
    obs, reward, _, _, info = env.step(action)
    assert reward == 0.0 and "goal_similarity" not in info
    assert env.compute_reward(obs["achieved_goal"], obs["desired_goal"], info) == 0.0
    assert env.model.n_embedded == 0  # type: ignore[attr-defined]


def test_batched_equals_per_item_in_both_layouts_and_without_infos() -> None:
    env = wrapped()
    env.reset(seed=0)
    goals = np.stack([image(c, 8) for c in (RED, RED, GREEN, BLUE, YELLOW)])
    achieved = np.stack([outcome(YELLOW, 8), image(EMPTY, 8), outcome(YELLOW, 8), outcome(BLUE, 8),
                         outcome(RED, 8)])
    expected = np.array([cos(RED, YELLOW), 0.0, cos(GREEN, YELLOW), 1.0, cos(YELLOW, RED)], np.float32)
    infos = [{"grasp_success": not np.array_equal(a, image(EMPTY, 8))} for a in achieved]
    batched = env.compute_reward(achieved, goals, infos)
    np.testing.assert_allclose(batched, expected, atol=1e-6)
    singles = [env.compute_reward(a, g, i) for a, g, i in zip(achieved, goals, infos, strict=True)]
    np.testing.assert_allclose(np.asarray(singles, np.float32), expected, atol=1e-6)
    # SB3's HER passes empty infos and CHW images: the empty gripper (from reset) tells a miss
    chw = env.compute_reward(np.moveaxis(achieved, -1, 1), np.moveaxis(goals, -1, 1), [{}] * 5)
    np.testing.assert_allclose(chw, expected, atol=1e-6)
    grid = env.compute_reward(achieved.reshape(5, 1, 8, 8, 3), goals.reshape(5, 1, 8, 8, 3), [{}] * 5)
    assert np.asarray(grid).shape == (5, 1)


def test_goal_embeddings_are_cached_and_the_cache_is_bounded() -> None:
    env = wrapped(cache_size=2)
    env.reset(seed=0)
    red = np.stack([image(RED, 8)] * 4)
    env.compute_reward(np.stack([outcome(RED, 8)] * 4), red, [{"grasp_success": True}] * 4)
    info = env.cache_info()
    assert (info.hits, info.misses, info.size) == (3, 1, 1)
    assert env.model.n_embedded == 1 + 4  # type: ignore[attr-defined]  # one goal, four outcomes
    for colour in (GREEN, BLUE, RED):
        env.compute_reward(outcome(RED, 8), image(colour, 8), {"grasp_success": True})
    info = env.cache_info()
    assert (info.hits, info.misses, info.size) == (3, 4, 2)  # red was evicted by green and blue


def test_episodes_with_the_same_goal_embed_it_once() -> None:
    env = wrapped()
    for seed in range(6):
        env.reset(seed=seed)
        env.step(0)
    info = env.cache_info()
    goals = {int(ColourGraspEnv(n_objects=4).reset(seed=s)[1]["goal_object"]) for s in range(6)}
    assert info.misses == len(goals) and info.hits == 6 - len(goals)


def test_threshold_gives_binary_rewards() -> None:
    env = wrapped(threshold=0.7)
    env.reset(seed=0)
    goal = COLOURS[env.unwrapped._goal]  # type: ignore[attr-defined]
    rewards = [float(env.compute_reward(outcome(c, 8), image(goal, 8), {"grasp_success": True})) for c in COLOURS]
    assert rewards == [float(cos(goal, c) >= 0.7) for c in COLOURS]


def test_sb3_env_checker_accepts_the_wrapped_env() -> None:
    check_env(wrapped(), warn=False)  # step reward == compute_reward, single and batched


def test_bad_arguments_raise() -> None:
    with pytest.raises(ValueError, match="Dict"):
        Grasp2VecReward(gym.make("CartPole-v1"), QuadrantColourEmbedder())
    with pytest.raises(ValueError, match="training mode"):
        Grasp2VecReward(ColourGraspEnv(), Grasp2Vec())
    with pytest.raises(ValueError, match="OutcomeEmbedder"):
        Grasp2VecReward(ColourGraspEnv(), object())  # type: ignore[arg-type]
    with pytest.raises(RuntimeError, match="reset"):
        wrapped().compute_reward(outcome(RED, 8), image(RED, 8), {})


def test_stock_her_finds_the_wrappers_compute_reward_through_a_vec_env() -> None:
    venv = VecTransposeImage(DummyVecEnv([wrapped]))
    venv.seed(0)
    venv.reset()
    achieved = np.moveaxis(np.stack([outcome(YELLOW, 8), image(EMPTY, 8)]), -1, 1)
    goals = np.moveaxis(np.stack([image(RED, 8), image(RED, 8)]), -1, 1)
    rewards = venv.env_method("compute_reward", achieved, goals, [{}, {}], indices=[0])[0]
    np.testing.assert_allclose(rewards, [cos(RED, YELLOW), 0.0], atol=1e-6)


def _make_subproc_env() -> Grasp2VecReward:
    return wrapped()


def test_subproc_vec_env_runs_the_wrapper_in_its_worker() -> None:
    # "spawn": the factory, model included, is pickled to a fresh interpreter (one worker: each costs an import)
    venv = SubprocVecEnv([_make_subproc_env], start_method="spawn")
    try:
        venv.seed(0)
        venv.reset()
        goal = COLOURS[venv.get_attr("_goal")[0]]
        _, rewards, dones, infos = venv.step(np.array([2]))
        assert rewards[0] == pytest.approx(cos(goal, YELLOW), abs=1e-6)
        assert dones.all() and infos[0]["oracle_reward"] == float(goal == YELLOW)
        remote = venv.env_method("compute_reward", outcome(RED, 8), image(RED, 8), {"grasp_success": True})
        assert remote == [pytest.approx(1.0)]
    finally:
        venv.close()


def test_grasp2vec_model_pickles_with_identical_embeddings() -> None:
    model = Grasp2Vec().eval()
    clone = pickle.loads(pickle.dumps(model))
    images = np.random.default_rng(0).integers(0, 256, (2, 32, 32, 3), dtype=np.uint8)
    with torch.no_grad():
        assert torch.equal(model.embed_outcome(images), clone.embed_outcome(images))


def test_real_instance_env_with_grasp2vec() -> None:
    base = gym.make("g2v/KukaInstanceGrasp-v0", control="pose", n_objects=2, image_size=32)
    # a model of the env's 32 px outcomes (one of another size is refused: test_probes_learning.py)
    env = Grasp2VecReward(base, Grasp2Vec(Grasp2VecConfig(image_size=32, outcome_size=32)).eval())
    try:
        obs, _ = env.reset(seed=0)
        assert np.array_equal(obs["achieved_goal"], base.unwrapped.world.empty_outcome)  # type: ignore[attr-defined]
        seen = set()
        for episode in range(8):  # scripted grasps of the goal until one holds it, then one at a corner
            if episode:
                obs, _ = env.reset(seed=episode)
            scripted = True not in seen
            goal = base.unwrapped.goal_object  # type: ignore[attr-defined]
            action = scripted_pose_action(base, goal) if scripted else np.array([1.0, 1.0, 0.0], np.float32)
            obs, reward, _, _, info = env.step(action)
            seen.add(info["grasp_success"])
            assert reward == pytest.approx(env.compute_reward(obs["achieved_goal"], obs["desired_goal"], info),
                                           abs=1e-5)
            assert reward == pytest.approx(env.compute_reward(obs["achieved_goal"], obs["desired_goal"], {}),
                                           abs=1e-5)
            assert info["oracle_reward"] == float(info["is_success"])
            if info["grasp_success"]:
                assert 0.0 <= float(reward) <= 1.0 + 1e-6 and info["goal_similarity"] == pytest.approx(reward)
            else:
                assert reward == 0.0
            if not scripted:
                break
        assert True in seen
    finally:
        env.close()
