"""The goal-conditioned grasp critic of Algorithm 1 and the instance-grasping policy built on it.

``Q(s, a, g)`` for one top-down pose grasp ``a = (x, y, yaw)`` (``control="pose"``: one-step episodes, so QT-Opt's
Bellman target is the grasp's reward itself and the critic is trained as a classifier of it). The scene enters as
a feature map: the frozen grasp2vec scene tower's ``phi_spatial(s)`` (``scene="grasp2vec"``), or the critic's own
strided CNN trained with it (``scene="own"``). The goal enters as a vector ``v`` in that feature space:

- ``conditioning="image"`` (Table 2's "raw image CNN"): the critic's own CNN of the goal image, trained with it;
- ``conditioning="embedding"`` (row 8): the frozen ``phi_o(g)``;
- ``conditioning="none"``: no goal (indiscriminate grasping, row 1).

``v`` is dotted with every cell of the scene map (grasp2vec's localisation heatmap when ``v = phi_o(g)``), and the
heatmap ``H``, standardised per image, is given to the critic twice: as one more input channel beside the scene
features, and added, with a learned gain, to the per-cell values that the spatial readout averages where the grasp
points: ``Q(s, a, g) = sum_c w_c(a) (v_c(s, a, g) + gain * H_c)`` (the goal vector added to, or multiplied into, the
features left the critic at chance among a bin's objects: issue 17's notes). The rest is
:class:`~g2v_sb3.qtopt.networks.QNetwork` at the feature map's grid with the spatial readout.

Example:
    >>> import torch
    >>> critic = GoalGraspCritic(conditioning="embedding")
    >>> feats, goal = torch.rand(2, 128, 16, 16), torch.rand(2, 128)
    >>> critic.head(critic.encode(feats, goal), torch.zeros(2, 5, 3)).shape
    torch.Size([2, 5])
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F  # noqa: N812 - the usual torch alias
from torch import nn

from g2v_sb3.instance.choice import ChoiceRule, rule_grasp
from g2v_sb3.instance.goal_checks import check_goal_images, check_goal_vectors
from g2v_sb3.instance.shipped import DEFAULT_POLICY, PRETRAINED_POLICIES
from g2v_sb3.qtopt.cem import cem_maximize, check_cem_settings
from g2v_sb3.qtopt.networks import GoalImageEncoder, QNetwork
from g2v_sb3.representation.embedding import LEGACY_EMBEDDINGS, Grasp2Vec, to_float_images
from g2v_sb3.runfiles import load_checkpoint
from g2v_sb3.weights import existing_weight_path

CONDITIONINGS = ("none", "image", "embedding")
#: The goal CNN of ``conditioning="image"``: ``"flat"`` (convolutions, a flatten layer to ``n_hidden``, a linear map
#: to the scene map's width), ``"pooled"`` (:class:`PooledGoalEncoder`, shaped like grasp2vec's ``phi_o``) or
#: ``"pooled_s2"`` (the same with its third convolution at stride 2: about half the multiply-adds).
GOAL_ENCODERS = ("flat", "pooled", "pooled_s2")
#: How the policy picks its action: the CEM over the whole action box, or the best of the indiscriminate
#: grasper's proposals (and small perturbations of them).
SELECTIONS = ("cem", "proposals")
#: Where ``selection="proposals"``'s grasps come from: the depth planner's object pixels (:func:`~g2v_sb3.instance.
#: depth_grasp.grasp_proposals`), or the depth segments' candidates ranked by the grasp-success critic.
PROPOSERS = ("depth", "critic")
SCENES = ("grasp2vec", "own")
#: The pose action's size (x, y, yaw, each in [-1, 1]).
ACTION_DIM = 3


class OwnSceneTower(nn.Module):
    """A strided CNN from a ``[B, 3, S, S]`` image to a ``[B, dim, S/4, S/4]`` feature map (trained with the critic)."""

    def __init__(self, dim: int = 128, n_channels: int = 32, image_size: int = 64) -> None:
        super().__init__()
        self.image_size = image_size
        self.net = nn.Sequential(
            nn.Conv2d(3, n_channels, 5, stride=2, padding=2), nn.ReLU(),
            nn.Conv2d(n_channels, 2 * n_channels, 3, stride=2, padding=1), nn.ReLU(),
            nn.Conv2d(2 * n_channels, dim, 3, padding=1), nn.ReLU(),
        )

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """``[B, 3, S, S]`` float images to ``[B, dim, S/4, S/4]``."""
        return self.net(images)


class PooledGoalEncoder(nn.Module):
    """A goal CNN shaped like ``phi_o``: strided convolutions, a 1x1 convolution to ``dim`` channels, the global
    mean over the image (no flatten layer: its parameters do not grow with the image, and the vector it makes is
    a mean of per-place features, as the scene map's cells are), then a batch norm of each channel (no affine
    part).

    The batch norm is what lets it learn from scratch: freshly initialised, every goal image gives nearly the same
    vector, so every goal lights the same cells and the labels' gradient moves that common vector, not what
    tells goals apart; centred and scaled over the batch, only the differences between goals remain (the offline
    study, ``benchmarks/studies/goal_critic_study.py``, found the critic at chance among a bin's goals without it).

    ``third_stride=2`` runs the third convolution at stride 2 (64 px goals: 16 x 16 -> 8 x 8, and the 1x1 at 8 x 8):
    18.7 M multiply-adds a goal image fall to 10.1 M, the same parameters.
    """

    def __init__(self, dim: int = 128, n_channels: int = 32, image_size: int = 64, third_stride: int = 1) -> None:
        super().__init__()
        if third_stride not in (1, 2):
            raise ValueError(f"third_stride={third_stride!r}: expected 1 or 2")
        self.image_size = image_size
        self.net = nn.Sequential(
            nn.Conv2d(3, n_channels, 5, stride=2, padding=2), nn.ReLU(),
            nn.Conv2d(n_channels, 2 * n_channels, 3, stride=2, padding=1), nn.ReLU(),
            nn.Conv2d(2 * n_channels, 2 * n_channels, 3, stride=third_stride, padding=1), nn.ReLU(),
            nn.Conv2d(2 * n_channels, dim, 1),
        )
        self.norm = nn.BatchNorm1d(dim, affine=False)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """``[B, 3, H, W]`` float images to ``[B, dim]``: batch statistics in training mode, running ones in eval
        mode. Images of another side are first resized (by area) to ``image_size``.
        """
        if images.shape[-2:] != (self.image_size, self.image_size):
            images = F.interpolate(images, size=(self.image_size, self.image_size), mode="area")
        return self.norm(self.net(images).mean(dim=(2, 3)))


class GoalGraspCritic(nn.Module):
    """``Q(s, a, g)`` logits for pose grasps; see the module docstring.

    Args:
        conditioning: ``"none"``, ``"image"`` or ``"embedding"``.
        scene: ``"grasp2vec"`` (the input is the frozen ``phi_spatial`` map) or ``"own"`` (the input is the
            image, through :class:`OwnSceneTower`).
        feature_dim: channels of the scene map (grasp2vec's embedding size) and size of the goal vector.
        grid: side of the scene map.
        goal_image_size: side of goal images (``"image"`` conditioning).
        n_channels: convolution width.
        n_hidden: FC width.
        goal_encoder: the goal CNN of ``"image"`` conditioning (:data:`GOAL_ENCODERS`).
        action_dim: size of the (scaled) action: 3 for the pose grasp ``(x, y, yaw)``; another size where the
            critic serves another action box (e.g. as ``QTOptPolicy(q_net_class=GoalGraspCritic)``).
    """

    def __init__(self, conditioning: str = "image", scene: str = "grasp2vec", feature_dim: int = 128,
                 grid: int = 16, goal_image_size: int = 64, n_channels: int = 32, n_hidden: int = 64,
                 goal_encoder: str = "flat", action_dim: int = ACTION_DIM) -> None:
        super().__init__()
        if isinstance(action_dim, bool) or not isinstance(action_dim, int) or action_dim < 1:
            raise ValueError(f"action_dim={action_dim!r}: expected an integer >= 1")
        if conditioning not in CONDITIONINGS:
            raise ValueError(f"conditioning={conditioning!r}: expected one of {CONDITIONINGS}")
        if goal_encoder not in GOAL_ENCODERS:
            raise ValueError(f"goal_encoder={goal_encoder!r}: expected one of {GOAL_ENCODERS}")
        if scene not in SCENES:
            raise ValueError(f"scene={scene!r}: expected one of {SCENES}")
        self.conditioning, self.scene = conditioning, scene
        self.feature_dim, self.grid, self.goal_image_size = feature_dim, grid, goal_image_size
        self.n_channels, self.n_hidden, self.goal_encoder_kind = n_channels, n_hidden, goal_encoder
        self.action_dim = action_dim
        self.scene_tower = OwnSceneTower(feature_dim, n_channels) if scene == "own" else None
        self.goal_encoder: nn.Module | None = None
        if conditioning == "image" and goal_encoder in ("pooled", "pooled_s2"):
            self.goal_encoder = PooledGoalEncoder(feature_dim, n_channels, goal_image_size,
                                                  third_stride=2 if goal_encoder == "pooled_s2" else 1)
        elif conditioning == "image":
            self.goal_encoder = nn.Sequential(
                GoalImageEncoder((3, goal_image_size, goal_image_size), n_channels, n_hidden),
                nn.Linear(n_hidden, feature_dim))
        extra = 0 if conditioning == "none" else 1
        self.q = QNetwork((feature_dim + extra, grid, grid), action_dim, n_channels=n_channels, n_hidden=n_hidden,
                          action_readout="spatial", feature_input=True)
        self.heat_gain = nn.Parameter(torch.tensor(1.0)) if extra else None

    def settings(self) -> dict[str, Any]:
        """The constructor's arguments (saved with the weights)."""
        return {"conditioning": self.conditioning, "scene": self.scene, "feature_dim": self.feature_dim,
                "grid": self.grid, "goal_image_size": self.goal_image_size, "n_channels": self.n_channels,
                "n_hidden": self.n_hidden, "goal_encoder": self.goal_encoder_kind, "action_dim": self.action_dim}

    def scene_map(self, scene: torch.Tensor) -> torch.Tensor:
        """``[B, D, g, g]``: the cached frozen map as given (``"grasp2vec"``) or the own tower's of float images."""
        return scene if self.scene_tower is None else self.scene_tower(scene)

    def goal_vector(self, goal: torch.Tensor) -> torch.Tensor:
        """``[B, D]`` from ``[B, 3, H, W]`` float goal images (``"image"``) or ``[B, D]`` embeddings."""
        return self.goal_encoder(goal) if self.goal_encoder is not None else goal

    def encode(self, scene: torch.Tensor, goal: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Per-state features and the standardised heatmap (once per state; :meth:`head` scores any number of
        actions on them).

        Args:
            scene: ``[B, D, g, g]`` frozen scene maps, or ``[B, 3, S, S]`` float images with ``scene="own"``.
            goal: ``[B, 3, H, W]`` float goal images (``"image"``), ``[B, D]`` goal embeddings (``"embedding"``),
                None (``"none"``).
        """
        feats = self.scene_map(scene)
        if self.conditioning == "none":
            return self._trunk(feats, None), None
        if goal is None:
            raise ValueError(f"a conditioning={self.conditioning!r} critic called without a goal")
        heat = torch.einsum("bd,bdhw->bhw", self.goal_vector(goal), feats)
        mean = heat.mean(dim=(1, 2), keepdim=True)
        std = heat.std(dim=(1, 2), keepdim=True).clamp_min(1e-6)
        heat = (heat - mean) / std
        return self._trunk(feats, heat), heat

    def _trunk(self, feats: torch.Tensor, heat: torch.Tensor | None) -> torch.Tensor:
        """``self.q.encode`` of the map with the heatmap as one more channel, without building that map: the
        tower's first 1x1 convolution is linear, so the heatmap's column enters as a rank-one term, and the merge's
        coordinate channels as a constant map (the same function and weights, two copies of the map fewer).
        """
        q = self.q
        first, merge = q.tower[0], q.merge
        assert isinstance(first, nn.Conv2d)  # noqa: S101 - the feature-input tower starts with a 1x1 convolution
        d = feats.shape[1]
        x = F.conv2d(feats, first.weight[:, :d], first.bias)
        if heat is not None:
            x = x + first.weight[:, d, 0, 0][None, :, None, None] * heat[:, None]
        x = q.tower[1:](x)
        c = x.shape[1]
        return F.conv2d(x, merge.weight[:, :c]) + F.conv2d(q.coords, merge.weight[:, c:], merge.bias)

    def head(self, features: tuple[torch.Tensor, torch.Tensor | None], actions: torch.Tensor) -> torch.Tensor:
        """``[B, N]`` logits of ``[B, N, 3]`` actions on :meth:`encode`'s output."""
        x, heat = features
        b, n, _ = actions.shape
        merged = x[:, None] + self.q.action_fc(actions)[..., None, None]  # [B, N, C, h, w]
        values = self.q.post(merged.reshape(b * n, *x.shape[1:])).reshape(b, n, -1)
        if heat is not None and self.heat_gain is not None:
            values = values + self.heat_gain * heat.reshape(b, 1, -1)
        weights = torch.softmax(self.q.action_attention(actions), dim=-1)  # [B, N, h*w]
        return (values * weights).sum(-1)

    def forward(self, scene: torch.Tensor, actions: torch.Tensor, goal: torch.Tensor | None = None) -> torch.Tensor:
        """``[B]`` logits of one ``[B, 3]`` action per state."""
        return self.head(self.encode(scene, goal), actions[:, None])[:, 0]


class InstanceGraspPolicy:
    """Instance grasping with a trained :class:`GoalGraspCritic`: the CEM's best pose grasp for a goal.

    Holds the frozen grasp2vec model (the scene map, and ``phi_o`` for ``"embedding"`` conditioning) and the
    critic. Actions are ``control="pose"`` actions of ``g2v/KukaInstanceGrasp-v0``.

    Example:
        >>> import gymnasium as gym, g2v_envs
        >>> policy = InstanceGraspPolicy.pretrained()  # doctest: +SKIP
        >>> env = gym.make("g2v/KukaInstanceGrasp-v0", control="pose")  # doctest: +SKIP
        >>> obs, _ = env.reset(seed=0)  # doctest: +SKIP
        >>> action, _ = policy.predict(obs, deterministic=True)  # doctest: +SKIP

    Args:
        critic: the critic (put in eval mode).
        model: the frozen grasp2vec model whose ``phi_spatial`` (and ``phi_o``) the critic was trained on.
        cem_samples: CEM samples per iteration.
        cem_elites: CEM elites.
        cem_iterations: CEM iterations.
        seed: seeds the CEM and the proposals of non-deterministic calls.
        selection: ``"cem"`` (the CEM over the action box, QT-Opt's) or ``"proposals"``: the best of
            ``n_proposals`` grasps planned from the depth image and ``jitter`` perturbations of each (s.d.
            ``jitter_scale``); it needs the depth (:meth:`grasp`: :meth:`predict` uses the CEM).
        n_proposals: proposals a state.
        jitter: perturbed copies of each proposal.
        jitter_scale: their standard deviation.
        proposer: where the proposals come from (:data:`PROPOSERS`): ``"critic"``, the ``n_proposals`` candidates
            the grasp-success critic ranks first (cycled where a bin has fewer; the depth planner's where none).
        grasp_critic: the grasp-success critic of ``proposer="critic"``, or its weights' name (default: the
            shipped ``grasp_critic_64``).
        hold_weight: with ``proposer="critic"``, the proposal maximising ``log Q + hold_weight * log P(hold)``
            (0: Q alone; 1: ``Q * P(hold)``), ``P(hold)`` the grasp-success critic's (a jittered copy's: its
            proposal's).
        rule: a :class:`~g2v_sb3.instance.choice.ChoiceRule` (or its dict): :meth:`grasp` then picks among *all*
            the grasp critic's candidates by it (gates on Q and grasp2vec's heatmap, then the likeliest hold), and
            ``n_proposals``, ``jitter`` and ``hold_weight`` only serve bins without candidates.
    """

    def __init__(self, critic: GoalGraspCritic, model: Grasp2Vec, cem_samples: int = 64, cem_elites: int = 6,
                 cem_iterations: int = 3, seed: int = 0, selection: str = "cem", n_proposals: int = 16,
                 jitter: int = 3, jitter_scale: float = 0.04, proposer: str = "depth",
                 grasp_critic: Any = None, hold_weight: float = 0.0, rule: Any = None) -> None:
        check_cem_settings(cem_samples, cem_elites, cem_iterations)
        self.rule = ChoiceRule.from_dict(rule) if isinstance(rule, dict) else rule
        if self.rule is not None and (not isinstance(self.rule, ChoiceRule) or proposer != "critic"):
            raise ValueError(f"rule={rule!r}, proposer={proposer!r}: expected a ChoiceRule (or its dict) and the "
                             "grasp critic's candidates (proposer='critic')")
        if selection not in SELECTIONS:
            raise ValueError(f"selection={selection!r}: expected one of {SELECTIONS}")
        if proposer not in PROPOSERS:
            raise ValueError(f"proposer={proposer!r}: expected one of {PROPOSERS}")
        self.proposer = proposer
        if not (isinstance(hold_weight, (int, float)) and np.isfinite(hold_weight) and hold_weight >= 0):
            raise ValueError(f"hold_weight={hold_weight!r}: expected a finite number >= 0")
        if hold_weight > 0 and (proposer != "critic" or selection != "proposals"):
            raise ValueError(f"hold_weight={hold_weight} with selection={selection!r}, proposer={proposer!r}: the "
                             "hold probabilities come from the grasp-success critic's proposals; expected "
                             "selection='proposals' and proposer='critic'")
        self.hold_weight = float(hold_weight)
        self.grasp_critic_name = grasp_critic if isinstance(grasp_critic, str) else None
        if proposer == "critic" and (grasp_critic is None or isinstance(grasp_critic, str)):
            from g2v_sb3.instance.grasp_critic import load_critic

            grasp_critic = load_critic() if grasp_critic is None else load_critic(existing_weight_path(grasp_critic))
        self.grasp_critic = grasp_critic
        if n_proposals < 1 or jitter < 0 or jitter_scale < 0:
            raise ValueError(f"n_proposals={n_proposals}, jitter={jitter}, jitter_scale={jitter_scale}: expected "
                             ">= 1, >= 0 and >= 0")
        if critic.action_dim != ACTION_DIM:
            raise ValueError(f"a critic of action_dim={critic.action_dim}: the pose grasp policy expected "
                             f"{ACTION_DIM} (x, y, yaw)")
        self.selection, self.n_proposals, self.jitter, self.jitter_scale = selection, n_proposals, jitter, jitter_scale
        self.critic = critic.eval()
        self.model = model.eval()
        self.model.requires_grad_(False)
        self.cem_samples, self.cem_elites, self.cem_iterations = cem_samples, cem_elites, cem_iterations
        self.seed = int(seed)
        self.generator = torch.Generator().manual_seed(self.seed)

    # -- inputs -----------------------------------------------------------------------------------------------
    @torch.no_grad()
    def scene_input(self, scenes: np.ndarray) -> torch.Tensor:
        """The critic's scene input for ``[B, H, W, 3]`` uint8 scenes (the frozen map, or float images)."""
        if self.critic.scene == "own":
            return to_float_images(scenes).contiguous()
        return self.model.scene_spatial(scenes).float().contiguous()

    @torch.no_grad()
    def unit_embedding(self, images: np.ndarray) -> np.ndarray:
        """``[B, D]`` unit ``phi_o`` of ``[B, H, W, 3]`` uint8 images."""
        z = self.model.embed_outcome(images).float().numpy()
        return z / np.maximum(np.linalg.norm(z, axis=1, keepdims=True), 1e-8)

    def goal_input(self, goals: np.ndarray | None, goal_vectors: np.ndarray | None = None) -> torch.Tensor | None:
        """The critic's goal input: goal images ``[B, H, W, 3]`` uint8, or (``"embedding"`` conditioning only)
        goal vectors ``[B, D]`` (e.g. the mean of two unit embeddings: a composite goal).

        Raises:
            ValueError: goal images of another size than the model's outcomes, goal vectors of another width than
                the critic's, or values that are not finite (each named).
        """
        if self.critic.conditioning == "none":
            return None
        if goal_vectors is not None:
            if self.critic.conditioning != "embedding":
                raise ValueError("goal_vectors given to a conditioning='image' critic: it reads goal images")
            vectors = check_goal_vectors(goal_vectors, self.critic.feature_dim)
            return torch.as_tensor(vectors.astype(np.float32))
        if goals is None:
            raise ValueError(f"a conditioning={self.critic.conditioning!r} policy needs goal images")
        goals = check_goal_images(goals, int(self.model.config.outcome_size))  # the env's outcome images
        if self.critic.conditioning == "image":
            return to_float_images(goals).contiguous()
        return torch.as_tensor(self.unit_embedding(goals))

    # -- acting -----------------------------------------------------------------------------------------------
    @torch.no_grad()
    def act(self, scene_input: torch.Tensor, goal_input: torch.Tensor | None, deterministic: bool = True,
            generator: torch.Generator | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The CEM's best actions ``[B, 3]`` (float32, in [-1, 1]) and their Q-values ``[B]``.

        ``deterministic``: the CEM draws from a generator started afresh from ``seed``, one noise for the whole
        batch (the same state and goal always give the same action); otherwise from ``generator`` (default: the
        policy's running one).
        """
        features = self.critic.encode(scene_input, goal_input)
        low = -torch.ones(ACTION_DIM)
        gen = torch.Generator().manual_seed(self.seed) if deterministic else (generator or self.generator)
        best = cem_maximize(lambda a: self.critic.head(features, a), scene_input.shape[0], low, -low, gen,
                            self.cem_samples, self.cem_elites, self.cem_iterations, shared_noise=deterministic)
        return best.action.numpy().astype(np.float32), torch.sigmoid(best.value).numpy()

    @torch.no_grad()
    def choose(self, scene_input: torch.Tensor, goal_input: torch.Tensor | None, proposals: np.ndarray,
               deterministic: bool = True, generator: torch.Generator | None = None,
               hold: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The best of ``[B, K, 3]`` proposed actions and ``jitter`` perturbations of each, by the critic (and,
        with ``hold_weight`` > 0, by ``hold``: ``[B, K]`` probabilities that each proposal holds something):
        actions ``[B, 3]`` and their Q-values ``[B]``.
        """
        features = self.critic.encode(scene_input, goal_input)
        base = torch.as_tensor(np.asarray(proposals, dtype=np.float32))
        b, k, d = base.shape
        gen = torch.Generator().manual_seed(self.seed) if deterministic else (generator or self.generator)
        noise = torch.randn((1 if deterministic else b, k * self.jitter, d), generator=gen) * self.jitter_scale
        jittered = (base.repeat(1, self.jitter, 1) + noise).clamp(-1.0, 1.0)
        candidates = torch.cat([base, jittered], dim=1)
        scores = self.critic.head(features, candidates)
        rank = scores
        if self.hold_weight > 0:
            if hold is None:
                raise ValueError(f"hold_weight={self.hold_weight}: choose needs the proposals' hold probabilities")
            p_hold = torch.as_tensor(np.asarray(hold, dtype=np.float32)).reshape(b, k).repeat(1, 1 + self.jitter)
            rank = F.logsigmoid(scores) + self.hold_weight * torch.log(p_hold.clamp(1e-6, 1.0))
        best = rank.argmax(dim=1)
        action = candidates[torch.arange(b), best]
        return action.numpy().astype(np.float32), torch.sigmoid(scores[torch.arange(b), best]).numpy()

    def propose(self, env: Any, info: dict[str, Any], rng: np.random.Generator) -> np.ndarray:
        """``[n_proposals, 3]`` indiscriminate pose actions for the scene of ``info`` (an env with depth)."""
        return self.propose_with_hold(env, info, rng)[0]

    def propose_with_hold(self, env: Any, info: dict[str, Any], rng: np.random.Generator
                          ) -> tuple[np.ndarray, np.ndarray | None]:
        """:meth:`propose` and the grasp critic's hold probability of each proposal (None for the depth planner's)."""
        from g2v_sb3.instance.proposals import pose_proposals_with_hold

        return pose_proposals_with_hold(env, info, self.n_proposals, self.proposer, self.grasp_critic, rng)

    def grasp(self, env: Any, observation: dict[str, np.ndarray], info: dict[str, Any],
              goal_vector: np.ndarray | None = None, deterministic: bool = True,
              rng: np.random.Generator | None = None, generator: torch.Generator | None = None) -> np.ndarray:
        """The action for one observation of ``env`` (``g2v/KukaInstanceGrasp-v0`` with ``control="pose"`` and,
        for ``selection="proposals"``, ``depth=True``) and its ``info``; ``goal_vector`` replaces the goal image
        (``"embedding"`` conditioning: e.g. a composite goal).
        """
        scene = self.scene_input(np.asarray(observation["observation"])[None])
        goal = None if self.critic.conditioning == "none" else np.asarray(observation["desired_goal"])[None]
        goal_input = self.goal_input(goal, None if goal_vector is None else np.asarray(goal_vector)[None])
        if self.selection == "cem":
            return self.act(scene, goal_input, deterministic, generator)[0][0]
        if self.rule is not None and (chosen := rule_grasp(self, env, observation, info, goal_vector)) is not None:
            return chosen
        proposals, hold = self.propose_with_hold(
            env, info, np.random.default_rng(self.seed) if deterministic or rng is None else rng)
        if self.hold_weight > 0 and hold is None:  # a bin with no candidate: the depth planner's, all alike
            hold = np.ones(len(proposals), np.float32)
        return self.choose(scene, goal_input, proposals[None], deterministic, generator,
                           None if hold is None else hold[None])[0][0]

    def predict(self, observation: dict[str, np.ndarray], state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """SB3-style: actions for one ``g2v/KukaInstanceGrasp-v0`` observation (``observation`` and
        ``desired_goal`` HWC uint8 images) or a batch of them, by the CEM (the proposals need the depth image:
        see :meth:`grasp`).
        """
        scene = np.asarray(observation["observation"])
        single = scene.ndim == 3
        goal = np.asarray(observation["desired_goal"]) if self.critic.conditioning != "none" else None
        if single:
            scene = scene[None]
            goal = None if goal is None else goal[None]
        actions, _ = self.act(self.scene_input(scene), self.goal_input(goal), deterministic)
        return (actions[0] if single else actions), state

    # -- files ------------------------------------------------------------------------------------------------
    def save(self, path: str | Path, meta: dict[str, Any] | None = None) -> Path:
        """Save the critic (its settings and weights) and the CEM settings; the grasp2vec model is recorded by its
        shipped name (``Grasp2Vec.pretrained``; any other model must be passed to :meth:`load` again).
        """
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        torch.save({"critic": self.critic.settings(), "state_dict": self.critic.state_dict(),
                    "cem": [self.cem_samples, self.cem_elites, self.cem_iterations], "seed": self.seed,
                    "selection": {"selection": self.selection, "n_proposals": self.n_proposals,
                                  "jitter": self.jitter, "jitter_scale": self.jitter_scale,
                                  "proposer": self.proposer, "hold_weight": self.hold_weight,
                                  "rule": None if self.rule is None else self.rule.to_dict(),
                                  "grasp_critic": self.grasp_critic_name},
                    "image_size": int(self.model.config.image_size), "embedding": self.model.pretrained_name,
                    "meta": meta or {}}, path)
        return path

    @classmethod
    def load(cls, path: str | Path, model: Grasp2Vec | None = None) -> InstanceGraspPolicy:
        """Load :meth:`save`'s file; ``model`` defaults to the shipped grasp2vec weights it was saved with (a file
        saved before files named them: :data:`~g2v_sb3.representation.embedding.LEGACY_EMBEDDINGS`' of its size).

        Raises:
            ValueError: a file saved with a model that is not shipped, and no ``model``;
                :class:`~g2v_sb3.runfiles.RunFileError`: no file there, or one that cannot be read (named).
        """
        data = load_checkpoint(path, "instance-grasping policy")  # a missing or damaged file, named
        critic = GoalGraspCritic(**data["critic"])
        critic.load_state_dict(data["state_dict"])
        name = data.get("embedding", LEGACY_EMBEDDINGS.get(int(data["image_size"])))
        if model is None and name is None:
            raise ValueError(f"{path} was saved with a grasp2vec model that is not shipped: pass it as model=")
        model = model or Grasp2Vec.pretrained(name=name)
        samples, elites, iterations = data["cem"]
        policy = cls(critic, model, samples, elites, iterations, int(data["seed"]), **data.get("selection", {}))
        policy.meta = dict(data.get("meta", {}))
        return policy

    @classmethod
    def pretrained(cls, name: str | None = None) -> InstanceGraspPolicy:
        """A shipped instance-grasping policy, learned by Algorithm 1 without labels on the shipped 64 px grasp2vec
        model: ``name`` is one of :data:`PRETRAINED_POLICIES` (default :data:`DEFAULT_POLICY`, the best measured;
        its figures are in the README and ``docs/ablation.md``).

        Raises:
            ValueError: an unknown ``name``.
            g2v_sb3.weights.ArchivedWeightsError: a policy that left the wheel in 1.0.0, outside a checkout.
        """
        name = DEFAULT_POLICY if name is None else name
        if name not in PRETRAINED_POLICIES:
            raise ValueError(f"name={name!r}: expected one of {sorted(PRETRAINED_POLICIES)}")
        weights, overrides = PRETRAINED_POLICIES[name]
        saved = cls.load(existing_weight_path(weights))
        settings = {"jitter": saved.jitter, "jitter_scale": saved.jitter_scale, "proposer": saved.proposer,
                    "hold_weight": saved.hold_weight, "rule": saved.rule,
                    "grasp_critic": saved.grasp_critic_name or saved.grasp_critic, **overrides}
        policy = cls(saved.critic, saved.model, saved.cem_samples, saved.cem_elites, saved.cem_iterations,
                     saved.seed, saved.selection, saved.n_proposals, **settings)
        policy.meta = {**saved.meta, "pretrained": name}
        return policy

    meta: dict[str, Any] = {}  # noqa: RUF012 - replaced per instance by load


__all__ = ["CONDITIONINGS", "DEFAULT_POLICY", "GOAL_ENCODERS", "PRETRAINED_POLICIES", "PROPOSERS", "SCENES",
           "SELECTIONS", "GoalGraspCritic", "InstanceGraspPolicy", "OwnSceneTower", "PooledGoalEncoder"]
