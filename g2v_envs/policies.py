"""Grasping policies for the collector: the scripted indiscriminate grasper, a random one, and the lookup of a
policy by name (``"scripted"``, ``"random"`` or ``"package.module:factory"``).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

from g2v_envs.bin_env import KukaBinGraspEnv
from g2v_envs.scripted import scripted_pose_action

#: Built-in policies by name; any other name is ``"package.module:factory"``, a callable ``factory(env) -> policy``.
POLICIES = ("scripted", "random")


class Policy(Protocol):
    """A grasping policy: ``policy(observation) -> action``.

    Two optional methods let a policy follow the bin protocol: ``start_bin(rng)``, called after each bin's seeded
    reset with a generator derived from the bin's seed (per-bin state, exploration), and ``end_episode(info) ->
    bool``, called with the last ``info`` of every episode; returning True gives up on the bin (ends it early).
    """

    def __call__(self, observation: Any) -> Any:
        """The action for an observation."""
        ...


PolicyFactory = Callable[[gym.Env], Policy]


class ScriptedGrasper:
    """Indiscriminate scripted grasping for ``control="pose"``: it reads object poses from the simulation only to
    choose *where* to grasp (a stand-in for a trained indiscriminate policy).

    It aims at the object of the bin it has tried least often in this bin, the highest first: a failed grasp
    leaves the bin as it was, so the same grasp would fail again, and spreading attempts over the bin gives
    triplets of more objects when grasped objects are dropped back. A retry of an object is jittered; after a
    failure it gives up on the bin once every object in it has failed ``max_failures`` times (see
    :meth:`end_episode`).

    Args:
        env: a ``g2v_envs`` env with ``control="pose"`` (wrapped or not).
        max_failures: failed grasps per object after which an object counts as ungraspable.
        retry_shift: largest shift (metres) of a retried grasp's centre, in x and y.
        retry_turn: largest turn (radians) of a retried grasp's yaw.
    """

    def __init__(self, env: gym.Env, max_failures: int = 2, retry_shift: float = 0.015,
                 retry_turn: float = 0.3) -> None:
        base = env.unwrapped
        if not isinstance(base, KukaBinGraspEnv) or base.control != "pose":
            raise ValueError(f"env={env!r}: the scripted grasper needs a g2v_envs env with control='pose'")
        if max_failures < 1:
            raise ValueError(f"max_failures={max_failures}: expected >= 1")
        self._env, self._base = env, base
        self.max_failures, self.retry_shift, self.retry_turn = max_failures, retry_shift, retry_turn
        self._attempts: dict[int, int] = {}
        self._failures: dict[int, int] = {}
        self._target: int | None = None
        self._rng = np.random.default_rng(0)

    def start_bin(self, rng: np.random.Generator) -> None:
        """Forget the previous bin; draw retry jitter from ``rng``."""
        self._attempts.clear()
        self._failures.clear()
        self._target = None
        self._rng = rng

    def __call__(self, observation: Any) -> np.ndarray:
        """The pose action at the chosen object (the observation is not needed: the poses are privileged)."""
        world = self._base.world
        target = min(world.scene.in_bin, key=lambda o: (self._attempts.get(o, 0), -world.grasp_pose_of(o)[3], o))
        action = scripted_pose_action(self._env, target)
        if self._attempts.get(target, 0) > 0:
            lo, hi = world.workspace()
            shift = self._rng.uniform(-self.retry_shift, self.retry_shift, 2) * 2.0 / (hi - lo)
            turn = self._rng.uniform(-self.retry_turn, self.retry_turn) / (np.pi / 2)
            action = np.clip(action + np.array([shift[0], shift[1], turn]), -1.0, 1.0).astype(np.float32)
        self._attempts[target] = self._attempts.get(target, 0) + 1
        self._target = target
        return action

    def end_episode(self, info: dict[str, Any]) -> bool:
        """Count a failure; give up when every object of the bin has failed ``max_failures`` times.

        A grasp whose gripper reports success while the simulation saw nothing lifted (fingers stopped by a wall,
        ``grasped_object == -1``) is still recorded by the protocol, but counts as a failure here: retrying it
        would only add more such triplets.
        """
        lifted = bool(info.get("grasp_success", False)) and int(info.get("grasped_object", -1)) >= 0
        if lifted or self._target is None:
            return False
        self._failures[self._target] = self._failures.get(self._target, 0) + 1
        # After a failure nothing left the bin (bar objects that fell out): in_bin is the whole bin.
        in_bin = self._base.world.scene.in_bin
        return all(self._failures.get(o, 0) >= self.max_failures for o in in_bin)


class RandomPolicy:
    """Uniformly random actions of the env's action space, seeded per bin (a floor for success rates)."""

    def __init__(self, env: gym.Env) -> None:
        self._space = env.action_space

    def start_bin(self, rng: np.random.Generator) -> None:
        """Seed the action space from the bin's generator."""
        self._space.seed(int(rng.integers(2**31)))

    def __call__(self, observation: Any) -> Any:
        """A random action."""
        return self._space.sample()


def resolve_policy(name: str) -> PolicyFactory:
    """The policy factory of a name: ``"scripted"``, ``"random"`` or ``"package.module:factory"``."""
    if name == "scripted":
        return ScriptedGrasper
    if name == "random":
        return RandomPolicy
    module, _, attr = name.partition(":")
    if not module or not attr:
        raise ValueError(f"policy={name!r}: expected one of {POLICIES} or 'package.module:factory'")
    try:
        factory = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as e:
        raise ValueError(f"policy={name!r}: cannot import it ({e})") from e
    if not callable(factory):
        raise ValueError(f"policy={name!r}: {attr} is not callable; expected factory(env) -> policy")
    return factory
