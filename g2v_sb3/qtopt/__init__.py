"""QT-Opt for Stable-Baselines3: CEM action selection, clipped double-Q, goal conditioning (image or embedding).

Public names: :class:`QTOpt` (the algorithm), :class:`QTOptPolicy` (its policy, aliased ``"CnnPolicy"`` and
``"MultiInputPolicy"``), :class:`QNetwork` (one critic), :func:`cem_maximize` and :class:`CEMResult`.
"""

from g2v_sb3.qtopt.cem import CEMResult, cem_maximize
from g2v_sb3.qtopt.networks import GoalImageEncoder, QNetwork
from g2v_sb3.qtopt.policies import QTOptPolicy
from g2v_sb3.qtopt.qtopt import QTOpt

__all__ = ["CEMResult", "GoalImageEncoder", "QNetwork", "QTOpt", "QTOptPolicy", "cem_maximize"]
