"""Instance grasping with no policy training: localise the goal with grasp2vec, grasp there, check, retry.

Each trial: a fresh bin of 6 objects (seed per trial, the same bins for every configuration of a split); the goal
comes from an outcome image, as in the paper's real-robot experiment and Algorithm 1: the scripted grasper lifts
an object of the bin (kept only if it lifted exactly one), it is dropped back, and its outcome image is the goal;
then :class:`g2v_sb3.instance.localise.LocalisingGrasper` has up to 5 grasps. Reported per configuration:
instance success with retries and with 1 attempt, wrong objects kept, attempts used, seconds a trial (one core),
and where failed trials' attempts went (the heatmap's peak off the goal, a grasp that held nothing or another
object, the goal rejected by the similarity check, a wrong object kept).

Configurations: ``LocalisingGrasper`` as it comes (the critic planner: the grasp critic's choice among the depth
segments' candidates on the heatmap's blob; the keep check on the outcome's colours and the goal's heatmap peak
leaving the bin, since 1.2.0) with the default 64 px and 96 px weights (the main rows, ``default_<size>px``); the
same without steering later heatmaps away from dropped objects (``avoid_rejected=0``, 64 px); the heatmap-only
planner and the depth planner (the default before 1.0.0; 64 px); the paper's keep check, the cosine of the
outcome's and the goal's embeddings at 0.7 (``cosine_check_64px``, the default before 1.2.0), and other thresholds
of it (64 px; fewer trials); composite goals (the average of two goals' embeddings, success if either object is
kept).

Usage: ``python benchmarks/localise_grasp.py --trials 300 --workers 2`` (about 25 minutes on 2 cores).
Writes ``benchmarks/results/localise_grasp.json`` and ``localise_grasp.md``.

Paired differences between rows of earlier runs, without running them again (``--pairs FILE ... --row NAME
--against NAME ...``): every row records its trials by bin seed, and the same seed (at the same ``--seed-offset``)
is the same bin and goal in every run, so a new candidate pairs with rows of earlier runs trial by trial. For each
split and each ``--against`` row, it prints (and writes to ``--out``, where given) the mean difference of success
within 5 grasps and of success at the first grasp, +- one standard error, in points
(:func:`benchmarks.common.paired_difference`)::

    python benchmarks/localise_grasp.py --pairs benchmarks/results/localise_grasp.json OTHER.json
        --row mixloc32k_64_critic_0.70 --against paper44_64_critic_0.65
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

if __package__ in (None, ""):  # run as `python benchmarks/<name>.py`: `benchmarks` is the checkout's, not installed
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import g2v_envs  # noqa: F401  (registers the ids)
from benchmarks.common import (
    RESULTS_DIR,
    add_physics_flag,
    paired_difference,
    parent_parser,
    portable,
    results_path,
    write_results,
)
from g2v_envs.core import DEFAULT_PHYSICS
from g2v_envs.scripted import reset_with_outcome_goals
from g2v_sb3.instance.localise import DEFAULT_KEEP_CHECK, DEFAULT_PLANNER, KEEP_CHECKS, LocalisingGrasper, Trial
from g2v_sb3.representation.embedding import Grasp2Vec

RESULTS = RESULTS_DIR
SPLITS = {"train": "seen", "test": "novel"}
#: The main rows' name: ``LocalisingGrasper`` with its defaults (``default_64px``, ``default_96px``).
MAIN = "default"
#: The paper's figures (instance success, %): real-robot localisation + indiscriminate grasping with retries;
#: composite goals with its trained (row 8) policy in simulation.
PAPER = {"localise_retry": {"train": 80.8, "test": 62.9}, "composite": {"train": 51.9, "test": 42.9}}
#: Bin seeds: trial t of split s uses SEEDS[s] + t.
SEEDS = {"train": 10_000, "test": 20_000}


@dataclass(frozen=True)
class Config:
    """One row: what to run and on how many trials."""

    name: str
    split: str
    image_size: int = 64
    planner: str = DEFAULT_PLANNER
    threshold: float = 0.7
    n_goals: int = 1
    n_trials: int = 300
    n_objects: int = 6
    avoid_rejected: float = 0.5
    model: str = ""  # a checkpoint; "" is the shipped weights of image_size
    check_model: str = ""  # a checkpoint whose outcome tower makes the keep check; "" is the model's own
    seed_offset: int = 0  # added to SEEDS (a second, untouched range of bins)
    physics: str = DEFAULT_PHYSICS  # the env's (g2v_envs.core.PHYSICS; "reference": the figures before 2026-12-23)
    hold_power: float = 1.0  # the critic planner's exponent on P(hold) (LocalisingGrasper's hold_power)
    keep_check: str = DEFAULT_KEEP_CHECK  # LocalisingGrasper's keep_check ("cosine": the paper's, at threshold)


def _attempt_class(trial: Trial, k: int) -> str:
    a = trial.attempts[k]
    goals = set(trial.goal_objects)
    if a.kept:
        return "kept_goal" if set(a.held_objects) & goals else "kept_wrong"
    if a.seed_object not in goals:
        return "peak_off_goal"
    if not a.grasp_success:
        return "held_nothing"
    if not set(a.held_objects) & goals:
        return "held_other"
    return "goal_rejected"


def run_config(config: Config) -> dict[str, Any]:
    """Run one configuration's trials; returns its summary (and per-trial records)."""
    torch.set_num_threads(1)
    env = gym.make("g2v/KukaInstanceGrasp-v0", object_split=config.split, image_size=config.image_size,
                   outcome_size=64, n_objects=config.n_objects, control="pose", depth=True, after_grasp="return",
                   physics=config.physics)
    model = Grasp2Vec.load(config.model) if config.model else Grasp2Vec.pretrained(image_size=config.image_size)
    grasper = LocalisingGrasper(model, threshold=config.threshold, planner=config.planner,
                                avoid_rejected=config.avoid_rejected,
                                check_model=Grasp2Vec.load(config.check_model) if config.check_model else None,
                                hold_power=config.hold_power, keep_check=config.keep_check)
    trials, seconds, seeds, skipped = [], [], [], 0
    for t in range(config.n_trials):
        seed = SEEDS[config.split] + config.seed_offset + t
        start_trial = reset_with_outcome_goals(env, seed, config.n_goals)
        if start_trial is None:
            skipped += 1
            continue
        obs, info, images, ids = start_trial
        start = time.perf_counter()
        trial = grasper.run(env, obs, info, goal_images=np.stack(images), goal_objects=ids)
        seconds.append(time.perf_counter() - start)
        trials.append(trial)
        seeds.append(seed)
    env.close()
    n = len(trials)
    failed = [tr for tr in trials if not tr.success]
    where = Counter(_attempt_class(tr, k) for tr in failed for k in range(tr.n_attempts))
    attempts = Counter(_attempt_class(tr, k) for tr in trials for k in range(tr.n_attempts))
    sims_goal = [a.similarity for tr in trials for a in tr.attempts
                 if a.grasp_success and set(a.held_objects) & set(tr.goal_objects)]
    sims_other = [a.similarity for tr in trials for a in tr.attempts
                  if a.grasp_success and not set(a.held_objects) & set(tr.goal_objects)]
    return {
        "config": asdict(config),
        "n_trials": n,
        "skipped_no_goal": skipped,
        "success": float(np.mean([tr.success for tr in trials])),
        "success_1_attempt": float(np.mean([tr.success_within(1) for tr in trials])),
        "wrong_kept": float(np.mean([tr.wrong_kept for tr in trials])),
        "wrong_kept_1_attempt": float(np.mean([tr.wrong_within(1) for tr in trials])),
        "attempts": float(np.mean([tr.n_attempts for tr in trials])),
        "seconds_per_trial": float(np.mean(seconds)),
        "grasps_that_held_something": float(np.mean([a.grasp_success for tr in trials for a in tr.attempts])),
        "peak_on_goal_first_attempt": float(np.mean([tr.attempts[0].seed_object in tr.goal_objects
                                                     for tr in trials])),
        "attempts_by_class": {k: v / max(1, sum(attempts.values())) for k, v in sorted(attempts.items())},
        "failed_trials_attempts_by_class": dict(sorted(where.items())),
        "similarity_goal_held_median": float(np.median(sims_goal)) if sims_goal else None,
        "similarity_other_held_median": float(np.median(sims_other)) if sims_other else None,
        # Per trial, for paired comparisons between rows (the same seed is the same bin and goal):
        # [seed, success, wrong kept, attempts].
        "trials": [[s, int(tr.success), int(tr.wrong_kept), tr.n_attempts]
                   for s, tr in zip(seeds, trials, strict=True)],
    }


def configs(args: argparse.Namespace) -> list[Config]:
    """Every row the arguments ask for."""
    rows = []
    off = {"seed_offset": args.seed_offset, "physics": args.physics}
    for size in args.sizes:
        for split in SPLITS:
            rows.append(Config(f"{MAIN}_{size}px", split, size, n_trials=args.trials, **off))
    for spec in args.candidate:
        name, path, threshold, check = candidate_spec(spec, args.candidate_threshold)
        for split in SPLITS:
            rows.append(Config(name, split, planner=args.candidate_planner, threshold=threshold,
                               n_trials=args.trials, model=path, check_model=check,
                               keep_check="cosine" if check else args.candidate_keep_check,
                               hold_power=args.candidate_hold_power, **off))
    for split in SPLITS:
        if args.ablation_trials:
            rows.append(Config("no_avoid_rejected_64px", split, avoid_rejected=0.0, n_trials=args.ablation_trials,
                               **off))
        if args.planner_trials:
            rows.append(Config("heatmap_planner_64px", split, planner="heatmap", n_trials=args.planner_trials, **off))
        if args.depth_trials:
            rows.append(Config("depth_planner_64px", split, planner="depth", n_trials=args.depth_trials, **off))
        if args.cosine_trials:
            rows.append(Config("cosine_check_64px", split, keep_check="cosine", n_trials=args.cosine_trials, **off))
        for thr in args.thresholds if args.curve_trials else ():
            rows.append(Config(f"threshold_{thr:.2f}_64px", split, threshold=thr, n_trials=args.curve_trials,
                               keep_check="cosine", **off))
        if args.composite_trials:
            rows.append(Config("composite_64px", split, n_goals=2, n_trials=args.composite_trials, **off))
    return rows


def successes(row: dict[str, Any]) -> dict[int, float]:
    """A row's success per trial, keyed by the trial's bin seed (the same seed is the same bin and goal in every
    row, so two rows pair on it: :func:`benchmarks.common.paired_difference`).
    """
    return {seed: float(success) for seed, success, *_ in row["trials"]}


def markdown(results: list[dict[str, Any]], reference: str = f"{MAIN}_64px") -> str:
    """The results as one table, seen and novel side by side, with the paper's figures and each row's success
    against the reference row on the same trials.
    """
    by = {(r["config"]["name"], r["config"]["split"]): r for r in results}
    names = list(dict.fromkeys(r["config"]["name"] for r in results))
    lines = ["| configuration | trials (seen / novel) | success, 5 attempts | success, 1 attempt | wrong kept | "
             f"attempts | s a trial | vs {reference}, paired | paper |", "|---|---|---|---|---|---|---|---|---|"]
    for name in names:
        cells = [by.get((name, s)) for s in SPLITS]
        if not all(cells):
            continue
        seen, novel = cells  # type: ignore[misc]
        paper = PAPER["composite" if name.startswith("composite") else "localise_retry"]
        paper_cell = f"{paper['train']} / {paper['test']}"
        paired = "-"
        refs = [by.get((reference, s)) for s in SPLITS]
        if name != reference and not name.startswith("composite") and all(refs):
            try:
                diffs = [paired_difference(successes(r), successes(ref))  # type: ignore[arg-type]
                         for r, ref in zip(cells, refs, strict=True)]
                paired = " / ".join(f"{100 * m:+.1f} +- {100 * se:.1f}" for m, se, _ in diffs)
            except ValueError:  # fewer than 2 trials pair with the reference's (a tiny --*-trials): no figure
                paired = "-"

        def pair(key: str, r1: dict = seen, r2: dict = novel) -> str:
            return f"{100 * r1[key]:.1f} / {100 * r2[key]:.1f}"

        lines.append(f"| {name} | {seen['n_trials']} / {novel['n_trials']} | **{pair('success')}** | "
                     f"{pair('success_1_attempt')} | {pair('wrong_kept')} | {seen['attempts']:.2f} / "
                     f"{novel['attempts']:.2f} | {seen['seconds_per_trial']:.2f} / {novel['seconds_per_trial']:.2f}"
                     f" | {paired} | {paper_cell} |")
    lines.append("")
    lines.append("Paper: real-robot localisation + indiscriminate grasping with retries (80.8 / 62.9); composite goals "
                 "with its trained policy in simulation (51.9 / 42.9). Figures in %, seen / novel objects. Paired: "
                 "success minus the reference row's on the trials both ran (same bins and goals), +- one standard "
                 "error.")
    return "\n".join(lines) + "\n"


def per_trial(row: dict[str, Any]) -> dict[str, dict[int, float]]:
    """A row's success within its grasps and at the first grasp, per bin seed (trials are ``[seed, success,
    wrong_kept, attempts]``).
    """
    return {"success": {int(t[0]): float(t[1]) for t in row["trials"]},
            "first_grasp": {int(t[0]): float(t[1] and t[3] == 1) for t in row["trials"]}}


def load_rows(files: list[str]) -> dict[tuple[str, str, int], dict[str, Any]]:
    """Every row of the files by (name, split, seed offset); a row in several files is read from the first."""
    rows: dict[tuple[str, str, int], dict[str, Any]] = {}
    for path in files:
        for r in json.loads(Path(path).read_text())["results"]:
            c = r["config"]
            rows.setdefault((c["name"], c["split"], int(c.get("seed_offset", 0))), r)
    return rows


def pairs(files: list[str], row: str, against: list[str], seed_offset: int = 0) -> dict[str, Any]:
    """``row`` minus each ``against`` row of earlier runs' files, per split and figure: ``[mean, se, n]`` in points.

    Raises:
        ValueError: a row missing from the files for a split at that seed offset (naming it).
    """
    rows = load_rows(files)
    out: dict[str, Any] = {}
    for name in [row, *against]:
        for split in SPLITS:
            if (name, split, seed_offset) not in rows:
                raise ValueError(f"row {name!r} ({split}, seed offset {seed_offset}) is in none of {files}")
    for other in against:
        out[other] = {}
        for split, label in SPLITS.items():
            a, b = per_trial(rows[(row, split, seed_offset)]), per_trial(rows[(other, split, seed_offset)])
            out[other][label] = {}
            for figure in ("success", "first_grasp"):
                mean, se, n = paired_difference(a[figure], b[figure])
                out[other][label][figure] = [round(100 * mean, 2), round(100 * se, 2), n]
    return out


def pairs_report(args: argparse.Namespace) -> dict[str, Any]:
    """The ``--pairs`` mode: print the pairs and write them (to ``--out`` only where given); returns them."""
    result = pairs(args.pairs, args.row, args.against, args.seed_offset)
    for other, by_split in result.items():
        cells = ", ".join(f"{s} {f.replace('_', ' ')} {m:+.1f} +- {se:.1f} (n={n})"
                          for s, figs in by_split.items() for f, (m, se, n) in figs.items())
        print(f"{args.row} - {other}: {cells}")
    report = {"command": "python benchmarks/localise_grasp.py " + " ".join(args.argv), "row": args.row,
              "seed_offset": args.seed_offset, "points": "mean, standard error, trials paired", "against": result}
    if args.out:
        Path(args.out).write_text(json.dumps(portable(report), indent=1) + "\n")
    return report


def main(args: argparse.Namespace) -> Any:
    """Run every configuration (``--workers`` at a time), print and write the results (a list of rows); with
    ``--pairs``, the paired differences of earlier runs' rows instead (:func:`pairs_report`).
    """
    if args.pairs:
        return pairs_report(args)
    rows = configs(args)
    print(f"{len(rows)} configurations, {sum(r.n_trials for r in rows)} trials, {args.workers} worker(s)")
    results = list(args.reference_rows)  # read (and checked) once, by parse
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        for config, result in zip(rows, pool.map(run_config, rows), strict=True):
            results.append(result)
            print(f"{config.name:>24} {SPLITS[config.split]:>5}: success {result['success']:.3f} (1 attempt "
                  f"{result['success_1_attempt']:.3f}), wrong kept {result['wrong_kept']:.3f}, attempts "
                  f"{result['attempts']:.2f}, {result['seconds_per_trial']:.2f} s a trial, n={result['n_trials']}",
                  flush=True)
    out = write_results("localise_grasp", {"command": "python benchmarks/localise_grasp.py " + " ".join(args.argv),
                                           "date": time.strftime("%Y-%m-%d"), "results": results}, out=args.out)
    table = markdown(results, results[0]["config"]["name"] if args.reference_rows else f"{MAIN}_64px")
    out.with_suffix(".md").write_text(table)
    print(table)
    return results


def candidate_spec(spec: str, default_threshold: float) -> tuple[str, str, float, str]:
    """``NAME=CHECKPOINT[,CHECK_CHECKPOINT][@THRESHOLD]`` -> (name, checkpoint, keep threshold, the checkpoint of
    the keep check, "" for the first's own).

    Raises:
        ValueError: no name, no such file, or a threshold that is not a cosine.
    """
    name, _, rest = spec.partition("=")
    paths, at, thr = rest.rpartition("@") if "@" in rest else (rest, "", "")
    path, _, check = paths.partition(",")
    try:
        threshold = float(thr) if at else default_threshold
    except ValueError:
        threshold = float("nan")
    if not name or not Path(path).is_file() or (check and not Path(check).is_file()) or not -1.0 <= threshold <= 1.0:
        raise ValueError(f"--candidate {spec!r}: expected NAME=CHECKPOINT of an existing file, optionally followed "
                         "by ,CHECKPOINT (an existing file: the keep check's model) and @THRESHOLD (a keep threshold "
                         "in [-1, 1])")
    return name, path, threshold, check


def reference_rows(path: str, seed_offset: int, name: str = f"{MAIN}_64px") -> list[dict[str, Any]]:
    """The ``name`` rows (seen and novel) of an earlier run of this script, to pair against without running them
    again: the simulation is deterministic, so the same seeds give the same trials (each row is marked with the file
    it came from).

    Raises:
        ValueError: the file has no such row for both splits at this seed offset.
    """
    results = json.loads(Path(path).read_text())["results"]
    if name == f"{MAIN}_64px" and not any(r["config"]["name"] == name for r in results):
        name = "depth_64px"  # the main rows of runs before 1.0.0 (the depth planner, then the default)
    rows = [r for r in results if r["config"]["name"] == name and r["config"].get("seed_offset", 0) == seed_offset]
    if sorted(r["config"]["split"] for r in rows) != sorted(SPLITS):
        raise ValueError(f"--reference {path}: expected its {name} rows of both splits at seed offset {seed_offset}, "
                         f"found {len(rows)}")
    return [{**r, "copied_from": str(path)} for r in rows]


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    """Command-line arguments."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], parents=[parent_parser()])
    p.add_argument("--trials", type=int, default=300, help="trials of each main row (a split, a weight size)")
    p.add_argument("--sizes", type=int, nargs="*", default=[64, 96], choices=[64, 96],
                   help="shipped weights (none: no depth_* rows; pair with --reference)")
    p.add_argument("--reference", default=None,
                   help="an earlier run's JSON whose default_64px rows (at the same --seed-offset) the other rows pair "
                        "against, instead of running them (needs --sizes without 64)")
    p.add_argument("--ablation-trials", type=int, default=300,
                   help="trials of the 64 px row without avoid_rejected (0: skip)")
    p.add_argument("--planner-trials", type=int, default=300, help="trials of the heatmap-only planner (0: skip)")
    p.add_argument("--depth-trials", type=int, default=300,
                   help="trials of the depth planner (the default before 1.0.0: the depth segment under the heatmap's "
                        "peak; 0: skip)")
    p.add_argument("--cosine-trials", type=int, default=300,
                   help="trials of the paper's keep check (the cosine at 0.7; the default before 1.2.0; 0: skip)")
    p.add_argument("--curve-trials", type=int, default=100,
                   help="trials per other threshold of the cosine check (0: skip)")
    p.add_argument("--thresholds", type=float, nargs="+", default=[0.6, 0.8, 0.9])
    p.add_argument("--composite-trials", type=int, default=150, help="trials of composite goals (0: skip)")
    p.add_argument("--candidate", nargs="*", default=[], metavar="NAME=CHECKPOINT[,CHECK_CHECKPOINT][@THRESHOLD]",
                   help="extra rows: a 64 px embedding checkpoint (and another whose outcome tower makes the keep "
                        "check), --trials a split, with --candidate-planner and its keep threshold (default "
                        "--candidate-threshold), paired against default_64px")
    p.add_argument("--candidate-planner", default="critic", choices=["depth", "heatmap", "critic"])
    p.add_argument("--candidate-threshold", type=float, default=0.7)
    p.add_argument("--candidate-keep-check", default=DEFAULT_KEEP_CHECK, choices=list(KEEP_CHECKS),
                   help="the candidates' keep check (a candidate with a check model: 'cosine')")
    p.add_argument("--candidate-hold-power", type=float, default=1.0,
                   help="the candidates' critic-planner exponent on P(hold) (LocalisingGrasper's hold_power)")
    p.add_argument("--seed-offset", type=int, default=0,
                   help="added to every trial's bin seed (10000 + t seen, 20000 + t novel): a second range of bins")
    add_physics_flag(p)
    p.add_argument("--workers", type=int, default=2, help="processes (one core each)")
    p.add_argument("--out", default=None, help="the JSON (default: localise_grasp.json in --results; and .md; with "
                   "--pairs: print only)")
    pairing = p.add_argument_group("paired differences between rows of earlier runs (no trials run)")
    pairing.add_argument("--pairs", nargs="+", default=None, metavar="FILE", help="localise_grasp.py result JSONs")
    pairing.add_argument("--row", default=None, help="the row compared")
    pairing.add_argument("--against", nargs="+", default=None, metavar="ROW", help="the rows it is compared with")
    args = p.parse_args(argv)
    args.argv = list(argv) if argv is not None else sys.argv[1:]
    if args.pairs is not None or args.row is not None or args.against is not None:
        if not (args.pairs and args.row and args.against):
            p.error("--pairs, --row and --against go together: the files, the row compared and the rows it is "
                    "compared with")
        try:
            pairs(args.pairs, args.row, args.against, args.seed_offset)
        except (OSError, ValueError, KeyError) as e:
            p.error(str(e))
        return args
    args.out = str(args.out or results_path("localise_grasp", args.results))
    for spec in args.candidate:
        try:
            candidate_spec(spec, args.candidate_threshold)
        except ValueError as e:
            p.error(str(e))
    for name in ("trials", "ablation_trials", "planner_trials", "depth_trials", "cosine_trials", "curve_trials",
                 "composite_trials"):
        if getattr(args, name) < 0:
            p.error(f"--{name.replace('_', '-')}={getattr(args, name)}: expected a count >= 0")
    if args.trials < 1 or args.workers < 1:
        p.error(f"--trials={args.trials} and --workers={args.workers}: expected integers >= 1")
    if args.reference and 64 in args.sizes:
        p.error("--reference replaces the default_64px rows: pass --sizes without 64 (e.g. --sizes with no value)")
    args.reference_rows = []
    if args.reference:
        try:
            args.reference_rows = reference_rows(args.reference, args.seed_offset)
        except (OSError, ValueError, KeyError) as e:
            p.error(str(e))
    return args


if __name__ == "__main__":
    main(parse())
