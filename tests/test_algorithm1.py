"""Algorithm 1 (``g2v_sb3.instance.algorithm1``): labels, goal sets, the store, the critic, resume, errors.

The Table 2 benchmark built on it (``benchmarks/ablation.py``) is tested in ``test_ablation.py``.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from g2v_envs.identities import IMAGE_IDENTITIES
from g2v_sb3.instance.algorithm1 import (
    Collector,
    LoopConfig,
    TupleStore,
    algorithm1_labels,
    make_critic,
    make_env,
    run_loop,
    success_rate,
)
from g2v_sb3.instance.critic import GoalGraspCritic, InstanceGraspPolicy
from g2v_sb3.reward.labels import LabelScheme
from tests.algorithm1_settings import ES, ES_EMBEDDING, TINY

# -- labels: Algorithm 1 by hand ------------------------------------------------------------------------------
PL = LabelScheme(pl=True)
AUX = LabelScheme(pl=True, es=True, aux="es")
AUX0 = LabelScheme(pl=True, aux="zero")
ORACLE = LabelScheme(pl=True, es=True, oracle=True)
INDISCRIMINATE = LabelScheme(goal_free=True)
#: Settings of runs the tests make (Table 2's rows 2e, 6, 8 and 1 as benchmarks/ablation_rows.py names them).
ORACLE_EMBEDDING = {"conditioning": "embedding", "labels": ORACLE}
ES_IMAGE = {"conditioning": "image", "labels": ES}
INDISCRIMINATE_RUN = {"conditioning": "none", "labels": INDISCRIMINATE, "composite": True}


def test_a_failed_grasp_is_a_failure_for_the_commanded_goal_under_every_scheme() -> None:
    for scheme in (PL, ES, AUX, AUX0, ORACLE):
        assert algorithm1_labels(scheme, False, "g", "g2", "o", None, None) == [("g", 0.0)]
    assert algorithm1_labels(INDISCRIMINATE, False, None, None, None, None, None) == [(None, 0.0)]
    assert algorithm1_labels(INDISCRIMINATE, True, "g", None, "o", None, None) == [(None, 1.0)]


def test_a_grasp_that_held_something_gets_the_papers_tuples() -> None:
    # PL: the outcome is a successful goal; nothing about the commanded one.
    assert algorithm1_labels(PL, True, "g", "g2", "o", 0.9, 0.1) == [("o", 1.0)]
    # ES: the commanded goal's reward is the cosine (clipped into [0, 1] for the cross-entropy).
    assert algorithm1_labels(ES, True, "g", "g2", "o", 0.8, 0.1) == [("o", 1.0), ("g", 0.8)]
    assert algorithm1_labels(ES, True, "g", "g2", "o", -0.3, 0.1) == [("o", 1.0), ("g", 0.0)]
    # Aux: the other goal g' with its own cosine; Aux(0): g' with reward 0 whatever it shows.
    assert algorithm1_labels(AUX, True, "g", "g2", "o", 0.8, 0.25) == [("o", 1.0), ("g", 0.8), ("g2", 0.25)]
    assert algorithm1_labels(AUX0, True, "g", "g2", "o", None, None) == [("o", 1.0), ("g2", 0.0)]
    assert algorithm1_labels(AUX, True, "g", None, "o", 0.8, None) == [("o", 1.0), ("g", 0.8)]  # |G| = 1
    # The oracle: the commanded goal's true reward beside the (always true) posthoc label.
    assert algorithm1_labels(ORACLE, True, "g", "g2", "o", 1.0, None) == [("o", 1.0), ("g", 1.0)]
    assert algorithm1_labels(ORACLE, True, "g", "g2", "o", 0.0, None) == [("o", 1.0), ("g", 0.0)]


def test_a_scored_label_without_its_score_is_refused() -> None:
    with pytest.raises(ValueError, match="commanded goal is scored"):
        algorithm1_labels(ES, True, "g", None, "o", None, None)
    with pytest.raises(ValueError, match="auxiliary goal is scored"):
        algorithm1_labels(AUX, True, "g", "g2", "o", 0.5, None)


def test_settings_that_contradict_each_other_are_refused_and_survive_a_round_trip() -> None:
    with pytest.raises(ValueError, match="neither pl nor es"):
        LabelScheme(aux="zero")
    with pytest.raises(ValueError, match="es='cosine'"):
        LabelScheme(pl=True, es="cosine")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="conditioning='telepathy'"):
        LoopConfig(conditioning="telepathy")
    with pytest.raises(ValueError, match="goal-free labels go with conditioning='none'"):
        LoopConfig(conditioning="image", labels=INDISCRIMINATE)
    with pytest.raises(ValueError, match="goal-free labels go with conditioning='none'"):
        LoopConfig(conditioning="none", labels=PL)
    with pytest.raises(ValueError, match="es_model='bert'"):
        LoopConfig(es_model="bert")
    with pytest.raises(ValueError, match="bins=0"):
        LoopConfig(**ES_IMAGE, bins=0)
    config = LoopConfig(name="x", **{**ES_EMBEDDING, "labels": AUX}, es_model="autoencoder", **TINY)
    assert LoopConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config
    assert config.uses_autoencoder and not LoopConfig(labels=AUX0, es_model="autoencoder").uses_autoencoder
    with pytest.raises(ValueError, match=r"settings \['row'\] are not LoopConfig fields"):
        LoopConfig.from_dict({"row": "8", "cem": [64, 6, 3]})
    with pytest.raises(ValueError, match="lr_schedule='step'"):
        LoopConfig(lr_schedule="step")
    # the cosine by hand: 4 chunks at lr 1e-3 run at 1e-3, (1 + cos(pi / 4)) / 2 = 0.854e-3, 0.5e-3, 0.146e-3
    cosine = LoopConfig(bins=40, bins_per_chunk=10, lr_schedule="cosine")
    np.testing.assert_allclose([cosine.learning_rate(k) for k in range(4)], [1e-3, 0.8535534e-3, 0.5e-3, 0.1464466e-3])
    assert LoopConfig(bins=40, bins_per_chunk=10).learning_rate(3) == 1e-3
    # the final steps' cosine by hand: 4 steps from 2e-3 run at 2e-3, 1.707e-3, 1e-3, 0.293e-3
    final = LoopConfig(refit_steps=4, refit_lr=2e-3)
    np.testing.assert_allclose([final.refit_rate(t) for t in range(4)], [2e-3, 1.7071068e-3, 1e-3, 0.2928932e-3])
    for bad, match in (({"refit_steps": -1}, "refit_steps=-1"), ({"refit_steps": True}, "refit_steps=True"),
                       ({"refit_lr": 0.0}, "refit_lr=0.0")):
        with pytest.raises(ValueError, match=match):
            LoopConfig(**bad)
    with pytest.raises(ValueError, match="goal_encoder='resnet'"):
        LoopConfig(goal_encoder="resnet")
    with pytest.raises(ValueError, match="label_goal_set=True with labels=PL"):
        LoopConfig(conditioning="image", labels=PL, label_goal_set=True)
    pooled = LoopConfig(**ES_IMAGE, goal_encoder="pooled", label_goal_set=True)
    assert LoopConfig.from_dict(json.loads(json.dumps(pooled.to_dict()))) == pooled
    assert make_critic(pooled).settings()["goal_encoder"] == "pooled"
    # a run saved before a setting existed reads it as its default
    older = {k: v for k, v in LoopConfig(**ES_IMAGE).to_dict().items() if k not in ("label_goal_set", "lr_schedule")}
    assert LoopConfig.with_defaults(older) == LoopConfig(**ES_IMAGE).to_dict() != pooled.to_dict()


# -- the goal set and the store on the real env ---------------------------------------------------------------
@pytest.fixture(scope="module")
def oracle_bins() -> tuple[LoopConfig, list[dict]]:
    torch.manual_seed(0)
    config = LoopConfig(**ORACLE_EMBEDDING, **{**TINY, "instance_grasps": 6})
    collector = Collector(config)
    try:
        weights = collector.policy.critic.state_dict()
        records = collector.collect(0, weights)["records"] + collector.collect(1, weights)["records"]
    finally:
        collector.close()
    return config, records


def test_the_goal_set_holds_outcome_images_of_the_bins_own_grasped_objects(oracle_bins) -> None:
    _, records = oracle_bins
    by_bin: dict[int, list[dict]] = {}
    for r in records:
        by_bin.setdefault(r["bin"], []).append(r)
    commanded = 0
    for grasps in by_bin.values():
        goal_phase = [r for r in grasps if r["source"] == "goal_phase"]
        members = {r["k"] for r in goal_phase if r["grasped"]}
        assert len(members) <= 3
        for r in grasps:
            if r["source"] == "goal_phase":
                continue
            commanded += 1
            assert r["goal"] in members and (r["other"] in members or r["other"] == -1)
            assert r["goal"] != r["other"]  # drawn without replacement
            goal = grasps[r["goal"]]
            # The goal image is that earlier grasp's outcome, and it shows what that grasp lifted (the registry's
            # record of what the env rendered, not the learner's knowledge).
            assert IMAGE_IDENTITIES.lookup(goal["outcome"]) == tuple(goal["held"])
            assert goal["source"] == "goal_phase" and goal["grasped"]
    assert commanded > 0
    # Goals are what the gripper check called a success: nearly always an object of the bin (rarely the check is
    # fooled and the image shows the empty gripper, a goal nobody can fetch: label-free data has such noise).
    members = [r for r in records if r["source"] == "goal_phase" and r["grasped"]]
    assert sum(bool(r["held"]) for r in members) >= 0.8 * len(members)


def test_every_stored_label_is_algorithm_1s_and_the_oracles_are_true(oracle_bins) -> None:
    config, records = oracle_bins
    store = TupleStore(config, lambda images: np.zeros((len(images), 128, 16, 16), np.float16))
    store.add_chunk(records)
    shows = store.goal_shows
    checked = 0
    for grasp, goal, reward in store.tuples:
        r = records[grasp]
        if not r["grasped"]:
            commanded = records[_index(records, r, r["goal"])]
            assert reward == 0.0 and np.array_equal(store.goal_images[goal], commanded["outcome"])
            continue
        if np.array_equal(store.goal_images[goal], r["outcome"]):
            assert reward == 1.0  # PL: this grasp made this outcome image (true whatever it shows)
            continue
        truth = bool(set(shows[goal]) & set(r["held"]))
        assert reward == (1.0 if truth else 0.0)  # the oracle's commanded goal: did its object rise
        checked += 1
    assert checked > 0
    n_grasped = sum(r["grasped"] for r in records)
    commanded_grasped = sum(r["grasped"] and r["goal"] >= 0 for r in records)
    failed_commanded = sum((not r["grasped"]) and r["goal"] >= 0 for r in records)
    assert len(store.tuples) == n_grasped + commanded_grasped + failed_commanded
    quality = store.label_quality()  # the oracle's scores are the truth: none of its commanded labels is wrong
    assert quality["commanded"]["wrong"] == 0.0 and quality["commanded"]["n"] == commanded_grasped + failed_commanded


def test_label_quality_counts_each_kind_of_label_against_the_simulations_truth_by_hand() -> None:
    """A hand-made bin under PL + Aux(0): two goal-phase holds (objects 1 and 2), a failed goal-phase grasp, an
    instance grasp that lifts object 2 while g' shows object 2 (Aux(0)'s zero is wrong), one whose gripper check is
    fooled (it holds nothing: its posthoc 1 is wrong, its Aux(0) zero right), and a failed one."""
    config = LoopConfig(**TINY, labels=LabelScheme(pl=True, aux="zero"))
    image = np.zeros((64, 64, 3), np.uint8)

    def record(k: int, held: tuple[int, ...] | None, goal: int = -1, other: int = -1) -> dict:
        grasped = held is not None
        return {"bin": 0, "k": k, "scene": image, "action": np.zeros(3, np.float32), "grasped": grasped,
                "held": held or (), "goal": goal, "other": other, "source": "goal_phase" if k < 3 else "policy",
                "outcome": image + k if grasped else None, "emb": np.eye(128, dtype=np.float32)[k]}

    records = [record(0, (1,)), record(1, (2,), goal=0), record(2, None, goal=0),
               record(3, (2,), goal=0, other=1), record(4, (), goal=1, other=0), record(5, None, goal=0, other=1)]
    store = TupleStore(config, lambda images: np.zeros((len(images), 1), np.float16))
    store.add_chunk(records)
    q = store.label_quality()
    assert set(q) == {"commanded", "posthoc", "auxiliary", "all"}
    # commanded: the two failed grasps' zeros, both true
    assert q["commanded"] == {"n": 2, "true": 0.0, "mean_if_true": None, "mean_if_false": 0.0, "wrong": 0.0}
    # posthoc: four holds labelled 1 with their own outcome; the fooled one lifted nothing
    assert q["posthoc"] == {"n": 4, "true": 0.75, "mean_if_true": 1.0, "mean_if_false": 1.0, "wrong": 0.25}
    # auxiliary: k3's g' (k1's outcome) shows object 2, which k3 lifted; k4's g' shows object 1, not lifted
    assert q["auxiliary"] == {"n": 2, "true": 0.5, "mean_if_true": 0.0, "mean_if_false": 0.0, "wrong": 0.5}
    assert q["all"]["n"] == 8 and q["all"]["true"] == 0.5 and q["all"]["wrong"] == 0.25


def test_labelling_the_goal_set_adds_every_other_goal_after_each_hold_with_the_oracles_truth(oracle_bins) -> None:
    config, records = oracle_bins
    plain = TupleStore(config, lambda images: np.zeros((len(images), 1), np.float16))
    plain.add_chunk(records)
    store = TupleStore(dataclasses.replace(config, label_goal_set=True),
                       lambda images: np.zeros((len(images), 1), np.float16))
    store.add_chunk(records)
    assert set(plain.tuples) <= set(store.tuples)
    extra = [t for t in store.tuples if t not in set(plain.tuples)]
    # expected by hand from the records: per hold, the bin's goal-phase holds other than its own outcome and its
    # commanded and auxiliary goals, labelled 1 exactly when they show an object it lifted
    slot_of = {(r["bin"], r["k"]): s for s, r in enumerate(r for r in records if r["grasped"])}
    expected = set()
    for i, r in enumerate(records):
        if not r["grasped"]:
            continue
        skip = {r["k"], r["goal"], r["other"]}
        for g in records:
            if g["bin"] == r["bin"] and g["source"] == "goal_phase" and g["grasped"] and g["k"] not in skip:
                expected.add((i, slot_of[(g["bin"], g["k"])], 1.0 if set(g["held"]) & set(r["held"]) else 0.0))
    assert set(extra) == expected and len(extra) == len(expected) > 0


def test_evaluation_goals_are_the_one_goal_set_loop_with_the_indiscriminate_grasper() -> None:
    """``outcome_goals`` (g2v_envs.goals' loop with the depth grasper) against the loop Algorithm 1 had before
    (copied here as the slow reference): the same images, byte for byte, and the same objects."""
    from g2v_envs.info import lifted_objects
    from g2v_sb3.instance.algorithm1 import indiscriminate_action, outcome_goals

    def reference(env, info, rng, n_goals, max_tries):
        images, ids = [], []
        for k in range(max_tries):
            if len(ids) >= n_goals:
                break
            if k > 0:
                _, info = env.reset(options={"same_goal": True})
            obs, _, _, _, step_info = env.step(indiscriminate_action(env, info, rng))
            held = lifted_objects(step_info) if step_info["grasp_success"] else []
            if len(held) == 1 and held[0] not in ids:
                images.append(np.array(obs["achieved_goal"]))
                ids.append(int(held[0]))
        return images, ids

    env = make_env("train", LoopConfig(**ES_EMBEDDING))
    try:
        found = 0
        for seed in (3, 4):
            got = []
            for loop in (outcome_goals, reference):
                _, info = env.reset(seed=seed)
                got.append(loop(env, info, np.random.default_rng(seed), 3, 6))
            (images, ids), (ref_images, ref_ids) = got
            assert ids == ref_ids and all(np.array_equal(a, b) for a, b in zip(images, ref_images, strict=True))
            found += len(ids)
        assert found > 0
    finally:
        env.close()


def _index(records: list[dict], r: dict, k: int) -> int:
    return next(i for i, x in enumerate(records) if x["bin"] == r["bin"] and x["k"] == k)


def test_the_critic_reads_the_heatmap_of_the_goal_it_is_given() -> None:
    critic = GoalGraspCritic(conditioning="embedding").eval()
    feats = torch.rand(1, 128, 16, 16)
    goals = torch.nn.functional.normalize(torch.rand(2, 128), dim=1)
    actions = torch.rand(1, 7, 3) * 2 - 1
    with torch.no_grad():
        a = critic.head(critic.encode(feats, goals[:1]), actions)
        b = critic.head(critic.encode(feats, goals[1:]), actions)
        c = critic.head(critic.encode(feats, 3.0 * goals[:1]), actions)  # the heatmap is standardised per image
    assert not torch.allclose(a, b)
    assert torch.allclose(a, c, atol=1e-5)


def test_deterministic_actions_repeat_and_survive_save_and_load(tmp_path: Path) -> None:
    from g2v_sb3 import Grasp2Vec

    config = LoopConfig(**ES_IMAGE, **TINY)
    model = Grasp2Vec.pretrained()

    policy = InstanceGraspPolicy(make_critic(config), model, 32, 4, 2, seed=3)
    env = make_env("train", config)
    obs, _ = env.reset(seed=4)
    env.close()
    a1, _ = policy.predict(obs)
    a2, _ = policy.predict(obs)
    batch = {k: np.stack([v, v]) for k, v in obs.items()}
    a3, _ = policy.predict(batch)
    loaded = InstanceGraspPolicy.load(policy.save(tmp_path / "p.pt"), model)
    a4, _ = loaded.predict(obs)
    assert np.array_equal(a1, a2) and np.array_equal(a1, a3[1]) and np.array_equal(a1, a4)
    assert a1.shape == (3,) and np.all(np.abs(a1) <= 1)


def test_proposals_are_indiscriminate_grasps_across_the_objects_in_view() -> None:
    from g2v_envs.cameras import CameraCalibration
    from g2v_sb3.instance.depth_grasp import grasp_proposals

    k = np.array([[640.0, 0, 31.5], [0, 640.0, 31.5], [0, 0, 1]])  # 1.5 mm a pixel
    down = np.diag([1.0, -1.0, -1.0, 1.0]) @ np.array([[1.0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, -1], [0, 0, 0, 1]])
    cal = CameraCalibration(k, down, 64, 64)  # 1 m above the floor z = 0, looking straight down
    depth = np.full((64, 64), 1.0)
    # Two 3 cm high bars; at 0.97 m a pixel spans 0.97 / 640 m, so a bar's centre lies (mean pixel - 31.5) pixels
    # of that size from the centre: x = (15.5 - 31.5) * 0.97 / 640 = -0.02425 m for the first (rows 28-35, y = 0),
    # x = +0.02425, y = +0.02425 for the second (image rows grow towards -y).
    depth[28:36, 8:24] = 0.97  # along x: the fingers close across it, yaw +-pi/2
    depth[8:24, 44:52] = 0.97  # along y: yaw 0
    workspace = (np.array([-0.05, -0.05]), np.array([0.05, 0.05]))
    plans = grasp_proposals(depth, cal, np.random.default_rng(0), workspace, 40)
    centres = np.array([[p.x, p.y] for p in plans])
    on_a = np.linalg.norm(centres - [-0.02425, 0.0], axis=1) < 0.001
    on_b = np.linalg.norm(centres - [0.02425, 0.02425], axis=1) < 0.001
    assert np.all(on_a | on_b) and on_a.sum() == on_b.sum() == 20  # both objects, as often each
    yaws = np.array([abs(p.yaw) for p in plans])
    assert np.allclose(yaws[on_a], np.pi / 2, atol=0.05) and np.allclose(yaws[on_b], 0.0, atol=0.05)


def test_a_proposals_policy_gives_the_same_grasp_twice_and_prefers_what_its_critic_scores() -> None:
    from g2v_sb3 import Grasp2Vec

    config = LoopConfig(**ES_EMBEDDING, **TINY)
    policy = config.make_policy(make_critic(config), Grasp2Vec.pretrained())
    env = make_env("train", config)
    obs, info = env.reset(seed=5)
    a1 = policy.grasp(env, obs, info)
    a2 = policy.grasp(env, obs, info)
    proposals = policy.propose(env, info, np.random.default_rng(policy.seed))
    env.close()
    assert np.array_equal(a1, a2)
    # The chosen action is a proposal or a small perturbation of one (jitter_scale 0.04 a coordinate).
    assert np.min(np.abs(proposals - a1).max(axis=1)) < 0.2
    scene = policy.scene_input(obs["observation"][None])
    goal = policy.goal_input(obs["desired_goal"][None])
    with torch.no_grad():
        q = torch.sigmoid(policy.critic.head(policy.critic.encode(scene, goal), torch.from_numpy(proposals)[None]))[0]
    _, q_best = policy.choose(scene, goal, proposals[None])
    assert q_best[0] >= float(q.max()) - 1e-6  # the best proposal or better


# -- runs -----------------------------------------------------------------------------------------------------
def test_a_killed_run_resumes_to_the_same_result_and_other_settings_are_refused(tmp_path: Path) -> None:
    config = LoopConfig(**ES_EMBEDDING, **{**TINY, "bins": 3}, lr_schedule="cosine", refit_steps=5)
    full = run_loop(config, tmp_path / "full", workers=1, log=None)
    # after the last chunk, a fresh critic's 5 steps: the last at 1e-3 * (1 + cos(4 pi / 5)) / 2 = 0.0955e-3
    saved = torch.load(tmp_path / "full" / "state.pt", weights_only=False)
    assert saved["optimizer"]["param_groups"][0]["lr"] == pytest.approx(0.0954915e-3)
    assert full["updates"] - full["curve"][1]["updates"] == 5  # the last chunk's steps are the refit's
    # the refitted critic is the run's policy, whatever the validations read
    assert full["best"]["chunk"] == 3
    best = torch.load(tmp_path / "full" / "best.pt", weights_only=False)["state_dict"]
    assert all(torch.equal(best[k], saved["critic"][k]) for k in best)
    partial = run_loop(config, tmp_path / "resumed", workers=1, stop_after_chunks=1, log=None)
    assert partial["partial"] and partial["chunk"] == 1
    resumed = run_loop(config, tmp_path / "resumed", workers=0, log=None)  # the inline collector: same result
    for key in ("curve", "best", "seen", "unseen", "composite_seen", "tuples", "updates", "label_counts"):
        assert resumed[key] == full[key], key
    a = torch.load(tmp_path / "full" / "best.pt", weights_only=False)["state_dict"]
    b = torch.load(tmp_path / "resumed" / "best.pt", weights_only=False)["state_dict"]
    assert all(torch.equal(a[k], b[k]) for k in a)
    with pytest.raises(ValueError, match="bins=3, not 4"):
        run_loop(LoopConfig(**ES_EMBEDDING, **{**TINY, "bins": 4}, lr_schedule="cosine", refit_steps=5),
                 tmp_path / "full", log=None)
    # The composite goals are evaluated because the settings ask for them, and only then.
    assert {"composite_seen", "composite_unseen"} <= set(full)
    other = run_loop(LoopConfig(**{**ES_EMBEDDING, "composite": False}, **{**TINY, "bins": 1}), tmp_path / "plain",
                     workers=0, log=None)
    assert "composite_seen" not in other and other["labels"] == "PL + ES" and other["name"] == "run"


def test_success_rate_and_its_standard_error_by_hand() -> None:
    p, se = success_rate([{"success": s} for s in (True, False, True, True)])
    assert p == 0.75 and se == pytest.approx(np.sqrt(0.75 * 0.25 / 4))


@pytest.mark.slow
def test_oracle_labels_teach_instance_grasping_beyond_the_indiscriminate_chance(tmp_path: Path) -> None:
    """~10 min: goal-conditioned pose QT-Opt (phi_o(g) conditioning, oracle labels) on 60 bins, against the
    indiscriminate row trained the same way, on the same 90 evaluation trials of seen objects."""
    budget = {"bins": 60, "bins_per_chunk": 10, "validate_every": 6, "val_trials": 30, "eval_trials": 90}
    oracle = run_loop(LoopConfig(**ORACLE_EMBEDDING, **budget), tmp_path / "oracle", workers=1, log=None)
    blind = run_loop(LoopConfig(**INDISCRIMINATE_RUN, **budget), tmp_path / "blind", workers=1, log=None)
    assert oracle["seen"]["success"] > blind["seen"]["success"] + 0.15, (oracle["seen"], blind["seen"])
