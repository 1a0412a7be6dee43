"""Settings of the small Algorithm 1 runs the tests make (shared by tests/test_algorithm1.py and
tests/test_instance_policies.py)."""

from __future__ import annotations

from g2v_sb3.reward.labels import LabelScheme

#: A run of two one-bin chunks, a few grasps and trials each.
TINY = {"bins": 2, "bins_per_chunk": 1, "goal_tries": 4, "n_goals": 3, "instance_grasps": 3, "steps_per_grasp": 1.0,
        "batch_size": 8, "validate_every": 1, "val_trials": 2, "eval_trials": 2, "goals_per_eval_bin": 2,
        "cem": (16, 4, 2)}
#: PL + ES labels, and row 8's settings with them (the goal read as phi_o(g), composite goals).
ES = LabelScheme(pl=True, es=True)
ES_EMBEDDING = {"conditioning": "embedding", "labels": ES, "composite": True}
