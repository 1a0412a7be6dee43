"""Table 2's report from the cached rows: the table beside the paper's figures, paired differences between
rows, the targets checked, each row's grasp quality and discrimination, and two plots.

``python benchmarks/ablation.py --preset cpu10k --report`` writes ``ablation_<preset>.json`` and ``.md``,
``ablation_<preset>.png`` (bars with standard errors, the paper's figures marked) and ``ablation_<preset>_curves.png``
(each row's validation curve) in the preset's results folder (:func:`preset_results`: ``benchmarks/results`` for
today's table, ``benchmarks/studies/results`` for the older ones). Nothing here runs a row.
"""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path
from typing import Any

from benchmarks import common
from benchmarks.ablation_rows import PAPER_COMPOSITE, ROWS, TABLE_ROWS, U_ROWS
from benchmarks.table2.markdown import comparison_markdown, label_markdown
from benchmarks.table2.plots import bar_plot, curve_plot
from g2v_sb3.instance.algorithm1 import LoopConfig
from g2v_sb3.instance.algorithm1.evaluation import success_rate

RESULTS = common.RESULTS_DIR
#: The presets whose tables are history (the ~3,100-grasp table, the first ~10k table and its variant): their rows
#: and reports live with the studies' results.
STUDY_PRESETS = ("cpu3k", "cpu10k_paper44", "cpu10k_fast44")


def preset_results(preset: str, results: Path | None = None) -> Path:
    """The folder of ``preset``'s rows and report: ``results`` where given, else ``benchmarks/studies/results`` for
    the presets of :data:`STUDY_PRESETS` and ``benchmarks/results`` for the others (today's table ``cpu10k``,
    ``smoke``, ``paper``).
    """
    if results is not None:
        return Path(results)
    return common.STUDIES_RESULTS if preset in STUDY_PRESETS else RESULTS


def _folders(results: Path | None, preset: str | None = None) -> list[Path]:
    """Where to look for trials that are not the preset's own rows (another preset's rows, an outside policy's
    trials), in order: ``results`` where given, then, where it is one of the committed folders (or not given),
    ``preset``'s own folder (or, for outside policies, both committed folders). A folder of its own (a test's, a
    smoke run's) is read alone.
    """
    committed = [RESULTS, common.STUDIES_RESULTS]
    if results is not None and Path(results).resolve() not in {c.resolve() for c in committed}:
        return [Path(results)]
    found = [Path(results)] if results is not None else []
    found += [preset_results(preset)] if preset is not None else committed
    return list(dict.fromkeys(found))


def cached_dir(preset: str, key: str, results: Path | None = None) -> Path:
    """Where a finished row of ``preset`` is kept (committed): ``ablation_<preset>/row_<key>`` in
    :func:`preset_results`.
    """
    return preset_results(preset, results) / f"ablation_{preset}" / f"row_{key}"


# -- the table -----------------------------------------------------------------------------------------------
def gather(preset: str, results: Path | None = None) -> dict[str, dict[str, Any]]:
    """Every cached row of ``preset``, in the table's order."""
    rows = {}
    for key in ROWS:
        path = cached_dir(preset, key, results) / "result.json"
        if path.exists():
            rows[key] = json.loads(path.read_text())
    return rows


def _cell(r: dict[str, Any] | None, name: str) -> str:
    if r is None or name not in r:
        return "-"
    return f"{100 * r[name]['success']:.1f} ± {100 * r[name]['se']:.1f}"


def markdown(preset: str, rows: dict[str, dict[str, Any]]) -> str:
    """Table 2 with the paper's figures beside ours."""
    lines = [f"# Table 2 (`--preset {preset}`): instance grasping success, %, ± one standard error", "",
             "| # | goal conditioning | labels | seen | unseen | paper seen | paper unseen | grasps | best at | wall |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    # the placeholders of rows not run yet: the ~10k table's once any of its rows ran, else the paper's rows
    table = U_ROWS if any(k in rows for k in U_ROWS) else TABLE_ROWS
    for key, spec in ROWS.items():
        r = rows.get(key)
        if r is None and key not in table:
            continue
        paper = spec.paper or ("", "")
        wall = f"{r.get('wall_s', float('nan')) / 60:.0f} min" if r else "-"
        best = f"{r['best']['grasps']}" if r else "-"
        lines.append(f"| {key} | {spec.title} | {spec.labels_name} | {_cell(r, 'seen')} | {_cell(r, 'unseen')} | "
                     f"{paper[0]} | {paper[1]} | {r['grasps'] if r else '-'} | {best} | {wall} |")
    lines += ["", "Composite goals (mean of two goals' unit embeddings; success if either rises):", "",
              "| policy | seen | unseen | paper seen | paper unseen |", "|---|---|---|---|---|"]
    x = "u" if table is U_ROWS else ""
    for key, name in ((f"8{x}", f"row 8{x} (phi_o(g))"),
                      (f"1{x}", f"row 1{x} (indiscriminate: the chance of lifting either)")):
        r = rows.get(key)
        paper = PAPER_COMPOSITE if key.startswith("8") else ("", "")
        lines.append(f"| {name} | {_cell(r, 'composite_seen')} | {_cell(r, 'composite_unseen')} | {paper[0]} | "
                     f"{paper[1]} |")
    n = {r["seen"]["n"] for r in rows.values()} | {r["unseen"]["n"] for r in rows.values()}
    lines += ["", f"Trials a cell: {sorted(n)}; the evaluation bins are the same for every row (paired)."
              " 'grasps': collected in training; 'best at': grasps at the checkpoint chosen on seen-object validation."]
    made = sorted({(c["physics"], str(c["embedding"])) for c in
                   (LoopConfig.with_defaults(r["config"]) for r in rows.values() if "config" in r)})
    if made:
        lines.append("Made with " + "; ".join(f"the envs' `{ph}` physics and the grasp2vec weights `{em}`"
                                              for ph, em in made) + (" (rows differ)." if len(made) > 1 else "."))
    if any(key not in rows for key in table):
        lines.append(f"Missing rows (`-`) are not run yet: `python benchmarks/ablation.py --preset {preset} --rows "
                     "KEYS`.")
    return "\n".join(lines) + "\n"


# -- paired differences and the targets -----------------------------------------------------------------------
#: Trials of policies that are not a row of a preset, by the name the comparisons use: the folder under the
#: results and the file's pattern (``{name}``: the cell). They were evaluated on the same bins and goals.
EXTERNAL_TRIALS: dict[str, str] = {
    # the shipped raw_10k: row 6t's store refitted 4,500 steps outside the loop (benchmarks/table2_eval.py refit)
    "raw_10k": "refit_run/cpu10k_paper44_row_6t_4500_0/trials_{name}.json",
    # row 8's critic evaluated on the grasp critic's proposals (benchmarks/table2_eval.py proposers)
    "row8_critic": "proposer_swap/ablation_cpu3k_row_8_critic/trials_{name}.json",
    # the SB3 door: QTOpt + GoalRelabelingReplayBuffer with row 8's critic (benchmarks/sb3_door.py)
    "sb3_door": "sb3_door/trials_embedding_pl+es_3076_critic_g2vscene_goal_match_x3_b64_lr0.001_{name}.json",
    # grasp2vec's localisation alone, one grasp a trial, no learning (benchmarks/table2_eval.py localiser), under the
    # cpu10k preset's physics and embedding
    "localiser_fast_mixloc32k_64": "table2_localiser/fast_mixloc32k_64/trials_{name}.json",
    # the same under the first ~10k table's physics and embedding (preset cpu10k_paper44: reference, paper44_64)
    "localiser_reference_paper44_64": "table2_localiser/reference_paper44_64/trials_{name}.json",
    # the shipped default row8_fast: the rerun's row 8u choosing among all of the grasp critic's candidates by
    # log Q + 0.5 log P(hold), the weight tuned on tuning bins (benchmarks/table2_eval.py hold-weight)
    "row8_fast": "hold_weight/ablation_cpu10k_row_8u_n64/trials_w0.5_{name}.json",
    # shipped policies made under the first table's settings, evaluated on the rerun's trials (today's physics;
    # benchmarks/table2_eval.py shipped)
    "raw_10k_fast": "shipped_policies/ablation_cpu10k_row_8u_raw_10k/trials_{name}.json",
    "row8_10k_fast": "shipped_policies/ablation_cpu10k_row_8u_row8_10k/trials_{name}.json",
}


#: The outside policies each preset's report shows beside its rows (in its grasp breakdown and a line under the
#: table), where their trials exist.
PRESET_REFERENCES: dict[str, tuple[str, ...]] = {"cpu10k": ("localiser_fast_mixloc32k_64",),
                                                 "cpu10k_paper44": ("localiser_reference_paper44_64",)}


def reference_markdown(preset: str, results: Path | None = None) -> str:
    """A line a reference policy of :data:`PRESET_REFERENCES` with trials: its success in each cell."""
    lines = []
    for key in PRESET_REFERENCES.get(preset, ()):
        cells = []
        for name in ("seen", "unseen", "composite_seen", "composite_unseen"):
            trials = load_trials(preset, key, name, results)
            if trials:
                rate, se = success_rate(trials)
                cells.append(f"{name} {100 * rate:.1f} ± {100 * se:.1f}")
        if cells:
            lines.append(f"Without learning, `{key}` (grasp2vec's localisation alone, one grasp a trial: "
                         f"`benchmarks/table2_eval.py localiser`) on the same trials: {'; '.join(cells)}.")
    return "\n".join(lines) + ("\n" if lines else "")


def load_trials(preset: str, key: str, name: str, results: Path | None = None) -> list[dict[str, Any]] | None:
    """Row ``key``'s evaluation trials of cell ``name`` (``seen``, ``unseen``, ``composite_seen``...), or None.
    ``key`` may name another preset's row (``"cpu3k:6r"``), or a policy of :data:`EXTERNAL_TRIALS`: every preset
    evaluates on the same bins and goals. The preset's own rows are read from :func:`preset_results`; another
    preset's rows and outside policies' trials from ``results`` where it holds them, else (where ``results`` is a
    committed folder) from theirs.
    """
    if key in EXTERNAL_TRIALS:
        paths = [folder / EXTERNAL_TRIALS[key].format(name=name) for folder in _folders(results)]
    elif ":" in key and key.split(":", 1)[0] != preset:
        other, key = key.split(":", 1)
        paths = [folder / f"ablation_{other}" / f"row_{key}" / f"trials_{name}.json"
                 for folder in _folders(results, other)]
    else:
        paths = [cached_dir(preset, key.split(":", 1)[-1], results) / f"trials_{name}.json"]
    path = next((p for p in paths if p.exists()), None)
    return None if path is None else json.loads(path.read_text())


def _trial_keys(trials: list[dict[str, Any]]) -> list[tuple[int, tuple[int, ...], int]]:
    seen: dict[tuple[int, tuple[int, ...]], int] = {}
    keys = []
    for t in trials:
        k = (int(t["bin_seed"]), tuple(int(g) for g in t["goals"]))
        seen[k] = seen.get(k, 0) + 1
        keys.append((*k, seen[k]))
    return keys


def paired_difference(a: list[dict[str, Any]], b: list[dict[str, Any]]) -> tuple[float, float, int]:
    """Mean and standard error of ``a``'s success minus ``b``'s over the trials both rows ran: the same bin and
    the same goal (its n-th trial there). Every row is evaluated on the same bins with the same goals, so the
    pairing removes the bins' own difficulty from the error. A trial whose goal left the tray (dropped back by an
    earlier trial of the bin) is not counted, so two rows can differ in a few trials; those go unpaired.

    Returns:
        ``(mean, se, n)``, ``n`` the trials paired (:func:`benchmarks.common.paired_difference`).

    Raises:
        ValueError: fewer than two trials pair (rows evaluated on other bins: another preset or seed).
    """
    try:
        return common.paired_difference(
            {k: float(t["success"]) for k, t in zip(_trial_keys(a), a, strict=True)},
            {k: float(t["success"]) for k, t in zip(_trial_keys(b), b, strict=True)})
    except ValueError as e:
        raise ValueError(f"paired trials of {len(a)} and {len(b)}: {e}; expected rows evaluated on the same bins "
                         "(the same preset and seed)") from e


def paired_rows(preset: str, a: str, b: str, name: str, results: Path | None = None) -> tuple[float, float, int] | None:
    """:func:`paired_difference` of rows ``a`` and ``b`` in cell ``name``; None if either is not cached."""
    ta, tb = load_trials(preset, a, name, results), load_trials(preset, b, name, results)
    return None if ta is None or tb is None else paired_difference(ta, tb)


#: The comparisons the report pairs: (row, against, what the paper says of it).
COMPARISONS: list[tuple[str, str, str]] = [
    ("3", "1", "PL against indiscriminate"), ("2", "1", "oracle against indiscriminate"),
    ("6", "1", "ES (grasp2vec) against indiscriminate"), ("5", "1", "ES (autoencoder) against indiscriminate"),
    ("2", "3", "oracle against PL"), ("4", "3", "Aux(0) against PL"),
    ("5", "3", "ES (autoencoder) against PL"), ("6", "3", "ES (grasp2vec) against PL"),
    ("7", "3", "Aux + ES against PL"), ("8", "3", "phi_o(g) and ES against PL (raw image CNN)"),
    ("3e", "1", "PL against indiscriminate"), ("2e", "3e", "oracle against PL"), ("4e", "3e", "Aux(0) against PL"),
    ("5e", "3e", "ES (autoencoder) against PL"), ("8", "3e", "ES (grasp2vec) against PL"),
    ("7e", "3e", "Aux + ES against PL"), ("7e", "8", "Aux + ES against ES"), ("6s", "6", "own scene tower against "
                                                                                       "grasp2vec's"),
    ("2p", "2", "the study's learner against today's"), ("6p", "6", "the study's learner against today's"),
    ("6p", "1", "the study's learner, ES, against indiscriminate"),
    ("6c", "6p", "a cosine-decayed rate against a constant one"), ("6c", "1", "the study's learner, cosine rate, ES, "
                                                                               "against indiscriminate"),
    ("2c", "6c", "oracle against ES, the study's learner"),
    ("6r", "6p", "a refitted critic against the chunks' one"), ("6r", "1", "the study's learner, refitted, ES, "
                                                                            "against indiscriminate"),
    ("6r", "6", "the study's learner, refitted, against today's"), ("2r", "6r", "oracle against ES, refitted"),
    ("6g", "6r", "the grasp critic's proposals against the depth planner's"),
    ("6g", "1g", "the study's learner, refitted, ES, against indiscriminate (both: grasp critic's proposals)"),
    ("1g", "1", "indiscriminate, the grasp critic's proposals against the depth planner's"),
    ("2g", "6g", "oracle against ES, grasp critic's proposals"),
    ("6t", "6r", "the grasp critic's proposals once trained against the depth planner's"),
    ("6t", "cpu3k:6r", "~10k grasps and the grasp critic's proposals once trained, against row 6r of the cpu3k preset"),
    ("6t", "cpu3k:8", "raw image CNN (~10k grasps, the grasp critic's proposals) against row 8 of the cpu3k preset"),
    ("6u", "6t", "a 4,500-step refit against 1,500 (the same settings otherwise)"),
    ("6u", "cpu3k:8", "raw image CNN (~10k grasps, a 4,500-step refit) against row 8 of the cpu3k preset"),
    ("6u", "cpu3k:1", "raw image CNN (~10k grasps, a 4,500-step refit) against indiscriminate grasping (cpu3k preset)"),
    ("2u", "6u", "oracle labels against PL + ES (~10k grasps, a 4,500-step refit)"),
    # the ~10k-grasp table (rows 1u-8u: row 6u's recipe), paired as the first table's rows are
    ("3u", "1u", "PL against indiscriminate"), ("2u", "1u", "oracle against indiscriminate"),
    ("6u", "1u", "ES (grasp2vec) against indiscriminate"), ("5u", "1u", "ES (autoencoder) against indiscriminate"),
    ("2u", "3u", "oracle against PL"), ("4u", "3u", "Aux(0) against PL"),
    ("5u", "3u", "ES (autoencoder) against PL"), ("6u", "3u", "ES (grasp2vec) against PL"),
    ("7u", "3u", "Aux + ES against PL"), ("8u", "3u", "phi_o(g) and ES against PL (raw image CNN)"),
    ("8u", "6u", "phi_o(g) against the raw image CNN, both PL + ES"),
    ("7u", "6u", "the auxiliary goal's ES label against none (raw image CNN, PL + ES)"),
    ("2u", "7u", "oracle against PL + Aux + ES"),
    ("7u", "8u", "the raw image CNN (PL + Aux + ES) against phi_o(g) (PL + ES)"),
    ("6u", "4u", "ES (grasp2vec) against Aux(0)"), ("7u", "4u", "Aux + ES against Aux(0)"),
    ("7f", "7u", "the cheaper learner (stride-2 goal CNN, bfloat16, the refit on 2 threads) against 7u's"),
    ("8u", "cpu3k:8", "phi_o(g) at ~10k grasps (a 4,500-step refit) against row 8 of the cpu3k preset"),
    ("1u", "cpu3k:1", "indiscriminate at ~10k grasps (the grasp critic's proposals) against row 1 of the cpu3k preset"),
    # the rerun (preset cpu10k: the fast physics, mixloc32k_64) against the first ~10k table, row by row
    *[(f"cpu10k:{k}u", f"cpu10k_paper44:{k}u", "today's physics and grasp2vec weights against the first ~10k table's "
       "(the reference physics, paper44_64)") for k in "12345678"],
    # policies outside the presets' rows, paired on the same trials ("preset:row": only in that preset's report)
    *[(f"cpu10k:{k}u", "localiser_fast_mixloc32k_64", "the learned row against grasp2vec's localisation alone (one "
       "grasp, the grasp critic's candidate under the heatmap's peak; no learning)") for k in "12345678"],
    *[(f"cpu10k_paper44:{k}u", "localiser_reference_paper44_64", "the learned row against grasp2vec's "
       "localisation alone, under the same physics and embedding (no learning)") for k in "12345678"],
    # the fast physics with the first table's weights (preset cpu10k_fast44): which change moved the rerun's rows
    *[c for k in "18" for c in (
        (f"cpu10k_fast44:{k}u", f"cpu10k:{k}u", "paper44_64 against mixloc32k_64, both under the fast physics"),
        (f"cpu10k_fast44:{k}u", f"cpu10k_paper44:{k}u", "the fast physics against the reference, both paper44_64"))],
    ("cpu10k:8u", "row8_fast", "row 8u as the rows choose (its first 16 candidates, by Q) against the shipped "
     "row8_fast (all of them, by log Q + 0.5 log P(hold))"),
    ("cpu10k:row8_fast", "localiser_fast_mixloc32k_64", "the shipped row8_fast against grasp2vec's localisation "
     "alone"),
    ("cpu10k_paper44:6u", "raw_10k", "the loop's 4,500-step refit against the shipped raw_10k (6t's store refitted "
     "offline)"),
    ("cpu10k_paper44:7u", "raw_10k", "row 7u (shipped as row7_10k) against the shipped raw_10k (the default until "
     "2026-12-24)"),
    ("cpu10k_paper44:8u", "raw_10k", "row 8u (shipped as row8_10k) against the shipped raw_10k (the default until "
     "2026-12-24)"),
    ("cpu10k:row8_fast", "raw_10k_fast", "the shipped default against raw_10k (the default before), both under "
     "today's physics"),
    ("cpu10k:8u", "row8_10k_fast", "the rerun's 8u against the first table's (row8_10k: the reference physics and "
     "paper44_64 in training), both evaluated under today's physics"),
    ("sb3_door", "8", "the SB3 door (QTOpt + GoalRelabelingReplayBuffer, row 8's critic) against row 8"),
    ("sb3_door", "row8_critic", "the SB3 door against row 8's critic, both on the grasp critic's proposals"),
]


def comparisons(preset: str, results: Path | None = None) -> list[dict[str, Any]]:
    """Every paired comparison of ``COMPARISONS`` whose two rows are cached, seen and unseen."""
    out = []
    for a, b, what in COMPARISONS:
        if b.startswith(f"{preset}:"):
            continue  # the preset's own row: compared without the prefix
        named = ":" in a  # a row (or outside policy) of one preset against another: reported with that preset only
        if named:
            if not a.startswith(f"{preset}:"):
                continue
            a = a.split(":", 1)[1]
        if a in EXTERNAL_TRIALS and preset != "cpu3k" and not named:
            continue  # an outside policy against a row: reported once, with the cpu3k preset
        cells = {}
        for name in ("seen", "unseen"):
            found = paired_rows(preset, a, b, name, results)
            if found is not None:
                cells[name] = dict(zip(("mean", "se", "n"), found, strict=True))
        if len(cells) == 2:
            out.append({"row": a, "against": b, "what": what, **cells})
    return out


def grasp_breakdown(preset: str, keys: list[str], results: Path | None = None) -> list[dict[str, Any]]:
    """Each row's success split into grasp quality and discrimination, from its evaluation trials: the share of
    trials whose grasp held something, and of those, the share that held the goal (success = the product).
    """
    out = []
    for key in keys:
        row: dict[str, Any] = {"row": key}
        for name in ("seen", "unseen"):
            trials = load_trials(preset, key, name, results)
            if not trials:
                break
            held = [t for t in trials if t["held"]]
            row[name] = {"held": len(held) / len(trials), "goal_given_held": (
                sum(bool(t["success"]) for t in held) / len(held) if held else float("nan")), "n": len(trials)}
        else:
            out.append(row)
    return out


def _target(name: str, rows: str, seen: tuple[float, float] | None, unseen: tuple[float, float] | None,
            met: bool | None, by: str, within_noise: bool = False) -> dict[str, Any]:
    return {"target": name, "rows": rows, "seen": seen, "unseen": unseen, "met": met, "by": by,
            "within_2se": bool(met is False and within_noise)}


def targets(preset: str, rows: dict[str, dict[str, Any]], results: Path | None = None) -> list[dict[str, Any]]:
    """The table's targets, checked on what is cached (None: a row it needs is missing). ``seen``/``unseen`` are
    the figures the check reads (a success or a paired difference, and its standard error); "no better than" is
    met unless the difference is above zero by more than two standard errors. A missed target whose figure is
    within two standard errors of it is marked ``within_2se``. The ~10k-grasp table's rows (``1u``-``8u``) are
    checked by the same targets as rows ``1``-``8``.
    """
    def cell(key: str, name: str) -> tuple[float, float] | None:
        r = rows.get(key)
        return (r[name]["success"], r[name]["se"]) if r and name in r else None

    def diff(a: str, b: str, name: str) -> tuple[float, float] | None:
        found = paired_rows(preset, a, b, name, results)
        return None if found is None else found[:2]

    out = []
    # The table's rows ("1"-"8") and the ~10k-grasp table's ("1u"-"8u"), each checked where any of its rows ran.
    suffixes = [x for x in ("", "u") if any(f"{n}{x}" in rows for n in "12345678")] or [""]
    later = [k for k in ("r", "g", "t") if cell(f"6{k}", "seen") is not None]  # the rows between the two tables

    def floor(label: str, key: str, seen: float, unseen: float) -> None:
        """A success target: at least ``seen`` / ``unseen``."""
        s, u = cell(key, "seen"), cell(key, "unseen")
        out.append(_target(label, key, s, u,
                           None if s is None or u is None else s[0] >= seen and u[0] >= unseen,
                           "-" if s is None or u is None else
                           f"{100 * (s[0] - seen):+.1f} / {100 * (u[0] - unseen):+.1f} points",
                           s is not None and u is not None and s[0] + 2 * s[1] >= seen and u[0] + 2 * u[1] >= unseen))

    for x in suffixes:
        e = ("3e",) if x == "" else ()  # the phi_o(g) label rows ran with the first table only
        for pl in (f"3{x}", *e):
            s, u, b_s = cell(pl, "seen"), cell(pl, "unseen"), cell(f"1{x}", "seen")
            ratio = s[0] / b_s[0] if s and b_s and b_s[0] > 0 else None
            out.append(_target("PL at least 1.5x indiscriminate (seen)", f"{pl} / 1{x}", s, u,
                               None if ratio is None else ratio >= 1.5,
                               "-" if ratio is None else f"{ratio:.2f}x"))
        pairs = [(f"{n}{x}", f"3{x}") for n in "678"] + ([("8", "3e"), ("7e", "3e")] if x == "" else [])
        for es, pl in pairs:
            s, u = diff(es, pl, "seen"), diff(es, pl, "unseen")
            out.append(_target("ES rows at least 15 points above PL (seen)", f"{es} - {pl}", s, u,
                               None if s is None else s[0] >= 0.15,
                               "-" if s is None else f"{100 * (s[0] - 0.15):+.1f} points",
                               s is not None and s[0] + 2 * s[1] >= 0.15))
        pairs = [(f"{n}{x}", f"3{x}") for n in "45"] + ([("4e", "3e"), ("5e", "3e")] if x == "" else [])
        for no, pl in pairs:
            s, u = diff(no, pl, "seen"), diff(no, pl, "unseen")
            out.append(_target("Aux(0) and ES (autoencoder) no better than PL", f"{no} - {pl}", s, u,
                               None if s is None or u is None else s[0] <= 2 * s[1] and u[0] <= 2 * u[1],
                               "-" if s is None else f"{100 * s[0]:+.1f} / {100 * u[0]:+.1f} points"))
        extra = [f"2{k}" for k in later if cell(f"2{k}", "seen")] if x == "" else []
        pairs = [(f"2{x}", f"6{x}")] + ([("2e", "8"), *[(o, f"6{o[1:]}") for o in extra]] if x == "" else [])
        for oracle, es in pairs:
            s, u = diff(oracle, es, "seen"), diff(oracle, es, "unseen")
            out.append(_target("oracle at least row 6 (seen)", f"{oracle} - {es}", s, u,
                               None if s is None else s[0] >= 0.0,
                               "-" if s is None else f"{100 * s[0]:+.1f} points",
                               s is not None and s[0] + 2 * s[1] >= 0.0))
        for key in (f"2{x}", *extra):
            floor("row 2 (oracle) at least 55 % seen, 35 % unseen", key, 0.55, 0.35)
        for key in (f"6{x}", *([f"6{k}" for k in later] if x == "" else [])):
            floor("row 6 at least 60 % seen, 40 % unseen", key, 0.60, 0.40)
        floor("row 8 at least 70 % seen, 50 % unseen", f"8{x}", 0.70, 0.50)
        s, u = cell(f"8{x}", "composite_seen"), cell(f"8{x}", "composite_unseen")
        cs, cu = cell(f"1{x}", "composite_seen"), cell(f"1{x}", "composite_unseen")
        ok = None if s is None or u is None or cs is None or cu is None else (
            s[0] >= 0.55 and u[0] >= 0.45 and s[0] > cs[0] and u[0] > cu[0])
        out.append(_target("composite goals at least 55 % / 45 %, above row 1's chance", f"8{x} (composite)", s, u,
                           ok, "-" if s is None or u is None else
                           f"{100 * (s[0] - 0.55):+.1f} / {100 * (u[0] - 0.45):+.1f} points"))
    return out


# -- the labels against the simulation's truth ------------------------------------------------------------------
def label_quality(preset: str, rows: dict[str, dict[str, Any]],
                  results: Path | None = None) -> dict[str, dict[str, Any]]:
    """Each row's labels read against the simulation's truth: its ``result.json``'s ``label_quality`` (rows run
    since the loop records it), else ``ablation_<preset>_labels.json`` (``benchmarks/studies/label_quality.py``,
    from the row's run folder). Rows with neither are left out.
    """
    path = preset_results(preset, results) / f"ablation_{preset}_labels.json"
    saved = json.loads(path.read_text())["rows"] if path.exists() else {}
    out = {}
    for key in ROWS:
        r = rows.get(key)
        if r is not None and "label_quality" in r:
            out[key] = {"labels": r["labels"], "quality": r["label_quality"]}
        elif key in saved:
            out[key] = saved[key]
    return out


def report(preset: str, results: Path | None = None) -> dict[str, Any]:
    """Write the JSON, the markdown table and the plots from the cached rows, into :func:`preset_results`."""
    rows = gather(preset, results)
    summary: dict[str, Any] = {
        "preset": preset, "date": time.strftime("%Y-%m-%d"), "commit": common.git_commit(),
        "dirty": common.git_dirty(), "machine": platform.platform(),
        "rows": {k: {n: r[n] for n in ("title", "labels", "paper", "seen", "unseen", "grasps", "best", "rates",
                                         "label_counts", "sources", "curve", "wall_s", "commit", "date")
                     if n in r} | {n: r[n] for n in ("composite_seen", "composite_unseen") if n in r}
                 for k, r in rows.items()},
    }
    summary["comparisons"] = comparisons(preset, results)
    summary["targets"] = targets(preset, rows, results)
    references = [k for k in PRESET_REFERENCES.get(preset, ()) if load_trials(preset, k, "seen", results)]
    summary["grasp_breakdown"] = grasp_breakdown(preset, [*rows, *references], results)
    text = (markdown(preset, rows) + reference_markdown(preset, results) + "\n"
            + comparison_markdown(summary["comparisons"], summary["targets"], summary["grasp_breakdown"]))
    quality = label_quality(preset, rows, results)
    if quality:
        summary["label_quality"] = quality
        text += "\n" + label_markdown(quality)
    folder = preset_results(preset, results)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"ablation_{preset}.json").write_text(json.dumps(summary, indent=1))
    (folder / f"ablation_{preset}.md").write_text(text)
    if rows:
        bar_plot(rows, folder / f"ablation_{preset}.png")
        curve_plot(rows, folder / f"ablation_{preset}_curves.png")
    print(text)
    return summary


__all__ = ["COMPARISONS", "EXTERNAL_TRIALS", "PRESET_REFERENCES", "STUDY_PRESETS", "bar_plot", "cached_dir",
           "comparison_markdown", "comparisons", "curve_plot", "gather", "grasp_breakdown", "label_markdown",
           "label_quality", "load_trials", "markdown", "paired_difference", "paired_rows", "preset_results",
           "reference_markdown", "report", "targets"]
