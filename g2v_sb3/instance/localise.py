"""Instance grasping with no policy training (Jang et al. 2018, "Real-world instance grasping"): find the goal in
the scene with grasp2vec's heatmap, grasp the object there, keep it if its outcome embedding is close to the
goal's, else drop it back and try again.

Each attempt: the heatmap ``phi_o(g) . phi_spatial(s)`` of the goal embedding over the scene image; its peak's
blob; a top-down grasp there chosen from the depth image alone (the default ``planner="critic"``: of the depth
segments' candidates (:mod:`.depth_grasp`), the one the grasp critic most expects to hold, weighted by the
heatmap; ``"depth"``: the object points around the peak, weighted by the heatmap, give the centre and the yaw);
the env's pose-control grasp; then
``cos(phi_o(outcome), goal)``: kept at ``threshold`` or above, else the env drops the object back
(``reset(options={"same_goal": True})``) and the next attempt starts from the new scene, its heatmap steered away
from what was dropped. A grasp that held nothing is retried nearby with the gripper turned (the world is
deterministic: the same plan would fail the same way).

Example:
    >>> import gymnasium as gym
    >>> import g2v_envs  # noqa: F401
    >>> from g2v_sb3 import Grasp2Vec
    >>> env = gym.make("g2v/KukaInstanceGrasp-v0", control="pose", depth=True, n_objects=3)
    >>> obs, info = env.reset(seed=0)
    >>> trial = LocalisingGrasper(Grasp2Vec.pretrained()).run(env, obs, info)
    >>> 1 <= trial.n_attempts <= 5, trial.success == (trial.kept and info["goal_object"] in trial.held_objects)
    (True, True)
    >>> env.close()
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from g2v_sb3.instance.choice import hot_map
from g2v_sb3.instance.depth_grasp import DepthPoints, GraspPlan, across, depth_points, plan_grasp
from g2v_sb3.instance.goal_checks import check_goal_images, check_goal_vectors
from g2v_sb3.instance.grasp_critic import GraspCritic, bin_inputs, load_critic
from g2v_sb3.instance.outcome_check import colour_overlap, goal_gone, keep_score
from g2v_sb3.representation.embedding import Grasp2Vec, upsample_heatmap

#: The paper's keep threshold on the cosine of the outcome's and the goal's embeddings.
DEFAULT_THRESHOLD = 0.7
#: Grasps per trial (the paper's 40 time steps of closed-loop control; here one pose grasp an attempt).
DEFAULT_MAX_ATTEMPTS = 5
#: Object points within this distance (metres) of the heatmap's peak give the grasp (measured: 2.5 cm grasps
#: better than 3.5 cm, which reaches into neighbours).
OBJECT_RADIUS = 0.025
#: Weight of the dropped outcomes' embeddings taken off the goal's for later heatmaps (on 150 paired novel trials:
#: 0.5 fetched 73.3 % against 70.0 % without and 68.7 % at 1.0; ``benchmarks/localise_grasp.py`` compares on 300).
DEFAULT_AVOID_REJECTED = 0.5
#: A plan this close (metres) to a grasp that held nothing is turned and shifted before it is tried again.
RETRY_RADIUS = 0.02
PLANNERS = ("depth", "heatmap", "critic")
#: The keep checks of :class:`LocalisingGrasper`.
KEEP_CHECKS = ("colour_gone", "cosine")
#: Its default since 1.2.0 (``"cosine"`` at 0.7 before): on the same evaluation trials it kept the goal within 5 grasps
#: in 96.0 / 90.0 % of them (seen / novel) and the wrong object in 0.3 / 5.0 %, against 94.3 / 83.3 and 1.7 / 11.7
#: (``benchmarks/studies/keep_checks.py``: chosen and calibrated on tuning bins).
DEFAULT_KEEP_CHECK = "colour_gone"
#: The planner of :class:`LocalisingGrasper` (since 1.0.0; ``"depth"`` before): the grasp critic's candidate on
#: the heatmap's blob that most likely holds. With the default embedding and the cosine check of then it fetched
#: 94.3 / 83.3 % within 5 grasps (seen / novel objects), where ``"depth"`` fetched 92.3 / 83.3 %; its first grasp
#: held the goal 69.5 / 53.0 % of the time, the depth planner's 63.4 / 50.0 % (docs/history.md).
DEFAULT_PLANNER = "critic"


@dataclass(frozen=True)
class Attempt:
    """One grasp of a trial.

    Attributes:
        plan: where and how it grasped.
        action: the pose action sent to the env.
        heatmap: ``(H, W)`` the goal's heatmap on the scene image it was planned on (upsampled).
        scene: ``(H, W, 3)`` that scene image.
        calibration: the scene camera's calibration for it.
        grasp_success: the gripper held something.
        held_objects: what the env says rose (simulation truth: evaluation only, never read by the method).
        seed_object: the object under the heatmap's peak (from the env's ``pregrasp_mask``; evaluation only), or
            -1 where the peak fell on no object.
        outcome: ``(h, w, 3)`` outcome image.
        similarity: cosine of the outcome's embedding and the goal's (NaN after a grasp that held nothing).
        kept: the keep check passed (the grasper's ``keep_check``); the trial ended with this object.
        scene_depth: ``(H, W)`` the depth image it was planned on.
        colour: the overlap of the outcome's and the goal's colours
            (:func:`~g2v_sb3.instance.outcome_check.colour_overlap`; the best of several goal images; NaN after a
            grasp that held nothing).
        gone: the share of the goal's heatmap peak that left the bin with the grasp
            (:func:`~g2v_sb3.instance.outcome_check.goal_gone`; NaN after a grasp that held nothing).
    """

    plan: GraspPlan
    action: np.ndarray
    heatmap: np.ndarray
    scene: np.ndarray
    calibration: Any
    grasp_success: bool
    held_objects: tuple[int, ...]
    seed_object: int
    outcome: np.ndarray
    similarity: float
    kept: bool
    scene_depth: np.ndarray | None = None
    colour: float = float("nan")
    gone: float = float("nan")


@dataclass(frozen=True)
class Trial:
    """A trial's attempts and its result against the goal objects (simulation truth, for evaluation).

    Attributes:
        attempts: in order.
        goal_objects: the objects that count as the goal (one, or two for a composite goal).
    """

    attempts: tuple[Attempt, ...]
    goal_objects: tuple[int, ...]

    @property
    def n_attempts(self) -> int:
        """Grasps made."""
        return len(self.attempts)

    @property
    def held_objects(self) -> tuple[int, ...]:
        """What the last attempt lifted."""
        return self.attempts[-1].held_objects if self.attempts else ()

    @property
    def kept(self) -> bool:
        """The last attempt was kept."""
        return bool(self.attempts and self.attempts[-1].kept)

    @property
    def success(self) -> bool:
        """A kept grasp lifted a goal object."""
        return self.success_within(self.n_attempts)

    @property
    def wrong_kept(self) -> bool:
        """A kept grasp lifted no goal object."""
        return self.wrong_within(self.n_attempts)

    def _first_kept(self, n: int, threshold: float | None) -> Attempt | None:
        for a in self.attempts[:n]:
            if a.grasp_success and (a.kept if threshold is None else a.similarity >= threshold):
                return a
        return None

    def _hits_goal(self, a: Attempt) -> bool:
        return bool(set(a.held_objects) & set(self.goal_objects))

    def success_within(self, n: int, threshold: float | None = None) -> bool:
        """Whether the trial, cut after ``n`` attempts, and kept at ``threshold`` (None: as run) would succeed:
        the first attempt whose similarity reaches the threshold (the cosine check) lifted a goal object. Only
        meaningful for a cosine check run at a threshold at or below it (a higher one would have stopped later).
        """
        a = self._first_kept(n, threshold)
        return a is not None and self._hits_goal(a)

    def wrong_within(self, n: int, threshold: float | None = None) -> bool:
        """Like :meth:`success_within`, for a kept grasp of no goal object."""
        a = self._first_kept(n, threshold)
        return a is not None and not self._hits_goal(a)


class LocalisingGrasper:
    """Localise with grasp2vec, grasp, check, retry: instance grasping from the embedding alone.

    It reads, per attempt, only the scene image, the depth image and the camera calibration in ``info``, and the
    outcome image; object identities are read only to score the trial.

    Args:
        model: the grasp2vec model (scene tower for the heatmap, outcome tower for the check), in eval mode; its
            scene size must be the env's.
        threshold: keep a grasp whose outcome's cosine with the goal reaches this (the paper's 0.7); None keeps
            the first grasp that holds something.
        max_attempts: grasps per trial.
        planner: ``"critic"`` (the default, :data:`DEFAULT_PLANNER`: of the depth segments' candidates, the one
            with the highest product of the grasp critic's probability that it holds and the heatmap's height at
            it, relative to the peak; candidates like a grasp that held nothing are left out; with none on the
            blob, as ``"depth"``), ``"depth"`` (the object points near the heatmap's peak, weighted by the
            heatmap, give centre and yaw) or ``"heatmap"`` (the peak's 3-D point, the yaw from the heatmap blob's
            principal axis).
        critic: the grasp-success critic of ``planner="critic"`` (default: the shipped one).
        avoid_rejected: after the check drops an object, later heatmaps of the trial use the goal vector minus
            this weight times the mean of the dropped outcomes' unit embeddings (scaled to the goal's norm), so
            that the peak leaves an object already judged wrong (it went back into the bin); 0 turns it off.
        check_model: another grasp2vec model whose outcome tower makes the keep check (the cosine of its
            embeddings of the outcome and the goal image); None: ``model``'s. One model may localise better and
            another check better (a check whose threshold, calibrated on seen objects, holds on novel ones).
        hold_power: the critic planner scores a candidate by ``P(hold) ** hold_power`` times the heatmap's height
            at it (1: the product; larger: a candidate that holds more often, a little off the peak, wins more).
        keep_check: ``"colour_gone"`` (the default since 1.2.0, :data:`DEFAULT_KEEP_CHECK`: keep a grasp whose
            outcome shows the goal's colours and that took the goal's heatmap peak out of the bin,
            :func:`~g2v_sb3.instance.outcome_check.keep_score`) or ``"cosine"`` (the paper's: the cosine of the
            outcome's and the goal's embeddings reaches ``threshold``). ``threshold=None`` keeps the first grasp that
            holds something, whatever the check.
    """

    def __init__(self, model: Grasp2Vec, threshold: float | None = DEFAULT_THRESHOLD,
                 max_attempts: int = DEFAULT_MAX_ATTEMPTS, planner: str = DEFAULT_PLANNER,
                 avoid_rejected: float = DEFAULT_AVOID_REJECTED, critic: GraspCritic | None = None,
                 check_model: Grasp2Vec | None = None, hold_power: float = 1.0,
                 keep_check: str = DEFAULT_KEEP_CHECK) -> None:
        for name, m in (("model", model), ("check_model", check_model)):
            if not isinstance(m, Grasp2Vec) and not (name == "check_model" and m is None):
                raise ValueError(f"{name}={m!r}: expected a Grasp2Vec model (e.g. Grasp2Vec.pretrained())")
        if threshold is not None and not (np.isfinite(threshold) and -1.0 <= threshold <= 1.0):
            raise ValueError(f"threshold={threshold!r}: expected None or a cosine in [-1, 1]")
        if isinstance(max_attempts, bool) or not isinstance(max_attempts, int) or max_attempts < 1:
            raise ValueError(f"max_attempts={max_attempts!r}: expected an integer >= 1")
        if planner not in PLANNERS:
            raise ValueError(f"planner={planner!r}: expected one of {PLANNERS}")
        self.model = model.eval()
        self.threshold = threshold
        self.max_attempts = max_attempts
        self.planner = planner
        if not (np.isfinite(avoid_rejected) and avoid_rejected >= 0.0):
            raise ValueError(f"avoid_rejected={avoid_rejected!r}: expected a weight >= 0")
        self.avoid_rejected = float(avoid_rejected)
        if not (np.isfinite(hold_power) and hold_power > 0.0):
            raise ValueError(f"hold_power={hold_power!r}: expected an exponent > 0")
        self.hold_power = float(hold_power)
        if keep_check not in KEEP_CHECKS:
            raise ValueError(f"keep_check={keep_check!r}: expected one of {KEEP_CHECKS}")
        if keep_check != "cosine" and check_model is not None:
            raise ValueError(f"check_model with keep_check={keep_check!r}: a check model makes the cosine check; "
                             "pass keep_check='cosine'")
        self.keep_check = keep_check
        self.critic = critic if critic is not None or planner != "critic" else load_critic()
        self.check_model = check_model.eval() if check_model is not None else None

    # -- embedding ------------------------------------------------------------------------------------------
    @torch.no_grad()
    def goal_embedding(self, goal_images: np.ndarray | Sequence[np.ndarray]) -> np.ndarray:
        """The goal vector of one goal image ``(H, W, 3)``, or the mean of several unit embeddings (a composite
        goal: the paper averages two goals' embeddings).
        """
        return _mean_unit(self.model, goal_images)

    def check_embedding(self, goal_images: np.ndarray | Sequence[np.ndarray]) -> np.ndarray:
        """:meth:`goal_embedding` by the check's model (``check_model``, else ``model``): what outcomes are
        compared with.
        """
        return _mean_unit(self.check_model or self.model, goal_images)

    def unit_outcome(self, outcome: np.ndarray) -> np.ndarray:
        """``phi_o(outcome)``, normalised."""
        return self.goal_embedding(outcome)

    def similarity(self, outcome: np.ndarray, goal: np.ndarray) -> float:
        """Cosine of the check model's ``phi_o(outcome)`` and the goal vector (:meth:`check_embedding`)."""
        return _cosine(self.check_embedding(outcome), goal)

    @torch.no_grad()
    def heatmap(self, scene: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """``(H, W)`` the goal vector's dot product with every cell of ``phi_spatial(scene)``, on the pixel grid."""
        goal = self._goal_vector(goal)
        spatial = self.model.scene_spatial(np.asarray(scene)[None])  # [1, D, h, w]
        query = torch.as_tensor(goal, dtype=spatial.dtype, device=spatial.device)
        cells = torch.einsum("d,bdhw->bhw", query, spatial)
        return upsample_heatmap(cells, scene.shape[:2], self.model.config.scene.stride)[0].cpu().numpy()

    def _goal_vector(self, goal: Any) -> np.ndarray:
        """``goal`` as one float ``(D,)`` vector of the model's width, finite (else a ValueError naming it)."""
        vectors = check_goal_vectors(goal, self.model.embedding_dim)
        if vectors.shape[0] != 1:
            raise ValueError(f"goal vector of shape {np.shape(goal)}: expected one vector "
                             f"({self.model.embedding_dim},); average several with goal_embedding(images)")
        return vectors[0]

    # -- planning -------------------------------------------------------------------------------------------
    def plan(self, scene: np.ndarray, depth: np.ndarray | None, calibration: Any, goal: np.ndarray,
             failed: Sequence[GraspPlan] = (), rejected: Sequence[np.ndarray] = (),
             workspace: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[GraspPlan, np.ndarray]:
        """The next grasp for ``goal`` in this scene, and the heatmap it came from.

        Args:
            scene: ``(H, W, 3)`` scene image.
            depth: its ``(H, W)`` depth (``info["scene_depth"]``).
            calibration: the scene camera's :class:`~g2v_envs.cameras.CameraCalibration`.
            goal: the goal vector (:meth:`goal_embedding`).
            failed: earlier plans of this trial whose grasps held nothing.
            rejected: unit outcome embeddings of this trial's grasps that the check dropped.
            workspace: (low, high) world (x, y) where grasps may go (the env's ``pose_workspace``); the critic
                planner needs it.
        """
        if depth is None:
            raise ValueError("planning needs info['scene_depth']: make the env with depth=True")
        query = goal
        if rejected and self.avoid_rejected > 0:
            query = goal - self.avoid_rejected * np.linalg.norm(goal) * np.mean(rejected, axis=0)
        heat = self.heatmap(scene, query)
        row, col = np.unravel_index(int(np.argmax(heat)), heat.shape)
        weights = np.clip(heat - 0.5 * heat.max(), 0.0, None)  # the peak's blob
        points = depth_points(depth, calibration)  # once a plan: the critic's candidates and the fallback share it
        if self.planner == "critic":
            if workspace is None:
                raise ValueError("planner='critic' needs the workspace (the env's pose_workspace)")
            chosen = self._critic_plan(weights, depth, calibration, workspace, failed, points)
            if chosen is not None:
                return chosen, heat
        if self.planner in ("depth", "critic"):
            plan = plan_grasp(depth, calibration, (int(row), int(col)), weights=weights, radius=OBJECT_RADIUS,
                              scene=points)
        else:
            plan = _heatmap_plan(heat, weights, depth, calibration, (int(row), int(col)))
        near = [p for p in failed if np.hypot(p.x - plan.x, p.y - plan.y) < RETRY_RADIUS]
        if near:
            plan = retry_plan(plan, len(near))
        return plan, heat

    def _critic_plan(self, weights: np.ndarray, depth: np.ndarray, calibration: Any,
                     workspace: tuple[np.ndarray, np.ndarray], failed: Sequence[GraspPlan],
                     points: DepthPoints | None = None) -> GraspPlan | None:
        """The candidate that most likely holds the object under the heatmap's peak blob (None: no candidate on
        the blob is left).
        """
        assert self.critic is not None
        candidates, crops, scalars = bin_inputs(depth, calibration, workspace, scene=points)
        if not candidates or weights.max() <= 0:
            return None
        hot = hot_map(weights)
        score = self.critic.probabilities(crops, scalars) ** self.hold_power * np.array(
            [hot[c.plan.seed_pixel] for c in candidates])
        for i, c in enumerate(candidates):
            if any(np.hypot(f.x - c.plan.x, f.y - c.plan.y) < 0.01
                   and abs((f.yaw - c.plan.yaw + np.pi / 2) % np.pi - np.pi / 2) < 0.3 for f in failed):
                score[i] = 0.0
        best = int(np.argmax(score))
        return candidates[best].plan if score[best] > 0 else None

    # -- a trial --------------------------------------------------------------------------------------------
    def run(self, env: gym.Env, obs: dict[str, np.ndarray], info: dict[str, Any],
            goal: np.ndarray | None = None, goal_objects: Sequence[int] | None = None,
            goal_images: np.ndarray | None = None) -> Trial:
        """Run one trial on an instance env just reset: up to ``max_attempts`` grasps of the same bin and goal.

        Args:
            env: ``g2v/KukaInstanceGrasp-v0`` (or a wrapper of it) made with ``control="pose"`` and ``depth=True``.
            obs: the observation of its last ``reset``.
            info: the info of that ``reset``.
            goal: the goal vector (:meth:`goal_embedding`); None: the embedding of ``goal_images``, else of
                ``obs["desired_goal"]``.
            goal_objects: the objects that count as the goal, for scoring (default ``info["goal_object"]``).
            goal_images: the goal's image(s) ``(H, W, 3)`` or ``(K, H, W, 3)`` (a composite goal); default
                ``obs["desired_goal"]``. With a ``check_model`` the check embeds them; without one, a given
                ``goal`` vector serves both.

        Returns:
            The trial's attempts and result.
        """
        base = env.unwrapped
        if getattr(base, "control", None) != "pose" or not getattr(base, "use_depth", False):
            raise ValueError(f"env={env!r}: expected g2v/KukaInstanceGrasp-v0 with control='pose' and depth=True")
        if not isinstance(obs, dict) or "desired_goal" not in obs:
            raise ValueError(f"env={env!r} gives observations without a desired_goal: expected a goal-conditioned "
                             "env, g2v/KukaInstanceGrasp-v0 (KukaBinGrasp grasps anything: it has no goal)")
        if not isinstance(info, dict) or "scene_depth" not in info:
            raise ValueError("info without scene_depth: pass the info of the env's last reset")
        size = self.model.config.image_size
        if np.shape(obs["observation"])[:2] != (size, size):
            raise ValueError(f"scene images of shape {np.shape(obs['observation'])}: the model reads {size} px scenes; "
                             f"make the env with image_size={size}")
        images = obs["desired_goal"] if goal_images is None else goal_images
        if goal is not None and goal_images is None and self.check_model is not None:
            raise ValueError("a goal vector without goal_images: a check_model embeds the goal images itself; "
                             "pass goal_images (or no goal, to use obs['desired_goal'])")
        goal_vec = self.goal_embedding(images) if goal is None else self._goal_vector(goal)
        check_vec = goal_vec if self.check_model is None else self.check_embedding(images)
        targets = tuple(int(o) for o in (goal_objects if goal_objects is not None else [info["goal_object"]]))
        goal_list = list(np.asarray(images).reshape(-1, *np.shape(images)[-3:]))
        attempts: list[Attempt] = []
        failed: list[GraspPlan] = []
        rejected: list[np.ndarray] = []
        for k in range(self.max_attempts):
            scene, calibration = obs["observation"], info["scene_calibration"]
            depth = info["scene_depth"]
            plan, heat = self.plan(scene, depth, calibration, goal_vec, failed, rejected,
                                   base.pose_workspace)  # type: ignore[attr-defined]
            action = base.pose_action(plan.x, plan.y, plan.yaw)  # type: ignore[attr-defined]
            obs, _, _, _, info = env.step(action)
            held = bool(info["grasp_success"])
            outcome_unit = self.unit_outcome(obs["achieved_goal"]) if held else None
            if outcome_unit is None:
                sim = float("nan")
            elif self.check_model is None:  # the localising model's embedding, already made, checks
                sim = _cosine(outcome_unit, check_vec)
            else:
                sim = self.similarity(obs["achieved_goal"], check_vec)
            colour, gone = float("nan"), float("nan")
            if held:
                colour = max(colour_overlap(obs["achieved_goal"], g) for g in goal_list)
                gone = goal_gone(self.model, goal_vec, scene, obs["observation"])
            if self.threshold is None:
                kept = held
            elif self.keep_check == "cosine":
                kept = held and sim >= self.threshold
            else:
                kept = held and keep_score(colour, gone) >= 0.0
            mask = info.get("pregrasp_mask")
            seed_object = int(mask[plan.seed_pixel]) if mask is not None else -1
            attempts.append(Attempt(plan, action, heat, scene, calibration, held, tuple(info.get("held_objects", ())),
                                    seed_object, obs["achieved_goal"], sim, kept, depth, colour, gone))
            if kept or k == self.max_attempts - 1:
                break
            if not held:
                failed.append(plan)
            elif outcome_unit is not None:
                rejected.append(outcome_unit)
            obs, info = env.reset(options={"same_goal": True})  # drops what it held back into the bin
        return Trial(tuple(attempts), targets)


@torch.no_grad()
def _mean_unit(model: Grasp2Vec, goal_images: np.ndarray | Sequence[np.ndarray]) -> np.ndarray:
    """The mean of the unit ``phi_o`` embeddings of one image ``(H, W, 3)`` or several."""
    images = check_goal_images(goal_images, model.config.outcome_size)
    z = model.embed_outcome(images).cpu().numpy().astype(np.float64)
    z /= np.maximum(np.linalg.norm(z, axis=1, keepdims=True), 1e-8)
    return z.mean(axis=0)


def _cosine(unit: np.ndarray, goal: np.ndarray) -> float:
    """Cosine of a unit vector and the goal vector."""
    return float(unit @ goal) / max(float(np.linalg.norm(goal)), 1e-8)


def retry_plan(plan: GraspPlan, k: int) -> GraspPlan:
    """The ``k``-th retry (``k >= 1``) of a grasp that held nothing at this place: the world is deterministic, so the
    same grasp would fail the same way. The gripper turns (90 degrees, then 45 either way) and, from the second
    retry on, moves 1 cm along the fingers' closing line.
    """
    turn = np.pi / 2 if k == 1 else (np.pi / 4) * (-1) ** k
    shift = 0.01 * (-1) ** k * (k > 1)
    return GraspPlan(plan.x + shift * np.cos(-plan.yaw), plan.y + shift * np.sin(-plan.yaw), plan.yaw + turn,
                     plan.seed_pixel, plan.seed_point, plan.on_object, plan.n_points)


def _heatmap_plan(heat: np.ndarray, weights: np.ndarray, depth: np.ndarray, calibration: Any,
                  seed: tuple[int, int]) -> GraspPlan:
    """The grasp at the heatmap peak's 3-D point, across the minor axis of the peak's blob (the heatmap above half
    its maximum) in world (x, y): what the heatmap alone says, with depth only to place its pixels.
    """
    rows, cols = np.nonzero(weights > 0)
    points = calibration.pixels_to_points(np.stack([rows, cols], axis=1), depth[rows, cols])
    _, yaw = across(points[:, :2], weights[rows, cols])
    peak = calibration.pixels_to_points(np.array([seed]), np.array([depth[seed]]))[0]
    return GraspPlan(float(peak[0]), float(peak[1]), yaw, seed, peak, True, len(rows))


__all__ = ["DEFAULT_MAX_ATTEMPTS", "DEFAULT_PLANNER", "DEFAULT_THRESHOLD", "PLANNERS", "Attempt", "LocalisingGrasper",
           "Trial"]
