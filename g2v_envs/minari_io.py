"""Minari datasets of grasping episodes: the collector's grasps recorded as offline-RL data, losslessly.

Minari (``pip install "grasp2vec-gym[minari]"``) stores episodes of a registered env: observations (one more than
the actions: the reset's first), actions, rewards, terminations, truncations and per-step infos, with the env's
spec so that ``dataset.recover_environment()`` makes the env again. Two exports write such datasets:

- :func:`record_collection` (here): the collector's protocol (:func:`g2v_envs.protocol.collect_bin`) run on the
  bins of a :class:`~g2v_envs.protocol.CollectConfig`, every episode recorded, failed grasps included. The seed
  contract makes these exactly the grasps ``g2v-collect`` makes for that configuration: the successful steps'
  infos hold the triplets of its shards, byte for byte (:func:`triplets_from_episode` rebuilds them).
- ``g2v_sb3.instance.datasets.export_run``: the grasps of an Algorithm 1 run (the Table 2 loop).

Images are stored as raw uint8 arrays (``jpeg_encoding=False``; Minari's default JPEG is lossy), in HDF5. No jax is
needed: the episodes are handed to Minari whole (``minari[create]``, which pulls jax, is only for Minari's own
``DataCollector``).

Infos of :func:`record_collection` (one entry per observation: the reset's, then each step's). The images and
``pregrasp_mask`` are zeros (-1 for the mask) where ``is_grasp_attempt`` is false:

=====================  ============================  ======================================================
key                    shape, dtype                  meaning
=====================  ============================  ======================================================
``grasp_success``      bool                          the gripper holds something after the step
``is_grasp_attempt``   bool                          the step ended with a grasp
``grasped_object``     int64                         the object held (-1: none); simulation truth
``held_objects``       ``(n_objects,)`` int64        every object that rose with the gripper, -1 padded
``object_ids``         ``(n_objects,)`` int64        the bin's objects at the episode's start, -1 padded
``pregrasp_scene``     ``(H, W, 3)`` uint8           arm-free scene before the grasp
``postgrasp_scene``    ``(H, W, 3)`` uint8           arm-free scene after the grasped object left it
``outcome_image``      ``(Ho, Wo, 3)`` uint8         the gripper presenting what it holds
``pregrasp_mask``      ``(H, W)`` int16              object id per pixel of ``pregrasp_scene``
``bin``, ``grasp``     int64                         the bin's index and the attempt's index in it
=====================  ============================  ======================================================

Example (two lines for a user with a dataset)::

    import minari
    dataset = minari.load_dataset("g2v/KukaBinGrasp/scripted-train-v0")
"""

from __future__ import annotations

import os
import shutil
import warnings
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from g2v_envs import __version__
from g2v_envs.policies import resolve_policy
from g2v_envs.protocol import ENV_ID, CollectConfig, bin_seed, collect_bin
from g2v_envs.shards import Triplet, pad_ids

#: The default id of :func:`record_collection`'s dataset.
DEFAULT_COLLECTION_ID = "g2v/KukaBinGrasp/scripted-train-v0"
#: Requirements recorded in every dataset (``recover_environment`` checks them).
REQUIREMENTS = (f"grasp2vec-gym=={__version__}", "pybullet==3.2.7")


def import_minari() -> Any:
    """The ``minari`` module, or an ImportError that says how to install it."""
    try:
        import minari
    except ImportError as e:
        raise ImportError('Minari export needs minari: pip install "grasp2vec-gym[minari]" (minari[hdf5]; jax is '
                          "not needed)") from e
    return minari


def check_dataset_id(dataset_id: object) -> str:
    """``dataset_id`` if Minari can name a dataset so (``(namespace/)(env_name/)name-vN``), checked before any
    episode is collected (Minari itself checks it only as it writes the first episodes).

    Raises:
        ValueError: a malformed id, named.
    """
    import_minari()
    from minari.dataset.minari_dataset import parse_dataset_id

    try:
        if not isinstance(dataset_id, str):
            raise TypeError
        parse_dataset_id(dataset_id)
    except (TypeError, ValueError):
        raise ValueError(f"dataset_id={dataset_id!r}: expected a Minari id (namespace/)(env_name/)name-vN, e.g. "
                         f"{DEFAULT_COLLECTION_ID!r}") from None
    return dataset_id


# -- writing ---------------------------------------------------------------------------------------------------
def _stack(values: Sequence[Any]) -> Any:
    """A list of per-step values (arrays or dicts of arrays) as arrays stacked along a leading axis."""
    if isinstance(values[0], dict):
        return {k: _stack([v[k] for v in values]) for k in values[0]}
    return np.stack([np.asarray(v) for v in values])


class EpisodeRecord:
    """One episode being recorded: the reset's observation and info, then each step's."""

    def __init__(self, observation: Any, info: dict[str, Any], seed: int | None = None) -> None:
        self.seed = seed
        self.observations = [observation]
        self.infos = [info]
        self.actions: list[Any] = []
        self.rewards: list[float] = []
        self.terminations: list[bool] = []
        self.truncations: list[bool] = []

    def step(self, action: Any, observation: Any, reward: float, terminated: bool, truncated: bool,
             info: dict[str, Any]) -> None:
        """Record one step."""
        self.actions.append(np.asarray(action))
        self.observations.append(observation)
        self.rewards.append(float(reward))
        self.terminations.append(bool(terminated))
        self.truncations.append(bool(truncated))
        self.infos.append(info)

    def buffer(self) -> Any:
        """The episode as a Minari ``EpisodeBuffer``."""
        if not self.actions:
            raise ValueError("an episode with no step cannot be stored (Minari needs one action at least)")
        from minari.data_collector import EpisodeBuffer

        return EpisodeBuffer(
            seed=self.seed, observations=_stack(self.observations), actions=_stack(self.actions),
            rewards=list(self.rewards), terminations=list(self.terminations), truncations=list(self.truncations),
            infos=_stack(self.infos))


class DatasetWriter:
    """Writes episodes to a new Minari dataset, ``flush_every`` at a time (a crash keeps what was flushed).

    Args:
        dataset_id: Minari id, ``(namespace/)(env_name/)name-vN``.
        env: the env whose spec and spaces the dataset records.
        overwrite: replace a dataset of that id; False: refuse it.
        algorithm_name, description: the dataset's metadata.
        flush_every: episodes held in memory before they are written.
    """

    def __init__(self, dataset_id: str, env: gym.Env, *, overwrite: bool = False, algorithm_name: str = "",
                 description: str = "", flush_every: int = 100) -> None:
        self.minari = import_minari()
        check_dataset_id(dataset_id)
        if flush_every < 1:
            raise ValueError(f"flush_every={flush_every}: expected an integer >= 1")
        from minari.storage import get_dataset_path

        path = get_dataset_path(dataset_id)
        if path.exists():
            if not overwrite:
                raise FileExistsError(f"dataset_id={dataset_id!r}: a Minari dataset of that id exists ({path}); "
                                      "pass overwrite=True (--overwrite) or choose another id")
            shutil.rmtree(path)
        self.dataset_id, self.env, self.flush_every = dataset_id, env, flush_every
        self.algorithm_name, self.description = algorithm_name, description
        self.pending: list[EpisodeRecord] = []
        self.dataset: Any = None
        self.n_episodes = 0

    def add(self, episode: EpisodeRecord) -> None:
        """Queue one finished episode (written at the next flush)."""
        self.pending.append(episode)
        if len(self.pending) >= self.flush_every:
            self.flush()

    def flush(self) -> None:
        """Write the queued episodes."""
        if not self.pending:
            return
        buffers = [e.buffer() for e in self.pending]
        if self.dataset is None:
            with warnings.catch_warnings():
                # Minari's advice on metadata this project has no value for (a permalink, an email, an eval env
                # other than the env itself): not for the user's terminal.
                for what in ("code_permalink", "author_email", "eval_env"):
                    warnings.filterwarnings("ignore", message=f"`{what}` is set to None", category=UserWarning)
                self.dataset = self.minari.create_dataset_from_buffers(
                    self.dataset_id, buffers, env=self.env, algorithm_name=self.algorithm_name,
                    author="grasp2vec-gym", description=self.description,
                    data_format="hdf5", requirements=list(REQUIREMENTS), jpeg_encoding=False)
        else:
            self.dataset.update_dataset_from_buffer(buffers)
        self.n_episodes += len(self.pending)
        self.pending = []

    def close(self) -> Any:
        """Flush and return the ``MinariDataset``."""
        self.flush()
        if self.dataset is None:
            raise ValueError(f"dataset {self.dataset_id!r}: no episode was recorded")
        return self.dataset


# -- the collector's grasps -----------------------------------------------------------------------------------
class _Recorder(gym.Wrapper):
    """Records every episode of the env it wraps, with the infos of the module's table."""

    def __init__(self, env: gym.Env, n_objects: int, sink: Callable[[EpisodeRecord], None]) -> None:
        super().__init__(env)
        base: Any = env.unwrapped
        self.n_objects, self.sink = n_objects, sink
        size, outcome = base.image_size, base.outcome_size
        self.blank = {"pregrasp_scene": np.zeros((size, size, 3), np.uint8),
                      "postgrasp_scene": np.zeros((size, size, 3), np.uint8),
                      "outcome_image": np.zeros((outcome, outcome, 3), np.uint8),
                      "pregrasp_mask": np.full((size, size), -1, np.int16)}
        self.episode: EpisodeRecord | None = None
        self.bin = self.grasp = -1
        self.objects = np.full(n_objects, -1, np.int64)

    def _info(self, info: dict[str, Any]) -> dict[str, Any]:
        out = {"grasp_success": bool(info["grasp_success"]), "is_grasp_attempt": bool(info["is_grasp_attempt"]),
               "grasped_object": np.int64(info["grasped_object"]),
               "held_objects": pad_ids(info["held_objects"], self.n_objects), "object_ids": self.objects,
               "bin": np.int64(self.bin), "grasp": np.int64(self.grasp)}
        for key, blank in self.blank.items():
            out[key] = np.array(info[key], dtype=blank.dtype) if info["is_grasp_attempt"] else blank
        return out

    def start(self, bin_index: int) -> None:
        """The next reset starts bin ``bin_index``."""
        self.bin, self.grasp = bin_index, -1

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        obs, info = self.env.reset(seed=seed, options=options)
        self.grasp += 1
        self.objects = pad_ids(info["object_ids"], self.n_objects)
        self.episode = EpisodeRecord(obs, self._info(info), seed)
        return obs, info

    def step(self, action: Any) -> Any:
        obs, reward, terminated, truncated, info = self.env.step(action)
        assert self.episode is not None, "step before reset"
        self.episode.step(action, obs, float(reward), terminated, truncated, self._info(info))
        if terminated or truncated:
            self.sink(self.episode)
            self.episode = None
        return obs, reward, terminated, truncated, info


def record_collection(
    config: CollectConfig, n_bins: int, dataset_id: str = DEFAULT_COLLECTION_ID, *, worker: int = 0,
    overwrite: bool = False, progress: Callable[[int, int], None] | None = None,
) -> Any:
    """Record worker ``worker``'s first ``n_bins`` bins of a collection as a Minari dataset, one episode per grasp.

    The bins are those ``g2v-collect`` runs for ``config`` (the same seeds, env and policy), so the successful
    steps hold the triplets of its shard: :func:`triplets_from_episode` gives them back. Unlike the shards, the
    dataset also holds every failed grasp, the actions and the rewards.

    Args:
        config: the collection (``n_grasps`` is not used: ``n_bins`` sets the size).
        n_bins: bins to record.
        dataset_id: the Minari id of the new dataset.
        worker: whose bins (part of the seed contract).
        overwrite: replace a dataset of that id.
        progress: called with ``(bins done, n_bins)`` after each bin.

    Returns:
        The ``MinariDataset``.
    """
    if isinstance(n_bins, bool) or not isinstance(n_bins, (int, np.integer)) or n_bins < 1:
        raise ValueError(f"n_bins={n_bins!r}: expected an integer >= 1")
    if not 0 <= worker < config.n_workers:
        raise ValueError(f"worker={worker}: expected an index in [0, {config.n_workers})")
    check_dataset_id(dataset_id)  # before the first bin, not after the last
    env = gym.make(ENV_ID, **config.env_kwargs())
    description = (f"g2v-collect's protocol, every grasp recorded: {n_bins} bins of worker {worker} of the "
                   f"collection {config.shard_config(worker)}; infos as in g2v_envs.minari_io")
    writer = DatasetWriter(dataset_id, env, overwrite=overwrite, algorithm_name=f"g2v-collect ({config.policy})",
                           description=description)
    try:
        recorder = _Recorder(env, config.n_objects, writer.add)
        policy = resolve_policy(config.policy)(recorder)
        for b in range(int(n_bins)):
            recorder.start(b)
            for _ in collect_bin(recorder, policy, bin_seed(config.seed, worker, b), config.grasps_per_bin, b):
                pass
            if progress is not None:
                progress(b + 1, int(n_bins))
        return writer.close()
    finally:
        env.close()


def triplets_from_episode(episode: Any, object_split: str) -> Iterator[Triplet]:
    """The triplets (successful grasps) of one episode of a :func:`record_collection` dataset, as the shards hold
    them; ``object_split`` is the collection's.
    """
    infos = episode.infos
    for t in np.flatnonzero(np.asarray(infos["grasp_success"])[1:]) + 1:
        held = np.asarray(infos["held_objects"][t])
        yield Triplet(np.asarray(infos["pregrasp_scene"][t]), np.asarray(infos["postgrasp_scene"][t]),
                      np.asarray(infos["outcome_image"][t]), np.asarray(infos["pregrasp_mask"][t]),
                      int(infos["grasped_object"][t]), object_split, int(infos["bin"][t]), int(infos["grasp"][t]),
                      np.asarray(infos["object_ids"][t]), held)


def datasets_root() -> str:
    """Where Minari keeps its datasets (``MINARI_DATASETS_PATH``, else ``~/.minari/datasets``)."""
    return os.environ.get("MINARI_DATASETS_PATH", os.path.join(os.path.expanduser("~"), ".minari", "datasets"))
