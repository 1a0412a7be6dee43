"""Indiscriminate KUKA bin grasping (``g2v/KukaBinGrasp-v0``), the base of the goal-conditioned env
(:mod:`g2v_envs.instance_env`).

Example:
    >>> import gymnasium as gym
    >>> import g2v_envs  # noqa: F401  (registers the ids)
    >>> env = gym.make("g2v/KukaBinGrasp-v0", control="pose", n_objects=3)
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape, obs.dtype
    ((64, 64, 3), dtype('uint8'))
    >>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    >>> terminated, sorted(k for k in info if k.endswith("scene"))
    (True, ['postgrasp_scene', 'pregrasp_scene'])
    >>> env.close()
"""

from __future__ import annotations

import numbers
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from g2v_envs import controls
from g2v_envs import objects as catalogue
from g2v_envs.cameras import SCENE_CAMERAS
from g2v_envs.core import DEFAULT_PHYSICS, PHYSICS, GraspOutcome, GraspWorld
from g2v_envs.objects import OBJECT_SETS, SPLITS
from g2v_envs.robot import OPEN

_AFTER_GRASP = ("return", "remove")
_RENDER_MODES = ("rgb_array", "human")
#: Fingertip height above the floor (metres) where the closed-loop and pose-control grasps close.
GRASP_TIP_HEIGHT = 0.02
#: Fingertip height above the floor where closed-loop episodes start.
START_TIP_HEIGHT = 0.32
#: ``grasp_when_arrived``: the arm counts as arrived within this distance (metres) of its target, and is waited for
#: at most this many physics substeps.
ARRIVE_TOLERANCE = 0.003
ARRIVE_SUBSTEPS = 120


def _check_int(name: str, value: object, low: int, high: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name}={value!r}: expected an integer")
    if value < low or (high is not None and value > high):
        bound = f"in [{low}, {high}]" if high is not None else f">= {low}"
        raise ValueError(f"{name}={value!r}: expected an integer {bound}")
    return int(value)


def _check_real(name: str, value: object, low: float, high: float, low_open: bool = False) -> float:
    """``value`` as a float if it is a finite real number in ``[low, high]`` (``(low, high]`` with ``low_open``)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real) or not np.isfinite(float(value)):
        raise ValueError(f"{name}={value!r}: expected a finite number")
    if float(value) < low or (low_open and float(value) == low) or float(value) > high:
        bound = f">= {low}" if high == np.inf else f"in {'(' if low_open else '['}{low}, {high}]"
        raise ValueError(f"{name}={value!r}: expected a number {bound}")
    return float(value)


def _check_choice(name: str, value: object, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise ValueError(f"{name}={value!r}: expected one of {choices}")
    return str(value)


class KukaBinGraspEnv(gym.Env):
    """Indiscriminate grasping: reward 1.0 when the gripper holds an object after a grasp attempt.

    Observation: the scene camera's ``(image_size, image_size, 3)`` uint8 image (with the arm, in closed-loop
    control; arm-free before the single step of ``control="pose"``).

    A grasp attempt (a close command, the automatic descent reaching the bottom, or the pose action) closes the
    gripper, lifts, presents the result to the outcome camera and ends the episode (``terminated``); reaching
    ``max_steps`` without one truncates (``truncated``), after running the last step in full.

    Args:
        object_split: ``"train"`` (seen objects) or ``"test"`` (unseen objects).
        n_objects: objects per bin (1 to 6 in the paper's setting; sampled without replacement).
        image_size: side of the scene image (pixels).
        outcome_size: side of the outcome (and goal) image (pixels); defaults to ``image_size``.
        control: ``"continuous"``, ``"discrete"`` (closed loop) or ``"pose"`` (one top-down grasp).
        auto_descend: in closed-loop control, descend ``dv`` every step and grasp at the bottom (the anchor's
            height hack); otherwise the action has a vertical component and a close command.
        max_steps: step limit of closed-loop episodes (8 with automatic descent, 20 without, by default).
        object_set: ``"paper"`` (44 train / 15 test objects) or ``"procedural"`` (900 / 100).
        camera_randomization: the anchor's per-episode camera jitter (0 = fixed camera).
        scene_camera: ``"tray"`` (framed on the tray, the default) or ``"anchor"`` (KukaDiverseObjectEnv's view,
            where the tray fills ~60 % of the image): see :mod:`g2v_envs.cameras`.
        after_grasp: ``"return"`` drops a grasped object back into the bin at the next ``reset`` that keeps the
            bin, ``"remove"`` leaves it out.
        episodes_per_bin: a new bin every this many episodes (the collection protocol grasps ~10 times per bin);
            ``reset(options={"new_bin": True})`` forces one.
        render_mode: ``"rgb_array"`` or ``"human"`` (a PyBullet window).
        depth: ``info`` (of ``reset`` and every step) carries ``scene_depth``, the ``(image_size, image_size)``
            float32 depth (metres along the optical axis) of the arm-free scene, what ``control="pose"``
            observations show, and ``scene_calibration``, the scene camera's
            :class:`~g2v_envs.cameras.CameraCalibration` (pixel <-> world point): a depth camera beside the RGB one.
        physics: ``"fast"`` (the default) or ``"reference"``, the physics every figure before 2026-12-23 was made
            with (a longer close and twice the solver iterations): see
            :data:`g2v_envs.core.PHYSICS`.
        yaw_step: in closed-loop control, the largest yaw change of one step (radians; the anchor's 0.25).
        hover_steps: with automatic descent, the first this many steps of an episode move in x, y and yaw without
            descending (0, the anchor's design: the gripper descends from the first step and reaches the bottom
            in 5); the default ``max_steps`` grows by as many.
        grasp_when_arrived: in closed-loop control, a grasp attempt (the close command, or the automatic descent
            reaching the bottom) first lets the arm arrive where it was sent (within 3 mm, at most 120 more physics
            substeps at its motors' speed), as the pose grasp's descent does. False (the anchor's design) closes at
            once, where the lagging arm is: on average 2.8 cm above the bottom it was sent to.
            ``benchmarks/closed_loop_ceiling.py`` measures what each of these three allows.
        gripper_state: in closed-loop control, the observation also carries the gripper's state, as the paper's
            QT-Opt reads it (tensor2robot's ``gripper_closed`` and ``height_to_bottom``): a ``Dict`` whose
            ``"observation"`` is the scene image and whose ``"gripper"`` is a float32 ``[height, closed]``, the
            fingertips' measured height between the bottom a grasp descends to (0) and the start height (1),
            clipped to [0, 1], and 1.0 once the gripper has closed (the observation after a grasp), else 0.0. The
            goal-conditioned env adds the key to its own ``Dict``. False (the default, the anchor's design): the
            image alone.
    """

    #: ``reset`` options this env accepts.
    reset_options: tuple[str, ...] = ("new_bin",)
    metadata = {"render_modes": list(_RENDER_MODES), "render_fps": 4}  # noqa: RUF012 - read-only

    def __init__(
        self,
        object_split: str = "train",
        n_objects: int = 5,
        image_size: int = 64,
        outcome_size: int | None = None,
        control: str = "continuous",
        auto_descend: bool = True,
        max_steps: int | None = None,
        object_set: str = "paper",
        camera_randomization: float = 0.0,
        scene_camera: str = "tray",
        after_grasp: str = "return",
        episodes_per_bin: int = 1,
        render_mode: str | None = None,
        dv: float = 0.06,
        depth: bool = False,
        physics: str = DEFAULT_PHYSICS,
        yaw_step: float = 0.25,
        hover_steps: int = 0,
        grasp_when_arrived: bool = False,
        gripper_state: bool = False,
    ) -> None:
        self.object_split = _check_choice("object_split", object_split, SPLITS)
        self.object_set_name = _check_choice("object_set", object_set, OBJECT_SETS)
        self.n_objects = _check_int("n_objects", n_objects, 1, 20)
        self.image_size = _check_int("image_size", image_size, 16, 1024)
        self.outcome_size = _check_int("outcome_size", outcome_size if outcome_size is not None else image_size,
                                       16, 1024)
        self.control = _check_choice("control", control, controls.CONTROLS)
        if not isinstance(auto_descend, (bool, np.bool_)):
            raise ValueError(f"auto_descend={auto_descend!r}: expected True or False")
        self.auto_descend = bool(auto_descend)
        self.yaw_step = _check_real("yaw_step", yaw_step, 0.0, np.pi / 2, low_open=True)  # radians a step
        self.hover_steps = _check_int("hover_steps", hover_steps, 0, 20)
        if self.hover_steps and not (self.auto_descend and control != "pose"):
            raise ValueError(f"hover_steps={hover_steps}: only closed-loop control with automatic descent descends "
                             f"by itself (control={control!r}, auto_descend={auto_descend!r})")
        if not isinstance(grasp_when_arrived, (bool, np.bool_)):
            raise ValueError(f"grasp_when_arrived={grasp_when_arrived!r}: expected True or False")
        self.grasp_when_arrived = bool(grasp_when_arrived)
        if not isinstance(gripper_state, (bool, np.bool_)):
            raise ValueError(f"gripper_state={gripper_state!r}: expected True or False")
        if gripper_state and control == "pose":
            raise ValueError("gripper_state=True with control='pose': a pose grasp's one observation is the arm-free "
                             "scene, before the gripper is anywhere; expected a closed-loop control")
        self.gripper_state = bool(gripper_state)
        default_steps = 1 if control == "pose" else (8 + self.hover_steps if self.auto_descend else 20)
        self.max_steps = _check_int("max_steps", max_steps if max_steps is not None else default_steps, 1)
        self.camera_randomization = _check_real("camera_randomization", camera_randomization, 0.0, np.inf)
        self.scene_camera = SCENE_CAMERAS[_check_choice("scene_camera", scene_camera, tuple(SCENE_CAMERAS))]
        self.after_grasp = _check_choice("after_grasp", after_grasp, _AFTER_GRASP)
        self.episodes_per_bin = _check_int("episodes_per_bin", episodes_per_bin, 1)
        if render_mode is not None:
            _check_choice("render_mode", render_mode, _RENDER_MODES)
        self.render_mode = render_mode
        self.dv = _check_real("dv", dv, 0.0, 0.2, low_open=True)  # a step length, metres
        if not isinstance(depth, (bool, np.bool_)):
            raise ValueError(f"depth={depth!r}: expected True or False")
        self.use_depth = bool(depth)
        self.physics = _check_choice("physics", physics, tuple(PHYSICS))
        self.objects = catalogue.object_set(self.object_set_name, self.object_split)
        if self.n_objects > len(self.objects):
            raise ValueError(f"n_objects={n_objects}: the {object_set!r} {object_split!r} split has only "
                             f"{len(self.objects)} objects")

        self.action_space = controls.action_space(self.control, self.auto_descend)
        size = self.image_size
        space = self._make_observation_space(spaces.Box(0, 255, (size, size, 3), np.uint8))
        if self.gripper_state:
            gripper = spaces.Box(0.0, 1.0, (2,), np.float32)
            space = spaces.Dict({**space.spaces, "gripper": gripper}) if isinstance(space, spaces.Dict) \
                else spaces.Dict({"observation": space, "gripper": gripper})
        self.observation_space = space
        self._world: GraspWorld | None = None
        self._world_used = False
        self._episodes_in_bin = 0
        self._to_return: list[int] = []
        self._n_steps = 0
        self._done = True
        self._pregrasp: tuple[np.ndarray, np.ndarray] | None = None
        self._scene_depth: np.ndarray | None = None
        self._is_new_bin = False
        self._episode_objects = np.zeros(0, dtype=np.int64)

    # ------------------------------------------------------------------------------------------------------
    def _make_observation_space(self, scene: spaces.Box) -> spaces.Space:
        return scene

    @property
    def world(self) -> GraspWorld:
        """The simulated cell (started on first use, so that constructing an env starts no simulator)."""
        if self._world is None:
            self._world = GraspWorld(
                self.objects, self.image_size, self.outcome_size, use_gui=self.render_mode == "human",
                physics=self.physics,
            )
        return self._world

    def __getstate__(self) -> dict[str, Any]:
        raise TypeError(
            f"{type(self).__name__} holds a live PyBullet world, which cannot be pickled; pickle the arguments "
            "(env.spec, or gym.make kwargs) and create a new env from them instead"
        )

    def close(self) -> None:
        """Release the simulator; calling it again is harmless."""
        if self._world is not None:
            self._world.close()
            self._world = None
            self._world_used = False

    # ------------------------------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        """Start an episode: a new bin every ``episodes_per_bin`` episodes (or with ``options={"new_bin": True}``),
        otherwise the same bin goes on, with the last grasped object dropped back when ``after_grasp="return"``.
        A ``seed`` always starts a new bin.
        """
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - set(self.reset_options)
        if unknown:
            raise ValueError(f"reset options {sorted(unknown)}: expected only {list(self.reset_options)}")
        keep_bin = self._check_reset_options(options, seed)
        w, rng = self.world, self.np_random
        if seed is not None and self._world_used:
            # Bullet keeps contact caches and solver warm starts across teleports: only a fresh world makes a
            # seeded episode reproducible byte for byte.
            w.rebuild()
        self._world_used = True
        new_bin = seed is not None or bool(options.get("new_bin", False)) or w.scene.n_pooled == 0 \
            or not (w.scene.in_bin or self._to_return)
        new_bin = new_bin or (self._episodes_in_bin >= self.episodes_per_bin and not keep_bin)
        if not new_bin:
            w.return_objects(self._to_return, rng)
            self._to_return = []
            new_bin = not w.scene.in_bin  # every object fell out of the tray
        if new_bin:
            self._new_bin(rng)
        self._episodes_in_bin += 1
        self._is_new_bin = new_bin
        self._episode_objects = np.array(sorted(w.scene.in_bin), dtype=np.int64)
        w.set_scene_camera(self.scene_camera.randomized(rng, self.camera_randomization))
        self._n_steps = 0
        self._done = False
        self._on_new_episode(rng, options, new_bin)
        pre = w.arm_free_scene()
        self._pregrasp = (pre.rgb, w.object_mask(pre.segmentation))
        self._scene_depth = pre.depth
        if self.control == "pose":
            scene = pre.rgb
        else:
            lo, hi = w.workspace()
            xy = 0.5 * (lo + hi)
            w.robot.teleport(np.array([xy[0], xy[1], self.descent_range()[1]]),
                             0.0, OPEN)
            scene = w.render_scene().rgb
        return self._observe(scene, None), self._info(None)

    def _new_bin(self, rng: np.random.Generator) -> None:
        w = self.world
        for _ in range(3):  # a bin whose every object fell out of the tray is drawn again
            ids = [int(i) for i in rng.choice([o.object_id for o in self.objects], self.n_objects, replace=False)]
            w.new_bin(ids, rng)
            if w.scene.in_bin:
                break
        self._episodes_in_bin = 0
        self._to_return = []

    def _check_reset_options(self, options: dict[str, Any], seed: int | None) -> bool:
        """Validate ``reset`` options; returns whether they ask to keep the bin (subclasses add options)."""
        return False

    def _on_new_episode(self, rng: np.random.Generator, options: dict[str, Any], new_bin: bool) -> None:
        """Hook for subclasses (the instance env draws its goal here)."""

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Apply one action; see the class docstring for when an episode ends."""
        if self._done:
            raise RuntimeError("step() called on a finished episode: call reset() first")
        checked = controls.check_action(action, self.action_space, self.control)
        w = self.world
        self._n_steps += 1
        outcome: GraspOutcome | None = None
        if self.control == "pose":
            assert isinstance(checked, np.ndarray)  # noqa: S101 - a Box space
            lo, hi = w.workspace()
            xy = lo + (checked[:2] + 1.0) * 0.5 * (hi - lo)
            outcome = w.descend_and_grasp(float(xy[0]), float(xy[1]), float(checked[2]) * np.pi / 2)
        else:
            outcome = self._closed_loop_step(checked)
        terminated = outcome is not None
        truncated = not terminated and self._n_steps >= self.max_steps
        self._done = terminated or truncated
        if outcome is not None:
            if self.after_grasp == "return":
                self._to_return.extend(outcome.held_objects)
            # After a grasp the arm is out of view, presenting: the observation is the post-grasp scene.
            scene = outcome.postgrasp_scene
            self._scene_depth = outcome.postgrasp_depth
        else:
            scene = w.render_scene().rgb
        info = self._info(outcome)
        return self._observe(scene, outcome), float(self._reward(info)), terminated, truncated, info

    def _closed_loop_step(self, action: np.ndarray | int) -> GraspOutcome | None:
        w = self.world
        cmd = controls.decode(action, self.control, self.auto_descend, self.dv, self.yaw_step)
        r = w.robot
        lo, hi = w.workspace()
        target = r.target_position + cmd.delta
        if self.auto_descend and self._n_steps <= self.hover_steps:
            target[2] = r.target_position[2]  # hovering: no descent yet
        target[:2] = np.clip(target[:2], lo, hi)
        bottom, top = self.descent_range()
        target[2] = np.clip(target[2], bottom, top)
        yaw = float(np.clip(r.target_yaw + cmd.delta_yaw, -np.pi / 2, np.pi / 2))
        w.move_to(target, yaw, w.timing.action_repeat)
        if cmd.close or (self.auto_descend and target[2] <= bottom + 1e-9):
            if self.grasp_when_arrived:
                r.move(target, yaw, ARRIVE_SUBSTEPS,
                       until=lambda: float(np.linalg.norm(r.end_effector_position() - target)) < ARRIVE_TOLERANCE)
            return w.grasp()
        return None

    @contextmanager
    def recording(self, every_substeps: int = 12, size: int = 192) -> Iterator[list[np.ndarray]]:
        """Record what the steps inside the block do: the scene camera's view, arm included, every
        ``every_substeps`` physics substeps (a pose grasp runs ~600), ``size`` px a side; kinematic moves (the
        approach above the bin, the presentation) jump between frames.

        Example::

            with env.unwrapped.recording() as frames:
                env.step(action)
            # frames: list of (size, size, 3) uint8 images

        Yields:
            The list the frames are appended to.
        """
        _check_int("every_substeps", every_substeps, 1)
        _check_int("size", size, 16, 1024)
        w = self.world
        frames: list[np.ndarray] = [w.render_scene(size).rgb]
        last = [w.sim.substeps]

        def grab() -> None:
            if w.sim.substeps - last[0] >= every_substeps:
                last[0] = w.sim.substeps
                frames.append(w.render_scene(size).rgb)

        w.sim.step_hook = grab
        try:
            yield frames
        finally:
            w.sim.step_hook = None
            frames.append(w.render_scene(size).rgb)

    @property
    def pose_workspace(self) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) world (x, y) corners (metres) that a ``control="pose"`` action's (x, y) in [-1, 1] spans."""
        lo, hi = self.world.workspace()
        return lo.copy(), hi.copy()

    def pose_action(self, x: float, y: float, yaw: float) -> np.ndarray:
        """The ``control="pose"`` action of a top-down grasp centred on world (x, y) (metres) at gripper ``yaw``
        (radians; the gripper is symmetric, so it is folded into [-pi/2, pi/2]); points outside the workspace
        are clipped to it.

        Returns:
            float32 ``(3,)`` action in [-1, 1].
        """
        lo, hi = self.pose_workspace
        xy = 2.0 * (np.array([x, y], dtype=np.float64) - lo) / (hi - lo) - 1.0
        yaw = (float(yaw) + np.pi / 2) % np.pi - np.pi / 2
        return np.clip(np.array([xy[0], xy[1], yaw / (np.pi / 2)]), -1.0, 1.0).astype(np.float32)

    # ------------------------------------------------------------------------------------------------------
    def _observe(self, scene: np.ndarray, outcome: GraspOutcome | None) -> Any:
        obs = self._observation(scene, outcome)
        if not self.gripper_state:
            return obs
        state = {"gripper": self.gripper_vector(closed=outcome is not None)}
        return {**obs, **state} if isinstance(obs, dict) else {"observation": obs, **state}

    def descent_range(self) -> tuple[float, float]:
        """The end effector's commanded heights (world z, metres) at the bottom a closed-loop grasp descends to
        and at the start of an episode.
        """
        w = self.world
        return (w.floor_z + GRASP_TIP_HEIGHT + w.fingertip_drop, w.floor_z + START_TIP_HEIGHT + w.fingertip_drop)

    def gripper_vector(self, closed: bool = False) -> np.ndarray:
        """The ``"gripper"`` observation (see ``gripper_state``): ``[height, closed]``, float32, from the
        fingertips' measured position now.
        """
        w = self.world
        bottom, top = self.descent_range()
        height = (float(w.robot.end_effector_position()[2]) - bottom) / (top - bottom)
        return np.array([np.clip(height, 0.0, 1.0), float(closed)], dtype=np.float32)

    def _observation(self, scene: np.ndarray, outcome: GraspOutcome | None) -> Any:
        return scene

    def _reward(self, info: dict[str, Any]) -> float:
        return 1.0 if info["grasp_success"] else 0.0

    def _info(self, outcome: GraspOutcome | None) -> dict[str, Any]:
        info: dict[str, Any] = {
            "grasp_success": bool(outcome is not None and outcome.grasp_success),
            "is_grasp_attempt": outcome is not None,
            "grasped_object": -1 if outcome is None else int(outcome.grasped_object),
            "held_objects": [] if outcome is None else list(outcome.held_objects),
            "object_ids": self._episode_objects.copy(),
            "new_bin": self._is_new_bin and self._n_steps == 0,
            "n_steps": self._n_steps,
            **self._task_info(),
        }
        if self.use_depth:
            info["scene_depth"] = self._scene_depth
            info["scene_calibration"] = self.world.scene_calibration()
        info["is_success"] = self._is_success(info)
        if outcome is not None and self._pregrasp is not None:
            info["pregrasp_scene"] = self._pregrasp[0]
            info["pregrasp_mask"] = self._pregrasp[1]
            info["postgrasp_scene"] = outcome.postgrasp_scene
            info["outcome_image"] = outcome.outcome_image
        return info

    def _task_info(self) -> dict[str, Any]:
        return {}

    def _is_success(self, info: dict[str, Any]) -> bool:
        return bool(info["grasp_success"])

    def render(self) -> np.ndarray | None:
        """The scene camera's current image (``rgb_array``); ``human`` draws in the PyBullet window itself."""
        if self.render_mode == "rgb_array":
            return self.world.render_scene().rgb
        return None

