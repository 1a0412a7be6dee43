"""The Table 2 benchmark (``benchmarks/ablation.py``, its rows and its report): every row end to end on the smoke
budget, rows as settings, cached rows read back, paired differences and targets by hand.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from benchmarks import ablation, ablation_report, ablation_rows
from benchmarks.studies import label_quality
from g2v_sb3.reward.labels import LabelScheme

COMMITTED = Path(__file__).resolve().parents[1] / "benchmarks" / "results"
#: Where the older tables (cpu3k, cpu10k_paper44, cpu10k_fast44) are kept.
STUDIES = Path(__file__).resolve().parents[1] / "benchmarks" / "studies" / "results"


def test_rows_are_named_as_in_the_paper_and_are_settings_not_ids() -> None:
    rows = ablation_rows.ROWS
    assert [rows[k].labels_name for k in "12345678"] == [
        "n/a", "oracle labels", "PL", "PL + Aux(0)", "PL + ES (autoencoder)", "PL + ES (grasp2vec)",
        "PL + Aux + ES (grasp2vec)", "PL + ES (grasp2vec)"]
    assert [rows[k].conditioning for k in "12345678"] == ["none", *["image"] * 6, "embedding"]
    assert [k for k, r in rows.items() if r.composite] == ["1", "8", "1u", "8u", "8k"]
    # 8k is 8u collecting with all of the grasp critic's candidates, and nothing else
    u, k = ablation.preset_config("cpu10k", "8u").to_dict(), ablation.preset_config("cpu10k", "8k").to_dict()
    assert {f for f in u if u[f] != k[f]} == {"name", "proposer", "n_proposals"}
    assert (k["proposer"], k["n_proposals"], k["eval_proposer"]) == ("critic", 64, "critic")
    # Rows 6 and 8 differ by their conditioning only; 6 and 6s by the scene tower; 3 and 3e by the conditioning.
    six, eight = ablation.preset_config("cpu3k", "6"), ablation.preset_config("cpu3k", "8")
    assert six.labels == eight.labels == LabelScheme(pl=True, es=True) and six.es_model == eight.es_model
    assert (six.conditioning, eight.conditioning) == ("image", "embedding") and eight.composite
    assert ablation.preset_config("cpu3k", "6s").scene == "own"
    assert ablation.preset_config("cpu3k", "5").uses_autoencoder
    assert ablation.preset_config("cpu3k", "2").labels.oracle and ablation.preset_config("cpu3k", "6").name == "row 6"
    # 6r is 6p whose policy is refitted after the last chunk, and nothing else
    p, r = ablation.preset_config("cpu3k", "6p").to_dict(), ablation.preset_config("cpu3k", "6r").to_dict()
    assert {k for k in p if p[k] != r[k]} == {"name", "refit_steps"} and r["refit_steps"] == 1500
    assert rows["6r"].title.endswith("the study's learner, refitted")
    # 6t is 6r evaluated on the grasp critic's proposals; cpu10k is the cpu3k preset with 650 bins (~10k grasps)
    t = ablation.preset_config("cpu3k", "6t").to_dict()
    assert {k for k in r if r[k] != t[k]} == {"name", "eval_proposer"} and t["eval_proposer"] == "critic"
    big = ablation.preset_config("cpu10k_paper44", "6t").to_dict()
    assert {k for k in t if t[k] != big[k]} == {"bins", "validate_every"} and big["bins"] == 650
    # cpu10k is cpu10k_paper44 with today's physics and grasp2vec weights, and nothing else
    new, old = ablation.preset_config("cpu10k", "6u").to_dict(), ablation.preset_config("cpu10k_paper44", "6u")
    assert {k for k in new if new[k] != old.to_dict()[k]} == {"physics", "embedding"}
    assert (old.physics, old.embedding) == ("reference", "paper44_64") == (t["physics"], t["embedding"])
    assert (new["physics"], new["embedding"]) == ("fast", "mixloc32k_64")
    # cpu10k_fast44 is the rerun with the first table's weights: one change apart from each table
    for k in ("1u", "8u"):
        mid, rerun = ablation.preset_config("cpu10k_fast44", k).to_dict(), ablation.preset_config("cpu10k", k).to_dict()
        assert {f for f in mid if mid[f] != rerun[f]} == {"embedding"} and mid["embedding"] == "paper44_64"
        first = ablation.preset_config("cpu10k_paper44", k).to_dict()
        assert {f for f in mid if mid[f] != first[f]} == {"physics"} and mid["physics"] == "fast"
    # The ~10k table's rows are the paper's rows with 6u's learner; goals of the set are labelled only where the
    # labels score goals (ES), and the goal CNN exists only where the goal is an image.
    u = {k: ablation.preset_config("cpu10k", f"{k}u").to_dict() for k in "12345678"}
    plain = {k: ablation.preset_config("cpu10k", k).to_dict() for k in "12345678"}
    for k in "12345678":
        differ = {f for f in u[k] if u[k][f] != plain[k][f]} - {"name"}
        expected = {"steps_per_grasp", "refit_steps", "eval_proposer"}
        expected |= {"goal_encoder"} if k not in "18" else set()
        expected |= {"label_goal_set"} if k in "25678" else set()
        assert differ == expected, k
        assert u[k]["refit_steps"] == 4500 and u[k]["eval_proposer"] == "critic"
    assert ablation_rows.ROWS["6u"].learner == (*ablation_rows.STUDY_LEARNER, *ablation_rows.REFIT_LONG,
                                                 *ablation_rows.CRITIC_AT_TEST)
    assert ablation.PRESETS["cpu10k_paper44"]["rows"] == ["6t", *[f"{k}u" for k in "12345678"]]
    assert ablation.PRESETS["cpu10k"]["rows"] == [f"{k}u" for k in "12345678"]
    with pytest.raises(ValueError, match="row '9'"):
        ablation_rows.row("9")


def test_the_committed_cpu3k_rows_read_back_to_the_committed_report(tmp_path: Path) -> None:
    """The cached rows were made before rows were settings (their configs name a row key): the report made from
    them now is the committed one, byte for byte, and a run of a cached row reads it back instead of rerunning."""
    results = tmp_path / "results"
    shutil.copytree(STUDIES / "ablation_cpu3k", results / "ablation_cpu3k", ignore=shutil.ignore_patterns("*.pt"))
    for folder in {p.split("/")[0] for p in ablation_report.EXTERNAL_TRIALS.values()}:  # the outside policies'
        for committed_results in (COMMITTED, STUDIES):
            if (committed_results / folder).exists():
                shutil.copytree(committed_results / folder, results / folder, ignore=shutil.ignore_patterns("*.pt"),
                                dirs_exist_ok=True)
    summary = ablation.main(["--preset", "cpu3k", "--report", "--results", str(results)])
    found = {(c["row"], c["against"]) for c in summary["comparisons"]}
    assert {("sb3_door", "8"), ("sb3_door", "row8_critic")} <= found
    assert (results / "ablation_cpu3k.md").read_text() == (STUDIES / "ablation_cpu3k.md").read_text()
    committed = json.loads((STUDIES / "ablation_cpu3k.json").read_text())
    for key in ("commit", "dirty", "date", "machine"):  # provenance: this run's, not the rows' (the kernel changes)
        committed.pop(key, None)
        summary.pop(key, None)
    assert json.loads(json.dumps(summary)) == committed
    for key in ("1", "6s"):
        cached = ablation.run_row("cpu3k", key, tmp_path / "work", 1, 0, results)
        assert cached["seen"] == summary["rows"][key]["seen"]
    assert not (tmp_path / "work").exists()  # nothing ran


def test_a_row_made_before_the_physics_and_embedding_settings_reads_back_only_with_its_own(
        tmp_path: Path) -> None:
    results = tmp_path / "results"
    # the first ~10k table's row 8u, put where today's preset keeps its rows: it refuses, naming the setting
    shutil.copytree(STUDIES / "ablation_cpu10k_paper44" / "row_8u", results / "ablation_cpu10k" / "row_8u",
                    ignore=shutil.ignore_patterns("*.pt"))
    with pytest.raises(ValueError, match=r"other settings \(embedding='paper44_64', not 'mixloc32k_64'\)"):
        ablation.run_row("cpu10k", "8u", tmp_path / "work", 1, 0, results)
    with pytest.raises(ValueError, match=r"other settings \(physics='reference', not 'fast'\)"):
        ablation.run_row("cpu10k", "8u", tmp_path / "work", 1, 0, results, embedding="paper44_64")
    # it reads back with both settings it was made with, and under its own preset (which pins them) with none
    cached = ablation.run_row("cpu10k", "8u", tmp_path / "work", 1, 0, results, physics="reference",
                              embedding="paper44_64")
    assert cached["seen"]["success"] == pytest.approx(0.623, abs=5e-4)  # the README's 62.3
    shutil.copytree(results / "ablation_cpu10k", results / "ablation_cpu10k_paper44")
    assert ablation.run_row("cpu10k_paper44", "8u", tmp_path / "work", 1, 0, results)["seen"] == cached["seen"]
    # a setting against a preset's pin is an error before anything runs, on the command line too
    with pytest.raises(ValueError, match="preset 'cpu10k_paper44' is made with physics 'reference'.*not 'fast'"):
        ablation.run_row("cpu10k_paper44", "8u", tmp_path / "work", 1, 0, results, physics="fast")
    with pytest.raises(SystemExit):
        ablation.parse_args(["--preset", "cpu3k", "--embedding", "mixloc32k_64"])
    assert not (tmp_path / "work").exists()  # nothing ran


def test_the_old_cpu_preset_says_it_was_renamed_and_each_table_reports_from_its_own_folder(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        ablation.parse_args(["--preset", "cpu", "--report"])
    assert "renamed 'cpu3k'" in capsys.readouterr().err
    with pytest.raises(ValueError, match="renamed 'cpu3k'.*today's table is 'cpu10k'"):
        ablation.preset_config("cpu", "8")
    # today's table in benchmarks/results, the older ones with the studies; --results wins
    assert ablation_report.cached_dir("cpu10k", "8u") == COMMITTED / "ablation_cpu10k" / "row_8u"
    for preset in ("cpu3k", "cpu10k_paper44", "cpu10k_fast44"):
        assert ablation_report.preset_results(preset) == STUDIES
        assert ablation_report.gather(preset), preset  # its committed rows load from there
    assert ablation_report.preset_results("cpu3k", tmp_path) == tmp_path
    assert ablation.parse_args(["--preset", "cpu10k_paper44"]).results is None  # the preset's folder
    # another table's rows are read from their own committed folder (the suite's cpu run names benchmarks/results);
    # a folder of its own is read alone
    first = json.loads((STUDIES / "ablation_cpu10k_paper44" / "row_8u" / "trials_seen.json").read_text())
    for results in (None, COMMITTED):
        assert ablation_report.load_trials("cpu10k", "cpu10k_paper44:8u", "seen", results) == first
    assert ablation_report.load_trials("cpu10k", "cpu10k_paper44:8u", "seen", tmp_path) is None


def test_the_smoke_preset_runs_every_row_and_writes_the_report(tmp_path: Path) -> None:
    summary = ablation.main(["--preset", "smoke", "--work", str(tmp_path / "work"), "--results",
                             str(tmp_path / "results")])
    assert sorted(summary["rows"]) == sorted(ablation_rows.TABLE_ROWS)
    for key, r in summary["rows"].items():
        assert r["seen"]["n"] == 2 and r["unseen"]["n"] == 2, key
        assert 0.0 <= r["seen"]["success"] <= 1.0
        assert r["grasps"] > 0 and r["curve"], key
    assert {"composite_seen", "composite_unseen"} <= set(summary["rows"]["8"])
    md = (tmp_path / "results" / "ablation_smoke.md").read_text()
    assert "| 6 | raw image CNN | PL + ES (grasp2vec) |" in md and "80.1" in md
    for name in ("ablation_smoke.png", "ablation_smoke_curves.png", "ablation_smoke.json"):
        assert (tmp_path / "results" / name).stat().st_size > 0
    # Each row's labels against the simulation's truth: in its result and the report, and rebuilt from its run
    # folder's chunks by benchmarks/studies/label_quality.py to the same figures; the oracle's commanded labels are
    # true.
    assert set(summary["label_quality"]) == set(ablation_rows.TABLE_ROWS)
    assert "Labels against the simulation's truth" in md
    rebuilt = label_quality.main(["--preset", "smoke", "--work", str(tmp_path / "work"), "--results",
                                  str(tmp_path / "labels")])
    for key in ablation_rows.TABLE_ROWS:
        assert rebuilt["rows"][key]["quality"] == summary["label_quality"][key]["quality"], key
    assert summary["label_quality"]["2"]["quality"]["commanded"]["wrong"] == 0.0
    # Cached rows are read back, not rerun; a cached row made with other settings is refused.
    again = ablation.run_row("smoke", "3", tmp_path / "work", 0, 0, tmp_path / "results")
    assert again["seen"] == summary["rows"]["3"]["seen"]
    cached = tmp_path / "results" / "ablation_smoke" / "row_3" / "result.json"
    data = json.loads(cached.read_text())
    data["config"]["bins"] = 99
    cached.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="bins=99, not 2"):
        ablation.run_row("smoke", "3", tmp_path / "work", 0, 0, tmp_path / "results")


def test_the_benchmark_refuses_unknown_presets_and_rows() -> None:
    with pytest.raises(SystemExit):
        ablation.parse_args(["--preset", "huge"])
    with pytest.raises(SystemExit):
        ablation.parse_args(["--rows", "3,9"])
    with pytest.raises(ValueError, match="preset 'huge'"):
        ablation.preset_config("huge", "3")
    text = ablation.dry_run("paper", ["6"], 1)
    assert "row 6" in text and "grasps" in text and " h " in text
    # Collection hours fall as 1 / collectors; the one learner's hours do not.
    import re

    def hours(workers: int) -> tuple[float, float]:
        line = ablation.dry_run("paper", ["6"], workers).splitlines()[0]
        found = re.search(r"collection ([\d.]+) h .* learning ([\d.]+) h", line)
        assert found, line
        return float(found[1]), float(found[2])

    (c1, l1), (c10, l10) = hours(1), hours(10)
    assert c10 == pytest.approx(c1 / 10, abs=0.1) and l10 == l1
    # a refitted row's refit comes after its collection, and only there
    assert "a refit of 4,500 steps" in ablation.dry_run("cpu10k", ["6u"], 1)
    assert "refit" not in ablation.dry_run("paper", ["6"], 1)
    with pytest.raises(SystemExit):
        ablation.parse_args(["--ray-address", "auto"])  # without --backend ray


def test_paired_differences_pair_trials_by_bin_and_goal_and_the_targets_read_them(tmp_path: Path) -> None:
    def trial(seed: int, goal: int, success: bool) -> dict:
        return {"bin_seed": seed, "goals": [goal], "held": [], "success": success}

    a = [trial(1, 5, True), trial(1, 6, True), trial(2, 7, False), trial(2, 7, True), trial(3, 8, True)]
    # b lacks (3, 8) (its goal left the tray), and has a trial a lacks; the rest pair by bin, goal and occurrence.
    b = [trial(1, 5, False), trial(1, 6, True), trial(2, 7, False), trial(2, 7, False), trial(4, 9, True)]
    mean, se, n = ablation_report.paired_difference(a, b)
    d = np.array([1.0, 0.0, 0.0, 1.0])  # by hand
    assert n == 4 and mean == pytest.approx(d.mean()) and se == pytest.approx(d.std(ddof=1) / 2)
    with pytest.raises(ValueError, match="paired trials of 5 and 1"):
        ablation_report.paired_difference(a, [trial(9, 9, True)])
    # The targets on hand-made rows: PL (row 3e) at 2x indiscriminate meets "1.5x"; row 8 at +10 points over 3e
    # misses "+15", within two standard errors of it.
    results = tmp_path / "results"
    n_trials = 100
    succ = {"1": 10, "3e": 20, "8": 30}
    for key, k in succ.items():
        folder = results / "ablation_cpu3k" / f"row_{key}"
        folder.mkdir(parents=True)
        trials = [trial(i, i, i < k) for i in range(n_trials)]
        for name in ("seen", "unseen"):
            (folder / f"trials_{name}.json").write_text(json.dumps(trials))
        p_, se_ = k / n_trials, np.sqrt(k / n_trials * (1 - k / n_trials) / n_trials)
        cell = {"success": p_, "se": se_, "n": n_trials}
        (folder / "result.json").write_text(json.dumps({"seen": cell, "unseen": cell}))
    rows = ablation_report.gather("cpu3k", results)
    found = {(t["target"], t["rows"]): t for t in ablation_report.targets("cpu3k", rows, results)}
    pl = found[("PL at least 1.5x indiscriminate (seen)", "3e / 1")]
    assert pl["met"] is True and pl["by"] == "2.00x"
    es = found[("ES rows at least 15 points above PL (seen)", "8 - 3e")]
    assert es["met"] is False and es["seen"][0] == pytest.approx(0.10) and es["within_2se"]
    assert found[("ES rows at least 15 points above PL (seen)", "6 - 3")]["met"] is None  # not run
    (c,) = [c for c in ablation_report.comparisons("cpu3k", results) if (c["row"], c["against"]) == ("8", "3e")]
    assert c["seen"]["n"] == n_trials and c["seen"]["mean"] == pytest.approx(0.10)
    # The breakdown: 3 of 4 grasps held something, 2 of those 3 the goal (success 2 of 4 = 3/4 x 2/3).
    folder = results / "ablation_cpu3k" / "row_7e"
    folder.mkdir()
    held = [{"bin_seed": 1, "goals": [g], "held": h, "success": g in h}
            for g, h in ((1, [1]), (5, [2]), (6, []), (3, [3, 4]))]
    for name in ("seen", "unseen"):
        (folder / f"trials_{name}.json").write_text(json.dumps(held))
    (b,) = ablation_report.grasp_breakdown("cpu3k", ["7e", "5e"], results)  # 5e has no trials: left out
    assert b["row"] == "7e" and b["seen"]["held"] == 0.75 and b["seen"]["goal_given_held"] == pytest.approx(2 / 3)


    # Another preset's row by "preset:key" (every preset evaluates on the same bins): 6t of cpu10k_paper44 against row
    # 8 of cpu3k, 45 against 30 successes of the same 100 trials
    folder = results / "ablation_cpu10k_paper44" / "row_6t"
    folder.mkdir(parents=True)
    for name in ("seen", "unseen"):
        (folder / f"trials_{name}.json").write_text(json.dumps([trial(i, i, i < 45) for i in range(n_trials)]))
    (folder / "result.json").write_text(json.dumps({"seen": {"success": 0.45, "se": 0.05, "n": 100},
                                                     "unseen": {"success": 0.45, "se": 0.05, "n": 100}}))
    (c,) = [c for c in ablation_report.comparisons("cpu10k_paper44", results) if c["against"] == "cpu3k:8"]
    assert c["row"] == "6t" and c["seen"]["n"] == n_trials and c["unseen"]["mean"] == pytest.approx(0.15)
    shutil.rmtree(results / "ablation_cpu3k" / "row_7e")  # the breakdown's 4 trials pair with no row
    assert not [c for c in ablation_report.comparisons("cpu3k", results) if ":" in c["against"]]
