"""The KUKA bin-grasping world and its grasp attempt, shared by both registered envs.

A world is a simulator, a tray with a pool of objects (:class:`~g2v_envs.scene.BinScene`), the arm
(:class:`~g2v_envs.robot.Kuka`) and two cameras: the scene camera framed on the tray and the outcome camera the arm
presents a grasped object to. Physics runs only where contact matters (descending into the bin, closing, lifting);
free-space arm motion is kinematic. See ``benchmarks/throughput.py`` for what that buys and
``tests/test_grasping.py`` for the grasp success it keeps.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from g2v_envs.cameras import OUTCOME_CAMERA, SCENE_CAMERA, CameraCalibration, CameraConfig
from g2v_envs.objects import MESH_SCALE, ObjectSpec, mesh_vertices
from g2v_envs.robot import CLOSED, OPEN, Kuka
from g2v_envs.scene import OBJECT_MASS, BinScene, TrayConfig, random_quaternion
from g2v_envs.sim import RenderResult, Simulator

#: End-effector position (metres, world frame) where the arm presents what it holds to the outcome camera.
PRESENT_POSITION = np.array([0.35, -0.44, 0.27])
#: Where the arm waits out of the scene camera's view while arm-free scene images are rendered.
AWAY_POSITION = np.array([-0.3, 0.2, 0.6])
#: Gripper opening (sum of finger angles, rad) above which the gripper counts as holding something. Measured:
#: a gripper that closed on nothing reads |opening| < 0.005; one holding an object reads 0.09 to 0.47.
HOLDING_OPENING = 0.02
#: |Opening| below which the fingers have closed on nothing (rad). Measured over 1,200 grasps (800 random, 400
#: scripted): empty fingers read under 1e-5 once shut, the thinnest hold read 0.003 at its narrowest, and no grasp
#: whose fingers once read under this ended holding anything (``benchmarks/throughput.py`` has the check).
EMPTY_OPENING = 0.001
#: Pool size above which the world is rebuilt with ``resetSimulation`` (frees every shape and texture).
MAX_POOL = 80
#: How far below the surface under the grasp centre the fingertips close (metres): 6-8 cm gave the best success.
GRASP_DEPTH = 0.07
#: The fingertips never go lower than this above the tray floor (metres).
MIN_TIP_HEIGHT = 0.015
#: The shortest physics segment of a closed-loop step (substeps).
_MIN_PHYSICS_SUBSTEPS = 20
#: Horizontal reach (metres) of the open fingers around the end effector, with a margin.
_FINGER_REACH = 0.09


@dataclass(frozen=True)
class GraspTiming:
    """Substeps (of 1/240 s) of the physical phases of a grasp."""

    close: int = 60
    hold: int = 10
    #: Physics lifts the gripper this far (metres) to test the grasp against gravity; the rest of the way to
    #: the outcome camera is kinematic, carrying what the fingers hold.
    lift: int = 150
    settle_after_lift: int = 20
    lift_height: float = 0.10
    #: The arm's speed under the anchor's motors (~0.7 mm per substep); slower descents waste substeps.
    descend_per_substep: float = 0.0007
    descend_extra: int = 20
    #: Substeps of physics for one closed-loop step taken inside the contact zone (the anchor's 80 per step).
    action_repeat: int = 60
    #: Stop the lift once the fingers have shut on nothing (:data:`EMPTY_OPENING`): the grasp has failed and
    #: the rest of the lift cannot change that. False runs every grasp's full lift (the reference it is checked
    #: against in ``tests/test_grasping.py`` and ``benchmarks/throughput.py``).
    stop_lift_when_shut: bool = True


@dataclass(frozen=True)
class Physics:
    """A named physics setting of the world: the grasp's substep budget and the constraint solver's iterations
    a substep (bins settle with :data:`~g2v_envs.scene.SETTLE_SOLVER_ITERATIONS` under every setting).
    """

    timing: GraspTiming
    solver_iterations: int


#: The envs' ``physics`` settings. ``"fast"`` (the default since 2026-12-23) closes the gripper in 40 substeps and
#: solves with 10 iterations a substep: the grasp step ~1.2x faster, its first grasp holding no less and the gripper's
#: signal as true (``benchmarks/studies/physics_candidate.py``, 500 bins a split, paired). Two more budget cuts were
#: measured and left out, because each saved substeps by not finishing a motion: a lift in 100 substeps (the arm's
#: motors rise ~0.7 mm a substep, so it ended ~2 cm short, fingers still open on nothing or on an object that had not
#: risen 4 cm: the gripper read holds the truth did not) and a descent at 1.0 mm a substep (the fingers closed 13 mm
#: above the commanded pose on average, 26 mm at the 90th percentile). ``"reference"`` is the physics of every figure
#: made before (close in 60, 20 iterations): its seeded rollouts are those of
#: ``benchmarks/studies/results/rollout_identity_reference.json``.
PHYSICS: dict[str, Physics] = {
    "fast": Physics(GraspTiming(close=40), solver_iterations=10),
    "reference": Physics(GraspTiming(), solver_iterations=20),
}
#: The envs' default ``physics``.
DEFAULT_PHYSICS = "fast"


@dataclass(frozen=True)
class GraspOutcome:
    """What a grasp attempt produced.

    Attributes:
        grasp_success: the gripper holds something (from its finger opening, never from the scene graph).
        grasped_object: object id of the held object (simulation truth, for evaluation), or -1; when the gripper
            lifted several objects, the first of ``held_objects``.
        outcome_image: ``(H, W, 3)`` uint8 image of the gripper presented to the outcome camera (every held object
            is in it).
        postgrasp_scene: ``(H, W, 3)`` uint8 arm-free scene image after the grasped object left the bin.
        held_objects: ids of every object that rose with the gripper (simulation truth; empty when none did). A
            grasp sometimes lifts two objects at once (~5 % of the scripted grasper's successes in bins of six).
        postgrasp_depth: ``(H, W)`` float32 depth (metres) of ``postgrasp_scene``.
    """

    grasp_success: bool
    grasped_object: int
    outcome_image: np.ndarray
    postgrasp_scene: np.ndarray
    held_objects: tuple[int, ...] = ()
    postgrasp_depth: np.ndarray | None = None


def _copied(r: RenderResult) -> RenderResult:
    return RenderResult(r.rgb.copy(), r.segmentation.copy(), r.depth.copy())


class GraspWorld:
    """One simulated bin-grasping cell.

    Args:
        objects: the objects bins are filled from.
        image_size: side (pixels) of scene images.
        outcome_size: side (pixels) of outcome and goal images.
        use_gui: open a PyBullet window.
        timing: physics budget of a grasp; None: that of ``physics``.
        physics: a name of :data:`PHYSICS` (the grasp's budget and the solver's iterations).
    """

    def __init__(
        self, objects: tuple[ObjectSpec, ...], image_size: int, outcome_size: int, use_gui: bool = False,
        timing: GraspTiming | None = None, physics: str = DEFAULT_PHYSICS,
    ) -> None:
        if physics not in PHYSICS:
            raise ValueError(f"physics={physics!r}: expected one of {sorted(PHYSICS)}")
        self.objects = objects
        self._spec_by_id = {s.object_id: s for s in objects}
        self.image_size = image_size
        self.outcome_size = outcome_size
        self.physics = physics
        self.timing = timing or PHYSICS[physics].timing
        self.sim = Simulator(use_gui=use_gui, n_solver_iterations=PHYSICS[physics].solver_iterations)
        self.scene_camera = SCENE_CAMERA
        self._arm_free: tuple[tuple, RenderResult] | None = None  # the last arm-free scene, by what it shows
        self._build()

    def _build(self) -> None:
        sim = self.sim
        self.table_body = sim.load_urdf("table/table.urdf", (0.5, 0.0, -0.82))
        self.scene = BinScene(sim, TrayConfig())
        self.robot = Kuka(sim)
        self.robot.teleport(np.array([0.6, 0.0, 0.2]), 0.0, OPEN)
        self._grasp_offset = (self.grasp_point() - self.robot.end_effector_position())[:2]
        #: Height of the end-effector link above the lowest fingertip point (metres).
        self.fingertip_drop = self._measure_fingertip_drop()
        self.robot.teleport(PRESENT_POSITION, 0.0, CLOSED)
        # Aim a little below the fingertips' middle: held objects hang from the tips.
        self.outcome_camera = replace(OUTCOME_CAMERA, target=tuple(self.grasp_point() - np.array([0.0, 0.0, 0.03])))
        self._outcome_matrices = self._matrices(self.outcome_camera)
        #: The outcome image of an empty, closed gripper (every failed grasp shows exactly this).
        self.empty_outcome = self.render_outcome()
        self.empty_outcome.setflags(write=False)
        self.set_scene_camera(self.scene_camera)
        self.robot.teleport(AWAY_POSITION, 0.0, OPEN)

    def rebuild(self) -> None:
        """Start a fresh world (frees all memory the engine holds); the bin is emptied."""
        self.sim.reset_world()
        self._build()

    def close(self) -> None:
        """Release the simulator."""
        self.sim.close()

    # ------------------------------------------------------------------------------------------------------
    # geometry helpers
    @property
    def floor_z(self) -> float:
        """Height of the tray floor (metres)."""
        return self.scene.tray.floor_z

    def grasp_point(self) -> np.ndarray:
        """World point between the fingertips where a grasped object sits."""
        lo_l, hi_l = self.sim.get_aabb(self.robot.body, 10)
        lo_r, hi_r = self.sim.get_aabb(self.robot.body, 13)
        centre = 0.25 * (lo_l + hi_l + lo_r + hi_r)
        centre[2] = 0.5 * (min(lo_l[2], lo_r[2]) + max(hi_l[2], hi_r[2]))
        return centre

    def _measure_fingertip_drop(self) -> float:
        ee = self.robot.end_effector_position()
        lo_l, _ = self.sim.get_aabb(self.robot.body, 10)
        lo_r, _ = self.sim.get_aabb(self.robot.body, 13)
        return float(ee[2] - min(lo_l[2], lo_r[2]))

    def workspace(self) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) corners of the end-effector's x, y workspace (metres): the drop region, slightly grown."""
        lo, hi = self.scene.tray.drop_region()
        return lo - 0.02, hi + 0.02

    # ------------------------------------------------------------------------------------------------------
    # cameras
    def _matrices(self, camera: CameraConfig) -> tuple[list[float], list[float]]:
        view = self.sim.view_matrix(camera.target, camera.distance, camera.yaw, camera.pitch)
        return view, self.sim.projection_matrix(camera.fov, 1.0, camera.near, camera.far)

    def set_scene_camera(self, camera: CameraConfig) -> None:
        """Use this scene camera until the next call."""
        self.scene_camera = camera
        self._scene_matrices = self._matrices(camera)

    def render_scene(self, size: int | None = None) -> RenderResult:
        """The scene camera's image (with the arm wherever it is), ``size`` px a side (default: ``image_size``)."""
        view, proj = self._scene_matrices
        camera = self.scene_camera
        side = self.image_size if size is None else size
        return self.sim.render(side, side, view, proj, cull=(self.robot.body,), near=camera.near, far=camera.far)

    def scene_calibration(self) -> CameraCalibration:
        """The scene camera's calibration for the current episode (it changes with ``camera_randomization``)."""
        view, proj = self._scene_matrices
        return CameraCalibration.from_opengl(view, proj, self.image_size, self.image_size)

    def render_outcome(self, keep: tuple[int, ...] = ()) -> np.ndarray:
        """The outcome camera's image. The table, the tray and the bin's objects (but those in ``keep``) lie
        outside its view; hiding them for the render leaves the image as it is and saves their vertex work.
        """
        hidden = [self.table_body, self.scene.tray_body] + [
            self.scene.body_of(o) for o in self.scene.in_bin if self.scene.body_of(o) not in keep
        ]
        for body in hidden:
            self.sim.set_visible(body, False)
        try:
            view, proj = self._outcome_matrices
            return self.sim.render(self.outcome_size, self.outcome_size, view, proj, cull=(self.robot.body,)).rgb
        finally:
            for body in hidden:
                self.sim.set_visible(body, True)

    def arm_free_scene(self) -> RenderResult:
        """A scene image without the arm: the arm is hidden for the render (it shows nothing of the arm's own
        pixels and does not move anything).
        """
        view, proj = self._scene_matrices
        key = (self.sim.version, self.sim.hidden - {self.robot.body}, tuple(view), tuple(proj), self.image_size)
        if self._arm_free is not None and self._arm_free[0] == key:
            # Nothing has moved since the last one (the next episode of a bin that the grasp left alone).
            return _copied(self._arm_free[1])
        self.sim.set_visible(self.robot.body, False)
        try:
            result = self.render_scene()
        finally:
            self.sim.set_visible(self.robot.body, True)
        self._arm_free = (key, _copied(result))
        return result

    def object_mask(self, segmentation: np.ndarray) -> np.ndarray:
        """Turn a body-id segmentation into object ids (int16, -1 where no object of the bin is)."""
        by_body = self.scene.object_of_body()
        lookup = np.full(max(by_body, default=0) + 2, -1, dtype=np.int16)  # index body + 1: -1 is background
        lookup[np.fromiter(by_body, dtype=np.int64) + 1] = np.fromiter(by_body.values(), dtype=np.int64)
        seg = np.asarray(segmentation)
        return lookup[np.clip(seg, -1, len(lookup) - 2) + 1]

    # ------------------------------------------------------------------------------------------------------
    # bins
    def new_bin(self, object_ids: list[int], rng: np.random.Generator) -> int:
        """Empty the bin and drop these objects in; returns the settle substeps."""
        if self.scene.n_pooled + len(object_ids) > MAX_POOL:
            self.rebuild()
        self.scene.clear()
        for object_id in object_ids:
            self.scene.ensure_loaded(self._spec_by_id[object_id])
        self.robot.teleport(AWAY_POSITION, 0.0, OPEN)
        self.scene.drop(object_ids, rng)
        n = self.scene.settle()
        self.scene.drop_out_of_bin()
        return n

    def return_objects(self, object_ids: list[int], rng: np.random.Generator) -> None:
        """Drop objects back into the bin (the collection protocol's 'drop it back')."""
        if not object_ids:
            return
        self.robot.teleport(AWAY_POSITION, 0.0, OPEN)
        self.scene.drop(object_ids, rng)
        self.scene.settle()
        self.scene.drop_out_of_bin()

    # ------------------------------------------------------------------------------------------------------
    # motion
    def free_height(self, xy: np.ndarray) -> float:
        """End-effector height (metres) above which a gripper over ``xy`` cannot touch anything in the bin: the
        tops of the objects and walls within reach of its fingers, plus a margin.
        """
        return self.scene.top_height_near(xy, _FINGER_REACH) + 0.02 + self.fingertip_drop

    def move_to(self, position: np.ndarray, yaw: float, n_substeps: int) -> None:
        """Move the end effector: kinematically while it is clear of the bin, with physics for the part of the
        motion where the gripper could touch something (``n_substeps`` for a whole motion, pro rata for a part).
        """
        start = self.robot.target_position
        clear = max(self.free_height(start[:2]), self.free_height(position[:2]))
        if start[2] >= clear and position[2] >= clear:
            self.robot.teleport(position, yaw, None)
            return
        if start[2] > clear:
            # Free-space part first: straight down the same line to where contact becomes possible.
            frac = (start[2] - clear) / (start[2] - position[2])
            self.robot.teleport(start + frac * (position - start), yaw, None)
            n_substeps = max(_MIN_PHYSICS_SUBSTEPS, int(np.ceil(n_substeps * (1.0 - frac))))
        self.robot.move(position, yaw, n_substeps)

    def end_effector_for(self, x: float, y: float, yaw: float) -> np.ndarray:
        """End-effector (x, y) that puts the middle of the fingertips over (x, y) at gripper ``yaw``: the fingers
        sit ~2.4 cm off the wrist's axis, and the closing direction turns by -yaw (the gripper points down).
        """
        c, s = np.cos(-yaw), np.sin(-yaw)
        ox, oy = self._grasp_offset
        return np.array([x - (c * ox - s * oy), y - (s * ox + c * oy)])

    def surface_height(self, x: float, y: float) -> float:
        """Height above the floor (metres) of what lies under (x, y), as a wrist range finder measures it: the
        highest of five downward rays within 1 cm of the point (the tray floor if nothing else).
        """
        offsets = np.array([[0, 0], [0.01, 0], [-0.01, 0], [0, 0.01], [0, -0.01]])
        starts = np.column_stack([x + offsets[:, 0], y + offsets[:, 1], np.full(5, self.floor_z + 0.5)])
        ends = starts.copy()
        ends[:, 2] = self.floor_z - 0.01
        heights = [p[2] for body, p in self.sim.ray_hits(starts, ends) if body not in (-1, self.robot.body)]
        return max(max(heights, default=self.floor_z) - self.floor_z, 0.0)

    def descend_and_grasp(self, x: float, y: float, yaw: float, tip_height: float | None = None) -> GraspOutcome:
        """The open-loop primitive: approach above the grasp centre (x, y) kinematically, descend with physics
        until the fingertips are ``tip_height`` above the floor, then :meth:`grasp`.

        By default the depth comes from the wrist range finder (:meth:`surface_height`): the fingertips go
        :data:`GRASP_DEPTH` below the surface under the grasp centre (the best depth measured here), but never
        lower than 1.5 cm above the floor.
        """
        if tip_height is None:
            tip_height = max(MIN_TIP_HEIGHT, self.surface_height(x, y) - GRASP_DEPTH)
        x, y = self.end_effector_for(x, y, yaw)
        clear = self.free_height(np.array([x, y]))
        drop = self.fingertip_drop
        bottom = np.array([x, y, self.floor_z + tip_height + drop])
        if clear > bottom[2]:
            self.robot.teleport(np.array([x, y, clear]), yaw, OPEN)
            n = int(np.ceil((clear - bottom[2]) / self.timing.descend_per_substep))
            self.robot.move(bottom, yaw, n + self.timing.descend_extra)
        else:
            self.robot.teleport(bottom, yaw, OPEN)
        return self.grasp()

    def grasp(self) -> GraspOutcome:
        """Close the gripper where it is, lift, present the result to the outcome camera, and take the grasped
        object out of the bin. The post-grasp scene is rendered with the arm out of view.

        Fingers that have shut on nothing cannot hold anything after: the lift stops as soon as they read shut
        (:data:`EMPTY_OPENING`, checked every ``ik_every`` substeps), and a failed grasp's outcome image is the
        empty gripper's (:attr:`empty_outcome`, the very image the outcome camera would render).
        """
        t, r = self.timing, self.robot

        def shut_on_nothing() -> bool:
            return t.stop_lift_when_shut and abs(r.finger_opening()) < EMPTY_OPENING

        r.move(r.target_position, r.target_yaw, t.close + t.hold, finger_angle=CLOSED, close_over=t.close)
        bottoms = {o: self.sim.get_aabb(self.scene.body_of(o))[0][2] for o in self.scene.in_bin}
        lift = r.target_position + np.array([0.0, 0.0, t.lift_height])
        # The arm lags its target: a short hold after the lift lets it arrive, and lets fingers that a wall or the
        # floor kept open close on nothing, so the opening below means something is held.
        if not shut_on_nothing() and not r.move(lift, r.target_yaw, t.lift, until=shut_on_nothing):
            r.move(lift, r.target_yaw, t.settle_after_lift, until=shut_on_nothing)
        grasp_success = r.finger_opening() > HOLDING_OPENING
        held = self._held_objects(bottoms) if grasp_success else []
        grasped = held[0] if held else -1
        if not grasp_success:
            r.teleport(AWAY_POSITION, 0.0, OPEN)
            self.scene.settle(max_substeps=240)
            self.scene.drop_out_of_bin()
            post = self.arm_free_scene()
            return GraspOutcome(False, -1, self.empty_outcome.copy(), post.rgb, (), post.depth)
        # Carry what the fingers hold through a kinematic move to the presentation pose.
        gp, gq = r.gripper_pose()
        carried = []
        for object_id in held:
            body = self.scene.body_of(object_id)
            carried.append((body, *self.sim.relative_pose(gp, gq, *self.sim.get_pose(body))))
        r.teleport(PRESENT_POSITION, 0.0, None)
        gp, gq = r.gripper_pose()
        for body, rel_p, rel_q in carried:
            self.sim.set_pose(body, *self.sim.compose_pose(gp, gq, rel_p, rel_q))
        outcome = self.render_outcome(keep=tuple(self.scene.body_of(o) for o in held))
        for object_id in held:
            self.scene.park(object_id)
        r.teleport(AWAY_POSITION, 0.0, OPEN)
        self.scene.settle(max_substeps=240)
        self.scene.drop_out_of_bin()
        post = self.arm_free_scene()
        return GraspOutcome(grasp_success, grasped, outcome, post.rgb, tuple(held), post.depth)

    def _held_objects(self, bottoms: dict[int, float]) -> list[int]:
        # Simulation bookkeeping (which body to carry and report), not the success signal: objects touching the
        # gripper that rose with the lift.
        by_body = self.scene.object_of_body()
        held = []
        for body in sorted(self.robot.touching()):
            object_id = by_body.get(body)
            rise = 0.4 * self.timing.lift_height
            if object_id in bottoms and self.sim.get_aabb(body)[0][2] > bottoms[object_id] + rise:
                held.append(object_id)
        return held

    def render_held(self, object_id: int, rng: np.random.Generator) -> np.ndarray:
        """An outcome-like image of an object held in the gripper in a random pose (a goal image).

        The object is put between the open fingers at a random orientation, held static, and the fingers close on
        it with physics, so the image shows the same gripper, view and finger contact as a real outcome. The object
        and arm go back where they were.
        """
        body = self.scene.body_of(object_id)
        saved_pose = self.sim.get_pose(body)
        r = self.robot
        saved_position, saved_yaw, saved_angle = r.target_position.copy(), r.target_yaw, r.finger_angle
        r.teleport(PRESENT_POSITION, 0.0, OPEN)
        self.sim.set_mass(body, 0.0)
        orientation = random_quaternion(rng)
        self.sim.set_pose(body, (0.0, 0.0, 0.0), orientation)
        lo, hi = self.sim.get_aabb(body)  # the mesh origin is not its centre: centre the box on the grasp point
        point = self.grasp_point() + np.array([0.0, 0.0, 0.01]) - 0.5 * (lo + hi)
        self.sim.set_pose(body, point, orientation)
        r.move(r.target_position, 0.0, 40, finger_angle=CLOSED, close_over=30)
        r.teleport(PRESENT_POSITION, 0.0, None)  # undo any sag of the arm during the close; fingers stay
        image = self.render_outcome(keep=(body,))
        self.sim.set_mass(body, OBJECT_MASS)
        self.sim.set_pose(body, *saved_pose)
        r.teleport(saved_position, saved_yaw, saved_angle)
        return image

    # ------------------------------------------------------------------------------------------------------
    # privileged access (scripted graspers and evaluation only; learners never see this)
    def grasp_pose_of(self, object_id: int) -> tuple[float, float, float, float]:
        """A top-down grasp of one object from the simulation's truth: the centre (x, y) of its footprint, the
        gripper yaw that closes the fingers across its narrowest horizontal direction, and its top height above
        the floor (metres, radians).
        """
        body = self.scene.body_of(object_id)
        pos, orn = self.sim.get_pose(body)
        points = self.sim.transform_points(pos, orn, mesh_vertices(object_id) * MESH_SCALE)
        xy = points[:, :2]
        centre = 0.5 * (xy.min(axis=0) + xy.max(axis=0))
        # Fingers close along the gripper's x axis: turn it onto the footprint's minor principal axis.
        cov = np.cov((xy - xy.mean(axis=0)).T)
        _, vectors = np.linalg.eigh(cov)
        minor = vectors[:, 0]
        # The gripper points down, so a positive wrist angle turns the fingers clockwise seen from above.
        yaw = -float(np.arctan2(minor[1], minor[0]))
        yaw = (yaw + np.pi / 2) % np.pi - np.pi / 2  # the gripper is symmetric: fold into [-pi/2, pi/2)
        return float(centre[0]), float(centre[1]), yaw, float(points[:, 2].max() - self.floor_z)
