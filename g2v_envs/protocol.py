"""The paper's collection protocol: what one bin's grasps are, and the configuration a collection's triplets
depend on. Running it (workers, shards, the local and Ray backends, ``g2v-collect``) is :mod:`g2v_envs.collect`.

The protocol (Jang et al. 2018, appendix): fill a bin with objects, grasp up to ``grasps_per_bin`` times (a grasped
object is removed, ``after_grasp="remove"``, or dropped back, ``"return"``), record a triplet for every grasp whose
``grasp_success`` (the gripper's own signal) is true, count the failures. A bin ends early when it is empty or
the policy gives up on it.

Seed contract: bin ``b`` of worker ``k`` starts with ``env.reset(seed=bin_seed(seed, k, b))``, and a seeded reset
makes everything after it reproducible, so a bin's triplets depend only on ``(seed, k, b)`` and the configuration,
never on timing, scheduling or restarts. Worker ``k`` of ``K`` collects ``N // K`` triplets, one more when
``k < N % K`` (:meth:`CollectConfig.share`), bin after bin, stopping inside a bin when its share is reached.

Example:
    >>> import gymnasium as gym, g2v_envs
    >>> from g2v_envs.policies import ScriptedGrasper
    >>> from g2v_envs.protocol import collect_bin
    >>> env = gym.make("g2v/KukaBinGrasp-v0", control="pose", n_objects=3, image_size=32, episodes_per_bin=10)
    >>> attempts = list(collect_bin(env, ScriptedGrasper(env), seed=7, grasps_per_bin=2))
    >>> len(attempts), attempts[0].grasp
    (2, 0)
    >>> env.close()
"""

from __future__ import annotations

from collections.abc import Generator
from dataclasses import asdict, dataclass
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np

import g2v_envs  # noqa: F401  (registers the ids)
from g2v_envs.bin_env import KukaBinGraspEnv
from g2v_envs.policies import Policy
from g2v_envs.shards import Triplet, TripletShapes

#: The env a collection runs (:meth:`CollectConfig.env_kwargs` are its keyword arguments).
ENV_ID = "g2v/KukaBinGrasp-v0"


class GraspAttempt(NamedTuple):
    """One episode of a bin: a grasp attempt (or a closed-loop episode that ended without one).

    Attributes:
        episode: bin index.
        grasp: index of the attempt in the bin.
        is_grasp_attempt: the episode ended with a grasp (False: truncated without one, a failure).
        grasp_success: the gripper holds something.
        triplet: the triplet when ``grasp_success``, else None.
    """

    episode: int
    grasp: int
    is_grasp_attempt: bool
    grasp_success: bool
    triplet: Triplet | None


def bin_seed(seed: int, worker: int, bin_index: int) -> int:
    """The seed of bin ``bin_index`` of worker ``worker``: the ``env.reset(seed=...)`` that starts that bin.

    It is a function of its three arguments alone (a :class:`numpy.random.SeedSequence` of ``seed`` with the spawn
    key ``(worker, bin_index)``), so a bin's grasps do not depend on timing, scheduling or restarts, and code that
    wants the bins a collection saw (an evaluation, a Minari export, Algorithm 1's loop) draws the same ones.

    Args:
        seed: the global seed of the collection (>= 0).
        worker: the worker's index (>= 0).
        bin_index: the bin's index in that worker's sequence (>= 0).

    Returns:
        A seed in ``[0, 2**64)``.

    Raises:
        ValueError: an argument is negative.

    Example:
        >>> bin_seed(0, 0, 1) == bin_seed(0, 0, 1) != bin_seed(0, 1, 0)
        True
    """
    for name, value in (("seed", seed), ("worker", worker), ("bin_index", bin_index)):
        if value < 0:
            raise ValueError(f"{name}={value}: expected an integer >= 0")
    state = np.random.SeedSequence(seed, spawn_key=(worker, bin_index)).generate_state(1, dtype=np.uint64)
    return int(state[0])


def collect_bin(
    env: gym.Env, policy: Policy, seed: int, grasps_per_bin: int = 10, episode: int = 0,
) -> Generator[GraspAttempt, None, None]:
    """Run the paper's protocol on one bin: a seeded reset, then up to ``grasps_per_bin`` episodes with ``policy``
    (any control mode: each episode steps until terminated or truncated); stops early when the bin is empty or
    the policy gives up on it (see :class:`Policy`).

    Args:
        env: ``g2v/KukaBinGrasp-v0`` (or the instance env) with ``episodes_per_bin >= grasps_per_bin``.
        policy: ``policy(observation) -> action``; its ``start_bin(rng)``, if any, is called after the reset.
        seed: seed of the bin's reset (see :func:`bin_seed`).
        grasps_per_bin: most grasp attempts in the bin.
        episode: the bin index recorded in the triplets.

    Yields:
        One :class:`GraspAttempt` per episode, as it finishes.
    """
    base = env.unwrapped
    if not isinstance(base, KukaBinGraspEnv):
        raise ValueError(f"env={env!r}: expected a g2v_envs KUKA grasping env")
    if grasps_per_bin < 1 or base.episodes_per_bin < grasps_per_bin:
        raise ValueError(f"grasps_per_bin={grasps_per_bin}: expected 1 <= grasps_per_bin <= the env's "
                         f"episodes_per_bin ({base.episodes_per_bin}), so that the env keeps the bin")
    obs, info = env.reset(seed=seed)
    start_bin, end_episode = getattr(policy, "start_bin", None), getattr(policy, "end_episode", None)
    if callable(start_bin):
        start_bin(np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(1,))))
    for grasp in range(grasps_per_bin):
        if grasp > 0:
            obs, info = env.reset()
        in_bin = np.asarray(info["object_ids"], dtype=np.int64)  # before the grasp (objects may fall out in it)
        if in_bin.size == 0:  # every object fell out of the tray: nothing to grasp
            return
        terminated = truncated = False
        while not (terminated or truncated):
            obs, _, terminated, truncated, info = env.step(policy(obs))
        is_attempt = bool(info.get("is_grasp_attempt", False))
        success = is_attempt and bool(info["grasp_success"])
        triplet = None
        if success:
            triplet = Triplet(
                np.array(info["pregrasp_scene"], dtype=np.uint8), np.array(info["postgrasp_scene"], dtype=np.uint8),
                np.array(info["outcome_image"], dtype=np.uint8), np.array(info["pregrasp_mask"], dtype=np.int16),
                int(info["grasped_object"]), base.object_split, episode, grasp, in_bin,
                np.asarray(info["held_objects"], dtype=np.int64),
            )
        gives_up = bool(end_episode(info)) if callable(end_episode) else False
        yield GraspAttempt(episode, grasp, is_attempt, success, triplet)
        # info["object_ids"] lists the bin with the grasped object; without it, an empty bin would make the env's
        # next reset draw an unseeded new bin.
        if gives_up or not set(np.asarray(info["object_ids"]).tolist()) - {int(info["grasped_object"])}:
            return


@dataclass(frozen=True)
class CollectConfig:
    """A collection: everything its triplets depend on (stored in every shard and checked when resuming).

    Attributes:
        n_grasps: successful grasps (triplets) to collect over all workers.
        object_split: ``"train"`` (seen objects) or ``"test"`` (unseen).
        n_workers: workers; worker ``k`` writes ``shard-0000k.h5`` (part of the seed contract).
        seed: global seed.
        n_objects: objects per bin (the paper: up to 6).
        image_size: scene image side (pixels).
        outcome_size: outcome image side (pixels); None: ``image_size``.
        object_set: ``"paper"`` (44/15 objects) or ``"procedural"`` (900/100).
        after_grasp: ``"remove"`` the grasped object or ``"return"`` it to the bin (the paper drops it back).
        grasps_per_bin: grasp attempts per bin (the paper: 10).
        control: the env's control mode (the scripted policy needs ``"pose"``).
        policy: ``"scripted"``, ``"random"`` or ``"package.module:factory"``.
        scene_camera: the env's scene camera, ``"tray"`` or ``"anchor"``.
        physics: the env's physics, ``"fast"`` or ``"reference"`` (see :data:`g2v_envs.core.PHYSICS`).
    """

    n_grasps: int
    object_split: str = "train"
    n_workers: int = 1
    seed: int = 0
    n_objects: int = 6
    image_size: int = 64
    outcome_size: int | None = None
    object_set: str = "paper"
    after_grasp: str = "remove"
    grasps_per_bin: int = 10
    control: str = "pose"
    policy: str = "scripted"
    scene_camera: str = "tray"
    physics: str = "fast"

    def __post_init__(self) -> None:
        for name, low in (("n_grasps", 1), ("n_workers", 1), ("seed", 0), ("grasps_per_bin", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
                raise ValueError(f"{name}={value!r}: expected an integer >= {low}")
            object.__setattr__(self, name, int(value))  # numpy integers do not serialise to JSON
        if self.policy == "scripted" and self.control != "pose":
            raise ValueError(f"control={self.control!r}: the scripted policy needs control='pose'")

    def env_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of ``gym.make(ENV_ID, ...)``."""
        return {"object_split": self.object_split, "n_objects": self.n_objects, "image_size": self.image_size,
                "outcome_size": self.outcome_size, "object_set": self.object_set, "after_grasp": self.after_grasp,
                "episodes_per_bin": self.grasps_per_bin, "control": self.control,
                "scene_camera": self.scene_camera, "physics": self.physics}

    def shapes(self) -> TripletShapes:
        """Array sizes of the shards."""
        return TripletShapes(self.image_size, self.outcome_size or self.image_size, self.n_objects)

    def share(self, worker: int) -> int:
        """Triplets worker ``worker`` collects: ``N // K``, plus one for the first ``N % K`` workers."""
        if not 0 <= worker < self.n_workers:
            raise ValueError(f"worker={worker}: expected an index in [0, {self.n_workers})")
        return self.n_grasps // self.n_workers + int(worker < self.n_grasps % self.n_workers)

    def shard_config(self, worker: int) -> dict[str, Any]:
        """What a shard stores and a resume must match: everything but ``n_grasps`` (a larger count extends)."""
        config = {k: v for k, v in asdict(self).items() if k != "n_grasps"}
        config.update(env_id=ENV_ID, worker=worker, outcome_size=self.outcome_size or self.image_size)
        return config
