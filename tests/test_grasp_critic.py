"""The grasp-success critic: it learns a rule from crops on a small budget, its data is remade exactly from depth,
and the shipped one picks grasps that hold where the segment planner's first choice does not."""

from __future__ import annotations

import numpy as np
import pytest

from g2v_sb3.instance.depth_grasp import CROP
from g2v_sb3.instance.grasp_critic import N_SCALARS, GraspCritic, load_critic, save_critic, train_critic


def _boxes(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Crops of one centred box each, ``w`` cells across the closing direction (columns): the rule to learn is
    that the fingers (16 cells apart when open) hold what is narrower than 10 cells.
    """
    crops = np.zeros((n, CROP, CROP), np.float32)
    widths = rng.integers(3, 18, n)
    lengths = rng.integers(4, 20, n)
    for i, (w, ln) in enumerate(zip(widths, lengths, strict=True)):
        c0, r0 = (CROP - w) // 2, (CROP - ln) // 2
        crops[i, r0:r0 + ln, c0:c0 + w] = rng.uniform(0.3, 1.0)
    scalars = np.zeros((n, N_SCALARS), np.float32)
    scalars[:, 0] = 1.0  # every one a "box" candidate: the rule is in the crop alone
    return crops, scalars, (widths < 10).astype(np.float32)


def test_the_critic_learns_a_width_rule_from_crops_alone() -> None:
    rng = np.random.default_rng(0)
    train, test = _boxes(400, rng), _boxes(200, rng)
    critic, result = train_critic(*train, val=test, epochs=15, seed=0, width=8)
    p = critic.probabilities(test[0], test[1])
    accuracy = float(np.mean((p > 0.5) == (test[2] > 0.5)))
    assert accuracy > 0.9, accuracy  # chance (always "holds") is 0.47
    assert result.val_loss[-1] < 0.5 * result.val_loss[0]
    # The mirror images of a crop are the same grasp: the probability is the same.
    assert np.allclose(critic.probabilities(np.flip(test[0], 2).copy(), test[1]), p, atol=1e-6)


def test_a_saved_critic_loads_to_the_same_probabilities_and_a_missing_one_is_named(tmp_path) -> None:
    rng = np.random.default_rng(1)
    crops, scalars, _ = _boxes(8, rng)
    critic = GraspCritic(8)
    save_critic(critic, tmp_path / "c.pt", {"note": "untrained"})
    assert np.array_equal(load_critic(tmp_path / "c.pt").probabilities(crops, scalars),
                          critic.probabilities(crops, scalars))
    with pytest.raises(FileNotFoundError, match="no grasp critic at .*missing.pt"):
        load_critic(tmp_path / "missing.pt")
    with pytest.raises(ValueError, match="lengths 8, 8, 3"):
        train_critic(crops, scalars, np.zeros(3))


def test_on_a_fixed_seen_bin_the_segment_plan_misses_and_the_shipped_critics_choice_holds() -> None:
    import gymnasium as gym

    import g2v_envs  # noqa: F401
    from g2v_sb3.instance.depth_grasp import segment_grasps
    from g2v_sb3.instance.grasp_critic import ranked_candidates

    env = gym.make("g2v/KukaBinGrasp-v0", object_split="train", n_objects=6, control="pose", depth=True)
    base = env.unwrapped
    critic = load_critic()
    try:
        held = []
        for planner in ("segments", "critic"):
            _, info = env.reset(seed=7003)  # a benchmark bin (grasp_hold.py), not a training one (20000 on)
            args = (info["scene_depth"], info["scene_calibration"], base.pose_workspace)
            if planner == "segments":
                plan = segment_grasps(*args)[0].plan
            else:
                ranked = ranked_candidates(*args, critic)
                probabilities = [p for _, p in ranked]
                assert probabilities == sorted(probabilities, reverse=True) and 0.0 < probabilities[-1] < 1.0
                plan = ranked[0][0].plan
            info = env.step(base.pose_action(plan.x, plan.y, plan.yaw))[4]
            held.append((bool(info["grasp_success"]), len(info["held_objects"])))
    finally:
        env.close()
    assert held[0] == (False, 0) and held[1][0] and held[1][1] >= 1
