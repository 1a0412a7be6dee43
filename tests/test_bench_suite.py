"""``g2v-bench``: the suite is the front page's list, the list names every benchmark, a smoke run of each writes
plausible figures into the folder asked for (never benchmarks/results), the report puts them beside the paper's
anchors and the committed one is today's, bad names are one clear error; the committed results are portable and
hold only what the suite writes and reads; the README's figure commands are suite entries.

ablation's smoke run is tested in tests/test_ablation.py; it is left out here.
"""

from __future__ import annotations

import fnmatch
import json
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from benchmarks.report import build_report
from benchmarks.suite import BENCHMARKS, NAMES, PAPER_64, SHIPPED_64
from g2v_sb3 import bench_cli

ROOT = Path(__file__).resolve().parents[1]
BENCH = Path(sys.executable).parent / "g2v-bench"
SMOKE = [n for n in NAMES if n != "ablation"]
RESULTS = ROOT / "benchmarks" / "results"
#: The suite: one script a table or headline figure of the front page.
SUITE = ("throughput", "collect_throughput", "buffer_memory", "embedding_table", "localise_grasp", "grasp_hold",
         "ablation", "table2_eval", "sb3_door", "learning_curves", "closed_loop_ceiling", "closed_loop_learning",
         "distributed_loop")


def _bench(*args: str, ok: bool = True) -> subprocess.CompletedProcess[str]:
    out = subprocess.run([str(BENCH), *args], cwd=ROOT, capture_output=True, text=True, timeout=600)
    if ok:
        assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    return out


def _rate(x: Any) -> bool:
    return isinstance(x, (int, float)) and 0.0 <= x <= 1.0


@pytest.fixture(scope="module")
def smoke(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    results = tmp_path_factory.mktemp("bench")
    committed = {p: p.stat().st_mtime for p in RESULTS.rglob("*")}
    out = _bench("run", *SMOKE, "--preset", "smoke", "--results", str(results), "--no-progress", "--quiet")
    assert {p: p.stat().st_mtime for p in RESULTS.rglob("*")} == committed  # the committed results are untouched
    data = {p.stem: json.loads(p.read_text()) for p in results.glob("*.json")}
    return results, data | {"_stdout": out.stdout}


def test_list_names_every_benchmark_with_a_cost_per_preset() -> None:
    text = _bench("list").stdout
    header, *lines = text.splitlines()
    assert header.split()[-3:] == ["smoke", "cpu", "paper"]
    rows = {line.split()[0]: line for line in lines if line and not line.startswith(" ")}
    assert set(NAMES) <= set(rows) and NAMES == SUITE
    for b in BENCHMARKS:
        assert b.measures in rows[b.name]
        assert rows[b.name].rstrip().endswith("= cpu") == (b.paper is None)  # a paper budget of its own, or said


def test_smoke_run_writes_every_benchmark_json_with_plausible_figures(smoke: tuple[Path, dict[str, Any]]) -> None:
    results, data = smoke
    table1 = f"embedding_table_{SHIPPED_64}"
    expected = {"throughput", "collect_throughput", "buffer_memory", table1, f"embedding_table_{PAPER_64}",
                "localise_grasp", "learning_curves", "distributed_loop", "grasp_hold", "closed_loop_ceiling",
                "closed_loop_learning"}
    assert expected | {"shipped_policies", "table2_localiser", "sb3_door"} <= set(data), sorted(data)
    for name in expected:  # the provenance write_results stamps
        assert data[name]["commit"] and len(data[name]["date"]) == 10 and data[name]["machine"], name
        assert "-dirty" not in data[name]["commit"] and isinstance(data[name]["dirty"], bool), name
    t = data["throughput"]
    assert t["ratio_ours_over_baseline"]["32"]["episodes_per_s"] > 0 and len(t["measurements"]) == 3
    assert all(m["episodes_per_s"] > 0 for m in t["measurements"] if m["env"].startswith("g2v"))
    assert t["early_stop_of_the_lift"]["grasps"] == 4 and t["early_stop_of_the_lift"]["outcomes_that_differ"] == 0
    ours = data["collect_throughput"]["measurements"][0]
    assert ours["collector"] == "g2v-collect" and ours["triplets_per_hour_per_core"] > 0 and _rate(ours["success_rate"])
    row = data["buffer_memory"]["results"][0]
    assert row["ratio_stock_over_ours_allocated"] > 1 and row["stock_her_bytes_per_transition"] > 6 * 36 * 36 * 3
    for name in (SHIPPED_64, PAPER_64):  # Table 1, a file a model, each naming its model
        table = data[f"embedding_table_{name}"]
        assert table["model_name"] == name and table["model"] == f"g2v_sb3/weights/{name}.pt"
        assert table["paper"]["retrieval"]["seen"] == 0.88 and set(table["rows"]) == {"grasp2vec", "untrained",
                                                                                      "autoencoder"}
        assert all(_rate(s["retrieval"]) and _rate(s["localisation"]) for r in table["rows"].values()
                   for s in r.values())
    for r in data["localise_grasp"]["results"]:
        assert _rate(r["success"]) and 1.0 <= r["attempts"] <= 5.0 and r["success_1_attempt"] <= r["success"]
    run = data["learning_curves"]["runs"]["qtopt-pose"]
    assert run["env_steps"] == 8 and run["env_steps_per_s"] > 0
    assert all(_rate(p[s]) for p in run["curve"] for s in ("train", "test"))
    (shipped,) = data["shipped_policies"]["runs"]  # the default policy on today's row 8u's first trials
    assert shipped["name"] == "blob_hold" and shipped["row"] == "benchmarks/results/ablation_cpu10k/row_8u"
    assert all(shipped[s]["n_paired"] == 2 and _rate(shipped[s]["success"]) for s in ("seen", "unseen"))
    (localiser,) = data["table2_localiser"]["runs"]
    assert localiser["preset"] == "cpu10k" and localiser["trials"] == 2
    assert _rate(localiser["composite_unseen"]["success"])
    (door,) = data["sb3_door"]["runs"]
    assert door["grasps"] == 16 and door["critic"] == "goal_match"
    assert all(door[s]["n"] == 2 for s in ("seen", "unseen"))
    hold = data["grasp_hold"]["splits"]
    assert all(_rate(r["rates"][p]["held"]) and r["rates"][p]["n"] == 2 for r in hold.values() for p in r["rates"])
    ceiling = {(r["cell"]["control"], r["cell"]["variant"], r["cell"]["controller"], r["cell"]["split"]): r
               for r in data["closed_loop_ceiling"]["results"]}
    assert ("continuous", "arrive", "grasp", "test") in ceiling and ("pose", "default", "pose", "train") in ceiling
    assert ("discrete", "default", "still", "test") in ceiling
    assert all(r["episodes"] == 1 and r["outcomes"] == [int(r["success"])] for r in ceiling.values())
    learned = data["closed_loop_learning"]["runs"][0]
    assert learned["env_steps"] == 20 and learned["selected"]["steps"] in (10, 20)
    assert len(learned["selected"]["final_1"]["seen"]["outcomes"]) == 1
    one = data["distributed_loop"]["runs"][0]
    assert one["collectors"] == 1 and one["grasps"] > 0 and one["grasps_per_s"] > 0
    assert one["ratio_over_one_process"] == 1
    assert (results / "learning_curves.png").is_file() and (results / f"{table1}.md").is_file()


def test_report_puts_the_smoke_figures_beside_the_papers_anchors(smoke: tuple[Path, dict[str, Any]]) -> None:
    results, data = smoke
    page_path = results / "page.md"
    _bench("report", "--results", str(results), "--out", str(page_path))
    page = page_path.read_text()
    ratio = data["throughput"]["ratio_ours_over_baseline"]["32"]["episodes_per_s"]
    assert f"| {ratio:.1f}x |" in page and "(KukaDiverseObjectEnv)" in page
    seen = data[f"embedding_table_{SHIPPED_64}"]["rows"]["grasp2vec"]["seen"]
    assert f"| {100 * seen['retrieval']:.1f} %, {100 * seen['localisation']:.1f} % | 88.0 %, 96.0 % (paper, seen) |" \
        in page  # Table 1
    assert "80.8 / 62.9 % (paper)" in page and "51.9 / 42.9 % (paper)" in page  # the instance-grasping figures
    assert "78.4 / 45.4 % (paper)" in page  # Table 2's row 8, shown unmeasured: no ablation JSON in the folder
    assert page.count("\nMeasured: ") == len(list(results.glob("*.json")))  # a section a suite file
    assert data[f"embedding_table_{SHIPPED_64}"]["commit"] in page
    assert "| shipped `blob_hold`: instance success" in page and "`LocalisingGrasper` (critic)" in page
    assert build_report(results) == build_report(results)  # no clock, no git: the same files, the same page


def test_unknown_benchmark_or_preset_is_one_clear_error() -> None:
    out = _bench("run", "throughput", "nosuch", ok=False)
    assert out.returncode == 2 and "unknown benchmark 'nosuch'" in out.stderr and "distributed_loop" in out.stderr
    assert "Traceback" not in out.stderr
    out = _bench("run", "throughput", "--preset", "fast", ok=False)
    assert out.returncode == 2 and "'fast'" in out.stderr and "'smoke', 'cpu', 'paper'" in out.stderr


def test_dry_run_prints_each_presets_commands_with_the_results_folder() -> None:
    out = _bench("run", "all", "--preset", "cpu", "--dry-run").stdout
    commands = [line for line in out.splitlines() if not line.startswith("#")]
    assert len(commands) == len(NAMES)
    assert any(c.endswith(f"learning_curves.py --workers 2 --results {ROOT / 'benchmarks' / 'results'}")
               for c in commands)  # cpu: the arguments of today's JSON
    assert any("ablation.py --preset cpu10k " in c for c in commands)  # today's Table 2
    assert any("table2_eval.py headline --results" in c for c in commands)
    paper = _bench("run", "throughput", "ablation", "--preset", "paper", "--dry-run").stdout.splitlines()
    assert paper[0].endswith(f"throughput.py --results {ROOT / 'benchmarks' / 'results' / 'paper'}")
    assert "--preset paper" in paper[1] and paper[1].endswith(f"--results {ROOT / 'benchmarks' / 'results'}")


def test_benchmarks_is_not_installed_and_g2v_bench_runs_the_checkouts_suite(tmp_path: Path) -> None:
    outside = subprocess.run([sys.executable, "-c", "import benchmarks"], cwd=tmp_path, capture_output=True, text=True)
    assert outside.returncode == 1 and "No module named 'benchmarks'" in outside.stderr  # not in site-packages
    out = subprocess.run([str(BENCH), "run", "throughput", "--dry-run"], cwd=tmp_path, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert f" {ROOT / 'benchmarks' / 'throughput.py'} --seconds 2 " in out.stdout.splitlines()[0]  # the checkout's
    assert bench_cli.checkout_root() == ROOT


def test_g2v_bench_outside_a_checkout_says_where_it_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    package = tmp_path / "site-packages" / "g2v_sb3"
    assert bench_cli.checkout_root(package) is None  # an installed package: nothing beside it
    (tmp_path / "site-packages" / "benchmarks").mkdir(parents=True)
    (tmp_path / "site-packages" / "benchmarks" / "suite.py").touch()  # another project's `benchmarks`
    (tmp_path / "site-packages" / "pyproject.toml").write_text('[project]\nname = "torchrl"\n')
    assert bench_cli.checkout_root(package) is None
    monkeypatch.setattr(bench_cli, "checkout_root", lambda: None)
    with pytest.raises(SystemExit) as e:
        bench_cli.cli(["list"])
    assert str(e.value).startswith("g2v-bench runs from a checkout of grasp2vec-gym: ") and "./dev.sh" in str(e.value)


def test_the_suite_names_the_default_models_by_name() -> None:
    from g2v_sb3.representation.embedding import DEFAULT_EMBEDDINGS, PRETRAINED_NAMES

    assert SHIPPED_64 == DEFAULT_EMBEDDINGS[64] and PAPER_64 in PRETRAINED_NAMES


def test_the_committed_report_is_a_fresh_one_of_the_committed_results() -> None:
    """REPORT.md is `g2v-bench report` of the suite's JSON as committed: a suite JSON newer than the page fails."""
    assert (RESULTS / "REPORT.md").read_text() == build_report(RESULTS), "run `g2v-bench report`"


def _committed_results() -> list[Path]:
    folders = (RESULTS, ROOT / "benchmarks" / "studies" / "results")
    return sorted(p for f in folders for p in f.rglob("*") if p.suffix in (".json", ".md") and p.is_file())


#: An absolute path (of the machine that made a result) and a commit marked as differing from what was measured.
ABSOLUTE = re.compile(r"(?<![\w.:/-])/(?:work|tmp|root|home|Users|var|mnt|opt|private)/")
DIRTY = re.compile(r"\b[0-9a-f]{7,40}-dirty\b")


def test_committed_results_record_no_absolute_path_and_no_dirty_commit() -> None:
    bad = [f"{p.relative_to(ROOT)}: {m[0]}" for p in _committed_results() for text in [p.read_text()]
           for m in [ABSOLUTE.search(text) or DIRTY.search(text)] if m]
    assert not bad, bad[:10]


def test_benchmarks_results_holds_what_the_suite_writes_and_reads_and_todays_table2() -> None:
    from benchmarks.table2_eval import OUTPUTS

    stems = {Path(o.replace("{preset}", "cpu10k")).stem for b in BENCHMARKS for o in b.outputs}
    stems |= set(OUTPUTS.values())  # table2_eval's subcommands (today's table's evaluations)
    others = [p.name for p in RESULTS.iterdir() if p.name != "REPORT.md" and not fnmatch.fnmatch(p.name,
              "ablation_cpu10k*") and p.name.split(".")[0] not in stems]
    assert not others, others


def test_the_readmes_figure_commands_are_suite_entries() -> None:
    readme = (ROOT / "README.md").read_text()
    named = re.findall(r"g2v-bench run ([\w-]+)", readme)
    assert named and set(named) - {"all"} <= set(NAMES), sorted(set(named) - set(NAMES))
    scripts = re.findall(r"python3? benchmarks/[\w/.-]+", readme)
    assert not scripts, f"the README prints figure commands as `g2v-bench run NAME`, not {scripts}"
