"""Can a QT-Opt critic learn grasp success from the scene image, with the data a CPU run collects?

Offline, with no exploration in the way: random pose-control grasps on ``g2v/KukaBinGrasp-v0`` (a fresh bin each),
then critics trained as classifiers of success (binary cross-entropy, Adam, batch 32) on 80 % of the grasps and
scored on the other 20 % (held-out bins) by ROC AUC. The critics:

- ``own-dense``: the critic's own image tower and QT-Opt's dense head (``QTOpt``'s default);
- ``blind-dense``: the same with the image blanked: what the action alone predicts (objects lie mostly mid-tray);
- ``own-spatial``: own tower, ``action_readout="spatial"``;
- ``g2v-dense`` / ``g2v-spatial``: the shipped grasp2vec scene tower's frozen ``phi_spatial`` as the scene input.

Each critic is then run greedily (CEM, QT-Opt's defaults) on the same evaluation bins, next to random actions.

Usage: ``python benchmarks/studies/pose_critic_offline.py --grasps 4000 --steps 3000 --eval-episodes 100``
(collection ~12 min per 2,000 grasps and core; the grasps are cached in ``--cache``).
Writes ``benchmarks/studies/results/pose_critic_offline.json``.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import platform
import sys
import time
from functools import partial
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn

if __package__ in (None, ""):  # run as `python benchmarks/studies/<name>.py`: the checkout's root on the path
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import g2v_envs  # noqa: F401  (registers the ids)
from benchmarks.common import STUDIES_RESULTS, results_path, roc_auc, write_results
from benchmarks.studies.flags import parent_parser
from g2v_sb3 import Grasp2Vec
from g2v_sb3.qtopt.cem import cem_maximize
from g2v_sb3.qtopt.networks import QNetwork

RESULTS = STUDIES_RESULTS
#: The ``g2v-*`` critics' frozen towers: those of the committed results (the default embedding then).
EMBEDDING = "paper44_64"
CRITICS = ("own-dense", "blind-dense", "own-spatial", "g2v-dense", "g2v-spatial")
EVAL_SEED = 10_000


def collect(job: tuple[int, int, Path]) -> Path:
    """``n`` random pose grasps, one fresh bin each, from env seed ``seed``, saved to ``path`` (npz)."""
    seed, n, path = job
    env = gym.make("g2v/KukaBinGrasp-v0", control="pose")
    env.action_space.seed(seed)
    obs, _ = env.reset(seed=seed)
    scenes, actions, rewards = [], [], []
    for _ in range(n):
        action = env.action_space.sample()
        _, reward, *_ = env.step(action)
        scenes.append(obs)
        actions.append(action)
        rewards.append(reward)
        obs, _ = env.reset()
    env.close()
    np.savez_compressed(path, obs=np.array(scenes), actions=np.array(actions),
                        rewards=np.array(rewards, np.float32))
    return path


def load_grasps(cache: Path, grasps: int, workers: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The cached grasps (collected first where missing): seeds 1..workers, ``grasps // workers`` each."""
    cache.mkdir(parents=True, exist_ok=True)
    per = grasps // workers
    jobs = [(seed, per, cache / f"rand_{seed}.npz") for seed in range(1, workers + 1)]
    todo = [j for j in jobs if not j[2].exists() or len(np.load(j[2])["rewards"]) != per]
    if todo:
        with mp.get_context("spawn").Pool(min(workers, len(todo))) as pool:
            pool.map(collect, todo)
    data = [np.load(j[2]) for j in jobs]
    return (np.concatenate([d["obs"] for d in data]), np.concatenate([d["actions"] for d in data]),
            np.concatenate([d["rewards"] for d in data]).astype(np.float32))


def greedy_success(net: QNetwork, encoder: Grasp2Vec | None, blind: bool, episodes: int) -> tuple[float, list[float]]:
    """Success of CEM-greedy grasps on the evaluation bins, and the greedy action's std across bins."""
    env = gym.make("g2v/KukaBinGrasp-v0", control="pose")
    obs, _ = env.reset(seed=EVAL_SEED)
    generator = torch.Generator().manual_seed(0)
    wins, actions = 0.0, []
    for _ in range(episodes):
        x = torch.from_numpy(obs).permute(2, 0, 1)[None].float() / 255
        with torch.no_grad():
            if encoder is not None:
                x = encoder.scene_spatial(x).float().contiguous()
            if blind:
                x = torch.zeros_like(x)
            best = cem_maximize(partial(net.head, net.encode(x)), 1, -torch.ones(3), torch.ones(3), generator)
        action = best.action[0].numpy()
        actions.append(action)
        wins += float(env.step(action)[1])
        obs, _ = env.reset()
    env.close()
    return wins / episodes, np.array(actions).std(0).round(3).tolist()


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Collect (or load), train each critic, score, print and write JSON."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], parents=[parent_parser()])
    p.add_argument("--grasps", type=int, default=4000)
    p.add_argument("--workers", type=int, default=2, help="collection processes")
    p.add_argument("--steps", type=int, default=3000, help="gradient steps per critic")
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--eval-episodes", type=int, default=100)
    p.add_argument("--critics", default=",".join(CRITICS), help=f"comma-separated, of {', '.join(CRITICS)}")
    p.add_argument("--cache", type=Path, default=Path("out/pose_grasps"))
    p.add_argument("--out", type=Path, default=None, help="the JSON (default: pose_critic_offline.json in --results)")
    args = p.parse_args(argv)
    args.out = args.out or results_path("pose_critic_offline", args.results)
    critics = [c for c in args.critics.split(",") if c]
    bad = [c for c in critics if c not in CRITICS]
    if bad or args.grasps < 50 * args.workers or args.steps < 5:
        p.error(f"--critics={args.critics!r} (unknown: {bad}), --grasps={args.grasps}, --steps={args.steps}: "
                f"expected critics of {CRITICS}, at least 50 grasps per worker and 5 steps")
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    obs, actions, rewards = load_grasps(args.cache, args.grasps, args.workers)
    n = len(rewards)
    order = np.random.default_rng(0).permutation(n)
    val, train = order[: n // 5], order[n // 5:]
    images = torch.from_numpy(obs).permute(0, 3, 1, 2).float() / 255
    acts, labels = torch.from_numpy(actions.astype(np.float32)), torch.from_numpy(rewards)
    encoder, feats = None, None
    if any(c.startswith("g2v") for c in critics):
        encoder = Grasp2Vec.pretrained(name=EMBEDDING).eval()
        with torch.no_grad():
            feats = torch.cat([encoder.scene_spatial(images[i:i + 256]).float().contiguous()
                               for i in range(0, n, 256)])
    random_rate = float(np.mean(rewards))
    result: dict[str, Any] = {
        "settings": vars(args) | {"cache": str(args.cache), "out": str(args.out), "results": str(args.results)},
        "grasps": n, "train_grasps": len(train), "val_grasps": len(val), "random_success_in_data": random_rate,
        "critics": {},
    }
    for name in critics:
        torch.manual_seed(0)
        rng = np.random.default_rng(0)  # the same batches for every critic
        source, readout = name.split("-")
        x = feats if source == "g2v" else images
        assert x is not None  # noqa: S101 - computed above for g2v critics
        if source == "blind":
            x = torch.zeros_like(x)
        net = QNetwork(tuple(x.shape[1:]), 3, action_readout=readout, feature_input=source == "g2v")  # type: ignore[arg-type]
        opt = torch.optim.Adam(net.parameters(), lr=args.lr)
        curve, t = [], time.perf_counter()
        for step in range(1, args.steps + 1):
            b = torch.from_numpy(rng.choice(train, 32))
            loss = nn.functional.binary_cross_entropy_with_logits(net(x[b], acts[b]), labels[b])
            opt.zero_grad()
            loss.backward()
            opt.step()
            if step % max(args.steps // 5, 1) == 0 or step == args.steps:
                with torch.no_grad():
                    vb = torch.from_numpy(val)
                    logits = torch.cat([net(x[vb[i:i + 256]], acts[vb[i:i + 256]]) for i in range(0, len(vb), 256)])
                    bce = nn.functional.binary_cross_entropy_with_logits(logits, labels[vb]).item()
                curve.append({"step": step, "val_bce": round(bce, 4),
                              "val_auc": round(roc_auc(logits.numpy(), rewards[val] > 0.5), 4)})
        train_s = time.perf_counter() - t
        greedy, spread = greedy_success(net, encoder if source == "g2v" else None, source == "blind",
                                        args.eval_episodes)
        result["critics"][name] = {"curve": curve, "final_val_auc": curve[-1]["val_auc"],
                                   "greedy_success": greedy, "greedy_action_std": spread, "train_s": train_s}
        print(f"{name:12s} held-out AUC {curve[-1]['val_auc']:.3f} (best {max(c['val_auc'] for c in curve):.3f}), "
              f"greedy success {greedy:.3f} on {args.eval_episodes} bins, greedy action std {spread}", flush=True)
    env = gym.make("g2v/KukaBinGrasp-v0", control="pose")
    env.reset(seed=EVAL_SEED)
    env.action_space.seed(0)
    wins = 0.0
    for _ in range(args.eval_episodes):
        wins += float(env.step(env.action_space.sample())[1])
        env.reset()
    result["random_greedy_bins"] = wins / args.eval_episodes
    result["wall_s"] = time.perf_counter() - t0
    result["machine"] = {"platform": platform.platform(), "python": platform.python_version(),
                         "torch": torch.__version__}
    print(f"random actions on the same bins: {result['random_greedy_bins']:.3f}")
    write_results("pose_critic_offline", result, out=args.out)
    return result


if __name__ == "__main__":
    main()
