"""Hyperparameters for QT-Opt, SAC and DQN on the envs' closed-loop grasping, in RL Zoo3's format.

One module an algorithm (``qtopt``, ``sac``, ``dqn``), each with a ``hyperparams`` dict keyed by env id, as RL Zoo3's
python configuration files (``--conf-file g2v_sb3.qtopt.hyperparams.sac``): ``n_timesteps``, ``policy`` and the
algorithm's keyword arguments (``policy_kwargs`` with real classes). They are the settings of
``benchmarks/studies/closed_loop_online.py`` (a test checks that its models are built with them), measured there on
``g2v/KukaBinGrasp-v0`` with the default closed-loop control at 32 px scenes; the env's keywords are
:data:`ENV_KWARGS` (RL Zoo3 takes them on its command line, ``--env-kwargs``).

RL Zoo3 (``pip install rl_zoo3``; not a dependency of this package) trains them with::

    python -m g2v_sb3.qtopt.zoo --algo sac --env g2v/KukaBinGrasp-v0     # or --algo dqn, --algo qtopt

:mod:`g2v_sb3.qtopt.zoo` adds ``qtopt`` to RL Zoo3's algorithms and fills in ``--gym-packages g2v_envs``,
``--conf-file`` and ``--env-kwargs`` (each left as given where the command names it); any other flag of
``rl_zoo3.train`` passes through.
"""

from __future__ import annotations

import importlib
from typing import Any

#: The env every file's settings were measured on.
ENV_ID = "g2v/KukaBinGrasp-v0"
#: Its keywords, by algorithm (QT-Opt and SAC: continuous control; DQN: the discrete control).
ENV_KWARGS: dict[str, dict[str, Any]] = {
    "qtopt": {"control": "continuous", "image_size": 32},
    "sac": {"control": "continuous", "image_size": 32},
    "dqn": {"control": "discrete", "image_size": 32},
}
#: What every algorithm shares (the study's defaults): one gradient step an env step, QT-Opt's discount.
COMMON: dict[str, Any] = {"n_timesteps": 20_000, "learning_starts": 500, "batch_size": 64, "learning_rate": 5e-4,
                          "gamma": 0.9, "train_freq": 1, "gradient_steps": 1}


def load(algo: str, env_id: str = ENV_ID) -> dict[str, Any]:
    """A copy of ``algo``'s settings for ``env_id`` (``n_timesteps`` and ``policy`` included).

    Raises:
        ValueError: an algorithm or env without settings here.
    """
    if algo not in ENV_KWARGS:
        raise ValueError(f"algo {algo!r}: expected one of {sorted(ENV_KWARGS)}")
    table = importlib.import_module(f"{__name__}.{algo}").hyperparams
    if env_id not in table:
        raise ValueError(f"env {env_id!r}: {algo} has settings for {sorted(table)} only")
    return dict(table[env_id])


__all__ = ["COMMON", "ENV_ID", "ENV_KWARGS", "load"]
