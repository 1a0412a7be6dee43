"""The depth-only grasp planner's segments on hand-made depth images, checked against a hand computation."""

from __future__ import annotations

import numpy as np
import pytest

from g2v_envs.cameras import CameraCalibration
from g2v_sb3.instance.depth_grasp import (
    CELL,
    KINDS,
    GraspPlan,
    grasp_candidates,
    grasp_crop,
    height_map,
    segment_grasps,
    segment_objects,
)

# A camera 1 m above the floor z = 0 looking straight down, 640 px focal length: at the floor a pixel spans
# 1/640 m; at height z it spans (1 - z)/640 m. Image rows grow towards -y, columns towards +x.
K = np.array([[640.0, 0, 31.5], [0, 640.0, 31.5], [0, 0, 1]])
DOWN = np.diag([1.0, -1.0, -1.0, 1.0]) @ np.array([[1.0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, -1], [0, 0, 0, 1]])
CAL = CameraCalibration(K, DOWN, 64, 64)
WORKSPACE = (np.array([-0.045, -0.045]), np.array([0.045, 0.045]))


def _floor() -> np.ndarray:
    return np.full((64, 64), 1.0)


def _x(col: float, z: float) -> float:
    return (col - 31.5) * (1.0 - z) / 640.0


def test_one_box_is_one_segment_grasped_at_its_centre_across_its_narrow_side() -> None:
    depth = _floor()
    depth[24:40, 12:52] = 0.97  # 3 cm high, 40 px along x, 16 px along y: the fingers close along y (yaw +-pi/2)
    (seg,) = segment_grasps(depth, CAL, WORKSPACE)
    centre_x = (_x(12, 0.03) + _x(51, 0.03)) / 2  # the box's end pixels' centres
    assert seg.plan.x == pytest.approx(centre_x, abs=1e-6) and seg.plan.y == pytest.approx(0.0, abs=1e-6)
    assert abs(seg.plan.yaw) == pytest.approx(np.pi / 2, abs=1e-6)
    assert seg.n_pixels == 16 * 40 and seg.top == pytest.approx(0.03, abs=1e-6)
    assert seg.width == pytest.approx(15 * 0.97 / 640, abs=1e-6) and seg.length == pytest.approx(39 * 0.97 / 640)
    assert seg.clearance == 1.0  # nothing else in the bin


def test_two_touching_boxes_of_different_heights_are_two_segments() -> None:
    depth = _floor()
    depth[20:44, 10:30] = 0.97  # 3 cm high, columns 10-29
    depth[20:44, 30:46] = 0.98  # 2 cm high, touching it: columns 30-45
    labels, _ = segment_objects(depth, CAL, WORKSPACE)
    assert labels.max() == 2
    assert len(np.unique(labels[20:44, 10:30])) == 1 and len(np.unique(labels[20:44, 30:46])) == 1
    assert labels[30, 20] != labels[30, 40] and labels[0, 0] == 0
    tall, low = sorted(segment_grasps(depth, CAL, WORKSPACE), key=lambda s: -s.top)
    assert tall.plan.x == pytest.approx((_x(10, 0.03) + _x(29, 0.03)) / 2, abs=1e-6)
    assert low.plan.x == pytest.approx((_x(30, 0.02) + _x(45, 0.02)) / 2, abs=1e-6)
    assert tall.clearance < 0.02 and low.clearance < 0.02  # they touch: each is close to the other
    # Both are taller along y than wide along x: the fingers close along x (yaw 0).
    assert abs(tall.plan.yaw) < 1e-6 and abs(low.plan.yaw) < 1e-6
    # The larger, with the same clearance, ranks first.
    assert segment_grasps(depth, CAL, WORKSPACE)[0].label == tall.label


def test_a_thin_object_is_kept_and_grasped_across() -> None:
    depth = _floor()
    depth[31:33, 14:50] = 0.99  # a 1 cm high rod two pixels wide along x: all of it is edge
    (seg,) = segment_grasps(depth, CAL, WORKSPACE)
    assert seg.n_pixels == 2 * 36 and abs(seg.plan.yaw) == pytest.approx(np.pi / 2, abs=1e-6)
    assert seg.plan.y == pytest.approx(0.0, abs=1e-6)


def test_an_empty_bin_has_no_segments_and_bad_input_is_refused() -> None:
    assert segment_grasps(_floor(), CAL, WORKSPACE) == []
    with pytest.raises(ValueError, match=r"depth of shape \(32, 32\): expected \(64, 64\)"):
        segment_objects(np.ones((32, 32)), CAL, WORKSPACE)


def test_two_touching_boxes_of_one_height_are_one_segment_whose_halves_are_the_boxes() -> None:
    depth = _floor()
    depth[24:40, 8:28] = 0.97  # two 3 cm boxes side by side along x, 20 px each, touching: one segment
    depth[24:40, 28:48] = 0.97
    cands = grasp_candidates(depth, CAL, WORKSPACE)
    assert {c.segment.label for c in cands} == {1}
    kinds = [KINDS[c.kind] for c in cands]
    assert kinds == ["box", "box_turned", "centroid", "half", "half"]  # flat: no separate top part
    box, turned, centroid, *halves = (c.plan for c in cands)
    assert box.x == pytest.approx((_x(8, 0.03) + _x(47, 0.03)) / 2, abs=1e-6)
    assert abs(box.yaw) == pytest.approx(np.pi / 2, abs=1e-6) and abs(turned.yaw) < 1e-6
    assert centroid.x == pytest.approx(box.x, abs=1e-6)
    # The 1-D 2-means cuts between the boxes: each half's box centre is a box's centre.
    xs = sorted(h.x for h in halves)
    assert xs[0] == pytest.approx((_x(8, 0.03) + _x(27, 0.03)) / 2, abs=1e-6)
    assert xs[1] == pytest.approx((_x(28, 0.03) + _x(47, 0.03)) / 2, abs=1e-6)


def test_a_sloping_object_gets_a_grasp_of_its_top_part() -> None:
    depth = _floor()
    cols = np.arange(16, 48)
    depth[24:40, 16:48] = 1.0 - (0.01 + 0.002 * (cols - 16))  # rising 2 mm a column, 1 to 7.2 cm: no edge step
    cands = grasp_candidates(depth, CAL, WORKSPACE)
    assert {c.segment.label for c in cands} == {1}
    (top,) = [c.plan for c in cands if KINDS[c.kind] == "top"]
    (box,) = [c.plan for c in cands if KINDS[c.kind] == "box"]
    # The top part is the columns within 1.5 cm of the 7.2 cm top, 40-47 (5.8-7.2 cm): grasped at their middle.
    lo, hi = _x(40, 0.058), _x(47, 0.072)
    assert lo - 1e-6 <= top.x <= hi + 1e-6 and top.x > box.x + 0.01


def test_the_height_map_and_the_crop_in_the_gripper_frame() -> None:
    depth = _floor()
    depth[24:40, 12:52] = 0.97  # 3 cm high, long along x
    points = CAL.depth_to_points(depth)
    heights, origin = height_map(points, WORKSPACE)
    # The box's cells read 3 cm, the floor's 0, with no holes left where no pixel fell.
    ij = np.floor((np.array([0.0, 0.0]) - origin) / CELL).astype(int)
    assert heights[ij[0], ij[1]] == pytest.approx(0.03, abs=1e-6) and heights[1, 1] == pytest.approx(0.0, abs=1e-6)
    box = heights[ij[0] - 4:ij[0] + 4, ij[1] - 2:ij[1] + 2]
    assert np.all(box == pytest.approx(0.03, abs=1e-6))
    # Fingers closing along y (yaw pi/2): the crop's columns run along y, its rows along x. The box, 6 cm along x
    # (40 px of 1.5 mm) and 2.4 cm along y, covers the crop's middle 15 rows (6 cm of 4 mm cells) and ~6 columns;
    # turned by a quarter, the other way round.
    across = grasp_crop(heights, origin, GraspPlan(0.0, 0.0, np.pi / 2, (32, 32), points[32, 32], True, 1))
    along = grasp_crop(heights, origin, GraspPlan(0.0, 0.0, 0.0, (32, 32), points[32, 32], True, 1))
    assert np.all(across[5:19, 12] > 0.029) and np.all(across[:3, 12] < 0.001) and np.all(across[21:, 12] < 0.001)
    assert (across[12] > 0.015).sum() in (5, 6, 7)
    # Yaw 0: columns along +x, rows along +y; yaw pi/2: columns along -y, rows along +x.
    assert np.array_equal(along > 0.015, np.flipud(across.T) > 0.015)


def test_a_seen_bin_where_the_blob_pixel_planner_misses_and_the_segment_planner_holds() -> None:
    """Seen bin 20 of 6 objects (found by trying bins 20 onwards): the random blob pixel's grasp holds nothing,
    the best segment's holds an object. Both from the same fresh bin, the depth image alone."""
    import gymnasium as gym

    import g2v_envs  # noqa: F401
    from g2v_sb3.instance.depth_grasp import indiscriminate_plan

    env = gym.make("g2v/KukaBinGrasp-v0", object_split="train", n_objects=6, control="pose", depth=True)
    base = env.unwrapped
    try:
        held = []
        for planner in ("blob_pixel", "segments"):
            _, info = env.reset(seed=20)
            if planner == "segments":
                plan = segment_grasps(info["scene_depth"], info["scene_calibration"], base.pose_workspace)[0].plan
            else:
                plan = indiscriminate_plan(info["scene_depth"], info["scene_calibration"], np.random.default_rng(20),
                                           base.pose_workspace)
            held.append(bool(env.step(base.pose_action(plan.x, plan.y, plan.yaw))[4]["grasp_success"]))
    finally:
        env.close()
    assert held == [False, True]


def test_the_hold_benchmark_pairs_every_planner_on_the_same_bins(tmp_path) -> None:
    import json

    from benchmarks import grasp_hold

    result = grasp_hold.main(["--bins", "2", "--seed", "20", "--results", str(tmp_path)])
    saved = json.loads((tmp_path / "grasp_hold.json").read_text())
    assert saved["splits"]["train"]["rates"] == result["splits"]["train"]["rates"]
    for split in ("train", "test"):
        r = result["splits"][split]
        assert set(r["rates"]) == {"scripted", "blob_pixel", "segments", "critic"}
        for name, trials in r["trials"].items():
            assert len(trials) == 2 and r["rates"][name]["held"] == sum(trials) / 2
        for a, b in (("segments", "blob_pixel"), ("critic", "segments")):
            pair = r["paired"][f"{a} - {b}"]
            d = np.array(r["trials"][a]) - np.array(r["trials"][b])
            assert pair["n"] == 2 and pair["mean"] == d.mean()
    # seen bin 20, as in the test above: the blob pixel misses, the segment holds
    assert result["splits"]["train"]["trials"]["blob_pixel"][0] == 0.0
    assert result["splits"]["train"]["trials"]["segments"][0] == 1.0
