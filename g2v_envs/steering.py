"""Privileged closed-loop controllers: steer the gripper to an object read from the simulation.

They show what the closed-loop controls allow (the ceiling a learned closed-loop policy is read against:
``benchmarks/closed_loop_ceiling.py``) and make the scripted part of closed-loop data (a policy that drifts toward an
object, as QT-Opt bootstrapped from scripted data). They read object poses and the arm's commanded pose from the
simulation; a learner never sees them.

Example:
    >>> import gymnasium as gym
    >>> import g2v_envs
    >>> from g2v_envs.steering import SteeringController
    >>> env = gym.make("g2v/KukaBinGrasp-v0", control="continuous", n_objects=2)
    >>> obs, info = env.reset(seed=3)
    >>> controller = SteeringController(env, aim="grasp")
    >>> done = False
    >>> while not done:
    ...     obs, reward, terminated, truncated, info = env.step(controller(obs))
    ...     done = terminated or truncated
    >>> env.close()
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from g2v_envs.bin_env import KukaBinGraspEnv

#: What the controller steers to: the object's privileged grasp pose (its footprint's centre, the fingers across its
#: narrowest direction), or its centre with the gripper's yaw left as it is.
AIMS = ("grasp", "centre")
#: Which object: the one nearest the fingertips when the controller first acts, the instance env's goal object, or
#: one drawn at random from the bin.
TARGETS = ("nearest", "goal", "random")


class SteeringController:
    """Steer to one object of the bin in closed loop, as fast as the control allows.

    Continuous control: each step commands the displacement (and yaw change) left to the object's pose, clipped to
    one step. Discrete control: the action along the axis (x, y or yaw) whose remaining error is largest in steps.
    With automatic descent the env descends on its own; without it, the controller descends once it is over the pose
    and closes at the bottom. The object is chosen at the controller's first action of an episode and kept: call
    :meth:`reset` (or make a new controller) when the env resets.

    Args:
        env: a g2v_envs env with closed-loop control (``"continuous"`` or ``"discrete"``), wrapped or not.
        aim: one of :data:`AIMS`.
        target: one of :data:`TARGETS` (``"goal"`` needs ``g2v/KukaInstanceGrasp-v0``).
        noise: the share of steps that take a random action instead (the scripted data's exploration), in [0, 1].
        rng: draws the random actions and the random object (default: a fresh generator).
    """

    def __init__(self, env: gym.Env, aim: str = "grasp", target: str = "nearest", noise: float = 0.0,
                 rng: np.random.Generator | None = None) -> None:
        base = env.unwrapped
        if not isinstance(base, KukaBinGraspEnv):
            raise ValueError(f"env={env!r}: expected a g2v_envs KUKA grasping env")
        if base.control not in ("continuous", "discrete"):
            raise ValueError(f"control={base.control!r}: a steering controller needs closed-loop control "
                             "('continuous' or 'discrete'); for one pose grasp use "
                             "g2v_envs.scripted.scripted_pose_action")
        if aim not in AIMS:
            raise ValueError(f"aim={aim!r}: expected one of {AIMS}")
        if target not in TARGETS:
            raise ValueError(f"target={target!r}: expected one of {TARGETS}")
        if target == "goal" and not hasattr(base, "goal_object"):
            raise ValueError(f"target='goal' on {type(base).__name__}: expected g2v/KukaInstanceGrasp-v0 "
                             "(an env with a goal object)")
        if not (isinstance(noise, (int, float)) and 0.0 <= float(noise) <= 1.0):
            raise ValueError(f"noise={noise!r}: expected a share in [0, 1]")
        self.env, self.base = env, base
        self.aim, self.target, self.noise = aim, target, float(noise)
        self.rng = rng if rng is not None else np.random.default_rng()
        self.object_id: int | None = None

    def reset(self) -> None:
        """Forget the chosen object (the next action chooses again)."""
        self.object_id = None

    # ------------------------------------------------------------------------------------------------------
    def fingertips(self) -> np.ndarray:
        """World (x, y) of the middle of the fingertips under the commanded end-effector pose."""
        w = self.base.world
        ee, yaw = w.robot.target_position[:2], w.robot.target_yaw
        return ee - (w.end_effector_for(0.0, 0.0, yaw))  # end_effector_for(x, y) = (x, y) - offset(yaw)

    def choose(self) -> int:
        """The object steered to (chosen now if not yet)."""
        if self.object_id is not None and self.object_id in self.base.world.scene.in_bin:
            return self.object_id
        in_bin = list(self.base.world.scene.in_bin)
        if not in_bin:
            raise ValueError("the bin is empty: reset the env first")
        w = self.base.world
        if self.target == "goal" and getattr(self.base, "goal_object", -1) in in_bin:
            self.object_id = int(self.base.goal_object)  # type: ignore[attr-defined]
        elif self.target == "random":
            self.object_id = int(self.rng.choice(in_bin))
        else:
            tips = self.fingertips()
            self.object_id = int(min(in_bin, key=lambda o: float(np.hypot(*(np.array(w.grasp_pose_of(o)[:2]) - tips)))))
        return self.object_id

    def errors(self) -> tuple[np.ndarray, float]:
        """What is left to the chosen object's pose: end-effector (dx, dy) in metres and the yaw change in radians."""
        w = self.base.world
        x, y, yaw, _ = w.grasp_pose_of(self.choose())
        if self.aim == "centre":
            yaw = float(w.robot.target_yaw)
        return w.end_effector_for(x, y, yaw) - w.robot.target_position[:2], float(yaw - w.robot.target_yaw)

    def __call__(self, observation: Any = None) -> Any:
        """The next action (the observation is not read: the controller is privileged)."""
        if self.noise and self.rng.random() < self.noise:
            self.choose()
            return _random_action(self.env.action_space, self.rng)
        base = self.base
        dv, d_yaw = base.dv, base.yaw_step
        exy, eyaw = self.errors()
        w = base.world
        bottom = base.descent_range()[0]
        at_bottom = w.robot.target_position[2] <= bottom + 1e-9
        aligned = bool(np.all(np.abs(exy) < 0.25 * dv) and abs(eyaw) < 0.5 * d_yaw)
        if base.control == "continuous":
            move = np.clip(exy / dv, -1.0, 1.0)
            turn = float(np.clip(eyaw / d_yaw, -1.0, 1.0))
            if base.auto_descend:
                return np.array([move[0], move[1], turn], dtype=np.float32)
            descend = -1.0 if aligned else 0.0
            return np.array([move[0], move[1], descend, turn, 1.0 if at_bottom else -1.0], dtype=np.float32)
        steps = np.array([exy[0] / dv, exy[1] / dv, eyaw / d_yaw])
        axis = int(np.argmax(np.abs(steps)))
        if not base.auto_descend:
            if at_bottom:
                return np.int64(9)  # close
            if aligned:
                return np.int64(5)  # -z
        if abs(steps[axis]) < 0.5:
            return np.int64(0)  # noop (the descent goes on by itself with automatic descent)
        index = (1, 3, 5)[axis] + int(steps[axis] > 0)
        if not base.auto_descend and axis == 2:
            index += 2  # the free table has -z, +z before the yaw actions
        return np.int64(index)


def _random_action(space: gym.Space, rng: np.random.Generator) -> Any:
    if isinstance(space, gym.spaces.Discrete):
        return np.int64(rng.integers(space.n))
    assert isinstance(space, gym.spaces.Box)  # noqa: S101 - closed-loop spaces are Discrete or Box
    return rng.uniform(space.low, space.high).astype(np.float32)
