"""benchmarks/common.py: flags built from a script's ``Args`` dataclass, read back into it, and paired differences
between two runs on the same trials, each against values worked out by hand.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from benchmarks.common import args_from, dataclass_parser, field_docs, paired_difference, parent_parser, replace_run


@dataclass(frozen=True)
class Toy:
    """A script's settings."""

    steps: int = field(default=100, metadata={"aliases": ("--budget",)})
    """env steps of training"""
    rate: float = 0.5
    """learning rate (``lr``) in 1/step: 50% a step, the help escapes it"""
    name: str = "run"
    render: bool = False
    sizes: tuple[int, ...] = (48, 64)
    """image sizes, see :func:`main`"""
    low_high: tuple[float, float] = (0.0, 1.0)
    label: str | None = field(default=None, metadata={"help": "a name for the run"})
    out: Path = Path("results")
    seed: int = 7


@dataclass
class Required:
    count: int


def test_every_field_is_a_flag_whose_defaults_make_the_dataclass_defaults() -> None:
    parser = dataclass_parser(Toy, description="toy")
    assert args_from(parser.parse_args([]), Toy) == Toy()
    flags = {s for a in parser._actions for s in a.option_strings}
    assert flags == {"-h", "--help", "--steps", "--budget", "--rate", "--name", "--render", "--no-render", "--sizes",
                     "--low-high", "--label", "--out", "--seed"}


def test_flags_parse_into_the_annotated_types() -> None:
    parser = dataclass_parser(Toy)
    argv = ["--steps", "8", "--rate", "0.25", "--name", "b", "--render", "--sizes", "32", "--low-high", "-1", "2",
            "--label", "x", "--out", "/tmp/r", "--seed", "3"]
    args = args_from(parser.parse_args(argv), Toy)
    assert args == Toy(steps=8, rate=0.25, name="b", render=True, sizes=(32,), low_high=(-1.0, 2.0), label="x",
                       out=Path("/tmp/r"), seed=3)
    assert isinstance(args.rate, float) and isinstance(args.sizes, tuple) and isinstance(args.low_high[0], float)
    again = args_from(parser.parse_args(["--budget", "9", "--no-render", "--sizes", "1", "2", "3"]), Toy)
    assert (again.steps, again.render, again.sizes) == (9, False, (1, 2, 3))


def test_bad_values_and_counts_are_argparse_errors(capsys: pytest.CaptureFixture[str]) -> None:
    parser = dataclass_parser(Toy, description="toy")
    for argv, message in ((["--steps", "1.5"], "--steps/--budget: invalid int value: '1.5'"),
                          (["--low-high", "1"], "--low-high: expected 2 arguments"),
                          (["--sizes"], "--sizes: expected at least one argument")):
        with pytest.raises(SystemExit) as e:
            parser.parse_args(argv)
        assert e.value.code == 2 and message in capsys.readouterr().err


def test_help_is_the_fields_docstring_or_metadata_with_the_default() -> None:
    helps = {a.dest: a.help for a in dataclass_parser(Toy)._actions}
    assert helps["steps"] == "env steps of training (default: 100)"
    assert helps["rate"] == "learning rate (lr) in 1/step: 50%% a step, the help escapes it (default: 0.5)"
    assert helps["sizes"] == "image sizes, see main (default: 48 64)"
    assert helps["label"] == "a name for the run (default: None)"
    assert helps["name"] == "(default: run)"  # no docstring
    assert field_docs(Toy)["steps"] == "env steps of training" and "name" not in field_docs(Toy)
    text = dataclass_parser(Toy, description="toy").format_help()
    assert "50% a step" in text and "--render, --no-render" in text


def test_parents_flags_stay_and_excluded_fields_keep_their_defaults() -> None:
    parser = dataclass_parser(Toy, parents=[parent_parser(seed=Toy.seed)], exclude=("seed", "out"))
    parser.add_argument("--out", type=Path, default=None)  # a script's own flag, its default set after parsing
    ns = parser.parse_args(["--seed", "4", "--results", "/tmp/r", "--steps", "2"])
    assert (ns.seed, ns.results, ns.out) == (4, Path("/tmp/r"), None)
    ns.out = ns.out or ns.results
    assert args_from(ns, Toy) == Toy(steps=2, seed=4, out=Path("/tmp/r"))  # --results is no field: left out
    assert args_from(argparse.Namespace(), Toy) == Toy()  # a field the namespace lacks takes its default


def test_a_field_without_a_default_is_a_required_flag(capsys: pytest.CaptureFixture[str]) -> None:
    parser = dataclass_parser(Required)
    assert args_from(parser.parse_args(["--count", "3"]), Required) == Required(3)
    with pytest.raises(SystemExit):
        parser.parse_args([])
    assert "the following arguments are required: --count" in capsys.readouterr().err


def test_what_it_cannot_build_is_a_clear_error() -> None:
    @dataclass
    class Mapping:
        weights: dict[str, float] = field(default_factory=dict)

    with pytest.raises(TypeError, match=r"Mapping.weights: annotation dict\[str, float\]: expected int, float"):
        dataclass_parser(Mapping)
    with pytest.raises(TypeError, match="expected a dataclass type"):
        dataclass_parser(argparse.Namespace)
    with pytest.raises(ValueError, match=r"exclude=\['sed'\]: not fields of Toy"):
        dataclass_parser(Toy, exclude=("sed",))


def test_paired_difference_by_hand() -> None:
    # differences a - b on the keys both hold (1, 2, 3, 4): 1, 0, 1, 0 -> mean 0.5; deviations +-0.5, so the
    # variance (ddof=1) is 4 * 0.25 / 3 = 1/3 and se = sqrt(1/3) / sqrt(4) = 0.288675...
    a = {1: 1.0, 2: 1.0, 3: 1.0, 4: 0.0, "only a": 1.0}
    b = {4: 0.0, 3: 0.0, 2: 1.0, 1: 0.0, "only b": 0.0}
    mean, se, n = paired_difference(a, b)
    assert n == 4 and mean == pytest.approx(0.5) and se == pytest.approx((1 / 3) ** 0.5 / 2)
    mean_ba, se_ba, _ = paired_difference(b, a)
    assert mean_ba == pytest.approx(-0.5) and se_ba == pytest.approx(se)
    assert paired_difference({0: 0.25, 1: 0.75}, {0: 0.25, 1: 0.75}) == (0.0, 0.0, 2)


def test_paired_difference_needs_two_shared_keys() -> None:
    with pytest.raises(ValueError, match=r"1 key of 3 and 2 paired \(held by both\); expected at least 2"):
        paired_difference({1: 1.0, 2: 0.0, 3: 1.0}, {3: 0.0, 4: 1.0})
    with pytest.raises(ValueError, match="0 keys of 0 and 0 paired"):
        paired_difference({}, {})


def test_replace_run_replaces_the_run_of_the_same_key_and_keeps_what_is_asked(tmp_path: Path) -> None:
    import json

    path = tmp_path / "sub" / "runs.json"
    key = lambda r: r["name"]  # noqa: E731
    replace_run(path, {"name": "a", "seen": 1, "unseen": 2}, key)
    replace_run(path, {"name": "b", "seen": 5}, key)
    written = replace_run(path, {"name": "a", "seen": 3}, key, keep=("unseen",))
    # a's earlier unseen stays (kept), its seen is the new one; b is untouched; a moves to the end
    assert written == {"name": "a", "seen": 3, "unseen": 2}
    assert json.loads(path.read_text())["runs"] == [{"name": "b", "seen": 5}, written]
    replace_run(path, {"name": "a", "seen": 4}, key)  # nothing kept: unseen goes
    assert json.loads(path.read_text())["runs"][-1] == {"name": "a", "seen": 4}
