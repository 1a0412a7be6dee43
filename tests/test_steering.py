"""The privileged closed-loop controllers (g2v_envs.steering) and the closed-loop control variants they measure
(hover_steps, yaw_step, grasp_when_arrived): actions by hand from the simulation's poses, where the motions end."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import g2v_envs  # noqa: F401  (registers the ids)
from g2v_envs.bin_env import ARRIVE_TOLERANCE, GRASP_TIP_HEIGHT
from g2v_envs.steering import SteeringController


def _close_poses(env: gym.Env) -> list[tuple[np.ndarray, np.ndarray]]:
    """(arm's end effector, its target) at every grasp's close, recorded by wrapping the world's grasp."""
    w = env.unwrapped.world
    out: list[tuple[np.ndarray, np.ndarray]] = []
    grasp = w.grasp

    def recorded() -> Any:
        out.append((w.robot.end_effector_position().copy(), w.robot.target_position.copy()))
        return grasp()

    w.grasp = recorded
    return out


def _episode(env: gym.Env, controller: SteeringController, seed: int) -> tuple[float, int]:
    obs, _ = env.reset(seed=seed)
    controller.reset()
    done, n, reward = False, 0, 0.0
    while not done:
        obs, reward, terminated, truncated, _ = env.step(controller(obs))
        done, n = terminated or truncated, n + 1
    return float(reward), n


def test_the_continuous_action_is_the_error_left_in_steps_by_hand() -> None:
    env = gym.make("g2v/KukaBinGrasp-v0", control="continuous", n_objects=3)
    env.reset(seed=5)
    c = SteeringController(env)
    w, base = env.unwrapped.world, env.unwrapped
    tips = c.fingertips()
    nearest = min(w.scene.in_bin, key=lambda o: np.hypot(*(np.array(w.grasp_pose_of(o)[:2]) - tips)))
    x, y, yaw, _ = w.grasp_pose_of(nearest)
    ee = w.end_effector_for(x, y, yaw)
    expected = np.clip(np.r_[(ee - w.robot.target_position[:2]) / base.dv, (yaw - w.robot.target_yaw) / 0.25], -1, 1)
    np.testing.assert_allclose(c(None), expected, atol=1e-6)
    assert c.object_id == nearest
    # the fingertips sit where end_effector_for puts them: the aimed pose's fingertips are (x, y)
    w.robot.target_position[:2], w.robot.target_yaw = ee, yaw
    np.testing.assert_allclose(c.fingertips(), [x, y], atol=1e-9)
    env.close()


def test_the_discrete_action_moves_along_the_largest_error() -> None:
    env = gym.make("g2v/KukaBinGrasp-v0", control="discrete", n_objects=3)
    env.reset(seed=5)
    c = SteeringController(env)
    exy, eyaw = c.errors()
    steps = np.array([exy[0] / 0.06, exy[1] / 0.06, eyaw / 0.25])
    axis = int(np.argmax(np.abs(steps)))
    assert int(c(None)) == (1, 3, 5)[axis] + int(steps[axis] > 0)  # [noop, -x, +x, -y, +y, -yaw, +yaw]
    env.close()


def test_hover_steps_hold_the_height_and_yaw_step_scales_the_turn() -> None:
    env = gym.make("g2v/KukaBinGrasp-v0", control="continuous", n_objects=2, hover_steps=2, yaw_step=0.5)
    assert env.unwrapped.max_steps == 10  # 8 + the hover steps
    env.reset(seed=1)
    r, top = env.unwrapped.world.robot, env.unwrapped.world.robot.target_position[2]
    heights, yaws = [], []
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(np.array([0.0, 0.0, 0.2], np.float32))
        done = terminated or truncated
        if not done:
            heights.append(r.target_position[2])
            yaws.append(r.target_yaw)
    # 2 steps at the top, then 4 of 5 descending steps of dv = 6 cm (the 5th reaches the bottom and grasps)
    np.testing.assert_allclose(heights, [top, top, top - 0.06, top - 0.12, top - 0.18, top - 0.24], atol=1e-9)
    np.testing.assert_allclose(yaws, 0.1 * np.arange(1, 7), atol=1e-9)  # 0.2 of a 0.5 rad step, each step
    env.close()


def test_grasp_when_arrived_closes_at_the_bottom_where_the_anchor_closes_above_it() -> None:
    """The anchor's design closes as soon as the target reaches the bottom, where the lagging arm is (centimetres
    above); with grasp_when_arrived the arm gets there first (within ARRIVE_TOLERANCE), unless something holds it
    up. Steering to the nearest grasp pose, the same bins: the variant holds more often."""
    results = {}
    for arrive in (False, True):
        env = gym.make("g2v/KukaBinGrasp-v0", control="continuous", n_objects=3, grasp_when_arrived=arrive)
        closes = _close_poses(env)
        c = SteeringController(env)
        rewards = [_episode(env, c, seed)[0] for seed in range(30_000, 30_012)]
        w = env.unwrapped.world
        bottom = w.floor_z + GRASP_TIP_HEIGHT + w.fingertip_drop
        above = np.array([ee[2] - bottom for ee, _ in closes])
        assert all(abs(t[2] - bottom) < 1e-9 for _, t in closes)  # every grasp was sent to the bottom
        results[arrive] = (float(np.mean(rewards)), above)
        env.close()
    plain, arrived = results[False][1], results[True][1]
    assert np.median(plain) > 0.015  # the anchor's close: 1.5 cm or more above the bottom, typically
    assert np.mean(arrived < ARRIVE_TOLERANCE + 1e-4) >= 0.75 and np.median(arrived) < np.median(plain) / 5
    assert results[True][0] >= results[False][0]


def test_goal_steering_aims_at_the_instance_envs_goal_object() -> None:
    env = gym.make("g2v/KukaInstanceGrasp-v0", control="continuous", n_objects=4)
    env.reset(seed=7)
    c = SteeringController(env, target="goal")
    c(None)
    assert c.object_id == env.unwrapped.goal_object
    env.close()


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"aim": "nose"}, r"aim='nose': expected one of \('grasp', 'centre'\)"),
    ({"target": "far"}, r"target='far': expected one of \('nearest', 'goal', 'random'\)"),
    ({"noise": 2.0}, r"noise=2.0: expected a share in \[0, 1\]"),
])
def test_bad_controller_settings_are_named(kwargs: dict[str, Any], message: str) -> None:
    env = gym.make("g2v/KukaBinGrasp-v0", control="continuous")
    with pytest.raises(ValueError, match=message):
        SteeringController(env, **kwargs)
    with pytest.raises(ValueError, match="target='goal' on KukaBinGraspEnv"):
        SteeringController(env, target="goal")
    with pytest.raises(ValueError, match="control='pose': a steering controller needs closed-loop control"):
        SteeringController(gym.make("g2v/KukaBinGrasp-v0", control="pose"))


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"hover_steps": -1}, "hover_steps=-1"),
    ({"hover_steps": 2, "control": "pose"}, "hover_steps=2: only closed-loop control with automatic descent"),
    ({"hover_steps": 2, "auto_descend": False}, "hover_steps=2: only closed-loop control with automatic descent"),
    ({"yaw_step": 0.0}, r"yaw_step=0.0: expected a number in \(0.0, 1.57"),
    ({"grasp_when_arrived": 1}, "grasp_when_arrived=1: expected True or False"),
])
def test_bad_control_variants_are_named(kwargs: dict[str, Any], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        gym.make("g2v/KukaBinGrasp-v0", **kwargs)


@pytest.mark.parametrize("control", ["continuous", "discrete"])
def test_the_still_controller_grasps_straight_below_the_start(control: str) -> None:
    # closed_loop_ceiling's "still" baseline: zero (or no-op) actions leave the commanded xy and yaw where reset put
    # them, and the automatic descent alone takes the gripper down to grasp there.
    from benchmarks.closed_loop_ceiling import _still

    env = gym.make("g2v/KukaBinGrasp-v0", control=control, n_objects=3)
    env.reset(seed=3)
    robot = env.unwrapped.world.robot
    start, yaw, poses = robot.target_position.copy(), robot.target_yaw, []
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(_still(env))
        done = terminated or truncated
        if not done:  # the last step grasps and lifts
            poses.append((robot.target_position.copy(), robot.target_yaw))
    assert len(poses) == 4
    for k, (target, target_yaw) in enumerate(poses):
        np.testing.assert_allclose(target[:2], start[:2], atol=1e-9)
        assert target_yaw == pytest.approx(yaw) and target[2] == pytest.approx(start[2] - (k + 1) * env.unwrapped.dv)
    env.close()
