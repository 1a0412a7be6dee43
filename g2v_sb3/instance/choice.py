"""How an instance-grasping policy picks one of the grasp critic's candidates: the goal's evidence as a gate, then
the grasp most likely to hold.

Three numbers describe each candidate ``k`` of a bin for a goal ``g``:

- ``Q_k``: the learned goal-conditioned critic's probability that grasping there fetches ``g``
  (:class:`~g2v_sb3.instance.critic.GoalGraspCritic`);
- ``P_k``: the grasp critic's probability that the grasp holds anything
  (:class:`~g2v_sb3.instance.grasp_critic.GraspCritic`);
- ``H_k``: grasp2vec's heatmap of ``g`` at the candidate's pixel, read as the localiser reads it: the heatmap's
  part above half its peak (the peak's blob), scaled to [0, 1] and blurred over 3 x 3 pixels
  (:func:`blob_values`; 0 off the blob).

A :class:`ChoiceRule` first keeps the candidates that the goal's evidence allows, then takes the best score among
them:

- ``q_margin``: keep the candidates whose ``Q`` is within ``q_margin`` of the best ``Q`` (None: no Q gate);
- ``heat_gate``: keep the candidates on the heatmap's blob (``H > 0``); where none is, the gate is dropped;
- the score is ``log P + q_power * log Q + heat_power * log H`` (a power of 0 leaves that factor out).

The rules measured before are members of the family: the shipped ``row8_fast`` (``log Q + 0.5 log P``) is
``ChoiceRule(q_power=2)``, the localiser's first grasp (``LocalisingGrasper(planner="critic")``) is
``ChoiceRule(heat_gate=True, heat_power=1)``. Ties go to the higher ``Q``, then to the candidate listed first.

Example:
    >>> import numpy as np
    >>> rule = ChoiceRule(q_margin=0.2)
    >>> q, p, h = np.array([0.9, 0.8, 0.3]), np.array([0.5, 0.9, 0.99]), np.zeros(3)
    >>> rule.choose(q, p, h)  # the third holds best but is outside the Q gate
    1
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import torch

#: Floor of the probabilities and heat values whose logarithms a score takes (a zero factor stays the lowest).
EPS = 1e-6


@dataclass(frozen=True)
class ChoiceRule:
    """A gate on the goal's evidence, then the best score (see the module docstring).

    Args:
        q_margin: keep candidates with ``Q >= max Q - q_margin`` (probability points, >= 0); None: no Q gate.
        heat_gate: keep only candidates on the goal heatmap's blob (dropped where that leaves none).
        q_power: the exponent of ``Q`` in the score (>= 0).
        heat_power: the exponent of ``H`` in the score (>= 0).
        dense_parents: perturb the rule's best this many candidates (turned and shifted:
            :func:`~g2v_sb3.instance.grasp_critic.perturbed_inputs`, each with its parent's ``H`` and its own ``Q``
            and ``P``), then choose again among all (0: the candidates as planned).
    """

    q_margin: float | None = None
    heat_gate: bool = False
    q_power: float = 0.0
    heat_power: float = 0.0
    dense_parents: int = 0

    def __post_init__(self) -> None:
        d = self.dense_parents
        if isinstance(d, bool) or not isinstance(d, int) or d < 0:
            raise ValueError(f"dense_parents={d!r}: expected an integer >= 0")
        for name in ("q_power", "heat_power"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or value < 0:
                raise ValueError(f"{name}={value!r}: expected a finite number >= 0")
        m = self.q_margin
        if m is not None and (isinstance(m, bool) or not isinstance(m, (int, float)) or not np.isfinite(m) or m < 0):
            raise ValueError(f"q_margin={m!r}: expected None or a finite number >= 0")
        if not isinstance(self.heat_gate, bool):
            raise ValueError(f"heat_gate={self.heat_gate!r}: expected True or False")

    @property
    def needs_heat(self) -> bool:
        """Whether the rule reads the heatmap."""
        return self.heat_gate or self.heat_power > 0

    def to_dict(self) -> dict[str, Any]:
        """The settings (what a policy file stores)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, settings: dict[str, Any]) -> ChoiceRule:
        """:meth:`to_dict`'s inverse; an unknown key is an error naming it."""
        unknown = set(settings) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise ValueError(f"choice rule settings {sorted(unknown)}: expected only "
                             f"{[f.name for f in dataclasses.fields(cls)]}")
        return cls(**settings)

    def name(self) -> str:
        """A short name of the settings, e.g. ``qgate0.2_heat_q1``."""
        parts = [] if self.q_margin is None else [f"qgate{self.q_margin:g}"]
        parts += ["heatgate"] if self.heat_gate else []
        parts += [f"q{self.q_power:g}"] if self.q_power else []
        parts += [f"h{self.heat_power:g}"] if self.heat_power else []
        parts += [f"dense{self.dense_parents}"] if self.dense_parents else []
        return "_".join(parts) or "hold"

    def allowed(self, q: np.ndarray, heat: np.ndarray) -> np.ndarray:
        """``[K]`` bool: the candidates the gates keep (never none, for ``K`` >= 1)."""
        q, heat = np.asarray(q, np.float64), np.asarray(heat, np.float64)
        keep = np.ones(q.shape, bool)
        if self.heat_gate and (heat > 0).any():
            keep &= heat > 0
        if self.q_margin is not None:
            keep &= q >= q[keep].max() - self.q_margin
        return keep

    def scores(self, q: np.ndarray, p_hold: np.ndarray, heat: np.ndarray) -> np.ndarray:
        """``[K]`` scores, ``-inf`` where a gate drops the candidate."""
        q, p, h = (np.asarray(a, np.float64) for a in (q, p_hold, heat))
        if not (q.shape == p.shape == h.shape and q.ndim == 1):
            raise ValueError(f"q, p_hold, heat of shapes {q.shape}, {p.shape}, {h.shape}: expected three [K] arrays")
        score = np.log(np.clip(p, EPS, 1.0))
        if self.q_power:
            score = score + self.q_power * np.log(np.clip(q, EPS, 1.0))
        if self.heat_power:
            score = score + self.heat_power * np.log(np.clip(h, EPS, None))
        return np.where(self.allowed(q, h), score, -np.inf)

    def choose(self, q: np.ndarray, p_hold: np.ndarray, heat: np.ndarray) -> int:
        """The chosen candidate's index: the best score, ties to the higher ``Q``, then the first listed.

        Raises:
            ValueError: no candidates, or arrays of different shapes.
        """
        if np.asarray(q).size == 0:
            raise ValueError("no candidates to choose among")
        s = self.scores(q, p_hold, heat)
        q = np.asarray(q, np.float64)
        order = np.lexsort((np.arange(s.size), -q, -s))  # last key first: score, then Q, then position
        return int(order[0])


def hot_map(weights: np.ndarray) -> np.ndarray:
    """The blob's weights ``(H, W)`` (>= 0, the heatmap above half its peak) divided by their maximum and blurred over
    3 x 3 pixels: how the localiser weighs a candidate at a pixel (all 0 where no weight is positive).
    """
    weights = np.asarray(weights)
    if weights.max() <= 0:
        return np.zeros(weights.shape, np.float32)
    return cv2.blur((weights / weights.max()).astype(np.float32), (3, 3))


def blob_values(heat: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """``[K]``: the heatmap's peak blob at ``[K, 2]`` (row, col) pixels, as the localiser weighs candidates: the part
    of ``heat`` ``(H, W)`` above half its maximum, through :func:`hot_map`.
    """
    heat = np.asarray(heat, np.float64)
    pixels = np.asarray(pixels, np.int64).reshape(-1, 2)
    hot = hot_map(np.clip(heat - 0.5 * heat.max(), 0.0, None))
    return hot[pixels[:, 0], pixels[:, 1]].astype(np.float64)


@torch.no_grad()
def goal_heatmap(model: Any, spatial: torch.Tensor, goal: np.ndarray, image_size: tuple[int, int]) -> np.ndarray:
    """``(H, W)`` grasp2vec's heatmap of the goal vector ``goal`` ``(D,)`` over a scene's ``phi_spatial`` map
    ``[1, D, h, w]`` (:meth:`~g2v_sb3.representation.embedding.Grasp2Vec.scene_spatial`), on the image's pixel grid.
    """
    from g2v_sb3.representation.embedding import upsample_heatmap

    query = torch.as_tensor(np.asarray(goal, np.float64), dtype=spatial.dtype)
    cells = torch.einsum("d,bdhw->bhw", query, spatial)
    return upsample_heatmap(cells, image_size, model.config.scene.stride)[0].cpu().numpy()


@torch.no_grad()
def candidate_evidence(policy: Any, scene: np.ndarray, goal_image: np.ndarray | None, actions: np.ndarray,
                       pixels: np.ndarray, goal_vector: np.ndarray | None = None
                       ) -> tuple[np.ndarray, np.ndarray]:
    """``(Q, H)`` of ``[K, 3]`` pose actions at ``[K, 2]`` pixels in one ``(S, S, 3)`` scene for a goal: ``policy``
    (an :class:`~g2v_sb3.instance.critic.InstanceGraspPolicy`) gives ``Q``; ``H`` is the heatmap of the goal's unit
    ``phi_o`` (or of ``goal_vector``, e.g. a composite goal's mean embedding) at the pixels.
    """
    scene_input = policy.scene_input(np.asarray(scene)[None])
    conditioning = policy.critic.conditioning
    goal = None if conditioning == "none" or goal_image is None else np.asarray(goal_image)[None]
    vec = None if goal_vector is None or conditioning != "embedding" else np.asarray(goal_vector)[None]
    goal_input = policy.goal_input(goal, vec)
    features = policy.critic.encode(scene_input, goal_input)
    acts = torch.as_tensor(np.asarray(actions, np.float32))[None]
    q = torch.sigmoid(policy.critic.head(features, acts))[0].double().numpy()
    query = goal_vector if goal_vector is not None else policy.unit_embedding(np.asarray(goal_image)[None])[0]
    spatial = scene_input if policy.critic.scene == "grasp2vec" else policy.model.scene_spatial(np.asarray(scene)[None])
    heat = goal_heatmap(policy.model, spatial, query, np.asarray(scene).shape[:2])
    return q, blob_values(heat, pixels)


def rule_grasp(policy: Any, env: Any, observation: dict[str, np.ndarray], info: dict[str, Any],
               goal_vector: np.ndarray | None = None) -> np.ndarray | None:
    """The pose action ``policy.rule`` picks among all of the grasp critic's candidates for the observation's goal
    (or ``goal_vector``); None where the bin has no candidate (the caller falls back to its proposals).
    """
    from g2v_sb3.instance.depth_grasp import depth_points
    from g2v_sb3.instance.grasp_critic import bin_inputs, perturbed_inputs

    if "scene_depth" not in info:
        raise ValueError("info without 'scene_depth': make the env with depth=True (the candidates read the depth "
                         "image)")
    base, rule = env.unwrapped, policy.rule
    depth, calibration = info["scene_depth"], info["scene_calibration"]
    points = depth_points(depth, calibration)
    candidates, crops, scalars = bin_inputs(depth, calibration, base.pose_workspace, scene=points)
    if not candidates:
        return None
    p_hold = policy.grasp_critic.probabilities(crops, scalars)
    actions = np.stack([base.pose_action(c.plan.x, c.plan.y, c.plan.yaw) for c in candidates]).astype(np.float32)
    pixels = np.asarray([c.plan.seed_pixel for c in candidates])
    scene, goal_image = observation["observation"], observation.get("desired_goal")
    q, heat = candidate_evidence(policy, scene, goal_image, actions, pixels, goal_vector)
    if rule.dense_parents == 0:
        return actions[rule.choose(q, p_hold, heat)]
    parents = np.argsort(-rule.scores(q, p_hold, heat), kind="stable")[:rule.dense_parents]
    made, crops_d, scalars_d = perturbed_inputs(depth, calibration, base.pose_workspace,
                                                [candidates[i] for i in parents], len(candidates), scene=points)
    owners = np.repeat(parents, len(made) // len(parents))
    actions_d = np.stack([base.pose_action(c.plan.x, c.plan.y, c.plan.yaw) for c in made]).astype(np.float32)
    q_d = candidate_evidence(policy, scene, goal_image, actions_d, pixels[owners], goal_vector)[0]
    every = np.concatenate([actions, actions_d])
    pick = rule.choose(np.concatenate([q, q_d]), np.concatenate([p_hold, policy.grasp_critic.probabilities(
        crops_d, scalars_d)]), np.concatenate([heat, heat[owners]]))
    return every[pick]


__all__ = ["EPS", "ChoiceRule", "blob_values", "candidate_evidence", "goal_heatmap", "hot_map", "rule_grasp"]
