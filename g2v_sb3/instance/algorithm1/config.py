"""What one Algorithm 1 run depends on: :class:`LoopConfig`, and the env and critic it makes.

A run's behaviour comes from these settings alone (its goal conditioning, its labels, its scene encoder, whether
it evaluates composite goals); its ``name`` only labels logs and files. ``benchmarks/ablation.py`` maps the paper's
Table 2 rows onto them.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import torch

from g2v_envs.core import DEFAULT_PHYSICS, PHYSICS
from g2v_envs.shards import ADDED_SETTINGS
from g2v_sb3.checks import check_finite, check_non_negative_int, check_positive_int, check_probability
from g2v_sb3.instance.critic import (
    CONDITIONINGS,
    GOAL_ENCODERS,
    PROPOSERS,
    SCENES,
    SELECTIONS,
    GoalGraspCritic,
    InstanceGraspPolicy,
)
from g2v_sb3.qtopt.cem import check_cem_settings
from g2v_sb3.representation.embedding import DEFAULT_EMBEDDINGS, LEGACY_EMBEDDINGS, Grasp2Vec, check_embedding_name
from g2v_sb3.reward.labels import LabelScheme

ENV_ID = "g2v/KukaInstanceGrasp-v0"
#: The embeddings whose cosine can score a goal against an outcome (``LoopConfig.es_model``): the shipped grasp2vec
#: ``phi_o``, or an autoencoder's outcome tower (:func:`~g2v_sb3.instance.algorithm1.labels.train_es_autoencoder`).
ES_MODELS = ("grasp2vec", "autoencoder")
#: How the learning rate moves over a run (``LoopConfig.lr_schedule``).
LR_SCHEDULES = ("constant", "cosine")
#: The learner's arithmetic (``LoopConfig.precision``).
PRECISIONS = ("float32", "bfloat16")
#: ``bin_seed`` worker indices of the bins each use draws (training bins use worker 0).
VALIDATION_WORKER, EVALUATION_WORKER, AUTOENCODER_WORKER = 1, 2, 3
#: Evaluation bins are the same for every run (paired comparisons across runs).
EVALUATION_SEED = 20181029

#: Named configurations (:meth:`LoopConfig.recipe`): the settings every row of Table 2's headline table shares
#: (``benchmarks/ablation.py --preset cpu10k``; a test checks they are that preset's), beside the class defaults.
RECIPES: dict[str, dict[str, Any]] = {
    "10k": {"bins": 650, "bins_per_chunk": 10, "validate_every": 13, "val_trials": 90, "eval_trials": 300,
            "steps_per_grasp": 1.0, "refit_steps": 4500, "eval_proposer": "critic"},
}
_POSITIVE_INTS = ("image_size", "goal_image_size", "bins", "bins_per_chunk", "goal_tries", "n_goals", "instance_grasps",
                  "batch_size", "validate_every", "val_trials", "eval_trials", "goals_per_eval_bin", "n_objects",
                  "refit_threads", "n_proposals", "ae_bins", "ae_steps")
_PROBABILITIES = ("explore_initial", "explore_final", "explore_fraction", "random_eps")


@dataclass(frozen=True)
class LoopConfig:
    """Everything a run depends on (saved beside it; a resumed run must match).

    Attributes:
        name: what logs, checkpoints' metadata and exports call the run (no behaviour depends on it).
        conditioning: how the critic reads the goal (:data:`~g2v_sb3.instance.critic.CONDITIONINGS`): ``"none"``
            (indiscriminate grasping), ``"image"`` (a CNN of the critic's own, trained from scratch) or
            ``"embedding"`` (the frozen ``phi_o(g)``).
        scene: the critic's scene encoder (:data:`~g2v_sb3.instance.critic.SCENES`): ``"grasp2vec"`` (the frozen
            ``phi_spatial``) or ``"own"``.
        goal_encoder: the goal CNN of ``conditioning="image"`` (:data:`~g2v_sb3.instance.critic.GOAL_ENCODERS`):
            ``"flat"`` (a flatten layer), ``"pooled"`` (shaped like ``phi_o``, batch-normalised: the one the
            offline study, ``benchmarks/studies/goal_critic_study.py``, found learning from scratch) or ``"pooled_s2"``
            (``"pooled"`` with its third convolution at stride 2: about half its multiply-adds).
        goal_image_size: the side at which the pooled goal CNNs read goal images (resized by area from the
            env's 64 px; 32 costs a quarter of the convolutions).
        labels: the labelling rules (:class:`~g2v_sb3.reward.labels.LabelScheme`); ``goal_free`` exactly when
            ``conditioning="none"``.
        es_model: the embedding whose cosine scores goals (:data:`ES_MODELS`), where ``labels`` scores by
            similarity.
        label_goal_set: after each grasp that held something, every goal of its bin's goal set is labelled too
            (by the score ``labels`` gives the commanded goal: the oracle's, or the cosine), not only the commanded
            and auxiliary ones: each hold then says which goals it matches and which it does not. Needs a scheme
            that scores goals (``labels.es``).
        composite: the final evaluation also commands composite goals (pairs of goals, their mean unit
            embedding; a success if either rises).
        seed: seeds the bins, the exploration, the CEM, the critic and the minibatches.
        n_objects: objects a bin.
        image_size: scene image side (64: the shipped grasp2vec model's).
        bins: training bins.
        bins_per_chunk: bins a collection chunk (the unit of the pipeline, of checkpoints and of the policy lag).
        goal_tries: most indiscriminate grasps of a bin's goal phase.
        n_goals: goals the goal phase collects.
        instance_grasps: goal-commanded grasps a bin.
        steps_per_grasp: gradient steps a collected grasp.
        batch_size: tuples a gradient step.
        lr: Adam's learning rate.
        lr_schedule: ``"constant"``, or ``"cosine"``: chunk ``k``'s steps run at ``lr * (1 + cos(pi k / n_chunks)) / 2``
            (the offline study's steadiest, and best, readings came at the end of such a decay).
        refit_steps: after the last chunk, a fresh critic (initialised as the run's first was) trained for this
            many steps over the whole store, at :meth:`refit_rate` (a cosine from ``refit_lr`` to 0): the offline
            study's recipe. Trained chunk by chunk on a growing store, the raw-image critic stays at chance among a
            bin's goals, and steps over the whole store do not bring it back; from scratch, the same grasps teach
            it (``benchmarks/studies/replay_loop_chunks.py``; docs/ablation.md). The refitted critic is the run's
            policy, whatever the earlier validations read; the chunks' critics only collect. The minibatch generator's
            state as the refit starts is kept in ``out/refit_rng.pt`` (``benchmarks/table2_eval.py refit --rng-state``).
        refit_lr: the rate the refit starts at.
        refit_threads: torch threads of the refit (the collectors are idle by then: 2 on a 2-core machine is free
            speed; 1, the default, is what the rows so far ran, and the float sums' order, hence the weights,
            depend on it).
        precision: the learner's arithmetic (:data:`PRECISIONS`): ``"float32"``, or ``"bfloat16"``: the critic's
            forward pass under CPU autocast (convolutions and matrix products in bfloat16, the weights, Adam's
            state and the loss in float32), 1.5x the updates a second on CPUs with AVX-512 bfloat16
            (``benchmarks/studies/learner_speed.py``). Validation and evaluation run in float32 either way.
        explore_initial: probability of an indiscriminate grasp instead of the policy's at the first bin.
        explore_final: the same after ``explore_fraction`` of the bins (linear decay).
        explore_fraction: fraction of the bins the decay takes.
        random_eps: probability of a uniform random action.
        validate_every: chunks between validations (early stopping).
        val_trials: seen-object trials a validation.
        eval_trials: trials per split of the final evaluation (and of the composite goals).
        goals_per_eval_bin: goals (trials) an evaluation bin.
        cem: (samples, elites, iterations) of the CEM.
        selection: how the policy picks its grasp (:data:`~g2v_sb3.instance.critic.SELECTIONS`): ``"proposals"``,
            the critic's best of ``n_proposals`` indiscriminate depth grasps and perturbations of them, or
            ``"cem"`` over the whole action box.
        n_proposals: proposals a grasp.
        proposer: where the proposals come from (:data:`~g2v_sb3.instance.critic.PROPOSERS`): ``"depth"`` (the
            depth planner's object pixels, jittered) or ``"critic"`` (the candidates the grasp-success critic
            ranks first, as planned: a perturbation undoes what it ranked). The goal phase's indiscriminate grasps
            and the evaluation's goals stay the depth planner's either way (the evaluation bins' goals are the
            same for every row).
        eval_proposer: the proposer of the policy that is validated, saved (``best.pt``) and evaluated; ``None``
            (the default) is ``proposer``. E.g. collect with the jittered depth planner's proposals and act, once
            trained, on the grasp-success critic's (row ``6t``).
        ae_bins: bins of indiscriminate grasps that train the autoencoder of ``es_model="autoencoder"``.
        ae_steps: its training steps.
        physics: the envs' physics (:data:`g2v_envs.core.PHYSICS`); runs saved before the setting existed read
            ``"reference"``, the physics they were made with.
        embedding: the shipped grasp2vec weights the run reads (``Grasp2Vec.pretrained(name=...)``: the scene
            features, the ES rewards, the ``phi_o(g)`` goals); None (the default) is the default weights of
            ``image_size``. Runs saved before the setting existed read :data:`LEGACY_EMBEDDINGS`' (``paper44_64``).

    Raises:
        ValueError: a setting out of range, or settings that contradict each other (named in the message).
    """

    name: str = "run"
    conditioning: str = "embedding"
    scene: str = "grasp2vec"
    goal_encoder: str = "flat"
    goal_image_size: int = 64
    labels: LabelScheme = field(default_factory=lambda: LabelScheme(pl=True, es=True))
    es_model: str = "grasp2vec"
    label_goal_set: bool = False
    composite: bool = False
    seed: int = 0
    n_objects: int = 5
    image_size: int = 64
    bins: int = 300
    bins_per_chunk: int = 10
    goal_tries: int = 6
    n_goals: int = 4
    instance_grasps: int = 10
    steps_per_grasp: float = 3.0
    batch_size: int = 64
    lr: float = 1e-3
    lr_schedule: str = "constant"
    refit_steps: int = 0
    refit_lr: float = 1e-3
    refit_threads: int = 1
    precision: str = "float32"
    explore_initial: float = 1.0
    explore_final: float = 0.2
    explore_fraction: float = 0.5
    random_eps: float = 0.05
    validate_every: int = 5
    val_trials: int = 60
    eval_trials: int = 300
    goals_per_eval_bin: int = 3
    cem: tuple[int, int, int] = (64, 6, 3)
    selection: str = "proposals"
    n_proposals: int = 16
    proposer: str = "depth"
    eval_proposer: str | None = None
    ae_bins: int = 150
    ae_steps: int = 1500
    physics: str = DEFAULT_PHYSICS
    embedding: str | None = None

    def __post_init__(self) -> None:
        # Every setting is checked, types first (a NaN, an inf, a string where a number goes, a malformed cem are
        # refused here, by name, not met later as a diverged critic or a traceback).
        for name in _POSITIVE_INTS:
            check_positive_int(name, getattr(self, name))
        check_non_negative_int("seed", self.seed)
        check_non_negative_int("refit_steps", self.refit_steps)
        for name in _PROBABILITIES:
            check_probability(name, getattr(self, name))
        for name in ("lr", "refit_lr"):
            if not check_finite(name, getattr(self, name)) > 0:
                raise ValueError(f"{name}={getattr(self, name)!r}: expected a finite number > 0")
        if not check_finite("steps_per_grasp", self.steps_per_grasp) >= 0:
            raise ValueError(f"steps_per_grasp={self.steps_per_grasp!r}: expected a finite number >= 0")
        cem = self.cem
        if isinstance(cem, list):  # a saved run's JSON form
            cem = tuple(cem)
            object.__setattr__(self, "cem", cem)
        if not isinstance(cem, tuple) or len(cem) != 3:
            raise ValueError(f"cem={self.cem!r}: expected (samples, elites, iterations)")
        try:
            check_cem_settings(*cem)
        except ValueError as e:
            raise ValueError(f"cem={self.cem!r}: {e}") from None
        if self.selection not in SELECTIONS:
            raise ValueError(f"selection={self.selection!r}: expected one of {SELECTIONS}")
        if self.embedding is None and self.image_size in DEFAULT_EMBEDDINGS:
            object.__setattr__(self, "embedding", DEFAULT_EMBEDDINGS[self.image_size])
        check_embedding_name(self.embedding, self.image_size)
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"name={self.name!r}: expected a non-empty string")
        if self.conditioning not in CONDITIONINGS:
            raise ValueError(f"conditioning={self.conditioning!r}: expected one of {CONDITIONINGS}")
        if self.scene not in SCENES:
            raise ValueError(f"scene={self.scene!r}: expected one of {SCENES}")
        if not isinstance(self.labels, LabelScheme):
            raise ValueError(f"labels={self.labels!r}: expected a g2v_sb3.reward.labels.LabelScheme")
        if self.labels.goal_free != (self.conditioning == "none"):
            raise ValueError(f"labels={self.labels} with conditioning={self.conditioning!r}: goal-free labels go "
                             "with conditioning='none' and only with it")
        if self.goal_encoder not in GOAL_ENCODERS:
            raise ValueError(f"goal_encoder={self.goal_encoder!r}: expected one of {GOAL_ENCODERS}")
        if self.goal_image_size != 64 and self.goal_encoder == "flat":
            raise ValueError(f"goal_image_size={self.goal_image_size} with goal_encoder={self.goal_encoder!r}: only "
                             "the pooled goal CNNs read goals at another size than the env's 64 px")
        if not isinstance(self.label_goal_set, bool):
            raise ValueError(f"label_goal_set={self.label_goal_set!r}: expected True or False")
        if self.label_goal_set and not self.labels.es:
            raise ValueError(f"label_goal_set=True with labels={self.labels.name}: labelling every goal of the set "
                             "needs a scheme that scores goals (es=True: the cosine, or the oracle's)")
        if self.precision not in PRECISIONS:
            raise ValueError(f"precision={self.precision!r}: expected one of {PRECISIONS}")
        if self.lr_schedule not in LR_SCHEDULES:
            raise ValueError(f"lr_schedule={self.lr_schedule!r}: expected one of {LR_SCHEDULES}")
        if self.proposer not in PROPOSERS:
            raise ValueError(f"proposer={self.proposer!r}: expected one of {PROPOSERS}")
        if self.eval_proposer is not None and self.eval_proposer not in PROPOSERS:
            raise ValueError(f"eval_proposer={self.eval_proposer!r}: expected None (the proposer's) or one of "
                             f"{PROPOSERS}")
        if self.es_model not in ES_MODELS:
            raise ValueError(f"es_model={self.es_model!r}: expected one of {ES_MODELS}")
        if self.physics not in PHYSICS:
            raise ValueError(f"physics={self.physics!r}: expected one of {sorted(PHYSICS)}")
        if not isinstance(self.composite, bool):
            raise ValueError(f"composite={self.composite!r}: expected True or False")

    @classmethod
    def recipe(cls, key: str = "10k", conditioning: str = "embedding", labels: LabelScheme | None = None,
               **overrides: Any) -> LoopConfig:
        """A named, measured configuration (:data:`RECIPES`) for a goal conditioning and label scheme.

        ``"10k"`` is the recipe of Table 2's headline table (~10,000 grasps a row, 30-45 minutes a row on 2
        cores): 650 bins, one gradient step a grasp, every goal of a bin's set labelled where the labels score
        goals, the batch-normalised goal CNN (``goal_encoder="pooled"``) where the goal is an image, a fresh critic
        refitted 4,500 steps over the whole store at the end (the run's policy), acting on the grasp critic's
        candidates once trained. The class defaults (``LoopConfig(...)``) are the earlier ~3,100-grasp recipe,
        whose raw-image rows stayed at the indiscriminate level.

        Args:
            key: the recipe (:data:`RECIPES`).
            conditioning: how the critic reads the goal (``"embedding"``: ``phi_o(g)``, Table 2's row 8).
            labels: the label scheme (default PL + ES; goal-free for ``conditioning="none"``).
            **overrides: any other :class:`LoopConfig` setting (e.g. ``name``, ``bins``, ``seed``).

        Raises:
            ValueError: an unknown recipe, or settings :class:`LoopConfig` refuses.

        Example:
            >>> config = LoopConfig.recipe("10k", conditioning="image", labels=LabelScheme(pl=True, es=True))
            >>> config.bins, config.refit_steps, config.goal_encoder, config.label_goal_set, config.eval_proposer
            (650, 4500, 'pooled', True, 'critic')
        """
        if key not in RECIPES:
            raise ValueError(f"recipe {key!r}: expected one of {sorted(RECIPES)}")
        if labels is None:
            labels = LabelScheme(goal_free=True) if conditioning == "none" else LabelScheme(pl=True, es=True)
        settings: dict[str, Any] = {"name": f"{key} {conditioning} {labels.name}", **RECIPES[key]}
        if conditioning == "image":
            settings["goal_encoder"] = "pooled"
        if labels.es:
            settings["label_goal_set"] = True
        settings.update(overrides)
        return cls(conditioning=conditioning, labels=labels, **settings)

    @property
    def uses_autoencoder(self) -> bool:
        """Goals are scored by the autoencoder's embedding (it must be trained first)."""
        return self.labels.needs_similarity and self.es_model == "autoencoder"

    def make_policy(self, critic: GoalGraspCritic, model: Grasp2Vec, evaluate: bool = False) -> InstanceGraspPolicy:
        """The policy acting with ``critic`` under these settings: the collectors' (``evaluate=False``), or the one
        that is validated, saved and evaluated (``evaluate=True``: ``eval_proposer``'s proposals where it is set).
        """
        proposer = self.eval_proposer if evaluate and self.eval_proposer is not None else self.proposer
        return InstanceGraspPolicy(critic, model, *self.cem, seed=self.seed, selection=self.selection,
                                   n_proposals=self.n_proposals, proposer=proposer,
                                   **({"jitter": 0} if proposer == "critic" else {}))

    @property
    def n_chunks(self) -> int:
        """Collection chunks of the run."""
        return -(-self.bins // self.bins_per_chunk)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able form (saved beside a run)."""
        d = dataclasses.asdict(self)
        d["cem"] = list(self.cem)
        return d

    @classmethod
    def with_defaults(cls, d: dict[str, Any]) -> dict[str, Any]:
        """A saved :meth:`to_dict` with the settings added since it was saved filled in with their defaults (as
        :meth:`from_dict` reads them), for comparing a saved run's settings with a new one's.
        """
        if not isinstance(d, dict):
            raise ValueError(f"{d!r}: expected a dict of LoopConfig settings")
        return {**cls().to_dict(), **_added_settings(d), **d}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> LoopConfig:
        """The inverse of :meth:`to_dict`.

        Raises:
            ValueError: a dict without these settings (e.g. a run saved before runs named their settings).
        """
        if not isinstance(d, dict):
            raise ValueError(f"{d!r}: expected a dict of LoopConfig settings")
        d = {**_added_settings(d), **d}
        unknown = sorted(set(d) - {f.name for f in dataclasses.fields(cls)})
        if unknown:
            raise ValueError(f"settings {unknown} are not LoopConfig fields: a run saved by another version "
                             "(before runs named their conditioning and labels); rerun it")
        if isinstance(d.get("labels"), dict):
            try:
                d["labels"] = LabelScheme(**d["labels"])
            except TypeError as e:
                raise ValueError(f"labels={d['labels']!r}: not a LabelScheme's settings ({e})") from None
        return cls(**d)

    def learning_rate(self, chunk: int) -> float:
        """The learning rate of chunk ``chunk``'s gradient steps."""
        if self.lr_schedule == "constant":
            return self.lr
        return self.lr * 0.5 * (1.0 + math.cos(math.pi * chunk / self.n_chunks))

    def refits_after(self, chunk: int) -> bool:
        """Chunk ``chunk``'s learning is the refit (the last chunk, with ``refit_steps``)."""
        return chunk + 1 == self.n_chunks and self.refit_steps > 0

    def refit_rate(self, step: int) -> float:
        """The learning rate of refit step ``step`` (0 to ``refit_steps - 1``)."""
        return self.refit_lr * 0.5 * (1.0 + math.cos(math.pi * step / self.refit_steps))

    def exploration(self, bin_index: int) -> float:
        """The probability of an indiscriminate grasp at ``bin_index``."""
        span = max(self.explore_fraction * self.bins, 1e-9)
        frac = min(bin_index / span, 1.0)
        return self.explore_initial + frac * (self.explore_final - self.explore_initial)


def _added_settings(saved: dict[str, Any]) -> dict[str, Any]:
    """The settings a run saved before they existed reads as the values it was made with."""
    return {**ADDED_SETTINGS, "embedding": LEGACY_EMBEDDINGS.get(saved.get("image_size", 64))}


def make_env(split: str, config: LoopConfig) -> gym.Env:
    """The instance env of the loop and its evaluation."""
    return gym.make(ENV_ID, object_split=split, n_objects=config.n_objects, image_size=config.image_size,
                    outcome_size=64, control="pose", depth=True, after_grasp="return", episodes_per_bin=10**9,
                    physics=config.physics)


def make_critic(config: LoopConfig) -> GoalGraspCritic:
    """The run's critic, initialised from the run's seed."""
    with torch.random.fork_rng():
        torch.manual_seed(config.seed)
        return GoalGraspCritic(conditioning=config.conditioning, scene=config.scene, grid=config.image_size // 4,
                               goal_encoder=config.goal_encoder, goal_image_size=config.goal_image_size)


__all__ = ["AUTOENCODER_WORKER", "ENV_ID", "ES_MODELS", "EVALUATION_SEED", "EVALUATION_WORKER", "LR_SCHEDULES",
           "PRECISIONS", "RECIPES", "VALIDATION_WORKER", "LoopConfig", "make_critic", "make_env"]
