r"""Closed-loop grasping learned online: QT-Opt (continuous control), SB3's SAC (continuous) and DQN (discrete) on
``g2v/KukaBinGrasp-v0``, on the same env, budget and evaluation bins; QT-Opt with the relabeling buffer on
``g2v/KukaInstanceGrasp-v0`` (``--env instance``); resumable, with TensorBoard.

Each run trains on seen-object bins (``control="continuous"`` or ``"discrete"``, automatic descent: the default
control; settings from :mod:`g2v_sb3.qtopt.hyperparams`, RL Zoo3's files) and reads its greedy policy
(``predict(obs, deterministic=True)``) every ``--eval-every`` env steps on the first ``--eval-episodes`` held-out bins
of ``closed_loop_ceiling.py`` a split (the bins its random policy and privileged controllers ran: the curve is read
against them, paired) and on as many tuning bins (``TUNING_SEEDS``). The snapshot a run reports is the one with the
best greedy success on the seen tuning bins (never the evaluation bins), read at the end on ``--final-episodes``
held-out bins a split (300: the issue's cells). ``--prefill DATA`` first puts the first ``--prefill-episodes``
episodes of a ``closed_loop_offline.py collect`` folder into the replay buffer (QT-Opt's offline data beside its
online data; half of them by a scripted steering controller), for the QT-Opt run only (its continuous actions; the
episodes' images must be at ``--image-size``, and with ``--gripper-state`` hold it).

``--env instance``: QT-Opt reads the goal image through its critic's own CNN (Table 2's rows 2-7) and learns from
``GoalRelabelingReplayBuffer`` with ``--schemes`` (``pl``: row 3's posthoc labels; ES needs a grasp2vec embedding at
the run's image size, and none is shipped at 32 px). ``--indiscriminate MODEL`` also reads a bin-env model (a zip,
or a ``QTOpt.pretrained`` name) on the instance bins, the goal ignored: row 1.

Resumable: after every evaluation a run writes ``OUT/RUN/ckpt_<steps>/`` (model, replay buffer; the model also to
``OUT/RUN/snapshots/``), then ``OUT/RUN/progress.json``, each by a rename: a rerun with the same arguments goes on
from the last checkpoint (a larger ``--steps`` extends it; the steps after it are lost). TensorBoard: ``OUT/RUN/tb``.
:func:`ship` writes a model as the package's policy file; ``--read-variant`` reads the chosen one on control variants.

SB3's ``NatureCNN`` needs 36 px images or more: SAC and DQN read the scene through ``g2v_sb3.qtopt.SmallCnn`` (the
QT-Opt critic's own image tower, flattened), and the gripper state, where there is one, beside it.

Usage::

    python benchmarks/studies/closed_loop_online.py --runs qtopt sac dqn --steps 10000 --eval-every 2500
    python benchmarks/studies/closed_loop_online.py --runs qtopt --steps 30000 --prefill out/closed_loop/g32 \
        --prefill-episodes 6000 --learning-starts 0 --initial-eps 0.3 --seed 1
    python benchmarks/studies/closed_loop_online.py --env instance --runs qtopt --steps 10000 \
        --indiscriminate bin-continuous

Writes ``benchmarks/studies/results/closed_loop_online.json`` (``--results``) and a PNG of success against env steps.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import gymnasium as gym
import numpy as np
import torch

if __package__ in (None, ""):  # run as `python benchmarks/studies/<name>.py`: the checkout's root on the path
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import g2v_envs  # noqa: F401  (registers the ids)
from benchmarks.closed_loop_ceiling import SPLITS
from benchmarks.common import RESULTS_DIR, STUDIES_RESULTS, paired_difference, write_results
from benchmarks.studies import closed_loop_offline as offline
from g2v_sb3.qtopt.extractors import SmallCnn
from g2v_sb3.qtopt.hyperparams import COMMON

#: The envs: indiscriminate grasping, and instance grasping (a goal image an episode; QT-Opt only, the goal read
#: by the critic's own CNN, the relabeling buffer's ``--schemes``).
ENV_IDS = {"bin": "g2v/KukaBinGrasp-v0", "instance": "g2v/KukaInstanceGrasp-v0"}
#: Each run's algorithm and control.
RUNS = {"qtopt": ("QTOpt", "continuous"), "sac": ("SAC", "continuous"), "dqn": ("DQN", "discrete")}
#: Training bins: env seed TRAIN_SEED + the run's seed (far from the evaluation and offline bins).
TRAIN_SEED = 2_000_000
#: Tuning bins (a first seed a split, as ``closed_loop_ceiling.SEEDS``; 5,000 past its evaluation bins): the
#: snapshot a run reports is chosen on the seen split's tuning bins, never on the evaluation bins.
TUNING_SEEDS = {"train": 35_000, "test": 45_000}


def make_env(control: str, split: str, args: argparse.Namespace) -> gym.Env:
    """The default closed-loop control of ``control`` (automatic descent), at the run's image size and state."""
    return gym.make(ENV_IDS[args.env], object_split=split, control=control, image_size=args.image_size,
                    gripper_state=args.gripper_state)


def make_model(run: str, env: gym.Env, args: argparse.Namespace, tb: Path | None) -> Any:
    """A fresh model of ``run``, with the buffer sized to the run (and the prefill)."""
    from stable_baselines3 import DQN, SAC

    from g2v_sb3.qtopt import QTOpt

    policy = "MultiInputPolicy" if args.gripper_state or args.env == "instance" else "CnnPolicy"
    common: dict[str, Any] = {"seed": args.seed, "device": args.device, "tensorboard_log": None if tb is None
                              else str(tb), "learning_starts": args.learning_starts, "gamma": offline.GAMMA,
                              "batch_size": args.batch_size, "learning_rate": args.lr, "train_freq": 1,
                              "gradient_steps": 1}
    buffer = args.steps + (args.prefill_episodes * 8 if run == "qtopt" and args.prefill else 0) + 10
    if run == "qtopt":
        goal: dict[str, Any] = {}
        if args.env == "instance":  # Table 2's rows 2-7: the goal image through the critic's own CNN, relabeled
            from g2v_sb3.reward.relabel import GoalRelabelingReplayBuffer

            goal = {"policy_kwargs": {"goal_conditioning": "image"},
                    "replay_buffer_class": GoalRelabelingReplayBuffer,
                    "replay_buffer_kwargs": {"schemes": tuple(args.schemes), "seed": args.seed}}
        return QTOpt(policy, env, buffer_size=buffer, tau=args.tau, exploration_fraction=args.exploration_fraction,
                     exploration_initial_eps=args.initial_eps, exploration_final_eps=args.final_eps,
                     image_shift=args.image_shift, **goal, **common)
    extractor = {"features_extractor_class": SmallCnn}
    if run == "sac":
        return SAC(policy, env, buffer_size=buffer, tau=args.tau, policy_kwargs=extractor, **common)
    return DQN(policy, env, buffer_size=buffer, exploration_fraction=args.exploration_fraction,
               exploration_initial_eps=args.initial_eps, exploration_final_eps=args.final_eps,
               target_update_interval=250, policy_kwargs=extractor, **common)


def load_model(run: str, path: Path, env: gym.Env, args: argparse.Namespace, zip_path: Path | None = None) -> Any:
    """A run's model from its checkpoint folder, with its replay buffer (or, from ``zip_path``, a model alone)."""
    from stable_baselines3 import DQN, SAC

    from g2v_sb3.qtopt import QTOpt

    cls = {"qtopt": QTOpt, "sac": SAC, "dqn": DQN}[run]
    custom = {} if run == "qtopt" else {"policy_kwargs": {"features_extractor_class": SmallCnn}}
    if zip_path is not None:
        return cls.load(zip_path, env=env, device=args.device, custom_objects=custom)
    model = cls.load(path / "model.zip", env=env, device=args.device, custom_objects=custom)
    model.load_replay_buffer(path / "buffer.pkl")
    return model


def greedy_success(model: Any, control: str, args: argparse.Namespace, episodes: int,
                   seeds: dict[str, int] | None = None) -> dict[str, Any]:
    """Greedy success on the first ``episodes`` held-out bins of ``closed_loop_ceiling.py`` (or of ``seeds``), a
    split each.
    """
    return offline.greedy_on_ceiling_bins(model, lambda split: make_env(control, split, args), episodes, seeds)


def select(curve: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The curve's point with the best greedy success on the seen tuning bins (the earliest of ties), or None when
    the points carry no tuning reading.
    """
    tuned = [p for p in curve if "tuning" in p and p["steps"] > 0]
    return max(tuned, key=lambda p: (p["tuning"]["seen"]["success"], -p["steps"])) if tuned else None


def ship(model: Any, path: Path) -> Path:
    """Write ``model`` as the package's policy file (:func:`g2v_sb3.qtopt.shipped.write_policy_file`)."""
    from g2v_sb3.qtopt.shipped import write_policy_file

    return write_policy_file(model, path)


def indiscriminate_on_instance(path: str, args: argparse.Namespace) -> dict[str, Any]:
    """Row 1: a QT-Opt model of the bin env (a policy zip, or a shipped name) read on the instance env's held-out
    bins (``--final-episodes`` a split), paired against the instance env's random policy.
    """
    from g2v_sb3.qtopt import QTOpt

    model = QTOpt.load(path, device=args.device) if path.endswith(".zip") else QTOpt.pretrained(path)
    scene_only = SimpleNamespace(predict=lambda obs, deterministic=False: model.predict(  # the goal ignored
        obs["observation"], deterministic=deterministic))
    result = greedy_success(scene_only, "continuous", args, args.final_episodes)
    return {"model": path, "result": result, "against_random": against_random(result, "continuous", "instance")}


def read_variants(run: str, record: dict[str, Any], args: argparse.Namespace) -> dict[str, Any]:
    """The chosen snapshot read on ``--read-variant`` control variants (``closed_loop_ceiling.VARIANTS``) of the
    same bins, ``--final-episodes`` a split, beside the ceiling's random and privileged cells of that variant.
    """
    from benchmarks.closed_loop_ceiling import VARIANTS

    control, out = RUNS[run][1], {}
    snapshot = Path(args.out) / run / "snapshots" / f"model_{record['selected']['steps']:08d}.zip"
    for variant in args.read_variant:
        def make(split: str, variant: str = variant) -> gym.Env:
            return gym.make(ENV_IDS[args.env], object_split=split, control=control, image_size=args.image_size,
                            gripper_state=args.gripper_state, **VARIANTS[variant])

        env = make("train")
        model = load_model(run, Path(args.out) / run, env, args, zip_path=snapshot)
        result = offline.greedy_on_ceiling_bins(model, make, args.final_episodes)
        env.close()
        cells = {}
        path = RESULTS_DIR / "closed_loop_ceiling.json"
        for r in json.loads(path.read_text())["results"] if path.is_file() else []:
            c = r["cell"]
            if (c["env"], c["control"], c["variant"]) == (args.env, control, variant):
                cells.setdefault(c["controller"], {})[SPLITS[c["split"]]] = float(np.mean(r["outcomes"][
                    :args.final_episodes]))
        out[variant] = {"result": result, "ceiling": cells}
        print(f"[{run}] on {variant}: {result['seen']['success']:.3f} / {result['novel']['success']:.3f}", flush=True)
    return out


def _write_json(path: Path, data: dict[str, Any]) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=1))
    os.replace(tmp, path)


def train_run(run: str, args: argparse.Namespace) -> dict[str, Any]:
    """Train (or go on training) one run to ``--steps`` env steps; returns its record."""
    from stable_baselines3.common.callbacks import BaseCallback

    torch.set_num_threads(args.threads)
    _, control = RUNS[run]
    folder = Path(args.out) / run
    folder.mkdir(parents=True, exist_ok=True)
    progress_file = folder / "progress.json"
    progress: dict[str, Any] = json.loads(progress_file.read_text()) if progress_file.is_file() else {}
    # A rerun may raise --steps (the run goes on; its epsilon schedule stretches to the new total from there).
    ignored = ("runs", "out", "results", "argv", "threads", "steps", "final_episodes", "indiscriminate",
               "ship", "read_variant")
    settings = {k: v for k, v in vars(args).items() if k not in ignored}
    defaults = vars(parse(["--runs", run]))  # a setting added after a run began holds its default there
    changed = sorted(k for k in settings if progress and progress["settings"].get(k, defaults[k]) != settings[k])
    if changed:
        raise ValueError(f"{folder} holds a run with other settings ({', '.join(changed)} differ): expected the "
                         "same arguments to resume, or another --out")
    env = make_env(control, "train", args)
    env.reset(seed=TRAIN_SEED + args.seed)
    tb = folder / "tb"
    if progress:
        model = load_model(run, folder / progress["checkpoint"], env, args)
        print(f"[{run}] resuming at {model.num_timesteps} env steps from {progress['checkpoint']}", flush=True)
    else:
        model = make_model(run, env, args, tb)
        progress = {"settings": settings, "curve": [], "checkpoint": None, "learn_s": 0.0, "eval_s": 0.0,
                    "prefilled": 0}
        if run == "qtopt" and args.prefill:
            data = offline.load_transitions(args.prefill, args.prefill_episodes, gripper=args.gripper_state)
            if data["frames"].shape[1] != args.image_size:
                raise ValueError(f"--prefill {args.prefill}: images of {data['frames'].shape[1]} px, expected "
                                 f"--image-size {args.image_size}")
            offline.fill(model, data)
            progress["prefilled"] = len(data["obs"])
    start = time.perf_counter()

    def checkpoint() -> None:
        name = f"ckpt_{model.num_timesteps:08d}"
        tmp = folder / (name + ".tmp")
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir()
        model.save(tmp / "model.zip")
        model.save_replay_buffer(tmp / "buffer.pkl")
        shutil.rmtree(folder / name, ignore_errors=True)
        os.replace(tmp, folder / name)
        (folder / "snapshots").mkdir(exist_ok=True)  # every evaluated model is kept (the buffer only the last's)
        shutil.copyfile(folder / name / "model.zip", folder / "snapshots" / f"model_{model.num_timesteps:08d}.zip")
        old, progress["checkpoint"] = progress["checkpoint"], name
        _write_json(progress_file, progress)
        if old and old != name:
            shutil.rmtree(folder / old, ignore_errors=True)

    def evaluate() -> None:
        t = time.perf_counter()
        progress["learn_s"] += t - timers["since"]
        result = greedy_success(model, control, args, args.eval_episodes)
        point = {"steps": int(model.num_timesteps), "episodes": int(model._episode_num),
                 "updates": int(getattr(model, "_n_updates", 0)), "result": result}
        if args.tuning_episodes:
            point["tuning"] = greedy_success(model, control, args, args.tuning_episodes, TUNING_SEEDS)
        progress["curve"].append(point)
        if getattr(model, "_logger", None) is not None:  # set up by learn(): not yet at step 0
            model.logger.record("eval/seen", result["seen"]["success"])
            model.logger.record("eval/novel", result["novel"]["success"])
            model.logger.dump(model.num_timesteps)
        progress["eval_s"] += time.perf_counter() - t
        print(f"[{run}] {model.num_timesteps} env steps, {point['updates']} updates: greedy "
              f"{result['seen']['success']:.3f} / {result['novel']['success']:.3f} "
              f"({progress['learn_s']:.0f} s learning)", flush=True)
        checkpoint()
        timers["since"] = time.perf_counter()

    class Every(BaseCallback):
        # SB3 calls on_step before it stores the step's transition, and on_rollout_end after (each step, with
        # train_freq 1): the checkpoint then holds every transition its step count says, and misses only the
        # step's gradient update, which a resumed run skips.
        due = False

        def _on_step(self) -> bool:
            self.due = self.due or self.num_timesteps % args.eval_every == 0
            return True

        def _on_rollout_end(self) -> None:
            if self.due:
                self.due = False
                evaluate()

    timers = {"since": time.perf_counter()}
    if not progress["curve"]:
        evaluate()  # step 0 (after the prefill)
    left = args.steps - model.num_timesteps
    if left > 0:
        model.learn(left, callback=Every(), reset_num_timesteps=False, tb_log_name=run)
    if progress["curve"][-1]["steps"] != model.num_timesteps:
        evaluate()
    env.close()
    chosen = select(progress["curve"])
    if chosen is not None and args.final_episodes:
        key = f"final_{args.final_episodes}"
        if progress.get("selected", {}).get("steps") != chosen["steps"] or key not in progress["selected"]:
            snap = load_model(run, folder, env, args, zip_path=folder / "snapshots" /
                              f"model_{chosen['steps']:08d}.zip")
            t = time.perf_counter()
            progress["selected"] = {"steps": chosen["steps"],
                                    key: greedy_success(snap, control, args, args.final_episodes)}
            progress["eval_s"] += time.perf_counter() - t
            _write_json(progress_file, progress)
    learn_s = max(progress["learn_s"], 1e-9)
    return {"run": run, "algorithm": RUNS[run][0], "control": control, "curve": progress["curve"],
            "env_steps": int(model.num_timesteps), "updates": int(getattr(model, "_n_updates", 0)),
            "prefilled_transitions": progress["prefilled"], "learn_s": progress["learn_s"],
            "env_steps_per_s_learning": model.num_timesteps / learn_s,
            "updates_per_s": getattr(model, "_n_updates", 0) / learn_s, "eval_s": progress["eval_s"],
            "selected": progress.get("selected"), "this_call_s": time.perf_counter() - start}


def against_random(result: dict[str, Any], control: str, env: str = "bin") -> dict[str, Any]:
    """The policy paired against the random policy of its control on the same bins (``closed_loop_ceiling.json``'s
    default control): the random policy's success on them, the difference and its standard error.
    """
    path = RESULTS_DIR / "closed_loop_ceiling.json"
    out: dict[str, Any] = {}
    if not path.is_file():
        return out
    for r in json.loads(path.read_text())["results"]:
        c = r["cell"]
        if (c["env"], c["control"], c["variant"], c["controller"]) != (env, control, "default", "random"):
            continue
        split = SPLITS[c["split"]]
        n = len(result[split]["outcomes"])
        if n < 2:
            continue
        base = dict(enumerate(r["outcomes"][:n]))
        d, se, m = paired_difference(dict(enumerate(result[split]["outcomes"])), base)
        out[split] = {"random": float(np.mean(list(base.values()))), "difference": d, "se": se, "n": m}
    return out


def baselines(env: str, control: str, episodes: int) -> dict[str, float]:
    """Seen success (%) of the ceiling's random, still and privileged controllers on its first ``episodes`` bins."""
    path = RESULTS_DIR / "closed_loop_ceiling.json"
    out: dict[str, float] = {}
    for r in json.loads(path.read_text())["results"] if path.is_file() else []:
        c = r["cell"]
        if (c["env"], c["control"], c["variant"], c["split"]) == (env, control, "default", "train") \
                and c["controller"] in ("random", "still", "grasp", "goal"):
            name = "privileged" if c["controller"] in ("grasp", "goal") else c["controller"]
            out[name] = 100 * float(np.mean(r["outcomes"][:episodes]))
    return out


def _plot(runs: list[dict[str, Any]], path: Path, lines: dict[str, float] | None = None) -> None:
    """Greedy success (%) against env steps, a colour a run: thick seen, thin novel; grey: ``lines`` (the
    baselines' seen success on the same bins).
    """
    import cv2

    w, h, m = 560, 360, 60
    img = np.full((h, w, 3), 255, np.uint8)
    font = cv2.FONT_HERSHEY_SIMPLEX
    top = max(max(p["steps"] for p in r["curve"]) for r in runs) or 1

    def px(x: float, y: float) -> tuple[int, int]:
        return int(m + x / top * (w - 2 * m)), int(h - m - y / 100 * (h - 2 * m))

    cv2.rectangle(img, px(0, 0), px(top, 100), (0, 0, 0), 1)
    for y in range(0, 101, 20):
        cv2.putText(img, str(y), (m - 30, px(0, y)[1] + 5), font, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, str(top), (px(top, 0)[0] - 20, h - m + 18), font, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    for name, y in (lines or {}).items():
        cv2.line(img, px(0, y), px(top, y), (170, 170, 170), 1, cv2.LINE_AA)
        cv2.putText(img, name, (px(0, y)[0] + 4, px(0, y)[1] - 4), font, 0.35, (120, 120, 120), 1, cv2.LINE_AA)
    colours = {"qtopt": (200, 80, 0), "sac": (0, 120, 220), "dqn": (60, 160, 60)}
    for k, r in enumerate(runs):
        colour = colours.get(r["run"], (0, 0, 0))
        for split, width in (("seen", 2), ("novel", 1)):
            pts = [px(p["steps"], 100 * p["result"][split]["success"]) for p in r["curve"]]
            for a, b in zip(pts, pts[1:], strict=False):
                cv2.line(img, a, b, colour, width, cv2.LINE_AA)
        cv2.putText(img, r["run"], (w - m - 60, m + 16 * k + 12), font, 0.45, colour, 1, cv2.LINE_AA)
    cv2.putText(img, "greedy success (%), seen (thick) / novel", (m, m - 12), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, "env steps", (w // 2 - 30, h - 20), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.imwrite(str(path), img)


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    """Command-line arguments."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--runs", nargs="+", default=list(RUNS), choices=list(RUNS))
    p.add_argument("--env", default="bin", choices=list(ENV_IDS),
                   help="bin: indiscriminate; instance: goal-conditioned (QT-Opt with the relabeling buffer)")
    p.add_argument("--read-variant", nargs="*", default=[], choices=["arrive", "arrive_hover2", "arrive_yaw0.5",
                                                                      "arrive_hover2_yaw0.5"],
                   help="also read the chosen snapshot on these control variants (closed_loop_ceiling's names)")
    p.add_argument("--ship", default=None,
                   help="write the QT-Opt run's chosen snapshot there as a package policy file (see ship())")
    p.add_argument("--indiscriminate", default=None,
                   help="--env instance: also read this bin-env QT-Opt model (a .zip, or a QTOpt.pretrained name) on "
                        "the instance bins, the goal ignored (Table 2's row 1)")
    p.add_argument("--schemes", nargs="+", default=["pl"], choices=["pl", "aux"],
                   help="the relabeling buffer's label schemes (--env instance): pl = posthoc labels (Table 2's row "
                        "3); ES needs a grasp2vec embedding at the run's image size, none is shipped at 32 px")
    p.add_argument("--steps", type=int, default=COMMON["n_timesteps"], help="env steps of training per run")
    p.add_argument("--eval-every", type=int, default=5000, help="env steps between evaluations (and checkpoints)")
    p.add_argument("--eval-episodes", type=int, default=100, help="held-out bins a split an evaluation")
    p.add_argument("--tuning-episodes", type=int, default=100,
                   help="tuning bins a split an evaluation (0: none); the reported snapshot is the best on seen ones")
    p.add_argument("--final-episodes", type=int, default=300,
                   help="held-out bins a split the chosen snapshot is read on at the end (0: none)")
    p.add_argument("--image-size", type=int, default=32)
    p.add_argument("--gripper-state", action="store_true", help="observations carry the gripper's [height, closed]")
    p.add_argument("--prefill", default=None, help="a closed_loop_offline.py collect folder (QT-Opt only)")
    p.add_argument("--prefill-episodes", type=int, default=0)
    p.add_argument("--learning-starts", type=int, default=COMMON["learning_starts"])
    p.add_argument("--batch-size", type=int, default=COMMON["batch_size"])
    p.add_argument("--lr", type=float, default=COMMON["learning_rate"])
    p.add_argument("--tau", type=float, default=0.005)
    p.add_argument("--exploration-fraction", type=float, default=0.3)
    p.add_argument("--initial-eps", type=float, default=1.0, help="QT-Opt's and DQN's epsilon at the start")
    p.add_argument("--final-eps", type=float, default=0.1)
    p.add_argument("--image-shift", type=int, default=0, help="QT-Opt only")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="cpu", help="the learner's device (cuda where there is one)")
    p.add_argument("--out", default="out/closed_loop_online", help="checkpoints and TensorBoard logs")
    p.add_argument("--results", default=str(STUDIES_RESULTS / "closed_loop_online.json"))
    args = p.parse_args(argv)
    for name in ("steps", "eval_every", "eval_episodes", "image_size"):
        if getattr(args, name) < 1:
            raise SystemExit(f"--{name.replace('_', '-')} {getattr(args, name)}: expected at least 1")
    for name in ("tuning_episodes", "final_episodes"):
        if getattr(args, name) < 0:
            raise SystemExit(f"--{name.replace('_', '-')} {getattr(args, name)}: expected 0 or more")
    if args.indiscriminate and args.env != "instance":
        raise SystemExit(f"--indiscriminate {args.indiscriminate}: expected --env instance")
    if args.env == "instance" and (set(args.runs) != {"qtopt"} or args.prefill or args.gripper_state):
        raise SystemExit(f"--env instance with --runs {' '.join(args.runs)}"
                         f"{' --prefill' if args.prefill else ''}{' --gripper-state' if args.gripper_state else ''}: "
                         "expected --runs qtopt alone, without --prefill or --gripper-state")
    if args.prefill and args.prefill_episodes < 1:
        raise SystemExit(f"--prefill {args.prefill} with --prefill-episodes {args.prefill_episodes}: expected at "
                         "least 1 episode")
    args.argv = list(sys.argv[1:] if argv is None else argv)
    return args


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run (or resume) every run, then write the JSON and the plot."""
    args = parse(argv)
    runs = []
    indiscriminate = indiscriminate_on_instance(args.indiscriminate, args) if args.indiscriminate else None
    for run in args.runs:
        record = train_run(run, args)
        record["against_random"] = against_random(record["curve"][-1]["result"], record["control"], args.env)
        if args.read_variant and record["selected"]:  # the chosen snapshot on a control variant, as trained
            record["selected"]["variants"] = read_variants(run, record, args)
        if args.ship and run == "qtopt" and record["selected"]:  # the chosen snapshot, as the package's policy file
            from g2v_sb3.qtopt import QTOpt

            snapshot = Path(args.out) / run / "snapshots" / f"model_{record['selected']['steps']:08d}.zip"
            record["shipped"] = {"file": Path(args.ship).name, "steps": record["selected"]["steps"]}
            env = make_env(RUNS[run][1], "train", args)  # SB3 loads a HER-buffer model only with an env
            print(f"[{run}] shipped {ship(QTOpt.load(snapshot, env=env, device='cpu'), Path(args.ship))}", flush=True)
            env.close()
        final = (record["selected"] or {}).get(f"final_{args.final_episodes}")
        if final is not None:  # the snapshot chosen on tuning bins, on the evaluation bins
            record["selected"]["against_random"] = against_random(final, record["control"], args.env)
        runs.append(record)
    payload = {"command": "python benchmarks/studies/closed_loop_online.py " + " ".join(args.argv),
               "env": ENV_IDS[args.env], "schemes": args.schemes if args.env == "instance" else None,
               "image_size": args.image_size, "gripper_state": args.gripper_state, "prefill": args.prefill,
               "prefill_episodes": args.prefill_episodes, "seed": args.seed, "runs": runs}
    if indiscriminate is not None:
        payload["indiscriminate"] = indiscriminate
    out = write_results("closed_loop_online", payload, out=args.results)
    _plot(runs, out.with_suffix(".png"), baselines(args.env, runs[0]["control"], args.eval_episodes))
    return payload


if __name__ == "__main__":
    main()
