"""Pixels the objects get under each scene camera: the same seeded bins seen by the tray and the anchor cameras.

Writes ``benchmarks/studies/results/scene_camera.json``. Usage: ``python benchmarks/studies/scene_camera.py --bins 20``
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

if __package__ in (None, ""):  # run as `python benchmarks/studies/<name>.py`: the checkout's root on the path
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import g2v_envs  # noqa: F401  (registers the ids)
from benchmarks.common import STUDIES_RESULTS, results_path, write_results
from benchmarks.studies.flags import parent_parser
from g2v_envs.cameras import SCENE_CAMERAS

RESULTS = STUDIES_RESULTS


def object_pixels(camera: str, bins: int, n_objects: int, image_size: int) -> tuple[np.ndarray, np.ndarray]:
    """Per bin: pixels showing any object, and the bin's objects hidden from view (in the pre-grasp scene)."""
    env = gym.make("g2v/KukaBinGrasp-v0", control="pose", n_objects=n_objects, image_size=image_size,
                   scene_camera=camera)
    pixels, hidden = [], []
    for seed in range(bins):
        env.reset(seed=seed)
        info = env.step(np.zeros(3, np.float32))[4]
        mask = info["pregrasp_mask"]
        pixels.append(int((mask >= 0).sum()))
        hidden.append(len(set(info["object_ids"].tolist()) - set(np.unique(mask).tolist())))
    env.close()
    return np.array(pixels), np.array(hidden)


def main(argv: list[str] | None = None) -> dict:
    """Measure both cameras on the same bins, print and write JSON."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], parents=[parent_parser()])
    p.add_argument("--bins", type=int, default=20)
    p.add_argument("--n-objects", type=int, default=6)
    p.add_argument("--image-size", type=int, default=64)
    p.add_argument("--out", type=Path, default=None, help="the JSON (default: scene_camera.json in --results)")
    args = p.parse_args(argv)
    args.out = args.out or results_path("scene_camera", args.results)
    if args.bins < 1:
        p.error(f"--bins={args.bins}: expected at least 1")
    per = {name: object_pixels(name, args.bins, args.n_objects, args.image_size) for name in SCENE_CAMERAS}
    ratio = per["tray"][0] / np.maximum(per["anchor"][0], 1)
    result = {
        "settings": vars(args) | {"out": str(args.out), "results": str(args.results)},
        "object_pixels_mean": {k: float(v[0].mean()) for k, v in per.items()},
        "hidden_objects_total": {k: int(v[1].sum()) for k, v in per.items()},
        "tray_over_anchor_ratio": {"mean": float(ratio.mean()), "min": float(ratio.min()), "max": float(ratio.max())},
    }
    print(f"{args.bins} bins of {args.n_objects} objects at {args.image_size} px: object pixels tray "
          f"{result['object_pixels_mean']['tray']:.0f}, anchor {result['object_pixels_mean']['anchor']:.0f}; ratio "
          f"{ratio.mean():.2f} (min {ratio.min():.2f}, max {ratio.max():.2f}); hidden objects "
          f"{result['hidden_objects_total']}")
    write_results("scene_camera", result, out=args.out)
    return result


if __name__ == "__main__":
    main()
