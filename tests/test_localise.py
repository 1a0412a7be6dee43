"""Instance grasping by localisation: the depth grasp planner against hand-made depth images, the trial logic against
hand-made attempts, and the method with the shipped weights on real bins (it must fetch the goal far more often
than grasping the heatmap's scene at random would)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

from g2v_envs.cameras import CameraCalibration
from g2v_envs.scripted import reset_with_outcome_goals
from g2v_sb3 import Grasp2Vec
from g2v_sb3.instance.depth_grasp import GraspPlan, plan_grasp
from g2v_sb3.instance.localise import Attempt, LocalisingGrasper, Trial

torch.set_num_threads(1)


def _down_camera(f: float = 640.0, size: int = 64, height: float = 1.0) -> CameraCalibration:
    """A camera ``height`` m above the floor z = 0 looking straight down; image x = world x, image down = -y."""
    k = np.array([[f, 0, (size - 1) / 2], [0, f, (size - 1) / 2], [0, 0, 1]])
    eye_from_world = np.array([[1.0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, -height], [0, 0, 0, 1]])
    return CameraCalibration(k, np.diag([1.0, -1.0, -1.0, 1.0]) @ eye_from_world, size, size)


@pytest.mark.parametrize("angle", [0.0, 30.0, 60.0, 90.0, 135.0])
def test_plan_grasps_a_bar_at_its_centre_across_its_width(angle: float) -> None:
    """A 5 x 1.2 cm bar, 3 cm high, turned ``angle`` degrees (world frame, counter-clockwise from +x): the grasp is
    at its centre and the fingers close across it, along the direction ``angle + 90``."""
    cal = _down_camera()
    points = cal.depth_to_points(np.ones((64, 64)))  # the floor's points: world x, y of every pixel
    t = np.deg2rad(angle)
    u = points[..., 0] * np.cos(t) + points[..., 1] * np.sin(t)  # along the bar
    v = -points[..., 0] * np.sin(t) + points[..., 1] * np.cos(t)  # across it
    depth = np.where((np.abs(u) < 0.025) & (np.abs(v) < 0.006), 0.97, 1.0)
    plan = plan_grasp(depth, cal, seed=(32, 32))
    assert plan.on_object and abs(plan.x) < 2e-3 and abs(plan.y) < 2e-3
    closing = np.array([np.cos(-plan.yaw), np.sin(-plan.yaw)])  # the fingers' closing direction (world x, y)
    assert abs(closing @ np.array([np.cos(t), np.sin(t)])) < 0.05  # perpendicular to the bar
    assert -np.pi / 2 <= plan.yaw < np.pi / 2


def test_plan_takes_the_object_beside_a_peak_and_stays_on_the_floor_far_from_any() -> None:
    cal = _down_camera()  # 1.5 mm a pixel
    depth = np.ones((64, 64))
    depth[30:35, 40:45] = 0.98  # a small cube, 7 mm a side, centred on pixel (32, 42)
    near = plan_grasp(depth, cal, seed=(32, 36))  # 9 mm beside its edge: within reach (3.5 cm)
    centre = cal.pixels_to_points(np.array([[32.0, 42.0]]), np.array([0.98]))[0]
    assert near.on_object and np.hypot(near.x - centre[0], near.y - centre[1]) < 1e-3
    far = plan_grasp(depth, cal, seed=(32, 8), radius=0.02)  # 5 cm away
    assert not far.on_object and (far.x, far.y, far.yaw) == pytest.approx((far.seed_point[0], far.seed_point[1], 0))
    with pytest.raises(ValueError, match="expected a pixel"):
        plan_grasp(depth, cal, seed=(64, 0))
    with pytest.raises(ValueError, match="depth of shape"):
        plan_grasp(depth[:10], cal, seed=(0, 0))


def _attempt(held: tuple[int, ...], similarity: float, kept: bool) -> Attempt:
    plan = GraspPlan(0.0, 0.0, 0.0, (0, 0), np.zeros(3), True, 10)
    return Attempt(plan, np.zeros(3, np.float32), np.zeros((4, 4)), np.zeros((4, 4, 3), np.uint8), None,
                   bool(held), held, -1, np.zeros((4, 4, 3), np.uint8), similarity, kept)


def test_trial_results_and_what_other_thresholds_or_fewer_attempts_would_have_given() -> None:
    # held nothing; another object (cos 0.6, dropped); the goal (0.75, kept)
    trial = Trial((_attempt((), np.nan, False), _attempt((3,), 0.6, False), _attempt((7, 3), 0.75, True)), (7,))
    assert trial.success and not trial.wrong_kept and trial.n_attempts == 3 and trial.held_objects == (7, 3)
    assert not trial.success_within(2) and trial.success_within(3)
    assert trial.success_within(3, threshold=0.7) and not trial.success_within(3, threshold=0.8)
    wrong = Trial((_attempt((3,), 0.72, True),), (7, 9))  # a composite goal: 3 is neither
    assert wrong.wrong_kept and not wrong.success and wrong.wrong_within(1)
    either = Trial((_attempt((9,), 0.72, True),), (7, 9))
    assert either.success
    out = Trial((_attempt((), np.nan, False),) * 5, (7,))
    assert not out.kept and not out.success and not out.wrong_kept


def _trials(grasper: LocalisingGrasper, split: str, seeds: range, n_goals: int = 1) -> list[Trial]:
    env = gym.make("g2v/KukaInstanceGrasp-v0", object_split=split, control="pose", depth=True, n_objects=6)
    out = []
    for seed in seeds:
        start = reset_with_outcome_goals(env, seed, n_goals)
        if start is None:
            continue
        obs, info, images, ids = start
        out.append(grasper.run(env, obs, info, goal=grasper.goal_embedding(np.stack(images)), goal_objects=ids))
    env.close()
    return out


def test_localising_grasper_fetches_seen_goals_and_checks_each_outcome() -> None:
    """Bins of 6 seen objects, goals from outcome images. A grasp at a random object of the bin lifts the goal ~1 in
    6 times (less: grasps fail); the method must fetch the goal in most trials, and keep only outcomes whose cosine
    reaches the threshold, ending the trial there. (The depth planner, the default before 1.0.0, and the cosine
    check, the default before 1.2.0, by name.)"""
    grasper = LocalisingGrasper(Grasp2Vec.pretrained(), planner="depth", keep_check="cosine")
    trials = _trials(grasper, "train", range(100, 112))
    assert len(trials) >= 10
    success = np.mean([t.success for t in trials])
    assert success >= 0.6, success
    for t in trials:
        assert 1 <= t.n_attempts <= 5
        for k, a in enumerate(t.attempts):
            assert a.kept == (a.grasp_success and a.similarity >= 0.7)
            assert a.kept == (k == t.n_attempts - 1 and t.kept)  # a kept grasp ends the trial
            if not a.grasp_success:  # nothing held: nothing rose, and nothing was embedded
                assert not a.held_objects and np.isnan(a.similarity)
    # The first attempt alone fetches less often than five (retries help).
    assert np.mean([t.success_within(1) for t in trials]) < success


def test_the_critic_planner_grasps_the_critics_best_candidate_on_the_heatmaps_blob() -> None:
    """planner="critic": every attempt's grasp is one of the depth segments' candidates (the one the shipped
    critic likes best among those on the peak's blob), never one like a grasp that held nothing, and it fetches
    seen goals as the depth planner does (the same bins)."""
    from g2v_sb3.instance.depth_grasp import grasp_candidates

    grasper = LocalisingGrasper(Grasp2Vec.pretrained(), planner="critic")
    trials = _trials(grasper, "train", range(100, 112))
    assert len(trials) >= 10 and np.mean([t.success for t in trials]) >= 0.6
    workspace = gym.make("g2v/KukaInstanceGrasp-v0", control="pose", depth=True).unwrapped.pose_workspace
    for t in trials:
        failed = []
        for a in t.attempts:
            plans = [c.plan for c in grasp_candidates(a.scene_depth, a.calibration, workspace)]
            assert any(np.allclose([p.x, p.y, p.yaw], [a.plan.x, a.plan.y, a.plan.yaw]) for p in plans)
            assert not any(np.hypot(f.x - a.plan.x, f.y - a.plan.y) < 0.01 and abs(f.yaw - a.plan.yaw) < 0.3
                           for f in failed)
            if not a.grasp_success:
                failed.append(a.plan)
    with pytest.raises(ValueError, match="workspace"):
        a = trials[0].attempts[0]
        grasper.plan(a.scene, a.scene_depth, a.calibration, grasper.goal_embedding(a.outcome))


def test_composite_goal_fetches_either_object() -> None:
    grasper = LocalisingGrasper(Grasp2Vec.pretrained())
    trials = _trials(grasper, "train", range(200, 206), n_goals=2)
    assert trials and all(len(t.goal_objects) == 2 for t in trials)
    assert np.mean([t.success for t in trials]) >= 0.5
    for t in trials:
        if t.success:
            assert set(t.held_objects) & set(t.goal_objects)


def test_bad_arguments_say_what_was_expected() -> None:
    model = Grasp2Vec.pretrained()
    with pytest.raises(ValueError, match="threshold"):
        LocalisingGrasper(model, threshold=1.5)
    with pytest.raises(ValueError, match="max_attempts"):
        LocalisingGrasper(model, max_attempts=0)
    with pytest.raises(ValueError, match="planner"):
        LocalisingGrasper(model, planner="magic")
    with pytest.raises(ValueError, match=r"keep_check='magic': expected one of \('colour_gone', 'cosine'\)"):
        LocalisingGrasper(model, keep_check="magic")
    with pytest.raises(ValueError, match="check_model with keep_check='colour_gone'"):
        LocalisingGrasper(model, check_model=model)
    env = gym.make("g2v/KukaInstanceGrasp-v0", control="pose")  # no depth
    obs, info = env.reset(seed=0)
    with pytest.raises(ValueError, match="depth=True"):
        LocalisingGrasper(model).run(env, obs, info)
    env.close()


def test_a_check_model_makes_the_keep_check_and_the_first_model_still_localises() -> None:
    """With check_model, the first heatmap is the localising model's (as without one), and every attempt's
    similarity is the check model's cosine of its embeddings of the outcome and the goal image, by hand."""
    model, checker = Grasp2Vec.pretrained(), Grasp2Vec.pretrained(name="diverse_64")
    env = gym.make("g2v/KukaInstanceGrasp-v0", control="pose", depth=True, n_objects=4, after_grasp="return")
    grasper = LocalisingGrasper(model, threshold=0.99, max_attempts=2, check_model=checker, keep_check="cosine")
    for seed in range(10_003, 10_013):  # the first bin where a grasp holds something (the check needs an outcome)
        start = reset_with_outcome_goals(env, seed, 1)
        assert start is not None
        obs, info, images, ids = start
        plain = LocalisingGrasper(model, threshold=None, max_attempts=1).plan(
            obs["observation"], info["scene_depth"], info["scene_calibration"],
            LocalisingGrasper(model).goal_embedding(images[0]), workspace=env.unwrapped.pose_workspace)[1]
        trial = grasper.run(env, obs, info, goal_images=np.stack(images), goal_objects=ids)
        assert np.array_equal(trial.attempts[0].heatmap, plain)
        if any(a.grasp_success for a in trial.attempts):
            break

    def unit(m: Grasp2Vec, image: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            z = m.embed_outcome(image[None]).numpy()[0].astype(np.float64)
        return z / np.linalg.norm(z)

    held = [a for a in trial.attempts if a.grasp_success]
    assert held, "no bin's grasps held anything in 10 seeds"
    for a in held:
        expected = float(unit(checker, a.outcome) @ unit(checker, images[0]))
        assert a.similarity == pytest.approx(expected, abs=1e-6)
        assert abs(float(unit(model, a.outcome) @ unit(model, images[0])) - expected) > 1e-3  # not the first's
    with pytest.raises(ValueError, match="goal_images"):
        grasper.run(env, obs, info, goal=grasper.goal_embedding(images[0]))
    env.close()


def test_the_critic_planners_hold_power_is_the_exponent_on_p_hold_by_hand() -> None:
    """The critic planner's choice is the argmax over the depth segments' candidates of P(hold) ** hold_power times
    the blob's height at the candidate's seed pixel, recomputed here from the critic and the heatmap."""
    import cv2

    from g2v_sb3.instance.grasp_critic import bin_inputs

    env = gym.make("g2v/KukaInstanceGrasp-v0", control="pose", depth=True, n_objects=6)
    start = reset_with_outcome_goals(env, 103, 1)  # a bin where the three exponents choose three candidates
    assert start is not None
    obs, info, images, _ = start
    workspace = env.unwrapped.pose_workspace
    env.close()
    model = Grasp2Vec.pretrained()
    chosen = {}
    for power in (1.0, 3.0, 12.0):
        grasper = LocalisingGrasper(model, planner="critic", hold_power=power)
        goal = grasper.goal_embedding(images[0])
        plan, heat = grasper.plan(obs["observation"], info["scene_depth"], info["scene_calibration"], goal,
                                  workspace=workspace)
        candidates, crops, scalars = bin_inputs(info["scene_depth"], info["scene_calibration"], workspace)
        weights = np.clip(heat - 0.5 * heat.max(), 0.0, None)
        hot = cv2.blur((weights / weights.max()).astype(np.float32), (3, 3))
        p = grasper.critic.probabilities(crops, scalars)
        best = candidates[int(np.argmax(p ** power * np.array([hot[c.plan.seed_pixel] for c in candidates])))].plan
        assert (plan.x, plan.y, plan.yaw) == (best.x, best.y, best.yaw), power
        chosen[power] = int(np.argmax(p ** power * np.array([hot[c.plan.seed_pixel] for c in candidates])))
        # a larger exponent never picks a candidate less likely to hold
        assert p[chosen[power]] >= max(p[chosen[q]] for q in chosen) - 1e-6
    assert len(set(chosen.values())) == 3, chosen  # the exponent moves the choice here (not a vacuous check)
    with pytest.raises(ValueError, match="hold_power=0.0: expected an exponent > 0"):
        LocalisingGrasper(model, planner="critic", hold_power=0.0)
