"""The paper's Table 2 regenerated: instance grasping learned with Algorithm 1 under each row's goal conditioning
and label scheme, evaluated on seen and unseen objects (early stopping on seen objects, as the paper reports).

Rows (:mod:`benchmarks.ablation_rows`, each a name for ``LoopConfig`` settings): ``1``-``8`` as the paper numbers
them (rows 2-7 condition on the goal image through the critic's own CNN, row 8 on the frozen ``phi_o(g)``); ``2e``,
``3e``, ``4e``, ``5e``, ``7e`` are rows 2-7's label schemes with ``phi_o(g)`` conditioning (row 6's is row 8); ``6s``
is row 6 with the critic's own scene tower instead of grasp2vec's frozen one. Rows 1 and 8 also run the composite
goals (two goals' mean embedding, a success if either rises). The report (the table, paired differences, targets,
plots) is :mod:`benchmarks.ablation_report`.

Presets:
- ``smoke``: every Table 2 row end to end on a tiny budget (CI; under 3 minutes): the plumbing, not the figures.
- ``cpu10k``: today's table (``g2v-bench run ablation --preset cpu``): the rows ``1u``-``8u`` on this 2-core machine
  (650 bins, ~10,000 grasps a row: collection on one core beside the learner on the other), 300 trials a split and
  cell, with today's physics and grasp2vec weights.
- ``cpu3k``: the first table (200 bins, ~3,100 grasps a row, every row of the paper and its variants; the reference
  physics and ``paper44_64``). Called ``cpu`` before 1.0.0.
- ``cpu10k_paper44``: the first ~10k table (the reference physics and ``paper44_64``); ``cpu10k_fast44``: its rows
  ``1u`` and ``8u`` with today's physics (which of the two changes moved the rerun's rows).
- ``paper``: the paper's evaluation (700 trials) and a budget in the paper's range; ``--dry-run`` prints what it
  would cost here.

Each row is cached: its run folder under ``--work`` (resumed after a kill, chunk by chunk) and, once finished, its
result, trials and best checkpoint under ``ablation_<preset>/row_<key>/`` of the preset's results folder
(``benchmarks/results`` for ``cpu10k``, ``smoke`` and ``paper``; ``benchmarks/studies/results`` for the older
tables), committed: a later run does the remaining rows, ``--rows 3,6``, and the report gathers them all.

Usage:
    python benchmarks/ablation.py --preset smoke
    python benchmarks/ablation.py --preset cpu10k --rows 1u,6u,8u
    python benchmarks/ablation.py --preset cpu10k --report    # the table, the plots, the JSON from what is cached
    python benchmarks/ablation.py --preset cpu3k --report     # the first table's, in benchmarks/studies/results
    python benchmarks/ablation.py --preset paper --dry-run --workers 100      # hours with 100 collectors
    python benchmarks/ablation.py --preset paper --backend ray --workers 100 --ray-address auto   # on a cluster

Writes ``ablation_<preset>.json`` and ``.md``, ``ablation_<preset>.png`` (bars with standard errors, the paper's
figures marked) and ``ablation_<preset>_curves.png`` (each row's validation curve) into the preset's results folder.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

if __package__ in (None, ""):  # run as `python benchmarks/ablation.py`: `benchmarks` is the checkout's, not installed
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks import common  # noqa: E402
from benchmarks.ablation_report import cached_dir, gather, report  # noqa: E402
from benchmarks.ablation_rows import LABEL_ROWS, TABLE_ROWS, U_ROWS, iter_rows, row  # noqa: E402
from g2v_envs.core import DEFAULT_PHYSICS  # noqa: E402
from g2v_sb3.instance.algorithm1 import LoopConfig, run_loop, train_es_autoencoder  # noqa: E402
from g2v_sb3.representation.embedding import PRETRAINED_NAMES  # noqa: E402

#: Each preset: the rows it runs by default, the LoopConfig settings of every row and, where its rows were made
#: before a default changed, the envs' ``physics`` and the grasp2vec ``embedding`` they were made with (pinned).
PRESETS: dict[str, dict[str, Any]] = {
    "smoke": {"rows": TABLE_ROWS, "config": {
        "bins": 2, "bins_per_chunk": 1, "goal_tries": 3, "n_goals": 2, "instance_grasps": 3, "steps_per_grasp": 1.0,
        "batch_size": 8, "validate_every": 1, "val_trials": 2, "eval_trials": 2, "goals_per_eval_bin": 2,
        "ae_bins": 2, "ae_steps": 3, "cem": (16, 4, 2)}},
    # The first table (~3,100 grasps a row; called "cpu" before 1.0.0), made before 2026-12-23: its cached rows read
    # the reference physics and the grasp2vec weights paper44_64.
    "cpu3k": {"rows": [*TABLE_ROWS, *LABEL_ROWS, "6s"], "config": {
        "bins": 200, "bins_per_chunk": 10, "validate_every": 4, "val_trials": 90, "eval_trials": 300},
        "physics": "reference", "embedding": "paper44_64"},
    # Today's table: ~10k grasps a row (the offline study's second point), the refitted rows, today's physics and
    # grasp2vec weights (the rerun of the first ~10k table).
    "cpu10k": {"rows": U_ROWS, "config": {
        "bins": 650, "bins_per_chunk": 10, "validate_every": 13, "val_trials": 90, "eval_trials": 300}},
    # The first ~10k table (2026-12-21), kept as it was made: the reference physics and paper44_64.
    "cpu10k_paper44": {"rows": ["6t", *U_ROWS], "config": {
        "bins": 650, "bins_per_chunk": 10, "validate_every": 13, "val_trials": 90, "eval_trials": 300},
        "physics": "reference", "embedding": "paper44_64"},
    # Which of the two changes between those tables costs the rerun's grasps their holds (71-73 % of seen trials
    # against 79-81)? The rerun's settings with the first table's grasp2vec weights: the fast physics, paper44_64.
    "cpu10k_fast44": {"rows": ["1u", "8u"], "config": {
        "bins": 650, "bins_per_chunk": 10, "validate_every": 13, "val_trials": 90, "eval_trials": 300},
        "physics": "fast", "embedding": "paper44_64"},
    "paper": {"rows": [*TABLE_ROWS, *LABEL_ROWS, "6s"], "config": {
        "bins": 20_000, "bins_per_chunk": 50, "validate_every": 20, "val_trials": 300, "eval_trials": 700,
        "n_goals": 10, "goal_tries": 20, "n_objects": 6}},
}
#: Presets renamed since, and their names now.
RENAMED = {"cpu": "cpu3k"}
#: Rates measured here when nothing better is cached (cpu3k preset, this machine): grasps/s of one collector,
#: seconds of evaluation per trial.
DEFAULT_RATES = {"collector_grasps_per_s": 5.0, "learner_updates_per_s": 20.0, "eval_s_per_trial": 0.5}


def check_preset(preset: str) -> str:
    """``preset`` if it is one of :data:`PRESETS`.

    Raises:
        ValueError: an unknown preset, or one renamed since (saying its name now, and that today's table is
            ``cpu10k``).
    """
    if preset in RENAMED:
        raise ValueError(f"preset {preset!r} was renamed {RENAMED[preset]!r} (the ~3,100-grasp table); today's "
                         "table is 'cpu10k' (g2v-bench run ablation --preset cpu runs it)")
    if preset not in PRESETS:
        raise ValueError(f"preset {preset!r}: expected one of {sorted(PRESETS)}")
    return preset


def preset_pins(preset: str, physics: str | None = None, embedding: str | None = None) -> tuple[str, str | None]:
    """The envs' physics and the grasp2vec weights of ``preset``'s rows: the preset's pins (the settings its
    cached rows were made with), else ``physics`` (None: today's default) and ``embedding`` (None: the default of
    the image size). A setting given that differs from the preset's pin is an error: those rows are another table.
    """
    spec = PRESETS[check_preset(preset)]
    for name, given in (("physics", physics), ("embedding", embedding)):
        pinned = spec.get(name)
        if given is not None and pinned is not None and given != pinned:
            raise ValueError(f"preset {preset!r} is made with {name} {pinned!r} (its cached rows), not {given!r}: "
                             f"leave --{name} out, or run a preset without that pin (e.g. 'cpu10k')")
    return (spec.get("physics") or physics or DEFAULT_PHYSICS), (spec.get("embedding") or embedding)


def preset_config(preset: str, key: str, seed: int = 0, physics: str | None = None,
                  embedding: str | None = None) -> LoopConfig:
    """The LoopConfig of row ``key`` under ``preset``, with the envs' ``physics`` and the shipped grasp2vec
    weights ``embedding`` (None: the preset's pins, else today's defaults; see :func:`preset_pins`).
    """
    physics, embedding = preset_pins(preset, physics, embedding)
    return LoopConfig(**row(key).settings(), seed=seed, physics=physics, embedding=embedding,
                      **PRESETS[preset]["config"])


def same_settings(cached: dict[str, Any], config: LoopConfig) -> str | None:
    """The first setting in which a cached row's config differs from ``config`` (None: the same run).

    A row cached before runs named their settings (``"row": key`` where ``name``, ``conditioning``, ``labels``...
    are now) is compared on the settings it holds: its key, which is its folder's, fixed the rest.
    """
    mine = config.to_dict()
    if "row" in cached and "name" not in cached:
        cached = {k: v for k, v in cached.items() if k != "row"}
        mine = {k: v for k, v in mine.items() if k in cached}
    else:
        cached = LoopConfig.with_defaults(cached)
    for k in sorted(set(cached) | set(mine)):
        if cached.get(k) != mine.get(k):
            return f"{k}={cached.get(k)!r}, not {mine.get(k)!r}"
    return None


def run_row(preset: str, key: str, work: Path, workers: int, seed: int, results: Path | None = None,
            backend: str = "local", ray_address: str | None = None, physics: str | None = None,
            embedding: str | None = None) -> dict[str, Any]:
    """Run (or resume, or read back) one row; a finished row's files are copied to the results folder
    (``results``, else the preset's: :func:`~benchmarks.ablation_report.preset_results`).

    ``workers`` collectors (0: one, in this process) on ``backend`` (``"local"`` processes or ``"ray"`` actors,
    on ``ray_address``'s cluster if given). The collector count is part of a row's settings (it sets which
    weights each chunk is collected with); the backend is not.
    """
    config = preset_config(preset, key, seed, physics, embedding)
    cache = cached_dir(preset, key, results)
    if (cache / "result.json").exists():
        result = json.loads((cache / "result.json").read_text())
        difference = same_settings(result["config"], config)
        if difference is not None:
            raise ValueError(f"{cache} holds row {key} made with other settings ({difference}): delete that folder "
                             "to rerun it, or run with the settings it was made with")
        made_with = int(result["rates"].get("collectors", 1))
        if made_with != max(workers, 1):
            raise ValueError(f"{cache} holds row {key} made with {made_with} collector(s), not {max(workers, 1)}: "
                             f"run with --workers {made_with}, or delete that folder to rerun it")
        print(f"row {key}: cached ({cache})")
        return result
    out = work / preset / f"row_{key}"
    ae = None
    if config.uses_autoencoder:
        t0 = time.perf_counter()
        ae = train_es_autoencoder(config, work / preset / f"autoencoder_seed{seed}.pt")
        print(f"row {key}: autoencoder ready ({time.perf_counter() - t0:.0f} s)")
    t0 = time.perf_counter()
    result = run_loop(config, out, workers=workers, autoencoder_path=ae, backend=backend, ray_address=ray_address)
    spec = row(key)
    result.update(row=key, title=spec.title, labels=spec.labels_name, paper=spec.paper)
    result.setdefault("wall_s", time.perf_counter() - t0)
    result.setdefault("commit", common.git_commit())
    result.setdefault("dirty", common.git_dirty())
    result.setdefault("date", time.strftime("%Y-%m-%d"))
    (out / "result.json").write_text(json.dumps(common.portable(result), indent=1))
    cache.mkdir(parents=True, exist_ok=True)
    for name in ["result.json", "best.pt", *(p.name for p in out.glob("trials_*.json"))]:
        shutil.copy2(out / name, cache / name)
    return result


def dry_run(preset: str, keys: list[str], workers: int) -> str:
    """What ``preset`` would cost with ``workers`` collectors, from the rates measured here (the cpu3k rows): the
    collectors' grasps/s (each), the learner's updates/s and the evaluation's seconds a trial.
    """
    rates = dict(DEFAULT_RATES)
    measured = gather("cpu3k")
    if measured:
        grasp_rates = [r["rates"]["collector_grasps_per_s"] for r in measured.values()]
        update_rates = [r["rates"]["learner_updates_per_s"] for r in measured.values()]
        eval_rates = [r["rates"]["eval_s"] / max(1, sum(r[n]["n"] for n in r if n.endswith("seen")))
                      for r in measured.values()]
        rates = {"collector_grasps_per_s": float(np.median(grasp_rates)),
                 "learner_updates_per_s": float(np.median(update_rates)),
                 "eval_s_per_trial": float(np.median(eval_rates)) * 2}  # two splits ran side by side
    n = max(workers, 1)
    lines, total = [], 0.0
    for key in keys:
        c = preset_config(preset, key)
        grasps = c.bins * (min(c.goal_tries, c.n_goals + 2) + c.instance_grasps)
        collect_h = grasps / rates["collector_grasps_per_s"] / n / 3600
        learn_h = grasps * c.steps_per_grasp / rates["learner_updates_per_s"] / 3600
        val_h = c.val_trials * (c.n_chunks // c.validate_every) * rates["eval_s_per_trial"] / 3600
        evals = c.eval_trials * 2 * (2 if c.composite else 1)
        eval_h = evals * rates["eval_s_per_trial"] / 3600
        refit_h = c.refit_steps / rates["learner_updates_per_s"] / 3600  # after the last chunk: nothing beside it
        loop_h = max(collect_h, learn_h + val_h) + refit_h  # collectors and learner work side by side
        total += loop_h + eval_h
        bound = "collectors" if collect_h >= learn_h + val_h else "learner"
        refit = f", then a refit of {c.refit_steps:,} steps {refit_h:.1f} h" if c.refit_steps else ""
        lines.append(f"row {key}: ~{grasps:,} grasps: collection {collect_h:.1f} h with {n} collector(s), learning "
                     f"{learn_h:.1f} h + validation {val_h:.1f} h ({bound}-bound){refit}, {evals:,} evaluation "
                     f"trials ({eval_h:.1f} h)")
    lines.append(f"total ~{total:.1f} h with {n} collector(s) at {rates['collector_grasps_per_s']:.1f} grasps/s each, "
                 f"{rates['learner_updates_per_s']:.0f} learner updates/s and {rates['eval_s_per_trial']:.2f} s an "
                 f"evaluation trial (measured here{'' if measured else ': defaults, no cpu3k rows cached yet'}); "
                 "one learner, whatever the number of collectors.")
    return "\n".join(lines)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The command line (errors name the bad value and the choices)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter,
                                parents=[common.parent_parser(seed=0, results=None, results_help=(
                                    "the preset's: benchmarks/results for cpu10k, smoke and paper, "
                                    "benchmarks/studies/results for the older tables"))])
    p.add_argument("--preset", default="smoke", help=f"one of {sorted(PRESETS)}")
    p.add_argument("--rows", default=None, help="comma-separated row keys (default: the preset's rows)")
    p.add_argument("--work", type=Path, default=Path("out/ablation"), help="run folders (resumable)")
    p.add_argument("--workers", type=int, default=1,
                   help="collectors beside the learner (1: the second core); 0: one process")
    p.add_argument("--backend", default="local", choices=("local", "ray"),
                   help="collectors as spawned processes (local) or Ray actors (ray)")
    p.add_argument("--ray-address", default=None, help="join this running Ray cluster (--backend ray); "
                   "default: start a local one")
    common.add_physics_flag(p, default=None, help="the envs' physics (default: the preset's, else today's)")
    p.add_argument("--embedding", default=None, choices=sorted(PRETRAINED_NAMES),
                   help="the shipped grasp2vec weights the rows read (default: the preset's, else the default "
                        "64 px ones; presets 'cpu3k', 'cpu10k_paper44' and 'cpu10k_fast44' are made with "
                        "'paper44_64')")
    p.add_argument("--dry-run", action="store_true", help="print the preset's estimated cost, run nothing")
    p.add_argument("--report", action="store_true", help="only write the report from the cached rows")
    args = p.parse_args(argv)
    try:
        check_preset(args.preset)
    except ValueError as e:
        p.error(f"--preset: {e}")
    try:
        args.rows = [r.key for r in iter_rows(args.rows)] if args.rows else list(PRESETS[args.preset]["rows"])
    except ValueError as e:
        p.error(f"--rows: {e}")
    if args.workers < 0:
        p.error(f"--workers {args.workers}: expected 0 (one process) or a number of collectors")
    try:
        preset_pins(args.preset, args.physics, args.embedding)
    except ValueError as e:
        p.error(str(e))
    if args.ray_address is not None and args.backend != "ray":
        p.error(f"--ray-address {args.ray_address}: goes with --backend ray")
    return args


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the requested rows (or the dry run), then write the report; returns the report's summary."""
    args = parse_args(argv)
    if args.dry_run:
        text = dry_run(args.preset, args.rows, args.workers)
        print(text)
        return {"dry_run": text}
    if not args.report:
        for key in args.rows:
            t0 = time.perf_counter()
            r = run_row(args.preset, key, args.work, args.workers, args.seed, args.results, args.backend,
                        args.ray_address, args.physics, args.embedding)
            print(f"row {key} done in {time.perf_counter() - t0:.0f} s: seen {100 * r['seen']['success']:.1f} %, "
                  f"unseen {100 * r['unseen']['success']:.1f} %", flush=True)
    return report(args.preset, args.results)


if __name__ == "__main__":
    main(sys.argv[1:])
