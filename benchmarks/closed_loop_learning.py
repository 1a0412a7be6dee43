"""Closed-loop grasping learned from RGB: the recipe of the shipped ``QTOpt.pretrained("bin-continuous")``.

Two stages, each resumable, each its study's command (their docstrings say what they do):

1. ``benchmarks/studies/closed_loop_offline.py collect``: ``--episodes`` closed-loop episodes of
   ``g2v/KukaBinGrasp-v0`` (continuous control, automatic descent, ``--image-size`` px), half by the privileged
   steering controller with 30 % random steps, into ``--data``;
2. ``benchmarks/studies/closed_loop_online.py``: QT-Opt with them in its replay buffer first, then ``--steps`` env
   steps online (epsilon 0.3 to 0.1, one update a step, one core), read every ``--eval-every`` steps on held-out and
   tuning bins; the snapshot chosen on the seen tuning bins is read on ``--final-episodes`` held-out bins a split,
   paired with the closed-loop ceiling's random and still controllers. ``--ship FILE`` writes it as a policy file.

Usage: ``g2v-bench run closed_loop_learning --preset cpu`` (~75 minutes on 2 cores: the collection on both, the
learner on one), or ``python benchmarks/closed_loop_learning.py --data out/closed_loop/g32 --out
out/closed_loop_online/prefill6k_s1`` (the folders today's figure was made in: a finished run is read, not rerun).
Writes ``closed_loop_learning.json`` (and ``.png``) into ``--results``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as `python benchmarks/<name>.py`: `benchmarks` is the checkout's, not installed
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.common import parent_parser  # noqa: E402
from benchmarks.studies import closed_loop_offline, closed_loop_online  # noqa: E402


def main(args: argparse.Namespace) -> dict[str, Any]:
    """Collect what is missing, then train (or read) the online run; returns its payload."""
    closed_loop_offline.main(["collect", "--episodes", str(args.episodes), "--image-size", str(args.image_size),
                              "--workers", str(args.workers), "--chunk", str(min(250, args.episodes)),
                              "--out", str(args.data)])
    online = ["--runs", "qtopt", "--steps", str(args.steps), "--eval-every", str(args.eval_every),
              "--prefill", str(args.data), "--prefill-episodes", str(args.episodes), "--learning-starts", "0",
              "--initial-eps", "0.3", "--final-eps", "0.1", "--seed", str(args.seed), "--out", str(args.out),
              "--results", str(Path(args.results) / "closed_loop_learning.json")]
    if args.image_size != 32:
        online += ["--image-size", str(args.image_size)]
    for flag in ("eval_episodes", "tuning_episodes", "final_episodes"):
        if getattr(args, flag) is not None:
            online += ["--" + flag.replace("_", "-"), str(getattr(args, flag))]
    if args.ship:
        online += ["--ship", str(args.ship)]
    return closed_loop_online.main(online)


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    """Command-line arguments."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], parents=[parent_parser(seed=1)])
    p.add_argument("--episodes", type=int, default=6000, help="offline episodes (the prefill)")
    p.add_argument("--steps", type=int, default=30_000, help="online env steps")
    p.add_argument("--eval-every", type=int, default=5000)
    p.add_argument("--image-size", type=int, default=32)
    p.add_argument("--workers", type=int, default=2, help="collection processes")
    p.add_argument("--eval-episodes", type=int, default=None, help="held-out bins a split a reading (default 100)")
    p.add_argument("--tuning-episodes", type=int, default=None, help="tuning bins a split a reading (default 100)")
    p.add_argument("--final-episodes", type=int, default=None, help="held-out bins a split at the end (default 300)")
    p.add_argument("--data", type=Path, default=Path("out/closed_loop_learning/episodes"))
    p.add_argument("--out", type=Path, default=Path("out/closed_loop_learning/runs"), help="checkpoints, snapshots")
    p.add_argument("--ship", type=Path, default=None, help="write the chosen snapshot there as a policy file")
    args = p.parse_args(argv)
    if args.episodes < 1 or args.steps < 1:
        p.error(f"--episodes {args.episodes} and --steps {args.steps}: expected at least 1 each")
    return args


if __name__ == "__main__":
    main(parse())
