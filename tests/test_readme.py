"""The README's Python snippets run as outside code runs them: each block a script of its own, in a folder outside
the checkout, with the budgets of the blocks that train cut short (``learn(N)`` -> ``learn(50)``, Algorithm 1's
recipe -> a two-bin run)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
#: Algorithm 1 on a smoke budget (the settings of ``benchmarks/ablation.py --preset smoke``, and a short refit).
_SMOKE = ('_SMOKE = dict(bins=2, bins_per_chunk=1, goal_tries=3, n_goals=2, instance_grasps=3, batch_size=8, '
          'validate_every=1, val_trials=2, eval_trials=2, goals_per_eval_bin=2, cem=(16, 4, 2), refit_steps=4)\n')


def snippets() -> list[str]:
    """The README's ```python blocks, in order."""
    return re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), flags=re.S)


def shortened(code: str) -> str:
    """``code`` with its training budgets cut (and nothing else changed)."""
    code = re.sub(r"\.learn\(\s*[\d_]+\s*\)", ".learn(50)", code)
    code = re.sub(r"LoopConfig\.recipe\(([^,)]+)", r"LoopConfig.recipe(\1, **_SMOKE", code)
    code = re.sub(r"LoopConfig\((?!\))", "LoopConfig(**_SMOKE, ", code)
    return _SMOKE + code if "_SMOKE" in code else code


def test_the_readme_has_snippets_and_the_budget_cuts_do_what_they_say() -> None:
    assert len(snippets()) >= 3
    assert shortened("a.learn(2_000)\n") == "a.learn(50)\n"
    cut = shortened('c = LoopConfig.recipe("10k", conditioning="image")\n')
    assert cut.endswith('c = LoopConfig.recipe("10k", **_SMOKE, conditioning="image")\n')
    assert shortened("LoopConfig(name='x')").endswith("LoopConfig(**_SMOKE, name='x')")


@pytest.mark.parametrize("index", range(len(snippets())))
def test_readme_snippet_runs_as_a_script(index: int, tmp_path: Path) -> None:
    code = shortened(snippets()[index])
    script = tmp_path / f"snippet_{index}.py"
    script.write_text(code, encoding="utf-8")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    out = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=900,
                         env=env)
    assert out.returncode == 0, f"README snippet {index}:\n{code}\n--- stderr:\n{out.stderr[-3000:]}"
