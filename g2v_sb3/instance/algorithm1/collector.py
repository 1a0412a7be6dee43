"""Algorithm 1's collection: one bin's goal phase and instance phase, with given critic weights.

Per bin (``g2v/KukaInstanceGrasp-v0``, ``control="pose"``, grasped objects dropped back):

1. **Goal phase.** The indiscriminate grasper (:func:`indiscriminate_action`: a random object pixel of the depth
   image, no goal, no learning) grasps until the bin's goal set ``G`` holds ``n_goals`` outcome images (or
   ``goal_tries`` grasps are spent). Every grasp that held something adds its outcome image; nobody says which
   object it shows (identities are kept for the oracle and for evaluation only).
2. **Instance phase.** ``instance_grasps`` grasps, each commanded with a goal ``g`` drawn from ``G`` (and a second,
   ``g'``, for auxiliary labels; without replacement); the action is the policy's (the CEM over the critic), or with
   the exploration probability the indiscriminate grasper's, or a uniform one.

Each grasp is one record (a dict): the scene, the action, what it held, its goal and auxiliary goal (indices of
the bin's earlier records), the outcome image and its unit embeddings. The learner labels them
(:mod:`~g2v_sb3.instance.algorithm1.learner`).
"""

from __future__ import annotations

import time
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from g2v_envs.info import lifted_objects
from g2v_envs.protocol import bin_seed
from g2v_sb3.instance.algorithm1.config import LoopConfig, make_critic, make_env
from g2v_sb3.instance.depth_grasp import indiscriminate_plan
from g2v_sb3.representation.embedding import Grasp2Vec


def indiscriminate_action(env: gym.Env, info: dict[str, Any], rng: np.random.Generator) -> np.ndarray:
    """The indiscriminate grasper's pose action for the scene ``info`` (``depth=True``) describes."""
    base: Any = env.unwrapped
    plan = indiscriminate_plan(info["scene_depth"], info["scene_calibration"], rng, base.pose_workspace)
    return base.pose_action(plan.x, plan.y, plan.yaw)


def unit_rows(z: np.ndarray) -> np.ndarray:
    """``z``'s rows scaled to unit length (float32)."""
    return (z / np.maximum(np.linalg.norm(z, axis=-1, keepdims=True), 1e-8)).astype(np.float32)


class Collector:
    """Runs Algorithm 1's bins with given critic weights (in the collector process, or inline).

    Args:
        config: the run.
        autoencoder_path: the ``es_model="autoencoder"`` checkpoint, when the run scores goals with it.
        split: the objects of the bins (``"train"``: the loop's; ``"test"``: novel objects, for offline studies).

    Raises:
        ValueError: an autoencoder run without ``autoencoder_path``.
    """

    def __init__(self, config: LoopConfig, autoencoder_path: str | None = None, split: str = "train") -> None:
        torch.set_num_threads(1)
        self.config = config
        self.env = make_env(split, config)
        self.model = Grasp2Vec.pretrained(name=config.embedding)
        self.policy = config.make_policy(make_critic(config), self.model)
        self.autoencoder: Grasp2Vec | None = None
        if config.uses_autoencoder:
            if autoencoder_path is None:
                raise ValueError("es_model='autoencoder' needs the autoencoder's checkpoint (autoencoder_path)")
            self.autoencoder = Grasp2Vec.load(autoencoder_path)

    def close(self) -> None:
        """Close the env."""
        self.env.close()

    def collect(self, chunk: int, weights: dict[str, torch.Tensor]) -> dict[str, Any]:
        """Collect chunk ``chunk``'s bins with ``weights``; returns the records and the time it took."""
        self.policy.critic.load_state_dict(weights)
        self.policy.critic.eval()
        start = time.perf_counter()
        c = self.config
        bins = range(chunk * c.bins_per_chunk, min((chunk + 1) * c.bins_per_chunk, c.bins))
        records = [r for b in bins for r in self.collect_bin(b)]
        return {"chunk": chunk, "records": records, "wall_s": time.perf_counter() - start}

    @torch.no_grad()
    def collect_bin(self, b: int) -> list[dict[str, Any]]:
        """One bin: the goal phase, then the instance phase; one record per grasp."""
        c, env = self.config, self.env
        seed = bin_seed(c.seed, 0, b)
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(7,)))
        generator = torch.Generator().manual_seed(int(seed % (2**63)))
        explore = c.exploration(b)
        obs, info = env.reset(seed=seed)
        records: list[dict[str, Any]] = []
        goals: list[int] = []  # record indices (in this bin) whose outcomes make G
        k = 0
        while k < c.goal_tries + c.instance_grasps:
            in_goal_phase = k < c.goal_tries and len(goals) < c.n_goals
            if not in_goal_phase and not goals:
                break  # the goal phase found nothing to command
            if not in_goal_phase and k < c.goal_tries:
                k = c.goal_tries  # the goal set is full: on to the instance phase
            goal = other = -1
            if in_goal_phase:
                if goals:
                    goal = goals[int(rng.integers(len(goals)))]  # the label of a goal-blind grasp
                if k > 0:
                    obs, info = env.reset(options={"same_goal": True})
                action = indiscriminate_action(env, info, rng)
                source = "goal_phase"
            else:
                pick = rng.choice(len(goals), size=min(2, len(goals)), replace=False)
                goal = goals[int(pick[0])]
                other = goals[int(pick[1])] if len(pick) > 1 else -1
                # The env is not told what the goal shows (-1): the loop is label-free; the oracle reads the
                # identities from the records.
                obs, info = env.reset(options={"goal_image": records[goal]["outcome"], "goal_object": -1})
                action, source = self._instance_action(obs, info, rng, generator, explore)
            records.append(self._record(b, len(records), obs, action, goal, other, source))
            if records[-1]["grasped"] and in_goal_phase:
                goals.append(records[-1]["k"])
            k += 1
        return records

    def _instance_action(self, obs: Any, info: dict[str, Any], rng: np.random.Generator,
                         generator: torch.Generator, explore: float) -> tuple[np.ndarray, str]:
        """The instance phase's action and who chose it: uniform, the indiscriminate grasper, or the policy."""
        u = rng.random()
        if u < self.config.random_eps:
            return rng.uniform(-1.0, 1.0, 3).astype(np.float32), "random"
        if u < self.config.random_eps + explore:
            return indiscriminate_action(self.env, info, rng), "indiscriminate"
        return self.policy.grasp(self.env, obs, info, deterministic=False, rng=rng, generator=generator), "policy"

    def _record(self, b: int, k: int, obs: Any, action: np.ndarray, goal: int, other: int,
                source: str) -> dict[str, Any]:
        """Grasp with ``action`` from ``obs`` and describe it (every next grasp starts from a reset)."""
        scene = np.array(obs["observation"])
        obs, _, _, _, step_info = self.env.step(action)
        grasped = bool(step_info["grasp_success"])
        record: dict[str, Any] = {
            "bin": b, "k": k, "scene": scene, "action": np.asarray(action, np.float32),
            "grasped": grasped, "held": tuple(lifted_objects(step_info)) if grasped else (),
            "goal": goal, "other": other, "source": source, "outcome": None,
            "next_scene": np.array(obs["observation"]),  # the scene after the grasp (for Minari export)
            "mask": step_info.get("pregrasp_mask"),  # object ids of the scene's pixels (evaluation only)
        }
        if grasped:
            outcome = np.array(obs["achieved_goal"])
            record["outcome"] = outcome
            record["emb"] = self.policy.unit_embedding(outcome[None])[0]
            if self.autoencoder is not None:
                record["ae"] = unit_rows(self.autoencoder.embed_outcome(outcome[None]).float().numpy())[0]
        return record


__all__ = ["Collector", "indiscriminate_action", "unit_rows"]
