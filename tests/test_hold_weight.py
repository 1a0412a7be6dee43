"""``InstanceGraspPolicy(hold_weight=w)``: the choice by ``log Q + w log P(hold)`` on a real bin."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
import torch.nn.functional as F  # noqa: N812 - the usual torch alias

from g2v_sb3.instance.algorithm1 import LoopConfig
from g2v_sb3.instance.algorithm1.config import make_critic, make_env
from g2v_sb3.instance.critic import InstanceGraspPolicy
from g2v_sb3.instance.grasp_critic import load_critic, ranked_candidates
from g2v_sb3.reward.labels import LabelScheme

CONFIG = {"conditioning": "embedding", "labels": LabelScheme(pl=True, es=True), "bins": 2, "bins_per_chunk": 1,
          "n_proposals": 6, "proposer": "critic", "cem": (16, 4, 2)}


@pytest.fixture(scope="module")
def scene() -> tuple:
    from g2v_sb3 import Grasp2Vec

    config = LoopConfig(**CONFIG)
    torch.manual_seed(0)
    policy = config.make_policy(make_critic(config), Grasp2Vec.pretrained())
    env = make_env("train", config)
    obs, info = env.reset(seed=5)
    ranked = ranked_candidates(info["scene_depth"], info["scene_calibration"], env.unwrapped.pose_workspace,
                               load_critic())
    proposals, hold = policy.propose_with_hold(env, info, np.random.default_rng(0))
    yield config, policy, env, obs, info, ranked, proposals, hold
    env.close()


def _with(policy: InstanceGraspPolicy, w: float) -> InstanceGraspPolicy:
    return InstanceGraspPolicy(policy.critic, policy.model, policy.cem_samples, policy.cem_elites,
                               policy.cem_iterations, policy.seed, policy.selection, policy.n_proposals,
                               policy.jitter, policy.jitter_scale, policy.proposer, policy.grasp_critic, hold_weight=w)


def test_the_proposals_carry_the_grasp_critics_own_probabilities_in_its_order(scene: tuple) -> None:
    _, _, _, _, _, ranked, proposals, hold = scene
    assert hold is not None and hold.shape == (6,) and proposals.shape == (6, 3)
    assert np.allclose(hold, [ranked[i % len(ranked)][1] for i in range(6)])  # cycled where fewer than 6
    assert np.all(np.diff(hold[: min(6, len(ranked))]) <= 0)  # best first


def test_the_choice_maximises_log_q_plus_w_log_p_hold_by_hand(scene: tuple) -> None:
    _, policy, _, obs, _, _, proposals, _ = scene
    s = policy.scene_input(obs["observation"][None])
    g = policy.goal_input(obs["desired_goal"][None])
    with torch.no_grad():
        logits = policy.critic.head(policy.critic.encode(s, g), torch.from_numpy(proposals)[None])[0]
    log_q = F.logsigmoid(logits).numpy()
    best_q = int(np.argmax(log_q))
    # a hand-made hold column: the critic's favourite almost never holds, the one it ranks second always does
    second = int(np.argsort(-log_q)[1])
    hold = np.full(6, 0.5, np.float32)
    hold[best_q], hold[second] = 1e-4, 1.0
    for w, expected in [(0.0, best_q), (1.0, int(np.argmax(log_q + np.log(hold)))), (3.0, second)]:
        action, q = _with(policy, w).choose(s, g, proposals[None], hold=hold[None])
        assert np.array_equal(action[0], proposals[expected]), w
        assert q[0] == pytest.approx(float(torch.sigmoid(logits[expected])), abs=1e-6)  # Q stays the critic's
    # a weight so small that only an exact tie could move the choice leaves it as it was
    assert np.array_equal(_with(policy, 1e-9).choose(s, g, proposals[None], hold=hold[None])[0][0],
                          proposals[best_q])


def test_the_weight_is_saved_and_bad_settings_are_refused(scene: tuple, tmp_path: Path) -> None:
    _, policy, env, obs, info, _, _, _ = scene
    weighted = _with(policy, 1.5)
    loaded = InstanceGraspPolicy.load(weighted.save(tmp_path / "p.pt"))
    assert loaded.hold_weight == 1.5
    assert np.array_equal(loaded.grasp(env, obs, info), weighted.grasp(env, obs, info))
    assert InstanceGraspPolicy.load(policy.save(tmp_path / "q.pt")).hold_weight == 0.0
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="hold_weight"):
            _with(policy, bad)
    with pytest.raises(ValueError, match="proposer='critic'"):
        InstanceGraspPolicy(policy.critic, policy.model, selection="proposals", proposer="depth", hold_weight=1.0)
    with pytest.raises(ValueError, match="needs the proposals' hold"):
        s = policy.scene_input(obs["observation"][None])
        weighted.choose(s, policy.goal_input(obs["desired_goal"][None]), np.zeros((1, 6, 3), np.float32))
