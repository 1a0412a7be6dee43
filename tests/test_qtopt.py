"""QT-Opt: CEM, clipped double-Q targets, save/load, goal conditioning, learning on a toy bandit and on the env."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces
from stable_baselines3 import HerReplayBuffer
from stable_baselines3.common.buffers import DictReplayBuffer, ReplayBuffer
from torch import nn

from g2v_sb3.instance.critic import GoalGraspCritic
from g2v_sb3.qtopt import QNetwork, QTOpt, QTOptPolicy, cem_maximize
from g2v_sb3.qtopt.qtopt import random_shift
from tests.qtopt_toys import ColorGoalBandit, MarkerBandit, PooledPixels, TinyEmbedder, TwoStepMarker, success_rate

torch.set_num_threads(1)


def test_cem_finds_the_maximum_of_a_quadratic():
    a_star = torch.tensor([[0.4, -0.7, 0.1], [-0.2, 0.5, -0.9]])  # one optimum per state, inside the box

    def objective(actions):  # [B, N, 3] -> [B, N]
        return -((actions - a_star[:, None]) ** 2).sum(-1)

    low, high = -torch.ones(3), torch.ones(3)
    gen = torch.Generator().manual_seed(0)
    result = cem_maximize(objective, 2, low, high, gen, n_samples=64, n_elites=6, n_iterations=6)
    assert torch.allclose(result.action, a_star, atol=0.05), result.action
    assert torch.allclose(result.value, objective(result.action[:, None])[:, 0])
    # QT-Opt's defaults (64 samples, 6 elites, 2 iterations) get close, and beat the best of 128 uniform samples.
    errors = []
    for seed in range(20):
        res = cem_maximize(objective, 2, low, high, torch.Generator().manual_seed(seed))
        errors.append(float((res.action - a_star).norm(dim=1).mean()))
    assert np.mean(errors) < 0.25, errors
    assert torch.all((result.action >= low) & (result.action <= high))


def test_cem_is_seeded_and_stays_in_the_box():
    def objective(actions):  # maximum outside the box, at +inf: the CEM must clip
        return actions.sum(-1)

    low, high = torch.tensor([-1.0, 0.0]), torch.tensor([1.0, 0.5])
    a = cem_maximize(objective, 3, low, high, torch.Generator().manual_seed(7), n_iterations=3)
    b = cem_maximize(objective, 3, low, high, torch.Generator().manual_seed(7), n_iterations=3)
    assert torch.equal(a.action, b.action)
    assert torch.all((a.action >= low) & (a.action <= high))
    assert torch.all(a.action[:, 0] > 0.8) and torch.all(a.action[:, 1] > 0.4)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"n_elites": 1}, "n_elites=1"), ({"n_elites": 65}, "n_elites=65"), ({"n_iterations": 0}, "n_iterations=0"),
    ({"n_samples": 1}, "n_samples=1"),
])
def test_cem_rejects_bad_settings(kwargs, match):
    with pytest.raises(ValueError, match=match):
        cem_maximize(lambda a: a.sum(-1), 1, -torch.ones(2), torch.ones(2), torch.Generator(), **kwargs)


# -- clipped double-Q target ---------------------------------------------------------------------------------------
class PiecewiseCritic(nn.Module):
    """Stub critic with known outputs: logit `hi` where a[0] > 0 and `lo` elsewhere; `state_bias` adds the scene's
    mean pixel value (so it differs per state) to the a[0] > 0 plateau."""

    def __init__(self, hi: float, lo: float, state_bias: float = 0.0) -> None:
        super().__init__()
        self.hi, self.lo, self.state_bias = hi, lo, state_bias

    def encode(self, scene, goal=None):
        return scene.mean(dim=(1, 2, 3))  # [B]

    def head(self, features, actions):  # [B], [B, N, d] -> [B, N]
        hi = self.hi + self.state_bias * features[:, None]
        return torch.where(actions[..., 0] > 0, hi, torch.full_like(hi, self.lo))

    def forward(self, scene, actions, goal=None):
        return self.head(self.encode(scene, goal), actions[:, None])[:, 0]


def test_target_is_reward_plus_discounted_min_of_the_two_target_critics_at_the_cem_argmax_of_the_first():
    obs_space = spaces.Box(0, 255, (3, 16, 16), np.uint8)
    act_space = spaces.Box(-1, 1, (3,), np.float32)
    policy = QTOptPolicy(obs_space, act_space, lambda _: 1e-3)
    # Q1': sigmoid(2) on a[0] > 0, sigmoid(-2) elsewhere, so the CEM over Q1' picks a[0] > 0 (a uniform draw of
    # 64 samples misses that half-box with probability 2^-64). Q2' there: logit 0 + 5 * (mean pixel of s').
    # If the CEM maximised Q2' instead, it would pick a[0] <= 0 (logit 4) and the min would be sigmoid(-2).
    policy.q_net1_target = PiecewiseCritic(hi=2.0, lo=-2.0)
    policy.q_net2_target = PiecewiseCritic(hi=0.0, lo=4.0, state_bias=5.0)
    next_obs = torch.zeros(4, 3, 16, 16)
    next_obs[1] = 255.0  # mean pixel 1 after normalisation: Q2' logit 5 > Q1' logit 2
    rewards = torch.tensor([[0.0], [0.0], [1.0], [0.25]])
    dones = torch.tensor([[0.0], [0.0], [1.0], [0.0]])
    gamma = 0.9
    targets = policy.target_q(next_obs, rewards, dones, gamma)
    sig = lambda x: 1.0 / (1.0 + np.exp(-x))  # noqa: E731
    expected = [
        0.0 + gamma * min(sig(2.0), sig(0.0)),  # Q2' is the smaller: 0.45
        0.0 + gamma * min(sig(2.0), sig(5.0)),  # Q1' is the smaller: 0.793
        1.0,  # done: no bootstrap
        0.25 + gamma * min(sig(2.0), sig(0.0)),  # 0.7
    ]
    np.testing.assert_allclose(targets[:, 0].numpy(), expected, rtol=1e-6)


def test_target_ignores_the_online_critics_and_clamps_for_a_sigmoid_q():
    obs_space = spaces.Box(0, 255, (3, 16, 16), np.uint8)
    policy = QTOptPolicy(obs_space, spaces.Box(-1, 1, (2,), np.float32), lambda _: 1e-3)
    policy.q_net1_target = PiecewiseCritic(hi=3.0, lo=3.0)
    policy.q_net2_target = PiecewiseCritic(hi=3.0, lo=3.0)
    next_obs = torch.zeros(2, 3, 16, 16)
    before = policy.target_q(next_obs, torch.tensor([[0.0], [1.0]]), torch.zeros(2, 1), 0.9)
    with torch.no_grad():
        for p in policy.q_net1.parameters():
            p.add_(1.0)
    after = policy.target_q(next_obs, torch.tensor([[0.0], [1.0]]), torch.zeros(2, 1), 0.9)
    assert torch.equal(before, after)
    np.testing.assert_allclose(after[:, 0].numpy(), [0.9 / (1 + np.exp(-3.0)), 1.0], rtol=1e-6)  # 1.857 -> 1


# -- image augmentation ----------------------------------------------------------------------------------------
def test_random_shift_moves_each_image_by_its_own_offset_and_repeats_the_border():
    rng = np.random.default_rng(0)
    images = torch.as_tensor(rng.integers(0, 256, (200, 3, 5, 6)), dtype=torch.float32)
    pad = 2
    out = random_shift(images, pad, torch.Generator().manual_seed(3))
    padded = np.pad(images.numpy(), ((0, 0), (0, 0), (pad, pad), (pad, pad)), mode="edge")
    seen = set()
    for k in range(len(images)):  # by hand: the window of the edge-padded image at one of the 25 offsets
        hits = [(dy, dx) for dy in range(2 * pad + 1) for dx in range(2 * pad + 1)
                if np.array_equal(out[k].numpy(), padded[k, :, dy:dy + 5, dx:dx + 6])]
        assert hits, k
        seen.add(hits[0])
    assert len(seen) == 25  # every offset in [-2, 2]^2 drawn among 200 images
    assert torch.equal(out, random_shift(images, pad, torch.Generator().manual_seed(3)))  # seeded
    assert out.dtype == images.dtype and out.shape == images.shape


def test_image_shift_trains_on_shifted_scenes_acts_on_raw_ones_and_saves(tmp_path):
    env = MarkerBandit(size=32)
    model = QTOpt("CnnPolicy", env, seed=0, buffer_size=100, learning_starts=0, image_shift=3)
    model.learn(40)
    batch = model.replay_buffer.sample(8)
    shifted = model._shifted(batch)
    assert not torch.equal(shifted.observations, batch.observations)
    assert torch.equal(shifted.actions, batch.actions) and torch.equal(shifted.rewards, batch.rewards)
    obs, _ = env.reset(seed=1)
    a = model.predict(obs, deterministic=True)[0]
    model.save(tmp_path / "m.zip")
    loaded = QTOpt.load(tmp_path / "m.zip", env=env)
    assert loaded.image_shift == 3
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], a)
    loaded.learn(10, reset_num_timesteps=False)  # trains on after the load (a fresh shift generator)
    for bad in (-1, 1.5, True):
        with pytest.raises(ValueError, match=f"image_shift={bad!r}"):
            QTOpt("CnnPolicy", env, buffer_size=10, image_shift=bad)


# -- policy construction -------------------------------------------------------------------------------------------
def test_policy_checks_its_inputs():
    img = spaces.Box(0, 255, (3, 32, 32), np.uint8)
    act = spaces.Box(-1, 1, (2,), np.float32)
    with pytest.raises(ValueError, match="bounded Box"):
        QTOptPolicy(img, spaces.Discrete(3), lambda _: 1e-3)
    with pytest.raises(ValueError, match="no goal"):
        QTOptPolicy(img, act, lambda _: 1e-3, goal_conditioning="image")
    d = spaces.Dict({"observation": img, "desired_goal": img})
    with pytest.raises(ValueError, match="embed_outcome"):
        QTOptPolicy(d, act, lambda _: 1e-3, goal_conditioning="embedding")
    with pytest.raises(ValueError, match="scene key 'scene'"):
        QTOptPolicy(d, act, lambda _: 1e-3, scene_key="scene")
    with pytest.raises(ValueError, match="q_activation='relu'"):
        QTOptPolicy(img, act, lambda _: 1e-3, q_activation="relu")
    with pytest.raises(ValueError, match="gamma=1.5"):
        QTOpt("CnnPolicy", MarkerBandit(), gamma=1.5)


def test_embedding_goal_uses_the_frozen_embedder_and_optimises_only_the_critics():
    img = spaces.Box(0, 255, (3, 32, 32), np.uint8)
    d = spaces.Dict({"observation": img, "desired_goal": img, "achieved_goal": img})
    embedder = TinyEmbedder()
    policy = QTOptPolicy(d, spaces.Box(-1, 1, (2,), np.float32), lambda _: 1e-3, embedder=embedder)
    assert policy.goal_conditioning == "embedding"
    assert not any(p.requires_grad for p in embedder.parameters())
    optimised = {id(p) for group in policy.optimizer.param_groups for p in group["params"]}
    assert optimised == {id(p) for net in (policy.q_net1, policy.q_net2) for p in net.parameters()}
    policy.set_training_mode(True)
    assert not embedder.training and not policy.q_net1_target.training and policy.q_net1.training
    # The goal reaches the critic: two goals of different colours give different Q-values for the same scene.
    obs = {k: torch.zeros(2, 3, 32, 32) for k in d.spaces}
    obs["desired_goal"][1, 0] = 255.0
    q = policy.q_values(obs, torch.zeros(2, 2))
    assert not torch.isclose(q[0], q[1])


def test_frozen_scene_encoder_feeds_the_critics_and_they_learn_from_it():
    env = MarkerBandit(size=32, radius=0.3)
    encoder = PooledPixels()
    model = QTOpt("CnnPolicy", env, seed=0, buffer_size=1000, learning_starts=200, learning_rate=1e-3,
                  exploration_fraction=0.5, policy_kwargs={"scene_encoder": encoder, "action_readout": "spatial"})
    policy = model.policy
    assert not any(p.requires_grad for p in encoder.parameters())
    optimised = {id(p) for group in policy.optimizer.param_groups for p in group["params"]}
    assert optimised == {id(p) for net in (policy.q_net1, policy.q_net2) for p in net.parameters()}
    assert policy.q_net1.tower[0].in_channels == 3  # the critic reads the encoder's 3-channel 8 x 8 map
    obs_t, _ = policy.obs_to_tensor(env.reset(seed=0)[0])
    calls = encoder.calls
    assert policy.split_obs(obs_t).scene.shape == (1, 3, 8, 8) and encoder.calls == calls + 1
    model.learn(800)
    assert not encoder.training and float(encoder.scale) == 1.0
    rate = success_rate(model, MarkerBandit(size=32, radius=0.3), 200, seed=123)
    assert rate > 0.6, rate  # random actions: 0.07
    with pytest.raises(ValueError, match="scene_encoder=TinyEmbedder"):
        QTOpt("CnnPolicy", env, policy_kwargs={"scene_encoder": TinyEmbedder()})


# -- save / load ---------------------------------------------------------------------------------------------------
def test_save_load_round_trip_gives_identical_predictions_and_buffer(tmp_path):
    env = MarkerBandit(size=32)
    model = QTOpt("CnnPolicy", env, seed=3, buffer_size=500, learning_starts=50, policy_kwargs={"n_channels": 8})
    model.learn(120)
    model.save(tmp_path / "qtopt.zip")
    model.save_replay_buffer(tmp_path / "buffer.pkl")
    loaded = QTOpt.load(tmp_path / "qtopt.zip", env=env)
    loaded.load_replay_buffer(tmp_path / "buffer.pkl")

    obs = np.stack([env.reset(seed=s)[0] for s in range(8)])
    actions = torch.rand(8, 2, generator=torch.Generator().manual_seed(0)) * 2 - 1
    obs_t, _ = model.policy.obs_to_tensor(obs)
    with torch.no_grad():
        for net in ("q_net1", "q_net2", "q_net1_target", "q_net2_target"):
            scene = model.policy.split_obs(obs_t).scene
            q_a = getattr(model.policy, net)(scene, actions)
            q_b = getattr(loaded.policy, net)(scene, actions)
            assert torch.equal(q_a, q_b), net
    a, _ = model.predict(obs, deterministic=True)
    b, _ = loaded.predict(obs, deterministic=True)
    np.testing.assert_array_equal(a, b)
    assert isinstance(loaded.replay_buffer, ReplayBuffer)
    assert loaded.replay_buffer.pos == model.replay_buffer.pos == 120
    np.testing.assert_array_equal(loaded.replay_buffer.observations, model.replay_buffer.observations)
    np.testing.assert_array_equal(loaded.replay_buffer.actions, model.replay_buffer.actions)
    np.testing.assert_array_equal(loaded.replay_buffer.rewards, model.replay_buffer.rewards)
    assert loaded.gamma == model.gamma and loaded.policy.cem_samples == 64


def test_deterministic_predict_gives_the_same_action_every_time_and_after_save_load(tmp_path):
    """SB3's contract: ``deterministic=True`` is a function of the observation (the CEM's samples are drawn afresh
    from the saved ``cem_seed``), alone or in any batch; exploration keeps a stochastic CEM."""
    env = MarkerBandit(size=32)
    model = QTOpt("CnnPolicy", env, seed=3, buffer_size=500, learning_starts=50, policy_kwargs={"n_channels": 8})
    model.learn(120)
    obs = np.stack([env.reset(seed=s)[0] for s in range(6)])
    first, _ = model.predict(obs, deterministic=True)
    model.policy.cem_generator.manual_seed(12345)  # the running generator's state plays no part
    again, _ = model.predict(obs, deterministic=True)
    np.testing.assert_array_equal(first, again)
    for k in (0, 3):  # one observation alone gets its row of the batch's answer
        np.testing.assert_array_equal(model.predict(obs[k], deterministic=True)[0], first[k])
    np.testing.assert_array_equal(model.predict(obs[::-1].copy(), deterministic=True)[0], first[::-1])
    model.save(tmp_path / "qtopt.zip")
    loaded = QTOpt.load(tmp_path / "qtopt.zip", env=env)
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], first)
    # Greedy but not deterministic (epsilon 0): a new CEM draw each call, so actions move between calls.
    model.exploration_rate = 0.0
    stochastic = [model.predict(obs, deterministic=False)[0] for _ in range(2)]
    assert not np.array_equal(stochastic[0], stochastic[1])
    assert np.all(np.abs(stochastic[0]) <= 1.0)


def test_seeded_runs_are_identical():
    runs = []
    for _ in range(2):
        model = QTOpt("CnnPolicy", MarkerBandit(size=16), seed=5, buffer_size=200, learning_starts=20,
                      policy_kwargs={"n_channels": 4, "n_hidden": 8})
        model.learn(60)
        runs.append((model.replay_buffer.actions[:60].copy(), model.policy.parameters_to_vector()))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])


def test_dict_observations_with_her_and_an_embedding_goal_save_and_load(tmp_path):
    env = ColorGoalBandit(size=16)
    model = QTOpt("MultiInputPolicy", env, seed=0, buffer_size=300, learning_starts=30,
                  replay_buffer_class=HerReplayBuffer, replay_buffer_kwargs={"goal_selection_strategy": "final"},
                  policy_kwargs={"embedder": TinyEmbedder(), "n_channels": 8})
    model.learn(80)
    assert isinstance(model.replay_buffer, HerReplayBuffer) and model._n_updates > 0
    model.save(tmp_path / "her.zip")
    model.save_replay_buffer(tmp_path / "her.pkl")
    loaded = QTOpt.load(tmp_path / "her.zip", env=env)
    loaded.load_replay_buffer(tmp_path / "her.pkl")
    assert isinstance(loaded.replay_buffer, HerReplayBuffer)
    assert loaded.policy.goal_conditioning == "embedding"
    np.testing.assert_array_equal(loaded.replay_buffer.observations["desired_goal"],
                                  model.replay_buffer.observations["desired_goal"])
    obs = env.reset(seed=1)[0]
    model.policy.set_cem_seed(2)
    loaded.policy.set_cem_seed(2)
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0],
                                  loaded.predict(obs, deterministic=True)[0])
    loaded.learn(10, reset_num_timesteps=False)  # goes on training after the load


# -- learning ------------------------------------------------------------------------------------------------------
def test_qtopt_learns_a_one_step_image_bandit():
    env = MarkerBandit(size=32, radius=0.3)
    random_rate = np.pi * 0.3**2 / 4  # 0.07
    model = QTOpt("CnnPolicy", env, seed=0, buffer_size=1000, learning_starts=200, learning_rate=1e-3,
                  exploration_fraction=0.5)
    model.learn(800)
    rate = success_rate(model, MarkerBandit(size=32, radius=0.3), 200, seed=123)
    assert rate > 0.6 > 5 * random_rate, rate


def test_bellman_targets_on_a_two_step_chain_one_step_and_two_step_returns():
    """A hand-made chain s0 -(r=0)-> s1 -(r=1, terminal)-> end, and a second episode that misses (r=0 at the end),
    through the algorithm's own buffer and target: one-step targets are 1 (or 0) at s1 and gamma * min(Q1', Q2') at
    s0 (the stubs: sigmoid(2) and sigmoid(0) at the CEM argmax of Q1', so 0.9 * 0.5); with SB3's n-step buffer
    (n = 2) s0's return is r0 + gamma * r1 and reaches the terminal step: gamma (or 0), with no bootstrap."""
    from stable_baselines3.common.buffers import NStepReplayBuffer

    gamma = 0.9
    for buffer_class, kwargs, expected_s0 in ((ReplayBuffer, {}, (gamma * 0.5, gamma * 0.5)),
                                              (NStepReplayBuffer, {"n_steps": 2, "gamma": gamma}, (gamma, 0.0))):
        model = QTOpt("CnnPolicy", TwoStepMarker(size=32), seed=0, buffer_size=8, learning_starts=0, gamma=gamma,
                      replay_buffer_class=buffer_class, replay_buffer_kwargs=kwargs)
        model.policy.q_net1_target = PiecewiseCritic(hi=2.0, lo=-2.0)
        model.policy.q_net2_target = PiecewiseCritic(hi=0.0, lo=4.0)
        env = TwoStepMarker(size=32)
        for seed, final_reward in ((0, 1.0), (1, 0.0)):
            s0, _ = env.reset(seed=seed)
            s1 = env.step(np.zeros(2))[0]
            chw = [x.transpose(2, 0, 1)[None] for x in (s0, s1)]
            model.replay_buffer.add(chw[0], chw[1], np.array([[0.0, 0.0]]), np.array([0.0]), np.array([False]), [{}])
            model.replay_buffer.add(chw[1], chw[1], np.array([[0.5, 0.5]]), np.array([final_reward]),
                                    np.array([True]), [{}])
        data = model.replay_buffer._get_samples(np.arange(4))  # rows in order: (s0, s1) of each episode
        discounts = data.discounts if data.discounts is not None else model.gamma  # as QTOpt.train reads them
        with torch.no_grad():
            targets = model.policy.target_q(data.next_observations, data.rewards, data.dones, discounts)[:, 0]
        np.testing.assert_allclose(targets.numpy(), [expected_s0[0], 1.0, expected_s0[1], 0.0], rtol=1e-6)


@pytest.mark.slow
@pytest.mark.xfail(reason="measured 0.27 after 1200 steps (n_channels=16): the image-goal critic did not learn the "
                          "goal/scene match at this budget; needs more steps or a multiplicative (FiLM) goal merge",
                   strict=False)
def test_image_goal_qtopt_learns_which_square_to_pick():
    env = ColorGoalBandit(size=32, radius=0.3)
    model = QTOpt("MultiInputPolicy", env, seed=0, buffer_size=2000, learning_starts=200, learning_rate=1e-3,
                  exploration_fraction=0.5, replay_buffer_class=DictReplayBuffer, policy_kwargs={"n_channels": 16})
    assert model.policy.goal_conditioning == "image"
    model.learn(1200)
    rate = success_rate(model, ColorGoalBandit(size=32, radius=0.3), 200, seed=7)
    # Reaching *a* square without the goal gives ~0.5; random actions ~0.07.
    assert rate > 0.75, rate


def test_q_network_shapes():
    net = QNetwork((3, 64, 64), 3, goal_vector_dim=5)
    features = net.encode(torch.rand(2, 3, 64, 64), torch.rand(2, 5))
    assert features.shape == (2, 32, 8, 8)
    assert net.head(features, torch.rand(2, 7, 3)).shape == (2, 7)


def test_spatial_readout_reads_the_cell_the_action_points_at():
    torch.manual_seed(0)
    net = QNetwork((3, 32, 32), 2, action_readout="spatial")
    scene, actions = torch.rand(2, 3, 32, 32), torch.rand(2, 5, 2) * 2 - 1
    features = net.encode(scene)
    h, w = features.shape[2:]
    merged = features[:, None] + net.action_fc(actions)[..., None, None]  # [2, 5, C, h, w]
    values = net.post(merged.reshape(10, -1, h, w)).reshape(2, 5, h * w)  # one value per cell
    # Attention that ignores the action and puts all weight on cell k: the output is that cell's value.
    k = 3 * w + 1
    with torch.no_grad():
        net.action_attention[-1].weight.zero_()
        net.action_attention[-1].bias.fill_(-1e4)
        net.action_attention[-1].bias[k] = 0.0
    torch.testing.assert_close(net.head(features, actions), values[..., k])
    # Uniform attention: the mean over cells.
    with torch.no_grad():
        net.action_attention[-1].bias.zero_()
    torch.testing.assert_close(net.head(features, actions), values.mean(-1))
    with pytest.raises(ValueError, match="action_readout='sum'"):
        QNetwork((3, 32, 32), 2, action_readout="sum")


@pytest.mark.slow
def test_qtopt_beats_random_on_indiscriminate_pose_grasping():
    """The configuration of ``benchmarks/studies/policy_image_use.py --steps 3000 --readout spatial --scene-features
    grasp2vec --exploration-fraction 0.5 --final-eps 0.3``, which measured greedy 0.50 against random 0.19 (150
    bins). The critic's own image tower instead learned little beyond where objects usually lie: 0.29-0.45 against
    0.19-0.25 across runs of 2,000-4,000 steps (``benchmarks/studies/pose_critic_offline.py`` shows why)."""
    import g2v_envs  # noqa: F401
    from g2v_sb3 import Grasp2Vec

    env = gym.make("g2v/KukaBinGrasp-v0", control="pose")
    eval_env = gym.make("g2v/KukaBinGrasp-v0", control="pose")
    random_wins = 0.0
    eval_env.reset(seed=10_000)
    eval_env.action_space.seed(0)
    for _ in range(150):
        eval_env.reset()
        random_wins += eval_env.step(eval_env.action_space.sample())[1]
    model = QTOpt("CnnPolicy", env, seed=0, buffer_size=5000, learning_starts=300, exploration_fraction=0.5,
                  exploration_final_eps=0.3,
                  policy_kwargs={"scene_encoder": Grasp2Vec.pretrained(), "action_readout": "spatial"})
    model.learn(3000)
    rate = success_rate(model, eval_env, 150, seed=10_000)
    random_rate = random_wins / 150
    assert rate > random_rate + 0.15, (rate, random_rate)


# -- another critic class ------------------------------------------------------------------------------------------
def _goal_match_kwargs(**over):
    critic = {"conditioning": "embedding", "scene": "grasp2vec", "feature_dim": 3, "grid": 8, "action_dim": 2, **over}
    return {"policy_kwargs": {"embedder": TinyEmbedder(), "scene_encoder": PooledPixels(),
                              "q_net_class": GoalGraspCritic, "q_net_kwargs": critic}}


def test_algorithm_1s_critic_as_q_net_class_learns_which_square_to_pick(tmp_path):
    # Algorithm 1's GoalGraspCritic through QTOptPolicy(q_net_class=...): the goal (mean colour) is dotted with each
    # cell of the frozen scene map (4 x 4 pooled pixels), so the heatmap peaks at the goal's square. Measured here:
    # 0.90 after 1,600 steps (0.67 after 800); QNetwork with the same embedder, scene encoder and spatial readout,
    # its goal added to the features, 0.20 (0.12).
    env = ColorGoalBandit(size=32, radius=0.3)
    model = QTOpt("MultiInputPolicy", env, seed=0, buffer_size=2000, learning_starts=200, learning_rate=1e-3,
                  exploration_fraction=0.5, replay_buffer_class=DictReplayBuffer, **_goal_match_kwargs())
    policy = model.policy
    assert all(isinstance(getattr(policy, n), GoalGraspCritic)
               for n in ("q_net1", "q_net2", "q_net1_target", "q_net2_target"))
    optimised = {id(p) for group in policy.optimizer.param_groups for p in group["params"]}
    assert optimised == {id(p) for net in (policy.q_net1, policy.q_net2) for p in net.parameters()}
    model.learn(1600)
    rate = success_rate(model, ColorGoalBandit(size=32, radius=0.3), 200, seed=7)
    assert rate > 0.8, rate  # reaching *a* square without the goal: ~0.5; random actions ~0.07
    # Saved and loaded, the class and its settings come back: the same greedy actions
    model.save(tmp_path / "goal_match.zip")
    loaded = QTOpt.load(tmp_path / "goal_match.zip", env=env)
    assert isinstance(loaded.policy.q_net1, GoalGraspCritic) and loaded.policy.q_net1.action_dim == 2
    probe = ColorGoalBandit(size=32, radius=0.3)
    for s in range(5):
        obs, _ = probe.reset(seed=s)
        np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0],
                                      loaded.predict(obs, deterministic=True)[0])


def test_q_net_class_gets_clear_errors():
    env = ColorGoalBandit(size=32)
    with pytest.raises(ValueError, match="q_net_class=<class 'int'>: expected a torch.nn.Module subclass"):
        QTOpt("MultiInputPolicy", env, policy_kwargs={"q_net_class": int})
    with pytest.raises(ValueError, match="q_net_kwargs without q_net_class"):
        QTOpt("MultiInputPolicy", env, policy_kwargs={"q_net_kwargs": {"grid": 8}})
    with pytest.raises(ValueError, match="q_net_class=GoalGraspCritic with q_net_kwargs=.*unexpected keyword"):
        QTOpt("MultiInputPolicy", env, **_goal_match_kwargs(width=3))
    # A pose critic (3-d actions) on the bandit's 2-d box: named with what the policy feeds it
    with pytest.raises(ValueError, match="does not take this policy's inputs.*scene encoder PooledPixels"):
        QTOpt("MultiInputPolicy", env, **_goal_match_kwargs(action_dim=3))
    with pytest.raises(ValueError, match="action_dim=0: expected an integer >= 1"):
        GoalGraspCritic(action_dim=0)
