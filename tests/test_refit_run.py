"""benchmarks/refit_run.py on a tiny finished run: the store it rebuilds is the run's, its refit is Learner.refit's."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from benchmarks import refit_run
from g2v_sb3.instance.algorithm1 import LoopConfig, run_loop
from g2v_sb3.instance.critic import InstanceGraspPolicy
from g2v_sb3.reward.labels import LabelScheme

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
    entry = refit_run.main([str(run), "--row", str(row), "--steps", "3", "--trials", "4", "--threads", "1",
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
    refit_run.main([str(run), "--row", str(row), "--steps", "3", "--trials", "4", "--threads", "1",
                    "--rng-state", str(run / "refit_rng.pt"), "--save", str(tmp_path / "policy.pt"),
                    "--out", str(tmp_path / "refit.json")])
    saved = InstanceGraspPolicy.load(tmp_path / "policy.pt").critic.state_dict()
    loop = InstanceGraspPolicy.load(run / "best.pt").critic.state_dict()
    for key, value in loop.items():
        assert torch.equal(value, saved[key]), key
    # One trial cannot be paired: refused before the refit, not after it
    with pytest.raises(SystemExit):
        refit_run.main([str(run), "--row", str(row), "--steps", "3", "--trials", "1",
                        "--out", str(tmp_path / "x.json")])
    assert not (tmp_path / "x.json").exists()
