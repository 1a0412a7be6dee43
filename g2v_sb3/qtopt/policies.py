"""The QT-Opt policy: two critics, their target networks, and action selection by the cross-entropy method."""

from __future__ import annotations

import copy
from typing import Any, NamedTuple

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.preprocessing import is_image_space, preprocess_obs
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

from g2v_sb3.protocols import OutcomeEmbedder
from g2v_sb3.qtopt.cem import CEMResult, cem_maximize, check_cem_settings
from g2v_sb3.qtopt.networks import QNetwork

GOAL_CONDITIONING = ("image", "embedding")
Q_ACTIVATIONS = ("sigmoid", "none")


class SplitObs(NamedTuple):
    """An observation batch as the critics take it.

    Attributes:
        scene: ``[B, C, H, W]`` float scene images in [0, 1], or the frozen scene encoder's ``[B, D, h, w]``
            feature maps of them.
        goal: ``[B, C, H, W]`` goal images (``"image"``), ``[B, D]`` frozen embeddings (``"embedding"``), or
            None (no goal).
        proposals: ``[B, K, d]`` candidate actions, scaled to [-1, 1], that the greedy action is chosen among
            (``proposals_key``), or None (the CEM over the whole box).
        state: ``[B, k]`` low-dimensional state (the env's ``"gripper"``: height and closed, ``state_key``), or
            None.
    """

    scene: torch.Tensor
    goal: torch.Tensor | None
    proposals: torch.Tensor | None = None
    state: torch.Tensor | None = None

    def rows(self, idx: torch.Tensor) -> SplitObs:
        """The batch's rows ``idx``."""
        return SplitObs(*(None if t is None else t[idx] for t in self))  # type: ignore[arg-type]


class QTOptPolicy(BasePolicy):
    """Goal-conditioned QT-Opt critics ``Q(s, a, g)`` with CEM action selection, for Box image observations
    (no goal: indiscriminate grasping) or Dict observations with a scene image and a goal (``MultiInputPolicy``).

    ``q_net1``/``q_net2`` are the online critics, ``q_net1_target``/``q_net2_target`` their target networks; the
    optimizer holds only the online critics (never a frozen embedder). Actions here are scaled to [-1, 1] (as SB3
    stores them in the buffer); ``squash_output=True`` makes :meth:`predict` unscale them to the env's box.

    Args:
        observation_space: a Box image space (channels first, as SB3's ``VecTransposeImage`` gives it), or a Dict
            with the image key ``scene_key``, the goal image key ``goal_key`` (none: no goal) and optionally a
            low-dimensional state ``state_key``.
        action_space: a bounded Box.
        lr_schedule: learning-rate schedule (from the algorithm).
        goal_conditioning: for Dict observations, ``"image"`` (the goal image goes through each critic's own CNN)
            or ``"embedding"`` (through the frozen ``embedder``'s ``embed_outcome``); None picks ``"embedding"``
            when an embedder is given, else ``"image"``. Must be None for Box observations.
        embedder: a frozen :class:`g2v_sb3.protocols.OutcomeEmbedder` (an ``nn.Module``); it is put in eval mode
            with gradients off, and saved with the model.
        scene_encoder: a frozen scene encoder (an ``nn.Module`` with ``scene_spatial(images)`` giving ``[B, D, h,
            w]`` feature maps of ``[B, 3, H, W]`` float images, e.g. a trained :class:`g2v_sb3.Grasp2Vec`'s
            ``phi_spatial``): the critics then read its feature map, computed once per batch, instead of learning
            their own image tower. Eval mode, no gradients, saved with the model.
        scene_key: key of the scene image in a Dict observation.
        goal_key: key of the goal image in a Dict observation (a Dict without it has no goal).
        state_key: key of a 1-D float Box of low-dimensional state in a Dict observation, read by the critics
            where the Dict has it: the envs' ``gripper_state=True`` gives ``"gripper"`` (height, closed), the
            state QT-Opt's critic reads beside the image. It enters each critic as a goal vector does, through an
            MLP broadcast-added to the image grid. Not supported with ``q_net_class``.
        proposals_key: key of a ``[K, d]`` Box of candidate actions in a Dict observation (e.g. the grasps of
            :class:`g2v_sb3.instance.proposals.GraspProposals`, which Algorithm 1 chooses among): the greedy
            action, and the target policy's, is the critic's best of them instead of the CEM's, and the
            algorithm explores with a random one of them. None: the CEM over the whole action box.
        q_net_class: the critics' class, instead of :class:`~g2v_sb3.qtopt.networks.QNetwork`: built as
            ``q_net_class(**q_net_kwargs)``, it must have ``encode(scene, goal)`` (anything, computed once per
            state) and ``head(features, actions)`` (``[B, N]`` outputs of ``[B, N, d]`` scaled actions), as
            ``QNetwork`` has; it gets the scene as :class:`SplitObs` holds it (the ``scene_encoder``'s map where
            there is one) and the goal as ``goal_conditioning`` makes it. E.g.
            :class:`g2v_sb3.instance.critic.GoalGraspCritic`, Algorithm 1's critic, which matches the goal
            against each cell of grasp2vec's scene map. ``n_channels``, ``n_hidden`` and ``action_readout`` are
            then unused.
        q_net_kwargs: its keyword arguments.
        n_channels: convolution width of the critics.
        n_hidden: FC width of the critics.
        action_readout: ``"dense"`` (flatten the post-merge grid into FCs, as QT-Opt) or ``"spatial"`` (a value
            per grid cell, averaged with weights that an MLP computes from the action alone: for pose actions,
            the cells the grasp position points at); see :class:`~g2v_sb3.qtopt.networks.QNetwork`.
        q_activation: ``"sigmoid"`` (Q in [0, 1], trained by cross-entropy, as QT-Opt for 0/1 rewards) or
            ``"none"`` (a plain Q trained by a Huber loss, for rewards outside [0, 1]).
        cem_samples: CEM samples per iteration.
        cem_elites: CEM elites.
        cem_iterations: CEM iterations.
        cem_seed: seed of the CEM's torch generator (the algorithm reseeds it from its own seed).
        normalize_images: divide uint8 images by 255.
        optimizer_class: optimizer of the online critics.
        optimizer_kwargs: its keyword arguments, besides the learning rate.

    Raises:
        ValueError: for unsupported spaces or settings, naming the value and what is expected.
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Schedule,
        goal_conditioning: str | None = None,
        embedder: nn.Module | None = None,
        scene_encoder: nn.Module | None = None,
        scene_key: str = "observation",
        goal_key: str = "desired_goal",
        state_key: str = "gripper",
        proposals_key: str | None = None,
        q_net_class: type[nn.Module] | None = None,
        q_net_kwargs: dict[str, Any] | None = None,
        n_channels: int = 32,
        n_hidden: int = 64,
        action_readout: str = "dense",
        q_activation: str = "sigmoid",
        cem_samples: int = 64,
        cem_elites: int = 6,
        cem_iterations: int = 2,
        cem_seed: int = 0,
        normalize_images: bool = True,
        optimizer_class: type[torch.optim.Optimizer] = torch.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
    ) -> None:
        super().__init__(
            observation_space, action_space, normalize_images=normalize_images, optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs, squash_output=True,
        )
        if not isinstance(action_space, spaces.Box) or not (action_space.is_bounded() and action_space.shape):
            raise ValueError(f"action_space={action_space}: expected a bounded Box (CEM searches a box)")
        if q_activation not in Q_ACTIVATIONS:
            raise ValueError(f"q_activation={q_activation!r}: expected one of {Q_ACTIVATIONS}")
        check_cem_settings(cem_samples, cem_elites, cem_iterations)
        self.action_readout = action_readout  # checked by QNetwork when the critics are built
        self.goal_conditioning = self._check_spaces(observation_space, goal_conditioning, embedder, scene_key,
                                                    goal_key)
        self.state_key = state_key
        self.state_dim = self._check_state(observation_space, state_key)
        self.embedder = embedder
        if embedder is not None:
            embedder.requires_grad_(False)
            embedder.eval()
        if scene_encoder is not None:
            if not isinstance(scene_encoder, nn.Module) or not callable(getattr(scene_encoder, "scene_spatial", None)):
                raise ValueError(f"scene_encoder={type(scene_encoder).__name__}: expected an nn.Module with "
                                 "scene_spatial(images) -> [B, D, h, w] (e.g. g2v_sb3.Grasp2Vec)")
            scene_encoder.requires_grad_(False)
            scene_encoder.eval()
        self.scene_encoder = scene_encoder
        self.scene_key, self.goal_key = scene_key, goal_key
        self.proposals_key = self._check_proposals(observation_space, action_space, proposals_key)
        if q_net_class is not None and not (isinstance(q_net_class, type) and issubclass(q_net_class, nn.Module)):
            raise ValueError(f"q_net_class={q_net_class!r}: expected a torch.nn.Module subclass")
        if q_net_kwargs is not None and q_net_class is None:
            raise ValueError("q_net_kwargs without q_net_class: expected both, or neither")
        if q_net_class is not None and self.state_dim:
            raise ValueError(f"q_net_class={q_net_class.__name__} with a {state_key!r} state in the observation: a "
                             "custom critic does not read the state; expected QNetwork (no q_net_class), or an "
                             "observation without it")
        self.q_net_class, self.q_net_kwargs = q_net_class, dict(q_net_kwargs or {})
        self.n_channels, self.n_hidden = n_channels, n_hidden
        self.q_activation = q_activation
        self.cem_samples, self.cem_elites, self.cem_iterations = cem_samples, cem_elites, cem_iterations
        self.cem_seed = int(cem_seed)
        self._cem_generator: torch.Generator | None = None
        self._build(lr_schedule)

    @staticmethod
    def _check_spaces(observation_space: spaces.Space, goal_conditioning: str | None, embedder: nn.Module | None,
                      scene_key: str, goal_key: str) -> str | None:
        if isinstance(observation_space, spaces.Dict):
            if scene_key not in observation_space.spaces:
                raise ValueError(f"Dict observation with keys {sorted(observation_space.spaces)}: expected the "
                                 f"scene key {scene_key!r} and the goal key {goal_key!r} (see scene_key/goal_key)")
            has_goal = goal_key in observation_space.spaces  # without it: a scene (and a state), no goal
            for key in (scene_key, goal_key) if has_goal else (scene_key,):
                if not is_image_space(observation_space.spaces[key], check_channels=True):
                    raise ValueError(f"observation {key!r} of space {observation_space.spaces[key]}: expected a "
                                     "channels-first uint8 image (SB3 transposes HWC images itself)")
            if not has_goal:
                if goal_conditioning is not None or embedder is not None:
                    raise ValueError(f"goal_conditioning={goal_conditioning!r} for a Dict observation without the "
                                     f"goal key {goal_key!r} (keys {sorted(observation_space.spaces)}): expected "
                                     "None and no embedder, or a goal image under goal_key")
                return None
            if goal_conditioning is None:
                goal_conditioning = "embedding" if embedder is not None else "image"
            if goal_conditioning not in GOAL_CONDITIONING:
                raise ValueError(f"goal_conditioning={goal_conditioning!r}: expected one of {GOAL_CONDITIONING}")
            if goal_conditioning == "embedding" and not isinstance(embedder, OutcomeEmbedder):
                raise ValueError(f"goal_conditioning='embedding' with embedder={type(embedder).__name__}: expected "
                                 "an nn.Module with embed_outcome(x) and embedding_dim (e.g. g2v_sb3.Grasp2Vec)")
            if goal_conditioning == "image" and embedder is not None:
                raise ValueError("an embedder with goal_conditioning='image': the embedder would be unused")
            return goal_conditioning
        if not is_image_space(observation_space, check_channels=True):
            raise ValueError(f"observation_space={observation_space}: expected a channels-first uint8 image Box, "
                             "or a Dict with a scene image and a goal image")
        if goal_conditioning is not None or embedder is not None:
            raise ValueError(f"goal_conditioning={goal_conditioning!r} for a Box observation: a Box observation has "
                             "no goal; expected None and no embedder")
        return None

    @staticmethod
    def _check_state(observation_space: spaces.Space, state_key: str) -> int:
        """The state's size (0: none in this observation)."""
        if not isinstance(observation_space, spaces.Dict) or state_key not in observation_space.spaces:
            return 0
        space = observation_space.spaces[state_key]
        if not isinstance(space, spaces.Box) or len(space.shape) != 1 or not np.issubdtype(space.dtype, np.floating):
            raise ValueError(f"observation {state_key!r} of space {space}: expected a 1-D float Box of "
                             "low-dimensional state (e.g. the envs' gripper_state=True)")
        return int(space.shape[0])

    @staticmethod
    def _check_proposals(observation_space: spaces.Space, action_space: spaces.Box,
                         proposals_key: str | None) -> str | None:
        if proposals_key is None:
            return None
        space = observation_space.spaces.get(proposals_key) if isinstance(observation_space, spaces.Dict) else None
        action_shape = tuple(action_space.shape)
        if not isinstance(space, spaces.Box) or len(space.shape) != 2 or space.shape[1:] != action_shape:
            raise ValueError(f"proposals_key={proposals_key!r} with observation space {observation_space}: expected "
                             f"a Dict observation whose {proposals_key!r} is a [K, {action_shape[0]}] Box of actions "
                             "(e.g. g2v_sb3.instance.proposals.GraspProposals)")
        return proposals_key

    def _make_q_net(self) -> nn.Module:
        if self.q_net_class is not None:
            return self._custom_q_net()
        obs_space = self.observation_space
        if isinstance(obs_space, spaces.Dict):
            scene_shape = obs_space.spaces[self.scene_key].shape
            goal_shape = obs_space.spaces[self.goal_key].shape if self.goal_conditioning is not None else None
        else:
            scene_shape, goal_shape = obs_space.shape, None
        assert scene_shape is not None and isinstance(self.action_space, spaces.Box)  # noqa: S101 - checked above
        action_dim = int(self.action_space.shape[0])
        feature_input = self.scene_encoder is not None
        if feature_input:
            with torch.no_grad():
                param = next(iter(self.scene_encoder.parameters()), None)  # type: ignore[union-attr]
                dummy = torch.zeros(1, *scene_shape, device=None if param is None else param.device)
                scene_shape = tuple(self.scene_encoder.scene_spatial(dummy).shape[1:])  # type: ignore[union-attr,operator]
        if self.goal_conditioning == "image":
            assert goal_shape is not None  # noqa: S101 - checked above
            return QNetwork(tuple(scene_shape), action_dim, goal_image_shape=tuple(goal_shape),  # type: ignore[arg-type]
                            n_channels=self.n_channels, n_hidden=self.n_hidden, action_readout=self.action_readout,
                            feature_input=feature_input, state_dim=self.state_dim)
        goal_dim = 0
        if self.goal_conditioning == "embedding":
            assert isinstance(self.embedder, OutcomeEmbedder)  # noqa: S101 - checked in __init__
            goal_dim = int(self.embedder.embedding_dim)
        return QNetwork(tuple(scene_shape), action_dim, goal_vector_dim=goal_dim,  # type: ignore[arg-type]
                        n_channels=self.n_channels, n_hidden=self.n_hidden, action_readout=self.action_readout,
                        feature_input=feature_input, state_dim=self.state_dim)

    def _custom_q_net(self) -> nn.Module:
        """``q_net_class(**q_net_kwargs)``, checked on one dummy state: ``head(encode(scene, goal), actions)``
        must give ``[1, 2]`` outputs for two actions.
        """
        assert self.q_net_class is not None and isinstance(self.action_space, spaces.Box)  # noqa: S101 - by caller
        name = self.q_net_class.__name__
        try:
            net = self.q_net_class(**self.q_net_kwargs)
        except TypeError as err:
            raise ValueError(f"q_net_class={name} with q_net_kwargs={self.q_net_kwargs}: {err}") from err
        if not (callable(getattr(net, "encode", None)) and callable(getattr(net, "head", None))):
            raise ValueError(f"q_net_class={name}: expected encode(scene, goal) and head(features, actions) methods")
        obs_space = self.observation_space
        sample = obs_space.sample()
        dummy = {k: torch.as_tensor(v)[None] for k, v in sample.items()} if isinstance(sample, dict) \
            else torch.as_tensor(sample)[None]
        was = net.training
        net.eval()
        try:
            with torch.no_grad():
                split = self.split_obs(dummy)
                out = net.head(net.encode(split.scene, split.goal),  # type: ignore[operator]
                               torch.zeros(1, 2, int(self.action_space.shape[0])))
        except (RuntimeError, ValueError, TypeError) as err:
            raise ValueError(f"q_net_class={name} with q_net_kwargs={self.q_net_kwargs} does not take this "
                             f"policy's inputs (goal_conditioning={self.goal_conditioning!r}, scene encoder "
                             f"{type(self.scene_encoder).__name__ if self.scene_encoder is not None else None}): "
                             f"{err}") from err
        net.train(was)
        if tuple(out.shape) != (1, 2):
            raise ValueError(f"q_net_class={name}: head gave outputs of shape {tuple(out.shape)} for one state and "
                             "two actions; expected (1, 2)")
        return net

    def _build(self, lr_schedule: Schedule) -> None:
        self.q_net1: nn.Module = self._make_q_net()
        self.q_net2: nn.Module = self._make_q_net()
        self.q_net1_target: nn.Module = copy.deepcopy(self.q_net1)
        self.q_net2_target: nn.Module = copy.deepcopy(self.q_net2)
        for target in (self.q_net1_target, self.q_net2_target):
            target.requires_grad_(False)
        params = [*self.q_net1.parameters(), *self.q_net2.parameters()]
        self.optimizer = self.optimizer_class(params, lr=lr_schedule(1), **self.optimizer_kwargs)  # type: ignore[call-arg]

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            lr_schedule=self._dummy_schedule, goal_conditioning=self.goal_conditioning, embedder=self.embedder,
            scene_encoder=self.scene_encoder,
            scene_key=self.scene_key, goal_key=self.goal_key, state_key=self.state_key,
            proposals_key=self.proposals_key,
            q_net_class=self.q_net_class, q_net_kwargs=self.q_net_kwargs or None,
            n_channels=self.n_channels, n_hidden=self.n_hidden,
            action_readout=self.action_readout, q_activation=self.q_activation, cem_samples=self.cem_samples,
            cem_elites=self.cem_elites, cem_iterations=self.cem_iterations, cem_seed=self.cem_seed,
            optimizer_class=self.optimizer_class,
            optimizer_kwargs=self.optimizer_kwargs,
        )
        return data

    def train(self, mode: bool = True) -> QTOptPolicy:
        """Train or eval mode for the online critics; the targets and the frozen embedder always stay in eval."""
        if mode == self.training and not self.q_net1_target.training:
            return self  # nothing to change: skip walking the module tree (this runs at every predict)
        super().train(mode)
        for module in (self.q_net1_target, self.q_net2_target, self.embedder, self.scene_encoder):
            if module is not None:
                module.eval()
        return self

    def set_cem_seed(self, seed: int) -> None:
        """Restart the CEM's torch generator from ``seed``."""
        self.cem_seed = int(seed)
        self._cem_generator = None

    @property
    def cem_generator(self) -> torch.Generator:
        """The CEM's generator, on the policy's device (made from ``cem_seed`` on first use)."""
        device = self.device
        if self._cem_generator is None or self._cem_generator.device != device:
            self._cem_generator = torch.Generator(device=device).manual_seed(self.cem_seed)
        return self._cem_generator

    # -- Q-values ------------------------------------------------------------------------------------------------
    def split_obs(self, obs: PyTorchObs) -> SplitObs:
        """Normalise an observation batch and compute the goal input (the frozen embedding, once per batch)."""
        x = preprocess_obs(obs, self.observation_space, normalize_images=self.normalize_images)
        if not isinstance(x, dict):
            return SplitObs(self._scene_input(x.float()), None)
        scene = self._scene_input(x[self.scene_key].float())
        goal = x[self.goal_key].float() if self.goal_conditioning is not None else None
        state = x[self.state_key].float() if self.state_dim else None
        if self.goal_conditioning == "embedding":
            assert self.embedder is not None  # noqa: S101 - checked in __init__
            with torch.no_grad():
                goal = self.embedder.embed_outcome(goal).float()  # type: ignore[operator]
        proposals = None
        if self.proposals_key is not None:
            assert isinstance(self.action_space, spaces.Box)  # noqa: S101 - checked in __init__
            low, high = (torch.as_tensor(b, dtype=torch.float32, device=scene.device)
                         for b in (self.action_space.low, self.action_space.high))
            proposals = 2.0 * (x[self.proposals_key].float() - low) / (high - low) - 1.0  # scaled, as SB3 stores
        return SplitObs(scene, goal, proposals, state)

    def encode(self, q_net: nn.Module, obs: SplitObs) -> Any:
        """``q_net``'s per-state features of ``obs`` (the state passed only where there is one, so that custom
        critics keep their ``encode(scene, goal)``).
        """
        if obs.state is None:
            return q_net.encode(obs.scene, obs.goal)  # type: ignore[operator]
        return q_net.encode(obs.scene, obs.goal, state=obs.state)  # type: ignore[operator]

    def _scene_input(self, scene: torch.Tensor) -> torch.Tensor:
        if self.scene_encoder is None:
            return scene
        with torch.no_grad():
            return self.scene_encoder.scene_spatial(scene).float().contiguous()  # type: ignore[operator]

    def activation(self, outputs: torch.Tensor) -> torch.Tensor:
        """Q-values from the critics' raw outputs (sigmoid, or identity)."""
        return torch.sigmoid(outputs) if self.q_activation == "sigmoid" else outputs

    def cem_argmax(self, q_net: nn.Module, obs: SplitObs, features: torch.Tensor | None = None,
                   deterministic: bool = False) -> CEMResult:
        """The CEM's best scaled action under ``q_net`` for each state.

        Args:
            q_net: a critic (:class:`~g2v_sb3.qtopt.networks.QNetwork` or anything with ``encode``/``head``).
            obs: the states.
            features: ``q_net.encode(obs.scene, obs.goal)`` if already computed; the state tower runs once per
                state either way, and the CEM's samples share it.
            deterministic: draw the CEM's samples from a generator started afresh from ``cem_seed`` for this
                call, the same for every state, so that the same weights and state always give the same action
                (alone or in any batch). Otherwise they come from the policy's running generator
                (:attr:`cem_generator`), a new draw every call.

        Returns:
            Best action ``[B, d]`` and its raw critic output ``[B]``.
        """
        if features is None:
            features = self.encode(q_net, obs)
        device = obs.scene.device
        low = -torch.ones(int(self.action_space.shape[0]), device=device)  # type: ignore[index]
        generator = torch.Generator(device=device).manual_seed(self.cem_seed) if deterministic \
            else self.cem_generator
        return cem_maximize(
            lambda actions: q_net.head(features, actions),  # type: ignore[operator]
            obs.scene.shape[0], low, -low, generator, self.cem_samples, self.cem_elites,
            self.cem_iterations, shared_noise=deterministic,
        )

    def best_action(self, q_net: nn.Module, obs: SplitObs, features: torch.Tensor | None = None,
                    deterministic: bool = False) -> CEMResult:
        """The greedy scaled action under ``q_net`` for each state: the best of ``obs.proposals`` where there are
        proposals (ties to the first), else :meth:`cem_argmax`'s.
        """
        if obs.proposals is None:
            return self.cem_argmax(q_net, obs, features, deterministic)
        if features is None:
            features = self.encode(q_net, obs)
        values = q_net.head(features, obs.proposals)  # type: ignore[operator]
        best = values.argmax(dim=1)
        rows = torch.arange(values.shape[0], device=values.device)
        return CEMResult(obs.proposals[rows, best], values[rows, best])

    def target_q(self, next_obs: PyTorchObs, rewards: torch.Tensor, dones: torch.Tensor,
                 discounts: torch.Tensor | float) -> torch.Tensor:
        """Clipped double-Q Bellman targets ``r + gamma * (1 - done) * min(Q1', Q2')(s', a')``.

        ``a' = argmax_a Q1'(s', a)`` by CEM over the *first target* critic (as in QT-Opt, where the target policy
        is CEM over the Polyak-averaged critic): the targets then depend on the online critics only through the
        slowly moving target weights. Next states of finished transitions are not evaluated at all (with one-step
        pose-control episodes that skips the CEM entirely). With a sigmoid Q the targets are clamped to [0, 1].

        Args:
            next_obs: next observations of the batch.
            rewards: ``[B, 1]``.
            dones: ``[B, 1]`` (1 where the episode terminated; SB3 already zeroes it at time-limit ends).
            discounts: ``[B, 1]`` or a float (gamma, or gamma**n for n-step returns).

        Returns:
            ``[B, 1]`` targets.
        """
        values = torch.zeros_like(rewards)
        live = dones.reshape(-1) < 0.5
        if bool(live.any()):
            split = self.split_obs(next_obs)
            idx = live.nonzero()[:, 0]
            sub = split.rows(idx)
            best = self.best_action(self.q_net1_target, sub)  # action [b, d], value [b] = Q1' output there
            q1 = self.activation(best.value)
            features2 = self.encode(self.q_net2_target, sub)
            q2 = self.activation(self.q_net2_target.head(features2, best.action[:, None]))[:, 0]  # type: ignore[operator]
            values[idx] = torch.minimum(q1, q2)[:, None]
        targets = rewards + (1.0 - dones) * discounts * values
        return targets.clamp(0.0, 1.0) if self.q_activation == "sigmoid" else targets

    def critic_outputs(self, obs: PyTorchObs, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Raw ``[B]`` outputs of the two online critics for ``[B, d]`` scaled actions."""
        split = self.split_obs(obs)
        return self._outputs(self.q_net1, split, actions), self._outputs(self.q_net2, split, actions)

    def _outputs(self, q_net: nn.Module, split: SplitObs, actions: torch.Tensor) -> torch.Tensor:
        return q_net.head(self.encode(q_net, split), actions[:, None])[:, 0]  # type: ignore[operator]

    def q_values(self, obs: PyTorchObs, actions: torch.Tensor) -> torch.Tensor:
        """Q-values ``[B]`` of the first online critic for ``[B, d]`` scaled actions."""
        split = self.split_obs(obs)
        return self.activation(self._outputs(self.q_net1, split, actions))

    # -- acting --------------------------------------------------------------------------------------------------
    def forward(self, obs: PyTorchObs, deterministic: bool = True) -> torch.Tensor:
        """Greedy scaled actions ``[B, d]`` (CEM over the first online critic, or its best proposal)."""
        return self._predict(obs, deterministic)

    def _predict(self, observation: PyTorchObs, deterministic: bool = True) -> torch.Tensor:
        # The CEM is the greedy policy either way (exploration is the algorithm's epsilon); `deterministic` fixes
        # its samples, so that SB3's contract holds: the same observation gives the same action.
        return self.best_action(self.q_net1, self.split_obs(observation), deterministic=deterministic).action


#: SB3-style aliases: the same class handles Box and Dict observations.
CnnPolicy = QTOptPolicy
MultiInputPolicy = QTOptPolicy
