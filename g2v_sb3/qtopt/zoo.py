"""RL Zoo3's trainer with QT-Opt among its algorithms and this package's hyperparameters filled in.

``python -m g2v_sb3.qtopt.zoo --algo qtopt --env g2v/KukaBinGrasp-v0`` is ``python -m rl_zoo3.train`` with
``"qtopt"`` added to RL Zoo3's algorithms (:class:`~g2v_sb3.qtopt.QTOpt`) and, where the command does not name
them, ``--gym-packages g2v_envs`` (which registers the envs) and ``--conf-file g2v_sb3.qtopt.hyperparams.<algo>``
(:mod:`g2v_sb3.qtopt.hyperparams`: the settings, the env keywords among them). Every other flag is RL Zoo3's
(``-n``, ``--seed``, ``--log-folder``, ``-params``, ``--env-kwargs``...). RL Zoo3 is not a dependency of this
package: ``pip install rl_zoo3``.
"""

from __future__ import annotations

import sys


def zoo_argv(argv: list[str]) -> list[str]:
    """``argv`` with ``--gym-packages`` and ``--conf-file`` added where it names neither.

    >>> zoo_argv(["--algo", "sac", "--env", "g2v/KukaBinGrasp-v0"])[-4:]
    ['--gym-packages', 'g2v_envs', '--conf-file', 'g2v_sb3.qtopt.hyperparams.sac']
    """
    out = list(argv)
    algo = next((out[i + 1] for i, a in enumerate(out[:-1]) if a == "--algo"), None)
    if algo is None:
        raise SystemExit("expected --algo qtopt, sac or dqn (the algorithms with settings here), or any of RL Zoo3's "
                         "with --conf-file")
    if "--gym-packages" not in out:
        out += ["--gym-packages", "g2v_envs"]
    if not {"--conf-file", "-conf", "--conf"} & set(out):
        from g2v_sb3.qtopt.hyperparams import ENV_KWARGS

        if algo not in ENV_KWARGS:
            raise SystemExit(f"--algo {algo}: this package has settings for {sorted(ENV_KWARGS)}; name another "
                             "algorithm's with --conf-file")
        out += ["--conf-file", f"g2v_sb3.qtopt.hyperparams.{algo}"]
    return out


def main(argv: list[str] | None = None) -> None:
    """Run RL Zoo3's trainer (see the module's docstring)."""
    try:
        from rl_zoo3 import utils
    except ImportError as e:
        raise SystemExit("RL Zoo3 is not installed: pip install rl_zoo3") from e
    from g2v_sb3.qtopt import QTOpt

    utils.ALGOS["qtopt"] = QTOpt  # the dict rl_zoo3.train and its ExperimentManager read
    sys.argv = ["rl_zoo3.train", *zoo_argv(list(sys.argv[1:] if argv is None else argv))]
    from rl_zoo3.train import train

    train()


if __name__ == "__main__":
    main()
