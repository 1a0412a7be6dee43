"""The envs' named physics (``physics="fast"``, the default, and ``"reference"``): each reproduces its recorded
seeded rollouts exactly, each world runs the setting it names, and what was saved before the setting existed (shards,
Algorithm 1's runs) reads as the reference physics it was made with.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import g2v_envs  # noqa: F401  (registers the ids)
from benchmarks.studies import physics_motions, rollout_identity
from g2v_envs.core import DEFAULT_PHYSICS, PHYSICS, GraspTiming
from g2v_envs.scripted import scripted_pose_action

RESULTS = Path(__file__).resolve().parents[1] / "benchmarks" / "studies" / "results"


@pytest.mark.parametrize(("physics", "record"), [("reference", "rollout_identity_reference.json"),
                                                  ("fast", "rollout_identity_fast.json")])
def test_each_physics_gives_its_recorded_seeded_rollouts_byte_for_byte(physics: str, record: str) -> None:
    # The first chain of every run of the record (both envs, three controls, the collector's setting): what each
    # episode lifted and a hash of every image. The reference record was made before the setting existed.
    recorded = json.loads((RESULTS / record).read_text())
    args = rollout_identity.Args(chains=1, physics=physics)
    new = rollout_identity.record(args)
    assert new["episodes"] == 7 * args.episodes_per_chain
    assert rollout_identity.compare(new, recorded) == []


def test_the_two_physics_are_different_worlds() -> None:
    fast = json.loads((RESULTS / "rollout_identity_fast.json").read_text())["runs"]
    reference = json.loads((RESULTS / "rollout_identity_reference.json").read_text())["runs"]
    pairs = [(a, b) for key in reference for a, b in zip(fast[key], reference[key], strict=True)]
    assert len(pairs) == 840
    # The first observation of a seeded bin is the same (bins settle alike: settling has its own iterations; the
    # instance env's first observation also holds a goal image, made by a grasp) ...
    assert all(a["images"][0] == b["images"][0] for key in reference if key.startswith("g2v/KukaBinGrasp")
               for a, b in zip(fast[key], reference[key], strict=True) if a["episode"] == 0)
    # ... what the grasps do is not.
    assert sum(a["images"][-1] != b["images"][-1] for a, b in pairs) > 0.9 * len(pairs)


@pytest.mark.parametrize("physics", sorted(PHYSICS))
def test_every_physics_finishes_the_descent_and_the_lift_it_commands(physics: str) -> None:
    # A budget that saves substeps by not finishing a motion is a different grasp, not a faster one: the fingers
    # must close where the pose action put them and a hold must be judged at the top of the lift. (A descent at
    # 1.0 mm a substep closed 13 mm high on average; a lift in 100 substeps ended ~2 cm short.)
    env = gym.make("g2v/KukaBinGrasp-v0", control="pose", n_objects=6, image_size=32, after_grasp="remove",
                   episodes_per_bin=6, physics=physics)
    with physics_motions.spied() as seen:
        for b in range(3):  # six grasps a bin, the lowest objects last: the longest descents
            for k in range(6):
                env.reset(seed=900 + b if k == 0 else None)
                env.step(scripted_pose_action(env))
    env.close()
    at_close, at_judgement = seen["at_close"], seen["at_judgement"]
    assert len(at_close) == 18 and len(at_judgement) >= 6
    assert np.mean(at_close) < 0.002 and max(at_close) < 0.008, at_close  # metres above the commanded pose
    assert max(at_judgement) < 0.003, at_judgement  # metres short of the lift's top


@pytest.mark.parametrize("physics", sorted(PHYSICS))
def test_the_world_runs_the_physics_it_names(physics: str) -> None:
    env = gym.make("g2v/KukaInstanceGrasp-v0", control="pose", n_objects=2, image_size=32, physics=physics)
    env.reset(seed=1)
    world = env.unwrapped.world  # type: ignore[attr-defined]
    assert world.physics == physics and world.timing == PHYSICS[physics].timing
    parameters = world.sim.client.getPhysicsEngineParameters()
    assert parameters["numSolverIterations"] == PHYSICS[physics].solver_iterations
    env.close()


def test_the_settings_are_the_ones_documented() -> None:
    assert DEFAULT_PHYSICS == "fast"
    assert PHYSICS["reference"].timing == GraspTiming() and PHYSICS["reference"].solver_iterations == 20
    fast = PHYSICS["fast"].timing
    assert fast == replace(GraspTiming(), close=40) and PHYSICS["fast"].solver_iterations == 10


def test_an_unknown_physics_is_refused_by_name() -> None:
    with pytest.raises(ValueError, match=r"physics='slow': expected one of \('fast', 'reference'\)"):
        gym.make("g2v/KukaBinGrasp-v0", physics="slow")


def test_a_run_saved_before_the_setting_reads_as_the_reference_physics(tmp_path: Path) -> None:
    from g2v_sb3.instance.algorithm1.config import LoopConfig
    from g2v_sb3.instance.algorithm1.loop import check_run_folder

    old = LoopConfig().to_dict()
    del old["physics"]
    assert LoopConfig.from_dict(old).physics == "reference"
    assert LoopConfig.from_dict(LoopConfig().to_dict()).physics == "fast"
    (tmp_path / "config.json").write_text(json.dumps(old))
    with pytest.raises(ValueError, match="physics='reference', not 'fast'"):
        check_run_folder(tmp_path, LoopConfig())
    check_run_folder(tmp_path, LoopConfig(physics="reference"))  # resumes
    with pytest.raises(ValueError, match="physics='newtonian'"):
        LoopConfig(physics="newtonian")
