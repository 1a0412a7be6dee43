"""Grasp proposals in the observation (g2v_sb3.instance.proposals) and QTOpt choosing among them."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces
from stable_baselines3.common.buffers import DictReplayBuffer

import g2v_envs  # noqa: F401  (registers the ids)
from g2v_sb3.instance.proposals import PROPOSAL_SOURCES, PROPOSALS_KEY, GraspProposals, pose_proposals
from g2v_sb3.qtopt import QTOpt
from tests.qtopt_toys import ColorGoalBandit, TinyEmbedder

torch.set_num_threads(1)


class ProposedColorBandit(ColorGoalBandit):
    """ColorGoalBandit whose observation also proposes four actions: the two squares' centres (in a random order)
    and two far from both. Picking among them by the goal is the whole task (chance: 1 of 4)."""

    def __init__(self, size: int = 32) -> None:
        super().__init__(size)
        self.observation_space = spaces.Dict({**self.observation_space.spaces,
                                              PROPOSALS_KEY: spaces.Box(-1, 1, (4, 2), np.float32)})

    def _obs(self, achieved):
        obs = super()._obs(achieved)
        if not hasattr(self, "proposals") or not np.any(achieved):
            order = self.np_random.permutation(2)
            far = np.array([[0.95, -0.95], [-0.95, 0.95]])
            self.proposals = np.concatenate([self.p[order], far]).astype(np.float32)
        return {**obs, PROPOSALS_KEY: self.proposals.copy()}

    def reset(self, *, seed=None, options=None):
        if hasattr(self, "proposals"):
            del self.proposals
        return super().reset(seed=seed, options=options)


def test_qtopt_with_proposals_acts_on_its_critics_best_proposal_and_explores_with_proposals():
    env = ProposedColorBandit()
    model = QTOpt("MultiInputPolicy", env, seed=0, buffer_size=200, learning_starts=40, exploration_fraction=1.0,
                  replay_buffer_class=DictReplayBuffer, policy_kwargs={"embedder": TinyEmbedder(),
                                                                       "proposals_key": PROPOSALS_KEY})
    model.learn(60)
    # every action taken, in the warm-up (40) and while exploring, was one of its observation's proposals
    buffer = model.replay_buffer
    n = buffer.pos
    actions, proposals = buffer.actions[:n, 0], buffer.observations[PROPOSALS_KEY][:n, 0]
    assert n == 60 and all(np.abs(proposals[i] - actions[i]).max(axis=1).min() < 1e-6 for i in range(n))
    # the greedy action is the proposal of highest Q1, by hand, and the same every time
    obs, _ = env.reset(seed=3)
    action, _ = model.predict(obs, deterministic=True)
    batch, _ = model.policy.obs_to_tensor(obs)
    with torch.no_grad():
        q = [float(model.policy.q_values(batch, torch.as_tensor(p)[None])) for p in obs[PROPOSALS_KEY]]
    assert np.array_equal(action, obs[PROPOSALS_KEY][int(np.argmax(q))])
    assert np.array_equal(action, model.predict(obs, deterministic=True)[0])


def test_qtopt_learns_to_choose_the_proposals_that_reach_a_square():
    """500 steps teach the critic which proposals reach a square (2 of 4); which square the goal names it does not
    learn at this budget (as the image-goal test in test_qtopt says of the CEM)."""
    env = ProposedColorBandit()
    model = QTOpt("MultiInputPolicy", env, seed=0, buffer_size=1000, learning_starts=100, exploration_fraction=0.5,
                  learning_rate=1e-3, replay_buffer_class=DictReplayBuffer,
                  policy_kwargs={"embedder": TinyEmbedder(), "proposals_key": PROPOSALS_KEY, "n_channels": 16})
    model.learn(500)
    test = ProposedColorBandit()
    test.reset(seed=11)
    squares = wins = 0.0
    for _ in range(100):
        obs, _ = test.reset()
        action = model.predict(obs, deterministic=True)[0]
        squares += float(np.abs(obs[PROPOSALS_KEY][:2] - action).max(axis=1).min() < 1e-5)
        wins += test.step(action)[1]
    # a random proposal: a square 0.5 of the time, the goal's 0.25
    assert squares >= 90 and wins >= 40, (squares, wins)


def test_the_policy_refuses_a_proposals_key_that_is_not_a_box_of_actions():
    env = ColorGoalBandit()
    with pytest.raises(ValueError, match="proposals_key='proposals'"):
        QTOpt("MultiInputPolicy", env, policy_kwargs={"embedder": TinyEmbedder(), "proposals_key": "proposals"})


def test_grasp_proposals_are_algorithm_1s_candidates_for_the_same_scene():
    from g2v_sb3 import Grasp2Vec
    from g2v_sb3.instance.algorithm1 import LoopConfig, make_env
    from g2v_sb3.instance.algorithm1.config import make_critic
    from g2v_sb3.instance.critic import PROPOSERS

    assert set(PROPOSAL_SOURCES) == set(PROPOSERS)
    config = LoopConfig(proposer="critic", n_proposals=8)
    policy = config.make_policy(make_critic(config), Grasp2Vec.pretrained())
    env = GraspProposals(make_env("train", config), n=8, source="critic")
    obs, info = env.reset(seed=4)
    assert obs[PROPOSALS_KEY].shape == (8, 3) and env.observation_space[PROPOSALS_KEY].shape == (8, 3)
    assert np.array_equal(obs[PROPOSALS_KEY], policy.propose(env, info, np.random.default_rng(0)))
    assert env.observation_space.contains(obs)
    taken = obs[PROPOSALS_KEY][2]
    obs, _, terminated, _, info = env.step(taken)
    # A pose grasp ends the episode: nothing is ranked for the terminal scene, its proposals are the grasp taken
    assert terminated and np.array_equal(obs[PROPOSALS_KEY], np.tile(taken, (8, 1)))
    assert env.observation_space.contains(obs)
    env.close()
    with pytest.raises(ValueError, match="control='continuous'"):
        GraspProposals(gym.make("g2v/KukaInstanceGrasp-v0", control="continuous"))
    with pytest.raises(ValueError, match="source='sample'"):
        pose_proposals(env, info, 8, "sample")
    with pytest.raises(ValueError, match="depth=True"):
        pose_proposals(env, {}, 8, "critic")


def test_proposals_through_gymnasiums_and_sb3s_vector_envs() -> None:
    """As outside code vectorises it: gym.make_vec with the wrapper (next-step autoreset), and SB3's DummyVecEnv
    (reset at once, the terminal observation in info). Each env's proposals are its own scene's: after each
    autoreset the proposals are a fresh scene's plans, not the repeated grasp of the terminal step."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    kwargs = {"control": "pose", "depth": True, "n_objects": 3}
    vec = gym.make_vec("g2v/KukaInstanceGrasp-v0", num_envs=2, vectorization_mode="sync",
                       wrappers=[lambda e: GraspProposals(e, n=4, source="depth")], **kwargs)
    assert vec.single_observation_space[PROPOSALS_KEY].shape == (4, 3)
    obs, _ = vec.reset(seed=[3, 4])
    assert obs[PROPOSALS_KEY].shape == (2, 4, 3) and not np.array_equal(*obs[PROPOSALS_KEY])
    for _ in range(2):  # a grasp (terminal: the grasp taken, repeated), then the autoreset's fresh proposals
        taken = obs[PROPOSALS_KEY][:, 0]
        obs, _, terminated, _, _ = vec.step(taken)
        assert terminated.all() and np.array_equal(obs[PROPOSALS_KEY], np.repeat(taken[:, None], 4, axis=1))
        obs, _, terminated, _, _ = vec.step(taken)  # ignored by the autoreset
        assert not terminated.any() and len(np.unique(obs[PROPOSALS_KEY][0], axis=0)) > 1
        assert vec.observation_space.contains(obs)
    vec.close()
    sb3 = DummyVecEnv([lambda s=s: GraspProposals(gym.make("g2v/KukaInstanceGrasp-v0", **kwargs), n=4,
                                                  source="depth", seed=s) for s in (0, 1)])
    sb3.seed(5)
    obs = sb3.reset()
    taken = obs[PROPOSALS_KEY][:, 1]
    obs, _, dones, infos = sb3.step(taken)
    # done: the returned observation is the next scene's (fresh proposals), the terminal one is in info
    assert dones.all()
    for i in range(2):
        assert np.array_equal(infos[i]["terminal_observation"][PROPOSALS_KEY], np.tile(taken[i], (4, 1)))
        assert len(np.unique(obs[PROPOSALS_KEY][i], axis=0)) > 1
    sb3.close()
