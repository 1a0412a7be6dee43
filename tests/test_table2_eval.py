"""benchmarks/table2_eval.py: each subcommand on Table 2's trials (shipped policies, the localiser, hold weights,
proposers, refits), the pairing by hand, and where each writes; the hold weight's choice on a real bin.
"""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
import torch.nn.functional as F  # noqa: N812 - the usual torch alias

import g2v_envs  # noqa: F401
from benchmarks import ablation_report, table2_eval
from benchmarks.common import RESULTS_DIR as RESULTS
from benchmarks.common import STUDIES_RESULTS as STUDIES
from benchmarks.table2.localiser import LocaliserPolicy
from benchmarks.table2.pairing import paired, pairs_enough, row_trials
from g2v_sb3.instance.algorithm1 import LoopConfig, run_loop
from g2v_sb3.instance.algorithm1.config import make_critic, make_env
from g2v_sb3.instance.critic import InstanceGraspPolicy
from g2v_sb3.instance.grasp_critic import load_critic, ranked_candidates
from g2v_sb3.instance.localise import LocalisingGrasper
from g2v_sb3.representation.embedding import Grasp2Vec
from g2v_sb3.reward.labels import LabelScheme


# -- where each subcommand writes -----------------------------------------------------------------------------------
def test_each_subcommand_writes_beside_the_table_it_pairs_with_unless_told() -> None:
    today, older = RESULTS / "ablation_cpu10k" / "row_8u", STUDIES / "ablation_cpu10k_paper44" / "row_8u"
    assert table2_eval.parse_args(["hold-weight", str(today)])[0].out == RESULTS / "hold_weight.json"
    assert table2_eval.parse_args(["hold-weight", str(older)])[0].out == STUDIES / "hold_weight.json"
    assert table2_eval.parse_args(["proposers", str(older)])[0].out == STUDIES / "proposer_swap.json"
    assert table2_eval.parse_args(["shipped"])[0].out == RESULTS / "shipped_policies.json"
    assert table2_eval.parse_args(["localiser"])[0].out == RESULTS / "table2_localiser.json"
    assert table2_eval.parse_args(["localiser", "--preset", "cpu10k_paper44"])[0].out == \
        STUDIES / "table2_localiser.json"
    args = table2_eval.parse_args(["refit", "out/run", "--row", str(older), "--steps", "3", "--results", "/x"])[0]
    assert args.out == Path("/x/refit_run.json")
    assert table2_eval.parse_args(["shipped", "--out", "/y/s.json"])[0].out == Path("/y/s.json")


# -- shipped --------------------------------------------------------------------------------------------------------
def test_a_shipped_policy_runs_the_rows_trials_and_pairs_with_them(tmp_path: Path) -> None:
    out = tmp_path / "shipped.json"
    row = RESULTS / "ablation_cpu10k" / "row_8u"
    entry = table2_eval.main(["shipped", "--names", "row8_10k", "--trials", "3", "--out", str(out)])["row8_10k"]
    assert entry["physics"] == "fast" and entry["embedding"] == "paper44_64"  # made under the first table's
    for name in ("seen", "unseen"):
        trials = json.loads((tmp_path / "shipped" / "ablation_cpu10k_row_8u_row8_10k" / f"trials_{name}.json")
                            .read_text())
        own = json.loads((row / f"trials_{name}.json").read_text())[:3]
        # the same bins and goals as the row's first trials; a success is a hold of the goal
        assert [(t["bin_seed"], t["goals"]) for t in trials] == [(t["bin_seed"], t["goals"]) for t in own]
        assert all(t["success"] == bool(set(t["held"]) & set(t["goals"])) for t in trials)
        assert entry[name]["n_paired"] == 3 and entry[name]["trials"] == "evaluated"
        assert entry[name]["success"] == pytest.approx(sum(t["success"] for t in trials) / 3)
    again = table2_eval.main(["shipped", "--names", "row8_10k", "--trials", "3", "--out", str(out)])["row8_10k"]
    assert again["seen"]["trials"] == "cached" and again["seen"]["success"] == entry["seen"]["success"]
    assert len(json.loads(out.read_text())["runs"]) == 1


def test_unknown_names_are_refused() -> None:
    with pytest.raises(SystemExit):
        table2_eval.main(["shipped", "--names", "row9"])


# -- localiser ------------------------------------------------------------------------------------------------------
def test_the_policy_grasps_where_the_grasper_s_own_first_attempt_does() -> None:
    # the slower reference: LocalisingGrasper.run's first attempt on the same bin and goal
    grasper = LocalisingGrasper(Grasp2Vec.pretrained(), planner="critic")
    policy = LocaliserPolicy(grasper)
    env = gym.make("g2v/KukaInstanceGrasp-v0", control="pose", depth=True, object_split="train")
    try:
        for seed in (3, 4):
            obs, info = env.reset(seed=seed)
            action = policy.grasp(env, obs, info)
            trial = grasper.run(env, obs, info)
            np.testing.assert_allclose(action, trial.attempts[0].action)
        # a composite goal is the mean of the goals' unit embeddings, as the grasper embeds several goal images
        images = np.stack([obs["desired_goal"], obs["achieved_goal"]])
        np.testing.assert_allclose(policy.unit_embedding(images).mean(0), grasper.goal_embedding(images), atol=1e-6)
        assert np.allclose(np.linalg.norm(policy.unit_embedding(images), axis=1), 1.0)
    finally:
        env.close()


def test_a_small_run_writes_trials_that_the_report_pairs_and_reads_back(tmp_path: Path) -> None:
    entry = table2_eval.main(["localiser", "--trials", "3", "--cells", "seen", "--workers", "1", "--results",
                              str(tmp_path)])
    folder = tmp_path / "table2_localiser" / "fast_mixloc32k_64"
    trials = json.loads((folder / "trials_seen.json").read_text())
    assert len(trials) == 3 and entry["seen"]["n"] == 3 and entry["evaluated"] == ["seen"]
    assert entry["seen"]["success"] == pytest.approx(np.mean([t["success"] for t in trials]))
    # the trials are Table 2's: the committed rerun's row 8u ran the same bins and goals first
    row = json.loads((RESULTS / "ablation_cpu10k" / "row_8u" / "trials_seen.json").read_text())
    assert [(t["bin_seed"], t["goals"]) for t in trials] == [(t["bin_seed"], t["goals"]) for t in row[:3]]
    assert ablation_report.load_trials("cpu10k", "localiser_fast_mixloc32k_64", "seen", tmp_path) == trials
    # a second run reads the finished cell back instead of evaluating it again
    again = table2_eval.main(["localiser", "--trials", "3", "--cells", "seen", "--workers", "1", "--results",
                              str(tmp_path)])
    assert again["evaluated"] == [] and again["seen"] == entry["seen"]
    with pytest.raises(SystemExit):
        table2_eval.main(["localiser", "--cells", "seen,everything"])
    with pytest.raises(SystemExit):
        table2_eval.main(["localiser", "--preset", "cpu"])  # renamed cpu3k: said so, before anything runs


# -- the pairing with a row's trials (proposers, hold-weight, shipped, refit) ---------------------------------------
def trial(seed: int, goal: int, held: list[int], success: bool) -> dict:
    return {"bin_seed": seed, "goals": [goal], "held": held, "success": success}


def test_paired_differences_by_hand_and_other_trials_refused() -> None:
    old = [trial(1, 3, [], False), trial(1, 4, [4], True), trial(2, 5, [6], False), trial(2, 6, [], False)]
    new = [trial(1, 3, [3], True), trial(1, 4, [4], True), trial(2, 5, [5], True), trial(2, 6, [7], False)]
    out = paired(new, old)
    # differences 1, 0, 1, 0: mean 0.5, sample std sqrt(1/3), s.e. sqrt(1/3) / 2
    assert out["success"] == 0.75 and out["row_success"] == 0.25 and out["difference"] == 0.5
    assert out["difference_se"] == pytest.approx((1 / 3) ** 0.5 / 2)
    assert out["held"] == 1.0 and out["row_held"] == 0.5 and out["n"] == out["n_paired"] == 4
    # trials pair by bin and goal, not by position: the order does not matter
    assert paired(new[::-1], old)["difference"] == 0.5
    # a trial one policy skipped (its goal knocked out of the tray) goes unpaired: differences 1, 1, 0 over 3
    skipped = paired([new[0], new[2], new[3]], old)
    assert skipped["n_paired"] == 3 and skipped["difference"] == pytest.approx(2 / 3)
    assert skipped["success"] == pytest.approx(2 / 3) and skipped["row_success"] == 0.25
    # 3 of 4 pair: short of the 80 % that lets a row's cached trials stand; other bins pair not at all
    assert pairs_enough(new, old) and not pairs_enough(new[:3], old)
    other = [trial(7, 3, [], False), trial(8, 3, [], False)]
    assert not pairs_enough(other, old)
    with pytest.raises(ValueError, match="paired trials"):
        paired(other, old)


def test_row_trials_are_the_rows_own_where_they_pair_else_its_checkpoint_evaluated_now(tmp_path: Path) -> None:
    import shutil

    cached = STUDIES / "ablation_cpu3k" / "row_8"
    config = json.loads((cached / "result.json").read_text())["config"]
    config.pop("row", None)
    new = json.loads((cached / "trials_seen.json").read_text())[:2]  # the bins and goals of today's evaluation
    own, source = row_trials(cached, config, "seen", new)
    assert source == "cached" and own == new
    # A row whose cached trials are an earlier version's bins: its checkpoint evaluated on today's (deterministic)
    row = tmp_path / "row_8"
    row.mkdir()
    shutil.copy(cached / "best.pt", row / "best.pt")
    stale = [{**t, "bin_seed": t["bin_seed"] + 1} for t in new]
    (row / "trials_seen.json").write_text(json.dumps(stale))
    cache = tmp_path / "row_trials_seen.json"
    own, source = row_trials(row, config, "seen", new, cache)
    assert source.startswith("re-evaluated") and own == new and json.loads(cache.read_text()) == new
    (row / "best.pt").unlink()  # kept: read back, not evaluated again
    assert row_trials(row, config, "seen", new, cache) == (new, source)


# -- hold-weight: the choice by log Q + w log P(hold) on a real bin -------------------------------------------------
CONFIG = {"conditioning": "embedding", "labels": LabelScheme(pl=True, es=True), "bins": 2, "bins_per_chunk": 1,
          "n_proposals": 6, "proposer": "critic", "cem": (16, 4, 2)}


@pytest.fixture(scope="module")
def scene() -> tuple:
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


# -- refit ----------------------------------------------------------------------------------------------------------
TINY = {"bins": 2, "bins_per_chunk": 1, "goal_tries": 4, "n_goals": 3, "instance_grasps": 3, "steps_per_grasp": 1.0,
        "batch_size": 8, "validate_every": 1, "val_trials": 2, "eval_trials": 4, "goals_per_eval_bin": 2,
        "cem": (16, 4, 2), "refit_steps": 3}


def test_refit_run_rebuilds_the_runs_store_and_refits_as_the_loop_does(tmp_path: Path) -> None:
    config = LoopConfig(conditioning="embedding", labels=LabelScheme(pl=True, es=True), **TINY)
    run, row = tmp_path / "run", tmp_path / "row"
    result = run_loop(config, run, workers=0, log=None)
    row.mkdir()
    (row / "result.json").write_text(json.dumps(result))
    for name in ("seen", "unseen"):
        (row / f"trials_{name}.json").write_text((run / f"trials_{name}.json").read_text())
    out = tmp_path / "refit.json"
    entry = table2_eval.main(["refit", str(run), "--row", str(row), "--steps", "3", "--trials", "4", "--threads", "1",
                            "--save", str(tmp_path / "policy.pt"), "--out", str(out)])
    # the store rebuilt from the chunks is the run's (its tuples), and the refit ran its steps
    assert entry["tuples"] == result["tuples"] and entry["steps"] == 3
    # a fresh critic from the run's seed, refitted as Learner.refit does: not the run's chunk-trained critic, but
    # of the same settings; the saved policy is the one evaluated, on the row's own trials (all of them pair)
    saved = InstanceGraspPolicy.load(tmp_path / "policy.pt")
    loop = InstanceGraspPolicy.load(run / "best.pt")
    assert saved.critic.conditioning == loop.critic.conditioning == "embedding"
    assert saved.meta["tuples"] == result["tuples"] and saved.meta["refit_steps"] == 3
    assert any(not torch.equal(a, b) for a, b in zip(saved.critic.state_dict().values(),
                                                      loop.critic.state_dict().values(), strict=True))
    for name in ("seen", "unseen"):
        assert entry[name]["n"] == 4 and entry[name]["n_paired"] == 4
    assert json.loads(out.read_text())["runs"][0]["tuples"] == result["tuples"]
    # the kept trials are named by the run's folder and its table's (two tables hold a row_6u)
    kept = tmp_path / "refit" / f"{tmp_path.name}_run_3_0_t1"
    assert len(json.loads((kept / "trials_seen.json").read_text())) == 4


def test_from_the_loops_generator_state_the_refit_is_the_loops_exactly(tmp_path: Path) -> None:
    """The run stopped after its first chunk keeps its learner's generator (state.pt); the finished run keeps the
    same state as its refit starts (refit_rng.pt), and from it refit_run's refit of the run's store is the loop's own
    refit (best.pt), weight for weight: the same code path."""
    import shutil

    config = LoopConfig(conditioning="image", labels=LabelScheme(pl=True, es=True), goal_encoder="pooled",
                        label_goal_set=True, eval_proposer="critic", **TINY)
    run = tmp_path / "run"
    run_loop(config, run, workers=0, log=None, stop_after_chunks=1)
    shutil.copy(run / "state.pt", tmp_path / "before_refit.pt")  # after chunk 1 of 2: the refit comes next
    result = run_loop(config, run, workers=0, log=None)
    row = tmp_path / "row"
    row.mkdir()
    (row / "result.json").write_text(json.dumps(result))
    for name in ("seen", "unseen"):
        (row / f"trials_{name}.json").write_text((run / f"trials_{name}.json").read_text())
    # The loop keeps its generator as the refit starts (refit_rng.pt): the state the stopped run saved
    kept = torch.load(run / "refit_rng.pt", weights_only=False)
    assert kept["rng"] == torch.load(tmp_path / "before_refit.pt", weights_only=False)["rng"]
    assert kept["tuples"] == result["tuples"]
    table2_eval.main(["refit", str(run), "--row", str(row), "--steps", "3", "--trials", "4", "--threads", "1",
                    "--rng-state", str(run / "refit_rng.pt"), "--save", str(tmp_path / "policy.pt"),
                    "--out", str(tmp_path / "refit.json")])
    saved = InstanceGraspPolicy.load(tmp_path / "policy.pt").critic.state_dict()
    loop = InstanceGraspPolicy.load(run / "best.pt").critic.state_dict()
    for key, value in loop.items():
        assert torch.equal(value, saved[key]), key
    # One trial cannot be paired: refused before the refit, not after it
    with pytest.raises(SystemExit):
        table2_eval.main(["refit", str(run), "--row", str(row), "--steps", "3", "--trials", "1",
                        "--out", str(tmp_path / "x.json")])
    assert not (tmp_path / "x.json").exists()
