"""The named instance-grasping policies (``InstanceGraspPolicy.pretrained``) and the weights each reads.

``blob_hold`` (the default since 1.1.0) picks, among all of the grasp critic's candidates, the one that maximises
``P(hold) * H^0.5``: ``P(hold)`` from ``grasp_critic_fast_64`` (trained under today's physics on the instance env's
bins), ``H`` grasp2vec's heatmap blob of the goal at the candidate (:class:`~g2v_sb3.instance.choice.ChoiceRule`
``(heat_power=0.5)``, the best of 336 rules on 652 tuning goals, ``benchmarks/studies/choice_rules.py``); row 8u's
critic (``row8_fast.pt``) only breaks ties, and serves a bin without candidates. On Table 2's evaluation trials it
reads 71.3 / 62.0 %, level with grasp2vec's localisation alone (71.0 / 61.0) and +5.3 / +7.7 over ``row8_fast``.
``row8_fast`` is row ``8u`` of Table 2's ~10k table (``--preset cpu10k``: the fast physics, ``mixloc32k_64``),
choosing among all of the grasp critic's candidates (64, cycled) by ``log Q + 0.5 log P(hold)``, the weight chosen on
tuning bins (``benchmarks/table2_eval.py hold-weight``): 66.0 / 54.3 % on that table's trials. Both ship in the wheel
(``g2v_sb3/weights/row8_fast.pt``, ``grasp_critic_fast_64.pt``). The others left the wheel in 1.0.0 for the
repository's ``archive/weights/`` (a checkout still loads them by name; :mod:`g2v_sb3.weights`), all made with
``paper44_64`` and the reference physics: ``raw_10k`` (row 6's conditioning, the goal read by the critic's own CNN,
on row ``6t``'s ~10k grasps of the first ~10k table, refitted 4,500 steps: 60.7 / 50.3 %), ``row7_10k`` and
``row8_10k`` (rows ``7u`` and ``8u`` of the first ~10k table, ``--preset cpu10k_paper44``: 65.3 / 46.0 and 62.3 /
53.7 %), ``row8`` (row 8 of the ~3,100-grasp table with the depth planner's jittered proposals: 46.3 / 34.7 %) and
``row8_critic`` (the same critic choosing among the grasp critic's first candidates: 56.0 / 37.3 %).
"""

from __future__ import annotations

from typing import Any

from g2v_sb3.weights import PACKAGE_DIR

#: Where the packaged weights lie.
WEIGHTS = PACKAGE_DIR

#: The named policies: (weights name, :mod:`g2v_sb3.weights`; settings that replace the saved ones).
PRETRAINED_POLICIES: dict[str, tuple[str, dict[str, Any]]] = {
    "blob_hold": ("row8_fast", {"rule": {"heat_power": 0.5}, "grasp_critic": "grasp_critic_fast_64"}),
    "row8_fast": ("row8_fast", {}),
    "raw_10k": ("raw_10k", {}),
    "row7_10k": ("row7_10k", {}),
    "row8_10k": ("row8_10k", {}),
    "row8": ("row8", {}),
    "row8_critic": ("row8", {"proposer": "critic", "jitter": 0}),
}
#: What :meth:`InstanceGraspPolicy.pretrained` loads by default.
DEFAULT_POLICY = "blob_hold"

__all__ = ["DEFAULT_POLICY", "PRETRAINED_POLICIES", "WEIGHTS"]
