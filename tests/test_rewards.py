"""compute_reward: batched, equal to the step reward, and right under SB3's stock HerReplayBuffer."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import HerReplayBuffer
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecTransposeImage

from g2v_envs.scripted import scripted_pose_action
from g2v_sb3.reward.relabel import GoalRelabelingReplayBuffer, Label
from g2v_sb3.reward.rewards import Grasp2VecReward
from tests.goal_toy_env import QuadrantColourEmbedder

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
    chance. Where the achieved image is not one the env made, the step's info says what it lifted; infos recorded
    before ``held_objects`` existed fall back to ``grasped_object``.
    """
    env = gym.make("g2v/KukaInstanceGrasp-v0", **KW)
    base = env.unwrapped
    obs, info = env.reset(seed=0)
    goal = info["goal_object"]
    other = next(o for o in info["object_ids"] if o != goal)
    unknown = np.full((32, 32, 3), 7, np.uint8)  # an achieved image the env never made
    infos = np.array([{"grasp_success": True, "grasped_object": other, "held_objects": [other, goal]},
                      {"grasp_success": True, "grasped_object": goal, "held_objects": [goal, other]},
                      {"grasp_success": True, "grasped_object": other, "held_objects": [other]},
                      {"grasp_success": False, "grasped_object": -1, "held_objects": []},
                      {"grasp_success": True, "grasped_object": goal},  # an older info
                      {"grasp_success": True, "grasped_object": other}], dtype=object)
    desired = np.stack([obs["desired_goal"]] * len(infos))
    rewards = base.compute_reward(np.stack([unknown] * len(infos)), desired, infos)
    np.testing.assert_array_equal(rewards, [1.0, 1.0, 0.0, 0.0, 1.0, 0.0])
    env.close()


def _mixed_action(env: gym.Env, k: int, rng: np.random.Generator) -> np.ndarray:
    """Episode ``k``'s pose action, by ``k % 3``: a scripted grasp of the goal, of another object of the bin, or a
    random one (mostly a miss)."""
    base = env.unwrapped
    others = [o for o in base.world.scene.in_bin if o != base.goal_object]
    if k % 3 == 0:
        return scripted_pose_action(env)
    if k % 3 == 1 and others:
        return scripted_pose_action(env, object_id=int(rng.choice(others)))
    return rng.uniform(-1, 1, 3).astype(np.float32)


def _identities(env: gym.Env, n: int, seed: int) -> tuple[list[tuple[np.ndarray, set[int]]], list[dict]]:
    """``n`` pose episodes: scripted at the goal, at another object of the bin, or random. Returns every goal and
    outcome image with the objects it shows, taken from the simulation (goal id; what rose with the gripper,
    measured independently of the env's info from the objects' heights), and each step's info.
    """
    rng = np.random.default_rng(seed)
    base = env.unwrapped
    images: list[tuple[np.ndarray, set[int]]] = []
    infos = []
    for k in range(n):
        obs, info = env.reset(seed=seed + k)
        images.append((obs["desired_goal"], {info["goal_object"]}))
        action = _mixed_action(env.unwrapped, k, rng)
        before = {o: base.world.sim.get_pose(base.world.scene.body_of(o))[0][2] for o in info["object_ids"]}
        obs, _, _, _, info = env.step(action)
        # Lifted objects end the grasp parked out of the bin, well above where they lay.
        risen = {o for o, z in before.items() if o not in base.world.scene.in_bin}
        assert risen == (set(info["held_objects"]) if info["grasp_success"] else set()), (risen, info)
        images.append((obs["achieved_goal"], risen))
        infos.append(info)
    return images, infos


def test_compute_reward_scores_the_desired_goal_it_is_given_for_every_pair() -> None:
    """The defect third-party relabeling exposed: the answer used to come from the episode's own goal id in
    ``info``, whatever ``desired_goal`` was. Every (outcome, goal-or-outcome image) pair is now scored by what
    the desired image shows and what the outcome lifted, with the step's info alongside, as SB3 passes it.
    """
    env = gym.make("g2v/KukaInstanceGrasp-v0", **KW)
    base = env.unwrapped
    images, infos = _identities(env, 12, seed=40)
    outcomes = [(images[2 * k + 1], infos[k]) for k in range(len(infos))]
    lifted_other = [i for (_, _), i in outcomes if i["grasp_success"] and not i["is_success"]]
    assert any(i["is_success"] for _, i in outcomes) and lifted_other, "need goal lifts and other-object lifts"
    achieved, desired, pair_infos, expected = [], [], [], []
    for (a_image, lifted), info in outcomes:
        for d_image, shown in images:
            achieved.append(a_image)
            desired.append(d_image)
            pair_infos.append(info)
            expected.append(1.0 if lifted & shown else 0.0)
    rewards = base.compute_reward(np.stack(achieved), np.stack(desired), np.array(pair_infos, dtype=object))
    np.testing.assert_array_equal(rewards, np.array(expected, np.float32))
    # Stock HER's infos are empty dicts unless copy_info_dict=True: the same answers from the images alone.
    empty = np.array([{} for _ in pair_infos], dtype=object)
    np.testing.assert_array_equal(base.compute_reward(np.stack(achieved), np.stack(desired), empty), rewards)
    # The regression cases: a grasp that lifted another object than the commanded one achieved its own outcome,
    # and a grasp that lifted the commanded object does not reach another object's goal.
    for (a_image, lifted), info in outcomes:
        assert base.compute_reward(a_image, a_image, info) == (1.0 if lifted else 0.0)
        for d_image, shown in images:
            if shown and not shown & lifted:
                assert base.compute_reward(a_image, d_image, info) == 0.0
    env.close()


def _fill(venv: VecEnv, buffer: Any, n_episodes: int, seed: int) -> dict[bytes, frozenset[int]]:
    """Add scripted (at the goal, at another object) and random pose episodes of ``venv``'s instance envs to
    ``buffer``; returns what each goal and outcome image shows (keyed by its stored bytes), from the simulation.
    """
    truth: dict[bytes, frozenset[int]] = {}

    def record(image: np.ndarray, ids: set[int]) -> None:
        truth[np.ascontiguousarray(image).tobytes()] = frozenset(ids)

    rng = np.random.default_rng(seed)
    venv.seed(seed)
    obs = venv.reset()
    inner = [e.unwrapped for e in venv.unwrapped.envs]  # type: ignore[attr-defined]
    for k in range(n_episodes):
        actions = []
        for e, env in enumerate(inner):
            record(obs["desired_goal"][e], {env.goal_object})
            actions.append(_mixed_action(env, k + e, rng))
        new_obs, rewards, dones, infos = venv.step(np.stack(actions))
        assert dones.all()
        next_obs = {key: np.stack([i["terminal_observation"][key] for i in infos]) for key in obs}
        for e, info in enumerate(infos):
            record(next_obs["achieved_goal"][e], set(info["held_objects"]) if info["grasp_success"] else set())
        buffer.add(obs, next_obs, np.stack(actions), rewards, dones, infos)
        obs = new_obs
    return truth


def _pairs(samples: Any, first: int = 0) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """(achieved, desired, reward) of each sampled item from ``first`` on, images as uint8 arrays."""
    out = []
    for i in range(first, len(samples.rewards)):
        achieved = samples.next_observations["achieved_goal"][i].cpu().numpy().astype(np.uint8)
        desired = samples.observations["desired_goal"][i].cpu().numpy().astype(np.uint8)
        out.append((achieved, desired, float(samples.rewards[i])))
    return out


def _make_venv(n_envs: int = 2, model: Any = None, **kwargs: Any) -> VecEnv:
    def make() -> gym.Env:
        env = gym.make("g2v/KukaInstanceGrasp-v0", **{**KW, **kwargs})
        return env if model is None else Grasp2VecReward(env, model)
    # Two envs in one process behind VecTransposeImage, as SB3's algorithms set them up: HER asks the first env to
    # score both envs' transitions.
    return VecTransposeImage(DummyVecEnv([make] * n_envs))


@pytest.mark.parametrize(("strategy", "copy_info_dict"), [("final", True), ("future", True), ("future", False)])
def test_stock_her_relabels_every_transition_with_the_reward_of_its_relabeled_goal(
        strategy: str, copy_info_dict: bool) -> None:
    """Each step's stored info passed along (``copy_info_dict=True``) or none: every relabeled reward is 1 exactly
    when the relabeled goal shows an object that the transition's grasp lifted.
    """
    venv = _make_venv()
    buffer = HerReplayBuffer(256, venv.observation_space, venv.action_space, env=venv, n_envs=venv.num_envs,
                             n_sampled_goal=4, goal_selection_strategy=strategy, copy_info_dict=copy_info_dict)
    truth = _fill(venv, buffer, n_episodes=8, seed=3)
    np.random.seed(3)  # SB3's buffer samples with the global generator
    samples = buffer.sample(256)
    n_real = 256 - int(buffer.her_ratio * 256)  # SB3 concatenates real samples first, then virtual ones
    pairs = _pairs(samples, n_real)
    for achieved, desired, reward in pairs:
        assert reward == (1.0 if truth[achieved.tobytes()] & truth[desired.tobytes()] else 0.0)
    assert 0 < sum(r for _, _, r in pairs) < len(pairs)
    venv.close()


def test_grasp2vec_reward_under_stock_her_scores_each_relabeled_goal_by_its_own_embedding() -> None:
    """The ES reward of a relabeled transition is the cosine of the *relabeled* goal's embedding with the
    outcome's (after a grasp that held something; else 0), computed here by hand from the embedder.
    """
    model = QuadrantColourEmbedder()
    venv = _make_venv(model=model)
    buffer = HerReplayBuffer(256, venv.observation_space, venv.action_space, env=venv, n_envs=venv.num_envs,
                             n_sampled_goal=4, goal_selection_strategy="future", copy_info_dict=True)
    truth = _fill(venv, buffer, n_episodes=6, seed=8)
    held = {key for key, ids in truth.items() if ids}  # outcomes that held something, and goal images
    np.random.seed(8)
    samples = buffer.sample(128)
    pairs = _pairs(samples)
    n_real = 128 - int(buffer.her_ratio * 128)

    def cosine(achieved: np.ndarray, desired: np.ndarray) -> float:
        z = model.embed_outcome(np.moveaxis(np.stack([achieved, desired]), 1, -1)).numpy().astype(np.float64)
        expected = float(z[0] @ z[1] / np.linalg.norm(z[0]) / np.linalg.norm(z[1]))
        return expected if achieved.tobytes() in held else 0.0

    for achieved, desired, reward in pairs[n_real:]:  # a one-step episode's future goal is its own outcome
        assert reward == pytest.approx(cosine(achieved, desired), abs=1e-5)
    # Any other goal handed with the same outcomes and infos, as a relabeling scheme of one's own would.
    achieved = np.stack([a for a, _, _ in pairs])
    desired = np.roll(np.stack([d for _, d, _ in pairs]), 1, axis=0)
    infos = [{"grasp_success": a.tobytes() in held} for a in achieved]
    rewards = venv.env_method("compute_reward", achieved, desired, infos, indices=[0])[0]
    expected = [cosine(a, d) for a, d in zip(achieved, desired, strict=True)]
    np.testing.assert_allclose(rewards, expected, atol=1e-5)
    assert len({round(float(r), 4) for r in rewards}) > 3  # the goals differ, and so do their scores
    venv.close()


def test_relabeling_buffer_oracle_scores_every_label_by_what_its_goal_shows() -> None:
    """``GoalRelabelingReplayBuffer(oracle=True)`` on the real env: commanded, posthoc and auxiliary goals all get
    reward 1 exactly when the goal image shows an object the grasp lifted.
    """
    # Bins of three kept for five episodes: an auxiliary goal (another episode's goal) then often shows an object
    # of the bin, so some auxiliary labels are reached, whatever the physics makes of the grasps.
    venv = _make_venv(episodes_per_bin=5)
    buffer = GoalRelabelingReplayBuffer(256, venv.observation_space, venv.action_space, n_envs=venv.num_envs,
                                        device="cpu", schemes=("pl", "aux"), oracle=True, seed=0)
    truth = _fill(venv, buffer, n_episodes=10, seed=11)
    batch = buffer.sample_labeled(400)
    pairs = _pairs(batch.samples)
    for label in Label:
        mine = [pairs[i] for i in np.flatnonzero(batch.labels == label)]
        assert any(r == 1.0 for _, _, r in mine), label
        # A posthoc goal is the grasp's own outcome: always reached; the others are reached only sometimes.
        assert (label == Label.POSTHOC) == all(r == 1.0 for _, _, r in mine), label
        for achieved, desired, reward in mine:
            assert reward == (1.0 if truth[achieved.tobytes()] & truth[desired.tobytes()] else 0.0), label
    venv.close()
