"""benchmarks/table2_localiser.py: LocalisingGrasper's first grasp, scored by Table 2's evaluation."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import g2v_envs  # noqa: F401
from benchmarks import ablation_report, table2_localiser
from g2v_sb3.instance.localise import LocalisingGrasper
from g2v_sb3.representation.embedding import Grasp2Vec


def test_the_policy_grasps_where_the_grasper_s_own_first_attempt_does() -> None:
    # the slower reference: LocalisingGrasper.run's first attempt on the same bin and goal
    grasper = LocalisingGrasper(Grasp2Vec.pretrained(), planner="critic")
    policy = table2_localiser.LocaliserPolicy(grasper)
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
    entry = table2_localiser.main(["--trials", "3", "--cells", "seen", "--workers", "1", "--results",
                                   str(tmp_path)])
    folder = tmp_path / "table2_localiser" / "fast_mixloc32k_64"
    trials = json.loads((folder / "trials_seen.json").read_text())
    assert len(trials) == 3 and entry["seen"]["n"] == 3 and entry["evaluated"] == ["seen"]
    assert entry["seen"]["success"] == pytest.approx(np.mean([t["success"] for t in trials]))
    # the trials are Table 2's: the committed rerun's row 8u ran the same bins and goals first
    row = json.loads((ablation_report.RESULTS / "ablation_cpu10k" / "row_8u" / "trials_seen.json").read_text())
    assert [(t["bin_seed"], t["goals"]) for t in trials] == [(t["bin_seed"], t["goals"]) for t in row[:3]]
    assert ablation_report.load_trials("cpu10k", "localiser_fast_mixloc32k_64", "seen", tmp_path) == trials
    # a second run reads the finished cell back instead of evaluating it again
    again = table2_localiser.main(["--trials", "3", "--cells", "seen", "--workers", "1", "--results",
                                   str(tmp_path)])
    assert again["evaluated"] == [] and again["seen"] == entry["seen"]
    with pytest.raises(SystemExit):
        table2_localiser.parse_args(["--cells", "seen,everything"])
