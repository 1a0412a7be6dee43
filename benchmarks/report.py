"""``g2v-bench report``: one markdown page of the suite's figures in a results folder, each beside its anchor.

Anchors: PyBullet's ``KukaDiverseObjectEnv``, a naive collector and SB3's ``HerReplayBuffer`` for speed and memory;
the paper's Table 1 for the embedding; its instance-grasping figures and Table 2 for grasping to a goal; a uniform
random policy for what was learned. The page is made from the suite's JSON files alone (those ``g2v-bench run``
writes: :func:`suite_files`), the same files giving the same page byte for byte: each file's section says at which
commit and on which date it was measured, as the file records it (no clock and no git history is read).

Example:
    ``g2v-bench report`` (writes ``benchmarks/results/REPORT.md``); ``g2v-bench report --results DIR``.
"""

from __future__ import annotations

import fnmatch
import json
from collections.abc import Callable, Iterator
from functools import cache
from pathlib import Path
from typing import Any

from benchmarks.common import REPO_ROOT, RESULTS_DIR

Row = tuple[str, str, str, str]  # figure, ours, anchor, note
#: The paper's Table 1, simulation columns, when a JSON does not carry it (benchmarks/embedding_table.py's PAPER).
TABLE1_FALLBACK = {"retrieval": {"seen": 0.88, "novel": 0.64}, "localisation": {"seen": 0.96, "novel": 0.77}}


def _pct(x: Any) -> str:
    return "—" if not isinstance(x, (int, float)) or x != x else f"{100 * x:.1f} %"


def _num(x: Any, digits: int = 2) -> str:
    if not isinstance(x, (int, float)) or x != x:
        return "—"
    return f"{x:,.{digits}f}" if abs(x) < 1e15 else f"{x:.3g}"


def _pair(a: Any, b: Any) -> str:
    return f"{_pct(a)} / {_pct(b)}"


@cache
def _table1() -> dict[str, dict[str, float]]:
    try:
        from benchmarks.embedding_table import PAPER
    except ImportError:  # torch or g2v_sb3 missing: the figures are the same
        return TABLE1_FALLBACK
    return PAPER


@cache
def _instance_paper() -> dict[str, dict[str, float]]:
    try:
        from benchmarks.localise_grasp import PAPER
    except ImportError:
        return {"localise_retry": {"train": 80.8, "test": 62.9}, "composite": {"train": 51.9, "test": 42.9}}
    return PAPER


# -- speed and memory -------------------------------------------------------------------------------------------
def throughput(d: dict[str, Any]) -> list[Row]:
    """Our env's episodes/s and steps/s beside the baseline's, per image size."""
    rows: list[Row] = []
    by = {(m["env"], m["image_size"]): m for m in d.get("measurements", [])}
    for size in sorted({s for _, s in by}):
        base = by.get(("KukaDiverseObjectEnv", size), {})
        kinds = (("g2v/KukaBinGrasp-v0", ""), ("g2v/KukaBinGrasp-v0 (10 episodes/bin)", ", 10 episodes a bin"))
        for env, label in kinds:
            ours = by.get((env, size))
            if ours is None:
                continue
            for key, unit in (("episodes_per_s", "episodes/s"), ("steps_per_s", "env steps/s")):
                if label and key == "steps_per_s":
                    continue
                ratio = ours[key] / base[key] if base.get(key) else float("nan")
                rows.append((f"{unit}, {size} px{label}", _num(ours[key]), f"{_num(base.get(key))} "
                             "(KukaDiverseObjectEnv)", f"{_num(ratio, 1)}x"))
    scripted = d.get("scripted_grasp_success", {})
    if scripted:
        rows.append(("scripted pose grasp success, train / test objects", _pair(scripted.get("train"),
                     scripted.get("test")), "—", "privileged choice of where to grasp: physics that can grasp"))
    stop = d.get("early_stop_of_the_lift")
    if stop:
        rows.append(("early stop of the lift: outcomes that differ from the full lift",
                     f"{stop['outcomes_that_differ']} of {stop['grasps']}", "0 (the full lift)",
                     f"{_num(stop['substeps_per_step']['early_stop'], 0)} against "
                     f"{_num(stop['substeps_per_step']['full_lift'], 0)} substeps a pose step"))
    return rows


def collect_throughput(d: dict[str, Any]) -> list[Row]:
    """Triplets per hour per core of g2v-collect beside the naive collector."""
    ms = d.get("measurements", [])
    base = next((m for m in ms if m["collector"] == "naive baseline"), None)
    rows: list[Row] = []
    for m in ms:
        if m["collector"] == "naive baseline":
            continue
        same = base is not None and (base["split"], base["after_grasp"]) == (m["split"], m["after_grasp"])
        anchor = f"{_num(base['triplets_per_hour_per_core'], 0)} (naive collector)" if same and base else "—"
        note = f"{_num(d.get('ratio_ours_over_baseline'), 1)}x" if same else f"success {_num(m['success_rate'])}"
        rows.append((f"triplets/h/core, {m['split']} objects, {m['after_grasp']} after a grasp",
                     _num(m["triplets_per_hour_per_core"], 0), anchor, note))
    if "target_triplets_per_hour_per_core" in d:
        rows.append(("target triplets/h/core", "met" if d.get("target_met") else "NOT met",
                     _num(d["target_triplets_per_hour_per_core"], 0), "the target set for it"))
    return rows


def buffer_memory(d: dict[str, Any]) -> list[Row]:
    """Bytes a transition of our relabeling buffer beside SB3's HER buffer."""
    return [(f"bytes/transition, {r['control']} control ({r['transitions']} transitions)",
             f"{_num(r['ours_allocated_bytes_per_transition'], 0)} allocated "
             f"({_num(r['ours_live_bytes_per_transition'], 0)} live)",
             f"{_num(r['stock_her_bytes_per_transition'], 0)} (HerReplayBuffer)",
             f"{_num(r['ratio_stock_over_ours_allocated'], 1)}x less") for r in d.get("results", [])]


def distributed_loop(d: dict[str, Any]) -> list[Row]:
    """Algorithm 1's loop with K collectors beside the single-process loop."""
    runs = d.get("runs", [])
    base = next((r for r in runs if str(r["backend"]).startswith("inline")), None)
    rows: list[Row] = []
    for r in runs:
        if r is base:
            continue
        anchor = f"{_num(base['grasps_per_s'])} (one process)" if base else "—"
        rows.append((f"Algorithm 1 grasps/s, {r['collectors']} {r['backend']} collector(s)", _num(r["grasps_per_s"]),
                     anchor, f"{_num(r.get('ratio_over_one_process'), 1)}x; learner "
                     f"{_num(r['learner_updates_per_s'], 1)} updates/s, lag {_num(r['policy_lag_updates'], 0)}"))
    return rows


# -- the embedding: Table 1 ------------------------------------------------------------------------------------
def _split_of(path: str) -> str | None:
    last = path.rsplit(".", 1)[-1]
    return "seen" if last.startswith("seen") else "novel" if last == "novel" else None


def _eval_sets(d: Any, path: str = "") -> Iterator[tuple[str, dict[str, Any]]]:
    """Every dict holding ``retrieval`` and ``localisation`` (an evaluation set's figures), with its key path."""
    if isinstance(d, dict):
        if isinstance(d.get("retrieval"), (int, float)) and isinstance(d.get("localisation"), (int, float)):
            yield path, d
            return
        for k, v in d.items():
            yield from _eval_sets(v, f"{path}.{k}" if path else str(k))


def embedding_sets(d: dict[str, Any], paper: dict[str, dict[str, float]] | None = None) -> list[Row]:
    """Retrieval and localisation of every evaluation set in the file, beside the paper's Table 1 for grasp2vec
    models on seen and novel objects (untrained and autoencoder rows are baselines: no anchor).
    """
    paper = paper or d.get("paper") or _table1()
    rows: list[Row] = []
    for path, s in _eval_sets(d.get("rows", d)):
        split = _split_of(path)
        baseline = any(b in path for b in ("untrained", "autoencoder"))
        anchor = "—" if split is None or baseline else \
            f"{_pct(paper['retrieval'][split])}, {_pct(paper['localisation'][split])} (paper, {split})"
        n = s.get("n_triplets")
        rows.append((f"retrieval, localisation: {path}" + (f" ({n} grasps)" if n else ""),
                     f"{_pct(s['retrieval'])}, {_pct(s['localisation'])}", anchor,
                     "first lifted object: " + _pct(s["localisation_first_object"])
                     if "localisation_first_object" in s else ""))
    return rows


# -- instance grasping: the paper's localisation experiment and Table 2 ------------------------------------------
def localise_grasp(d: dict[str, Any]) -> list[Row]:
    """Instance success of each configuration beside the paper's figures."""
    paper = _instance_paper()
    by: dict[str, dict[str, Any]] = {}
    for r in d.get("results", []):
        by.setdefault(r["config"]["name"], {})[r["config"]["split"]] = r
    rows: list[Row] = []
    for name, splits in by.items():
        seen, novel = splits.get("train", {}), splits.get("test", {})
        ref = paper["composite" if name.startswith("composite") else "localise_retry"]
        rows.append((f"{name}: instance success, 5 attempts, seen / novel "
                     f"({seen.get('n_trials', 0)} / {novel.get('n_trials', 0)} trials)",
                     _pair(seen.get("success"), novel.get("success")),
                     f"{ref['train']} / {ref['test']} % (paper)",
                     f"1 attempt {_pair(seen.get('success_1_attempt'), novel.get('success_1_attempt'))}"))
    return rows


def ablation(d: dict[str, Any]) -> list[Row]:
    """Table 2: each row's seen and unseen success beside the paper's."""
    rows: list[Row] = []

    def cell(r: dict[str, Any], key: str) -> str:
        c = r.get(key)
        return "—" if not c else f"{100 * c['success']:.1f} ± {100 * c['se']:.1f} %"

    for key, r in d.get("rows", {}).items():
        paper = r.get("paper") or ("—", "—")
        rows.append((f"row {key}: {r.get('title', '')} ({r.get('labels', '')}), seen / unseen",
                     f"{cell(r, 'seen')} / {cell(r, 'unseen')}", f"{paper[0]} / {paper[1]} % (paper)",
                     f"{r.get('grasps', '—')} grasps"))
        if "composite_seen" in r:
            rows.append((f"row {key}: composite goals, seen / unseen",
                         f"{cell(r, 'composite_seen')} / {cell(r, 'composite_unseen')}",
                         _composite_anchor(key), ""))
    return rows


def _composite_anchor(key: str) -> str:
    if key != "8":
        return "—"
    try:
        from benchmarks.ablation_rows import PAPER_COMPOSITE
    except ImportError:
        return "—"
    return f"{PAPER_COMPOSITE[0]} / {PAPER_COMPOSITE[1]} % (paper)"


@cache
def _row8() -> tuple[float, float]:
    try:
        from benchmarks.ablation_rows import PAPER
    except ImportError:
        return (78.4, 45.4)
    return PAPER["8"]


def _row8_anchor() -> str:
    seen, unseen = _row8()
    return f"{seen} / {unseen} % (paper, row 8)"


def _cell(c: Any) -> str:
    return "—" if not isinstance(c, dict) else f"{100 * c['success']:.1f} ± {100 * c['se']:.1f} %" if "se" in c \
        else _pct(c.get("success"))


def _paired_note(r: dict[str, Any]) -> str:
    cells = [c for c in (r.get("seen"), r.get("unseen")) if isinstance(c, dict) and "difference" in c]
    if len(cells) != 2:
        return ""
    return "against the row, paired: " + " / ".join(f"{100 * c['difference']:+.1f} ± {100 * c['difference_se']:.1f}"
                                                     for c in cells) + " points"


def shipped_policies(d: dict[str, Any]) -> list[Row]:
    """Each shipped policy on a Table 2 row's trials beside the paper's row 8, and its difference from the row."""
    rows: list[Row] = []
    for r in d.get("runs", []):
        seen, unseen = r.get("seen", {}), r.get("unseen", {})
        rows.append((f"shipped `{r['name']}`: instance success, one grasp, seen / unseen ({seen.get('n', 0)} / "
                     f"{unseen.get('n', 0)} trials of {r.get('row', '?')})", _pair(seen.get("success"),
                     unseen.get("success")), _row8_anchor(), _paired_note(r)))
    return rows


def table2_localiser(d: dict[str, Any]) -> list[Row]:
    """grasp2vec's localisation alone, one grasp, on a preset's Table 2 trials, beside the paper's row 8."""
    rows: list[Row] = []
    for r in d.get("runs", []):
        rows.append((f"`LocalisingGrasper` ({r.get('planner')}), one grasp, no learning, seen / unseen (preset "
                     f"{r.get('preset')}: {r.get('physics')} physics, {r.get('embedding')})",
                     f"{_cell(r.get('seen'))} / {_cell(r.get('unseen'))}", _row8_anchor(),
                     f"composite goals {_cell(r.get('composite_seen'))} / {_cell(r.get('composite_unseen'))}"
                     if "composite_seen" in r else ""))
    return rows


def sb3_door(d: dict[str, Any]) -> list[Row]:
    """QT-Opt through SB3 at instance grasping, on Table 2's trials, beside the paper's row 8."""
    rows: list[Row] = []
    for r in d.get("runs", []):
        seen, unseen = r.get("seen", {}), r.get("unseen", {})
        rows.append((f"QTOpt + GoalRelabelingReplayBuffer ({r.get('goal')} goal, {'+'.join(r.get('schemes', []))}, "
                     f"critic {r.get('critic', 'qnetwork')}, proposals {r.get('proposals', 'none')}), "
                     f"{r.get('grasps')} grasps, seen / unseen", _pair(seen.get("success"), unseen.get("success")),
                     _row8_anchor(), f"{_paired_note(r)} ({r.get('row', '?')})" if _paired_note(r) else ""))
    return rows


def grasp_hold(d: dict[str, Any]) -> list[Row]:
    """How often the first grasp of a bin holds something, each planner beside the privileged scripted grasp."""
    splits = d.get("splits", {})
    seen, novel = splits.get("train", {}).get("rates", {}), splits.get("test", {}).get("rates", {})
    base_seen, base_novel = seen.get("scripted", {}), novel.get("scripted", {})
    rows: list[Row] = []
    for planner in seen:
        if planner == "scripted":
            continue
        s, n = seen[planner], novel.get(planner, {})
        rows.append((f"the first grasp of a bin holds something, {planner} planner, seen / novel "
                     f"({s.get('n', 0)} / {n.get('n', 0)} bins)", _pair(s.get("held"), n.get("held")),
                     f"{_pair(base_seen.get('held'), base_novel.get('held'))} (privileged scripted grasp)",
                     f"target {_pct(d.get('target_held'))}" if "target_held" in d else ""))
    return rows


# -- learning ----------------------------------------------------------------------------------------------------
def learning_curves(d: dict[str, Any]) -> list[Row]:
    """Each run's last greedy success beside a random policy of the same control."""
    rows: list[Row] = []
    for name, run in d.get("runs", {}).items():
        last, rand = run["curve"][-1], d.get("random", {}).get(run["control"], {})
        rows.append((f"{name}: greedy success after {run['env_steps']} env steps, train / test objects",
                     _pair(last["train"], last["test"]), f"{_pair(rand.get('train'), rand.get('test'))} (random)",
                     f"{_num(run['env_steps_per_s'], 1)} env steps/s, "
                     f"{_num(run['gradient_steps_per_s'], 1)} gradient steps/s"))
    return rows


def closed_loop_ceiling(d: dict[str, Any]) -> list[Row]:
    """Each privileged closed-loop controller's success, beside the same grasp as one pose action."""
    by = {(c["env"], c["control"], c["variant"], c["controller"], c["split"]): r
          for r in d.get("results", []) for c in [r["cell"]]}
    rows: list[Row] = []
    for (env, control, variant, controller, split), r in sorted(by.items()):
        other = by.get((env, control, variant, controller, "test"))
        pose = [by.get((env, "pose", "default", "pose", s)) for s in ("train", "test")]
        if split != "train" or other is None or control == "pose":
            continue
        anchor = _pair(*(p["success"] if p else None for p in pose)) + " (one pose action)"
        rows.append((f"{env} env, {control} control ({variant}), {controller} controller, seen / novel",
                     _pair(r["success"], other["success"]), anchor, f"{r['episodes']} episodes a split"))
    return rows


def closed_loop_learning(d: dict[str, Any]) -> list[Row]:
    """The run's snapshot chosen on tuning bins, on the held-out bins, beside the random and still controllers."""
    rows: list[Row] = []
    for run in d.get("runs", []):
        chosen = run.get("selected") or {}
        final = next((v for k, v in chosen.items() if k.startswith("final_")), None)
        if final is None:
            continue
        against = chosen.get("against_random", {})
        base = _pair(*(against.get(s, {}).get("random") for s in ("seen", "novel"))) + " (random)"
        rows.append((f"{run['algorithm']}, {run['control']} control, {run['prefilled_transitions']} offline "
                     f"transitions + {run['env_steps']} env steps (snapshot at {chosen['steps']}), seen / novel",
                     _pair(final["seen"]["success"], final["novel"]["success"]), base,
                     f"{final['seen']['episodes']} episodes a split, "
                     f"{_num(run['env_steps_per_s_learning'], 1)} env steps/s with learning"))
    return rows


def other(d: dict[str, Any]) -> list[Row]:
    """A file no section knows: its top-level numbers."""
    return [(k, _num(v, 4), "—", "") for k, v in d.items() if isinstance(v, (int, float)) and not isinstance(v, bool)]


#: (section, its anchor, [(file pattern, handler)]), in the page's order; a file goes to its first match.
Handler = Callable[[dict[str, Any]], list[Row]]
SECTIONS: list[tuple[str, str, list[tuple[str, Handler]]]] = [
    ("Speed and memory", "PyBullet's KukaDiverseObjectEnv, a naive collector built as it builds a grasp, SB3's "
     "HerReplayBuffer",
     [("throughput.json", throughput), ("collect_throughput.json", collect_throughput),
      ("buffer_memory.json", buffer_memory), ("distributed_loop.json", distributed_loop)]),
    ("The embedding (Table 1)", "the paper's Table 1, simulation columns (retrieval and localisation on seen and "
     "novel objects) for grasp2vec models; none for the untrained and autoencoder baselines",
     [("embedding_table_*.json", embedding_sets)]),
    ("Instance grasping (Table 2)", "the paper's instance-grasping figures: localisation with retries (real robot), "
     "composite goals and Table 2's rows (simulation); a privileged scripted grasp for the grasps that hold",
     [("localise_grasp.json", localise_grasp), ("grasp_hold.json", grasp_hold), ("ablation_*.json", ablation),
      ("shipped_policies.json", shipped_policies), ("table2_localiser.json", table2_localiser),
      ("sb3_door.json", sb3_door)]),
    ("Learning to grasp", "a uniform random policy of the same control mode; the same privileged grasp as one pose "
     "action for the closed-loop controllers",
     [("learning_curves.json", learning_curves), ("closed_loop_ceiling.json", closed_loop_ceiling),
      ("closed_loop_learning.json", closed_loop_learning)]),
]


def suite_files(results: Path) -> list[Path]:
    """The JSON files of ``results`` that the suite writes (an output of a ``g2v-bench`` entry, any preset of
    ``ablation``), in name order: what the page is made from.
    """
    from benchmarks.suite import BENCHMARKS

    patterns = {o.replace("{preset}", "*") for b in BENCHMARKS for o in b.outputs}
    return sorted(p for p in Path(results).glob("*.json")
                  if p.is_file() and any(fnmatch.fnmatch(p.name, pat) for pat in patterns))


def measured_at(data: dict[str, Any]) -> str:
    """Commit and date a result was measured at, as the file records them: its own ``commit`` and ``date``, else
    the dates of its runs, else "not recorded".
    """
    commit, date = data.get("commit"), data.get("date")
    dirty = " (with changes not committed)" if data.get("dirty") else ""
    if commit and date:
        return f"commit {commit}{dirty}, {date}"
    dates = sorted({r["date"] for r in data.get("runs", []) if isinstance(r, dict) and r.get("date")}) \
        if isinstance(data.get("runs"), list) else []
    if dates:
        return f"{dates[0]}" + (f" to {dates[-1]}" if len(dates) > 1 else "") + " (its runs' dates)"
    return f"{date} (no commit recorded)" if date else "no commit or date recorded in the file"


def _settings(data: dict[str, Any]) -> str:
    s = data.get("settings") or data.get("args") or {}
    if not isinstance(s, dict):
        return ""
    keep = {k: v for k, v in s.items() if k not in ("out", "results", "cache")
            and (isinstance(v, (int, float, str)) or isinstance(v, list) and len(v) <= 4)}
    return ", ".join(f"{k}={v}" for k, v in keep.items())


def build_report(results: Path = RESULTS_DIR) -> str:
    """The page for the suite's JSON files in ``results`` (:func:`suite_files`): the same files give the same page."""
    files = suite_files(results)
    shown = Path(results).resolve()
    shown = shown.relative_to(REPO_ROOT) if shown.is_relative_to(REPO_ROOT) else shown
    lines = ["# Benchmark report", "",
             f"Written by `g2v-bench report` from the {len(files)} JSON files of the suite in `{shown.as_posix()}`. "
             "Each figure stands beside its anchor; each file's heading says at which commit and on which date it "
             "was measured, as the file records it. Rerun a benchmark with `g2v-bench run NAME --preset cpu`; "
             "`g2v-bench list` gives the costs.", ""]
    done: set[Path] = set()
    sections: list[tuple[str, str, list[tuple[str, Handler]]]] = [*SECTIONS, ("Other results", "none known",
                                                                           [("*.json", other)])]
    for title, anchor, handlers in sections:
        body: list[str] = []
        for pattern, handler in handlers:
            for path in files:
                if path in done or not fnmatch.fnmatch(path.name, pattern):
                    continue
                done.add(path)
                body += _file_section(path, handler)
        if title.startswith("Instance") and not any(fnmatch.fnmatch(p.name, "ablation_*.json") for p in files):
            body += table2_unmeasured()
        if body:
            lines += [f"## {title}", "", f"Anchor: {anchor}.", "", *body]
    return "\n".join(lines)


def table2_unmeasured() -> list[str]:
    """The paper's Table 2 with no figure of ours beside it (no ``ablation_<preset>.json`` in the folder)."""
    lines = ["### Table 2 (no `ablation_<preset>.json` here)", "",
             "Not measured yet: `g2v-bench run ablation --preset cpu` (`g2v-bench list` gives the cost).", ""]
    try:
        from benchmarks.ablation_rows import PAPER_COMPOSITE, ROWS
    except ImportError:
        return lines
    lines += ["| figure | ours | anchor | note |", "|---|---|---|---|"]
    lines += [f"| row {key}: {spec.title} ({spec.labels_name}), seen / unseen | not run | "
              f"{spec.paper[0]} / {spec.paper[1]} % (paper) | |" for key, spec in ROWS.items() if spec.paper]
    lines += [f"| row 8: composite goals, seen / unseen | not run | {PAPER_COMPOSITE[0]} / {PAPER_COMPOSITE[1]} % "
              "(paper) | |", ""]
    return lines


def _file_section(path: Path, handler: Handler) -> list[str]:
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        return [f"### `{path.name}`", "", f"unreadable: {e}", ""]
    out = [f"### `{path.name}`", "", f"Measured: {measured_at(data)}."]
    settings = _settings(data)
    if settings:
        out[-1] += f" Settings: {settings}."
    try:
        rows = handler(data) if isinstance(data, dict) else []
    except (KeyError, TypeError, IndexError, ZeroDivisionError) as e:  # a file of another shape: say so, go on
        return [*out, "", f"not summarised ({type(e).__name__}: {e}); see the file.", ""]
    if not rows:
        return [*out, "", "no figure this report knows how to read; see the file.", ""]
    out += ["", "| figure | ours | anchor | note |", "|---|---|---|---|"]
    out += [f"| {' | '.join(cell.replace('|', '/') for cell in row)} |" for row in rows]
    return [*out, ""]


def write_report(results: Path = RESULTS_DIR, out: Path | None = None) -> Path:
    """Write :func:`build_report` to ``out`` (default ``results/REPORT.md``); returns the path."""
    path = Path(out) if out is not None else Path(results) / "REPORT.md"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(build_report(Path(results)))
    return path
