"""The instance policy's choice rules (g2v_sb3.instance.choice) on hand-made candidate sets, and a rule acting
through the policy in the real env."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from g2v_sb3.instance.choice import ChoiceRule, blob_values


def test_the_q_gate_keeps_the_candidates_within_the_margin_then_takes_the_likeliest_hold() -> None:
    q = np.array([0.90, 0.85, 0.75, 0.30])
    p = np.array([0.50, 0.60, 0.95, 0.99])
    assert ChoiceRule(q_margin=0.1).allowed(q, np.zeros(4)).tolist() == [True, True, False, False]
    assert ChoiceRule(q_margin=0.1).choose(q, p, np.zeros(4)) == 1  # 0.75 is 0.15 under the best
    assert ChoiceRule(q_margin=0.2).choose(q, p, np.zeros(4)) == 2
    assert ChoiceRule(q_margin=0.0).choose(q, p, np.zeros(4)) == 0  # only the best Q: Q's own choice
    assert ChoiceRule().choose(q, p, np.zeros(4)) == 3  # no gate: P(hold) alone


def test_the_heat_gate_drops_what_is_off_the_blob_and_is_dropped_where_nothing_is_on_it() -> None:
    q = np.array([0.9, 0.2, 0.4])
    p = np.array([0.99, 0.5, 0.6])
    heat = np.array([0.0, 0.3, 0.8])
    assert ChoiceRule(heat_gate=True).choose(q, p, heat) == 2  # the best hold on the blob
    assert ChoiceRule(heat_gate=True, heat_power=1.0).choose(q, p, heat) == 2  # 0.48 against 0.15
    assert ChoiceRule(heat_gate=True, q_power=2.0).choose(q, p, heat) == 2  # 0.6 * 0.16 against 0.5 * 0.04
    assert ChoiceRule(heat_gate=True).choose(q, p, np.zeros(3)) == 0  # no candidate on a blob: no gate
    # Both gates: the heat gate first, then Q within the margin of the best Q left (0.4).
    assert ChoiceRule(heat_gate=True, q_margin=0.1).allowed(q, heat).tolist() == [False, False, True]


def test_the_product_with_a_power_of_q_is_the_shipped_mix_of_logarithms() -> None:
    """``log Q + 0.5 log P`` (the shipped row8_fast) orders as ``log P + 2 log Q``: hand-computed on 3 candidates."""
    q = np.array([0.6, 0.8, 0.5])
    p = np.array([0.9, 0.4, 0.99])
    mix = np.log(q) + 0.5 * np.log(p)  # -0.5635, -0.6813, -0.6982
    assert int(np.argmax(mix)) == 0 == ChoiceRule(q_power=2.0).choose(q, p, np.zeros(3))
    np.testing.assert_allclose(ChoiceRule(q_power=2.0).scores(q, p, np.zeros(3)), 2 * mix)


def test_ties_go_to_the_higher_q_then_to_the_first_listed() -> None:
    p = np.array([0.8, 0.8, 0.8, 0.8])
    assert ChoiceRule().choose(np.array([0.1, 0.3, 0.3, 0.2]), p, np.zeros(4)) == 1
    assert ChoiceRule().choose(np.full(4, 0.5), p, np.zeros(4)) == 0
    # A zero probability is floored, not a -inf that ties with the gated-out ones.
    assert ChoiceRule(q_margin=0.5).choose(np.array([0.9, 0.6]), np.array([0.0, 0.0]), np.zeros(2)) == 0


def test_blob_values_read_the_part_above_half_the_peak_blurred() -> None:
    heat = np.zeros((7, 7))
    heat[3, 3], heat[3, 4], heat[0, 0] = 4.0, 3.0, 1.0  # above 2: (3, 3) by 2 and (3, 4) by 1, over the peak's 2
    values = blob_values(heat, np.array([[3, 3], [3, 4], [0, 0], [6, 6]]))
    # 3 x 3 means of the blob's weights (1.0 and 0.5); (0, 0) lies under half the peak: 0; (6, 6) far off: 0.
    np.testing.assert_allclose(values, [1.5 / 9, 1.5 / 9, 0.0, 0.0], atol=1e-6)
    assert blob_values(-np.ones((4, 4)), np.array([[1, 1]])).tolist() == [0.0]


@pytest.mark.parametrize(("settings", "named"), [
    ({"q_margin": -0.1}, "q_margin"), ({"q_power": float("nan")}, "q_power"), ({"heat_power": -1}, "heat_power"),
    ({"heat_gate": 1}, "heat_gate")])
def test_bad_settings_are_refused_by_name(settings: dict[str, float], named: str) -> None:
    with pytest.raises(ValueError, match=named):
        ChoiceRule(**settings)  # type: ignore[arg-type]


def test_settings_round_trip_and_an_unknown_key_is_named() -> None:
    rule = ChoiceRule(q_margin=0.1, heat_gate=True, q_power=1.0)
    assert ChoiceRule.from_dict(rule.to_dict()) == rule and rule.name() == "qgate0.1_heatgate_q1"
    with pytest.raises(ValueError, match="margin"):
        ChoiceRule.from_dict({"margin": 0.1})
    with pytest.raises(ValueError, match="no candidates"):
        rule.choose(np.zeros(0), np.zeros(0), np.zeros(0))


def test_a_policy_with_a_rule_picks_the_rules_candidate_in_the_env_and_keeps_the_rule_in_its_file(
        tmp_path: Path) -> None:
    """The shipped row8_fast critic with a rule, in Table 2's env: the action is the bin's candidate that the rule
    picks on the evidence computed apart (Q, P(hold), heatmap blob), and a saved policy loads with the same rule."""
    import g2v_envs  # noqa: F401
    from g2v_sb3.instance.algorithm1 import LoopConfig, make_env
    from g2v_sb3.instance.choice import candidate_evidence
    from g2v_sb3.instance.critic import InstanceGraspPolicy
    from g2v_sb3.instance.grasp_critic import bin_inputs

    shipped = InstanceGraspPolicy.pretrained("row8_fast")
    rule = ChoiceRule(q_margin=0.1, heat_gate=True)
    policy = InstanceGraspPolicy(shipped.critic, shipped.model, selection="proposals", proposer="critic",
                                 n_proposals=64, jitter=0, grasp_critic=shipped.grasp_critic, rule=rule.to_dict())
    env = make_env("train", LoopConfig(conditioning="embedding"))
    try:
        obs, info = env.reset(seed=3)
        base = env.unwrapped
        candidates, crops, scalars = bin_inputs(info["scene_depth"], info["scene_calibration"], base.pose_workspace)
        actions = np.stack([base.pose_action(c.plan.x, c.plan.y, c.plan.yaw) for c in candidates])
        q, heat = candidate_evidence(policy, obs["observation"], obs["desired_goal"], actions,
                                     np.array([c.plan.seed_pixel for c in candidates]))
        p = shipped.grasp_critic.probabilities(crops, scalars)
        expected = actions[rule.choose(q, p, heat)]
        np.testing.assert_allclose(policy.grasp(env, obs, info), expected, atol=1e-6)
        assert (heat > 0).any() and not (heat > 0).all()  # the blob covers some candidates, not all
        loaded = InstanceGraspPolicy.load(policy.save(tmp_path / "p.pt"))
        assert loaded.rule == rule
        np.testing.assert_allclose(loaded.grasp(env, obs, info), expected, atol=1e-6)
        # With one perturbed parent: the rule's own pick or one of its 8 perturbations, whichever scores best.
        from g2v_sb3.instance.grasp_critic import perturbed_inputs

        dense = InstanceGraspPolicy(shipped.critic, shipped.model, selection="proposals", proposer="critic",
                                    grasp_critic=shipped.grasp_critic,
                                    rule={**rule.to_dict(), "dense_parents": 1})
        best = rule.choose(q, p, heat)
        made, crops_d, scalars_d = perturbed_inputs(info["scene_depth"], info["scene_calibration"],
                                                    base.pose_workspace, [candidates[best]], len(candidates))
        options = np.concatenate([actions, [base.pose_action(m.plan.x, m.plan.y, m.plan.yaw) for m in made]])
        q_d, _ = candidate_evidence(policy, obs["observation"], obs["desired_goal"], options[len(actions):],
                                    np.array([candidates[best].plan.seed_pixel] * len(made)))
        pick = rule.choose(np.concatenate([q, q_d]), np.concatenate([p, shipped.grasp_critic.probabilities(
            crops_d, scalars_d)]), np.concatenate([heat, np.full(len(made), heat[best])]))
        np.testing.assert_allclose(dense.grasp(env, obs, info), options[pick], atol=1e-6)
    finally:
        env.close()


def test_perturbed_candidates_are_their_parents_turned_and_shifted_with_the_parents_inputs() -> None:
    """Each parent gives 4 turns (-0.4, -0.2, 0.2, 0.4 rad, folded into [-pi/2, pi/2)) and 4 shifts of 8 mm, across
    then along its fingers; the crops are the height map's at the new plans, and the scalars the parent's."""
    import g2v_envs  # noqa: F401
    from g2v_sb3.instance.algorithm1 import LoopConfig, make_env
    from g2v_sb3.instance.depth_grasp import depth_points, grasp_crop, height_map
    from g2v_sb3.instance.grasp_critic import HEIGHT_UNIT, bin_inputs, perturbed_inputs

    env = make_env("train", LoopConfig(conditioning="embedding"))
    try:
        _, info = env.reset(seed=5)
        ws = env.unwrapped.pose_workspace
        depth, cal = info["scene_depth"], info["scene_calibration"]
        candidates, _, scalars = bin_inputs(depth, cal, ws)
        parents = [0, len(candidates) - 1]
        made, crops, made_scalars = perturbed_inputs(depth, cal, ws, [candidates[i] for i in parents],
                                                     len(candidates))
    finally:
        env.close()
    assert len(made) == 16
    points = depth_points(depth, cal)
    heights, origin = height_map(points.points, ws, floor=points.floor)
    for j, parent in enumerate(parents):
        p = candidates[parent].plan
        mine = made[8 * j:8 * j + 8]
        turns = [((m.plan.yaw - p.yaw + np.pi / 2) % np.pi) - np.pi / 2 for m in mine[:4]]
        np.testing.assert_allclose(turns, [-0.4, -0.2, 0.2, 0.4], atol=1e-9)
        assert all(-np.pi / 2 <= m.plan.yaw < np.pi / 2 for m in mine)
        close = np.array([np.cos(-p.yaw), np.sin(-p.yaw)])
        for k, m in enumerate(mine[4:]):
            step = np.array([m.plan.x - p.x, m.plan.y - p.y])
            along = close if k < 2 else np.array([-close[1], close[0]])
            np.testing.assert_allclose(step, (-0.008 if k % 2 == 0 else 0.008) * along, atol=1e-12)
            assert m.plan.yaw == p.yaw
        for i, m in enumerate(mine):
            np.testing.assert_allclose(crops[8 * j + i], grasp_crop(heights, origin, m.plan) / HEIGHT_UNIT)
            np.testing.assert_allclose(made_scalars[8 * j + i], scalars[parent])


@pytest.mark.slow
def test_the_fast_grasp_critic_is_calibrated_on_bins_it_never_saw() -> None:
    """Every candidate of 16 fresh bins (worker 9's seeds: neither the critic's training bins nor its tuning ones),
    tried from the bin made afresh: ``grasp_critic_fast_64``'s mean P(hold) is within 8 points of the held rate in
    each third of its predictions (about 130 grasps a third: 2-3 standard errors), and its log loss is below the
    reference-physics ``grasp_critic_64``'s on the same grasps."""
    import torch

    from benchmarks.ablation import preset_config
    from benchmarks.studies.candidate_outcomes import collect_bin
    from benchmarks.studies.grasp_critic_fast import arrays
    from g2v_envs.protocol import bin_seed
    from g2v_sb3.instance.algorithm1.config import EVALUATION_SEED, make_env
    from g2v_sb3.instance.grasp_critic import load_critic
    from g2v_sb3.weights import weight_path

    torch.set_num_threads(1)
    fast, old = load_critic(weight_path("grasp_critic_fast_64")), load_critic()
    env = make_env("train", preset_config("cpu10k", "8u"))
    try:
        tables = [collect_bin(env, old, bin_seed(EVALUATION_SEED, 9, b), goals=False) for b in range(16)]
    finally:
        env.close()
    crops, scalars, held, _ = arrays(tables)
    assert len(held) >= 300
    held = held.astype(np.float64)

    def log_loss(p: np.ndarray) -> float:
        p = np.clip(p, 1e-6, 1 - 1e-6)
        return float(-np.mean(held * np.log(p) + (1 - held) * np.log(1 - p)))

    p = fast.probabilities(crops, scalars).astype(np.float64)
    for third in np.array_split(np.argsort(p), 3):
        assert abs(p[third].mean() - held[third].mean()) < 0.08, (p[third].mean(), held[third].mean())
    assert log_loss(p) < log_loss(old.probabilities(crops, scalars).astype(np.float64))
