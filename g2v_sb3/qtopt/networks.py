"""The QT-Opt critic: a scene-image tower, an action (and goal) merged in the middle, then a small head.

The layout follows tensor2robot's ``Grasping44FlexibleGraspParams`` (anchors.md section 3.1), shrunk for 64 px
images on a CPU: convs and pooling down to an ``h x w`` grid (8 x 8 for 64 px); the action embedded by an FC and
broadcast-added over that grid; more convs, flatten, two FCs and one output. Two changes, both cheap:

- Coordinate channels (CoordConv) are concatenated to the grid before the merge, so that the head can compare an
  action's workspace position with where things are in the image (a top-down grasp pose is a position); a plain
  conv stack is translation-equivariant and would have to learn positions from the padding.
- The post-merge part runs once per (state, action) pair, which is ``B x N`` pairs in the cross-entropy method; it
  uses 1x1 convs, so a CEM over 64 samples costs little more than the state tower, which runs once per state.

A goal enters where the action does: a goal vector (a frozen grasp2vec ``phi_o(g)``, or the output of this
network's own goal-image CNN) goes through an MLP and is broadcast-added to the grid, so that the post-merge convs
can match the goal against every location (tensor2robot's ``goal_spatial_fn`` hook, in additive form).
"""

from __future__ import annotations

import torch
from torch import nn

#: How the post-merge grid becomes one output (see :class:`QNetwork`).
ACTION_READOUTS = ("dense", "spatial")


def _conv_out(size: int, kernel: int, stride: int, padding: int) -> int:
    return (size + 2 * padding - kernel) // stride + 1


class GoalImageEncoder(nn.Module):
    """A small CNN that turns a goal (outcome) image into a vector.

    Args:
        image_shape: ``(C, H, W)`` of the goal image.
        n_channels: convolution width.
        out_dim: size of the output vector.
    """

    def __init__(self, image_shape: tuple[int, int, int], n_channels: int = 32, out_dim: int = 64) -> None:
        super().__init__()
        c, h, w = image_shape
        self.convs = nn.Sequential(
            nn.Conv2d(c, n_channels, 5, stride=2, padding=2), nn.ReLU(),
            nn.Conv2d(n_channels, n_channels, 3, stride=2, padding=1), nn.ReLU(),
            nn.Conv2d(n_channels, n_channels, 3, stride=2, padding=1), nn.ReLU(),
        )
        for k, s, p in ((5, 2, 2), (3, 2, 1), (3, 2, 1)):
            h, w = _conv_out(h, k, s, p), _conv_out(w, k, s, p)
        self.fc = nn.Sequential(nn.Flatten(), nn.Linear(n_channels * h * w, out_dim), nn.ReLU())
        self.out_dim = out_dim

    def forward(self, goal: torch.Tensor) -> torch.Tensor:
        """``[B, C, H, W]`` float images in [0, 1] to ``[B, out_dim]``."""
        return self.fc(self.convs(goal))


class QNetwork(nn.Module):
    """One QT-Opt critic ``Q(s, a, g)``; returns the pre-activation output (a logit for a sigmoid Q).

    Use :meth:`encode` once per state and :meth:`head` for any number of actions per state; ``forward`` does both
    for one action per state.

    Args:
        image_shape: ``(C, H, W)`` of the scene image (H and W at least 16).
        action_dim: size of the (scaled) action vector.
        goal_image_shape: ``(C, H, W)`` when the goal is an image that this network encodes itself.
        goal_vector_dim: size of the goal vector when the goal comes as a vector (e.g. a frozen embedding).
        n_channels: convolution width.
        n_hidden: width of the action/goal embeddings and of the FC layers.
        action_readout: ``"dense"``: the post-merge grid is flattened into two FCs (QT-Opt's head). ``"spatial"``:
            1x1 convs give one value per grid cell, and the output is their average weighted by a softmax over
            cells that an MLP computes from the action alone (for a pose action, the cells its grasp position
            points at: ``Q(s, a) = sum_c w_c(a) v_c(s, a)``).
        feature_input: the "image" is a feature map from a frozen encoder (any size): the tower is a 1x1 and a
            3x3 conv at that grid, instead of the strided image tower.
        state_dim: size of a low-dimensional state vector read beside the image (the gripper's height and
            closed flag, as QT-Opt's critic reads them): an MLP of it is broadcast-added to the grid, as a goal
            vector is; 0 for none.

    Raises:
        ValueError: for an image smaller than 16 px, or both goal kinds at once.
    """

    def __init__(
        self,
        image_shape: tuple[int, int, int],
        action_dim: int,
        goal_image_shape: tuple[int, int, int] | None = None,
        goal_vector_dim: int = 0,
        n_channels: int = 32,
        n_hidden: int = 64,
        action_readout: str = "dense",
        feature_input: bool = False,
        state_dim: int = 0,
    ) -> None:
        super().__init__()
        if action_readout not in ACTION_READOUTS:
            raise ValueError(f"action_readout={action_readout!r}: expected one of {ACTION_READOUTS}")
        c, h, w = image_shape
        min_side = 1 if feature_input else 16
        if min(h, w) < min_side:
            raise ValueError(f"scene input of shape {image_shape}: expected (C, H, W) with H, W >= {min_side}")
        if isinstance(state_dim, bool) or not isinstance(state_dim, int) or state_dim < 0:
            raise ValueError(f"state_dim={state_dim!r}: expected an integer >= 0")
        if goal_image_shape is not None and goal_vector_dim:
            raise ValueError("goal_image_shape and goal_vector_dim both given: expected at most one kind of goal")
        if feature_input:
            # A frozen encoder's feature map (e.g. grasp2vec's phi_spatial): project it, keep its grid.
            self.tower = nn.Sequential(
                nn.Conv2d(c, n_channels, 1), nn.ReLU(),
                nn.Conv2d(n_channels, n_channels, 3, padding=1), nn.ReLU(),
            )
            gh, gw = h, w
        else:
            # State tower: 64 px -> 32 (stride-2 conv) -> 16 (pool) -> 8 (pool).
            self.tower = nn.Sequential(
                nn.Conv2d(c, n_channels, 5, stride=2, padding=2), nn.ReLU(),
                nn.MaxPool2d(2),
                nn.Conv2d(n_channels, n_channels, 3, padding=1), nn.ReLU(),
                nn.Conv2d(n_channels, n_channels, 3, padding=1), nn.ReLU(),
                nn.MaxPool2d(2),
                nn.Conv2d(n_channels, n_channels, 3, padding=1), nn.ReLU(),
            )
            gh, gw = _conv_out(h, 5, 2, 2) // 4, _conv_out(w, 5, 2, 2) // 4
        ys, xs = torch.meshgrid(torch.linspace(-1.0, 1.0, gh), torch.linspace(-1.0, 1.0, gw), indexing="ij")
        self.coords: torch.Tensor
        self.register_buffer("coords", torch.stack([xs, ys])[None], persistent=False)  # [1, 2, gh, gw]
        self.merge = nn.Conv2d(n_channels + 2, n_channels, 1)
        self.action_fc = nn.Sequential(nn.Linear(action_dim, n_hidden), nn.ReLU(), nn.Linear(n_hidden, n_channels))
        self.goal_encoder = GoalImageEncoder(goal_image_shape, n_channels, n_hidden) if goal_image_shape else None
        goal_in = n_hidden if goal_image_shape else goal_vector_dim
        self.goal_fc = (
            nn.Sequential(nn.Linear(goal_in, n_hidden), nn.ReLU(), nn.Linear(n_hidden, n_channels)) if goal_in else None
        )
        self.state_fc = (
            nn.Sequential(nn.Linear(state_dim, n_hidden), nn.ReLU(), nn.Linear(n_hidden, n_channels)) if state_dim
            else None
        )
        self.state_dim = state_dim
        self.action_readout = action_readout
        post_convs = [
            nn.ReLU(),
            nn.Conv2d(n_channels, n_channels, 1), nn.ReLU(),
            nn.Conv2d(n_channels, n_channels, 1), nn.ReLU(),
        ]
        if action_readout == "dense":
            self.post = nn.Sequential(
                *post_convs,
                nn.Flatten(),
                nn.Linear(n_channels * gh * gw, n_hidden), nn.ReLU(),
                nn.Linear(n_hidden, n_hidden), nn.ReLU(),
                nn.Linear(n_hidden, 1),
            )
        else:
            # Per-location values, read out at the grid cells the action points at.
            self.post = nn.Sequential(*post_convs, nn.Conv2d(n_channels, 1, 1))
            self.action_attention = nn.Sequential(
                nn.Linear(action_dim, n_hidden), nn.ReLU(), nn.Linear(n_hidden, gh * gw),
            )
        self.action_dim = action_dim
        self.is_goal_conditioned = self.goal_fc is not None

    def encode(self, scene: torch.Tensor, goal: torch.Tensor | None = None,
               state: torch.Tensor | None = None) -> torch.Tensor:
        """State (and goal) features, computed once per state.

        Args:
            scene: ``[B, C, H, W]`` float images in [0, 1].
            goal: ``[B, C, H, W]`` goal images or ``[B, D]`` goal vectors, as the network was built for.
            state: ``[B, state_dim]`` low-dimensional state, for a network built with ``state_dim``.

        Returns:
            ``[B, n_channels, h, w]`` features, before the action is added.
        """
        x = self.tower(scene)
        x = self.merge(torch.cat([x, self.coords.expand(x.shape[0], -1, -1, -1)], dim=1))
        if self.goal_fc is not None:
            if goal is None:
                raise ValueError("a goal-conditioned QNetwork called without a goal")
            g = self.goal_encoder(goal) if self.goal_encoder is not None else goal
            x = x + self.goal_fc(g)[:, :, None, None]
        if self.state_fc is not None:
            if state is None or state.shape[-1] != self.state_dim:
                raise ValueError(f"a QNetwork built with state_dim={self.state_dim} called with state of shape "
                                 f"{None if state is None else tuple(state.shape)}: expected [B, {self.state_dim}]")
            x = x + self.state_fc(state)[:, :, None, None]
        elif state is not None:
            raise ValueError(f"a QNetwork built without a state called with state of shape {tuple(state.shape)}")
        return x

    def head(self, features: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Outputs for ``N`` actions per state.

        Args:
            features: ``[B, C, h, w]`` from :meth:`encode`.
            actions: ``[B, N, action_dim]`` scaled actions.

        Returns:
            ``[B, N]`` pre-activation outputs.
        """
        b, n, _ = actions.shape
        merged = features[:, None] + self.action_fc(actions)[..., None, None]  # [B, N, C, h, w]
        out = self.post(merged.reshape(b * n, *features.shape[1:]))
        if self.action_readout == "dense":
            return out.reshape(b, n)
        weights = torch.softmax(self.action_attention(actions), dim=-1)  # [B, N, h*w]
        return (out.reshape(b, n, -1) * weights).sum(-1)

    def forward(self, scene: torch.Tensor, actions: torch.Tensor, goal: torch.Tensor | None = None,
                state: torch.Tensor | None = None) -> torch.Tensor:
        """``[B]`` outputs for one ``[B, action_dim]`` action per state."""
        return self.head(self.encode(scene, goal, state), actions[:, None])[:, 0]
