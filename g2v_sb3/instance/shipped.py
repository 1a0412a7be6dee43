"""The instance-grasping policies shipped in ``g2v_sb3/weights`` (``InstanceGraspPolicy.pretrained``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

#: Where the shipped weights lie.
WEIGHTS = Path(__file__).resolve().parent.parent / "weights"

#: The shipped policies by name: (file in ``g2v_sb3/weights``, settings that replace the saved ones).
#: ``row8``: Table 2's row 8 of the cpu preset (PL + ES, ``phi_o(g)``) with the depth planner's jittered proposals,
#: as it was trained and evaluated (46.3 / 34.7 %); ``row8_critic``: the same critic choosing among the
#: grasp-success critic's first candidates (56.0 / 37.3 %); ``raw_10k``: row 6's conditioning (the goal read by the
#: critic's own CNN, trained from scratch by PL + ES labels), on the ~10k grasps of row ``6t`` (preset
#: ``cpu10k_paper44``), refitted with 4,500 steps (``benchmarks/refit_run.py``), acting on the grasp critic's
#: proposals (60.7 / 50.3 %). ``row7_10k`` and ``row8_10k``: rows ``7u`` (raw image CNN, PL + Aux + ES: 65.3 /
#: 46.0 %) and ``8u`` (``phi_o(g)``, PL + ES: 62.3 / 53.7 %) of the first ~10k table (``--preset cpu10k_paper44``),
#: their chosen checkpoints as evaluated. The four 10k policies are within two standard errors of each other on each
#: split (300 trials, paired). All four were made with ``paper44_64`` and the reference physics.
#: ``row8_fast`` (the default since 2026-12-24): row ``8u`` of the rerun (``--preset cpu10k``: the fast physics,
#: ``mixloc32k_64``), choosing among all of the grasp critic's candidates (64, cycled) by ``log Q + 0.5 log P(hold)``,
#: the weight chosen on tuning bins (``benchmarks/hold_weight.py``): 66.0 / 54.3 % on the rerun's trials, where
#: ``raw_10k`` reads 59.3 / 49.0 (``benchmarks/shipped_policies.py``).
PRETRAINED_POLICIES: dict[str, tuple[str, dict[str, Any]]] = {
    "row8_fast": ("instance_policy_row8_fast_64.pt", {}),
    "raw_10k": ("instance_policy_raw_64.pt", {}),
    "row7_10k": ("instance_policy_row7_10k_64.pt", {}),
    "row8_10k": ("instance_policy_row8_10k_64.pt", {}),
    "row8": ("instance_policy_64.pt", {}),
    "row8_critic": ("instance_policy_64.pt", {"proposer": "critic", "jitter": 0}),
}
#: What :meth:`InstanceGraspPolicy.pretrained` loads by default.
DEFAULT_POLICY = "row8_fast"

__all__ = ["DEFAULT_POLICY", "PRETRAINED_POLICIES", "WEIGHTS"]
