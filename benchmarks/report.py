"""``g2v-bench report``: one markdown page of every figure in a results folder's JSONs, each beside its anchor.

Anchors: PyBullet's ``KukaDiverseObjectEnv``, a naive collector and SB3's ``HerReplayBuffer`` for speed and memory;
the paper's Table 1 for the embedding; its instance-grasping figures and Table 2 for grasping to a goal; a uniform
random policy for what was learned. Every file's section says at which commit and on which date it was measured:
from the JSON where the script recorded it, else from the file's last git commit.

Example:
    ``g2v-bench report`` (writes ``benchmarks/results/REPORT.md``); ``g2v-bench report --results DIR``.
"""

from __future__ import annotations

import fnmatch
import json
import subprocess
import time
from collections.abc import Callable, Iterator
from functools import cache
from pathlib import Path
from typing import Any

from benchmarks.common import REPO_ROOT, RESULTS_DIR, git_commit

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


def _get(d: Any, *keys: str) -> Any:
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return None
        d = d[k]
    return d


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
                     _num(d["target_triplets_per_hour_per_core"], 0), "issue target"))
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


def scene_camera(d: dict[str, Any]) -> list[Row]:
    """Object pixels under the tray camera beside the anchor's camera."""
    px, ratio = d.get("object_pixels_mean", {}), d.get("tray_over_anchor_ratio", {})
    hidden = d.get("hidden_objects_total", {})
    return [("object pixels a scene (tray camera)", _num(px.get("tray"), 0), f"{_num(px.get('anchor'), 0)} (anchor "
             "camera)", f"{_num(ratio.get('mean'))}x (min {_num(ratio.get('min'))}, max {_num(ratio.get('max'))})"),
            ("objects hidden from the scene camera", str(hidden.get("tray", "—")), f"{hidden.get('anchor', '—')} "
             "(anchor camera)", f"{_get(d, 'settings', 'bins')} bins")]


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


def localisation_misses(d: dict[str, Any]) -> list[Row]:
    """Localisation hits per set beside the paper's, and where the misses went."""
    paper = _table1()["localisation"]
    rows: list[Row] = []
    for name, s in d.get("sets", {}).items():
        split = "seen" if name.startswith("seen") else "novel"
        rows.append((f"localisation hit, {name} ({s['n_triplets']} grasps)", _pct(s["hit"]),
                     f"{_pct(paper[split])} (paper, {split})",
                     f"misses: other object {_pct(s['miss_on_other_object'])}, tray "
                     f"{_pct(s['miss_on_tray_or_floor'])}, false positive {_pct(s['miss_false_positive'])}"))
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


def policy_image_use(d: dict[str, Any]) -> list[Row]:
    """The greedy policy beside its own mean action and random actions."""
    s, settings = d.get("success", {}), d.get("settings", {})
    return [(f"greedy success after {settings.get('steps')} grasps ({settings.get('readout', 'dense')} readout, "
             f"{settings.get('scene_features', 'own')} scene features, {settings.get('episodes')} bins)",
             _pct(s.get("greedy")), f"{_pct(s.get('random'))} (random)",
             f"its mean action for every bin: {_pct(s.get('fixed_mean_action'))}")]


def pose_critic_offline(d: dict[str, Any]) -> list[Row]:
    """Each critic's held-out AUC and greedy success beside chance and random actions."""
    return [(f"{name}: held-out ROC AUC; greedy success", f"{_num(c['final_val_auc'], 3)}; {_pct(c['greedy_success'])}",
             f"0.5 (chance); {_pct(d.get('random_greedy_bins'))} (random)", f"{d.get('grasps')} grasps")
            for name, c in d.get("critics", {}).items()]


def other(d: dict[str, Any]) -> list[Row]:
    """A file no section knows: its top-level numbers."""
    return [(k, _num(v, 4), "—", "") for k, v in d.items() if isinstance(v, (int, float)) and not isinstance(v, bool)]


#: (section, its anchor, [(file pattern, handler)]), in the page's order; a file goes to its first match.
Handler = Callable[[dict[str, Any]], list[Row]]
SECTIONS: list[tuple[str, str, list[tuple[str, Handler]]]] = [
    ("Speed and memory", "PyBullet's KukaDiverseObjectEnv, a naive collector built as it builds a grasp, SB3's "
     "HerReplayBuffer, the anchor's camera",
     [("throughput.json", throughput), ("collect_throughput.json", collect_throughput),
      ("buffer_memory.json", buffer_memory), ("scene_camera.json", scene_camera),
      ("distributed_loop.json", distributed_loop)]),
    ("The embedding (Table 1)", "the paper's Table 1, simulation columns (retrieval and localisation on seen and "
     "novel objects) for grasp2vec models; none for the untrained and autoencoder baselines",
     [("localisation_misses*.json", localisation_misses), ("embedding_*.json", embedding_sets)]),
    ("Instance grasping (Table 2)", "the paper's instance-grasping figures: localisation with retries (real robot), "
     "composite goals and Table 2's rows (simulation)",
     [("localise_grasp.json", localise_grasp), ("ablation_*.json", ablation)]),
    ("Learning to grasp", "a uniform random policy of the same control mode (and chance for a classifier)",
     [("learning_curves.json", learning_curves), ("policy_image_use*.json", policy_image_use),
      ("pose_critic_offline.json", pose_critic_offline)]),
]


def measured_at(path: Path, data: dict[str, Any]) -> str:
    """Commit and date a result was measured at: the JSON's own record, else the file's last git commit."""
    commit, date = data.get("commit"), data.get("date")
    if commit and date:
        return f"{commit}, {date} (recorded in the file)"
    try:
        out = subprocess.run(["git", "log", "-1", "--format=%h %cs", "--", path.name], cwd=path.parent,
                             capture_output=True, text=True, timeout=30).stdout.split()
    except (OSError, subprocess.SubprocessError):
        out = []
    if len(out) == 2:
        return f"{out[0]}, {date or out[1]} (the file's last commit)"
    return f"{commit or 'unknown commit'}, {date or 'unknown date'} (not committed)"


def _settings(data: dict[str, Any]) -> str:
    s = data.get("settings") or data.get("args") or {}
    if not isinstance(s, dict):
        return ""
    keep = {k: v for k, v in s.items() if k not in ("out", "results", "cache")
            and (isinstance(v, (int, float, str)) or isinstance(v, list) and len(v) <= 4)}
    return ", ".join(f"{k}={v}" for k, v in keep.items())


def build_report(results: Path = RESULTS_DIR) -> str:
    """The page for every ``*.json`` of ``results``."""
    files = sorted(p for p in Path(results).glob("*.json") if p.is_file())
    shown = Path(results).resolve()
    shown = shown.relative_to(REPO_ROOT) if shown.is_relative_to(REPO_ROOT) else shown
    lines = ["# Benchmark report", "",
             f"Written by `g2v-bench report` on {time.strftime('%Y-%m-%d')} at commit {git_commit()} from the "
             f"{len(files)} JSON files of `{shown}`. Each figure stands beside its anchor; each file's heading says "
             "at which commit and on which date it was measured (the file's own record, else its last git commit). "
             "Rerun a benchmark with `g2v-bench run NAME --preset cpu`; `g2v-bench list` gives the costs.", ""]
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
    out = [f"### `{path.name}`", "", f"Measured at {measured_at(path, data)}."]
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
