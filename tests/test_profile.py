"""benchmarks/profile_grasp.py: the phases and leaves add up to the episode's time."""

from __future__ import annotations

import pytest

from benchmarks import profile_grasp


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
