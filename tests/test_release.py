"""What release 1.0.0 promises a user: the defaults are the measured configurations, the wheel ships the defaults
and the paper-faithful weights (named as registered), the others still load from a checkout or say where they
went, and the two headline examples run."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import cv2
import gymnasium as gym
import numpy as np
import pytest

import g2v_envs  # noqa: F401
from g2v_sb3 import Grasp2Vec, InstanceGraspPolicy, LocalisingGrasper
from g2v_sb3 import weights as registry
from g2v_sb3.instance.algorithm1 import LoopConfig
from g2v_sb3.instance.shipped import PRETRAINED_POLICIES
from g2v_sb3.reward.labels import LabelScheme

ROOT = Path(__file__).resolve().parents[1]


def test_the_package_ships_the_defaults_and_the_paper_faithful_weights_named_as_registered() -> None:
    files = sorted(p.name for p in registry.PACKAGE_DIR.glob("*.pt"))
    assert files == sorted(f"{name}.pt" for name in registry.PACKAGED)
    assert sum(p.stat().st_size for p in registry.PACKAGE_DIR.glob("*.pt")) <= 8 * 2**20
    assert Grasp2Vec.pretrained().pretrained_name == "mixloc32k_64"
    assert InstanceGraspPolicy.pretrained().meta["pretrained"] == "blob_hold"
    assert {weights for weights, _ in PRETRAINED_POLICIES.values()} <= {*registry.PACKAGED, *registry.ARCHIVED}
    for name in registry.ARCHIVED:  # a checkout holds every archived file
        assert registry.weight_path(name).is_file(), name
    with pytest.raises(ValueError, match="weights 'nope': expected one of the packaged"):
        registry.weight_path("nope")


def test_archived_weights_say_where_they_went_outside_a_checkout(monkeypatch: pytest.MonkeyPatch,
                                                                  tmp_path: Path) -> None:
    from g2v_sb3.representation import embedding

    monkeypatch.setattr(registry, "ARCHIVE_DIR", tmp_path / "no-checkout")
    monkeypatch.setitem(embedding.PRETRAINED_NAMES, "diverse_64", registry.weight_path("diverse_64"))
    for call in (lambda: Grasp2Vec.pretrained(name="diverse_64"), lambda: InstanceGraspPolicy.pretrained("raw_10k")):
        with pytest.raises(registry.ArchivedWeightsError, match=r"left the package in grasp2vec-gym 1\.0\.0.*"
                                                                 r"archive/weights/.*pip install -e \."):
            call()
    assert Grasp2Vec.pretrained().pretrained_name == "mixloc32k_64"  # the packaged ones are unaffected


def test_localising_graspers_default_planner_is_the_critic() -> None:
    grasper = LocalisingGrasper(Grasp2Vec.pretrained())
    assert grasper.planner == "critic" and grasper.critic is not None and grasper.threshold == 0.7
    assert grasper.keep_check == "colour_gone"  # since 1.2.0 ("cosine" before)
    assert LocalisingGrasper(Grasp2Vec.pretrained(), planner="depth").critic is None  # the old default, by name


def test_a_plan_turns_the_depth_image_into_points_once(monkeypatch: pytest.MonkeyPatch) -> None:
    from g2v_envs.cameras import CameraCalibration

    env = gym.make("g2v/KukaInstanceGrasp-v0", control="pose", depth=True)
    obs, info = env.reset(seed=3)
    grasper = LocalisingGrasper(Grasp2Vec.pretrained())
    goal = grasper.goal_embedding(obs["desired_goal"])
    args = (obs["observation"], info["scene_depth"], info["scene_calibration"], goal)
    before = grasper.plan(*args, workspace=env.unwrapped.pose_workspace)[0]
    calls = []
    original = CameraCalibration.depth_to_points

    def counted(self: CameraCalibration, depth: np.ndarray) -> np.ndarray:
        calls.append(1)
        return original(self, depth)

    monkeypatch.setattr(CameraCalibration, "depth_to_points", counted)
    for planner in ("critic", "depth"):
        calls.clear()
        grasper.planner = planner
        plan = grasper.plan(*args, workspace=env.unwrapped.pose_workspace)[0]
        assert len(calls) == 1, (planner, len(calls))
        if planner == "critic":
            assert (plan.x, plan.y, plan.yaw) == (before.x, before.y, before.yaw)  # the count changed nothing
    env.close()


@pytest.mark.parametrize("key", ["1u", "2u", "3u", "4u", "5u", "6u", "7u", "8u"])
def test_the_10k_recipe_is_the_headline_tables(key: str) -> None:
    """``LoopConfig.recipe("10k", ...)`` is each row of the headline Table 2 (``--preset cpu10k``), given the
    row's conditioning, labels and what the row itself names (its ES model, composite goals)."""
    from benchmarks.ablation import preset_config
    from benchmarks.ablation_rows import row

    r = row(key)
    table = preset_config("cpu10k", key)
    mine = LoopConfig.recipe("10k", conditioning=r.conditioning, labels=r.labels, name=table.name,
                             es_model=r.es_model, composite=r.composite, scene=r.scene)
    assert mine == table


def test_the_10k_recipe_refuses_what_it_does_not_know() -> None:
    with pytest.raises(ValueError, match="recipe 'big': expected one of"):
        LoopConfig.recipe("big")
    default = LoopConfig.recipe("10k")
    assert default.conditioning == "embedding" and default.labels == LabelScheme(pl=True, es=True)
    assert LoopConfig.recipe("10k", conditioning="none").labels.goal_free


def _run(*args: str) -> str:
    out = subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout


def test_the_localisation_example_fetches_and_draws(tmp_path: Path) -> None:
    png = tmp_path / "loc.png"
    stdout = _run("examples/localise_instance.py", "--trials", "2", "--split", "train", "--n-objects", "3",
                  "--out", str(png))
    assert "2 trials (train): goal fetched" in stdout
    image = cv2.imread(str(png))
    assert image is not None and image.shape == (256, 768, 3)


def test_the_shipped_policy_example_grasps() -> None:
    stdout = _run("examples/shipped_policy.py", "--trials", "2", "--split", "train", "--n-objects", "3")
    assert "2 trials (train), policy blob_hold: goal object lifted" in stdout
