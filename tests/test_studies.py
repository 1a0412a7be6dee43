"""benchmarks/studies/: every study imports from the checkout and writes into benchmarks/studies/results by default,
no module there is over 500 lines, its README has a line for each study whose result files exist, and
scene_camera.py's smoke run (the other studies' runs are in their own test files)."""

from __future__ import annotations

import importlib
import re
from pathlib import Path

import pytest

from benchmarks.common import STUDIES_RESULTS
from benchmarks.studies import flags

STUDIES = Path(__file__).resolve().parents[1] / "benchmarks" / "studies"
#: Modules of the folder that are parts of the studies, not studies.
PARTS = {"__init__", "flags", "goal_critic_data"}
SCRIPTS = sorted(p.stem for p in STUDIES.glob("*.py") if p.stem not in PARTS)


def test_the_folder_holds_the_studies() -> None:
    assert STUDIES_RESULTS == STUDIES / "results"
    assert {"goal_critic_study", "physics_candidate", "label_quality", "scene_camera"} <= set(SCRIPTS)
    assert len(SCRIPTS) >= 19


@pytest.mark.parametrize("name", SCRIPTS)
def test_each_study_imports_and_writes_into_the_studies_results(name: str) -> None:
    module = importlib.import_module(f"benchmarks.studies.{name}")
    assert callable(module.main)
    results = getattr(module, "RESULTS", None)  # a script's default folder or file, where it names one
    if results is not None:
        assert Path(results).is_relative_to(STUDIES_RESULTS), results


def test_the_common_flags_default_to_the_studies_results_and_an_explicit_folder_wins(tmp_path: Path) -> None:
    assert flags.parent_parser().parse_args([]).results == STUDIES_RESULTS
    assert flags.parent_parser(seed=3).parse_args(["--results", str(tmp_path)]).results == tmp_path
    assert "benchmarks/studies/results" in flags.parent_parser().format_help()
    from benchmarks.studies.physics_speed import Args

    assert flags.parse_script_args(Args, "physics_speed", None, []).out == STUDIES_RESULTS / "physics_speed.json"
    assert flags.parse_script_args(Args, "physics_speed", None, ["--results", str(tmp_path)]).out == (
        tmp_path / "physics_speed.json")


def test_no_module_of_the_studies_is_over_500_lines() -> None:
    lengths = {p.name: len(p.read_text().splitlines()) for p in STUDIES.glob("*.py")}
    assert max(lengths.values()) <= 500, lengths


def _expand(name: str) -> list[str]:
    """``a.{json,png}`` -> ``['a.json', 'a.png']``."""
    m = re.fullmatch(r"(.*)\{(.*)\}(.*)", name)
    return [m.group(1) + part + m.group(3) for part in m.group(2).split(",")] if m else [name]


def test_the_readme_has_a_line_for_each_study_and_its_result_files_exist() -> None:
    rows = [line.split(" | ") for line in (STUDIES / "README.md").read_text().splitlines()
            if line.startswith("| `")]
    named = {re.match(r"\| `(\w+)\.py`", row[0]).group(1) for row in rows}  # type: ignore[union-attr]
    assert named == set(SCRIPTS)
    for row in rows:
        assert len(row) == 4 and all(cell.strip() for cell in row), row[0]
        files = [f for cited in re.findall(r"`([^`]+)`", row[3]) for f in _expand(cited)]
        assert files, row[0]
        missing = [f for f in files if not (STUDIES_RESULTS / f).is_file()]
        assert not missing, f"{row[0]}: {missing}"


def test_scene_camera_sees_the_objects_larger_from_the_tray_camera(tmp_path: Path) -> None:
    from benchmarks.studies import scene_camera

    result = scene_camera.main(["--bins", "2", "--results", str(tmp_path)])
    assert (tmp_path / "scene_camera.json").is_file()
    assert result["tray_over_anchor_ratio"]["min"] > 1  # the tray camera is framed on the tray
    assert set(result["object_pixels_mean"]) == {"tray", "anchor"}
