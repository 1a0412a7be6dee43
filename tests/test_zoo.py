"""``python -m g2v_sb3.qtopt.zoo``: RL Zoo3's trainer with QT-Opt added and this package's settings filled in.

RL Zoo3 is not a dependency: the end-to-end run is skipped without it (it passed with rl_zoo3 2.9.2, for qtopt, sac
and dqn, on 2026-12-25).
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from g2v_sb3.qtopt.zoo import zoo_argv


def test_the_launcher_fills_in_the_env_package_and_the_settings_where_the_command_does_not() -> None:
    assert zoo_argv(["--algo", "dqn", "--env", "g2v/KukaBinGrasp-v0"]) == [
        "--algo", "dqn", "--env", "g2v/KukaBinGrasp-v0", "--gym-packages", "g2v_envs",
        "--conf-file", "g2v_sb3.qtopt.hyperparams.dqn"]
    mine = ["--algo", "ppo", "--env", "X-v0", "--gym-packages", "mine", "--conf-file", "my.py"]
    assert zoo_argv(mine) == mine
    with pytest.raises(SystemExit, match="--algo ppo: this package has settings for"):
        zoo_argv(["--algo", "ppo", "--env", "g2v/KukaBinGrasp-v0"])
    with pytest.raises(SystemExit, match="expected --algo"):
        zoo_argv(["--env", "g2v/KukaBinGrasp-v0"])


def test_rl_zoo_trains_qtopt_on_the_closed_loop_env(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("rl_zoo3")
    from g2v_sb3.qtopt import QTOpt
    from g2v_sb3.qtopt.zoo import main

    monkeypatch.setattr(sys, "argv", sys.argv[:1])
    main(["--algo", "qtopt", "--env", "g2v/KukaBinGrasp-v0", "-n", "40", "-params", "learning_starts:20",
          "buffer_size:100", "--log-folder", str(tmp_path), "--eval-freq", "-1"])
    saved = next(tmp_path.glob("qtopt/*/*.zip"))
    model = QTOpt.load(saved)
    assert model.num_timesteps == 40 and model.observation_space.shape == (3, 32, 32)
