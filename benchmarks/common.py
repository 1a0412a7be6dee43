"""What the benchmark scripts share: where their JSON goes, the provenance stamped on it, the common flags, the
flags built from a script's ``Args`` dataclass, and paired differences between two runs on the same trials.

Example:
    >>> results_path("throughput", "/tmp/r").as_posix()
    '/tmp/r/throughput.json'
    >>> sorted(vars(parent_parser(seed=3).parse_args([])))
    ['results', 'seed']
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import json
import platform
import re
import subprocess
import textwrap
import time
import types
import typing
from collections.abc import Callable, Collection, Hashable, Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

T = TypeVar("T")

#: The checkout's root (the scripts' relative defaults, such as ``out/data/train``, are relative to it).
REPO_ROOT = Path(__file__).resolve().parents[1]
#: Where the committed results live.
RESULTS_DIR = Path(__file__).resolve().parent / "results"
#: Where the research studies' committed results live (``benchmarks/studies/``'s scripts).
STUDIES_RESULTS = REPO_ROOT / "benchmarks" / "studies" / "results"


def results_path(name: str, results_dir: str | Path | None = None) -> Path:
    """The JSON file of benchmark output ``name`` in ``results_dir`` (default :data:`RESULTS_DIR`).

    Args:
        name: the file's stem (``"throughput"``) or name (``"embedding_table_96.json"``).
        results_dir: the folder; None for ``benchmarks/results``.
    """
    folder = Path(results_dir) if results_dir is not None else RESULTS_DIR
    return folder / (name if name.endswith(".json") else f"{name}.json")


def git_commit(root: Path = REPO_ROOT) -> str:
    """The checkout's short commit; ``"unknown"`` outside a git checkout. Whether the code measured differs from it
    is :func:`git_dirty` (recorded apart: a commit in a result is always one that exists).
    """
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True, text=True,
                              check=True, timeout=30).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def git_dirty(root: Path = REPO_ROOT) -> bool:
    """Whether tracked files outside ``benchmarks/results`` and ``benchmarks/studies/results`` differ from the
    checkout's commit (the code measured was not exactly that commit); False outside a git checkout.
    """
    try:
        changed = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", ".",
                                  ":(exclude)benchmarks/results", ":(exclude)benchmarks/studies/results"], cwd=root,
                                 capture_output=True, text=True, check=True, timeout=30).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return False
    return bool(changed)


def provenance() -> dict[str, Any]:
    """``commit`` (:func:`git_commit`), ``dirty`` (:func:`git_dirty`), ``date`` (ISO, local) and ``machine``
    (``platform.platform()``).
    """
    return {"commit": git_commit(), "dirty": git_dirty(), "date": time.strftime("%Y-%m-%d"),
            "machine": platform.platform()}


def repo_relative(path: str | Path) -> str:
    """``path`` as results record it: relative to the checkout's root where it lies inside it (a result names no
    folder of the machine that made it), else as given.

    Example:
        >>> repo_relative(REPO_ROOT / "benchmarks" / "results" / "ablation_cpu10k")
        'benchmarks/results/ablation_cpu10k'
    """
    resolved = Path(path).resolve()
    return resolved.relative_to(REPO_ROOT).as_posix() if resolved.is_relative_to(REPO_ROOT) else str(path)


def portable(data: Any) -> Any:
    """``data`` with every string that starts with the checkout's absolute root made relative to it (in keys,
    values and lists, nested; an argument such as ``--out /abs/root/x`` in a recorded command too).

    Example:
        >>> portable({"model": f"{REPO_ROOT}/g2v_sb3/weights/paper44_64.pt", "n": 3})
        {'model': 'g2v_sb3/weights/paper44_64.pt', 'n': 3}
    """
    if isinstance(data, str):
        root = re.escape(REPO_ROOT.as_posix().rstrip("/"))
        return re.sub(rf"(?<![\w/.-]){root}(/|(?![\w.-]))", lambda m: "" if m[1] == "/" else ".", data)
    if isinstance(data, dict):
        return {portable(k): portable(v) for k, v in data.items()}
    if isinstance(data, (list, tuple)):
        return [portable(v) for v in data]
    return data


def write_results(name: str, data: dict[str, Any], results_dir: str | Path | None = None, *,
                  out: str | Path | None = None, indent: int = 1) -> Path:
    """Write a benchmark's result as JSON, stamped with :func:`provenance`, and say where.

    ``commit``, ``dirty`` and ``date`` are this run's (they replace any the data holds); ``machine`` is added only
    where the script records none of its own (several record a richer dict). Paths inside the checkout are
    recorded relative to its root (:func:`portable`).

    Args:
        name: the output's name, for :func:`results_path`.
        data: the result (JSON-serialisable); it is updated in place with the provenance.
        results_dir: the folder (default ``benchmarks/results``).
        out: an explicit file (a script's ``--out``), which wins over ``name`` and ``results_dir``.
        indent: JSON indentation (each script keeps its own).

    Returns:
        The file written.
    """
    stamp = provenance()
    data.update(commit=stamp["commit"], dirty=stamp["dirty"], date=stamp["date"])
    data.setdefault("machine", stamp["machine"])
    path = Path(out) if out is not None else results_path(name, results_dir)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(portable(data), indent=indent) + "\n")
    print(f"wrote {path}")
    return path


def replace_run(path: Path, entry: dict[str, Any], key: Callable[[dict[str, Any]], Hashable],
                keep: Collection[str] = ()) -> dict[str, Any]:
    """Write ``entry`` into the ``{"runs": [...]}`` JSON at ``path`` in place of the run with the same ``key``
    (appended if there is none); ``keep``: fields of that earlier run that stay where ``entry`` lacks them (e.g.
    the splits not rerun). Paths inside the checkout are recorded relative to its root (:func:`portable`, before
    the keys are compared). Returns the entry as written.
    """
    entry = portable(entry)
    results = json.loads(path.read_text()) if path.exists() else {"runs": []}
    before = [r for r in results["runs"] if key(r) == key(entry)]
    if before:
        entry = {**{k: v for k, v in before[0].items() if k in keep}, **entry}
    results["runs"] = [r for r in results["runs"] if key(r) != key(entry)] + [entry]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(results, indent=1))
    return entry


def kept_trials(file: Path, n: int) -> list[dict[str, Any]] | None:
    """The evaluation trials kept in ``file`` where it holds exactly ``n`` (a finished cell), else None."""
    if file.exists() and len(trials := json.loads(file.read_text())) == n:
        return list(trials)
    return None


def cached_trials(file: Path, n: int, run: Callable[[], list[dict[str, Any]]]) -> tuple[list[dict[str, Any]], bool]:
    """``n`` evaluation trials: those kept in ``file`` (:func:`kept_trials`), else ``run()``'s, kept there.

    Returns:
        The trials, and whether they were read back (True) or run now.
    """
    trials = kept_trials(file, n)
    if trials is not None:
        return trials, True
    trials = run()
    file.write_text(json.dumps(trials))
    return trials, False


def parent_parser(seed: int | None = None, results: Path | None = RESULTS_DIR,
                  results_help: str = "benchmarks/results") -> argparse.ArgumentParser:
    """The flags every script takes, as an ``argparse`` parent: ``--results DIR`` and, for a script that draws
    its randomness from a seed, ``--seed``.

    Args:
        seed: the script's default seed; None for a script without one.
        results: ``--results``'s default (None: the script picks the folder, e.g. by the table it reads).
        results_help: what the help says that default is.
    """
    p = argparse.ArgumentParser(add_help=False)
    group = p.add_argument_group("common benchmark options")
    group.add_argument("--results", type=Path, default=results, metavar="DIR",
                       help=f"folder for the JSON (default: {results_help}); an explicit --out wins")
    if seed is not None:
        group.add_argument("--seed", type=int, default=seed, help=f"seed (default: {seed})")
    return p


# -- flags from a dataclass ------------------------------------------------------------------------------------------
def add_physics_flag(p: argparse.ArgumentParser, default: str | None = "", help: str | None = None) -> None:
    """``--physics``: the envs' physics (:data:`g2v_envs.core.PHYSICS`; ``reference`` reproduces what was made
    before 2026-12-23, the default ``fast`` since). ``default`` ``""``: that default; None: the script resolves it.
    """
    from g2v_envs.core import DEFAULT_PHYSICS, PHYSICS

    p.add_argument("--physics", default=DEFAULT_PHYSICS if default == "" else default, choices=sorted(PHYSICS),
                   help=help or "the envs' physics ('reference': the figures made before 2026-12-23)")


def field_docs(cls: type) -> dict[str, str]:
    """The docstrings of a dataclass's fields (the string literal under each annotated field, as CleanRL's ``Args``
    documents its fields), each on one line with its reST literals and roles made plain text; base classes'
    first; ``{}`` where the source cannot be read.

    Example:
        >>> field_docs(_ExampleArgs)
        {'steps': 'Env steps of training.'}
    """
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        try:
            tree = ast.parse(textwrap.dedent(inspect.getsource(klass)))
        except (OSError, TypeError, SyntaxError):
            continue
        body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
        for node, after in zip(body, body[1:], strict=False):
            if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and isinstance(after, ast.Expr)
                    and isinstance(after.value, ast.Constant) and isinstance(after.value.value, str)):
                text = " ".join(inspect.cleandoc(after.value.value).split())
                docs[node.target.id] = re.sub(r":\w+:`~?([^`]*)`", r"\1", text).replace("``", "")
    return docs


def _flag_type(hint: Any, where: str) -> tuple[Any, int | str | None]:
    """``(element type, nargs)`` of a field's annotation: ``X | None`` is ``X``; ``tuple[X, ...]`` and ``list[X]``
    take one or more values, ``tuple[X, X]`` exactly two.
    """
    args = [a for a in typing.get_args(hint) if a is not type(None)]
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        if len(args) != 1:
            raise TypeError(f"{where}: annotation {hint}: expected one type or that type | None")
        hint = args[0]
        args = list(typing.get_args(hint))
    origin = typing.get_origin(hint)
    if origin in (tuple, list):
        if origin is tuple and len(args) == 2 and args[1] is Ellipsis or origin is list and len(args) == 1:
            return args[0], "+"
        if origin is tuple and args and all(a == args[0] for a in args):
            return args[0], len(args)
        raise TypeError(f"{where}: annotation {hint}: expected tuple[X, ...], tuple[X, X, ...] or list[X]")
    if not callable(hint) or origin is not None:
        raise TypeError(f"{where}: annotation {hint}: expected int, float, str, bool, a path, or a tuple of one"
                        " of them")
    return hint, None


def _shown(value: Any) -> str:
    text = " ".join(map(str, value)) if isinstance(value, (tuple, list)) else str(value)
    return text.replace("%", "%%")


def dataclass_parser(cls: type, *, description: str | None = None,
                     parents: Sequence[argparse.ArgumentParser] = (), exclude: Collection[str] = (),
                     formatter_class: type[argparse.HelpFormatter] = argparse.RawDescriptionHelpFormatter
                     ) -> argparse.ArgumentParser:
    """An ``argparse`` parser with a flag per field of the dataclass ``cls``; read it back with :func:`args_from`.

    Field ``n_objects`` is ``--n-objects``: its type from the annotation, its default the field's, its help the
    field's ``metadata["help"]`` (an ``argparse`` help: ``%(default)s`` works) or else its docstring, and the
    default shown. A ``bool`` is ``--flag/--no-flag``; ``tuple[X, ...]`` or ``list[X]`` takes one or more values
    (``--sizes 48 64``), ``tuple[X, X]`` exactly two; ``X | None`` is an ``X`` that defaults to None; a field
    without a default is a required flag. ``metadata["aliases"]`` adds other spellings (``("--budget",)``).

    Args:
        cls: the dataclass (a script's ``Args``).
        description: the parser's description (a script's ``__doc__``).
        parents: parsers whose flags come first (:func:`parent_parser`); a field they define goes in ``exclude``.
        exclude: fields with no flag of their own here (a parent's ``--seed``, or an ``--out`` the script adds
            itself because its default depends on another flag).
        formatter_class: as ``argparse.ArgumentParser``'s (default: the description keeps its line breaks).

    Raises:
        TypeError: ``cls`` is not a dataclass, or a field's annotation is none of the above.
        ValueError: a name in ``exclude`` is not a field of ``cls``.

    Example:
        >>> parser = dataclass_parser(_ExampleArgs, description="An example.")
        >>> args_from(parser.parse_args(["--budget", "8", "--sizes", "32", "48", "--no-render"]), _ExampleArgs)
        _ExampleArgs(steps=8, sizes=(32, 48), render=False, name=None)
        >>> args_from(parser.parse_args([]), _ExampleArgs) == _ExampleArgs()
        True
    """
    if not (isinstance(cls, type) and dataclasses.is_dataclass(cls)):
        raise TypeError(f"dataclass_parser({cls!r}): expected a dataclass type, such as a script's Args")
    fields = [f for f in dataclasses.fields(cls) if f.init]
    unknown = sorted(set(exclude) - {f.name for f in fields})
    if unknown:
        raise ValueError(f"exclude={unknown}: not fields of {cls.__name__} (its fields: "
                         f"{', '.join(f.name for f in fields)})")
    hints, docs = typing.get_type_hints(cls), field_docs(cls)
    p = argparse.ArgumentParser(description=description, parents=list(parents), formatter_class=formatter_class)
    for f in fields:
        if f.name in exclude:
            continue
        element, nargs = _flag_type(hints[f.name], f"{cls.__name__}.{f.name}")
        flags = ["--" + f.name.replace("_", "-"), *f.metadata.get("aliases", ())]
        doc = docs[f.name].replace("%", "%%") if f.name in docs else None  # argparse %-formats the help
        kwargs: dict[str, Any] = {"dest": f.name, "help": f.metadata.get("help", doc)}
        if f.default is not dataclasses.MISSING:
            kwargs["default"] = f.default
        elif f.default_factory is not dataclasses.MISSING:
            kwargs["default"] = f.default_factory()
        else:
            kwargs["required"] = True
        if element is bool and nargs is None:
            kwargs["action"] = argparse.BooleanOptionalAction
        else:
            kwargs.update(type=element, nargs=nargs)
            if nargs is not None:
                kwargs["metavar"] = f.name.upper()
        action = p.add_argument(*flags, **kwargs)
        if "default" in kwargs and "%(default)" not in (action.help or ""):  # BooleanOptionalAction adds its own
            shown = f"(default: {_shown(kwargs['default'])})"
            action.help = f"{action.help} {shown}" if action.help else shown
    return p


def args_from(namespace: argparse.Namespace, cls: type[T]) -> T:
    """The dataclass ``cls`` from the parsed flags of :func:`dataclass_parser`: each field from the attribute of
    its name (a list made a tuple where the field is a tuple), its default where the namespace has none; other
    attributes (``results``) are left out.
    """
    values = vars(namespace)
    hints = typing.get_type_hints(cls)
    kwargs: dict[str, Any] = {}
    for f in dataclasses.fields(cls):  # type: ignore[arg-type]
        if f.init and f.name in values:
            value = values[f.name]
            if isinstance(value, list) and _is_tuple(hints[f.name]):
                value = tuple(value)
            kwargs[f.name] = value
    return cls(**kwargs)


def script_parser(cls: type, description: str | None, out_help: str, out_type: type = Path
                  ) -> argparse.ArgumentParser:
    """The parser of a script whose flags are its ``Args`` dataclass ``cls`` (:func:`dataclass_parser`), with the
    common ``--results``/``--seed`` (:func:`parent_parser`, ``cls.seed`` the default) and its own ``--out``.
    """
    seed = getattr(cls, "seed", None)
    p = dataclass_parser(cls, description=description, parents=[parent_parser(seed=seed)], exclude=("seed", "out"))
    p.add_argument("--out", type=out_type, default=None, help=out_help)
    return p


def parse_script_args(cls: type[T], name: str, description: str | None, argv: Sequence[str] | None = None,
                      out_type: type = Path) -> T:
    """``cls`` from the command line of :func:`script_parser`; ``--out`` defaults to ``name``'s JSON in
    ``--results`` (:func:`results_path`).
    """
    p = script_parser(cls, description, f"the JSON (default: {name}.json in --results)", out_type)
    ns = p.parse_args(argv)
    ns.out = out_type(ns.out or results_path(name, ns.results))
    return args_from(ns, cls)


def _is_tuple(hint: Any) -> bool:
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        return any(_is_tuple(a) for a in typing.get_args(hint))
    return typing.get_origin(hint) is tuple


@dataclasses.dataclass(frozen=True)
class _ExampleArgs:
    """A toy ``Args`` for the examples above."""

    steps: int = dataclasses.field(default=2000, metadata={"aliases": ("--budget",)})
    """Env steps of training."""
    sizes: tuple[int, ...] = (48, 64)
    render: bool = True
    name: str | None = dataclasses.field(default=None, metadata={"help": "a run name"})


# -- paired statistics ---------------------------------------------------------------------------------------------
def paired_difference(a: Mapping[Hashable, float], b: Mapping[Hashable, float]) -> tuple[float, float, int]:
    """Mean and standard error of ``a[k] - b[k]`` over the keys both hold, and how many they are.

    Two runs measured on the same trials (the same bin seed, the same goal) differ by less noise than two
    independent runs: the pairing removes each trial's own difficulty from the error. Keys one run lacks (a trial
    it skipped) are left out.

    Args:
        a: a figure per trial key (1.0 / 0.0 for success), e.g. ``{seed: success}``.
        b: the same of the run ``a`` is compared with.

    Returns:
        ``(mean, se, n)``: the mean difference, its standard error (standard deviation with ``ddof=1`` over
        ``sqrt(n)``) and the ``n`` keys paired.

    Raises:
        ValueError: fewer than 2 keys pair (no standard error), naming how many of how many.

    Example:
        Differences 1, 0, 1 (key 9 is ``a``'s alone): mean 2/3; deviations 1/3, -2/3, 1/3 give a variance of
        (1/9 + 4/9 + 1/9) / 2 = 1/3, so se = sqrt(1/3) / sqrt(3) = 1/3.

        >>> mean, se, n = paired_difference({1: 1.0, 2: 0.0, 3: 1.0, 9: 1.0}, {1: 0.0, 2: 0.0, 3: 0.0})
        >>> round(mean, 6), round(se, 6), n
        (0.666667, 0.333333, 3)
        >>> paired_difference({1: 1.0, 2: 0.0}, {2: 1.0, 5: 0.0})
        Traceback (most recent call last):
        ...
        ValueError: paired difference: 1 key of 2 and 2 paired (held by both); expected at least 2
    """
    d = np.array([a[k] - b[k] for k in a if k in b], dtype=np.float64)
    if len(d) < 2:
        raise ValueError(f"paired difference: {len(d)} key{'' if len(d) == 1 else 's'} of {len(a)} and {len(b)} "
                         "paired (held by both); expected at least 2")
    return float(d.mean()), float(d.std(ddof=1) / np.sqrt(len(d))), len(d)


def roc_auc(scores: np.ndarray, positive: np.ndarray) -> float:
    """The ROC AUC of ``scores`` for the boolean ``positive`` (Mann-Whitney, tied scores counted half; NaN
    without positives or negatives).
    """
    positive = np.asarray(positive, bool)
    pos, neg = scores[positive], scores[~positive]
    if len(pos) == 0 or len(neg) == 0:
        return float("nan")
    order = np.argsort(np.concatenate([pos, neg]), kind="mergesort")
    ranks = np.empty(len(order))
    allv = np.concatenate([pos, neg])[order]
    ranks[order] = np.arange(1, len(order) + 1)
    # average ranks of ties
    _, inverse, counts = np.unique(allv, return_inverse=True, return_counts=True)
    sums = np.bincount(inverse, weights=ranks[order])
    ranks[order] = (sums / counts)[inverse]
    return float((ranks[:len(pos)].sum() - len(pos) * (len(pos) + 1) / 2) / (len(pos) * len(neg)))
