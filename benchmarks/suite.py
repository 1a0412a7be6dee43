"""``g2v-bench``: the suite, one script a table or headline figure of the front page, each run with the arguments
of a preset, and one report.

The suite is the top of ``benchmarks/``: ``throughput``, ``collect_throughput``, ``buffer_memory``,
``embedding_table`` (Table 1), ``localise_grasp``, ``grasp_hold``, ``ablation`` (Table 2), ``table2_eval``,
``sb3_door``, ``learning_curves``, ``closed_loop_ceiling``, ``closed_loop_learning`` and ``distributed_loop``.
Research probes live in ``benchmarks/studies/``.

Presets:

- ``smoke``: tiny arguments that run each benchmark end to end in seconds (the plumbing, not the figures), into a
  temporary folder (or ``--results DIR``), never into ``benchmarks/results``;
- ``cpu``: the arguments that made today's ``benchmarks/results/*.json`` (each script's defaults, but for the
  few noted in ``g2v-bench list``; ``ablation`` runs its preset ``cpu10k``, today's Table 2);
- ``paper``: larger budgets where a larger budget changes the figure (the learning benchmarks, the instance
  grasping trials, ``ablation``'s paper preset), else the cpu arguments; written to ``benchmarks/results/paper/``
  (``ablation`` names its files by preset and writes to ``benchmarks/results``).

Every benchmark runs as its own process (``python benchmarks/NAME.py ...``, from the checkout's root), as it does
alone: several pin themselves to one core or own PyBullet's default client.

Example:
    ``g2v-bench list``; ``g2v-bench run throughput buffer_memory --preset smoke``; ``g2v-bench run all --preset
    cpu --dry-run``; ``g2v-bench report``.
"""

from __future__ import annotations

import argparse
import collections
import os
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, NamedTuple

if __package__ in (None, ""):  # run as `python benchmarks/<name>.py`: `benchmarks` is the checkout's, not installed
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.common import REPO_ROOT, RESULTS_DIR

PRESETS = ("smoke", "cpu", "paper")
SCRIPTS = Path(__file__).resolve().parent
#: The default 64 px embedding and the paper-faithful one, by name (``Grasp2Vec.pretrained(name=...)``; named here,
#: not imported, so that ``g2v-bench list`` loads no torch).
SHIPPED_64, PAPER_64 = "mixloc32k_64", "paper44_64"
#: How the cpu and paper presets' data folders are made (the README's commands).
DATA_COMMANDS = {
    "out/data/seen_fast": "g2v-collect --out out/data/seen_fast --n-grasps 2000 --split train --workers 2 --seed 37 "
                          "--n-objects 6 --grasps-per-bin 10",
    "out/data/test_fast": "g2v-collect --out out/data/test_fast --n-grasps 2000 --split test --workers 2 --seed 31",
}
#: The smoke preset's own tiny collections under ``WORK/data`` (folder: split, triplets, seed), as in the tests.
SMOKE_DATA = {"train": ("train", 12, 4), "test": ("test", 6, 5), "seen_fresh": ("train", 6, 7)}
SMOKE_DATA_COST_S = 5.0


class Costs(NamedTuple):
    """Estimated wall-clock seconds of a benchmark per preset, on this project's 2-core machine."""

    smoke: float
    cpu: float
    paper: float


@dataclass(frozen=True)
class Benchmark:
    """One benchmark script and the arguments each preset gives it.

    Arguments may name ``{work}`` (the run's work folder) and ``{preset}`` (the script's own preset for the
    suite's: :attr:`script_presets`); every run adds ``--results DIR``.

    Attributes:
        name: the script's stem, ``benchmarks/<name>.py``.
        measures: what it measures, one line.
        costs: estimated seconds per preset.
        smoke: the smoke preset's arguments.
        cpu: the cpu preset's arguments (the defaults unless noted).
        paper: the paper preset's arguments; None: the cpu ones.
        outputs: the JSON files it writes into the results folder.
        needs: folders the cpu and paper presets read (relative to the checkout's root).
        uses_smoke_data: its smoke run reads the smoke collections (``{work}/data``).
        has_seed: it takes ``--seed``.
        note: said after its line in ``g2v-bench list``.
        script_presets: the script's own preset for a suite preset, where its name differs (``{preset}``).
    """

    name: str
    measures: str
    costs: Costs
    smoke: tuple[str, ...]
    cpu: tuple[str, ...] = ()
    paper: tuple[str, ...] | None = None
    outputs: tuple[str, ...] = ()
    needs: tuple[str, ...] = ()
    uses_smoke_data: bool = False
    has_seed: bool = False
    note: str = ""
    script_presets: tuple[tuple[str, str], ...] = ()

    def arguments(self, preset: str) -> tuple[str, ...]:
        """The arguments of ``preset`` (templates not yet filled)."""
        if preset == "smoke":
            return self.smoke
        if preset == "paper" and self.paper is not None:
            return self.paper
        return self.cpu

    def script_preset(self, preset: str) -> str:
        """The script's own preset for the suite's ``preset`` (``ablation``: cpu -> cpu10k)."""
        return dict(self.script_presets).get(preset, preset)


#: Table 1's grasps: fresh collections, no bin of which either model trained on (seen and novel objects).
_EMBEDDING_DATA = ("out/data/seen_fast", "out/data/test_fast")
BENCHMARKS: tuple[Benchmark, ...] = (
    Benchmark("throughput", "env episodes/s and steps/s beside PyBullet's KukaDiverseObjectEnv (one core)",
              Costs(12, 540, 540), ("--seconds", "2", "--slice-seconds", "1", "--sizes", "32", "--n-scripted", "2",
                                    "--n-paired", "4"), outputs=("throughput.json",), has_seed=True),
    Benchmark("collect_throughput", "grasp triplets/h/core of g2v-collect beside a naive KukaDiverseObjectEnv-style "
              "collector", Costs(10, 360, 360),
              ("--seconds", "3", "--baseline-seconds", "4", "--settings", "train:remove", "--n-objects", "3"),
              outputs=("collect_throughput.json",), has_seed=True),
    Benchmark("buffer_memory", "bytes/transition of GoalRelabelingReplayBuffer beside SB3's HerReplayBuffer",
              Costs(5, 250, 250), ("--episodes", "2", "--transitions", "64", "--image-size", "36", "--controls",
                                    "discrete"), outputs=("buffer_memory.json",), has_seed=True),
    Benchmark("embedding_table", "Table 1 (simulation): retrieval and localisation of the default and the "
              "paper-faithful grasp2vec, untrained and autoencoder towers", Costs(30, 900, 900),
              ("--data", "{work}/data/train", "{work}/data/test", "--ae-steps", "3", "--ae-time-limit", "30",
               "--ae-model", "{work}/autoencoder.pt", "--threads", "1", "--model", SHIPPED_64, PAPER_64),
              cpu=("--data", *_EMBEDDING_DATA, "--model", SHIPPED_64, PAPER_64),
              outputs=(f"embedding_table_{SHIPPED_64}.json", f"embedding_table_{PAPER_64}.json"),
              needs=_EMBEDDING_DATA, uses_smoke_data=True,
              note=f"cpu: {SHIPPED_64} (the default) and {PAPER_64} (the paper-faithful model), a file each, on "
              "fresh grasps no model trained on; ~5 min with out/autoencoder.pt in place, ~15 min training it"),
    Benchmark("localise_grasp", "instance grasping by grasp2vec localisation with retries, beside the paper's "
              "80.8 / 62.9 %", Costs(8, 1500, 4000),
              ("--trials", "2", "--sizes", "64", "--planner-trials", "0", "--ablation-trials", "0", "--curve-trials",
               "0", "--composite-trials", "1", "--depth-trials", "1", "--cosine-trials", "1", "--workers", "1"),
              paper=("--trials", "700", "--ablation-trials", "700", "--planner-trials", "700", "--depth-trials", "700",
                     "--cosine-trials", "700", "--curve-trials", "300",
                     "--composite-trials", "700"), outputs=("localise_grasp.json",),
              note="paper: the paper's 700 trials a cell (300 per other threshold)"),
    Benchmark("grasp_hold", "how often the first grasp of a bin holds something: the depth-segment planner beside "
              "today's planner and the privileged scripted grasp", Costs(10, 1140, 1140), ("--bins", "2"),
              outputs=("grasp_hold.json",), has_seed=True,
              note="its default seeds (7000 on) are bins the planner was not designed on"),
    Benchmark("ablation", "Table 2: instance grasping learned with Algorithm 1, every goal conditioning and label "
              "scheme", Costs(180, 24_000, 1_380_000), ("--preset", "{preset}", "--work", "{work}/ablation"),
              cpu=("--preset", "{preset}", "--work", "{work}/ablation"),
              paper=("--preset", "{preset}", "--work", "{work}/ablation"), outputs=("ablation_{preset}.json",),
              script_presets=(("cpu", "cpu10k"),), has_seed=True,
              note="cpu: its preset cpu10k, today's table (~10k grasps a row); its other presets (the older tables "
              "cpu3k, cpu10k_paper44, cpu10k_fast44: benchmarks/ablation.py --preset P --report) and costs "
              "(--dry-run) are the script's; cached rows resume"),
    Benchmark("table2_eval", "Table 2's trials for policies outside its rows: the shipped policy and grasp2vec's "
              "localisation alone (one grasp)", Costs(40, 1800, 1800),
              ("headline", "--trials", "2", "--workers", "1"), cpu=("headline",),
              outputs=("shipped_policies.json", "table2_localiser.json"),
              note="cpu: evaluations already kept beside the JSONs are read back; its other subcommands "
              "(hold-weight, proposers, refit: benchmarks/table2_eval.py --help) run alone"),
    Benchmark("sb3_door", "QT-Opt through SB3 (instance_qtopt: QTOpt + GoalRelabelingReplayBuffer) at instance "
              "grasping, on Table 2's trials beside its row 8u", Costs(30, 3300, 3300),
              ("--grasps", "16", "--learning-starts", "8", "--gradient-steps", "2", "--trials", "2"),
              outputs=("sb3_door.json",), has_seed=True,
              note="cpu: 3,076 grasps (as a row of the cpu3k table collects), the README's instance_qtopt call"),
    Benchmark("learning_curves", "indiscriminate grasp success against env steps: QT-Opt and DQN beside a random "
              "policy", Costs(8, 1500, 15000),
              ("--steps", "8", "--eval-every", "4", "--eval-episodes", "1", "--random-episodes", "2", "--runs",
               "qtopt-pose", "--n-objects", "2"), cpu=("--workers", "2"),
              paper=("--steps", "20000", "--eval-every", "2000", "--eval-episodes", "100", "--random-episodes", "300",
                     "--workers", "2"), outputs=("learning_curves.json",), has_seed=True,
              note="cpu: --workers 2, as today's JSON was made; paper: 10x the env steps, 100 evaluation episodes"),
    Benchmark("closed_loop_ceiling", "what closed-loop control allows: privileged steering controllers on both "
              "controls and their variants, beside the same grasp as one pose action", Costs(8, 1700, 1700),
              ("--episodes", "1", "--envs", "bin", "--variants", "default", "arrive", "--discrete-variants",
               "default", "--workers", "1"), outputs=("closed_loop_ceiling.json",),
              note="cpu: 300 held-out bins a cell, both envs, every control variant"),
    Benchmark("closed_loop_learning", "closed-loop grasping learned from RGB: QT-Opt from offline episodes, then "
              "online (the shipped bin-continuous policy's recipe), on held-out bins", Costs(30, 4500, 4500),
              ("--episodes", "4", "--steps", "20", "--eval-every", "10", "--eval-episodes", "1", "--tuning-episodes",
               "1", "--final-episodes", "1", "--workers", "1", "--data", "{work}/closed_loop/episodes", "--out",
               "{work}/closed_loop/runs"), outputs=("closed_loop_learning.json",), has_seed=True,
              note="cpu: today's JSON read the run made in out/closed_loop/g32 and out/closed_loop_online/"
                   "prefill6k_s1 by the same recipe"),
    Benchmark("distributed_loop", "Algorithm 1's loop: grasps/s and learner updates/s with 1 and 2 collectors "
              "beside the single-process loop", Costs(25, 420, 420),
              ("--bins", "6", "--instance-grasps", "2", "--variants", "inline"),
              outputs=("distributed_loop.json",), has_seed=True),
)
NAMES = tuple(b.name for b in BENCHMARKS)
_BY_NAME = {b.name: b for b in BENCHMARKS}


def select(names: Sequence[str]) -> list[Benchmark]:
    """The benchmarks named (``all``: every one), in the suite's order, each once.

    Raises:
        ValueError: a name that is neither ``all`` nor a benchmark, with the choices.
    """
    unknown = [n for n in names if n != "all" and n not in _BY_NAME]
    if unknown:
        raise ValueError(f"unknown benchmark {unknown[0]!r}: expected 'all' or any of {', '.join(NAMES)}")
    wanted = set(NAMES) if "all" in names else set(names)
    return [b for b in BENCHMARKS if b.name in wanted]


def human(seconds: float) -> str:
    """``25`` -> ``'~25 s'``, ``540`` -> ``'~9 min'``, ``24000`` -> ``'~6.7 h'``."""
    if seconds < 90:
        return f"~{seconds:.0f} s"
    if seconds < 5400:
        return f"~{seconds / 60:.0f} min"
    return f"~{seconds / 3600:.1f} h" if seconds < 10 * 3600 else f"~{seconds / 3600:.0f} h"


def listing() -> str:
    """The text of ``g2v-bench list``."""
    width = max(len(b.measures) for b in BENCHMARKS)
    lines = [f"{'benchmark':20s} {'measures':{width}s} {'smoke':>7s} {'cpu':>8s} {'paper':>8s}"]
    for b in BENCHMARKS:
        paper = human(b.costs.paper) if b.paper is not None else "= cpu"
        lines.append(f"{b.name:20s} {b.measures:{width}s} {human(b.costs.smoke):>7s} {human(b.costs.cpu):>8s} "
                     f"{paper:>8s}")
        if b.note:
            lines.append(f"{'':20s}   {b.note}")
        if b.needs:
            lines.append(f"{'':20s}   cpu/paper read {', '.join(b.needs)}")
    lines += ["", "Costs are wall-clock estimates on this project's 2-core machine. '= cpu': the paper preset runs the "
              "cpu arguments (a larger budget would not change what it measures).",
              "smoke writes to a temporary folder (or --results DIR); cpu to benchmarks/results; paper to "
              "benchmarks/results/paper (ablation: benchmarks/results/ablation_paper*).",
              "Data the cpu and paper presets read (smoke collects its own):"]
    lines += [f"  {folder}: {command}" for folder, command in DATA_COMMANDS.items()]
    return "\n".join(lines)


# -- running ----------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Job:
    """One benchmark run: the command, where it writes, what it should leave there, its work folder."""

    benchmark: Benchmark
    command: tuple[str, ...]
    results: Path
    outputs: tuple[Path, ...]
    work: Path


def results_folder(preset: str, benchmark: Benchmark, given: Path | None, smoke_tmp: Path) -> Path:
    """Where a benchmark of ``preset`` writes: ``--results`` if given, else the preset's folder."""
    if given is not None:
        return given
    if preset == "smoke":
        return smoke_tmp
    return RESULTS_DIR / "paper" if preset == "paper" and benchmark.name != "ablation" else RESULTS_DIR


def make_job(benchmark: Benchmark, preset: str, results: Path, work: Path, seed: int | None) -> Job:
    """The command that runs ``benchmark`` with ``preset``'s arguments."""
    fill = {"work": str(work), "preset": benchmark.script_preset(preset)}
    args = [a.format(**fill) for a in benchmark.arguments(preset)]
    command = [sys.executable, str(SCRIPTS / f"{benchmark.name}.py"), *args, "--results", str(results)]
    if seed is not None and benchmark.has_seed:
        command += ["--seed", str(seed)]
    return Job(benchmark, tuple(command), results, tuple(results / o.format(**fill) for o in benchmark.outputs), work)


def missing_data(benchmarks: Sequence[Benchmark], preset: str) -> list[str]:
    """The folders the cpu and paper presets need and the checkout lacks."""
    if preset == "smoke":
        return []
    wanted = {f for b in benchmarks for f in b.needs}
    return [f for f in DATA_COMMANDS if f in wanted and not (REPO_ROOT / f).is_dir()]


def prepare_smoke_data(work: Path) -> None:
    """The smoke preset's tiny collections (64 px, the shipped model's size), reused when already there."""
    from g2v_envs.collect import collect
    from g2v_envs.protocol import CollectConfig

    for folder, (split, n, seed) in SMOKE_DATA.items():
        config = CollectConfig(n_grasps=n, object_split=split, seed=seed, n_objects=4, grasps_per_bin=3)
        collect(work / "data" / folder, config, show_progress=False)


def _pump(stream: IO[str], tail: collections.deque[str], echo: bool) -> None:
    from tqdm import tqdm

    for line in stream:
        line = line.rstrip("\n")
        tail.append(line)
        if echo:
            tqdm.write(line)


def run_job(job: Job, bar: Any, estimate: float, echo: bool) -> tuple[bool, float, str]:
    """Run one job, advancing ``bar`` (a tqdm) by its elapsed time up to ``estimate``; returns (ok, seconds, why)."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    start = time.perf_counter()
    started_at = time.time()
    tail: collections.deque[str] = collections.deque(maxlen=25)
    proc = subprocess.Popen(job.command, cwd=REPO_ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    assert proc.stdout is not None  # noqa: S101 - asked for above
    pump = threading.Thread(target=_pump, args=(proc.stdout, tail, echo), daemon=True)
    pump.start()
    credited = 0.0
    try:
        while proc.poll() is None:
            time.sleep(0.5)
            step = min(time.perf_counter() - start, 0.99 * estimate) - credited
            if step > 0:
                bar.update(step)
                credited += step
    except BaseException:
        proc.terminate()
        proc.wait()
        raise
    pump.join()
    bar.update(estimate - credited)
    seconds = time.perf_counter() - start
    if proc.returncode != 0:
        return False, seconds, f"exit {proc.returncode}; its last lines:\n    " + "\n    ".join(tail)
    stale = [p for p in job.outputs if not p.is_file() or p.stat().st_mtime < started_at - 1]
    if stale:
        return False, seconds, f"it exited 0 but did not write {', '.join(map(str, stale))}"
    return True, seconds, ""


def plan(names: Sequence[str], preset: str, results: Path | None = None, work: Path | None = None,
         seed: int | None = None, dry_run: bool = False) -> tuple[list[Job], Path | None]:
    """The jobs of a run, and the work folder that needs the smoke collections first (None: no job reads them).

    Raises:
        ValueError: an unknown benchmark or preset name.
    """
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}: expected one of {', '.join(PRESETS)}")
    benchmarks = select(names)
    smoke_tmp = Path(tempfile.mkdtemp(prefix="g2v-bench-smoke-")) if preset == "smoke" and results is None \
        and not dry_run else Path(tempfile.gettempdir()) / "g2v-bench-smoke-XXXX"
    jobs = []
    for b in benchmarks:
        folder = results_folder(preset, b, results, smoke_tmp)
        job_work = work if work is not None else (folder / "work" if preset == "smoke" else REPO_ROOT / "out")
        jobs.append(make_job(b, preset, folder, job_work, seed))
    data_work = next((j.work for j in jobs if preset == "smoke" and j.benchmark.uses_smoke_data), None)
    return jobs, data_work


def run(names: Sequence[str], preset: str, results: Path | None = None, work: Path | None = None,
        seed: int | None = None, dry_run: bool = False, progress: bool = True, echo: bool = True) -> int:
    """Run the named benchmarks with ``preset`` (see :func:`plan`); print a summary; returns the exit status (0:
    every benchmark ran and wrote its JSON).

    Raises:
        ValueError: an unknown benchmark or preset name.
        FileNotFoundError: data the preset reads is missing (the message gives the commands that make it).
    """
    jobs, data_work = plan(names, preset, results, work, seed, dry_run)
    missing = missing_data([j.benchmark for j in jobs], preset)
    if dry_run:
        if data_work is not None:
            print(f"# first: the smoke collections into {data_work / 'data'} ({', '.join(SMOKE_DATA)})")
        print("\n".join(" ".join(j.command) for j in jobs))
        print("\n".join(f"# missing {f}: {DATA_COMMANDS[f]}" for f in missing), end="\n" if missing else "")
        return 0
    if missing:
        raise FileNotFoundError(f"--preset {preset} reads {', '.join(missing)}, which this checkout lacks; make them "
                                "with\n  " + "\n  ".join(DATA_COMMANDS[f] for f in missing))
    from tqdm import tqdm

    total = sum(getattr(j.benchmark.costs, preset) for j in jobs) + (SMOKE_DATA_COST_S if data_work else 0.0)
    outcomes: list[tuple[str, bool, float, str, tuple[Path, ...]]] = []
    with tqdm(total=total, disable=None if progress else True, unit="s", dynamic_ncols=True,
              bar_format="{desc} |{bar}| {elapsed} elapsed, ~{remaining} left (from the estimates)") as bar:
        if data_work is not None:
            bar.set_description_str(f"smoke data ({data_work / 'data'})")
            t0 = time.perf_counter()
            prepare_smoke_data(data_work)
            bar.update(SMOKE_DATA_COST_S)
            outcomes.append(("(smoke data)", True, time.perf_counter() - t0, "", (data_work / "data",)))
        for k, job in enumerate(jobs, 1):
            name = job.benchmark.name
            bar.set_description_str(f"[{k}/{len(jobs)}] {name} ({preset})")
            if echo:
                tqdm.write(f"== {name}: {' '.join(job.command)}")
            ok, seconds, why = run_job(job, bar, getattr(job.benchmark.costs, preset), echo)
            outcomes.append((name, ok, seconds, why, job.outputs))
    print(f"\n{'benchmark':20s} {'status':6s} {'wall':>8s}  output")
    for name, ok, seconds, why, outputs in outcomes:
        print(f"{name:20s} {'ok' if ok else 'FAILED':6s} {seconds:7.1f}s  {', '.join(map(str, outputs))}")
        if not ok:
            print(f"{'':20s} {why}")
    folders = sorted({str(j.results) for j in jobs})
    print(f"results in {', '.join(folders)}; `g2v-bench report --results {folders[0]}` writes the page")
    return 0 if all(o[1] for o in outcomes) else 1


# -- command line -----------------------------------------------------------------------------------------------
def _parser() -> tuple[argparse.ArgumentParser, argparse.ArgumentParser]:
    """The command line and its ``run`` subcommand (which reports its own errors)."""
    p = argparse.ArgumentParser(prog="g2v-bench", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True, metavar="{list,run,report}")
    sub.add_parser("list", help="each benchmark, what it measures and its estimated cost per preset")
    r = sub.add_parser("run", help="run benchmarks with a preset's arguments")
    r.add_argument("names", nargs="+", metavar="NAME", help=f"'all' or any of {', '.join(NAMES)}")
    r.add_argument("--preset", default="smoke", choices=PRESETS, help="smoke (default), cpu or paper")
    r.add_argument("--results", type=Path, default=None, metavar="DIR",
                   help="folder for the JSONs (default: smoke a new temporary folder, cpu benchmarks/results, "
                        "paper benchmarks/results/paper)")
    r.add_argument("--work", type=Path, default=None, metavar="DIR",
                   help="caches and collections (default: smoke DIR/work of --results, else out/)")
    r.add_argument("--seed", type=int, default=None, help="passed to the benchmarks that take one")
    r.add_argument("--dry-run", action="store_true", help="print the commands, run nothing")
    r.add_argument("--no-progress", action="store_true", help="no progress bar (there is none off a terminal)")
    r.add_argument("--quiet", action="store_true", help="do not echo the benchmarks' output")
    rep = sub.add_parser("report", help="one markdown page of every figure in the results folder beside its anchor")
    rep.add_argument("--results", type=Path, default=RESULTS_DIR, metavar="DIR",
                     help="the JSONs to report (default: benchmarks/results)")
    rep.add_argument("--out", type=Path, default=None, help="the page (default: DIR/REPORT.md)")
    return p, r


def cli(argv: list[str] | None = None) -> None:
    """Entry point of ``g2v-bench``."""
    p, run_parser = _parser()
    args = p.parse_args(argv)
    if args.command == "list":
        print(listing())
        return
    if args.command == "report":
        from benchmarks.report import write_report

        if not args.results.is_dir():
            p.error(f"report --results {args.results}: no such folder (expected one holding benchmark JSONs)")

        out = write_report(args.results, args.out)
        print(f"wrote {out}")
        return
    try:
        status = run(args.names, args.preset, args.results, args.work, args.seed, args.dry_run,
                     progress=not args.no_progress, echo=not args.quiet)
    except (ValueError, FileNotFoundError) as e:
        run_parser.error(str(e))
    sys.exit(status)


if __name__ == "__main__":
    cli()
