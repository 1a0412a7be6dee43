"""Dependency rules: importing g2v_envs starts no simulator and imports no torch; only the adapter imports
pybullet; g2v_envs never imports torch, stable_baselines3 or g2v_sb3."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "g2v_envs"
FORBIDDEN = {"torch", "stable_baselines3", "g2v_sb3"}


def _imported_roots(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    roots = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            roots |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            roots.add(node.module.split(".")[0])
    return roots


def test_only_the_adapter_imports_pybullet_and_nothing_imports_torch() -> None:
    users = {}
    for path in PACKAGE.rglob("*.py"):
        roots = _imported_roots(path)
        assert not roots & FORBIDDEN, f"{path.name} imports {roots & FORBIDDEN}"
        if roots & {"pybullet", "pybullet_data", "pybullet_utils"}:
            users[path.name] = roots
    assert set(users) == {"sim.py"}, f"pybullet imported outside the adapter: {sorted(users)}"


def test_import_starts_no_simulator_and_imports_no_torch() -> None:
    code = (
        "import sys, g2v_envs, gymnasium as gym\n"
        "assert 'torch' not in sys.modules\n"
        "assert 'pybullet' not in sys.modules, 'importing g2v_envs loaded pybullet'\n"
        "env = gym.make('g2v/KukaBinGrasp-v0')\n"
        "assert env.unwrapped._world is None, 'constructing an env started the simulator'\n"
        "print(sorted(g2v_envs.ENV_IDS))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "g2v/KukaInstanceGrasp-v0" in out.stdout
