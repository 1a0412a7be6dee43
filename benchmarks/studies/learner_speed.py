"""Algorithm 1's learner: gradient steps a second on one core, today's critic beside the ones the offline study
(``benchmarks/studies/goal_critic_study.py``) asks for, measured side by side in one run (interleaved repeats; the
machine's speed varies by day, so the figures are ratios to the baseline of the same run).

Configurations:

- ``baseline``: the learner as it was before this benchmark (the flat goal CNN, the heatmap concatenated to the
  scene map, contiguous memory): :class:`ConcatCritic` in :class:`~g2v_sb3.instance.algorithm1.learner.Learner`,
  contiguous.
- ``flat``: today's learner with the flat goal CNN (the rank-one heatmap term, channels-last memory).
- ``pooled``, ``pooled_32``: the batch-normalised goal CNN shaped like ``phi_o`` at 64 px goal images, or at 32 px
  (goal images resized by area first).
- ``pooled_bf16``, ``pooled_32_bf16``: those with ``LoopConfig(precision="bfloat16")`` (CPU autocast: convolutions
  and matrix products in bfloat16, weights and Adam in float32).
- ``pooled_2t``, ``pooled_bf16_2t``: on two torch threads (the refit's ``refit_threads=2``: the collectors are idle
  by then).
- ``pooled_s2``, ``pooled_s2_bf16``, ``pooled_s2_bf16_2t``: the goal CNN with its third convolution at stride 2
  (``goal_encoder="pooled_s2"``: 10.1 M multiply-adds a goal image against 18.7 M), alone and with those settings.
- ``embedding``: row 8's critic (the frozen ``phi_o(g)``: no goal CNN), for scale.

The rows since the offline study (``2u``, ``6u``...) train ``pooled`` at float32 on one thread.

The store is synthetic (random maps, images and labels of the real shapes): a step's cost does not depend on the
values. Writes ``benchmarks/studies/results/learner_speed.json``.

Usage:
    python benchmarks/studies/learner_speed.py [--steps 30] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from g2v_sb3.instance.algorithm1.config import LoopConfig
from g2v_sb3.instance.algorithm1.learner import Learner
from g2v_sb3.instance.critic import GoalGraspCritic
from g2v_sb3.reward.labels import LabelScheme

RESULTS = Path(__file__).resolve().parent / "results"
_POOLED: dict[str, Any] = {"conditioning": "image", "goal_encoder": "pooled"}
_BF16: dict[str, Any] = {"precision": "bfloat16"}
#: name -> (LoopConfig settings, the baseline's concatenating critic and contiguous memory)
CONFIGS: dict[str, tuple[dict[str, Any], bool]] = {
    "baseline": ({"conditioning": "image"}, True),
    "flat": ({"conditioning": "image"}, False),
    "pooled": (_POOLED, False),
    "pooled_32": ({**_POOLED, "goal_image_size": 32}, False),
    "pooled_bf16": ({**_POOLED, **_BF16}, False),
    "pooled_32_bf16": ({**_POOLED, "goal_image_size": 32, **_BF16}, False),
    "pooled_2t": ({**_POOLED, "refit_threads": 2}, False),
    "pooled_bf16_2t": ({**_POOLED, **_BF16, "refit_threads": 2}, False),
    "pooled_s2": ({**_POOLED, "goal_encoder": "pooled_s2"}, False),
    "pooled_s2_bf16": ({**_POOLED, "goal_encoder": "pooled_s2", **_BF16}, False),
    "pooled_s2_bf16_2t": ({**_POOLED, "goal_encoder": "pooled_s2", **_BF16, "refit_threads": 2}, False),
    "embedding": ({"conditioning": "embedding"}, False),
}


class ConcatCritic(GoalGraspCritic):
    """The critic's forward pass as it was: the heatmap concatenated to the scene map as a channel (the same
    function as :class:`GoalGraspCritic`'s, built the slower way).
    """

    def _trunk(self, feats: torch.Tensor, heat: torch.Tensor | None) -> torch.Tensor:
        return self.q.encode(feats if heat is None else torch.cat([feats, heat[:, None]], dim=1))


class SyntheticStore:
    """A store of ``n`` grasps and goals with the real shapes (what :meth:`Learner.step` reads)."""

    def __init__(self, n: int = 2000, tuples: int = 6000, seed: int = 0) -> None:
        rng = np.random.default_rng(seed)
        self._flat = (rng.random((n, 128, 16, 16)).astype(np.float16), rng.uniform(-1, 1, (n, 3)).astype(np.float32),
                      rng.integers(0, 256, (n, 64, 64, 3), dtype=np.uint8), rng.random((n, 128)).astype(np.float32),
                      rng.integers(0, n, tuples), rng.integers(0, n, tuples), rng.random(tuples).astype(np.float32))

    def flat(self) -> tuple[np.ndarray, ...]:
        """The arrays, as :meth:`TupleStore.flat` gives them."""
        return self._flat


def make_learner(name: str) -> Learner:
    """The learner of configuration ``name``."""
    settings, legacy = CONFIGS[name]
    config = LoopConfig(labels=LabelScheme(pl=True, es=True), **settings)
    learner = Learner(config, None)  # type: ignore[arg-type]  # step() never reads the grasp2vec model
    if legacy:
        torch.manual_seed(config.seed)
        learner.memory_format = torch.contiguous_format
        learner.critic = ConcatCritic(conditioning=config.conditioning, scene=config.scene,
                                      grid=config.image_size // 4, goal_encoder=config.goal_encoder)
        learner.optimizer = torch.optim.Adam(learner.critic.parameters(), lr=config.lr)
    return learner


def measure(steps: int, repeats: int, names: list[str]) -> dict[str, Any]:
    """Updates a second of each configuration (the median over ``repeats`` interleaved runs of ``steps``)."""
    torch.set_num_threads(1)
    store = SyntheticStore()
    learners = {n: make_learner(n) for n in names}
    for learner in learners.values():
        torch.set_num_threads(learner.config.refit_threads)
        for _ in range(3):  # warm-up
            learner.step(store)  # type: ignore[arg-type]
        torch.set_num_threads(1)
    rates: dict[str, list[float]] = {n: [] for n in names}
    for _ in range(repeats):
        for n, learner in learners.items():
            torch.set_num_threads(learner.config.refit_threads)  # the threads the refit would train on
            t0 = time.perf_counter()
            for _ in range(steps):
                learner.step(store)  # type: ignore[arg-type]
            rates[n].append(steps / (time.perf_counter() - t0))
            torch.set_num_threads(1)
    base = float(np.median(rates["baseline"])) if "baseline" in rates else None
    out: dict[str, Any] = {}
    for n in names:
        med = float(np.median(rates[n]))
        out[n] = {"updates_per_s": med, "runs": rates[n], "vs_baseline": None if base is None else med / base,
                  "parameters": sum(p.numel() for p in learners[n].critic.parameters()),
                  "goal_encoder": learners[n].config.goal_encoder,
                  "precision": learners[n].config.precision, "threads": learners[n].config.refit_threads,
                  "goal_image_size": learners[n].config.goal_image_size}
    return out


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Measure, print and write the figures."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=30, help="gradient steps a timed run")
    p.add_argument("--repeats", type=int, default=3, help="interleaved runs a configuration")
    p.add_argument("--configs", nargs="+", default=list(CONFIGS), choices=list(CONFIGS))
    p.add_argument("--out", default=str(RESULTS / "learner_speed.json"))
    args = p.parse_args(argv)
    rates = measure(args.steps, args.repeats, args.configs)
    result = {"batch_size": 64, "steps": args.steps, "repeats": args.repeats,
              "machine": platform.processor() or platform.machine(), "torch": torch.__version__,
              "date": time.strftime("%Y-%m-%d"), "configs": rates}
    for n, r in rates.items():
        ratio = "" if r["vs_baseline"] is None else f" ({r['vs_baseline']:.2f}x the baseline)"
        print(f"{n:>14}: {r['updates_per_s']:.1f} updates/s{ratio}")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=1))
    return result


if __name__ == "__main__":
    main()
