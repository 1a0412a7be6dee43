"""A grasp critic trained under today's physics on the instance env's bins: is its P(hold) calibrated, and does it
hold more often where it ranks first?

The shipped grasp critic (``grasp_critic_64``) was trained on bins of 6 under the reference physics; on Table 2's
bins (5 objects, ``physics="fast"``) it predicts 96 % in its top decile where 86 % hold. This study trains
:class:`~g2v_sb3.instance.grasp_critic.GraspCritic` on candidate tables of those bins
(``benchmarks/studies/candidate_outcomes.py``: every candidate tried, worker 8's bins), keeps the last tenth of the
training bins to fit a temperature (folded into the last layer: the same network, calibrated), and measures both
critics on held-out bins (worker 7's, the choice rules' tuning bins): calibration by decile, the held rate of each
bin's first-ranked candidate, and the ROC AUC.

Usage:
    python benchmarks/studies/grasp_critic_fast.py [--train DIR] [--held-out DIR] [--save g2v_sb3/weights/...]

Writes ``benchmarks/studies/results/grasp_critic_fast.json``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from benchmarks import common  # noqa: E402
from benchmarks.studies import flags  # noqa: E402
from benchmarks.studies.candidate_outcomes import DATA, folder, load_tables  # noqa: E402


def arrays(tables: list[dict[str, np.ndarray]]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(crops, scalars, held, bin index)`` of every candidate of the tables, the candidates made again from each
    bin's depth image and checked against the ones tried (:func:`~g2v_sb3.instance.grasp_critic.training_arrays`).
    """
    from g2v_sb3.instance.grasp_critic import training_arrays

    data = {"depth": np.stack([t["depth"] for t in tables]), "bin_seed": np.array([t["bin_seed"] for t in tables]),
            "intrinsics": np.stack([t["intrinsics"] for t in tables]),
            "camera_from_world": np.stack([t["camera_from_world"] for t in tables]),
            "workspace": tables[0]["workspace"],
            "bin": np.concatenate([np.full(len(t["plan"]), b) for b, t in enumerate(tables)]),
            "plan": np.concatenate([t["plan"] for t in tables]),
            "held": np.concatenate([t["grasp_success"] for t in tables])}
    crops, scalars, held = training_arrays(data)
    return crops, scalars, held, data["bin"]


def temperature(critic: Any, crops: np.ndarray, scalars: np.ndarray, held: np.ndarray) -> float:
    """The temperature ``T`` that minimises the log loss of ``sigmoid(logit / T)`` on these candidates (a grid)."""
    p = np.clip(critic.probabilities(crops, scalars), 1e-6, 1 - 1e-6)
    logit = np.log(p / (1 - p))
    grid = np.linspace(0.5, 3.0, 251)
    losses = [-np.mean(held * np.log(_sig(logit / t)) + (1 - held) * np.log(1 - _sig(logit / t))) for t in grid]
    return float(grid[int(np.argmin(losses))])


def _sig(x: np.ndarray) -> np.ndarray:
    return np.clip(1 / (1 + np.exp(-x)), 1e-9, 1 - 1e-9)


def fold_temperature(critic: Any, t: float) -> None:
    """Divide the critic's last layer by ``t``: its logits become ``logit / t`` (the mirrored average is linear)."""
    import torch

    last = critic.head[-1]
    with torch.no_grad():
        last.weight /= t
        last.bias /= t


def measure(critic: Any, crops: np.ndarray, scalars: np.ndarray, held: np.ndarray, bins: np.ndarray
            ) -> dict[str, Any]:
    """Calibration by decile (max gap), first-ranked candidate's held rate and P, log loss, ROC AUC."""
    p = critic.probabilities(crops, scalars).astype(np.float64)
    edges = np.quantile(p, np.linspace(0, 1, 11))
    deciles = []
    for d in range(10):
        inside = (p >= edges[d]) & ((p < edges[d + 1]) if d < 9 else (p <= edges[d + 1]))
        deciles.append({"predicted": float(p[inside].mean()), "held": float(held[inside].mean()),
                        "n": int(inside.sum())})
    firsts = [np.flatnonzero(bins == b)[np.argmax(p[bins == b])] for b in np.unique(bins)]
    pc = np.clip(p, 1e-6, 1 - 1e-6)
    return {"deciles": deciles, "max_gap": max(abs(d["predicted"] - d["held"]) for d in deciles),
            "first_held": float(held[firsts].mean()), "first_predicted": float(p[firsts].mean()),
            "log_loss": float(-np.mean(held * np.log(pc) + (1 - held) * np.log(1 - pc))),
            "roc_auc": common.roc_auc(p, held.astype(bool)), "n": len(p), "bins": len(firsts)}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Train, calibrate, measure, print, write (and save with ``--save``)."""
    from g2v_sb3.instance.grasp_critic import load_critic, save_critic, train_critic

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], parents=[flags.parent_parser()])
    p.add_argument("--train", type=Path, default=folder("train", 8, DATA), help="training tables")
    p.add_argument("--held-out", type=Path, default=folder("train", 7, DATA), help="held-out tables")
    p.add_argument("--epochs", type=int, default=30)
    p.add_argument("--width", type=int, default=16)
    p.add_argument("--save", type=Path, default=None, help="save the calibrated critic here")
    p.add_argument("--out", type=Path, default=None, help="the JSON (default: grasp_critic_fast.json in --results)")
    args = p.parse_args(argv)
    train_tables, held_tables = load_tables(args.train), load_tables(args.held_out)
    if len(train_tables) < 10 or not held_tables:
        p.error(f"--train {args.train} ({len(train_tables)} bins), --held-out {args.held_out} ({len(held_tables)}): "
                "expected at least 10 training bins and some held-out ones (candidate_outcomes.py)")
    t0 = time.perf_counter()
    crops, scalars, held, bins = arrays(train_tables)
    cut = int(0.9 * len(train_tables))  # the last tenth of the bins fits the temperature
    fit, cal = bins < cut, bins >= cut
    critic, result = train_critic(crops[fit], scalars[fit], held[fit], epochs=args.epochs, width=args.width,
                                  val=(crops[cal], scalars[cal], held[cal]))
    t = temperature(critic, crops[cal], scalars[cal], held[cal])
    fold_temperature(critic, t)
    test = arrays(held_tables)
    out: dict[str, Any] = {"train": args.train.as_posix(), "held_out": args.held_out.as_posix(),
                           "train_bins": cut, "calibration_bins": len(train_tables) - cut,
                           "train_grasps": int(fit.sum()), "held_rate": float(held.mean()), "epochs": args.epochs,
                           "width": args.width, "temperature": t, "val_loss": result.val_loss,
                           "new": measure(critic, *test), "shipped": measure(load_critic(), *test),
                           "train_s": time.perf_counter() - t0}
    for name in ("shipped", "new"):
        m = out[name]
        print(f"{name}: first-ranked holds {100 * m['first_held']:.1f} % (predicted {100 * m['first_predicted']:.1f}),"
              f" log loss {m['log_loss']:.3f}, AUC {m['roc_auc']:.3f}, worst decile gap {100 * m['max_gap']:.1f}")
    print(f"temperature {t:.2f}; {int(fit.sum())} training grasps of {cut} bins")
    if args.save is not None:
        save_critic(critic, args.save, {"bins": cut, "grasps": int(fit.sum()), "tables": args.train.as_posix(),
                                        "temperature": t, "epochs": args.epochs, "physics": "fast", "n_objects": 5,
                                        "env": "g2v/KukaInstanceGrasp-v0"})
    common.write_results("grasp_critic_fast", out, args.results, out=args.out)
    return out


if __name__ == "__main__":
    main()
