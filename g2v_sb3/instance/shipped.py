"""The named instance-grasping policies (``InstanceGraspPolicy.pretrained``) and the weights each reads.

``row8_fast`` (the default) is row ``8u`` of Table 2's ~10k table (``--preset cpu10k``: the fast physics,
``mixloc32k_64``), choosing among all of the grasp critic's candidates (64, cycled) by ``log Q + 0.5 log P(hold)``,
the weight chosen on tuning bins (``benchmarks/table2_eval.py hold-weight``): 66.0 / 54.3 % on that table's trials.
It ships in the wheel (``g2v_sb3/weights/row8_fast.pt``). The others left the wheel in 1.0.0 for the repository's
``archive/weights/`` (a checkout still loads them by name; :mod:`g2v_sb3.weights`), all made with ``paper44_64`` and
the reference physics: ``raw_10k`` (row 6's conditioning, the goal read by the critic's own CNN, on row ``6t``'s ~10k
grasps of the first ~10k table, refitted 4,500 steps: 60.7 / 50.3 %), ``row7_10k`` and ``row8_10k`` (rows ``7u`` and
``8u`` of the first ~10k table, ``--preset cpu10k_paper44``: 65.3 / 46.0 and 62.3 / 53.7 %), ``row8`` (row 8 of the
~3,100-grasp table with the depth planner's jittered proposals: 46.3 / 34.7 %) and ``row8_critic`` (the same critic
choosing among the grasp critic's first candidates: 56.0 / 37.3 %).
"""

from __future__ import annotations

from typing import Any

from g2v_sb3.weights import PACKAGE_DIR

#: Where the packaged weights lie.
WEIGHTS = PACKAGE_DIR

#: The named policies: (weights name, :mod:`g2v_sb3.weights`; settings that replace the saved ones).
PRETRAINED_POLICIES: dict[str, tuple[str, dict[str, Any]]] = {
    "row8_fast": ("row8_fast", {}),
    "raw_10k": ("raw_10k", {}),
    "row7_10k": ("row7_10k", {}),
    "row8_10k": ("row8_10k", {}),
    "row8": ("row8", {}),
    "row8_critic": ("row8", {"proposer": "critic", "jitter": 0}),
}
#: What :meth:`InstanceGraspPolicy.pretrained` loads by default.
DEFAULT_POLICY = "row8_fast"

__all__ = ["DEFAULT_POLICY", "PRETRAINED_POLICIES", "WEIGHTS"]
