"""benchmarks/studies/profile_grasp.py (the phases and leaves add up to the episode's time) and
benchmarks/studies/rollout_identity.py (a rerun is identical, a changed rollout is caught).
"""

from __future__ import annotations

import pytest

from benchmarks.studies import profile_grasp, rollout_identity


@pytest.mark.parametrize("scenario", ["pose", "continuous"])
def test_the_profile_accounts_for_every_millisecond(scenario: str) -> None:
    args = profile_grasp.Args(episodes=4)
    r = profile_grasp.profile(scenario, args)
    phases = {p.split("/")[-1] for p in r["ms_by_phase"]}
    assert {"reset", "step", "settle", "close"} <= phases
    assert ("descend" if scenario == "pose" else "move") in phases
    by_leaf = r["ms_by_leaf"]
    assert set(by_leaf) == {"physics", "render", "IK", "other"} and by_leaf["physics"] > 0 and by_leaf["render"] > 0
    # The wrapped parts sum to the time of the episodes (up to the loop around them).
    assert sum(by_leaf.values()) == pytest.approx(r["ms_per_episode"], rel=0.1)
    assert r["substeps_per_episode"] > 0 and r["pybullet_calls_per_episode"] > r["substeps_per_episode"]


def test_rollout_identity_finds_a_rerun_identical_and_a_changed_image_different() -> None:
    args = rollout_identity.Args(chains=1, episodes_per_chain=2, n_objects=2, image_size=24)
    first = rollout_identity.record(args)
    assert first["episodes"] == 2 * len(rollout_identity.runs_of(args))
    assert rollout_identity.compare(rollout_identity.record(args), first) == []
    changed = rollout_identity.record(args)
    episode = changed["runs"]["g2v/KukaBinGrasp-v0 pose"][1]
    episode["images"][0]["obs"] = "0" * 16
    assert rollout_identity.compare(changed, first) == ["g2v/KukaBinGrasp-v0 pose seed 0 episode 1: images differ"]
