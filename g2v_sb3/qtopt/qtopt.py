"""QT-Opt (Kalashnikov et al. 2018) as a Stable-Baselines3 off-policy algorithm, goal-conditioned as in Grasp2Vec.

Example:
    >>> import gymnasium as gym
    >>> import g2v_envs  # noqa: F401  (registers the ids)
    >>> from g2v_sb3.qtopt import QTOpt
    >>> env = gym.make("g2v/KukaBinGrasp-v0", control="pose")
    >>> model = QTOpt("CnnPolicy", env, buffer_size=5_000, seed=0)
    >>> model.learn(2_000)  # doctest: +SKIP
"""

from __future__ import annotations

from typing import Any, ClassVar, TypeVar

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import LinearSchedule, polyak_update
from torch.nn import functional as F  # noqa: N812 - the usual torch alias

from g2v_sb3.qtopt.policies import QTOptPolicy

SelfQTOpt = TypeVar("SelfQTOpt", bound="QTOpt")


class QTOpt(OffPolicyAlgorithm):
    """Q-learning with cross-entropy-method action selection over a Box action space, and clipped double-Q.

    Two online critics Q1, Q2 regress onto ``r + gamma * (1 - done) * min(Q1', Q2')(s', a')`` with
    ``a' = CEM argmax_a Q1'(s', a)`` over the first *target* critic (QT-Opt's target policy); the targets follow the
    online critics by Polyak averaging (``tau``) every ``target_update_interval`` gradient steps (``tau=1`` makes it
    a periodic copy). With the default sigmoid Q the loss is QT-Opt's cross-entropy against targets in [0, 1].
    Collection is epsilon-greedy: with probability ``exploration_rate`` (decayed linearly) a uniform random
    action, else the CEM's best action under Q1 (64 samples, 6 elites, 2 iterations by default); all of it seeded.

    Observations: a scene image (``"CnnPolicy"``: indiscriminate grasping), or a Dict with a scene image and a
    goal (``"MultiInputPolicy"``; works with SB3's ``HerReplayBuffer`` and its subclasses), or a Dict with a scene
    image and the gripper's state (``"MultiInputPolicy"``; the envs' ``gripper_state=True``, with or without a
    goal: the critics read the ``"gripper"`` vector beside the image). Replay buffers are
    sized explicitly: 64 px transitions are ~25 KB (Box) to ~74 KB (three-image Dict) each.

    Args:
        policy: ``"CnnPolicy"``, ``"MultiInputPolicy"`` (both :class:`QTOptPolicy`) or a subclass.
        env: the env (or its id).
        learning_rate: Adam's learning rate, or a schedule.
        buffer_size: replay capacity (transitions).
        learning_starts: uniform-random steps before learning.
        batch_size: minibatch size.
        tau: Polyak coefficient of the target update (1 = copy).
        gamma: discount (QT-Opt's 0.9).
        train_freq: collect this many steps (or ``(n, "episode")``) between trainings.
        gradient_steps: gradient steps per training (-1: as many as steps collected).
        replay_buffer_class: e.g. ``HerReplayBuffer`` or ``g2v_sb3.GoalRelabelingReplayBuffer``; None picks
            SB3's default for the observation space.
        replay_buffer_kwargs: its keyword arguments.
        optimize_memory_usage: SB3's memory-saving buffer variant (Box observations only).
        target_update_interval: gradient steps between target updates.
        exploration_fraction: fraction of the run over which epsilon decays.
        exploration_initial_eps: epsilon at the start.
        exploration_final_eps: epsilon at the end of the decay.
        max_grad_norm: gradient-norm clip.
        image_shift: train on scene images shifted by up to this many pixels each way (each image of a batch its
            own shift, ``s`` and ``s'`` independently; the border repeated: DrQ's random shift, QT-Opt's random
            crops). 0: no augmentation. Acting never shifts. Goal images are left as they are. With a frozen
            ``scene_encoder`` the shifted images are new to it: a ``CachedEncoder`` then computes every batch.
        stats_window_size: episodes averaged in the rollout logs.
        tensorboard_log: tensorboard folder, or None.
        policy_kwargs: :class:`QTOptPolicy` keyword arguments (``goal_conditioning``, ``embedder``, CEM
            settings, ``q_activation``, widths).
        verbose: 0, 1 or 2.
        seed: seeds the networks' initialisation, the warm-up action sampling, the exploration generator and the
            CEM's torch generator.
        device: ``"cpu"``, ``"cuda"`` or ``"auto"``.
        _init_setup_model: build the networks now (SB3's loading passes False).
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "CnnPolicy": QTOptPolicy,
        "MultiInputPolicy": QTOptPolicy,
    }
    policy: QTOptPolicy
    exploration_schedule: Schedule

    def __init__(
        self,
        policy: str | type[QTOptPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 3e-4,
        buffer_size: int = 50_000,
        learning_starts: int = 500,
        batch_size: int = 32,
        tau: float = 0.005,
        gamma: float = 0.9,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = False,
        target_update_interval: int = 1,
        exploration_fraction: float = 0.3,
        exploration_initial_eps: float = 1.0,
        exploration_final_eps: float = 0.1,
        max_grad_norm: float = 10.0,
        image_shift: int = 0,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: torch.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        _check_settings(buffer_size=buffer_size, batch_size=batch_size, tau=tau, gamma=gamma,
                        target_update_interval=target_update_interval, exploration_fraction=exploration_fraction,
                        exploration_initial_eps=exploration_initial_eps, exploration_final_eps=exploration_final_eps)
        super().__init__(
            policy, env, learning_rate, buffer_size, learning_starts, batch_size, tau, gamma, train_freq,
            gradient_steps, action_noise=None, replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs, optimize_memory_usage=optimize_memory_usage,
            policy_kwargs=policy_kwargs, stats_window_size=stats_window_size, tensorboard_log=tensorboard_log,
            verbose=verbose, device=device, seed=seed, sde_support=False, supported_action_spaces=(spaces.Box,),
            support_multi_env=True,
        )
        self.target_update_interval = target_update_interval
        self.exploration_fraction = exploration_fraction
        self.exploration_initial_eps = exploration_initial_eps
        self.exploration_final_eps = exploration_final_eps
        self.max_grad_norm = max_grad_norm
        if isinstance(image_shift, bool) or not isinstance(image_shift, int | np.integer) or image_shift < 0:
            raise ValueError(f"image_shift={image_shift!r}: expected an integer number of pixels >= 0")
        self.image_shift = int(image_shift)
        self.exploration_rate = exploration_initial_eps
        self._explore_rng: np.random.Generator | None = None
        self._shift_gen: torch.Generator | None = None
        if _init_setup_model:
            self._setup_model()

    @classmethod
    def pretrained(cls, name: str = "bin-continuous", env: GymEnv | None = None,
                   device: torch.device | str = "cpu") -> QTOpt:
        """A QT-Opt policy shipped in the package (:mod:`g2v_sb3.qtopt.shipped`), loaded as SB3 loads a model.

        Example:
            >>> model = QTOpt.pretrained("bin-continuous")  # doctest: +SKIP
            >>> env = QTOpt.pretrained_env("bin-continuous")  # doctest: +SKIP
            >>> obs, _ = env.reset(seed=0)  # doctest: +SKIP
            >>> action, _ = model.predict(obs, deterministic=True)  # doctest: +SKIP

        Args:
            name: ``"bin-continuous"`` (indiscriminate grasping, ``g2v/KukaBinGrasp-v0``, ``control="continuous"``,
                32 px scenes).
            env: the env to attach (to go on training); None for acting through ``predict`` alone.
            device: where the critics go.

        Raises:
            ValueError: an unknown name, or an env whose spaces differ from the policy's (naming both).
        """
        from g2v_sb3.qtopt.shipped import shipped

        record = shipped(name)
        model = cls.load(record.path, env=None, device=device)
        if env is not None:
            try:
                model.set_env(env)  # SB3 transposes channel-last images, then checks the spaces
            except ValueError as e:
                space = getattr(env, "observation_space", None)
                raise ValueError(f"env observation space {space}: the {name!r} policy reads "
                                 f"{model.observation_space} (make the env with QTOpt.pretrained_env({name!r}))"
                                 ) from e
        return model

    @staticmethod
    def pretrained_env(name: str = "bin-continuous", **overrides: Any) -> Any:
        """``gym.make`` of the env the shipped policy ``name`` acts in (its id and keywords; ``overrides`` replace
        or add keywords, e.g. ``object_split="test"``).
        """
        import gymnasium as gym

        from g2v_sb3.qtopt.shipped import shipped

        record = shipped(name)  # "g2v_envs:<id>": gymnasium imports the env package, which registers the ids
        return gym.make(f"g2v_envs:{record.env_id}", **{**record.env_kwargs, **overrides})

    def _setup_model(self) -> None:
        super()._setup_model()
        self.exploration_schedule = LinearSchedule(
            self.exploration_initial_eps, self.exploration_final_eps, self.exploration_fraction,
        )
        self._seed_generators(self.seed)

    def _seed_generators(self, seed: int | None) -> None:
        # Exploration draws from its own numpy generator and the CEM from its own torch generator, both derived
        # from the algorithm's seed (or from OS entropy when there is none), never from the global generators.
        sequence = np.random.SeedSequence(seed)
        explore, cem, shift = sequence.spawn(3)
        self._explore_rng = np.random.default_rng(explore)
        self._shift_gen = torch.Generator().manual_seed(int(shift.generate_state(1)[0]))
        if getattr(self, "policy", None) is not None:
            self.policy.set_cem_seed(int(cem.generate_state(1)[0]))

    def set_random_seed(self, seed: int | None = None) -> None:
        """Seed SB3's generators (torch, the action space) and QT-Opt's exploration and CEM generators."""
        super().set_random_seed(seed)
        if seed is not None:
            self._seed_generators(seed)

    def _on_step(self) -> None:
        self.exploration_rate = self.exploration_schedule(self._current_progress_remaining)
        self.logger.record("rollout/exploration_rate", self.exploration_rate)

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """Epsilon-greedy actions (greedy = CEM under Q1) in the env's action space.

        Args:
            observation: one observation or a batch (a VecEnv's).
            state: unused (no recurrent state).
            episode_start: unused.
            deterministic: greedy actions, no exploration, and the same action for the same observation (the
                CEM's samples drawn afresh from the policy's ``cem_seed``; otherwise every call draws new ones).

        Returns:
            The actions and ``state``.
        """
        if deterministic or self.exploration_rate <= 0.0:
            return self.policy.predict(observation, state, episode_start, deterministic=deterministic)
        assert self._explore_rng is not None and isinstance(self.action_space, spaces.Box)  # noqa: S101
        vectorized = self.policy.is_vectorized_observation(observation)
        n = (next(iter(observation.values())) if isinstance(observation, dict) else observation).shape[0] \
            if vectorized else 1
        explore = self._explore_rng.random(n) < self.exploration_rate
        random_actions = self._random_actions(observation, n)
        if explore.all():
            actions = random_actions
        else:
            # Exploring: the greedy actions come from the stochastic CEM (a new draw of samples every call).
            greedy, state = self.policy.predict(observation, state, episode_start, deterministic=False)
            actions = np.where(explore[:, None], random_actions, greedy.reshape(n, -1))
        return (actions if vectorized else actions[0]), state

    def _random_actions(self, observation: np.ndarray | dict[str, np.ndarray], n: int) -> np.ndarray:
        """``n`` exploratory actions: uniform over the action box, or, with the policy's ``proposals_key``, a
        uniformly drawn proposal of each observation's.
        """
        assert self._explore_rng is not None and isinstance(self.action_space, spaces.Box)  # noqa: S101
        key = self.policy.proposals_key
        if key is not None and isinstance(observation, dict):
            proposals = np.asarray(observation[key]).reshape(n, -1, *self.action_space.shape)
            pick = self._explore_rng.integers(proposals.shape[1], size=n)
            return proposals[np.arange(n), pick].astype(self.action_space.dtype)
        low, high = self.action_space.low, self.action_space.high
        return self._explore_rng.uniform(low, high, size=(n, *low.shape)).astype(self.action_space.dtype)

    def _sample_action(self, learning_starts: int, action_noise: Any = None,
                       n_envs: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """SB3's warm-up and exploration; with ``proposals_key`` the warm-up's random actions are proposals too."""
        if self.num_timesteps >= learning_starts or self.policy.proposals_key is None:
            return super()._sample_action(learning_starts, action_noise, n_envs)
        assert self._last_obs is not None  # noqa: S101 - set by SB3 before collecting
        unscaled = self._random_actions(self._last_obs, n_envs)
        scaled = self.policy.scale_action(unscaled)
        return self.policy.unscale_action(scaled), scaled

    def train(self, gradient_steps: int, batch_size: int = 32) -> None:
        """Do ``gradient_steps`` critic updates on replay minibatches, updating the targets as configured."""
        assert self.replay_buffer is not None  # noqa: S101 - built in _setup_model
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        policy = self.policy
        losses, q_means, target_means = [], [], []
        for _ in range(gradient_steps):
            data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
            if self.image_shift:
                data = self._shifted(data)
            discounts = data.discounts if data.discounts is not None else self.gamma
            with torch.no_grad():
                targets = policy.target_q(data.next_observations, data.rewards, data.dones, discounts)[:, 0]
            out1, out2 = policy.critic_outputs(data.observations, data.actions)
            if policy.q_activation == "sigmoid":
                loss = F.binary_cross_entropy_with_logits(out1, targets) + F.binary_cross_entropy_with_logits(
                    out2, targets)
            else:
                loss = F.smooth_l1_loss(out1, targets) + F.smooth_l1_loss(out2, targets)
            policy.optimizer.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_([*policy.q_net1.parameters(), *policy.q_net2.parameters()],
                                           self.max_grad_norm)
            policy.optimizer.step()
            self._n_updates += 1
            if self._n_updates % self.target_update_interval == 0:
                polyak_update(policy.q_net1.parameters(), policy.q_net1_target.parameters(), self.tau)
                polyak_update(policy.q_net2.parameters(), policy.q_net2_target.parameters(), self.tau)
            losses.append(loss.item())
            q_means.append(policy.activation(out1).mean().item())
            target_means.append(targets.mean().item())
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/loss", float(np.mean(losses)))
        self.logger.record("train/q_mean", float(np.mean(q_means)))
        self.logger.record("train/target_mean", float(np.mean(target_means)))

    def learn(
        self: SelfQTOpt,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "QTOpt",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfQTOpt:
        """Collect and train for ``total_timesteps`` env steps (see SB3's ``OffPolicyAlgorithm.learn``)."""
        return super().learn(total_timesteps=total_timesteps, callback=callback, log_interval=log_interval,
                             tb_log_name=tb_log_name, reset_num_timesteps=reset_num_timesteps,
                             progress_bar=progress_bar)

    def _shifted(self, data: Any) -> Any:
        """The batch with its scene images (``observations`` and ``next_observations``) randomly shifted."""
        key, gen = self.policy.scene_key, self._shift_gen
        assert gen is not None  # noqa: S101 - _setup_model seeds it (after a load too)

        def shift(obs: Any) -> Any:
            if isinstance(obs, dict):
                return {**obs, key: random_shift(obs[key], self.image_shift, gen)}
            return random_shift(obs, self.image_shift, gen)

        return data._replace(observations=shift(data.observations), next_observations=shift(data.next_observations))

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_shift_gen"]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "policy.optimizer"], []


def random_shift(images: torch.Tensor, pad: int, generator: torch.Generator) -> torch.Tensor:
    """Each ``[B, C, H, W]`` image moved by its own integer offset in ``[-pad, pad]`` on both axes, the border
    pixels repeated into the space it leaves (DrQ's augmentation).

    >>> x = torch.arange(9.0).reshape(1, 1, 3, 3)
    >>> random_shift(x, 0, torch.Generator()).equal(x)
    True
    """
    if pad == 0:
        return images
    b, _, h, w = images.shape
    padded = F.pad(images.float(), (pad, pad, pad, pad), mode="replicate")
    offsets = torch.randint(0, 2 * pad + 1, (b, 2), generator=generator)
    rows = (offsets[:, 0:1] + torch.arange(h)[None]).to(images.device)  # [B, H]
    cols = (offsets[:, 1:2] + torch.arange(w)[None]).to(images.device)  # [B, W]
    idx = torch.arange(b, device=images.device)[:, None, None]
    out = padded.permute(0, 2, 3, 1)[idx, rows[:, :, None], cols[:, None, :]]  # [B, H, W, C]
    return out.permute(0, 3, 1, 2).to(images.dtype)


def _check_settings(**values: float) -> None:
    """Raise a ValueError naming the first setting out of its range."""
    ranges = {
        "buffer_size": (1, None), "batch_size": (1, None), "tau": (0.0, 1.0), "gamma": (0.0, 1.0),
        "target_update_interval": (1, None), "exploration_fraction": (0.0, 1.0),
        "exploration_initial_eps": (0.0, 1.0), "exploration_final_eps": (0.0, 1.0),
    }
    for name, value in values.items():
        low, high = ranges[name]
        if not np.isfinite(value) or value < low or (high is not None and value > high):
            bound = f"in [{low}, {high}]" if high is not None else f">= {low}"
            raise ValueError(f"{name}={value!r}: expected a value {bound}")
    if values["tau"] == 0.0:
        raise ValueError("tau=0.0: expected a value in (0, 1]; the target networks would never move")
