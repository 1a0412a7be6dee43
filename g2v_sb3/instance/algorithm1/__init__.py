"""Algorithm 1 of the paper: goal-conditioned grasping learned from grasps whose object nobody labelled.

The loop, one module a stage:

- :mod:`.config`: :class:`LoopConfig`, everything a run depends on (its goal conditioning, its labels, its budget),
  and the env and critic it makes;
- :mod:`.collector`: one bin's goal phase (indiscriminate grasps fill the goal set ``G`` with outcome images) and
  instance phase (grasps commanded with goals from ``G``), as records;
- :mod:`.pool`: K collectors beside the learner (inline, spawned processes or Ray actors), one schedule;
- :mod:`.labels`: each grasp's labelled goals (:func:`algorithm1_labels`: the rules of
  :mod:`g2v_sb3.reward.labels`, PL / ES / Aux / Aux(0) / oracle) and the scores they read;
- :mod:`.learner`: the store of labelled tuples and the critic's gradient steps;
- :mod:`.evaluation`: greedy trials on seeded bins, goals made as training makes them;
- :mod:`.loop`: :func:`run_loop`, the resumable loop with early stopping.

Example (the paper's PL + ES with ``phi_o(g)`` conditioning, Table 2's row 8, with the headline table's recipe;
``bins=20`` for a quick look)::

    from g2v_sb3.instance.algorithm1 import LoopConfig, run_loop
    from g2v_sb3.reward.labels import LabelScheme

    if __name__ == "__main__":  # the collectors are spawned processes, which import __main__ again
        config = LoopConfig.recipe("10k", conditioning="embedding", labels=LabelScheme(pl=True, es=True))
        result = run_loop(config, "out/pl-es")
"""

from g2v_sb3.instance.algorithm1.collector import Collector, indiscriminate_action
from g2v_sb3.instance.algorithm1.config import ES_MODELS, RECIPES, LoopConfig, make_critic, make_env
from g2v_sb3.instance.algorithm1.evaluation import evaluate, outcome_goals, success_rate
from g2v_sb3.instance.algorithm1.labels import algorithm1_labels, grasp_score, train_es_autoencoder
from g2v_sb3.instance.algorithm1.learner import Learner, TupleStore
from g2v_sb3.instance.algorithm1.loop import LoopState, run_loop
from g2v_sb3.instance.algorithm1.pool import BACKENDS, CollectorPool
from g2v_sb3.reward.labels import LabelScheme

__all__ = ["BACKENDS", "ES_MODELS", "RECIPES", "Collector", "CollectorPool", "LabelScheme", "Learner", "LoopConfig",
           "LoopState", "TupleStore", "algorithm1_labels", "evaluate", "grasp_score", "indiscriminate_action",
           "make_critic", "make_env", "outcome_goals", "run_loop", "success_rate", "train_es_autoencoder"]
