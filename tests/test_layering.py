"""g2v_sb3's stages import only downward (DESIGN.md's dependency rules), read from every import statement, lazy
ones inside functions included:

- ``representation`` (the embedding and its training) never imports ``reward``, ``qtopt`` or ``instance``;
- ``reward`` and ``qtopt`` (the learners) never import each other: they meet only at ``g2v_sb3.protocols``;
- ``instance`` may use them all; ``protocols`` imports no stage;
- nothing in g2v_sb3 imports the simulator (pybullet) or the benchmarks (the library holds no benchmark data).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "g2v_sb3"
STAGES = ("representation", "reward", "qtopt", "instance")
#: What each stage may not import, of g2v_sb3's own stages.
FORBIDDEN_STAGES = {
    "representation": {"reward", "qtopt", "instance"},
    "reward": {"qtopt", "instance"},
    "qtopt": {"reward", "instance", "representation"},
    "protocols": set(STAGES),
}


def _imports(path: Path) -> set[str]:
    """Every module ``path`` imports (absolute names; relative imports resolved against its package)."""
    return _imports_of(path.read_text(), ".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts[:-1]))


def _imports_of(text: str, package: str) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join([*base, node.module] if node.module else base)
            else:
                module = node.module or ""
            names.add(module)
            names |= {f"{module}.{alias.name}" for alias in node.names}
    return names


def _stage_of(path: Path) -> str:
    parts = path.relative_to(PACKAGE).parts
    return parts[0] if len(parts) > 1 else path.stem


def _stages_imported(path: Path) -> set[str]:
    return _stages_in(_imports(path))


def _stages_in(names: set[str]) -> set[str]:
    found = set()
    for name in names:
        parts = name.split(".")
        if parts[0] == "g2v_sb3" and len(parts) > 1 and parts[1] in (*STAGES, "protocols"):
            found.add(parts[1])
    return found


@pytest.mark.parametrize("stage", sorted(FORBIDDEN_STAGES))
def test_each_stage_imports_only_downward(stage: str) -> None:
    paths = sorted((PACKAGE / stage).rglob("*.py")) if (PACKAGE / stage).is_dir() else [PACKAGE / f"{stage}.py"]
    assert paths, stage
    for path in paths:
        wrong = _stages_imported(path) & FORBIDDEN_STAGES[stage]
        assert not wrong, f"{path.relative_to(PACKAGE)} imports g2v_sb3.{sorted(wrong)}"


def test_the_learners_and_the_reward_meet_only_at_the_protocols() -> None:
    meets = {_stage_of(p) for p in PACKAGE.rglob("*.py") if "protocols" in _stages_imported(p)}
    assert {"reward", "qtopt"} <= meets  # both use it: the Protocol is their meeting point


def test_nothing_imports_the_simulator_or_the_benchmarks() -> None:
    for path in PACKAGE.rglob("*.py"):
        roots = {name.split(".")[0] for name in _imports(path)}
        assert not roots & {"pybullet", "pybullet_data", "benchmarks"}, f"{path.relative_to(PACKAGE)}: {roots}"


def test_the_rule_reader_sees_lazy_and_relative_imports() -> None:
    """The reader itself, on a hand-made module (a rule checker that misses lazy imports checks nothing)."""
    assert "g2v_sb3.representation.resnet" in _imports(PACKAGE / "representation" / "embedding.py")
    names = _imports_of("def f():\n    from g2v_sb3.reward import rewards\n    from .losses import x\n",
                        "g2v_sb3.representation")
    assert "g2v_sb3.representation.losses" in names and _stages_in(names) == {"reward", "representation"}


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _module_graph(package: Path) -> dict[str, set[str]]:
    """Each module of ``package`` -> the package's modules it imports (lazy imports included; ``from a import b``
    counts as importing ``a.b`` where that is a module, else ``a``).
    """
    paths = sorted(package.rglob("*.py"))
    modules = {_module_name(p) for p in paths}
    graph = {}
    for path in paths:
        name = _module_name(path)
        pkg = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        graph[name] = {m for m in _imports_of(path.read_text(), pkg) if m in modules and m != name}
    return graph


@pytest.mark.parametrize("package", ["g2v_envs", "g2v_sb3"])
def test_no_two_modules_import_each_other(package: str) -> None:
    graph = _module_graph(PACKAGE.parent / package)
    assert len(graph) > 10
    pairs = sorted({tuple(sorted((a, b))) for a, targets in graph.items() for b in targets if a in graph.get(b, ())})
    # A package's __init__ may re-export its submodules lazily; a submodule importing its own package's __init__
    # back is the one allowed pair (Python resolves it: the package is already in sys.modules).
    pairs = [(a, b) for a, b in pairs if not (b.startswith(a + ".") or a.startswith(b + "."))]
    assert not pairs, f"modules that import each other: {pairs}"


def test_the_cycle_reader_sees_a_lazy_circle() -> None:
    text = {"a": "import x.b\n", "b": "def f():\n    from x import a\n"}
    graph = {f"x.{k}": {m for m in _imports_of(v, "x") if m in ("x.a", "x.b")} for k, v in text.items()}
    assert "x.b" in graph["x.a"] and "x.a" in graph["x.b"]
