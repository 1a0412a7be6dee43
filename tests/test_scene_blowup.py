"""An object whose pose the physics made non-finite leaves the bin: no grasp can aim at it (a procedural
collection once stopped on ``action=[nan, nan, nan]`` from the scripted grasper)."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import g2v_envs  # noqa: F401 - registers the envs
from g2v_envs.policies import ScriptedGrasper
from g2v_envs.scene import blown_up


@pytest.fixture
def bin_of_three() -> Iterator[tuple[Any, Any, Any, int]]:
    """A pose env reset on a bin of 3: the env, its unwrapped base, the scene and the object to break."""
    env = gym.make("g2v/KukaBinGrasp-v0", control="pose", image_size=32, n_objects=3)
    try:
        env.reset(seed=0)
        base = env.unwrapped
        scene = base.world.scene  # type: ignore[attr-defined]
        yield env, base, scene, scene.in_bin[0]
    finally:
        env.close()


def test_an_object_with_a_non_finite_pose_is_parked_and_the_scripted_grasp_stays_finite(
    bin_of_three: tuple[Any, Any, Any, int],
) -> None:
    env, base, scene, broken = bin_of_three
    scene.sim.client.resetBasePositionAndOrientation(scene.body_of(broken), [np.nan] * 3, [0, 0, 0, 1])
    assert not np.isfinite(base.world.grasp_pose_of(broken)[0])
    assert scene.drop_out_of_bin() == [broken]
    assert broken not in scene.in_bin and len(scene.in_bin) == 2
    grasper = ScriptedGrasper(env)
    grasper.start_bin(np.random.default_rng(0))
    action = grasper(None)
    assert np.isfinite(action).all()
    _, _, _, _, info = env.step(action)  # the grasp runs on, at one of the two objects left
    assert info["grasped_object"] != broken


def test_an_object_blown_up_to_a_finite_but_absurd_height_is_parked_and_the_next_grasp_ends(
    bin_of_three: tuple[Any, Any, Any, int],
) -> None:
    # A procedural collection's worker once spun forever: an object's box reached a top of ~4e252 m (finite), and
    # the descent, timed from the top of what lies under the gripper, asked for that many substeps.
    env, base, scene, broken = bin_of_three
    x, y, yaw, _ = base.world.grasp_pose_of(broken)
    scene.sim.client.resetBasePositionAndOrientation(scene.body_of(broken), [x, y, 1e250], [0, 0, 0, 1])
    lo, hi = scene.sim.get_aabb(scene.body_of(broken))
    assert np.isfinite(hi).all() and hi[2] > 1e200  # finite, so a non-finite check alone let it stay
    assert scene.drop_out_of_bin() == [broken]
    assert broken not in scene.in_bin and len(scene.in_bin) == 2
    # an object that merely rests in the bin (or one lifted by the arm, ~0.3 m up) is no blow-up
    assert scene.drop_out_of_bin() == []
    assert not blown_up(np.array([0.5, 0.0, -0.18]), np.array([0.55, 0.05, 0.15]), scene.tray.floor_z)
    assert blown_up(np.array([0.5, 0.0, -0.18]), np.array([3.0, 0.05, -0.1]), scene.tray.floor_z)
    assert blown_up(np.array([np.nan, 0.0, -0.18]), np.array([0.55, 0.05, 0.15]), scene.tray.floor_z)
    _, _, _, _, info = env.step(base.pose_action(x, y, yaw))  # a grasp where it stood ends
    assert info["grasped_object"] != broken
