"""The main job until the embedding lands: run both envs on both object splits with the scripted grasper and write
a picture of pre-grasp scenes, post-grasp scenes, outcome images and goal images (``g2v-demo --out out/``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2
import gymnasium as gym
import numpy as np

import g2v_envs  # noqa: F401  (registers the ids)
from g2v_envs.scripted import scripted_pose_action


def _label(image: np.ndarray, text: str, scale: int) -> np.ndarray:
    big = cv2.resize(image, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    cv2.putText(big, text, (3, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (0, 0, 0), 1, cv2.LINE_AA)
    return big


def run(out: Path, n_episodes: int, image_size: int, seed: int) -> dict[str, float]:
    """Roll out scripted grasps; write ``demo.png`` and ``demo.json`` into ``out``; return success rates."""
    out.mkdir(parents=True, exist_ok=True)
    rows, rates = [], {}
    for split in ("train", "test"):
        env = gym.make("g2v/KukaInstanceGrasp-v0", object_split=split, control="pose", image_size=image_size)
        n_success = n_grasped = 0
        for episode in range(n_episodes):
            obs, _ = env.reset(seed=seed + episode)
            goal = obs["desired_goal"]
            obs, reward, _, _, info = env.step(scripted_pose_action(env))
            n_success += int(float(reward))
            n_grasped += int(info["grasp_success"])
            if episode < 4:
                scale = max(1, 128 // image_size)
                tag = "ok" if reward else ("other" if info["grasp_success"] else "miss")
                rows.append(np.hstack([
                    _label(info["pregrasp_scene"], f"{split} pre", scale),
                    _label(info["postgrasp_scene"], "post", scale),
                    _label(info["outcome_image"], f"outcome {tag}", scale),
                    _label(goal, "goal", scale),
                ]))
        env.close()
        rates[f"{split}_instance_success"] = n_success / n_episodes
        rates[f"{split}_grasp_success"] = n_grasped / n_episodes
    grid = np.vstack(rows)
    cv2.imwrite(str(out / "demo.png"), grid[:, :, ::-1])
    (out / "demo.json").write_text(json.dumps(rates, indent=2))
    return rates


def main(args: argparse.Namespace) -> None:
    """Run the demo and print where the picture went."""
    rates = run(Path(args.out), args.episodes, args.image_size, args.seed)
    print(json.dumps(rates, indent=2))
    print(f"wrote {Path(args.out) / 'demo.png'}")


def cli() -> None:
    """Console entry point ``g2v-demo``."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default="out", help="folder for demo.png and demo.json")
    parser.add_argument("--episodes", type=int, default=20, help="scripted episodes per object split")
    parser.add_argument("--image-size", type=int, default=64, help="scene and outcome image side (pixels)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if args.episodes < 1:
        parser.error(f"--episodes={args.episodes}: expected at least 1")
    main(args)


if __name__ == "__main__":
    cli()
