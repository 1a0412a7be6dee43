"""g2v_envs.goals: the one goal-set loop, on a physics-free env whose grasps are scripted, and the scripted goal sets
against the loop they replaced (byte for byte)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import g2v_envs  # noqa: F401  (registers the ids)
from g2v_envs.goals import outcome_goals
from g2v_envs.scripted import scripted_outcome_goals, scripted_pose_action


class ScriptedLifts(gym.Env):
    """Each step lifts what ``lifts`` says next (``(grasp_success, held_objects)``); the outcome image of a lift is
    filled with a step counter, so every image is told apart. Records every call."""

    reset_options = ("new_bin", "same_goal")

    def __init__(self, lifts: list[tuple[bool, list[int]]]) -> None:
        self.lifts = list(lifts)
        self.calls: list[tuple[str, Any]] = []

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        self.calls.append(("reset", options))
        return {}, {"n_resets": sum(kind == "reset" for kind, _ in self.calls)}

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict]:
        self.calls.append(("step", float(action[0])))
        success, held = self.lifts.pop(0)
        image = np.full((2, 2, 3), len(self.calls), np.uint8)
        return {"achieved_goal": image}, 0.0, True, False, {"grasp_success": success, "held_objects": held}


class RecordingGrasper:
    def __init__(self, n_actions: int | None = None) -> None:
        self.seen: list[tuple[Any, tuple[int, ...]]] = []
        self.n_actions = n_actions

    def __call__(self, info: dict[str, Any] | None, found_ids: Any) -> np.ndarray | None:
        self.seen.append((info, tuple(found_ids)))
        if self.n_actions is not None and len(self.seen) > self.n_actions:
            return None
        return np.array([float(len(self.seen))], np.float32)


def test_a_grasper_that_stops_at_once_gives_no_goals_and_touches_nothing() -> None:
    env = ScriptedLifts([])
    grasper = RecordingGrasper(n_actions=0)
    assert outcome_goals(env, grasper, n_goals=3, max_tries=8, info={"start": True}) == ([], [])
    assert env.calls == [] and grasper.seen == [({"start": True}, ())]


def test_max_tries_is_honoured_and_each_grasp_after_the_first_keeps_the_bin() -> None:
    env = ScriptedLifts([(False, [])] * 10)
    grasper = RecordingGrasper()
    assert outcome_goals(env, grasper, n_goals=2, max_tries=3) == ([], [])
    same = {"same_goal": True}
    assert env.calls == [("step", 1.0), ("reset", same), ("step", 2.0), ("reset", same), ("step", 3.0)]
    # The first grasp gets the info argument (None here), the others the info of the reset before them.
    assert [info for info, _ in grasper.seen] == [None, {"n_resets": 1}, {"n_resets": 2}]
    assert outcome_goals(ScriptedLifts([]), RecordingGrasper(), n_goals=2, max_tries=0) == ([], [])


def test_keeps_single_new_objects_until_enough() -> None:
    # By hand: grasp 1 lifts 5 (kept), 2 lifts 5 again (not new), 3 lifts two objects, 4 fails, 5 says it holds
    # nothing it can name (held 6 without success: not kept), 6 lifts 8 (kept): two goals, so no seventh grasp.
    lifts = [(True, [5]), (True, [5]), (True, [6, 7]), (False, []), (False, [6]), (True, [8]), (True, [9])]
    env = ScriptedLifts(lifts)
    grasper = RecordingGrasper()
    images, ids = outcome_goals(env, grasper, n_goals=2, max_tries=10)
    assert ids == [5, 8]
    # The kept images are the first step's and the sixth step's (calls 1 and 11: steps and resets alternate).
    assert [int(image[0, 0, 0]) for image in images] == [1, 11]
    assert [found for _, found in grasper.seen] == [(), (5,), (5,), (5,), (5,), (5,)]
    assert sum(kind == "step" for kind, _ in env.calls) == 6
    assert outcome_goals(ScriptedLifts([]), RecordingGrasper(), n_goals=0, max_tries=5) == ([], [])


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"n_goals": -1, "max_tries": 3}, "n_goals=-1: expected an integer >= 0"),
    ({"n_goals": 2, "max_tries": 2.5}, "max_tries=2.5: expected an integer >= 0"),
])
def test_counts_are_checked(kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        outcome_goals(ScriptedLifts([]), RecordingGrasper(), **kwargs)


def test_an_env_that_cannot_keep_its_goal_is_refused() -> None:
    env = gym.make("g2v/KukaBinGrasp-v0", control="pose")
    with pytest.raises(ValueError, match="expected a goal-conditioned env"):
        outcome_goals(env, RecordingGrasper(), n_goals=1, max_tries=2)
    env.close()


# --------------------------------------------------------------------------------------------------------------
# the scripted goal sets, against the loop that g2v_envs.scripted held before g2v_envs.goals


def reference_scripted_outcome_goals(env: gym.Env, n_goals: int, rng: np.random.Generator,
                                     max_tries: int = 8) -> tuple[list[np.ndarray], list[int]]:
    base = env.unwrapped
    images: list[np.ndarray] = []
    ids: list[int] = []
    for k in range(max_tries):
        if len(ids) >= n_goals:
            break
        if k > 0:
            env.reset(options={"same_goal": True})
        candidates = [o for o in base.world.scene.in_bin if o not in ids]
        if not candidates:
            break
        obs, _, _, _, info = env.step(scripted_pose_action(env, object_id=int(rng.choice(candidates))))
        if info["grasp_success"] and len(info["held_objects"]) == 1 and info["held_objects"][0] not in ids:
            images.append(np.array(obs["achieved_goal"]))
            ids.append(int(info["held_objects"][0]))
    return images, ids


class CallLog(gym.Wrapper):
    """Records every reset (its options) and step (its action's bytes) and the step infos' lifts."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.calls: list[tuple[str, Any]] = []

    def reset(self, **kwargs: Any) -> tuple[Any, dict]:
        self.calls.append(("reset", kwargs.get("options")))
        return self.env.reset(**kwargs)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        out = self.env.step(action)
        self.calls.append(("step", np.asarray(action).tobytes(), out[4]["grasp_success"], out[4]["held_objects"]))
        return out


def _run(goals: Any, seed: int, n_goals: int, max_tries: int) -> tuple[list[np.ndarray], list[int], list, dict]:
    env = CallLog(gym.make("g2v/KukaInstanceGrasp-v0", control="pose", n_objects=4, image_size=32))
    try:
        env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        images, ids = goals(env, n_goals, rng, max_tries)
        return images, ids, env.calls, rng.bit_generator.state
    finally:
        env.close()


def test_scripted_goal_sets_are_the_old_loops_byte_for_byte() -> None:
    n_kept = n_missed = 0
    for seed, n_goals, max_tries in ((0, 3, 8), (3, 2, 8), (11, 4, 5)):
        images, ids, calls, rng_state = _run(scripted_outcome_goals, seed, n_goals, max_tries)
        ref_images, ref_ids, ref_calls, ref_rng_state = _run(reference_scripted_outcome_goals, seed, n_goals,
                                                             max_tries)
        assert ids == ref_ids and all(isinstance(i, int) for i in ids)
        assert [im.tobytes() for im in images] == [im.tobytes() for im in ref_images]
        assert all(im.dtype == np.uint8 and im.shape == (32, 32, 3) for im in images)
        assert calls == ref_calls  # the same resets, with the same options, and the same grasps
        assert rng_state == ref_rng_state  # the same number of draws
        n_kept += len(ids)
        n_missed += sum(1 for call in calls if call[0] == "step") - len(ids)
    # The seeds exercise both branches: grasps kept and grasps not kept.
    assert n_kept > 0 and n_missed > 0
