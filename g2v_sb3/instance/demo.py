"""The main job's instance-grasping part: fetch a commanded object from fresh bins of novel objects with the shipped
grasp2vec model and no policy training (:class:`~g2v_sb3.instance.localise.LocalisingGrasper`, its best measured
configuration: the critic planner and the keep check on the outcome's colours and the goal leaving the bin).

For each trial a bin of six novel objects is dropped; the scripted grasper lifts one of them and drops it back,
and that outcome image is the goal (as in the paper's real-robot experiment). Writes ``instance_grasping.png``
(a row a trial: the goal; per attempt the heatmap over the scene with the chosen grasp, and the outcome with its
keep check's evidence, kept or dropped; the result), ``instance_grasping.gif`` (one trial as it ran) and
``instance_grasping.json`` (``python -m g2v_sb3.instance.demo --out out``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import cv2
import gymnasium as gym
import numpy as np
import torch

import g2v_envs  # noqa: F401  (registers the ids)
from g2v_envs.scripted import reset_with_outcome_goals
from g2v_sb3.instance.localise import Attempt, LocalisingGrasper, Trial
from g2v_sb3.representation.embedding import Grasp2Vec

TILE = 192
GREEN, RED, GREY = (40, 170, 40), (200, 40, 40), (110, 110, 110)


class FrameRecorder(gym.Wrapper):
    """Keeps the frames of every step (the scene camera, arm included): one list per step in :attr:`steps`."""

    def __init__(self, env: gym.Env, size: int = TILE) -> None:
        super().__init__(env)
        self.size = size
        self.steps: list[list[np.ndarray]] = []

    def step(self, action: Any) -> Any:
        """Step the env, recording."""
        with self.env.unwrapped.recording(size=self.size) as frames:  # type: ignore[attr-defined]
            result = self.env.step(action)
        self.steps.append(frames)
        return result


def _tile(image: np.ndarray, size: int = TILE) -> np.ndarray:
    return cv2.resize(np.ascontiguousarray(image), (size, size), interpolation=cv2.INTER_NEAREST)


def _text(img: np.ndarray, lines: list[str], colour: tuple[int, int, int] = (0, 0, 0), top: int = 16) -> np.ndarray:
    """Lines of text on white bands (readable over any picture)."""
    img = img.copy()
    for k, line in enumerate(lines):
        y = top + 16 * k
        (w, h), _ = cv2.getTextSize(line, cv2.FONT_HERSHEY_SIMPLEX, 0.45, 1)
        cv2.rectangle(img, (2, y - h - 3), (8 + w, y + 4), (255, 255, 255), -1)
        cv2.putText(img, line, (5, y), cv2.FONT_HERSHEY_SIMPLEX, 0.45, colour, 1, cv2.LINE_AA)
    return img


def heatmap_tile(a: Attempt, size: int = TILE) -> np.ndarray:
    """The scene with the goal's heatmap over it, the heatmap's peak (+) and the grasp: centre (dot) and the
    line the fingers close along.
    """
    heat = a.heatmap - a.heatmap.min()
    heat = (255 * heat / max(float(heat.max()), 1e-8)).astype(np.uint8)
    colour = cv2.applyColorMap(_tile(heat, size), cv2.COLORMAP_JET)[:, :, ::-1]
    img = (0.55 * _tile(a.scene, size) + 0.45 * colour).astype(np.uint8)
    scale = size / a.scene.shape[0]
    z = float(a.plan.seed_point[2])
    d = np.array([np.cos(-a.plan.yaw), np.sin(-a.plan.yaw)])
    ends = np.array([[a.plan.x, a.plan.y, z], [*(np.array([a.plan.x, a.plan.y]) + 0.03 * d), z],
                     [*(np.array([a.plan.x, a.plan.y]) - 0.03 * d), z]])
    px = a.calibration.points_to_pixels(ends) * scale  # (row, col)
    pts = [(int(round(c)), int(round(r))) for r, c in px]
    cv2.line(img, pts[1], pts[2], (255, 255, 255), 3, cv2.LINE_AA)
    cv2.line(img, pts[1], pts[2], (0, 0, 0), 1, cv2.LINE_AA)
    cv2.circle(img, pts[0], 5, (255, 255, 255), -1, cv2.LINE_AA)
    r, c = (np.array(a.plan.seed_pixel) + 0.5) * scale
    cv2.drawMarker(img, (int(c), int(r)), (255, 0, 255), cv2.MARKER_CROSS, 14, 2)
    return img


def outcome_tile(a: Attempt, trial: Trial, size: int = TILE) -> np.ndarray:
    """The outcome image, the keep check's evidence (colour overlap, share of the goal's peak gone) and the
    decision.
    """
    img = _tile(a.outcome, size)
    if not a.grasp_success:
        return _text(img, ["held nothing", "-> retry"], GREY)
    right = bool(set(a.held_objects) & set(trial.goal_objects))
    truth = "the goal" if right else "another object"
    evidence = f"col {a.colour:.2f} gone {a.gone:.2f}"
    if a.kept:
        return _text(img, [evidence, "kept", f"({truth})"], GREEN if right else RED)
    return _text(img, [evidence, "dropped back", f"({truth})"], GREY)


def result_tile(trial: Trial, size: int = TILE) -> np.ndarray:
    """The trial's result in words."""
    img = np.full((size, size, 3), 255, np.uint8)
    if trial.success:
        return _text(img, ["SUCCESS", f"goal fetched in {trial.n_attempts}", "attempt(s)"], GREEN, top=80)
    if trial.wrong_kept:
        return _text(img, ["FAILURE", "kept a wrong object"], RED, top=80)
    return _text(img, ["FAILURE", f"no keeper in {trial.n_attempts}", "attempts"], RED, top=80)


def trial_row(goal: np.ndarray, trial: Trial, n_columns: int) -> np.ndarray:
    """One row of the picture: goal, (heatmap, outcome) per attempt, blank padding, result."""
    tiles = [_text(_tile(goal), ["goal"])]
    for k, a in enumerate(trial.attempts):
        tiles += [_text(heatmap_tile(a), [f"attempt {k + 1}"]), outcome_tile(a, trial)]
    tiles += [np.full((TILE, TILE, 3), 255, np.uint8)] * (n_columns - len(tiles) - 1) + [result_tile(trial)]
    gap = np.full((TILE, 4, 3), 255, np.uint8)
    return np.concatenate([x for t in tiles for x in (t, gap)][:-1], axis=1)


def save_picture(path: Path, rows: list[tuple[np.ndarray, Trial]]) -> Path:
    """Every trial as a row, under a one-line legend."""
    n_columns = 2 + 2 * max(t.n_attempts for _, t in rows)
    body = [trial_row(goal, trial, n_columns) for goal, trial in rows]
    width = body[0].shape[1]
    lines = ["Instance grasping by localisation: shipped 64 px grasp2vec, novel objects, no RL.",
             "Heatmap of the goal over the scene (+: its peak; dot and line: the grasp centre and the fingers'",
             "closing line, chosen by the grasp critic), then the outcome: kept if its colours match the goal's",
             "and the goal's peak left the bin (col, gone), else dropped back; at most 5 grasps."]
    legend = _text(np.full((12 + 16 * len(lines), width, 3), 255, np.uint8), lines)
    gap = np.full((6, width, 3), 255, np.uint8)
    picture = np.concatenate([legend] + [x for row in body for x in (gap, row)], axis=0)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), picture[:, :, ::-1])
    return path


def save_animation(path: Path, goal: np.ndarray, trial: Trial, steps: list[list[np.ndarray]]) -> Path:
    """A GIF of one trial: the goal, the arm at work, and the current attempt's heatmap, then its outcome."""
    from PIL import Image  # noqa: PLC0415 - only the demo writes GIFs (Pillow comes with the sb3 extra)

    goal_tile = _text(_tile(goal), ["goal"])
    frames = []
    for k, (a, live) in enumerate(zip(trial.attempts, steps, strict=True)):
        side = _text(heatmap_tile(a), [f"attempt {k + 1}: heatmap"])
        for f in live:
            frames.append(np.concatenate([goal_tile, _text(_tile(f), ["scene camera"]), side], axis=1))
        out = outcome_tile(a, trial)
        frames += [np.concatenate([goal_tile, _text(_tile(live[-1]), ["scene camera"]), out], axis=1)] * 12
    frames += [np.concatenate([goal_tile, _tile(steps[-1][-1]), result_tile(trial)], axis=1)] * 15
    images = [Image.fromarray(f) for f in frames]
    path.parent.mkdir(parents=True, exist_ok=True)
    images[0].save(path, save_all=True, append_images=images[1:], duration=90, loop=0, optimize=True)
    return path


def _trial(env: gym.Env, grasper: LocalisingGrasper, seed: int) -> tuple[np.ndarray, Trial] | None:
    start = reset_with_outcome_goals(env, seed)
    if start is None:
        return None
    obs, info, images, ids = start
    return images[0], grasper.run(env, obs, info, goal_objects=ids)


def run(out: Path, n_trials: int, seed: int) -> dict[str, Any]:
    """Run ``n_trials`` trials on novel objects; write the picture, the animation and the figures."""
    torch.set_num_threads(1)
    grasper = LocalisingGrasper(Grasp2Vec.pretrained(), planner="critic")
    env = gym.make("g2v/KukaInstanceGrasp-v0", object_split="test", control="pose", depth=True, n_objects=6)
    rows: list[tuple[np.ndarray, Trial]] = []
    seeds: list[int] = []
    s = seed
    while len(rows) < n_trials:
        result = _trial(env, grasper, s)
        if result is not None:
            rows.append(result)
            seeds.append(s)
        s += 1
    save_picture(out / "instance_grasping.png", rows)
    # The animation replays the first trial that needed a retry and succeeded (the world is deterministic: the
    # same seed runs the same trial), else the first one.
    pick = next((k for k, (_, t) in enumerate(rows) if t.success and t.n_attempts > 1), 0)
    recorder = FrameRecorder(env)
    replay = _trial(recorder, grasper, seeds[pick])
    assert replay is not None  # noqa: S101 - the same seed found a goal before
    steps = recorder.steps[-replay[1].n_attempts:]  # the last steps are the trial's (the first made the goal)
    save_animation(out / "instance_grasping.gif", replay[0], replay[1], steps)
    env.close()
    figures = {"n_trials": len(rows), "success": float(np.mean([t.success for _, t in rows])),
               "wrong_kept": float(np.mean([t.wrong_kept for _, t in rows])),
               "attempts": float(np.mean([t.n_attempts for _, t in rows])), "seeds": seeds,
               "animated_trial_seed": seeds[pick], "replay_identical": replay[1].success == rows[pick][1].success
               and replay[1].n_attempts == rows[pick][1].n_attempts}
    (out / "instance_grasping.json").write_text(json.dumps(figures, indent=1))
    return figures


def cli(argv: list[str] | None = None) -> None:
    """``python -m g2v_sb3.instance.demo [--out out] [--trials 5] [--seed 7]``."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default="out")
    p.add_argument("--trials", type=int, default=5)
    p.add_argument("--seed", type=int, default=7)
    a = p.parse_args(argv)
    if a.trials < 1:
        p.error(f"--trials={a.trials}: expected an integer >= 1")
    out = Path(a.out)
    f = run(out, a.trials, a.seed)
    print(f"instance grasping by localisation on {f['n_trials']} bins of novel objects: success {f['success']:.2f}, "
          f"wrong object kept {f['wrong_kept']:.2f}, {f['attempts']:.1f} grasps a trial -> "
          f"{out / 'instance_grasping.png'}, {out / 'instance_grasping.gif'}")


if __name__ == "__main__":
    cli()
