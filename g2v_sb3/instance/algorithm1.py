"""Algorithm 1 of the paper: goal-conditioned grasping learned from grasps whose object nobody labelled.

Per bin (``g2v/KukaInstanceGrasp-v0``, ``control="pose"``, grasped objects dropped back):

1. **Goal phase.** An indiscriminate grasper (:func:`~g2v_sb3.instance.depth_grasp.indiscriminate_plan`: a random
   object pixel of the depth image, no goal, no learning) grasps until the bin's goal set ``G`` holds
   ``n_goals`` outcome images (or ``goal_tries`` grasps are spent). Every grasp that held something adds its
   outcome image; nobody says which object it shows (identities are kept for the oracle row and for evaluation
   only).
2. **Instance phase.** ``instance_grasps`` grasps, each commanded with a goal ``g`` drawn from ``G`` (and a second,
   ``g'``, for auxiliary labels; without replacement); the action is the policy's (the CEM over the critic), or with
   the exploration probability the indiscriminate grasper's, or a uniform one.

Every grasp becomes the labelled tuples of :func:`algorithm1_labels` (the row's scheme: PL, ES, Aux, Aux(0) or the
oracle), stored once each, and the critic trains on tuples drawn uniformly. With one-step pose episodes QT-Opt's
target is the reward itself, so training is a cross-entropy fit of ``Q(s, a, g)`` to the labels (ES rewards, cosines,
are clipped to [0, 1]).

**Two cores.** A collector process runs the env while the learner trains (:func:`run_loop`). Work goes in chunks
of ``bins_per_chunk`` bins: the collector collects chunk ``k`` with the weights the learner had after chunk
``k - 2`` while the learner trains on chunks up to ``k - 1`` (a policy lag of one chunk). The schedule depends on
counts, never on timing, so a run is reproducible; each chunk's grasps are written to disk as it arrives and the
learner's state after it, so a killed run resumes to the same result.

**Early stopping** as the paper reports it: every ``validate_every`` chunks the critic is scored on fresh bins of
seen objects, and the best checkpoint is evaluated on both splits (:func:`evaluate`; goals made as in training,
from the bin's indiscriminate phase, kept only if they show one object, so that success is defined).
"""

from __future__ import annotations

import collections
import dataclasses
import json
import multiprocessing as mp
import os
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F  # noqa: N812 - the usual torch alias

from g2v_envs.collect import bin_seed
from g2v_envs.envs import lifted_objects
from g2v_sb3.instance.critic import GoalGraspCritic, InstanceGraspPolicy
from g2v_sb3.instance.depth_grasp import indiscriminate_plan
from g2v_sb3.representation.embedding import Grasp2Vec, to_float_images

ES_MODELS = ("grasp2vec", "autoencoder", "oracle")
AUX_REWARDS = ("es", "zero")
ENV_ID = "g2v/KukaInstanceGrasp-v0"
#: ``bin_seed`` worker indices of the bins each use draws (training bins use worker 0).
VALIDATION_WORKER, EVALUATION_WORKER, AUTOENCODER_WORKER = 1, 2, 3
#: Evaluation bins are the same for every row and run (paired comparisons across rows).
EVALUATION_SEED = 20181029


# -- labels ---------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LabelScheme:
    """How Algorithm 1 labels a grasp (the paper's section 4).

    Attributes:
        pl: posthoc labeling: a grasp that held something is a success for its own outcome image.
        es: embedding similarity for the commanded goal after a grasp that held something: ``"grasp2vec"``,
            ``"autoencoder"`` (the cosine of the two images' embeddings) or ``"oracle"`` (1 when the goal's object
            rose, from the simulation); None: no such tuple.
        aux: an auxiliary goal ``g'`` of the bin's goal set after a grasp that held something: ``"es"`` (reward
            the ``es`` similarity of ``g'`` and the outcome) or ``"zero"`` (Aux(0)); None: none.
        goal_free: indiscriminate grasping: one tuple per grasp, no goal, reward "held something".
    """

    pl: bool = False
    es: str | None = None
    aux: str | None = None
    goal_free: bool = False

    def __post_init__(self) -> None:
        if self.es is not None and self.es not in ES_MODELS:
            raise ValueError(f"es={self.es!r}: expected None or one of {ES_MODELS}")
        if self.aux is not None and self.aux not in AUX_REWARDS:
            raise ValueError(f"aux={self.aux!r}: expected None or one of {AUX_REWARDS}")
        if self.aux == "es" and self.es is None:
            raise ValueError("aux='es' without es: the auxiliary reward is the es similarity; name es")
        if self.goal_free and (self.pl or self.es or self.aux):
            raise ValueError("goal_free=True with pl/es/aux: indiscriminate grasping has no goals to label")
        if not self.goal_free and not (self.pl or self.es):
            raise ValueError("a scheme with neither pl nor es: a grasp that held something would get no label")

    @property
    def name(self) -> str:
        """The paper's name, e.g. ``"PL + Aux + ES (grasp2vec)"``."""
        if self.goal_free:
            return "n/a"
        if self.es == "oracle" and not self.aux:
            return "oracle labels"
        parts = ["PL"] if self.pl else []
        if self.aux:
            parts.append("Aux" if self.aux == "es" else "Aux(0)")
        if self.es:
            parts.append(f"ES ({self.es})")
        return " + ".join(parts)


def scheme_similarity(es: str | None, goal_held: Sequence[int], outcome_held: Sequence[int],
                      goal_vector: np.ndarray | None, outcome_vector: np.ndarray | None) -> float | None:
    """An ES scheme's similarity of a goal and an outcome: the cosine of their unit embeddings (``grasp2vec`` or
    ``autoencoder``), 1.0 or 0.0 by shared objects (``oracle``, for the oracle row only), None without ES.
    """
    if es is None:
        return None
    if es == "oracle":
        return 1.0 if set(goal_held) & set(outcome_held) else 0.0
    if goal_vector is None or outcome_vector is None:
        raise ValueError(f"es={es!r}: expected the goal's and the outcome's embeddings, got None")
    return float(np.asarray(goal_vector) @ np.asarray(outcome_vector))


def algorithm1_labels(scheme: LabelScheme, grasped: bool, goal: Any, other: Any, outcome: Any,
                      goal_similarity: float | None, other_similarity: float | None) -> list[tuple[Any, float]]:
    """The labelled goals of one grasp, as Algorithm 1 stores them.

    Args:
        scheme: the row's scheme.
        grasped: the gripper held something (``r_any``).
        goal: the commanded goal (any reference; None when there was none to command).
        other: the auxiliary goal ``g'`` (None when the goal set had one goal only).
        outcome: the grasp's outcome image (reference), used when ``grasped``.
        goal_similarity: the ``es`` similarity of the commanded goal and the outcome (oracle: 1.0 or 0.0).
        other_similarity: the same for ``g'``.

    Returns:
        ``(goal, reward)`` pairs; the goal is None for ``goal_free`` schemes.
    """
    if scheme.goal_free:
        return [(None, 1.0 if grasped else 0.0)]
    if not grasped:
        return [] if goal is None else [(goal, 0.0)]
    labels: list[tuple[Any, float]] = []
    if scheme.pl:
        labels.append((outcome, 1.0))
    if scheme.es and goal is not None:
        if goal_similarity is None:
            raise ValueError(f"es={scheme.es!r} and no goal_similarity: expected the commanded goal's similarity")
        labels.append((goal, float(np.clip(goal_similarity, 0.0, 1.0))))
    if scheme.aux and other is not None:
        if scheme.aux == "zero":
            labels.append((other, 0.0))
        else:
            if other_similarity is None:
                raise ValueError("aux='es' and no other_similarity: expected the auxiliary goal's similarity")
            labels.append((other, float(np.clip(other_similarity, 0.0, 1.0))))
    return labels


# -- rows -----------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Row:
    """One row of Table 2: a conditioning, a label scheme, a scene encoder, and the paper's figures."""

    key: str
    conditioning: str
    scheme: LabelScheme
    scene: str = "grasp2vec"
    paper: tuple[float, float] | None = None

    @property
    def title(self) -> str:
        """The goal-conditioning column of the table."""
        cond = {"none": "indiscriminate grasping", "image": "raw image CNN", "embedding": "phi_o(g)"}[
            self.conditioning]
        scene = "" if self.scene == "grasp2vec" else ", own scene tower"
        return f"{cond}{scene}"


_PL, _ES = LabelScheme(pl=True), LabelScheme(pl=True, es="grasp2vec")
_SCHEMES = {
    "2": LabelScheme(pl=True, es="oracle"), "3": _PL, "4": LabelScheme(pl=True, aux="zero"),
    "5": LabelScheme(pl=True, es="autoencoder"), "6": _ES, "7": LabelScheme(pl=True, es="grasp2vec", aux="es"),
}
_PAPER = {"1": (18.3, 21.9), "2": (83.9, 43.7), "3": (50.4, 41.1), "4": (22.1, 19.0), "5": (18.7, 20.9),
          "6": (80.1, 53.9), "7": (78.0, 58.9), "8": (78.4, 45.4)}
#: Table 2's rows (``"1"``-``"8"``), the label schemes of rows 2-7 with ``phi_o(g)`` conditioning (``"2e"``-``"7e"``;
#: row 6's is row 8 itself, so there is no ``"6e"``), and row 6 with the critic's own scene tower (``"6s"``).
ROWS: dict[str, Row] = {
    "1": Row("1", "none", LabelScheme(goal_free=True), paper=_PAPER["1"]),
    **{k: Row(k, "image", s, paper=_PAPER[k]) for k, s in _SCHEMES.items()},
    "8": Row("8", "embedding", _ES, paper=_PAPER["8"]),
    **{f"{k}e": Row(f"{k}e", "embedding", s) for k, s in _SCHEMES.items() if k != "6"},
    "6s": Row("6s", "image", _ES, scene="own"),
}
#: The paper's composite-goal figures (the row-8 policy).
PAPER_COMPOSITE = (51.9, 42.9)


def row(key: str) -> Row:
    """The row named ``key``."""
    if key not in ROWS:
        raise ValueError(f"row {key!r}: expected one of {list(ROWS)}")
    return ROWS[key]


# -- configuration --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LoopConfig:
    """Everything a row's run depends on (saved beside it; a resumed run must match).

    Attributes:
        row: the row key (:data:`ROWS`).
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
        ae_bins: bins of indiscriminate grasps that train the autoencoder of ``es="autoencoder"``.
        ae_steps: its training steps.
    """

    row: str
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
    ae_bins: int = 150
    ae_steps: int = 1500

    def __post_init__(self) -> None:
        row(self.row)
        for name in ("bins", "bins_per_chunk", "goal_tries", "n_goals", "instance_grasps", "batch_size",
                     "validate_every", "val_trials", "eval_trials", "goals_per_eval_bin", "n_objects"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name}={value!r}: expected an integer >= 1")
        for name in ("explore_initial", "explore_final", "explore_fraction", "random_eps"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name}={value!r}: expected a probability in [0, 1]")
        if self.steps_per_grasp < 0 or self.lr <= 0:
            raise ValueError(f"steps_per_grasp={self.steps_per_grasp!r}, lr={self.lr!r}: expected >= 0 and > 0")

    def make_policy(self, critic: GoalGraspCritic, model: Grasp2Vec) -> InstanceGraspPolicy:
        """The policy acting with ``critic`` under these settings."""
        return InstanceGraspPolicy(critic, model, *self.cem, seed=self.seed, selection=self.selection,
                                   n_proposals=self.n_proposals)

    @property
    def spec(self) -> Row:
        """The row these settings train."""
        return ROWS[self.row]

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
    def from_dict(cls, d: dict[str, Any]) -> LoopConfig:
        """The inverse of :meth:`to_dict`."""
        d = dict(d)
        d["cem"] = tuple(d["cem"])
        return cls(**d)

    def exploration(self, bin_index: int) -> float:
        """The probability of an indiscriminate grasp at ``bin_index``."""
        span = max(self.explore_fraction * self.bins, 1e-9)
        frac = min(bin_index / span, 1.0)
        return self.explore_initial + frac * (self.explore_final - self.explore_initial)


def make_env(split: str, config: LoopConfig) -> gym.Env:
    """The instance env of the loop and its evaluation."""
    return gym.make(ENV_ID, object_split=split, n_objects=config.n_objects, image_size=config.image_size,
                    outcome_size=64, control="pose", depth=True, after_grasp="return", episodes_per_bin=10**9)


def indiscriminate_action(env: gym.Env, info: dict[str, Any], rng: np.random.Generator) -> np.ndarray:
    """The indiscriminate grasper's pose action for the scene ``info`` (``depth=True``) describes."""
    base: Any = env.unwrapped
    plan = indiscriminate_plan(info["scene_depth"], info["scene_calibration"], rng, base.pose_workspace)
    return base.pose_action(plan.x, plan.y, plan.yaw)


def _unit(z: np.ndarray) -> np.ndarray:
    return (z / np.maximum(np.linalg.norm(z, axis=-1, keepdims=True), 1e-8)).astype(np.float32)


# -- collection -----------------------------------------------------------------------------------------------
class Collector:
    """Runs Algorithm 1's bins with given critic weights (in the collector process, or inline)."""

    def __init__(self, config: LoopConfig, autoencoder_path: str | None = None) -> None:
        torch.set_num_threads(1)
        self.config = config
        spec = config.spec
        self.env = make_env("train", config)
        self.model = Grasp2Vec.pretrained(image_size=config.image_size)
        self.policy = config.make_policy(make_critic(config), self.model)
        self.autoencoder: Grasp2Vec | None = None
        if spec.scheme.es == "autoencoder":
            if autoencoder_path is None:
                raise ValueError("es='autoencoder' needs the autoencoder's checkpoint (autoencoder_path)")
            self.autoencoder = Grasp2Vec.load(autoencoder_path)

    def close(self) -> None:
        """Close the env."""
        self.env.close()

    def collect(self, chunk: int, weights: dict[str, torch.Tensor]) -> dict[str, Any]:
        """Collect chunk ``chunk``'s bins with ``weights``; returns the records and the time it took."""
        self.policy.critic.load_state_dict(weights)
        self.policy.critic.eval()
        start = time.perf_counter()
        c = self.config
        bins = range(chunk * c.bins_per_chunk, min((chunk + 1) * c.bins_per_chunk, c.bins))
        records = [r for b in bins for r in self.collect_bin(b)]
        return {"chunk": chunk, "records": records, "wall_s": time.perf_counter() - start}

    @torch.no_grad()
    def collect_bin(self, b: int) -> list[dict[str, Any]]:
        """One bin: the goal phase, then the instance phase; one record per grasp."""
        c, env, policy = self.config, self.env, self.policy
        seed = bin_seed(c.seed, 0, b)
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(7,)))
        generator = torch.Generator().manual_seed(int(seed % (2**63)))
        explore = c.exploration(b)
        obs, info = env.reset(seed=seed)
        records: list[dict[str, Any]] = []
        goals: list[int] = []  # record indices (in this bin) whose outcomes make G
        k = 0
        while k < c.goal_tries + c.instance_grasps:
            in_goal_phase = k < c.goal_tries and len(goals) < c.n_goals
            if not in_goal_phase and not goals:
                break  # the goal phase found nothing to command
            if not in_goal_phase and k < c.goal_tries:
                k = c.goal_tries  # the goal set is full: on to the instance phase
            goal = other = -1
            if in_goal_phase:
                if goals:
                    goal = goals[int(rng.integers(len(goals)))]  # the label of a goal-blind grasp
                if k > 0:
                    obs, info = env.reset(options={"same_goal": True})
                action = indiscriminate_action(env, info, rng)
                source = "goal_phase"
            else:
                pick = rng.choice(len(goals), size=min(2, len(goals)), replace=False)
                goal = goals[int(pick[0])]
                other = goals[int(pick[1])] if len(pick) > 1 else -1
                goal_record = records[goal]
                # The env is not told what the goal shows (-1): the loop is label-free; the oracle reads the
                # identities from the records.
                obs, info = env.reset(options={"goal_image": goal_record["outcome"], "goal_object": -1})
                u = rng.random()
                if u < c.random_eps:
                    action, source = rng.uniform(-1.0, 1.0, 3).astype(np.float32), "random"
                elif u < c.random_eps + explore:
                    action, source = indiscriminate_action(env, info, rng), "indiscriminate"
                else:
                    action = policy.grasp(env, obs, info, deterministic=False, rng=rng, generator=generator)
                    source = "policy"
            scene = np.array(obs["observation"])
            obs, _, _, _, step_info = env.step(action)
            grasped = bool(step_info["grasp_success"])
            record: dict[str, Any] = {
                "bin": b, "k": len(records), "scene": scene, "action": np.asarray(action, np.float32),
                "grasped": grasped, "held": tuple(lifted_objects(step_info)) if grasped else (),
                "goal": goal, "other": other, "source": source, "outcome": None,
                "next_scene": np.array(obs["observation"]),  # the scene after the grasp (for Minari export)
            }
            if grasped:
                outcome = np.array(obs["achieved_goal"])
                record["outcome"] = outcome
                record["emb"] = policy.unit_embedding(outcome[None])[0]
                if self.autoencoder is not None:
                    record["ae"] = _unit(self.autoencoder.embed_outcome(outcome[None]).float().numpy())[0]
                if in_goal_phase:
                    goals.append(record["k"])
            records.append(record)
            k += 1
        return records


def make_critic(config: LoopConfig) -> GoalGraspCritic:
    """The row's critic, initialised from the run's seed."""
    spec = config.spec
    with torch.random.fork_rng():
        torch.manual_seed(config.seed)
        return GoalGraspCritic(conditioning=spec.conditioning, scene=spec.scene, grid=config.image_size // 4)


# -- the learner's store --------------------------------------------------------------------------------------
class TupleStore:
    """Algorithm 1's replay buffer: grasps (scene input, action), goals (images, unit embeddings, what they show)
    and the labelled ``(grasp, goal, reward)`` tuples, each stored once.
    """

    def __init__(self, config: LoopConfig, scene_encoder: Callable[[np.ndarray], np.ndarray]) -> None:
        self.config, self.scene_encoder = config, scene_encoder
        self.scenes: list[np.ndarray] = []  # per chunk: float16 maps, or uint8 images (own scene tower)
        self.actions: list[np.ndarray] = []
        self.goal_images: list[np.ndarray] = []
        self.goal_embeddings: list[np.ndarray] = []  # unit phi_o (the "embedding" conditioning's input)
        self.similarity_embeddings: list[np.ndarray] = []  # unit embeddings of the scheme's ES model
        self.goal_shows: list[tuple[int, ...]] = []
        self.tuples: list[tuple[int, int, float]] = []
        self.n_grasps = 0
        self.label_counts: dict[str, int] = {"positive": 0, "zero": 0, "soft": 0}
        self._flat: tuple[np.ndarray, ...] | None = None

    def add_chunk(self, records: Sequence[dict[str, Any]]) -> None:
        """Label a chunk's grasps by the row's scheme and store them."""
        if not records:
            return
        scheme = self.config.spec.scheme
        images = np.stack([r["scene"] for r in records])
        self.scenes.append(images if self.config.spec.scene == "own" else self.scene_encoder(images))
        self.actions.append(np.stack([r["action"] for r in records]))
        goal_slot: dict[tuple[int, int], int] = {}
        base = self.n_grasps
        for i, r in enumerate(records):
            if r["grasped"]:
                goal_slot[(r["bin"], r["k"])] = len(self.goal_images)
                self.goal_images.append(r["outcome"])
                self.goal_embeddings.append(r["emb"])
                self.similarity_embeddings.append(r["ae"] if scheme.es == "autoencoder" else r["emb"])
                self.goal_shows.append(tuple(r["held"]))
            slot = goal_slot.get((r["bin"], r["k"]))
            goal = goal_slot.get((r["bin"], r["goal"])) if r["goal"] >= 0 else None
            other = goal_slot.get((r["bin"], r["other"])) if r["other"] >= 0 else None
            sims = [self._similarity(g, slot) if (g is not None and slot is not None) else None
                    for g in (goal, other)]
            for g, reward in algorithm1_labels(scheme, r["grasped"], goal, other, slot, *sims):
                self.tuples.append((base + i, -1 if g is None else g, reward))
                key = "positive" if reward == 1.0 else "zero" if reward == 0.0 else "soft"
                self.label_counts[key] += 1
        self.n_grasps += len(records)
        self._flat = None

    def _similarity(self, goal: int, outcome: int) -> float | None:
        """The scheme's similarity of goal slot ``goal`` and outcome slot ``outcome`` (oracle: shared objects)."""
        return scheme_similarity(self.config.spec.scheme.es, self.goal_shows[goal], self.goal_shows[outcome],
                                 self.similarity_embeddings[goal], self.similarity_embeddings[outcome])

    def flat(self) -> tuple[np.ndarray, ...]:
        """(scenes, actions, goal images, goal embeddings, tuple grasp, tuple goal, tuple reward) as arrays."""
        if self._flat is None:
            t = np.asarray(self.tuples, dtype=np.float64).reshape(-1, 3)
            images = np.stack(self.goal_images) if self.goal_images else np.zeros((0, 64, 64, 3), np.uint8)
            embeddings = np.stack(self.goal_embeddings) if self.goal_embeddings else np.zeros((0, 128), np.float32)
            self._flat = (np.concatenate(self.scenes), np.concatenate(self.actions), images, embeddings,
                          t[:, 0].astype(np.int64), t[:, 1].astype(np.int64), t[:, 2].astype(np.float32))
        return self._flat


# -- the learner ----------------------------------------------------------------------------------------------
class Learner:
    """The critic, its optimiser and the minibatch generator."""

    def __init__(self, config: LoopConfig, g2v: Grasp2Vec) -> None:
        self.config = config
        self.critic = make_critic(config)
        self.optimizer = torch.optim.Adam(self.critic.parameters(), lr=config.lr)
        self.rng = np.random.default_rng(np.random.SeedSequence(config.seed, spawn_key=(11,)))
        self.g2v = g2v
        self.n_updates = 0
        self.losses: list[float] = []

    def step(self, store: TupleStore) -> float:
        """One gradient step on a uniform minibatch of the store's tuples."""
        scenes, actions, goal_images, goal_embeddings, t_grasp, t_goal, t_reward = store.flat()
        idx = self.rng.integers(0, len(t_grasp), self.config.batch_size)
        grasp, goal = t_grasp[idx], t_goal[idx]
        spec = self.config.spec
        scene = torch.from_numpy(scenes[grasp].astype(np.float32)) if spec.scene == "grasp2vec" \
            else to_float_images(scenes[grasp]).contiguous()
        goal_input = None
        if spec.conditioning == "image":
            goal_input = to_float_images(goal_images[goal]).contiguous()
        elif spec.conditioning == "embedding":
            goal_input = torch.from_numpy(goal_embeddings[goal])
        logits = self.critic(scene, torch.from_numpy(actions[grasp]), goal_input)
        loss = F.binary_cross_entropy_with_logits(logits, torch.from_numpy(t_reward[idx]))
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.critic.parameters(), 10.0)
        self.optimizer.step()
        self.n_updates += 1
        return float(loss.item())

    def weights(self) -> dict[str, torch.Tensor]:
        """A copy of the critic's weights."""
        return {k: v.detach().clone() for k, v in self.critic.state_dict().items()}

    def policy(self, weights: dict[str, torch.Tensor] | None = None) -> InstanceGraspPolicy:
        """The greedy policy of ``weights`` (default: the critic's now), on a copy of the critic."""
        critic = make_critic(self.config)
        critic.load_state_dict(weights if weights is not None else self.critic.state_dict())
        return self.config.make_policy(critic, self.g2v)


# -- evaluation -----------------------------------------------------------------------------------------------
def outcome_goals(env: gym.Env, info: dict[str, Any], rng: np.random.Generator, n_goals: int,
                  max_tries: int) -> tuple[list[np.ndarray], list[int]]:
    """Evaluation goals made as training makes them: indiscriminate grasps of the bin, keeping the outcome
    images that show one object (each of another object; the identity is the evaluation's, never a learner's).
    Leaves the env after a grasp (objects are dropped back at the next reset).
    """
    images: list[np.ndarray] = []
    ids: list[int] = []
    for k in range(max_tries):
        if len(ids) >= n_goals:
            break
        if k > 0:
            _, info = env.reset(options={"same_goal": True})
        obs, _, _, _, step_info = env.step(indiscriminate_action(env, info, rng))
        held = lifted_objects(step_info) if step_info["grasp_success"] else []
        if len(held) == 1 and held[0] not in ids:
            images.append(np.array(obs["achieved_goal"]))
            ids.append(int(held[0]))
    return images, ids


def evaluate(policy: InstanceGraspPolicy, env: gym.Env, n_trials: int, seed: int, worker: int,
             goals_per_bin: int = 3, composite: bool = False, max_goal_tries: int = 8,
             progress: Callable[[int], None] | None = None) -> list[dict[str, Any]]:
    """Greedy instance-grasping trials: per bin, goals from its indiscriminate grasps (:func:`outcome_goals`),
    then one policy grasp per goal (``composite``: per pair of goals, commanded with the mean of their unit
    embeddings, a success if either rose).

    Returns:
        One record per trial: ``bin_seed``, ``goals`` (object ids), ``held``, ``success``.
    """
    trials: list[dict[str, Any]] = []
    b = 0
    while len(trials) < n_trials:
        seed_b = bin_seed(seed, worker, b)
        b += 1
        _, info = env.reset(seed=seed_b)
        rng = np.random.default_rng(np.random.SeedSequence(seed_b, spawn_key=(5,)))
        images, ids = outcome_goals(env, info, rng, goals_per_bin, max_goal_tries)
        commands = [[i, i + 1] for i in range(len(ids) - 1)] if composite else [[i] for i in range(len(ids))]
        for members in commands:
            if len(trials) >= n_trials:
                break
            # The env is not told the goal's identity (an object can roll out of the tray when it is dropped
            # back, and the env refuses an absent goal); a trial whose goal left the bin is not counted.
            obs, info = env.reset(options={"goal_image": images[members[0]], "goal_object": -1})
            if not set(ids[i] for i in members) <= set(info["object_ids"]):
                continue
            goal_vector = None
            if composite and policy.critic.conditioning == "embedding":
                goal_vector = policy.unit_embedding(np.stack([images[i] for i in members])).mean(0)
            action = policy.grasp(env, obs, info, goal_vector=goal_vector, deterministic=True)
            _, _, _, _, step_info = env.step(action)
            held = lifted_objects(step_info) if step_info["grasp_success"] else []
            goal_ids = [ids[i] for i in members]
            trials.append({"bin_seed": seed_b, "goals": goal_ids, "held": held,
                           "success": bool(set(held) & set(goal_ids))})
            if progress is not None:
                progress(len(trials))
    return trials


def success_rate(trials: Sequence[dict[str, Any]]) -> tuple[float, float]:
    """(success rate, its standard error)."""
    s = np.array([t["success"] for t in trials], dtype=np.float64)
    if s.size == 0:
        return float("nan"), float("nan")
    p = float(s.mean())
    return p, float(np.sqrt(max(p * (1 - p), 1e-12) / s.size))


def _evaluate_file(args: tuple[str, dict[str, Any], str, int, bool]) -> list[dict[str, Any]]:
    path, config, split, n_trials, composite = args
    torch.set_num_threads(1)
    cfg = LoopConfig.from_dict(config)
    env = make_env(split, cfg)
    try:
        return evaluate(InstanceGraspPolicy.load(path), env, n_trials, EVALUATION_SEED, EVALUATION_WORKER,
                        cfg.goals_per_eval_bin, composite)
    finally:
        env.close()


# -- the autoencoder of row 5 ---------------------------------------------------------------------------------
def train_row_autoencoder(config: LoopConfig, path: Path) -> Path:
    """Row 5's similarity model: grasp2vec's towers trained as autoencoders (:mod:`g2v_sb3.representation.autoencoder`) on
    triplets of ``ae_bins`` bins of indiscriminate grasps of the training split (label-free, like grasp2vec's own
    data). Cached at ``path``.
    """
    from g2v_sb3.representation.autoencoder import train_autoencoder
    from g2v_sb3.representation.triplets import Triplets

    if path.exists():
        return path
    env = gym.make(ENV_ID, object_split="train", n_objects=config.n_objects, image_size=config.image_size,
                   outcome_size=64, control="pose", depth=True, after_grasp="remove", episodes_per_bin=10**9)
    pre, post, out = [], [], []
    try:
        for b in range(config.ae_bins):
            seed_b = bin_seed(config.seed, AUTOENCODER_WORKER, b)
            rng = np.random.default_rng(seed_b)
            _, info = env.reset(seed=seed_b)
            for k in range(config.n_objects):
                if k > 0:
                    _, info = env.reset()
                if len(info["object_ids"]) == 0:
                    break
                obs, _, _, _, step_info = env.step(indiscriminate_action(env, info, rng))
                if step_info["grasp_success"]:
                    pre.append(step_info["pregrasp_scene"])
                    post.append(step_info["postgrasp_scene"])
                    out.append(np.array(obs["achieved_goal"]))
    finally:
        env.close()
    n = len(out)
    data = Triplets(np.stack(pre), np.stack(post), np.stack(out), np.full((n, 1, 1), -1, np.int16),
                    np.full(n, -1, np.int64), np.array(["ae"] * n), np.full((n, 1), -1, np.int64))
    model, info = train_autoencoder(data, config.ae_steps, seed=config.seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    model.save(tmp, training={**info, "triplets": n})
    os.replace(tmp, path)
    return path


# -- the loop -------------------------------------------------------------------------------------------------
@dataclass
class LoopState:
    """What a run has done, saved after each chunk."""

    chunk: int = 0
    curve: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    best: dict[str, Any] | None = None
    collect_s: float = 0.0
    learn_s: float = 0.0
    validate_s: float = 0.0
    grasps: int = 0
    sources: dict[str, list[int]] = dataclasses.field(default_factory=dict)
    lag_sum: int = 0  # policy lag (learner updates) summed over the chunks learned, and their count
    lag_n: int = 0
    collector_rates: list[float] = dataclasses.field(default_factory=list)
    restarts: int = 0
    wall_s: float = 0.0  # the loop's wall time (collection, learning and validation together)


def _atomic_save(obj: Any, path: Path) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def _chunk_path(out: Path, chunk: int) -> Path:
    return out / "chunks" / f"chunk_{chunk:04d}.pt"


def check_run_folder(out: Path, config: LoopConfig) -> None:
    """Raise if ``out`` holds a run made with other settings (naming the first that differs)."""
    path = out / "config.json"
    if not path.exists():
        return
    saved = json.loads(path.read_text())
    mine = config.to_dict()
    for key in sorted(set(saved) | set(mine)):
        if saved.get(key) != mine.get(key):
            raise ValueError(f"{out} holds a run made with {key}={saved.get(key)!r}, not {mine.get(key)!r}: "
                             "use another folder, delete it, or rerun with the same settings")


def run_loop(config: LoopConfig, out: str | Path, workers: int = 1, stop_after_chunks: int | None = None,
             autoencoder_path: str | Path | None = None,
             log: Callable[[str], None] | None = print, backend: str = "local",
             ray_address: str | None = None) -> dict[str, Any]:
    """Train one row with Algorithm 1 and evaluate its best checkpoint (resuming what ``out`` holds).

    Args:
        config: the row and its budget.
        out: the row's folder (config, chunks, state, checkpoints, result).
        workers: collectors beside the learner (:class:`~g2v_sb3.instance.collectors.CollectorPool`); the final
            evaluation's two splits then run in two processes. 0: one collector, run in this process, like
            ``workers=1, backend="inline"`` (the same results as ``workers=1``).
        stop_after_chunks: stop after this many chunks of this call (a kill, for tests); returns the partial state.
        autoencoder_path: row 5's autoencoder (see :func:`train_row_autoencoder`).
        log: progress lines go here (None: quiet).
        backend: ``"local"`` (spawned processes), ``"ray"`` (actors) or ``"inline"``. The result depends on
            ``workers`` (each collector keeps two chunks in flight: chunk ``k + 2 * workers`` is collected with
            the weights learned up to chunk ``k``), never on the backend, on timing or on restarts.
        ray_address: a running Ray cluster to join (``backend="ray"``); None starts a local one.

    Returns:
        The row's result (also ``out/result.json``).
    """
    from g2v_sb3.instance.collectors import BACKENDS, CollectorPool  # it imports this module

    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 0:
        raise ValueError(f"workers={workers!r}: expected an integer >= 0")
    if backend not in BACKENDS:
        raise ValueError(f"backend={backend!r}: expected one of {BACKENDS}")
    n_collectors, backend = (1, "inline") if workers == 0 else (workers, backend)
    window = CollectorPool.window_for(n_collectors)
    torch.set_num_threads(1)
    out = Path(out)
    check_run_folder(out, config)
    if (out / "result.json").exists():
        return json.loads((out / "result.json").read_text())
    (out / "chunks").mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps(config.to_dict(), indent=1))
    say = log or (lambda _: None)
    g2v = Grasp2Vec.pretrained(image_size=config.image_size)
    learner = Learner(config, g2v)

    @torch.no_grad()
    def encode(images: np.ndarray) -> np.ndarray:
        return np.concatenate([g2v.scene_spatial(images[i:i + 64]).numpy().astype(np.float16)
                               for i in range(0, len(images), 64)])

    store = TupleStore(config, encode)
    state = LoopState()
    # The weights (and the learner's update count then) each submitted, not yet learned chunk is collected with.
    inflight: collections.deque[tuple[dict[str, torch.Tensor], int]] = collections.deque()
    state_path = out / "state.pt"
    if state_path.exists():
        saved = torch.load(state_path, map_location="cpu", weights_only=False)
        learner.critic.load_state_dict(saved["critic"])
        learner.optimizer.load_state_dict(saved["optimizer"])
        learner.rng.bit_generator.state = saved["rng"]
        learner.n_updates = saved["n_updates"]
        state = LoopState(**saved["state"])
        if "inflight" in saved:
            if saved["window"] != window:
                was = saved["window"] // CollectorPool.depth
                raise ValueError(f"{out} was run with {was} collector(s) (a window of {saved['window']} chunks), not "
                                 f"{n_collectors}: resume it with workers={was} (the count sets which weights each "
                                 "chunk is collected with)")
            inflight.extend((w, u) for w, u in saved["inflight"])
        else:  # a run saved before the pool: one collector, the next chunk's weights in "previous"
            if window != 2:
                raise ValueError(f"{out} was run with 1 collector, not {n_collectors}: resume it with workers=1")
            inflight.append((saved["previous"], -1))
            if state.chunk + 1 < config.n_chunks:
                inflight.append((learner.weights(), learner.n_updates))
        for k in range(state.chunk):
            store.add_chunk(torch.load(_chunk_path(out, k), map_location="cpu", weights_only=False)["records"])
        say(f"row {config.row}: resumed after chunk {state.chunk} of {config.n_chunks}")
    else:
        for _ in range(min(window, config.n_chunks)):
            inflight.append((learner.weights(), 0))
    ae = None if autoencoder_path is None else str(autoencoder_path)
    pool: Any = None
    val_env: gym.Env | None = None
    done_here = 0
    try:
        if state.chunk < config.n_chunks:
            pool = CollectorPool(config, n_collectors, backend, ae, ray_address)
            for c, (w, u) in enumerate(inflight):
                pool.submit(state.chunk + c, w, u)
        mark = time.perf_counter()  # the loop's wall time, after the collectors' start
        for k in range(state.chunk, config.n_chunks):
            message = pool.result(k)
            inflight.popleft()
            records = message["records"]
            _atomic_save(message, _chunk_path(out, k))
            store.add_chunk(records)
            state.collect_s += message["wall_s"]
            state.grasps += len(records)
            for r in records:
                state.sources.setdefault(r["source"], [0, 0])
                state.sources[r["source"]][0] += 1
                state.sources[r["source"]][1] += int(r["grasped"])
            lag = learner.n_updates - message["weights_updates"] if message["weights_updates"] >= 0 else 0
            state.lag_sum += lag
            state.lag_n += 1
            t0 = time.perf_counter()
            losses = [learner.step(store) for _ in range(int(round(config.steps_per_grasp * len(records))))] \
                if len(store.tuples) >= config.batch_size else []
            state.learn_s += time.perf_counter() - t0
            if k + window < config.n_chunks:
                inflight.append((learner.weights(), learner.n_updates))
                pool.submit(k + window, *inflight[-1])
            rates = ", ".join(f"{r:.1f}" for r in pool.rates())
            line = (f"row {config.row}: chunk {k + 1}/{config.n_chunks}, {state.grasps} grasps, "
                    f"{learner.n_updates} updates ({learner.n_updates / max(state.learn_s, 1e-9):.1f}/s), "
                    f"loss {np.mean(losses) if losses else float('nan'):.3f}; collector {message['collector']}, "
                    f"policy lag {lag} updates; grasps/s by collector {rates}"
                    + (f", {pool.restarts} replaced" if pool.restarts else ""))
            if (k + 1) % config.validate_every == 0 or k + 1 == config.n_chunks:
                t0 = time.perf_counter()
                if val_env is None:
                    val_env = make_env("train", config)
                trials = evaluate(learner.policy(), val_env, config.val_trials, config.seed, VALIDATION_WORKER,
                                  config.goals_per_eval_bin)
                p, se = success_rate(trials)
                state.validate_s += time.perf_counter() - t0
                point: dict[str, Any] = {"chunk": k + 1, "bins": min((k + 1) * config.bins_per_chunk, config.bins),
                         "grasps": state.grasps, "updates": learner.n_updates, "val_success": p, "val_se": se,
                         "loss": float(np.mean(losses)) if losses else None}
                state.curve.append(point)
                if state.best is None or p > state.best["val_success"]:
                    state.best = point
                    learner.policy().save(out / "best.pt", meta={"row": config.row, **point})
                best = state.best["val_success"]
                line += f", validation {100 * p:.1f} +- {100 * se:.1f} % (best {100 * best:.1f})"
            state.chunk = k + 1
            now = time.perf_counter()
            state.wall_s += now - mark
            mark = now
            _atomic_save({"critic": learner.critic.state_dict(), "optimizer": learner.optimizer.state_dict(),
                          "rng": learner.rng.bit_generator.state, "n_updates": learner.n_updates,
                          "state": dataclasses.asdict(state), "window": window, "inflight": list(inflight)},
                         state_path)
            say(line)
            done_here += 1
            if stop_after_chunks is not None and done_here >= stop_after_chunks and state.chunk < config.n_chunks:
                _pool_figures(state, pool)
                return {"partial": True, "chunk": state.chunk, "state": dataclasses.asdict(state)}
        _pool_figures(state, pool)
    finally:
        if pool is not None:
            pool.close()
        if val_env is not None:
            val_env.close()
    return _finish(config, out, state, store, learner, workers, say)


def _pool_figures(state: LoopState, pool: Any) -> None:
    """The collectors' rates and replacements of this call, into ``state``."""
    if pool is not None:
        state.collector_rates = pool.rates()
        state.restarts += pool.restarts
        pool.restarts = 0


def _finish(config: LoopConfig, out: Path, state: LoopState, store: TupleStore, learner: Learner, workers: int,
            say: Callable[[str], None]) -> dict[str, Any]:
    assert state.best is not None  # noqa: S101 - the last chunk always validates
    say(f"row {config.row}: evaluating the best checkpoint (chunk {state.best['chunk']}) on "
        f"{config.eval_trials} trials a split")
    t0 = time.perf_counter()
    jobs = [(str(out / "best.pt"), config.to_dict(), split, config.eval_trials, False) for split in ("train", "test")]
    if config.row in ("1", "8"):  # the composite goals: the row-8 policy, and the indiscriminate chance beside it
        jobs += [(str(out / "best.pt"), config.to_dict(), split, config.eval_trials, True)
                 for split in ("train", "test")]
    results = _map(_evaluate_file, jobs, workers)
    eval_s = time.perf_counter() - t0
    spec = config.spec
    result: dict[str, Any] = {
        "row": config.row, "title": spec.title, "labels": spec.scheme.name, "conditioning": spec.conditioning,
        "scene": spec.scene, "paper": spec.paper, "config": config.to_dict(), "curve": state.curve,
        "best": state.best, "grasps": state.grasps, "updates": learner.n_updates,
        "tuples": len(store.tuples), "label_counts": store.label_counts,
        "sources": {k: {"grasps": v[0], "held_something": v[1]} for k, v in state.sources.items()},
        "rates": {"collector_grasps_per_s": state.grasps / max(state.collect_s, 1e-9),
                  "learner_updates_per_s": learner.n_updates / max(state.learn_s, 1e-9),
                  "grasps_per_s": state.grasps / max(state.wall_s, 1e-9),
                  "collectors": max(workers, 1), "collector_grasps_per_s_each": state.collector_rates,
                  "collectors_replaced": state.restarts,
                  "policy_lag_updates": state.lag_sum / max(state.lag_n, 1),
                  "collect_s": state.collect_s, "learn_s": state.learn_s, "wall_s": state.wall_s,
                  "validate_s": state.validate_s, "eval_s": eval_s},
    }
    for (_, _, split, _, composite), trials in zip(jobs, results, strict=True):
        p, se = success_rate(trials)
        name = ("composite_" if composite else "") + ("seen" if split == "train" else "unseen")
        result[name] = {"success": p, "se": se, "n": len(trials)}
        (out / f"trials_{name}.json").write_text(json.dumps(trials))
    say(f"row {config.row}: seen {100 * result['seen']['success']:.1f} +- {100 * result['seen']['se']:.1f} %, "
        f"unseen {100 * result['unseen']['success']:.1f} +- {100 * result['unseen']['se']:.1f} %")
    tmp = out / "result.json.tmp"
    tmp.write_text(json.dumps(result, indent=1))
    os.replace(tmp, out / "result.json")
    return result


def _map(fn: Callable[[Any], Any], jobs: Sequence[Any], workers: int) -> list[Any]:
    if workers < 1 or len(jobs) == 1:
        return [fn(j) for j in jobs]
    with mp.get_context("spawn").Pool(min(2, len(jobs))) as pool:
        return pool.map(fn, jobs, chunksize=1)


def iter_rows(keys: str | Sequence[str]) -> Iterator[Row]:
    """Rows from ``"1,6,8"`` or a list of keys (each checked)."""
    parts = keys.split(",") if isinstance(keys, str) else list(keys)
    for key in parts:
        yield row(key.strip())


__all__ = ["ROWS", "Collector", "LabelScheme", "Learner", "LoopConfig", "Row", "TupleStore", "algorithm1_labels",
           "evaluate", "iter_rows", "outcome_goals", "row", "run_loop", "success_rate", "train_row_autoencoder"]
