r"""Can QT-Opt learn closed-loop grasping from a fixed set of episodes? The offline study that decides the learner.

``collect`` runs closed-loop episodes of ``g2v/KukaBinGrasp-v0`` (``control="continuous"``, automatic descent; a
control variant by ``--variant``, as ``closed_loop_ceiling.py`` names them) on fresh seeded bins, each with one of two
behaviour policies: uniform random actions, or the privileged steering controller of :mod:`g2v_envs.steering`
aimed at a random object of the bin with a share of random steps (``--noise``): QT-Opt bootstrapped from scripted
data the same way. Episodes go into chunk files (``chunk_NNNNN.npz``, written whole and renamed into place, so a killed
run loses at most the chunk it was writing and a rerun goes on from the first missing chunk); each image is stored once
(an episode's observations, the last one its post-grasp scene), with its actions and its terminal reward.

``fit`` fits :class:`g2v_sb3.qtopt.QTOpt` critics offline on the first ``--episodes`` of them: Bellman targets through
the CEM over the target critic, clipped double Q, Polyak-averaged targets (the algorithm's own ``train``), then reads
the greedy policy (``predict(obs, deterministic=True)``) on the held-out bins of ``closed_loop_ceiling.py`` (the same
episodes its privileged controllers ran). ``--scene-encoder g2v`` reads grasp2vec's frozen ``phi_spatial`` instead of
the critic's own CNN. ``--gripper-state`` gives the critics the gripper's ``[height, closed]`` beside the image (the
envs' ``gripper_state=True``, the state QT-Opt's critic reads; every chunk stores it, and the episodes are the same
either way: reading the state does not touch the simulation). ``--n-steps`` trains on SB3's n-step returns instead
(``NStepReplayBuffer``): with n at least the episode length they are the behaviour data's Monte Carlo returns, the
targets need no CEM and an update costs a fifth as much; the greedy policy is then one step of policy improvement
over the data's. Each budget is fitted from scratch.

Usage::

    python benchmarks/studies/closed_loop_offline.py collect --episodes 10000 --out out/closed_loop/default
    python benchmarks/studies/closed_loop_offline.py fit --data out/closed_loop/default --episodes 1000 3000 10000 \\
        --steps 3000 --eval-episodes 100

Writes ``benchmarks/studies/results/closed_loop_offline.json`` (and a PNG of success against episodes).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

if __package__ in (None, ""):  # run as `python benchmarks/studies/<name>.py`: the checkout's root on the path
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import g2v_envs  # noqa: F401  (registers the ids)
from benchmarks.closed_loop_ceiling import SEEDS, SPLITS, VARIANTS
from benchmarks.common import RESULTS_DIR, paired_difference, results_path, roc_auc, write_results
from benchmarks.studies.flags import parent_parser
from g2v_envs.steering import SteeringController

ENV_ID = "g2v/KukaBinGrasp-v0"
#: Collection bins: episode e is bin COLLECT_SEED + e (far from the evaluation bins).
COLLECT_SEED = 1_000_000
#: The critics' discount (QTOpt's default).
GAMMA = 0.9


def env_kwargs(variant: str, split: str = "train", image_size: int = 64) -> dict[str, Any]:
    """The env of a variant (seen objects for collection) at an image size."""
    return {"object_split": split, "control": "continuous", "image_size": image_size, **VARIANTS[variant]}


def _scene(obs: Any) -> np.ndarray:
    return obs["observation"] if isinstance(obs, dict) else obs


def collect_chunk(job: tuple[str, int, int, str, float, float, int]) -> str:
    """Episodes ``first .. first + n - 1`` into one chunk file (``job``: out, first, n, variant, scripted share,
    noise, image size); returns its path.
    """
    out, first, n, variant, scripted, noise, image_size = job
    path = Path(out) / f"chunk_{first:07d}.npz"
    env = gym.make(ENV_ID, gripper_state=True, **env_kwargs(variant, image_size=image_size))
    frames, grippers, actions, rewards, episode_of, step_of, kinds = [], [], [], [], [], [], []
    for e in range(first, first + n):
        rng = np.random.default_rng(COLLECT_SEED + e)
        obs, _ = env.reset(seed=COLLECT_SEED + e)
        kind = int(rng.random() < scripted)  # 1: scripted, 0: random
        controller = SteeringController(env, aim="grasp", target="random", noise=noise, rng=rng) if kind else None
        frames.append(_scene(obs))
        grippers.append(obs["gripper"])
        done, t = False, 0
        while not done:
            action = controller(obs) if controller is not None else rng.uniform(-1, 1, 3).astype(np.float32)
            obs, reward, terminated, truncated, _ = env.step(action)
            frames.append(_scene(obs))
            grippers.append(obs["gripper"])
            actions.append(np.asarray(action, np.float32))
            rewards.append(float(reward))
            episode_of.append(e)
            step_of.append(t)
            done, t = terminated or truncated, t + 1
        kinds.append(kind)
    env.close()
    tmp = path.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, frames=np.asarray(frames, np.uint8), gripper=np.asarray(grippers, np.float32),
                        actions=np.asarray(actions),
                        rewards=np.asarray(rewards, np.float32), episode=np.asarray(episode_of, np.int64),
                        step=np.asarray(step_of, np.int64), kinds=np.asarray(kinds, np.int8),
                        first=np.int64(first), variant=np.array(variant))
    os.replace(tmp, path)
    return str(path)


def collect(args: argparse.Namespace) -> None:
    """Every missing chunk of the first ``--episodes`` episodes."""
    Path(args.out).mkdir(parents=True, exist_ok=True)
    jobs = [(args.out, f, min(args.chunk, args.episodes - f), args.variant, args.scripted, args.noise,
             args.image_size) for f in range(0, args.episodes, args.chunk)]
    todo = [j for j in jobs if not (Path(args.out) / f"chunk_{j[1]:07d}.npz").is_file()]
    print(f"{len(jobs)} chunks of {args.chunk} episodes, {len(todo)} to run, {args.workers} worker(s)", flush=True)
    start = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        for k, path in enumerate(pool.map(collect_chunk, todo), 1):
            rate = k * args.chunk / (time.perf_counter() - start)
            print(f"{time.perf_counter() - start:7.0f} s  {path}  ({rate:.1f} episodes/s)", flush=True)


def load_transitions(folder: str, episodes: int, gripper: bool = False) -> dict[str, np.ndarray]:
    """The first ``episodes`` episodes' transitions: obs and next obs (indices into ``frames``, and ``gripper``
    with ``gripper=True``: each frame's ``[height, closed]``), action, reward, done.
    """
    files = sorted(f for f in Path(folder).glob("chunk_*.npz") if f.name[6:-4].isdigit())  # not a .tmp.npz
    frames, grippers, obs_i, next_i, actions, rewards, dones, kinds = [], [], [], [], [], [], [], []
    base, n_ep = 0, 0
    for f in files:
        d = np.load(f)
        ep, step = d["episode"], d["step"]
        if n_ep >= episodes:
            break
        keep_eps = min(episodes - n_ep, len(d["kinds"]))
        last_ep = int(d["first"]) + keep_eps
        # frame index of transition k: each episode of m steps has m + 1 frames
        frame_index, fi = [], 0
        starts = np.flatnonzero(step == 0)
        for s_idx, s in enumerate(starts):
            end = starts[s_idx + 1] if s_idx + 1 < len(starts) else len(step)
            m = end - s
            frame_index.append(np.arange(fi, fi + m))
            fi += m + 1
        fidx = np.concatenate(frame_index)
        sel = ep < last_ep
        n_frames = int(fidx[sel].max()) + 2 if sel.any() else 0
        frames.append(d["frames"][:n_frames])
        if gripper:
            if "gripper" not in d.files:
                raise ValueError(f"{f} has no gripper states (collected before they were stored): expected chunks "
                                 "that the current collect wrote; collect again into a new folder")
            grippers.append(d["gripper"][:n_frames])
        obs_i.append(base + fidx[sel])
        next_i.append(base + fidx[sel] + 1)
        actions.append(d["actions"][sel])
        rewards.append(d["rewards"][sel])
        # with automatic descent every episode ends in a grasp (terminated): its last step is terminal
        dones.append(np.r_[step[1:] == 0, True][sel])
        kinds.append(d["kinds"][:keep_eps])
        base += n_frames
        n_ep += keep_eps
    if n_ep < episodes:
        raise ValueError(f"{folder} holds {n_ep} episodes: expected at least {episodes} (run collect first)")
    out = {"frames": np.concatenate(frames), "obs": np.concatenate(obs_i), "next": np.concatenate(next_i),
           "actions": np.concatenate(actions), "rewards": np.concatenate(rewards),
           "dones": np.concatenate(dones), "kinds": np.concatenate(kinds)}
    if gripper:
        out["gripper"] = np.concatenate(grippers)
    return out


def make_model(env: gym.Env, n: int, args: argparse.Namespace) -> Any:
    """A QT-Opt learner for ``n`` transitions."""
    from g2v_sb3 import Grasp2Vec
    from g2v_sb3.qtopt import QTOpt

    policy_kwargs: dict[str, Any] = {}
    if args.scene_encoder == "g2v":  # each distinct frame through the frozen tower once (64 KiB a map in float16)
        from g2v_sb3.representation.cache import CachedEncoder

        encoder = CachedEncoder(Grasp2Vec.pretrained(), max_items=None, dtype=torch.float16)
        policy_kwargs |= {"scene_encoder": encoder, "action_readout": args.readout}
    else:
        policy_kwargs |= {"action_readout": args.readout}
    from stable_baselines3.common.logger import Logger

    buffer: dict[str, Any] = {}
    if args.n_steps > 1:  # SB3's n-step returns; n >= the episode length: Monte Carlo returns, never a bootstrap
        from stable_baselines3.common.buffers import NStepReplayBuffer

        buffer = {"replay_buffer_class": NStepReplayBuffer,
                  "replay_buffer_kwargs": {"n_steps": args.n_steps, "gamma": GAMMA}}
    policy = "MultiInputPolicy" if isinstance(env.observation_space, gym.spaces.Dict) else "CnnPolicy"
    model = QTOpt(policy, env, buffer_size=n + 10, learning_starts=0, batch_size=args.batch_size,
                  learning_rate=args.lr, gamma=GAMMA, tau=args.tau, policy_kwargs=policy_kwargs, seed=args.seed,
                  device=args.device, image_shift=args.image_shift, **buffer)
    model.set_logger(Logger(folder=None, output_formats=[]))
    return model


def fill(model: Any, data: dict[str, np.ndarray]) -> None:
    """Put every transition into the model's replay buffer (images channel-first, as SB3 stores them; with the
    gripper state, Dict observations as the ``gripper_state=True`` env gives them).
    """
    frames = data["frames"]
    space = model.observation_space
    scene_space = space["observation"] if isinstance(space, gym.spaces.Dict) else space
    chw = frames.transpose(0, 3, 1, 2) if scene_space.shape[0] == 3 else frames
    buf = model.replay_buffer

    def obs(i: int) -> Any:
        if isinstance(space, gym.spaces.Dict):
            return {"observation": chw[i][None], "gripper": data["gripper"][i][None]}
        return chw[i][None]

    for k in range(len(data["obs"])):
        buf.add(obs(data["obs"][k]), obs(data["next"][k]), data["actions"][k][None],
                np.array([data["rewards"][k]]), np.array([bool(data["dones"][k])]), [{}])


def evaluate(model: Any, variant: str, episodes: int, image_size: int = 64, gripper: bool = False) -> dict[str, Any]:
    """Greedy success on the held-out bins of ``closed_loop_ceiling.py``, a split each (their images at
    ``image_size``: the same scenes, rendered at the data's size).
    """
    return greedy_on_ceiling_bins(
        model, lambda split: gym.make(ENV_ID, gripper_state=gripper, **env_kwargs(variant, split, image_size)),
        episodes)


def greedy_on_ceiling_bins(model: Any, make_env: Any, episodes: int,
                           seeds: dict[str, int] | None = None) -> dict[str, Any]:
    """``model``'s greedy success (``predict(obs, deterministic=True)``) on the first ``episodes`` held-out bins of
    ``closed_loop_ceiling.py`` a split (or of ``seeds``, a first seed a split), in ``make_env(split)``'s env; each
    episode's outcome kept for pairing.
    """
    seeds = SEEDS if seeds is None else seeds
    out = {}
    for split in SPLITS:
        env = make_env(split)
        wins = []
        for t in range(episodes):
            obs, _ = env.reset(seed=seeds[split] + t)
            done = False
            while not done:
                action, _ = model.predict(obs, deterministic=True)
                obs, reward, terminated, truncated, _ = env.step(action)
                done = terminated or truncated
            wins.append(int(reward > 0))
        env.close()
        out[SPLITS[split]] = {"success": float(np.mean(wins)), "episodes": len(wins), "outcomes": wins}
    return out


def fit(args: argparse.Namespace) -> dict[str, Any]:
    """Fit a critic a budget, each from scratch, and read its greedy policy."""
    bad = [s for s in args.eval_at if s < 1 or s % args.log_every or s > args.steps]
    if bad:
        raise ValueError(f"--eval-at {' '.join(map(str, bad))}: expected multiples of --log-every {args.log_every} "
                         f"up to --steps {args.steps}")
    torch.set_num_threads(args.threads)
    rows = []
    for budget in args.episodes:
        data = load_transitions(args.data, budget, gripper=args.gripper_state)
        image_size = int(data["frames"].shape[1])
        env = gym.make(ENV_ID, gripper_state=args.gripper_state, **env_kwargs(args.variant, image_size=image_size))
        model = make_model(env, len(data["obs"]), args)
        fill(model, data)
        model.policy.set_training_mode(True)
        start, curve, evals, seconds = time.perf_counter(), [], [], 0.0
        done_steps = 0
        for _chunk in range(args.steps // args.log_every):
            model.train(args.log_every, args.batch_size)
            done_steps += args.log_every
            curve.append({"steps": done_steps, "loss": float(model.logger.name_to_value.get("train/loss", np.nan))})
            print(f"  {budget} episodes, {done_steps} steps: loss {curve[-1]['loss']:.4f} "
                  f"({done_steps / (seconds + time.perf_counter() - start):.1f} updates/s)", flush=True)
            if done_steps in args.eval_at or done_steps == args.steps:
                seconds += time.perf_counter() - start
                model.policy.set_training_mode(False)
                result = evaluate(model, args.variant, args.eval_episodes, image_size, args.gripper_state)
                evals.append({"steps": done_steps, "result": result})
                print(f"  {budget} episodes, {done_steps} steps: greedy {result['seen']['success']:.3f} / "
                      f"{result['novel']['success']:.3f}", flush=True)
                model.policy.set_training_mode(True)
                start = time.perf_counter()
        seconds += time.perf_counter() - start
        model.policy.set_training_mode(False)
        row = {"episodes": budget, "image_size": image_size, "transitions": len(data["obs"]),
               "scripted_share": float(data["kinds"].mean()),
               "data_success": float(data["rewards"].sum() / budget), "gradient_steps": args.steps,
               "updates_per_second": args.steps / seconds, "result": evals[-1]["result"], "curve": curve}
        if len(evals) > 1:
            row["evals"] = evals
        rows.append(row)
        print(f"{budget:>7} episodes ({len(data['obs'])} transitions, data success {row['data_success']:.3f}): "
              f"greedy {result['seen']['success']:.3f} / {result['novel']['success']:.3f}, "
              f"{row['updates_per_second']:.1f} updates/s", flush=True)
        env.close()
    base = baselines(args.variant)
    for row in rows:
        row["against_random"] = against_random(row["result"], base)
        for e in row.get("evals", []):
            e["against_random"] = against_random(e["result"], base)
    payload = {"command": "python benchmarks/studies/closed_loop_offline.py " + " ".join(args.argv),
               "date": time.strftime("%Y-%m-%d"), "variant": args.variant, "scene_encoder": args.scene_encoder,
               "readout": args.readout, "n_steps": args.n_steps, "gripper_state": args.gripper_state,
               "seed": args.seed,
               "image_shift": args.image_shift, "lr": args.lr, "batch_size": args.batch_size, "baselines": base,
               "rows": rows}
    out = write_results("closed_loop_offline", payload, out=args.out)
    if len(rows) == 1 and "evals" in rows[0]:  # one budget read along its fit: success against gradient steps
        points = [(e["steps"], e["result"]) for e in rows[0]["evals"]]
        _plot(points, out.with_suffix(".png"), payload["baselines"], "gradient steps", log=False)
    else:
        _plot([(r["episodes"], r["result"]) for r in rows], out.with_suffix(".png"), payload["baselines"])
    return payload


def last_step(args: argparse.Namespace) -> dict[str, Any]:
    """How well the critic's network predicts an episode's outcome from its last step alone, supervised: the final
    ``(s_T, a_T)`` of the first ``--episodes`` episodes into held / not held, a sixth of them held out. An upper
    reference for what the Q-learners must learn at that step, from the same images and network.
    """
    import torch.nn.functional as F  # noqa: N812, PLC0415 - the usual torch alias, only this subcommand

    from g2v_sb3.qtopt import QNetwork

    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    data = load_transitions(args.data, args.episodes)
    last = np.flatnonzero(data["dones"])
    x = torch.as_tensor(data["frames"][data["obs"][last]]).permute(0, 3, 1, 2).float() / 255
    a, y = torch.as_tensor(data["actions"][last]), torch.as_tensor(data["rewards"][last])
    perm = torch.randperm(len(last))
    val, train = perm[: len(last) // 6], perm[len(last) // 6:]
    net = QNetwork(tuple(x.shape[1:]), a.shape[1])  # type: ignore[arg-type]
    opt = torch.optim.Adam(net.parameters(), lr=args.lr)
    curve = []
    for step in range(1, args.steps + 1):
        b = train[torch.randint(len(train), (args.batch_size,))]
        loss = F.binary_cross_entropy_with_logits(net(x[b], a[b]), y[b])
        opt.zero_grad()
        loss.backward()
        opt.step()
        if step % args.log_every == 0:
            with torch.no_grad():
                sv, st = net(x[val], a[val]).numpy(), net(x[train[: len(val)]], a[train[: len(val)]]).numpy()
            curve.append({"steps": step, "val_auc": roc_auc(sv, y[val].numpy() > 0.5),
                          "train_auc": roc_auc(st, y[train[: len(val)]].numpy() > 0.5),
                          "val_loss": float(F.binary_cross_entropy_with_logits(torch.as_tensor(sv), y[val]))})
            print(curve[-1], flush=True)
    rate = float(y.mean())
    entropy = float(-(rate * np.log(rate) + (1 - rate) * np.log(1 - rate)))
    payload = {"command": "python benchmarks/studies/closed_loop_offline.py " + " ".join(args.argv),
               "date": time.strftime("%Y-%m-%d"), "episodes": args.episodes, "held_out": len(val),
               "held_rate": rate, "entropy": entropy, "curve": curve}
    write_results("closed_loop_last_step", payload, out=args.out)
    return payload


def baselines(variant: str) -> dict[str, Any]:
    """The same bins' random and privileged (nearest grasp pose) success, from ``closed_loop_ceiling.json``."""
    path = RESULTS_DIR / "closed_loop_ceiling.json"
    if not path.is_file():
        return {}
    out: dict[str, Any] = {}
    for r in json.loads(path.read_text())["results"]:
        c = r["cell"]
        if c["env"] == "bin" and c["control"] == "continuous" and c["variant"] == variant \
                and c["controller"] in ("random", "grasp"):
            out.setdefault(c["controller"], {})[SPLITS[c["split"]]] = r["success"]
            out.setdefault("outcomes", {}).setdefault(c["controller"], {})[SPLITS[c["split"]]] = r["outcomes"]
    return out


def against_random(result: dict[str, Any], base: dict[str, Any]) -> dict[str, Any]:
    """Greedy success minus the random policy's on the same bins (the first bins of the ceiling's), paired."""
    out = {}
    for split, r in result.items():
        b = base.get("outcomes", {}).get("random", {}).get(split)
        if b is not None and len(r["outcomes"]) >= 2:
            out[split] = paired_difference(dict(enumerate(r["outcomes"])), dict(enumerate(b[:len(r["outcomes"])])))
    return out


def _plot(points: list[tuple[int, dict[str, Any]]], path: Path, base: dict[str, Any] | None = None,
          xlabel: str = "offline episodes", log: bool = True) -> None:
    """Greedy success (%) of each ``(x, result)`` against x (offline episodes, log scale, or gradient steps): thick
    seen, thin novel; dotted the random policy, dashed the privileged steering controller, on the same bins.
    """
    import cv2

    w, h, m = 520, 360, 60
    img = np.full((h, w, 3), 255, np.uint8)
    font = cv2.FONT_HERSHEY_SIMPLEX
    xs = np.log10([x for x, _ in points]) if log else np.asarray([x for x, _ in points], float)
    pad = 0.2 if log else 0.1 * max(float(xs.max() - xs.min()), float(xs.max()))
    lo, hi = float(xs.min()) - pad, float(xs.max()) + pad

    def px(x: float, y: float) -> tuple[int, int]:
        return int(m + (x - lo) / (hi - lo) * (w - 2 * m)), int(h - m - y / 100 * (h - 2 * m))

    cv2.rectangle(img, px(lo, 0), px(hi, 100), (0, 0, 0), 1)
    for y in range(0, 101, 20):
        cv2.putText(img, str(y), (m - 30, px(lo, y)[1] + 5), font, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    for (label, _), x in zip(points, xs, strict=True):
        cv2.putText(img, str(label), (px(x, 0)[0] - 15, h - m + 18), font, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    for split, colour, width in (("seen", (200, 80, 0), 2), ("novel", (0, 120, 220), 1)):
        pts = [px(x, 100 * r[split]["success"]) for (_, r), x in zip(points, xs, strict=True)]
        for a, b in zip(pts, pts[1:], strict=False):
            cv2.line(img, a, b, colour, width, cv2.LINE_AA)
        for p in pts:
            cv2.circle(img, p, 4, colour, -1, cv2.LINE_AA)
    for name, colour in (("random", (150, 150, 150)), ("grasp", (60, 160, 60))):
        for split, width in (("seen", 2), ("novel", 1)):
            y = (base or {}).get(name, {}).get(split)
            if y is not None:
                a, b = px(lo, 100 * y), px(hi, 100 * y)
                for x0 in range(a[0], b[0], 12):
                    cv2.line(img, (x0, a[1]), (min(x0 + 6, b[0]), a[1]), colour, width, cv2.LINE_AA)
    cv2.putText(img, "greedy success (%), seen (thick) / novel", (m, m - 20), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, "grey: random; green: privileged steering", (m, m - 6), font, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, xlabel, (w // 2 - 50, h - 20), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.imwrite(str(path), img)


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    """Command-line arguments."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("collect", help="closed-loop episodes into chunk files (resumable)")
    c.add_argument("--episodes", type=int, default=10_000)
    c.add_argument("--chunk", type=int, default=250)
    c.add_argument("--variant", default="default", choices=list(VARIANTS))
    c.add_argument("--scripted", type=float, default=0.5, help="share of episodes by the steering controller")
    c.add_argument("--noise", type=float, default=0.3, help="share of the scripted episodes' steps taken at random")
    c.add_argument("--image-size", type=int, default=64, help="the scene images' side (px)")
    c.add_argument("--workers", type=int, default=2)
    c.add_argument("--out", required=True)
    f = sub.add_parser("fit", help="fit QT-Opt critics offline and read the greedy policy", parents=[parent_parser()])
    f.add_argument("--data", required=True)
    f.add_argument("--episodes", type=int, nargs="+", default=[1000, 3000, 10_000])
    f.add_argument("--variant", default="default", choices=list(VARIANTS))
    f.add_argument("--steps", type=int, default=3000, help="gradient steps a budget")
    f.add_argument("--log-every", type=int, default=500)
    f.add_argument("--eval-at", type=int, nargs="*", default=[],
                   help="gradient steps (multiples of --log-every) at which the greedy policy is also read")
    f.add_argument("--batch-size", type=int, default=64)
    f.add_argument("--lr", type=float, default=3e-4)
    f.add_argument("--tau", type=float, default=0.005)
    f.add_argument("--image-shift", type=int, default=0,
                   help="train on scenes shifted by up to this many pixels (QTOpt's image_shift; random crops)")
    f.add_argument("--n-steps", type=int, default=1,
                   help="n-step returns (SB3's NStepReplayBuffer); at least the episode length (8 with automatic "
                        "descent): Monte Carlo returns of the behaviour data, no CEM in the targets")
    f.add_argument("--scene-encoder", default="own", choices=["own", "g2v"])
    f.add_argument("--gripper-state", action="store_true",
                   help="the critics read the gripper's [height, closed] beside the image (gripper_state=True)")
    f.add_argument("--readout", default="dense", choices=["dense", "spatial"])
    f.add_argument("--eval-episodes", type=int, default=100)
    f.add_argument("--threads", type=int, default=2)
    f.add_argument("--seed", type=int, default=0)
    f.add_argument("--device", default="cpu")
    f.add_argument("--out", default=None)
    s = sub.add_parser("last-step", help="the final step's outcome predicted by the critic's network, supervised",
                       parents=[parent_parser()])
    s.add_argument("--data", required=True)
    s.add_argument("--episodes", type=int, default=6000)
    s.add_argument("--steps", type=int, default=3000)
    s.add_argument("--log-every", type=int, default=500)
    s.add_argument("--batch-size", type=int, default=64)
    s.add_argument("--lr", type=float, default=5e-4)
    s.add_argument("--threads", type=int, default=1)
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--out", default=None)
    args = p.parse_args(argv)
    args.argv = list(argv) if argv is not None else sys.argv[1:]
    if args.cmd == "fit":
        args.out = str(args.out or results_path("closed_loop_offline", args.results))
    if args.cmd == "last-step":
        args.out = str(args.out or results_path("closed_loop_last_step", args.results))
    return args


def main(argv: list[str] | None = None) -> Any:
    """Run the subcommand the arguments name."""
    args = parse(argv)
    return {"collect": collect, "fit": fit, "last-step": last_step}[args.cmd](args)


if __name__ == "__main__":
    main()
