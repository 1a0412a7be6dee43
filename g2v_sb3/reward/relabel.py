"""A goal-relabeling replay buffer for any SB3 off-policy algorithm: grasp2vec's posthoc labels, embedding-
similarity rewards and auxiliary goals (Jang et al. 2018, section 4 and Algorithm 1).

Every stored transition ``(s, a, s')`` of an episode commanded with goal ``g`` whose grasp attempt ended with the
outcome image ``o`` stands for a set of labeled tuples ``(s, a, goal, r)``:

- the commanded goal ``g``: reward 0 when nothing was grasped; after a grasp that held something, ``cos(phi_o(g),
  phi_o(o))`` with ``"es"`` (embedding similarity), the true reward with ``oracle=True``, and no tuple otherwise
  (without ES or an oracle, nothing says whether the held object was ``g``);
- ``"pl"`` (posthoc labeling), after a grasp that held something: the goal ``o`` itself, reward 1;
- ``"aux"`` (auxiliary goal), after a grasp that held something: a goal ``g'`` drawn uniformly from the other goals
  in the buffer, reward ``cos(phi_o(g'), phi_o(o))`` (``aux_reward="es"``) or 0 (``"zero"``, the paper's Aux(0)).

The reward lands on the grasp step (the one whose ``info["grasp_success"]`` is true); earlier steps of the episode
carry the same goal with reward 0. :meth:`GoalRelabelingReplayBuffer.sample` draws uniformly among all those
tuples, as if Algorithm 1 had stored each: an episode that grasped something is drawn as often as it has labels.

Images are stored once (:class:`g2v_sb3.reward.image_store.ImageStore`): each transition holds slot indices, the goal
and outcome images of an episode, its empty-gripper frames and each scene handed on from ``s'`` to the next ``s``
are one copy each. Embeddings are computed in-process, once per distinct image, when first needed.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.preprocessing import get_obs_shape
from stable_baselines3.common.type_aliases import DictReplayBufferSamples
from stable_baselines3.common.vec_env import VecEnv, VecNormalize
from stable_baselines3.her.her_replay_buffer import HerReplayBuffer

from g2v_envs.info import lifted_objects
from g2v_sb3.checks import check_positive_int
from g2v_sb3.protocols import OutcomeEmbedder, check_embedder
from g2v_sb3.reward.image_store import ImageStore
from g2v_sb3.reward.labels import AUX_REWARDS, SCHEMES, Label, LabelScheme
from g2v_sb3.reward.similarity import (
    check_outcome_size,
    check_threshold,
    embed_unit,
    image_layout,
    similarity_reward,
)

_GOAL_KEYS = ("desired_goal", "achieved_goal")
#: Lifted objects the oracle keeps per grasp (a grasp lifts one, sometimes two).
MAX_HELD = 4


class LabeledSamples(NamedTuple):
    """A sampled batch and how each of its items was labeled.

    Attributes:
        samples: what SB3's algorithms train on.
        labels: ``[B]`` int8 :class:`Label` values.
        batch_indices: ``[B]`` buffer rows of the transitions.
        env_indices: ``[B]`` env columns.
        similarity: ``[B]`` float32 cosine similarities where an embedding scored the item, NaN elsewhere.
    """

    samples: DictReplayBufferSamples
    labels: np.ndarray
    batch_indices: np.ndarray
    env_indices: np.ndarray
    similarity: np.ndarray


class _GoalSet:
    """The multiset of desired-goal slots in the buffer, with O(1) insertion, removal and uniform draws."""

    def __init__(self) -> None:
        self._count: dict[int, int] = {}
        self._members: list[int] = []
        self._pos: dict[int, int] = {}

    def __len__(self) -> int:
        return len(self._members)

    def add(self, slots: np.ndarray) -> None:
        for slot in slots.tolist():
            count = self._count.get(slot, 0)
            if count == 0:
                self._pos[slot] = len(self._members)
                self._members.append(slot)
            self._count[slot] = count + 1

    def remove(self, slots: np.ndarray) -> None:
        for slot in slots.tolist():
            count = self._count[slot] - 1
            if count:
                self._count[slot] = count
                continue
            del self._count[slot]
            i = self._pos.pop(slot)
            last = self._members.pop()
            if last != slot:
                self._members[i], self._pos[last] = last, i

    def draw_other(self, rng: np.random.Generator, goals: np.ndarray) -> np.ndarray:
        """For each goal, another member drawn uniformly (never the goal itself, which must be a member)."""
        k = rng.integers(0, len(self._members) - 1, size=len(goals))
        own = np.array([self._pos[g] for g in goals.tolist()], np.int64)
        return np.asarray(self._members, np.int64)[k + (k >= own)]

    def nbytes(self) -> int:
        return sum(sys.getsizeof(x) for x in (self._count, self._members, self._pos)) + 56 * len(self._members)


def _check_schemes(schemes: Sequence[str], aux_reward: str, oracle: bool, has_model: bool) -> LabelScheme:
    scheme = LabelScheme.from_flags(schemes, aux_reward, oracle)
    if scheme.needs_similarity and not has_model:
        raise ValueError(f"schemes={tuple(schemes)!r} with aux_reward={aux_reward!r} score goals by embedding "
                         "similarity: pass model= (an OutcomeEmbedder such as Grasp2Vec.pretrained()), or hand the "
                         "algorithm an env wrapped in g2v_sb3.Grasp2VecReward (its model is then used)")
    return scheme


def model_from_env(env: VecEnv | None) -> OutcomeEmbedder | None:
    """The embedder of the first :class:`~g2v_sb3.reward.rewards.Grasp2VecReward` wrapper around ``env``'s first env
    (SB3 hands the buffer the algorithm's VecEnv), or None (no env, or no such wrapper).
    """
    if env is None:
        return None
    from g2v_sb3.reward.rewards import Grasp2VecReward

    try:
        wrapped = env.env_is_wrapped(Grasp2VecReward, indices=[0])[0]
    except (AttributeError, IndexError, TypeError):
        return None
    return env.get_attr("model", indices=[0])[0] if wrapped else None


class GoalRelabelingReplayBuffer(HerReplayBuffer):
    """SB3 replay buffer that relabels goal-conditioned grasps with grasp2vec's schemes; see the module docstring.

    A subclass of SB3's ``HerReplayBuffer``, so an off-policy algorithm hands it the env and passes
    ``replay_buffer_kwargs`` through::

        DQN("MultiInputPolicy", env, replay_buffer_class=GoalRelabelingReplayBuffer,
            replay_buffer_kwargs=dict(model=Grasp2Vec.pretrained(), schemes=("pl", "es"), seed=0))

    The env needs Dict observations with image ``desired_goal`` and ``achieved_goal`` keys (HWC, or CHW after
    SB3's ``VecTransposeImage``) and ``info["grasp_success"]`` on each step (True only on a grasp step that held
    something). Rewards are recomputed from those, never read from the env (except by ``_get_real_samples``).
    With ``oracle=True`` it also reads ``info["is_success"]``, ``info["goal_object"]`` and
    ``info["grasped_object"]`` (and ``info["held_objects"]`` where present: an auxiliary goal is reached when its
    object is among those the grasp lifted): the paper's upper-bound baseline.

    Args:
        buffer_size: transitions kept (over all envs).
        observation_space: the env's Dict observation space.
        action_space: its action space.
        env: the training VecEnv (unused: rewards are computed in-process; SB3 passes it).
        device: where sampled tensors go.
        n_envs: parallel envs.
        optimize_memory_usage: unsupported for Dict spaces (as in SB3); images are deduplicated instead.
        handle_timeout_termination: bootstrap through time-limit ends (``info["TimeLimit.truncated"]``).
        model: the outcome embedder phi_o, in eval mode; needed when a scheme scores by embedding similarity.
            None: the model of the Grasp2VecReward wrapper around `env`'s first env, if there is one.
        schemes: any of ``"pl"``, ``"es"``, ``"aux"``; the paper's rows are ``("pl",)``, ``("pl", "aux")`` with
            ``aux_reward="zero"``, ``("pl", "es")`` and ``("pl", "aux", "es")``.
        aux_reward: ``"es"`` (embedding similarity, or identity with the oracle) or ``"zero"``.
        oracle: score goals by the simulation's identities instead of embeddings.
        threshold: None (cosine similarity is the reward) or a cosine from which the reward is 1.0, else 0.0.
        seed: seeds the sampling generator (None: fresh OS entropy, not reproducible).
        embed_batch_size: images per forward pass of the model.

    Raises:
        ValueError: an inconsistent choice of schemes, a missing model, or a space without image goals.
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Dict,
        action_space: spaces.Space,
        env: VecEnv | None = None,
        device: th.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        model: OutcomeEmbedder | None = None,
        schemes: Sequence[str] = ("pl", "es"),
        aux_reward: str = "es",
        oracle: bool = False,
        threshold: float | None = None,
        seed: int | None = None,
        embed_batch_size: int = 64,
    ) -> None:
        check_positive_int("n_envs", n_envs)
        if check_positive_int("buffer_size", buffer_size) < n_envs:
            raise ValueError(f"buffer_size={buffer_size}: expected at least one transition per env (n_envs={n_envs})")
        if not isinstance(observation_space, spaces.Dict) or not set(_GOAL_KEYS) <= set(observation_space.spaces):
            raise ValueError(f"observation_space={observation_space}: expected a Dict with 'desired_goal' and "
                             "'achieved_goal' keys")
        desired, achieved = (observation_space.spaces[k] for k in _GOAL_KEYS)
        if not isinstance(desired, spaces.Box) or desired.shape != achieved.shape or desired.dtype != achieved.dtype:
            raise ValueError(f"desired_goal {desired} and achieved_goal {achieved}: expected Boxes of one shape and "
                             "dtype (images)")
        self.goal_layout = image_layout(desired.shape)
        if model is None:
            model = model_from_env(env)
        #: The labelling rules (:mod:`g2v_sb3.reward.labels`), shared with Algorithm 1.
        self.scheme = _check_schemes(schemes, aux_reward, oracle, model is not None)
        self.schemes = tuple(schemes)
        self.aux_reward = aux_reward
        self.oracle = bool(oracle)
        self.threshold = check_threshold(threshold)
        self.model = None if model is None else check_embedder(model)
        if self.model is not None:  # the rewards would be real-looking and meaningless (Grasp2VecReward refuses too)
            check_outcome_size(self.model, desired.shape, self.goal_layout)
        if isinstance(embed_batch_size, bool) or not isinstance(embed_batch_size, int) or embed_batch_size < 1:
            raise ValueError(f"embed_batch_size={embed_batch_size!r}: expected an integer >= 1")
        self.embed_batch_size = embed_batch_size
        # The parent keeps actions, rewards, dones, timeouts and the episode bookkeeping; it gets no observation
        # keys, so it stores no images. Observations live in the stores below, as slot indices per transition.
        super().__init__(buffer_size, spaces.Dict({}), action_space, env,  # type: ignore[arg-type]
                         device=device, n_envs=n_envs,
                         optimize_memory_usage=optimize_memory_usage,
                         handle_timeout_termination=handle_timeout_termination, copy_info_dict=False)
        self.observation_space = observation_space
        self.obs_shape = get_obs_shape(observation_space)  # type: ignore[assignment]
        self.infos = np.empty((0, self.n_envs), dtype=object)  # the parent's per-transition dicts go unused
        goal_store = ImageStore(desired.shape, desired.dtype)
        self.stores: dict[str, ImageStore] = {}
        for key, space in observation_space.spaces.items():
            dtype = np.dtype(space.dtype if space.dtype is not None else np.float32)
            self.stores[key] = goal_store if key in _GOAL_KEYS else ImageStore(self.obs_shape[key], dtype)
        size = (self.buffer_size, self.n_envs)
        self._obs_slots = {key: np.full(size, -1, np.int32) for key in self.stores}
        self._next_slots = {key: np.full(size, -1, np.int32) for key in self.stores}
        self._grasp_success = np.zeros(size, bool)
        self._is_success = np.zeros(size, bool)
        self._held_objects = np.full((*size, MAX_HELD), -1, np.int32)  # what each grasp lifted (oracle)
        self._goals = _GoalSet()
        self._slot_object = np.full(goal_store.capacity, -1, np.int64)  # goal slot -> object id (oracle)
        self._has_unit = np.zeros(goal_store.capacity, bool)
        self._unit: np.ndarray | None = None  # [goal slots, D] unit embeddings, allocated on first use
        self.rng = np.random.default_rng(seed)

    # -- storing ---------------------------------------------------------------------------------------------
    def add(  # type: ignore[override]
        self,
        obs: dict[str, np.ndarray],
        next_obs: dict[str, np.ndarray],
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        """Store one step of every env (``[n_envs, ...]`` arrays, as SB3's algorithms pass them).

        Raises:
            ValueError: with ``oracle=True``, an info without ``goal_object`` and ``grasped_object``.
        """
        pos = self.pos
        self._release_row(pos)
        for key, store in self.stores.items():
            shape = (self.n_envs, *self.obs_shape[key])
            self._obs_slots[key][pos] = store.add(np.asarray(obs[key], store.dtype).reshape(shape))
            self._next_slots[key][pos] = store.add(np.asarray(next_obs[key], store.dtype).reshape(shape))
        self._sync_capacity()
        self._goals.add(self._obs_slots["desired_goal"][pos])
        self._grasp_success[pos] = [bool(info.get("grasp_success", False)) for info in infos]
        self._is_success[pos] = [bool(info.get("is_success", False)) for info in infos]
        if self.oracle:
            for e, info in enumerate(infos):
                if "goal_object" not in info or "grasped_object" not in info:
                    raise ValueError(f"oracle=True and an info with keys {sorted(info)}: expected 'goal_object' and "
                                     "'grasped_object' (the instance env's identities)")
                ids = lifted_objects(info)[:MAX_HELD]
                self._held_objects[pos, e] = -1
                self._held_objects[pos, e, :len(ids)] = ids
                self._slot_object[self._obs_slots["desired_goal"][pos, e]] = int(info["goal_object"])
        super().add(obs, next_obs, action, reward, done, infos)

    def _release_row(self, pos: int) -> None:
        """Drop the references of the transitions about to be overwritten."""
        first = next(iter(self._obs_slots.values()))
        if first[pos, 0] < 0:
            return
        self._goals.remove(self._obs_slots["desired_goal"][pos])
        for key, store in self.stores.items():
            freed = store.release(np.concatenate([self._obs_slots[key][pos], self._next_slots[key][pos]]))
            if key in _GOAL_KEYS and freed.size:
                self._has_unit[freed] = False
                self._slot_object[freed] = -1
            self._obs_slots[key][pos] = self._next_slots[key][pos] = -1

    def _sync_capacity(self) -> None:
        capacity = self.stores["desired_goal"].capacity
        extra = capacity - len(self._has_unit)
        if extra > 0:
            self._has_unit = np.concatenate([self._has_unit, np.zeros(extra, bool)])
            self._slot_object = np.concatenate([self._slot_object, np.full(extra, -1, np.int64)])
            if self._unit is not None:
                self._unit = np.concatenate([self._unit, np.zeros((extra, self._unit.shape[1]), np.float32)])

    # -- sampling --------------------------------------------------------------------------------------------
    def sample(self, batch_size: int, env: VecNormalize | None = None) -> DictReplayBufferSamples:  # type: ignore[override]
        """A batch drawn uniformly among all labeled tuples of finished episodes (see the module docstring)."""
        return self.sample_labeled(batch_size, env).samples

    def sample_labeled(self, batch_size: int, env: VecNormalize | None = None) -> LabeledSamples:
        """:meth:`sample`, with each item's label, location and similarity.

        Raises:
            RuntimeError: no episode has finished yet.
        """
        valid = self.ep_length > 0  # [rows, envs]: transitions of finished, not overwritten episodes
        if not valid.any():
            raise RuntimeError("Unable to sample before the end of the first episode. We recommend choosing a value "
                               "for learning_starts that is greater than the maximum number of timesteps in the "
                               "environment.")
        rows, cols = np.unravel_index(np.flatnonzero(valid), valid.shape)
        available = self._available_labels(rows, cols)  # [n, 3] bool, by Label
        counts = available.sum(axis=1)
        ends = np.cumsum(counts)
        u = self.rng.integers(0, ends[-1], size=batch_size)  # one draw per labeled tuple, uniform
        pick = np.searchsorted(ends, u, side="right")
        rank = u - (ends[pick] - counts[pick])  # which of the picked transition's available labels
        labels = np.argmax(np.cumsum(available[pick], axis=1) > rank[:, None], axis=1).astype(np.int8)
        return self._labeled_samples(rows[pick], cols[pick], labels, env)

    def _final_rows(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        return (self.ep_start[rows, cols] + self.ep_length[rows, cols] - 1) % self.buffer_size

    def _available_labels(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        held = self._grasp_success[self._final_rows(rows, cols), cols]  # the episode's grasp held something
        return self.scheme.available(held, has_goal=True, has_other=len(self._goals) >= 2)

    def _labeled_samples(self, rows: np.ndarray, cols: np.ndarray, labels: np.ndarray,
                         env: VecNormalize | None) -> LabeledSamples:
        commanded = self._obs_slots["desired_goal"][rows, cols].astype(np.int64)
        goal = commanded.copy()
        posthoc = labels == Label.POSTHOC
        goal[posthoc] = self._next_slots["achieved_goal"][self._final_rows(rows, cols)[posthoc], cols[posthoc]]
        aux = labels == Label.AUXILIARY
        if aux.any():
            goal[aux] = self._goals.draw_other(self.rng, commanded[aux])
        rewards, similarity = self._rewards(rows, cols, labels, goal)

        obs = {key: self.stores[key][slots[rows, cols]] for key, slots in self._obs_slots.items()}
        next_obs = {key: self.stores[key][slots[rows, cols]] for key, slots in self._next_slots.items()}
        next_goal = np.where(labels == Label.COMMANDED, self._next_slots["desired_goal"][rows, cols], goal)
        obs["desired_goal"] = self.stores["desired_goal"][goal]
        next_obs["desired_goal"] = self.stores["desired_goal"][next_goal]
        samples = self._to_samples(rows, cols, obs, next_obs, rewards, env)
        return LabeledSamples(samples, labels, rows, cols, similarity)

    def _rewards(self, rows: np.ndarray, cols: np.ndarray, labels: np.ndarray,
                 goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The rewards of the sampled tuples (:meth:`LabelScheme.rewards`) and the cosines that scored them."""
        held = self._grasp_success[rows, cols]  # this step is the grasp, and it held something
        score = np.full(len(rows), np.nan, np.float32)
        similarity = np.full(len(rows), np.nan, np.float32)
        commanded = held & (labels == Label.COMMANDED) & self.scheme.es
        aux = held & (labels == Label.AUXILIARY) & (self.scheme.aux == "es")
        if self.oracle:
            score[commanded] = self._is_success[rows[commanded], cols[commanded]]
            lifted = self._held_objects[rows[aux], cols[aux]]  # [M, MAX_HELD]
            goal_object = self._slot_object[goal[aux]]
            score[aux] = ((lifted >= 0) & (lifted == goal_object[:, None])).any(axis=1)
        else:
            scored = commanded | aux
            if scored.any():
                outcome = self._next_slots["achieved_goal"][rows[scored], cols[scored]].astype(np.int64)
                similarity[scored] = self._cosine(goal[scored], outcome)
                score[scored] = similarity_reward(similarity[scored], self.threshold)
        return self.scheme.rewards(labels, held, score), similarity

    def _cosine(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Cosine similarity of goal-store slots ``a`` and ``b``, embedding each distinct image once."""
        if self.model is None:  # excluded by _check_schemes; kept for a clear message
            raise RuntimeError("embedding similarity needs a model")
        need = np.unique(np.concatenate([a, b]))
        missing = need[~self._has_unit[need]]
        if missing.size:
            z = embed_unit(self.model, self.stores["desired_goal"][missing], self.goal_layout, self.embed_batch_size)
            if self._unit is None:
                self._unit = np.zeros((len(self._has_unit), z.shape[1]), np.float32)
            self._unit[missing] = z
            self._has_unit[missing] = True
        assert self._unit is not None  # noqa: S101 - set above on first use
        return np.sum(self._unit[a] * self._unit[b], axis=1)

    def _to_samples(self, rows: np.ndarray, cols: np.ndarray, obs: dict[str, np.ndarray],
                    next_obs: dict[str, np.ndarray], rewards: np.ndarray,
                    env: VecNormalize | None) -> DictReplayBufferSamples:
        obs_ = self._normalize_obs(obs, env)
        next_obs_ = self._normalize_obs(next_obs, env)
        assert isinstance(obs_, dict) and isinstance(next_obs_, dict)  # noqa: S101 - Dict spaces give dicts
        return DictReplayBufferSamples(
            observations={key: self.to_torch(value) for key, value in obs_.items()},
            actions=self.to_torch(self.actions[rows, cols]),
            next_observations={key: self.to_torch(value) for key, value in next_obs_.items()},
            # Time-limit ends are not terminal: the value bootstraps through them.
            dones=self.to_torch(self.dones[rows, cols] * (1 - self.timeouts[rows, cols])).reshape(-1, 1),
            rewards=self.to_torch(self._normalize_reward(rewards.reshape(-1, 1), env)),
        )

    # -- SB3's HER entry points, kept meaningful -------------------------------------------------------------
    def _get_real_samples(self, batch_indices: np.ndarray, env_indices: np.ndarray,
                          env: VecNormalize | None = None) -> DictReplayBufferSamples:
        """The stored transitions as they happened: commanded goals and the env's own rewards."""
        obs = {key: self.stores[key][slots[batch_indices, env_indices]] for key, slots in self._obs_slots.items()}
        next_obs = {key: self.stores[key][slots[batch_indices, env_indices]]
                    for key, slots in self._next_slots.items()}
        rewards = self.rewards[batch_indices, env_indices]
        return self._to_samples(batch_indices, env_indices, obs, next_obs, rewards, env)

    def _sample_goals(self, batch_indices: np.ndarray, env_indices: np.ndarray) -> np.ndarray:
        raise NotImplementedError("GoalRelabelingReplayBuffer draws its goals in sample(), by scheme")

    # -- maintenance -----------------------------------------------------------------------------------------
    def clear_embedding_cache(self) -> None:
        """Forget the stored embeddings (call it after the model's weights changed)."""
        self._has_unit[:] = False

    def nbytes(self) -> int:
        """Bytes this buffer holds (arrays, image stores and bookkeeping; not the model)."""
        return replay_buffer_nbytes(self)


def replay_buffer_nbytes(buffer: object) -> int:
    """The memory an SB3 replay buffer holds in its numpy arrays, image stores and info dicts.

    It counts every array attribute (and the arrays of dict attributes, as ``observations``), each distinct
    :class:`ImageStore` once, and the dicts an object array holds (``HerReplayBuffer.infos``); not the env or a
    model. Works for SB3's stock buffers and for :class:`GoalRelabelingReplayBuffer`.
    """
    total = 0
    seen: set[int] = set()

    def count(value: object) -> int:
        if id(value) in seen:
            return 0
        seen.add(id(value))
        if isinstance(value, np.ndarray):
            n = value.nbytes
            if value.dtype == object:
                n += sum(sys.getsizeof(item) for item in value.reshape(-1))
            return int(n)
        if isinstance(value, ImageStore | _GoalSet):
            return value.nbytes()
        if isinstance(value, dict):
            return sum(count(v) for v in value.values())
        return 0

    for value in vars(buffer).values():
        total += count(value)
    return total


__all__ = ["AUX_REWARDS", "SCHEMES", "GoalRelabelingReplayBuffer", "Label", "LabelScheme", "LabeledSamples",
           "replay_buffer_nbytes"]
