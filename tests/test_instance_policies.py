"""The shipped instance policies and the grasp critic's proposals: what Algorithm 1's policies choose among, and
the shipped ones loaded by name (split from tests/test_algorithm1.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from g2v_sb3.instance.algorithm1 import (
    LoopConfig,
    make_critic,
    make_env,
)
from g2v_sb3.instance.critic import InstanceGraspPolicy
from tests.algorithm1_settings import ES_EMBEDDING, TINY


@pytest.mark.parametrize(("name", "conditioning"),
                         [("row8", "embedding"), ("raw_10k", "image"), ("row7_10k", "image"),
                          ("row8_10k", "embedding"), ("row8_fast", "embedding")])
def test_the_shipped_policy_scores_grasps_of_the_goal_object_above_the_others(name: str, conditioning: str) -> None:
    """On 20 bins of seen objects, with goals made as Algorithm 1 makes them (an indiscriminate grasp's outcome),
    the shipped critic's mean Q of the proposals that land on the goal object beats that of the other proposals in
    at least 3 bins of 4 (chance: 1 of 2; row 8's was 18 of 20 when shipped). Which proposal lands on which object
    is the simulation's truth, for this check only."""
    from g2v_sb3.instance.algorithm1 import outcome_goals

    policy = InstanceGraspPolicy.pretrained(name)
    assert policy.selection == "proposals" and policy.critic.conditioning == conditioning
    env = make_env("train", LoopConfig(**ES_EMBEDDING))
    base = env.unwrapped
    lo, hi = base.pose_workspace
    wins = n = 0
    for seed in range(20):
        _, info = env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        images, ids = outcome_goals(env, info, rng, 1, 8)
        if not ids:
            continue
        obs, info = env.reset(options={"goal_image": images[0], "goal_object": -1})
        if ids[0] not in info["object_ids"]:
            continue
        proposals = policy.propose(env, info, rng)
        xy = lo + (proposals[:, :2] + 1) / 2 * (hi - lo)
        objects = list(info["object_ids"])
        centres = np.array([base.world.grasp_pose_of(o)[:2] for o in objects])
        lands_on = np.array([objects[int(np.argmin(np.linalg.norm(centres - p, axis=1)))] for p in xy])
        on_goal = lands_on == ids[0]
        if on_goal.all() or not on_goal.any():
            continue
        scene, goal = policy.scene_input(obs["observation"][None]), policy.goal_input(obs["desired_goal"][None])
        with torch.no_grad():
            q = policy.critic.head(policy.critic.encode(scene, goal), torch.from_numpy(proposals)[None])[0].numpy()
        n += 1
        wins += int(q[on_goal].mean() > q[~on_goal].mean())
    env.close()
    assert n >= 12 and wins >= 0.75 * n, (wins, n)


def test_a_critic_proposer_picks_among_the_grasp_critics_first_candidates_as_planned(tmp_path: Path) -> None:
    from g2v_sb3 import Grasp2Vec
    from g2v_sb3.instance.grasp_critic import load_critic, ranked_candidates

    config = LoopConfig(**ES_EMBEDDING, **TINY, n_proposals=6, proposer="critic")
    policy = config.make_policy(make_critic(config), Grasp2Vec.pretrained())
    assert policy.jitter == 0
    env = make_env("train", config)
    obs, info = env.reset(seed=5)
    base = env.unwrapped
    ranked = ranked_candidates(info["scene_depth"], info["scene_calibration"], base.pose_workspace, load_critic())
    proposals = policy.propose(env, info, np.random.default_rng(0))
    action = policy.grasp(env, obs, info)
    loaded = InstanceGraspPolicy.load(policy.save(tmp_path / "p.pt"))
    again = loaded.grasp(env, obs, info)
    env.close()
    # the critic's first candidates, best first (cycled where the bin has fewer than 6)
    expected = [ranked[i % len(ranked)][0].plan for i in range(6)]
    assert np.allclose(proposals, [base.pose_action(p.x, p.y, p.yaw) for p in expected])
    assert [p for _, p in ranked] == sorted((p for _, p in ranked), reverse=True)
    # taken as planned (no jitter), and the same after a save and load
    assert np.min(np.abs(proposals - action).max(axis=1)) == 0.0
    assert loaded.proposer == "critic" and np.array_equal(action, again)
    with pytest.raises(ValueError, match="proposer='sample'"):
        LoopConfig(proposer="sample")


def test_eval_proposer_changes_only_the_policy_that_is_validated_saved_and_evaluated() -> None:
    from g2v_sb3 import Grasp2Vec
    from g2v_sb3.instance.algorithm1.learner import Learner

    config = LoopConfig(**ES_EMBEDDING, **TINY, eval_proposer="critic")
    model = Grasp2Vec.pretrained()
    acting = config.make_policy(make_critic(config), model)
    tested = config.make_policy(make_critic(config), model, evaluate=True)
    # the collectors keep the depth planner's jittered proposals; the evaluated policy takes the critic's as planned
    assert (acting.proposer, tested.proposer) == ("depth", "critic")
    assert acting.jitter > 0 and tested.jitter == 0
    learned = Learner(config, model).policy()
    assert (learned.proposer, learned.jitter) == ("critic", 0)
    # unset: the evaluated policy is the collectors'
    plain = LoopConfig(**ES_EMBEDDING, **TINY)
    assert plain.make_policy(make_critic(plain), model, evaluate=True).proposer == "depth"
    assert LoopConfig.from_dict(config.to_dict()).eval_proposer == "critic"
    assert LoopConfig.from_dict({k: v for k, v in plain.to_dict().items() if k != "eval_proposer"}) == plain
    with pytest.raises(ValueError, match="eval_proposer='planner'"):
        LoopConfig(eval_proposer="planner")


def test_the_shipped_policies_load_by_name_and_differ_only_by_the_settings_named() -> None:
    from g2v_sb3.instance.critic import DEFAULT_POLICY, PRETRAINED_POLICIES

    assert DEFAULT_POLICY in PRETRAINED_POLICIES
    policies = {name: InstanceGraspPolicy.pretrained(name) for name in PRETRAINED_POLICIES}
    assert InstanceGraspPolicy.pretrained().meta["pretrained"] == DEFAULT_POLICY
    row8, critic = policies["row8"], policies["row8_critic"]
    raw = policies["raw_10k"]  # the raw-image critic, as it was evaluated: the grasp critic's proposals, as planned
    assert (raw.critic.conditioning, raw.proposer, raw.jitter) == ("image", "critic", 0)
    # The ~10k table's rows 7u and 8u, as their rows evaluated them (their row folders hold the same checkpoints).
    row7, row8_10k = policies["row7_10k"], policies["row8_10k"]
    assert (row7.critic.conditioning, row8_10k.critic.conditioning) == ("image", "embedding")
    assert row7.proposer == row8_10k.proposer == "critic" and row7.jitter == row8_10k.jitter == 0
    assert (row7.meta["name"], row8_10k.meta["name"], row8_10k.meta["grasps"]) == ("row 7u", "row 8u", 10033)
    assert (row8.proposer, row8.jitter) == ("depth", 3) and (critic.proposer, critic.jitter) == ("critic", 0)
    assert critic.grasp_critic is not None and row8.selection == critic.selection == "proposals"
    for key, value in row8.critic.state_dict().items():  # the same weights
        assert torch.equal(value, critic.critic.state_dict()[key]), key
    # The rerun's row 8u, choosing among all of the grasp critic's candidates with the hold weight tuned on
    # tuning bins (hold_weight.py): its own checkpoint, with the embedding it was trained on.
    fast = policies["row8_fast"]
    assert (fast.critic.conditioning, fast.proposer, fast.jitter) == ("embedding", "critic", 0)
    assert (fast.hold_weight, fast.n_proposals, fast.model.pretrained_name) == (0.5, 64, "mixloc32k_64")
    assert fast.meta["hold_weight_tuning"]["0.5"] == max(fast.meta["hold_weight_tuning"].values())
    row = InstanceGraspPolicy.load(Path(__file__).resolve().parents[1] / "benchmarks" / "results" / "ablation_cpu10k"
                                   / "row_8u" / "best.pt")
    for key, value in row.critic.state_dict().items():
        assert torch.equal(value, fast.critic.state_dict()[key]), key
    # The default blob_hold: row8_fast's file (its critic breaks ties) with the choice rule tuned on tuning bins
    # (benchmarks/studies/choice_rules.py's best) and the grasp critic trained under today's physics.
    import json

    from g2v_sb3.instance.choice import ChoiceRule
    from g2v_sb3.instance.grasp_critic import load_critic
    from g2v_sb3.weights import weight_path

    blob = policies["blob_hold"]
    tuned = json.loads((Path(__file__).resolve().parents[1] / "benchmarks" / "studies" / "results"
                        / "choice_rules_ablation_cpu10k_row_8u.json").read_text())
    assert blob.rule == ChoiceRule.from_dict(tuned["best"]["rule"]) == ChoiceRule(heat_power=0.5)
    assert tuned["grasp_critic"] == "g2v_sb3/weights/grasp_critic_fast_64.pt"
    assert (blob.grasp_critic_name, blob.proposer, blob.n_proposals, blob.jitter) == (
        "grasp_critic_fast_64", "critic", 64, 0)
    fast_critic = load_critic(weight_path("grasp_critic_fast_64")).state_dict()
    for key, value in blob.grasp_critic.state_dict().items():
        assert torch.equal(value, fast_critic[key]), key
    for key, value in blob.critic.state_dict().items():
        assert torch.equal(value, fast.critic.state_dict()[key]), key
    with pytest.raises(ValueError, match="name='row9'"):
        InstanceGraspPolicy.pretrained("row9")
