"""Stage 3, the learners: QT-Opt for Stable-Baselines3: CEM action selection, clipped double-Q, goal conditioning
(image or embedding).

In: transitions from any SB3 replay buffer (the reward stage's relabeling buffer among them) and, for ``phi_o(g)``
conditioning, an :class:`~g2v_sb3.protocols.OutcomeEmbedder`. Out: a Q(s, a, g) critic and the policy that acts by
maximising it. It meets the reward stage only at :mod:`g2v_sb3.protocols`.

Public names: :class:`QTOpt` (the algorithm), :class:`QTOptPolicy` (its policy, aliased ``"CnnPolicy"`` and
``"MultiInputPolicy"``), :class:`QNetwork` (one critic), :func:`cem_maximize` and :class:`CEMResult`;
:class:`SmallCnn`, a features extractor for SB3's own algorithms on images under NatureCNN's 36 px.
"""

from g2v_sb3.qtopt.cem import CEMResult, cem_maximize
from g2v_sb3.qtopt.extractors import SmallCnn
from g2v_sb3.qtopt.networks import GoalImageEncoder, QNetwork
from g2v_sb3.qtopt.policies import QTOptPolicy
from g2v_sb3.qtopt.qtopt import QTOpt

__all__ = ["CEMResult", "GoalImageEncoder", "QNetwork", "QTOpt", "QTOptPolicy", "SmallCnn", "cem_maximize"]
