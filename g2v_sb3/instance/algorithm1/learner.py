"""Algorithm 1's learner: the store of labelled tuples and the critic's gradient steps.

Every collected grasp becomes the labelled tuples of :func:`~g2v_sb3.instance.algorithm1.labels.algorithm1_labels`
(the run's :class:`~g2v_sb3.reward.labels.LabelScheme`), stored once each, and the critic trains on tuples drawn
uniformly. With one-step pose episodes QT-Opt's target is the reward itself, so training is a cross-entropy fit of
``Q(s, a, g)`` to the labels (ES rewards, cosines, are clipped to [0, 1]).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F  # noqa: N812 - the usual torch alias

from g2v_sb3.instance.algorithm1.config import LoopConfig, make_critic
from g2v_sb3.instance.algorithm1.labels import algorithm1_labels, grasp_score
from g2v_sb3.instance.critic import InstanceGraspPolicy
from g2v_sb3.representation.embedding import Grasp2Vec, to_float_images
from g2v_sb3.reward.labels import Label

#: The kinds of labelled tuple :meth:`TupleStore.label_quality` reports: Algorithm 1's three and ``label_goal_set``'s.
LABEL_KINDS = {int(Label.COMMANDED): "commanded", int(Label.POSTHOC): "posthoc", int(Label.AUXILIARY): "auxiliary",
               3: "goal_set"}


class Diverged(ValueError):
    """The critic's loss or weights stopped being finite (a learning rate too high for the run, most often)."""


class TupleStore:
    """Algorithm 1's replay buffer: grasps (scene input, action), goals (images, unit embeddings, what they show)
    and the labelled ``(grasp, goal, reward)`` tuples, each stored once.

    Args:
        config: the run (its labels, scene encoder and ES model).
        scene_encoder: scene images ``[N, H, W, 3]`` uint8 to the critic's scene input (float16 maps), used
            unless the critic has its own scene tower.
    """

    def __init__(self, config: LoopConfig, scene_encoder: Callable[[np.ndarray], np.ndarray]) -> None:
        self.config, self.scene_encoder = config, scene_encoder
        self.scenes: list[np.ndarray] = []  # per chunk: float16 maps, or uint8 images (own scene tower)
        self.actions: list[np.ndarray] = []
        self.goal_images: list[np.ndarray] = []
        self.goal_embeddings: list[np.ndarray] = []  # unit phi_o (the "embedding" conditioning's input)
        self.similarity_embeddings: list[np.ndarray] = []  # unit embeddings of the run's ES model
        self.goal_shows: list[tuple[int, ...]] = []
        self.tuples: list[tuple[int, int, float]] = []
        # per tuple, for label_quality only: its kind (LABEL_KINDS) and the simulation's truth (the grasp held
        # the object the goal shows; for a goal-free tuple, it held something). Never read by the learner.
        self.tuple_kinds: list[int] = []
        self.tuple_truth: list[bool] = []
        self.n_grasps = 0
        self.label_counts: dict[str, int] = {"positive": 0, "zero": 0, "soft": 0}
        self._flat: tuple[np.ndarray, ...] | None = None

    def add_chunk(self, records: Sequence[dict[str, Any]]) -> None:
        """Label a chunk's grasps by the run's scheme and store them."""
        if not records:
            return
        scheme = self.config.labels
        images = np.stack([r["scene"] for r in records])
        self.scenes.append(images if self.config.scene == "own" else self.scene_encoder(images))
        self.actions.append(np.stack([r["action"] for r in records]))
        goal_slot: dict[tuple[int, int], int] = {}
        base = self.n_grasps
        for i, r in enumerate(records):
            if r["grasped"]:
                goal_slot[(r["bin"], r["k"])] = len(self.goal_images)
                self.goal_images.append(r["outcome"])
                self.goal_embeddings.append(r["emb"])
                self.similarity_embeddings.append(r["ae"] if self.config.uses_autoencoder else r["emb"])
                self.goal_shows.append(tuple(r["held"]))
            slot = goal_slot.get((r["bin"], r["k"]))
            goal = goal_slot.get((r["bin"], r["goal"])) if r["goal"] >= 0 else None
            other = goal_slot.get((r["bin"], r["other"])) if r["other"] >= 0 else None
            scores = [self._score(g, slot) if (g is not None and slot is not None) else None for g in (goal, other)]
            kinds = scheme.labels_of(r["grasped"], goal is not None, other is not None)
            labelled = algorithm1_labels(scheme, r["grasped"], goal, other, slot, *scores)
            for kind, (g, reward) in zip(kinds, labelled, strict=True):
                self._add(base + i, -1 if g is None else g, reward, int(kind), r["held"])
        if self.config.label_goal_set:
            self._label_goal_sets(records, base, goal_slot)
        self.n_grasps += len(records)
        self._flat = None

    def _add(self, grasp: int, goal: int, reward: float, kind: int, held: Sequence[int]) -> None:
        self.tuples.append((grasp, goal, reward))
        self.tuple_kinds.append(kind)
        self.tuple_truth.append(bool(held) if goal < 0 else bool(set(self.goal_shows[goal]) & set(held)))
        key = "positive" if reward == 1.0 else "zero" if reward == 0.0 else "soft"
        self.label_counts[key] += 1

    def _label_goal_sets(self, records: Sequence[dict[str, Any]], base: int,
                         goal_slot: dict[tuple[int, int], int]) -> None:
        """``label_goal_set``: each hold labelled with every goal of its bin's set (the goal phase's holds) that
        Algorithm 1's rules did not already label (its own outcome, the commanded and the auxiliary goal), by the
        score the commanded goal would get, clipped to [0, 1].
        """
        goal_sets: dict[int, list[int]] = {}
        for r in records:
            if r["grasped"] and r["source"] == "goal_phase":
                goal_sets.setdefault(r["bin"], []).append(goal_slot[(r["bin"], r["k"])])
        for i, r in enumerate(records):
            if not r["grasped"]:
                continue
            own = goal_slot[(r["bin"], r["k"])]
            done = {own} | {goal_slot.get((r["bin"], r[key]), -1) for key in ("goal", "other") if r[key] >= 0}
            for s in goal_sets.get(r["bin"], []):
                if s not in done:
                    score = self._score(s, own)
                    assert score is not None  # noqa: S101 - LoopConfig requires a scheme that scores goals
                    self._add(base + i, s, float(np.clip(score, 0.0, 1.0)), 3, r["held"])

    def label_quality(self) -> dict[str, dict[str, float | int | None]]:
        """How the stored labels read against the simulation's truth, by kind of tuple (:data:`LABEL_KINDS`) and
        over all tuples: ``n``; ``true`` (the share whose truth is 1: the grasp held the object the goal shows);
        ``mean_if_true`` / ``mean_if_false`` (the mean reward where the truth is 1 / 0; None where there is none);
        ``wrong`` (the share whose reward is on the other side of 0.5 from the truth). A label rule is only as good
        as these: Aux(0)'s zeros are wrong where the auxiliary goal shows an object the grasp lifted.
        """
        kinds, truth = np.asarray(self.tuple_kinds, np.int64), np.asarray(self.tuple_truth, bool)
        reward = np.asarray([t[2] for t in self.tuples], np.float64)
        out: dict[str, dict[str, float | int | None]] = {}
        for name, keep in [(n, kinds == k) for k, n in LABEL_KINDS.items()] + [("all", np.ones(len(kinds), bool))]:
            if not keep.any():
                continue
            t, r = truth[keep], reward[keep]
            out[name] = {"n": int(keep.sum()), "true": float(t.mean()),
                         "mean_if_true": float(r[t].mean()) if t.any() else None,
                         "mean_if_false": float(r[~t].mean()) if (~t).any() else None,
                         "wrong": float(((r >= 0.5) != t).mean())}
        return out

    def _score(self, goal: int, outcome: int) -> float | None:
        """Goal slot ``goal`` scored against outcome slot ``outcome`` (:func:`grasp_score`)."""
        return grasp_score(self.config.labels, self.goal_shows[goal], self.goal_shows[outcome],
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


class Learner:
    """The critic, its optimiser and the minibatch generator.

    The critic's weights and inputs are kept channels-last: torch's CPU convolutions (oneDNN) run their backward
    pass 1.5-2x faster that way, and the function is the same.
    """

    #: The memory format of the critic's weights and image inputs while it trains.
    memory_format = torch.channels_last

    def __init__(self, config: LoopConfig, g2v: Grasp2Vec) -> None:
        self.config = config
        self.critic = make_critic(config).to(memory_format=self.memory_format)  # type: ignore[call-overload]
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
        c = self.config
        scene = torch.from_numpy(scenes[grasp].astype(np.float32)) if c.scene == "grasp2vec" \
            else to_float_images(scenes[grasp])
        scene = scene.contiguous(memory_format=self.memory_format)
        goal_input = None
        if c.conditioning == "image":
            goal_input = to_float_images(goal_images[goal]).contiguous(memory_format=self.memory_format)
        elif c.conditioning == "embedding":
            goal_input = torch.from_numpy(goal_embeddings[goal])
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=c.precision == "bfloat16"):
            logits = self.critic(scene, torch.from_numpy(actions[grasp]), goal_input)
        loss = F.binary_cross_entropy_with_logits(logits.float(), torch.from_numpy(t_reward[idx]))
        value = float(loss.item())
        if not np.isfinite(value):  # before the step: the weights are still the last finite ones
            raise Diverged(f"the critic's loss is {value} at update {self.n_updates + 1} (lr={c.lr}, "
                           f"refit_lr={c.refit_lr}): the run diverged; expected a finite loss (try a lower rate)")
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.critic.parameters(), 10.0)
        try:
            self.optimizer.step()
        except RuntimeError as e:  # e.g. Adam's step size lr / (1 - beta1) beyond float32
            raise Diverged(f"the optimiser could not step at update {self.n_updates + 1} ({e}; lr={c.lr}, "
                           f"refit_lr={c.refit_lr}): the run diverged; expected a rate it can step with (try a "
                           "lower rate)") from None
        self.n_updates += 1
        return value

    def check_finite(self) -> None:
        """Raise :class:`Diverged` naming the first of the critic's weights that is not finite."""
        for name, p in self.critic.state_dict().items():
            if p.is_floating_point() and not bool(torch.isfinite(p).all()):
                c = self.config
                raise Diverged(f"the critic's weight {name!r} is not finite after update {self.n_updates} "
                               f"(lr={c.lr}, refit_lr={c.refit_lr}): the run diverged; expected finite weights "
                               "(try a lower rate)")

    def refit(self, store: TupleStore) -> list[float]:
        """``config.refit_steps`` on a fresh critic (initialised as the first) and optimiser, over the whole store,
        at :meth:`~g2v_sb3.instance.algorithm1.config.LoopConfig.refit_rate`, on ``config.refit_threads`` torch
        threads (the caller's count is restored after); returns the losses.
        """
        self.critic = make_critic(self.config).to(memory_format=self.memory_format)  # type: ignore[call-overload]
        self.optimizer = torch.optim.Adam(self.critic.parameters(), lr=self.config.refit_lr)
        losses = []
        threads = torch.get_num_threads()
        torch.set_num_threads(self.config.refit_threads)
        try:
            for t in range(self.config.refit_steps):
                for group in self.optimizer.param_groups:
                    group["lr"] = self.config.refit_rate(t)
                losses.append(self.step(store))
        finally:
            torch.set_num_threads(threads)
        return losses

    def weights(self) -> dict[str, torch.Tensor]:
        """A copy of the critic's weights."""
        return {k: v.detach().clone(memory_format=torch.contiguous_format)
                for k, v in self.critic.state_dict().items()}

    def policy(self, weights: dict[str, torch.Tensor] | None = None) -> InstanceGraspPolicy:
        """The greedy policy of ``weights`` (default: the critic's now), on a copy of the critic, as it is validated
        and evaluated (:meth:`LoopConfig.make_policy` with ``evaluate=True``).
        """
        critic = make_critic(self.config)
        critic.load_state_dict(weights if weights is not None else self.critic.state_dict())
        return self.config.make_policy(critic, self.g2v, evaluate=True)


__all__ = ["LABEL_KINDS", "Diverged", "Learner", "TupleStore"]
