"""Every registered id: checkers, determinism, independence, pickling, closing, input validation."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import g2v_envs
from tests.conftest import assert_same

CONTROLS = ("continuous", "discrete", "pose")
SMALL = {"n_objects": 3, "image_size": 32}


@pytest.mark.parametrize("env_id", g2v_envs.ENV_IDS)
@pytest.mark.parametrize("control", CONTROLS)
def test_checkers_pass(env_id: str, control: str) -> None:
    env = gym.make(env_id, control=control, **SMALL)
    gym_check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env.unwrapped, warn=True, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("env_id", g2v_envs.ENV_IDS)
def test_make_with_module_prefix(env_id: str) -> None:
    env = gym.make(f"g2v_envs:{env_id}", **SMALL)
    assert env.unwrapped.spec.id == env_id
    env.close()


def _rollout(env: gym.Env, seed: int, actions: list) -> list:
    trace = []
    obs, info = env.reset(seed=seed)
    trace.append((obs, info))
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(action)
        trace.append((obs, reward, terminated, truncated, info))
        if terminated or truncated:
            obs, info = env.reset()
            trace.append((obs, info))
    return trace


@pytest.mark.parametrize("env_id", g2v_envs.ENV_IDS)
@pytest.mark.parametrize("control", CONTROLS)
def test_same_seed_same_actions_identical(env_id: str, control: str) -> None:
    env = gym.make(env_id, control=control, **SMALL)
    env.action_space.seed(3)
    actions = [env.action_space.sample() for _ in range(10)]
    first = _rollout(env, 7, actions)
    second = _rollout(env, 7, actions)
    env.close()
    assert len(first) == len(second)
    for a, b in zip(first, second, strict=True):
        for x, y in zip(a, b, strict=True):
            assert_same(x, y)
    # A different seed gives a different bin.
    other = gym.make(env_id, control=control, **SMALL)
    obs_other, _ = other.reset(seed=8)
    other.close()
    scene = first[0][0]["observation"] if isinstance(first[0][0], dict) else first[0][0]
    scene_other = obs_other["observation"] if isinstance(obs_other, dict) else obs_other
    assert scene.tobytes() != scene_other.tobytes()


def test_two_envs_in_one_process_stay_independent() -> None:
    actions = [np.array([0.2, -0.3, 0.1], dtype=np.float32)] * 3
    alone = gym.make("g2v/KukaBinGrasp-v0", control="pose", **SMALL)
    reference = _rollout(alone, 11, actions)
    alone.close()
    a = gym.make("g2v/KukaBinGrasp-v0", control="pose", **SMALL)
    b = gym.make("g2v/KukaBinGrasp-v0", control="pose", **SMALL)
    a_trace = [a.reset(seed=11)]
    b.reset(seed=99)
    for action in actions:
        b.step(np.array([-0.5, 0.5, 0.0], dtype=np.float32))
        b.reset()
        a_trace.append(a.step(action))
        a_trace.append(a.reset())
    a.close()
    b.close()
    for x, y in zip(reference, a_trace, strict=True):
        for u, v in zip(x, y, strict=True):
            assert_same(u, v)


def test_pickling_says_clearly_that_it_cannot() -> None:
    env = gym.make("g2v/KukaBinGrasp-v0", **SMALL)
    env.reset(seed=0)
    with pytest.raises(TypeError, match="cannot be pickled"):
        pickle.dumps(env.unwrapped)
    # The recipe the message gives works: a new env from the spec.
    clone = env.unwrapped.spec.make()
    assert clone.observation_space == env.observation_space
    clone.close()
    env.close()


def test_close_twice_is_harmless_and_construction_starts_no_simulator() -> None:
    env = gym.make("g2v/KukaInstanceGrasp-v0", **SMALL)
    assert env.unwrapped._world is None
    env.reset(seed=0)
    env.close()
    env.close()


def test_last_step_runs_in_full_and_step_limit_truncates() -> None:
    env = gym.make("g2v/KukaBinGrasp-v0", control="continuous", auto_descend=False, max_steps=3, **SMALL)
    env.reset(seed=0)
    start = env.unwrapped.world.robot.end_effector_position().copy()
    up = np.array([0.0, 0.0, 0.0, 0.0, -1.0], dtype=np.float32)
    right = np.array([1.0, 0.0, 0.0, 0.0, -1.0], dtype=np.float32)
    for _ in range(2):
        _, _, terminated, truncated, _ = env.step(up)
        assert not terminated and not truncated
    _, _, terminated, truncated, info = env.step(right)
    assert truncated and not terminated and not info["is_grasp_attempt"]
    moved = env.unwrapped.world.robot.end_effector_position() - start
    assert moved[0] == pytest.approx(0.06, abs=0.005)  # the whole last step's displacement happened
    with pytest.raises(RuntimeError, match="reset"):
        env.step(right)
    env.close()


@pytest.mark.parametrize(
    ("control", "action", "match"),
    [
        ("continuous", np.zeros(4, dtype=np.float32), "shape"),
        ("continuous", np.array([np.nan, 0, 0], dtype=np.float32), "finite"),
        ("continuous", np.array([0, 2.0, 0], dtype=np.float32), r"\[-1, 1\]"),
        ("pose", np.array([0, 0, -1.5], dtype=np.float32), r"\[-1, 1\]"),
        ("discrete", 7, r"\[0, 7\)"),
        ("discrete", 1.5, "integer"),
    ],
)
def test_bad_actions_raise_value_error(control: str, action: object, match: str) -> None:
    env = gym.make("g2v/KukaBinGrasp-v0", control=control, **SMALL)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(action)
    env.close()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"object_split": "val"}, "object_split='val'"),
        ({"n_objects": 0}, "n_objects=0"),
        ({"n_objects": 16}, "only 15 objects"),
        ({"image_size": 8}, "image_size=8"),
        ({"control": "torque"}, "control='torque'"),
        ({"object_set": "ycb"}, "object_set='ycb'"),
        ({"render_mode": "ansi"}, "render_mode='ansi'"),
        ({"after_grasp": "keep"}, "after_grasp='keep'"),
        ({"camera_randomization": -1.0}, "camera_randomization"),
        ({"scene_camera": "overhead"}, "scene_camera='overhead'"),
    ],
)
def test_bad_kwargs_raise_value_error(kwargs: dict, match: str) -> None:
    kwargs = {"object_split": "test", **kwargs}
    with pytest.raises(ValueError, match=match):
        gym.make("g2v/KukaBinGrasp-v0", **kwargs)


def test_the_tray_camera_shows_every_object_larger_than_the_anchors_view() -> None:
    # The same seeded bin seen by both scene cameras: the default, framed on the tray, shows every object of the bin
    # and gives the objects together at least 1.7x the pixels of KukaDiverseObjectEnv's wider view.
    pixels = {}
    for camera in ("tray", "anchor"):
        env = gym.make("g2v/KukaBinGrasp-v0", control="pose", n_objects=5, scene_camera=camera,
                       camera_randomization=1.0)
        env.reset(seed=3)
        _, _, _, _, info = env.step(np.zeros(3, np.float32))
        mask, ids = info["pregrasp_mask"], info["object_ids"]
        assert set(np.unique(mask).tolist()) - {-1} == set(ids.tolist()), f"{camera}: an object of the bin is hidden"
        pixels[camera] = int((mask >= 0).sum())
        env.close()
    assert pixels["tray"] >= 1.7 * pixels["anchor"], pixels


def test_bad_reset_option_raises() -> None:
    env = gym.make("g2v/KukaBinGrasp-v0", **SMALL)
    with pytest.raises(ValueError, match="new_bn"):
        env.reset(seed=0, options={"new_bn": True})
    env.close()


@pytest.mark.parametrize("camera", ["tray", "anchor"])
def test_culling_the_arm_links_out_of_view_leaves_every_image_as_it_was(camera: str) -> None:
    # The reference is the same render with nothing culled: byte-identical colour and segmentation over the arm's
    # poses of random closed-loop episodes, with the camera jittered, while links do get culled.
    env = gym.make("g2v/KukaBinGrasp-v0", n_objects=4, image_size=40, scene_camera=camera, camera_randomization=1.0)
    env.action_space.seed(0)
    env.reset(seed=0)
    w = env.unwrapped.world
    n_culled = []
    for _ in range(40):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        view, proj = w._scene_matrices
        culled = w.sim.render(40, 40, view, proj, cull=(w.robot.body,))
        full = w.sim.render(40, 40, view, proj)
        assert culled.rgb.tobytes() == full.rgb.tobytes()
        assert culled.segmentation.tobytes() == full.segmentation.tobytes()
        n_culled.append(len(w.sim._outside_view(w.robot.body, view, proj)))
        if terminated or truncated:
            env.reset()
    # The outcome camera too, with the gripper presented.
    w.robot.teleport(g2v_envs.core.PRESENT_POSITION, 0.0, 0.0)
    view, proj = w._outcome_matrices
    assert (w.sim.render(40, 40, view, proj, cull=(w.robot.body,)).rgb.tobytes()
            == w.sim.render(40, 40, view, proj).rgb.tobytes())
    env.close()
    # The base and the upper arm never stand in the tray camera's view; the anchor's wider view often has all of it.
    assert (min(n_culled) if camera == "tray" else max(n_culled)) >= 3, n_culled


def test_after_grasp_return_drops_back_every_object_a_grasp_lifted() -> None:
    """A grasp sometimes lifts two objects; ``after_grasp="return"`` drops both back, so the bin keeps its size."""
    from g2v_envs.scripted import scripted_pose_action

    env = gym.make("g2v/KukaBinGrasp-v0", control="pose", n_objects=6, image_size=32, episodes_per_bin=200,
                   after_grasp="return")
    _, info = env.reset(seed=7)
    rng = np.random.default_rng(0)
    for _ in range(150):
        target = int(rng.choice(info["object_ids"]))  # a kept bin: the same action after a miss would miss again
        _, _, _, _, step_info = env.step(scripted_pose_action(env, object_id=target))
        held = step_info["held_objects"]
        if len(held) == 2:
            break
        _, info = env.reset()
    else:
        pytest.fail("no grasp lifted two objects in 150 attempts")
    assert held[0] == step_info["grasped_object"] and set(held) <= set(info["object_ids"])
    _, after = env.reset()
    assert set(held) <= set(after["object_ids"])
    env.close()


def test_a_reused_arm_free_scene_is_the_image_a_fresh_render_makes() -> None:
    # After a grasp whose object is removed, nothing moves before the next episode's pre-grasp scene: the world
    # hands back the post-grasp render (a copy) instead of rendering again. It must be that render's bytes, and
    # anything that moves a body must make it render again.
    from g2v_envs.scripted import scripted_pose_action

    env = gym.make("g2v/KukaBinGrasp-v0", control="pose", n_objects=4, image_size=32, episodes_per_bin=5,
                   after_grasp="remove", depth=True)
    env.reset(seed=3)
    w = env.unwrapped.world
    reused = 0
    for _ in range(4):
        _, _, _, _, info = env.step(scripted_pose_action(env))
        version = w.sim.version
        obs, reset_info = env.reset()
        reused += int(w.sim.version == version)  # nothing moved: the reset's scene was the post-grasp one
        cached = w.arm_free_scene()
        w._arm_free = None  # forget it: a fresh render
        fresh = w.arm_free_scene()
        for a, b in ((cached.rgb, fresh.rgb), (cached.segmentation, fresh.segmentation), (cached.depth, fresh.depth)):
            assert a.tobytes() == b.tobytes()
        assert obs.tobytes() == fresh.rgb.tobytes() and reset_info["scene_depth"].tobytes() == fresh.depth.tobytes()
        assert obs is not info["postgrasp_scene"]  # a copy: writing into one image leaves the other as it is
    assert reused >= 1
    # A teleported object is seen at its new place.
    before = w.arm_free_scene()
    body = max((w.scene.body_of(o) for o in w.scene.in_bin), key=lambda b: int((before.segmentation == b).sum()))
    pos, orn = w.sim.get_pose(body)
    w.sim.set_pose(body, pos + np.array([0.0, 0.0, 0.05]), orn)
    assert w.arm_free_scene().rgb.tobytes() != before.rgb.tobytes()
    env.close()
