"""The envs' ``gripper_state=True`` observation (the gripper's height and closed flag, as QT-Opt's critic reads
them) and the QT-Opt critics that read it."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces

import g2v_envs  # noqa: F401  (registers the ids)
from g2v_envs.bin_env import GRASP_TIP_HEIGHT, START_TIP_HEIGHT
from g2v_sb3.instance.critic import GoalGraspCritic
from g2v_sb3.qtopt import QNetwork, QTOpt, QTOptPolicy
from tests.qtopt_toys import StateBandit, success_rate

torch.set_num_threads(1)


@pytest.mark.parametrize("env_id", ["g2v/KukaBinGrasp-v0", "g2v/KukaInstanceGrasp-v0"])
def test_the_height_falls_by_dv_over_the_descent_span_a_step_and_the_gripper_reads_closed_after_the_grasp(
        env_id: str) -> None:
    env = gym.make(env_id, gripper_state=True, image_size=32, n_objects=3)
    expected_keys = {"observation", "gripper"} | ({"desired_goal", "achieved_goal"} if "Instance" in env_id else set())
    assert set(env.observation_space.spaces) == expected_keys
    obs, _ = env.reset(seed=4)
    # A zero action only descends: dv = 6 cm a step over the 30 cm from the start height to the grasp height, so
    # the height reads 1, 0.8, 0.6, 0.4, 0.2 (the arm keeps up with a vertical move), then the grasp closes.
    span = START_TIP_HEIGHT - GRASP_TIP_HEIGHT
    heights, closed = [float(obs["gripper"][0])], [float(obs["gripper"][1])]
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(np.zeros(3, np.float32))
        assert env.observation_space.contains(obs)
        heights.append(float(obs["gripper"][0]))
        closed.append(float(obs["gripper"][1]))
        done = terminated or truncated
    assert terminated and info["is_grasp_attempt"] and info["n_steps"] == 5
    np.testing.assert_allclose(heights[:5], [1.0 - k * 0.06 / span for k in range(5)], atol=0.01)
    assert closed == [0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
    assert heights[5] == 1.0  # presenting the outcome, lifted above the start height (clipped)
    env.close()


def test_the_default_observation_is_unchanged_and_bad_values_are_refused() -> None:
    env = gym.make("g2v/KukaBinGrasp-v0", image_size=32)
    assert isinstance(env.observation_space, spaces.Box) and env.observation_space.shape == (32, 32, 3)
    env.close()
    with pytest.raises(ValueError, match="gripper_state=1: expected True or False"):
        gym.make("g2v/KukaBinGrasp-v0", gripper_state=1)
    with pytest.raises(ValueError, match="gripper_state=True with control='pose'"):
        gym.make("g2v/KukaBinGrasp-v0", gripper_state=True, control="pose")


def test_the_critic_reads_the_state_and_refuses_a_missing_one() -> None:
    torch.manual_seed(0)
    net = QNetwork((3, 16, 16), 2, state_dim=2)
    scene, actions = torch.rand(1, 3, 16, 16).expand(2, -1, -1, -1), torch.zeros(2, 2)
    out = net(scene, actions, state=torch.tensor([[0.0, 0.0], [1.0, 0.0]]))
    assert not torch.isclose(out[0], out[1])  # the same image and action, two states: two values
    with pytest.raises(ValueError, match=r"state_dim=2 called with state of shape None"):
        net(scene, actions)
    with pytest.raises(ValueError, match="built without a state"):
        QNetwork((3, 16, 16), 2)(scene, actions, state=torch.zeros(2, 2))
    with pytest.raises(ValueError, match="state_dim=-1"):
        QNetwork((3, 16, 16), 2, state_dim=-1)


def test_the_policy_takes_a_dict_without_a_goal_and_checks_the_state_space() -> None:
    img = spaces.Box(0, 255, (3, 16, 16), np.uint8)
    act = spaces.Box(-1, 1, (2,), np.float32)
    gripper = spaces.Box(0.0, 1.0, (2,), np.float32)
    policy = QTOptPolicy(spaces.Dict({"observation": img, "gripper": gripper}), act, lambda _: 1e-3)
    assert policy.goal_conditioning is None and policy.state_dim == 2 and policy.q_net1.state_dim == 2
    goal = QTOptPolicy(spaces.Dict({"observation": img, "desired_goal": img, "gripper": gripper}), act,
                       lambda _: 1e-3)
    assert goal.goal_conditioning == "image" and goal.state_dim == 2
    with pytest.raises(ValueError, match="observation 'gripper' of space .*: expected a 1-D float Box"):
        QTOptPolicy(spaces.Dict({"observation": img, "gripper": img}), act, lambda _: 1e-3)
    with pytest.raises(ValueError, match="goal_conditioning='image' for a Dict observation without the goal key"):
        QTOptPolicy(spaces.Dict({"observation": img, "gripper": gripper}), act, lambda _: 1e-3,
                    goal_conditioning="image")
    with pytest.raises(ValueError, match="a custom critic does not read the state"):
        QTOptPolicy(spaces.Dict({"observation": img, "desired_goal": img, "gripper": gripper}), act,
                    lambda _: 1e-3, q_net_class=GoalGraspCritic, q_net_kwargs={})


def test_qtopt_learns_an_answer_that_only_the_state_holds(tmp_path) -> None:
    # StateBandit: a blank image; the rewarded side of the action is the state's bit. Blind to the state, at most
    # 50 %; random 25 %.
    env = StateBandit()
    model = QTOpt("MultiInputPolicy", env, seed=0, buffer_size=1000, learning_starts=100, learning_rate=1e-3,
                  batch_size=32)
    model.learn(400)
    assert success_rate(model, StateBandit(), 200, seed=5) >= 0.9
    obs, _ = StateBandit().reset(seed=2)
    action = model.predict(obs, deterministic=True)[0]
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], action)
    model.save(tmp_path / "m.zip")
    loaded = QTOpt.load(tmp_path / "m.zip")
    assert loaded.policy.state_key == "gripper" and loaded.policy.state_dim == 2
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], action)


def test_the_relabeling_buffer_keeps_each_transitions_own_gripper_state_under_every_label() -> None:
    from g2v_sb3.reward.relabel import GoalRelabelingReplayBuffer, Label
    from tests.goal_toy_env import EMPTY, GREEN, RED, QuadrantColourEmbedder, image, outcome

    size = 4
    box = spaces.Box(0, 255, (size, size, 3), np.uint8)
    space = spaces.Dict({"observation": box, "desired_goal": box, "achieved_goal": box,
                         "gripper": spaces.Box(0.0, 1.0, (2,), np.float32)})
    buf = GoalRelabelingReplayBuffer(64, space, spaces.Discrete(5), env=None, device="cpu",
                                     model=QuadrantColourEmbedder(), seed=0)

    def state(t: int, closed: bool = False) -> np.ndarray:
        return np.array([[1.0 - 0.2 * t, float(closed)]], np.float32)

    for t in range(3):  # three steps of descent, then a grasp that holds green while asked for red
        last = t == 2
        obs = {"observation": np.full((1, size, size, 3), t, np.uint8), "desired_goal": image(RED, size)[None],
               "achieved_goal": image(EMPTY, size)[None], "gripper": state(t)}
        next_obs = {**obs, "observation": np.full((1, size, size, 3), t + 1, np.uint8),
                    "achieved_goal": (outcome(GREEN, size) if last else image(EMPTY, size))[None],
                    "gripper": state(3, closed=True) if last else state(t + 1)}
        info = {"grasp_success": last, "is_success": False, "goal_object": 0, "grasped_object": 1 if last else -1}
        buf.add(obs, next_obs, np.array([[t]]), np.array([0.0]), np.array([last]), [info])
    batch = buf.sample_labeled(300)
    s = batch.samples
    assert {Label(int(k)) for k in batch.labels} >= {Label.COMMANDED, Label.POSTHOC}
    for i in range(300):
        t = int(s.actions[i, 0])
        np.testing.assert_allclose(s.observations["gripper"][i].numpy(), state(t)[0])
        want = state(3, closed=True)[0] if t == 2 else state(t + 1)[0]
        np.testing.assert_allclose(s.next_observations["gripper"][i].numpy(), want)
